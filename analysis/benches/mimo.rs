//! H1-matrix benchmark (issue 20): 3 correlated inputs x 3 outputs, 1 h at 1 kHz (3.6 M samples
//! a channel), `analyze frf`'s default segments (nperseg 4096, Hann, 50 % overlap):
//! `Welch::spectral_matrix` + `Mimo::estimate` (H, bands, multiple, partial and ordinary
//! coherences, condition numbers), on all cores and on one, against numpy/SciPy doing the same
//! on the same data (tools/bench/scipy_mimo.py: the csd matrices, then a per-bin solve).
//!
//! Data: three seeded Gaussian sources mixed into correlated inputs; each output is a sum of
//! the inputs delayed by whole samples and scaled, plus independent noise, so H is known:
//! H_oi = a_oi e^(−j 2π f d_oi / fs). The estimate's largest error against it is printed as
//! a check that the timed code computes what it should.
//!
//! Run: `cargo bench -p analysis --no-default-features --bench mimo` (`-- --samples N`,
//! `-- --reps N` (default 5), `-- --no-python`). Results: docs/BENCHMARKS.md.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a bench binary: fail loudly

use std::time::Instant;

use analysis::mimo::{BinFlag, Mimo, MimoSettings};
use analysis::spectral::{Welch, WelchSettings};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

const Q: usize = 3;
const P: usize = 3;
/// Gains a_oi and delays d_oi [samples] of output o from input i.
const GAIN: [[f64; Q]; P] = [[1.0, 0.3, -0.2], [0.25, 0.8, 0.1], [-0.15, 0.2, 0.6]];
const DELAY: [[usize; Q]; P] = [[0, 3, 7], [2, 1, 5], [4, 6, 0]];

fn gaussian(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| StandardNormal.sample(&mut rng)).collect()
}

