//! The calibration coverage study: emulated rigs (acquire's `emulator::Rig`, the pure core the
//! bench emulator streams: seeded band-limited excitation, the nonlinear engine, sensor noise,
//! ADC quantization) with seeded truths, calibrated by `replay::calibrate` as `replay
//! calibrate` does (frame and precession angles, H, k, b, k_c, k_k free, MODEL.md's start), and
//! each 95 % interval held against the truth. Shared by `tests/calib_coverage.rs` and
//! `examples/calib_coverage.rs`.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use acquire::emulator::{EmulatorConfig, Rig};
use rand::{Rng, SeedableRng};
use replay::calibrate::{Calibration, Param, Piece, Settings, Z95, calibrate_pieces, min_piece_len};
use replay::params::TandemParams;

pub const FREE: [Param; 5] = [Param::H, Param::K, Param::B, Param::Kc, Param::Kk];

/// The truth of run `seed`: MODEL.md's set with each free parameter scaled by a factor drawn
/// uniformly in 1 ± `spread` (redrawn until the rig is stable, as the emulator requires).
pub fn truth(seed: u64, spread: f64) -> TandemParams {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x7e57_c0de);
    loop {
        let mut p = TandemParams::default();
        for f in FREE {
            let factor = 1.0 + spread * (2.0 * rng.random::<f64>() - 1.0);
            let v = f.get(&p) * factor;
            f.set(&mut p, v);
        }
        let cfg = EmulatorConfig {
            tandem: p.clone(),
            ..EmulatorConfig::default()
        };
        if cfg.validate().is_ok() {
            return p;
        }
    }
}

/// `secs` of the emulated rig with `truth` and `seed`, in SI units as `acquire` records them:
/// base, frame and precession angles.
pub fn record(truth: &TandemParams, seed: u64, secs: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let cfg = EmulatorConfig {
        seed,
        tandem: truth.clone(),
        ..EmulatorConfig::default()
    };
    let mut rig = Rig::new(&cfg).unwrap();
    let channels = rig.descriptor().channels.clone();
    let n = (secs * cfg.fs_hz) as usize;
    let mut out = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for _ in 0..n {
        let s = rig.next_sample().unwrap();
        out.0.push(channels[0].to_si(s.raw[0]));
        out.1.push(channels[1].to_si(s.raw[1]));
        out.2.push(channels[2].to_si(s.raw[2]));
    }
    out
}

/// One calibration of the study and its truth.
pub struct Trial {
    pub seed: u64,
    pub truth: TandemParams,
    pub calibration: Calibration,
}

impl Trial {
    /// Calibrates run `seed` on the whole record, or on two pieces of it, the second the last
    /// `second_s` (at least as long as a piece may be, `calibrate::min_piece_len`), each
    /// simulated from rest at its start, as the gate fits a record with a fault.
    pub fn run(seed: u64, spread: f64, secs: f64, settings: Settings, second_s: Option<f64>) -> Self {
        let truth = truth(seed, spread);
        let (u, y, yp) = record(&truth, seed, secs);
        let fs = EmulatorConfig::default().fs_hz;
        let n = u.len();
        let cut = second_s.map_or(n, |s| {
            let skip = (settings.skip_s * fs).round() as usize;
            n - ((s * fs).round() as usize).max(min_piece_len(skip))
        });
        let pieces: Vec<Piece<'_>> = [0..cut, cut..n]
            .into_iter()
            .filter(|r| !r.is_empty())
            .map(|r| Piece {
                input: &u[r.clone()],
                output: &y[r.clone()],
                precession: Some(&yp[r]),
            })
            .collect();
        let calibration = calibrate_pieces(&TandemParams::default(), &FREE, &pieces, fs, settings).unwrap();
        Self {
            seed,
            truth,
            calibration,
        }
    }

    /// Per free parameter: whether the new 95 % interval holds the truth, and whether the old
    /// one (the linear fit ± 1.96 noise-only sigma) does.
    pub fn covered(&self) -> Vec<(bool, bool)> {
        self.calibration
            .estimates
            .iter()
            .map(|e| {
                let t = e.param.get(&self.truth);
                let new = (e.ci95.0..=e.ci95.1).contains(&t);
                let old = (e.linear_fit - t).abs() <= Z95 * e.std_noise;
                (new, old)
            })
            .collect()
    }

    /// Per free parameter: |estimate - truth| / sigma.
    pub fn abs_z(&self) -> Vec<f64> {
        self.calibration
            .estimates
            .iter()
            .map(|e| (e.value - e.param.get(&self.truth)).abs() / e.std)
            .collect()
    }
}

/// The median of `x` (NaN for none).
pub fn median(mut x: Vec<f64>) -> f64 {
    x.sort_by(f64::total_cmp);
    match x.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => x[n / 2],
        n => 0.5 * (x[n / 2 - 1] + x[n / 2]),
    }
}

/// P(X <= k) for X ~ Binomial(n, p).
pub fn binomial_cdf(k: usize, n: usize, p: f64) -> f64 {
    let mut term = (1.0 - p).powi(n as i32);
    let mut sum = 0.0;
    for i in 0..=k.min(n) {
        sum += term;
        term *= (n - i) as f64 / (i + 1) as f64 * p / (1.0 - p);
    }
    sum
}
