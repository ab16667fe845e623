//! Wall time of feedback tuning and of a 200 x 200 stability map on the linearized models
//! (`cargo bench -p replay --no-default-features --bench tune`). One thread; `replay tune
//! --map` spreads the map's rows over all cores. Prints best of 5; asserts nothing.

use std::time::Instant;

use replay::params::{ForceParams, TandemParams};
use replay::tune::{self, Constraints, Gain, Objective, Plant};

fn best_of<T>(n: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..n {
        let t = Instant::now();
        let r = f();
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(r);
    }
    (best, out.unwrap_or_else(|| unreachable!()))
}

fn main() {
    let band = Objective::BandMean {
        lo_hz: 5.0,
        hi_hz: 9.0,
    };
    let tandem = Plant::Tandem(TandemParams::default());
    for (label, free) in [
        ("tandem kc,kk", vec![Gain::Kc, Gain::Kk]),
        (
            "tandem kc,kk,kcd,kkd,b_delta",
            vec![Gain::Kc, Gain::Kk, Gain::Kcd, Gain::Kkd, Gain::BDelta],
        ),
    ] {
        let c = Constraints {
            sigma_min: 1.0,
            max_static_precession_rad: None,
            tilt_rad: 0.0,
            bounds: vec![(1e-3, 1e3); free.len()],
        };
        let (s, t) = best_of(5, || tune::tune(&tandem, &free, &band, &c));
        match t {
            Ok(t) => println!(
                "tune {label}, mean |T| 5-9 Hz: {:.3} s ({} iterations, {} evaluations, {:.1} us each), objective {:.6} -> {:.6}",
                s,
                t.iterations,
                t.evaluations,
                1e6 * s / t.evaluations.max(1) as f64,
                t.before.objective,
                t.after.objective
            ),
            Err(e) => println!("tune {label}: {e}"),
        }
    }
    let axis = |hi: f64| (0..200).map(|i| hi * i as f64 / 199.0).collect::<Vec<f64>>();
    let (s, cells) = best_of(5, || {
        tune::map(&tandem, Gain::Kc, &axis(251.2), Gain::Kk, &axis(62.8), &band)
    });
    println!(
        "map tandem kc x kk 200 x 200, mean |T| 5-9 Hz: {:.3} s ({:.1} us a cell), {} stable",
        s,
        1e6 * s / 40_000.0,
        cells.map_or(0, |c| c.iter().filter(|c| c.stable).count())
    );
    let force = Plant::Force(ForceParams::default());
    let (s, _) = best_of(5, || {
        tune::map(
            &force,
            Gain::Kp,
            &axis(40.0),
            Gain::Kd,
            &axis(1.0),
            &Objective::Settling,
        )
    });
    println!(
        "map force kp x kd 200 x 200, settling: {:.3} s ({:.1} us a cell)",
        s,
        1e6 * s / 40_000.0
    );
}
