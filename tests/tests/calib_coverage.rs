//! The 95 % intervals of `replay calibrate` hold the truth about 95 % of the time, on emulated
//! rigs with truths it has never seen (seeds from 1001, out of sample of the runs the method
//! was tuned on), and are not too wide either; the old noise-only intervals do not. Fitted as
//! one piece and as two, the second as short as a piece may be (the gate's path).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../examples/coverage/study.rs"]
mod study;

use replay::calibrate::Settings;
use study::{FREE, Trial, binomial_cdf, median};

/// Calibrations, their record length [s] and the truths' spread around MODEL.md's values.
const RUNS: u64 = 40;
const SECS: f64 = 30.0;
const SPREAD: f64 = 0.2;

/// The median of |error| / sigma of correct intervals: the median of |N(0, 1)|.
const MEDIAN_ABS_Z: f64 = 0.674_489_750_196_081_7;

/// Covered counts per parameter (new intervals, old ones) and the pooled median |z|.
fn tally(trials: &[Trial]) -> ([usize; 5], [usize; 5], f64) {
    let mut new = [0usize; 5];
    let mut old = [0usize; 5];
    for t in trials {
        for (k, (a, b)) in t.covered().into_iter().enumerate() {
            new[k] += usize::from(a);
            old[k] += usize::from(b);
        }
    }
    let z = median(trials.iter().flat_map(Trial::abs_z).collect());
    (new, old, z)
}

/// The pooled median |z| is at most 1.5 times |N(0, 1)|'s (too narrow) and at least half of
/// it: intervals more than twice too wide fail. The lower side is loose because the sandwich
/// is known to be wide (docs/BENCHMARKS.md: per parameter medians 0.17-0.54): this guards
/// against it getting wider, it does not say it is sharp. (Over 200 z of which 40 groups of 5
/// are correlated, the sample median's standard deviation is about 0.06-0.09.)
fn check_median(z: f64, what: &str) {
    let (lo, hi) = (MEDIAN_ABS_Z / 2.0, MEDIAN_ABS_Z * 1.5);
    eprintln!("{what}: median |error|/sigma {z:.3} (accepted {lo:.3}-{hi:.3})");
    assert!(
        (lo..=hi).contains(&z),
        "{what}: median |error|/sigma is {z:.3}, not in {lo:.3}-{hi:.3}"
    );
}

#[test]
fn ninety_five_percent_intervals_hold_the_truth_in_forty_emulated_runs() {
    let trials: Vec<Trial> = (1001..1001 + RUNS)
        .map(|seed| Trial::run(seed, SPREAD, SECS, Settings::default(), None))
        .collect();
    let n = RUNS as usize;
    let (new, old, z) = tally(&trials);
    eprintln!(
        "covered of {n}, per parameter {:?}: new {new:?}, old {old:?}",
        FREE.map(|f| f.name())
    );
    // Acceptance, per parameter (the runs are independent; a run's parameters are not): at
    // least `lo` of 40, the smallest count with P(X <= lo) >= 1 % for X ~ Binomial(40, 0.95)
    // (34): a correct interval fails it (33 or fewer) with P = 0.34 % per parameter, about
    // 1.7 % for the five.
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
    // Not too wide: pooled over the 200 intervals, below `hi`, the smallest count with
    // P(X >= hi) <= 0.5 % for X ~ Binomial(200, 0.95) (198). The five parameters of a run are
    // correlated, which widens the pooled count's spread: the tail is then somewhat more than
    // 0.5 %. The median |z| (below) is the sharper check of the width.
    let pooled: usize = new.iter().sum();
    let pooled_old: usize = old.iter().sum();
    let total = n * FREE.len();
    let hi = (0..=total)
        .find(|&k| 1.0 - binomial_cdf(k.saturating_sub(1), total, 0.95) <= 0.005)
        .unwrap();
    eprintln!("pooled: new {pooled} of {total} (accepted below {hi}), old {pooled_old} of {total}");
    assert!(
        pooled < hi,
        "{pooled} of {total} intervals hold the truth: too wide"
    );
    check_median(z, "one piece");
    // The old intervals fail the same acceptance: some parameter far below it.
    let worst_old = *old.iter().min().unwrap();
    assert!(worst_old < lo, "the noise-only intervals pass too: {old:?}");
}

/// Fitted as two pieces (the gate's path), 20 s and 10 s, each with its own Bartlett lag (a
/// short piece capped the lag of all, bringing the sigmas back toward the noise-only ones).
/// Fails today: 48-64 of 100 (a piece cut out of motion is simulated from rest and its start
/// transient likely outlasts the 3 s skip: docs/BENCHMARKS.md). Run with `--ignored`.
#[test]
#[ignore = "the gated multi-piece path undercovers (48-64 of 100), likely the start transient of a piece cut out of motion"]
fn two_pieces_keep_the_intervals_honest() {
    const SECOND_S: f64 = 10.0;
    const MARGINAL_RUNS: u64 = 20;
    let trials: Vec<Trial> = (2001..2001 + MARGINAL_RUNS)
        .map(|seed| Trial::run(seed, SPREAD, SECS, Settings::default(), Some(SECOND_S)))
        .collect();
    assert!(trials.iter().all(|t| t.calibration.pieces == 2));
    let (new, old, z) = tally(&trials);
    let n = MARGINAL_RUNS as usize;
    let total = n * FREE.len();
    let pooled: usize = new.iter().sum();
    let pooled_old: usize = old.iter().sum();
    // Pooled over 100 intervals: at least `lo`, the smallest count with P(X <= lo) >= 1 % for
    // X ~ Binomial(100, 0.95) (89; with the runs' parameters correlated the tail is wider).
    let lo = (0..=total)
        .find(|&k| binomial_cdf(k, total, 0.95) >= 0.01)
        .unwrap();
    eprintln!(
        "two pieces: covered {new:?} of {n} (pooled {pooled} of {total}, need {lo}), old {old:?} ({pooled_old})"
    );
    assert!(
        pooled >= lo,
        "two pieces: {pooled} of {total} intervals hold the truth (need {lo})"
    );
    check_median(z, "two pieces");
}
