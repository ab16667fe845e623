//! Data with a known answer for calibration: the nonlinear replay engine driven by a seeded
//! multisine, with sensor noise; shared by `tests/calibrate.rs` and `benches/calibrate.rs`.
#![allow(dead_code, clippy::unwrap_used)]

use replay::engine::{ReplaySettings, replay_tandem};
use replay::params::TandemParams;

pub const FS: f64 = 1000.0;

/// Seeded uniform noise with standard deviation `std`.
pub fn noise(n: usize, seed: u64, std: f64) -> Vec<f64> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| (rng.random::<f64>() - 0.5) * std * 12f64.sqrt())
        .collect()
}

/// Time and a 0.5-15 Hz multisine (0.1 Hz apart, seeded phases) of `rms` rad RMS.
pub fn excitation(n: usize, rms: f64) -> (Vec<f64>, Vec<f64>) {
    let t: Vec<f64> = (0..n).map(|i| i as f64 / FS).collect();
    let freqs: Vec<f64> = (1..=145).map(|k| 0.4 + 0.1 * k as f64).collect();
    let phases = noise(freqs.len(), 3, 1.0);
    let amp = rms * (2.0 / freqs.len() as f64).sqrt();
    let x = t
        .iter()
        .map(|t| {
            freqs
                .iter()
                .zip(&phases)
                .map(|(f, p)| amp * (2.0 * std::f64::consts::PI * (f * t + p)).sin())
                .sum()
        })
        .collect();
    (t, x)
}

/// MODEL.md's set with H +8 %, k -7 %, b +15 %, k_c -10 %, k_k +12 %.
pub fn truth() -> TandemParams {
    let mut p = TandemParams::default();
    p.h_n_m_s *= 1.08;
    p.k_n_m_per_rad *= 0.93;
    p.b_n_m_s_per_rad *= 1.15;
    p.k_c_n_m_per_rad *= 0.9;
    p.k_k_n_m_per_rad *= 1.12;
    p
}

/// `secs` of the truth rig at 0.01 rad RMS: base, frame and precession angles as measured
/// (noise 2e-5, 2e-5 and 1e-5 rad).
pub fn measured(secs: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = (secs * FS) as usize;
    let (t, x) = excitation(n, 0.01);
    let sim = replay_tandem(&truth(), &ReplaySettings::default(), &t, &x).unwrap();
    let with = |v: &[f64], seed, std| {
        v.iter()
            .zip(noise(n, seed, std))
            .map(|(a, b)| a + b)
            .collect::<Vec<f64>>()
    };
    (
        with(&x, 11, 2e-5),
        with(&sim.frame_angle_rad, 12, 2e-5),
        with(&sim.precession_angle_rad, 13, 1e-5),
    )
}
