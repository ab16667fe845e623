//! Calibration benchmark: estimate H, k, b, k_c, k_k of Model A from two minutes of 1 kHz data
//! made by the nonlinear replay engine (truth: five parameters 7-15 % off MODEL.md's values,
//! sensor noise 2e-5 rad), starting from MODEL.md's values: frame angle alone and frame with
//! precession, whole band and 1-15 Hz.
//!
//! Run: `cargo bench -p replay --no-default-features --bench calibrate`. Results:
//! docs/BENCHMARKS.md.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a bench binary: fail loudly

use std::time::Instant;

use replay::calibrate::{Param, Settings, calibrate};
use replay::params::TandemParams;

#[path = "../tests/common/calibration_data.rs"]
mod data;

fn main() {
    let (u, y, yp) = data::measured(120.0);
    let truth = data::truth();
    let free = [Param::H, Param::K, Param::B, Param::Kc, Param::Kk];
    for (label, p, band) in [
        ("frame angle, whole band", None, None),
        ("frame angle, 1-15 Hz", None, Some((1.0, 15.0))),
        ("frame + precession, whole band", Some(&yp[..]), None),
        ("frame + precession, 1-15 Hz", Some(&yp[..]), Some((1.0, 15.0))),
    ] {
        let mut best = f64::INFINITY;
        let mut last = None;
        for _ in 0..3 {
            let t0 = Instant::now();
            let c = calibrate(
                &TandemParams::default(),
                &free,
                &u,
                &y,
                p,
                data::FS,
                Settings {
                    band_hz: band,
                    ..Settings::default()
                },
            )
            .unwrap();
            best = best.min(t0.elapsed().as_secs_f64());
            last = Some(c);
        }
        let c = last.unwrap();
        let worst = c
            .estimates
            .iter()
            .map(|e| ((e.value - e.param.get(&truth)) / e.param.get(&truth)).abs())
            .fold(0.0f64, f64::max);
        println!(
            "{label}: {best:.3} s ({} evaluations), largest error to the truth {:.3} %, fit {:.1} % -> {:.1} %",
            c.evaluations,
            worst * 100.0,
            c.fit_before_pct,
            c.fit_after_pct
        );
    }
}
