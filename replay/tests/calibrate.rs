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
                "{band:?} {} {}: {} ± {} vs truth {want} ({:+.3} %)",
                precession.is_some(),
                e.param.name(),
                e.value,
                e.std,
                err * 100.0
            );
            assert!(
                err.abs() < 0.02,
                "{}: {} vs truth {want} ({:+.3} %)",
                e.param.name(),
                e.value,
                err * 100.0
            );
            // Frame angle alone, the noise dominates the error: the standard error is honest,
            // the truth within 4 of them. (With the precession angle, measured far above its
            // noise, the linearization's own error is the larger, and the noise-only standard
            // error says nothing of it.)
            if precession.is_none() {
                assert!(
                    (e.value - want).abs() < 4.0 * e.std,
                    "{band:?} {}: {} ± {} vs {want}",
                    e.param.name(),
                    e.value,
                    e.std
                );
            }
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
    assert!(msg(calibrate(&p, &FREE, &u[..100], &y[..100], None, FS, s)).contains("samples"));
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
}
