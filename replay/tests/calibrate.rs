//! Calibration recovers known parameters from data made by the nonlinear model (the replay
//! engine, not the linear model the estimator fits), with sensor noise.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use replay::calibrate::{Param, Settings, calibrate};
use replay::engine::{ReplaySettings, replay_tandem};
use replay::params::TandemParams;

#[path = "common/calibration_data.rs"]
mod data;

use data::{FS, excitation, measured as data, truth};

const FREE: [Param; 5] = [Param::H, Param::K, Param::B, Param::Kc, Param::Kk];

#[test]
fn recovers_h_k_b_kc_kk_within_2_percent_from_two_minutes() {
    let (u, y, yp) = data(120.0);
    let t = truth();
    for (band, precession) in [
        (None, None),
        (Some((0.5, 15.0)), None),
        (None, Some(&yp[..])),
        (Some((1.0, 15.0)), Some(&yp[..])),
    ] {
        let c = calibrate(
            &TandemParams::default(),
            &FREE,
            &u,
            &y,
            precession,
            FS,
            Settings {
                band_hz: band,
                ..Settings::default()
            },
        )
        .unwrap();
        for e in &c.estimates {
            let want = e.param.get(&t);
            let err = (e.value - want) / want;
            eprintln!(
                "{band:?} {} {}: {} ± {} (noise {:.2e} stat {:.2e} bias {:+.2e}) vs truth {want} ({:+.4} %, {:+.2} sigma; linear fit {:+.2} noise sigma)",
                precession.is_some(),
                e.param.name(),
                e.value,
                e.std,
                e.std_noise,
                e.std_stat,
                e.linearization_bias,
                err * 100.0,
                (e.value - want) / e.std,
                (e.linear_fit - want) / e.std_noise,
            );
            assert!(
                err.abs() < 0.02,
                "{}: {} vs truth {want} ({:+.3} %)",
                e.param.name(),
                e.value,
                err * 100.0
            );
            // The combined sigma covers the noise, the residuals' correlation and the
            // linearization (corrected): the truth within 4 of them, with the precession angle
            // too (where the noise-only sigma put H 13 of its sigmas off).
            assert!(
                (e.value - want).abs() < 4.0 * e.std,
                "{band:?} {}: {} ± {} vs {want}",
                e.param.name(),
                e.value,
                e.std
            );
        }
        assert!(c.fit_after_pct > c.fit_before_pct, "{c:?}");
        assert!(c.rms_after_rad < 0.5 * c.rms_before_rad);
    }
}

#[test]
fn the_start_is_the_answer_when_the_data_are_the_model() {
    // Noise-free, from the nonlinear engine at a tenth of the amplitude (its nonlinearity a
    // hundred times smaller): what is left is the discretization, exact for a linear input.
    let (t, u) = excitation(30_000, 0.001);
    let p = TandemParams::default();
    let y = replay_tandem(&p, &ReplaySettings::default(), &t, &u)
        .unwrap()
        .frame_angle_rad;
    let c = calibrate(&p, &FREE, &u, &y, None, FS, Settings::default()).unwrap();
    for e in &c.estimates {
        assert!(
            ((e.value - e.start) / e.start).abs() < 1e-4,
            "{}: {} from {}",
            e.param.name(),
            e.value,
            e.start
        );
    }
    assert!(c.fit_after_pct > 99.0, "{}", c.fit_after_pct);
}

#[test]
fn bad_settings_are_errors_not_panics() {
    let (u, y, _) = data(10.0);
    let p = TandemParams::default();
    let s = Settings::default();
    let msg = |r: replay::Result<_>| {
        r.map(|_: replay::calibrate::Calibration| ())
            .unwrap_err()
            .to_string()
    };
    assert!(msg(calibrate(&p, &[], &u, &y, None, FS, s)).contains("no parameter"));
    assert!(msg(calibrate(&p, &[Param::H, Param::H], &u, &y, None, FS, s)).contains("named twice"));
    let short = Settings { skip_s: 0.01, ..s };
    assert!(msg(calibrate(&p, &FREE, &u[..100], &y[..100], None, FS, short)).contains("samples"));
    assert!(msg(calibrate(&p, &FREE, &u, &y[1..], None, FS, s)).contains("frame samples"));
    let mut bad = y.clone();
    bad[500] = f64::NAN;
    assert!(msg(calibrate(&p, &FREE, &u, &bad, None, FS, s)).contains("not a finite number"));
    let band = Settings {
        band_hz: Some((10.0, 600.0)),
        ..s
    };
    assert!(msg(calibrate(&p, &FREE, &u, &y, None, FS, band)).contains("band"));
    let mut zero = p.clone();
    zero.k_k_n_m_per_rad = 0.0;
    assert!(msg(calibrate(&zero, &[Param::Kk], &u, &y, None, FS, s)).contains("positive start"));
    for skip_s in [1e300, -1.0, f64::NAN, 5.1] {
        let skip = Settings { skip_s, ..s };
        let m = msg(calibrate(&p, &FREE, &u, &y, None, FS, skip));
        assert!(m.contains("skip") && m.contains("half"), "{skip_s}: {m}");
    }
}

