//! The 95 % intervals of `replay calibrate` hold the truth about 95 % of the time, on emulated
//! rigs with truths it has never seen; the old noise-only intervals do not.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../examples/coverage/study.rs"]
mod study;

use replay::calibrate::Settings;
use study::{FREE, Trial, binomial_cdf};

/// Calibrations, their record length [s] and the truths' spread around MODEL.md's values.
const RUNS: u64 = 40;
const SECS: f64 = 30.0;
const SPREAD: f64 = 0.2;

#[test]
fn ninety_five_percent_intervals_hold_the_truth_in_forty_emulated_runs() {
    let trials: Vec<Trial> = (1..=RUNS)
        .map(|seed| Trial::run(seed, SPREAD, SECS, Settings::default()))
        .collect();
    let n = RUNS as usize;
    let mut new = [0usize; 5];
    let mut old = [0usize; 5];
    for t in &trials {
        for (k, (a, b)) in t.covered().into_iter().enumerate() {
            new[k] += usize::from(a);
            old[k] += usize::from(b);
        }
    }
    eprintln!(
        "covered of {n}, per parameter {:?}: new {new:?}, old {old:?}",
        FREE.map(|f| f.name())
    );
    // Acceptance, per parameter (the runs are independent; a run's parameters are not): at
    // least `lo` of 40, the smallest count with P(X <= lo) >= 1 % for X ~ Binomial(40, 0.95)
    // (34), so a correct interval fails it about 1 % of the time per parameter.
    let lo = (0..=n).find(|&k| binomial_cdf(k, n, 0.95) >= 0.01).unwrap();
    eprintln!("acceptance: each parameter at least {lo} of {n}");
    for (k, f) in FREE.iter().enumerate() {
        assert!(
            new[k] >= lo,
            "{}: {} of {n} intervals hold the truth (need {lo})",
            f.name(),
            new[k]
        );
    }
    // Not so wide that every interval holds it.
    let pooled: usize = new.iter().sum();
    let pooled_old: usize = old.iter().sum();
    let total = n * FREE.len();
    assert!(pooled < total, "every interval holds the truth: too wide");
    // The old intervals fail the same acceptance: some parameter far below it.
    let worst_old = *old.iter().min().unwrap();
    assert!(worst_old < lo, "the noise-only intervals pass too: {old:?}");
    eprintln!("pooled: new {pooled} of {total}, old {pooled_old} of {total}");
}
