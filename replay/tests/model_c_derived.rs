//! The two halves of Model C against each other: the linearization that `platform::linear`
//! transcribes from MODEL.md 4.8's table, and the equations that `tools/modelc/derive.py`
//! derives from the energies of 4.4-4.6 (`platform::model`), linearized here by central
//! differences. Neither is built from the other, so their agreement checks both the table's
//! transcription and the derivation.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

use replay::platform::PlatformParams;
use replay::platform::linear::{SecondOrder, Variant};
use replay::platform::model::{MECHANICAL, N, jacobian};

/// The "general" set of 4.10 check 1 (every term of the table exercised).
fn general() -> PlatformParams {
    PlatformParams {
        e_m: 0.03,
        e_o_m: 0.01,
        gamma0_rad: 0.3,
        h0_m: 0.2,
        c_u_m: 0.05,
        ..PlatformParams::default()
    }
}

/// The largest difference between `table` and `derived`, relative to the largest entry of
/// `table`'s row, or to 1e-9 of the matrix's largest for a row that is zero (central
/// differences with a step of 1e-4 are good to about 1e-8 of the row).
fn worst(table: &nalgebra::DMatrix<f64>, derived: &[[f64; N]], cols: usize) -> (f64, usize, usize) {
    let mut worst = (0.0, 0, 0);
    let floor = 1e-9 * table.amax();
    for i in 0..table.nrows() {
        let scale = (0..cols).map(|j| table[(i, j)].abs()).fold(floor, f64::max);
        for j in 0..cols {
            let d = (table[(i, j)] - derived[i][j]).abs() / scale;
            if d > worst.0 {
                worst = (d, i, j);
            }
        }
    }
    worst
}

fn columns<const C: usize>(m: &[[f64; C]; N]) -> Vec<[f64; N]> {
    // Rows of C entries, padded to N for `worst`.
    m.iter()
        .map(|r| {
            let mut row = [0.0; N];
            row[..C].copy_from_slice(r);
            row
        })
        .collect()
}

#[test]
fn the_table_of_4_8_is_the_linearization_of_the_derived_equations() {
    let derivative_gains = PlatformParams {
        k_cd_n_m_s_per_rad: 2.0,
        k_kd_n_m_s_per_rad: 1.0,
        ..general()
    };
    for (name, p) in [
        ("PROPOSED", PlatformParams::default()),
        ("general", general()),
        ("general with derivative gains", derivative_gains),
    ] {
        let table = SecondOrder::new(&p, Variant::Full)
            .unwrap()
            .first_order()
            .unwrap();
        let (a, b0, b1, b2) = jacobian(&p).unwrap();
        assert_eq!(
            (table.a.nrows(), table.a.ncols()),
            (MECHANICAL, MECHANICAL),
            "{name}"
        );
        // Linear gimbal springs: the air slots after the mechanical state stay unused.
        assert!(
            a.iter().enumerate().all(|(i, r)| r
                .iter()
                .enumerate()
                .all(|(j, v)| *v == 0.0 || (i < MECHANICAL && j < MECHANICAL))),
            "{name}"
        );
        let (d, i, j) = worst(&table.a, &a, MECHANICAL);
        assert!(
            d < 1e-6,
            "{name}: A[{i}][{j}] table {} derived {} ({d:e})",
            table.a[(i, j)],
            a[i][j]
        );
        for (what, t, b) in [
            ("B0", &table.b0, &b0),
            ("B1", &table.b1, &b1),
            ("B2", &table.b2, &b2),
        ] {
            let (d, i, j) = worst(t, &columns(b), 3);
            assert!(
                d < 1e-6,
                "{name}: {what}[{i}][{j}] table {} derived {} ({d:e})",
                t[(i, j)],
                b[i][j]
            );
        }
    }
}