#[test]
fn a_marginal_piece_beside_a_long_one_does_not_shorten_its_lag() {
    // The shortest piece the fit takes, 2 skip + MIN_FITTED samples, beside a long one: the
    // sandwich's lag is per piece, so the long piece keeps its own (a lag capped at a quarter
    // of the short piece, 25 samples, made the sigmas near the noise-only ones). The sigmas
    // themselves are not compared: the marginal window, 3 s after a start from rest, holds a
    // transient far above the long piece's residuals and moves the fit (docs/BENCHMARKS.md,
    // the two-piece study).
    use replay::calibrate::{MIN_FITTED, Piece, calibrate_pieces, min_piece_len};
    let (u, y, yp) = data(40.0);
    let s = Settings::default();
    let p = TandemParams::default();
    let cut = min_piece_len((s.skip_s * FS).round() as usize);
    let piece = |r: std::ops::Range<usize>| Piece {
        input: &u[r.clone()],
        output: &y[r.clone()],
        precession: Some(&yp[r]),
    };
    let n = u.len();
    let one = calibrate_pieces(&p, &FREE, &[piece(cut..n)], FS, s).unwrap();
    let two = calibrate_pieces(&p, &FREE, &[piece(0..cut), piece(cut..n)], FS, s).unwrap();
    assert_eq!(two.pieces, 2);
    eprintln!(
        "lag: long piece alone {}, beside the marginal one {}",
        one.hac_lag, two.hac_lag
    );
    assert!(one.hac_lag > 10 * MIN_FITTED, "{}", one.hac_lag);
    assert!(
        two.hac_lag * 10 > one.hac_lag * 9,
        "lag {} vs {}",
        two.hac_lag,
        one.hac_lag
    );
}

#[test]
fn a_record_with_a_gap_fitted_over_its_pieces_agrees_with_the_clean_record() {
    use replay::calibrate::{Piece, calibrate_pieces};
    let (u, y, yp) = data(60.0);
    let s = Settings::default();
    let p = TandemParams::default();
    let clean = calibrate(&p, &FREE, &u, &y, Some(&yp), FS, s).unwrap();
    // One second lost at 25 s: the pieces before and after it, each simulated from its start.
    let (a, b) = (0..25_000, 26_000..u.len());
    let piece = |r: std::ops::Range<usize>| Piece {
        input: &u[r.clone()],
        output: &y[r.clone()],
        precession: Some(&yp[r]),
    };
    let gapped = calibrate_pieces(&p, &FREE, &[piece(a), piece(b)], FS, s).unwrap();
    assert_eq!(gapped.pieces, 2);
    // Two windows of the gapped record, each with its skipped ends, instead of one.
    assert_eq!(gapped.samples, 60_000 - 1_000 - 4 * 3_000);
    for (c, g) in clean.estimates.iter().zip(&gapped.estimates) {
        eprintln!(
            "{}: clean {} ± {}, gapped {} ± {}",
            c.param.name(),
            c.value,
            c.std,
            g.value,
            g.std
        );
        assert!(
            (c.value - g.value).abs() < 1.96 * g.std,
            "{}: clean {} vs gapped {} ± {}",
            c.param.name(),
            c.value,
            g.value,
            g.std
        );
        assert!(g.std > c.std, "{}: less data, a larger sigma", c.param.name());
    }
}

#[test]
fn a_piece_given_twice_weighs_as_one_with_twice_the_information() {
    // The cost is the sum of the pieces' costs and their errors are independent: the same
    // piece twice has the same optimum and the same linearization bias, and the sandwich's
    // covariance halves (J^T J and S both double).
    use replay::calibrate::{Piece, calibrate_pieces};
    let (u, y, yp) = data(30.0);
    let s = Settings::default();
    let p = TandemParams::default();
    let piece = Piece {
        input: &u,
        output: &y,
        precession: Some(&yp),
    };
    let once = calibrate_pieces(&p, &FREE, &[piece], FS, s).unwrap();
    let twice = calibrate_pieces(&p, &FREE, &[piece, piece], FS, s).unwrap();
    assert_eq!(twice.samples, 2 * once.samples);
    assert_eq!(twice.hac_lag, once.hac_lag);
    for (a, b) in once.estimates.iter().zip(&twice.estimates) {
        let name = a.param.name();
        assert!(
            ((a.value - b.value) / a.std).abs() < 1e-3,
            "{name}: {} vs {}",
            a.value,
            b.value
        );
        assert!(
            ((a.linearization_bias - b.linearization_bias) / a.std).abs() < 1e-3,
            "{name}: bias {} vs {}",
            a.linearization_bias,
            b.linearization_bias
        );
        let ratio = b.std_stat / a.std_stat;
        assert!(
            (ratio * 2f64.sqrt() - 1.0).abs() < 1e-3,
            "{name}: sigma ratio {ratio}"
        );
    }
}