fn best_of<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..runs.max(1) {
        let start = Instant::now();
        let v = f();
        best = best.min(start.elapsed().as_secs_f64());
        last = Some(v);
    }
    (best, last.unwrap())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .map(|s| s.parse::<usize>().unwrap())
    };
    let n = arg("--samples").unwrap_or(3_600_000);
    let reps = arg("--reps").unwrap_or(5);
    let python = !args.iter().any(|a| a == "--no-python");
    let fs = 1000.0;

    // Correlated inputs from three sources: x1 = s1, x2 = 0.6 s1 + 0.8 s2,
    // x3 = 0.3 s1 + 0.4 s2 + 0.87 s3 (pairwise coherences 0.36, 0.09, 0.34 ...).
    let s: Vec<Vec<f64>> = (0..3).map(|k| gaussian(n, 101 + k as u64)).collect();
    let x: Vec<Vec<f64>> = vec![
        s[0].clone(),
        (0..n).map(|t| 0.6 * s[0][t] + 0.8 * s[1][t]).collect(),
        (0..n)
            .map(|t| 0.3 * s[0][t] + 0.4 * s[1][t] + 0.87 * s[2][t])
            .collect(),
    ];
    let y: Vec<Vec<f64>> = (0..P)
        .map(|o| {
            let noise = gaussian(n, 201 + o as u64);
            (0..n)
                .map(|t| {
                    let mut v = 0.1 * noise[t];
                    for i in 0..Q {
                        if t >= DELAY[o][i] {
                            v += GAIN[o][i] * x[i][t - DELAY[o][i]];
                        }
                    }
                    v
                })
                .collect()
        })
        .collect();
    let settings = WelchSettings::new(fs, 4096);
    let welch = Welch::new(settings).unwrap();
    let k = settings.segments(n);
    println!(
        "# H1-matrix benchmark: {Q} correlated inputs x {P} outputs, {n} samples at 1 kHz, nperseg 4096, Hann, 50 % overlap: {k} segments, {} bins",
        welch.frequencies().len()
    );

    let xs: Vec<&[f64]> = x.iter().map(Vec::as_slice).collect();
    let ys: Vec<&[f64]> = y.iter().map(Vec::as_slice).collect();
    let run = || {
        let m = welch.spectral_matrix(&xs, &ys).unwrap();
        Mimo::estimate(&m, welch.window(), &MimoSettings::default()).unwrap()
    };
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    // Interleaved, best of `reps` each: this machine's speed drifts from minute to minute.
    let (mut t_all, mut t_one, mut t_matrix, mut t_estimate) =
        (f64::INFINITY, f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut est = None;
    for _ in 0..reps.max(1) {
        let (t, e) = best_of(1, run);
        t_all = t_all.min(t);
        est = Some(e);
        t_one = t_one.min(best_of(1, || one.install(run)).0);
        let (t, m) = best_of(1, || one.install(|| welch.spectral_matrix(&xs, &ys).unwrap()));
        t_matrix = t_matrix.min(t);
        let (t, _) = best_of(1, || {
            Mimo::estimate(&m, welch.window(), &MimoSettings::default()).unwrap()
        });
        t_estimate = t_estimate.min(t);
    }
    let est = est.unwrap();

    // The check: H against the known paths, inside the inputs' band (every bin here).
    let mut worst: f64 = 0.0;
    for o in 0..P {
        for i in 0..Q {
            for (j, f) in est.f_hz.iter().enumerate().skip(1) {
                let w = -2.0 * std::f64::consts::PI * f * DELAY[o][i] as f64 / fs;
                let truth = GAIN[o][i] * analysis::spectral::C64::new(w.cos(), w.sin());
                worst = worst.max((est.h[o * Q + i][j] - truth).norm());
            }
        }
    }
    let flagged = est.flag.iter().filter(|f| **f != BinFlag::Ok).count();
    println!("rust  spectral matrix + H1 matrix, all cores {t_all:>8.4} s (best of {reps})");
    println!("rust  spectral matrix + H1 matrix, one core  {t_one:>8.4} s");
    println!("rust    of which spectral matrix, one core   {t_matrix:>8.4} s");
    println!("rust    of which Mimo::estimate              {t_estimate:>8.4} s");
    println!(
        "check: max |H - H_true| over bins 1.. = {worst:.2e} (|H| 0.1-1); multiple coherence of output 0 at bin 100 = {:.4}; {flagged} bins flagged",
        est.multiple[0][100]
    );

    if python {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("channels.f64");
        let bytes: Vec<u8> = x
            .iter()
            .chain(&y)
            .flat_map(|c| c.iter().flat_map(|v| v.to_le_bytes()))
            .collect();
        std::fs::write(&path, bytes).unwrap();
        // Rust's H for the comparison: [o q + i][bin] as (re, im) pairs.
        let h_path = dir.path().join("h_rust.f64");
        let h_bytes: Vec<u8> = est
            .h
            .iter()
            .flat_map(|path| path.iter().flat_map(|v| [v.re, v.im]))
            .flat_map(f64::to_le_bytes)
            .collect();
        std::fs::write(&h_path, h_bytes).unwrap();
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tools/bench/scipy_mimo.py");
        match std::process::Command::new("python3")
            .arg(script)
            .arg(&path)
            .arg(&h_path)
            .arg(Q.to_string())
            .arg(P.to_string())
            .arg(reps.min(3).to_string())
            .output()
        {
            Ok(o) if o.status.success() => {
                // "<method> <best wall s> <max |H - H_rust| / max |H_rust|>"
                for line in String::from_utf8_lossy(&o.stdout).lines() {
                    let parts: Vec<&str> = line.split_whitespace().collect();
                    let secs: f64 = parts.get(1).and_then(|s| s.parse().ok()).unwrap_or(f64::NAN);
                    println!(
                        "scipy {:<38} {secs:>8.4} s  (Rust all cores {:.1}x faster, one core {:.1}x); H agrees with Rust's to {}",
                        parts.first().unwrap_or(&"?"),
                        secs / t_all,
                        secs / t_one,
                        parts.get(2).unwrap_or(&"?")
                    );
                }
            }
            Ok(o) => println!(
                "scipy baseline failed: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            ),
            Err(e) => println!("scipy baseline not run: {e}"),
        }
    }
}
