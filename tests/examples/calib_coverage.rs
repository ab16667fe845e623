//! The calibration coverage study: `cargo run --release -p tests --example calib_coverage --
//! [RUNS] [SECONDS] [SPREAD] [correct|systematic|off] [SKIP_S] [BAND_HZ]` (default 200 30 0.2
//! correct 3, no band; a band as `1-15`). Prints, per free parameter, how many of the 95 %
//! intervals hold the truth beside the old noise-only intervals' count, and medians of
//! |error| / sigma; `CALIB_COVERAGE_RUNS=1` prints every run, `CALIB_COVERAGE_SECOND=S` fits
//! each record as two pieces, the second its last S seconds (0: as short as a piece may be).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]

#[path = "coverage/study.rs"]
mod study;

use replay::calibrate::{Linearization, Settings};
use study::{FREE, Trial};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let runs: u64 = args.first().map_or(200, |s| s.parse().unwrap());
    let secs: f64 = args.get(1).map_or(30.0, |s| s.parse().unwrap());
    let spread: f64 = args.get(2).map_or(0.2, |s| s.parse().unwrap());
    let linearization = match args.get(3).map_or("correct", String::as_str) {
        "systematic" => Linearization::Systematic,
        "off" => Linearization::Off,
        _ => Linearization::Correct,
    };
    let skip_s: f64 = args.get(4).map_or(3.0, |s| s.parse().unwrap());
    let band_hz = args.get(5).map(|s| {
        let (lo, hi) = s.split_once('-').unwrap();
        (lo.parse().unwrap(), hi.parse().unwrap())
    });
    let settings = Settings {
        linearization,
        skip_s,
        band_hz,
    };
    let second_s: Option<f64> = std::env::var("CALIB_COVERAGE_SECOND")
        .ok()
        .map(|s| s.parse().unwrap());
    let started = std::time::Instant::now();
    let trials: Vec<Trial> = (1..=runs)
        .map(|seed| Trial::run(seed, spread, secs, settings, second_s))
        .collect();
    let n = runs as usize;
    if std::env::var_os("CALIB_COVERAGE_RUNS").is_some() {
        for t in &trials {
            let c = &t.calibration;
            let z: Vec<String> = c
                .estimates
                .iter()
                .map(|e| {
                    let truth = e.param.get(&t.truth);
                    format!(
                        "{} {:+.2}x{:.3} [{:.5} {:.5}]",
                        e.param.name(),
                        (e.value - truth) / e.std,
                        truth / e.start,
                        e.linear_fit,
                        truth
                    )
                })
                .collect();
            println!(
                "seed {:>3}: {} | lag {} evals {}+{} fit {:.2} %",
                t.seed,
                z.join("  "),
                c.hac_lag,
                c.evaluations,
                c.check_evaluations,
                c.fit_after_pct
            );
        }
    }
    println!(
        "{runs} emulated runs of {secs} s, truths MODEL.md ± {:.0} %, linearization {}, {:.1} s",
        spread * 100.0,
        linearization.name(),
        started.elapsed().as_secs_f64()
    );
    println!(
        "| param | 95 % intervals holding the truth | old (noise only) | median |err|/sigma | median |err|/sigma_noise (linear fit) | median sigma/sigma_noise |"
    );
    println!("|---|---|---|---|---|---|");
    for (k, f) in FREE.iter().enumerate() {
        let mut new = 0;
        let mut old = 0;
        let (mut z, mut z_old, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
        for t in &trials {
            let e = &t.calibration.estimates[k];
            let truth = f.get(&t.truth);
            let (a, b) = t.covered()[k];
            new += usize::from(a);
            old += usize::from(b);
            z.push((e.value - truth).abs() / e.std);
            z_old.push((e.linear_fit - truth).abs() / e.std_noise);
            ratio.push(e.std / e.std_noise);
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        println!(
            "| {} | {new} of {n} ({:.1} %) | {old} of {n} ({:.1} %) | {:.2} | {:.2} | {:.2} |",
            f.name(),
            100.0 * new as f64 / n as f64,
            100.0 * old as f64 / n as f64,
            median(&mut z),
            median(&mut z_old),
            median(&mut ratio)
        );
    }
}
