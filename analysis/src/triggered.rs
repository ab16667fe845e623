//! Transmission functions over the captures of a triggered recording (`acquire --trigger`,
//! `analyze frf --segments triggered`): one segment per capture, from its pre-trigger start to
//! its post-trigger end, averaged across captures.
//!
//! The window is the exponential one of ring-down (impact) testing, `w(t) = exp(-(t - t0)/tau)`
//! from the capture's start `t0`, on the response **and on the input alike**. With the same
//! window on both, each transform is the Laplace transform of the (baseline-removed) signal at
//! `s = j omega + 1/tau`, so for a system at rest at `t0` whose response has decayed within the
//! capture the ratio is exactly the transfer function there: `H1(omega) = H(j omega + sigma)`,
//! `sigma = 1/tau`. A force window on the input only would mix `H` at two different `s`. The
//! window so adds the damping `sigma` [1/s] to every mode: a mode fitted to `H1` decays at
//! `sigma_fit`, and its own decay rate is `sigma_fit - sigma` (`zeta omega_n` less `1/tau`).
//!
//! Each capture's baseline (the mean of its pre-trigger samples; without a pre-trigger, none)
//! is taken off input and output first: the system's rest before the trigger is the zero the
//! transform needs, as after a step down from a held level.
//!
//! "Exactly" holds when input and output have both decayed within the capture. A tap's do; a
//! step's input never does, and the capture's end truncates it: the error is of the order of
//! the window's last value, `exp(-T/tau)` (1.8 % with the default tau = T/4).

use std::f64::consts::PI;

use crate::error::{AnalysisError, Result};
use crate::spectral::C64;

/// H1, H2 and coherence across captures, on the capture's DFT grid.
#[derive(Debug, Clone)]
pub struct TriggeredFrf {
    pub f_hz: Vec<f64>,
    pub h1: Vec<C64>,
    pub h2: Vec<C64>,
    pub coherence: Vec<f64>,
    /// Captures averaged.
    pub captures: usize,
    /// The window's time constant [s] and the damping it adds, sigma = 1/tau [1/s].
    pub tau_s: f64,
    pub sigma_per_s: f64,
}

/// The exponentially windowed transforms `sum_n w_n (v_n - v0) exp(-j 2 pi k n / N)` of one
/// capture, `v0` its baseline: the mean of its `pre` samples before the trigger, the rest the
/// rig was at; without a pre-trigger there is no rest to take, and nothing is taken (`v0` = 0:
/// the values must then be deviations from rest themselves).
fn transform(
    v: &[f64],
    pre: usize,
    fs_hz: f64,
    tau_s: f64,
    fft: &dyn realfft::RealToComplex<f64>,
) -> Result<Vec<C64>> {
    let base = if pre > 0 {
        v[..pre].iter().sum::<f64>() / pre as f64
    } else {
        0.0
    };
    let mut buf: Vec<f64> = v
        .iter()
        .enumerate()
        .map(|(n, &x)| (x - base) * (-(n as f64) / (fs_hz * tau_s)).exp())
        .collect();
    let mut out = fft.make_output_vec();
    fft.process(&mut buf, &mut out)
        .map_err(|e| AnalysisError::BadSetting {
            name: "segments",
            reason: format!("transform of a capture: {e}"),
        })?;
    Ok(out)
}

/// `input -> output` over `captures` (each an (input, output) pair of one capture, all of one
/// length, `pre` of them before the trigger sample) at `fs_hz`, windowed with `tau_s`.
pub fn triggered_frf(
    captures: &[(&[f64], &[f64])],
    pre: usize,
    fs_hz: f64,
    tau_s: f64,
) -> Result<TriggeredFrf> {
    let bad = |reason: String| AnalysisError::BadSetting {
        name: "exp-window",
        reason,
    };
    if !(tau_s.is_finite() && tau_s > 0.0) {
        return Err(bad(format!("{tau_s} s (a time constant > 0)")));
    }
    let Some(&(x0, _)) = captures.first() else {
        return Err(AnalysisError::BadSetting {
            name: "segments",
            reason: "no whole capture to average".into(),
        });
    };
    let n = x0.len();
    if n < 2 || captures.iter().any(|(x, y)| x.len() != n || y.len() != n) {
        return Err(AnalysisError::BadSetting {
            name: "segments",
            reason: format!("captures of {n} samples, or of lengths that differ"),
        });
    }
    let fft = realfft::RealFftPlanner::<f64>::new().plan_fft_forward(n);
    let bins = n / 2 + 1;
    let (mut sxx, mut syy, mut sxy) = (vec![0.0; bins], vec![0.0; bins], vec![C64::new(0.0, 0.0); bins]);
    for (x, y) in captures {
        let (fx, fy) = (
            transform(x, pre, fs_hz, tau_s, fft.as_ref())?,
            transform(y, pre, fs_hz, tau_s, fft.as_ref())?,
        );
        for k in 0..bins {
            sxx[k] += fx[k].norm_sqr();
            syy[k] += fy[k].norm_sqr();
            sxy[k] += fx[k].conj() * fy[k];
        }
    }
    let nan = C64::new(f64::NAN, f64::NAN);
    let h1 = (0..bins)
        .map(|k| if sxx[k] > 0.0 { sxy[k] / sxx[k] } else { nan })
        .collect();
    // H2 = Syy / Syx, Syx = conj(Sxy).
    let h2 = (0..bins)
        .map(|k| {
            if sxy[k].norm() > 0.0 {
                sxy[k].conj().inv() * syy[k]
            } else {
                nan
            }
        })
        .collect();
    let coherence = (0..bins)
        .map(|k| {
            let d = sxx[k] * syy[k];
            if d > 0.0 { sxy[k].norm_sqr() / d } else { f64::NAN }
        })
        .collect();
    Ok(TriggeredFrf {
        f_hz: (0..bins).map(|k| k as f64 * fs_hz / n as f64).collect(),
        h1,
        h2,
        coherence,
        captures: captures.len(),
        tau_s,
        sigma_per_s: 1.0 / tau_s,
    })
}

/// `s = j 2 pi f + sigma`: where the windowed estimate samples the transfer function.
pub fn shifted_s(f_hz: f64, sigma_per_s: f64) -> C64 {
    C64::new(sigma_per_s, 2.0 * PI * f_hz)
}

#[cfg(feature = "cli")]
#[path = "triggered_cli.rs"]
pub mod cli;

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A first-order system y' = -a y + a x, driven by a short pulse from rest: the windowed
    /// H1 is a / (s + a) at s = j omega + 1/tau (its discrete form, in the limit of a fine step).
    #[test]
    fn the_window_shifts_a_first_order_system_by_sigma() {
        let (fs, a, n): (f64, f64, usize) = (2000.0, 20.0, 8000);
        let dt = 1.0 / fs;
        let x: Vec<f64> = (0..n)
            .map(|i| if (100..110).contains(&i) { 1.0 } else { 0.0 })
            .collect();
        // Exact discretization of y' = -a y + a x for x held over each step (zero-order hold).
        let mut y = vec![0.0; n];
        let e = (-a * dt).exp();
        for i in 1..n {
            y[i] = e * y[i - 1] + (1.0 - e) * x[i - 1];
        }
        let tau = 0.5;
        let r = triggered_frf(&[(&x, &y)], 100, fs, tau).unwrap();
        for (k, &f) in r.f_hz.iter().enumerate().take(200).skip(1) {
            // The zero-order hold's discrete transfer function, in z = exp(s dt).
            let z = (shifted_s(f, 1.0 / tau) * dt).exp();
            let want = C64::new(1.0 - e, 0.0) / (z - e);
            assert!(
                (r.h1[k] - want).norm() < 1e-6 * want.norm(),
                "{f} Hz: {} {}",
                r.h1[k],
                want
            );
            assert!((r.coherence[k] - 1.0).abs() < 1e-9);
        }
    }

    /// Three captures with independent output noise: H1, H2 and the coherence are the
    /// averages across captures, held to a plain DFT of the windowed, baseline-free samples.
    #[test]
    fn h1_h2_and_coherence_average_across_captures_as_their_definitions() {
        let (fs, n, pre, tau) = (500.0, 256usize, 32usize, 0.2);
        // A deterministic pseudo-noise (a linear congruential sequence), different per capture.
        let mut state: u64 = 12345;
        let mut noise = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let caps: Vec<(Vec<f64>, Vec<f64>)> = (0..3)
            .map(|c| {
                let x: Vec<f64> = (0..n)
                    .map(|i| {
                        0.3 + if (pre..pre + 5).contains(&i) {
                            1.0 + 0.2 * c as f64
                        } else {
                            0.0
                        }
                    })
                    .collect();
                let y: Vec<f64> = (0..n)
                    .map(|i| 0.5 * x[i] + if i > 0 { 0.25 * x[i - 1] } else { 0.0 } + 0.05 * noise())
                    .collect();
                (x, y)
            })
            .collect();
        let pairs: Vec<(&[f64], &[f64])> = caps.iter().map(|(x, y)| (&x[..], &y[..])).collect();
        let r = triggered_frf(&pairs, pre, fs, tau).unwrap();
        assert_eq!(r.captures, 3);
        let dft = |v: &[f64], k: usize| -> C64 {
            let base = v[..pre].iter().sum::<f64>() / pre as f64;
            v.iter().enumerate().fold(C64::new(0.0, 0.0), |acc, (i, &x)| {
                let w = (-(i as f64) / (fs * tau)).exp();
                acc + C64::from_polar((x - base) * w, -2.0 * PI * (k * i) as f64 / n as f64)
            })
        };
        let mut low = 0;
        for k in 1..n / 2 {
            let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, C64::new(0.0, 0.0));
            for (x, y) in &caps {
                let (fx, fy) = (dft(x, k), dft(y, k));
                sxx += fx.norm_sqr();
                syy += fy.norm_sqr();
                sxy += fx.conj() * fy;
            }
            let (h1, h2, coh) = (
                sxy / sxx,
                C64::new(syy, 0.0) / sxy.conj(),
                sxy.norm_sqr() / (sxx * syy),
            );
            assert!((r.h1[k] - h1).norm() <= 1e-9 * h1.norm(), "H1 at bin {k}");
            assert!((r.h2[k] - h2).norm() <= 1e-9 * h2.norm(), "H2 at bin {k}");
            assert!((r.coherence[k] - coh).abs() <= 1e-9, "coherence at bin {k}");
            // Noise makes H2 >= H1 in magnitude, and the coherence their ratio.
            assert!(h2.norm() >= h1.norm() * (1.0 - 1e-12));
            assert!((coh - h1.norm() / h2.norm()).abs() < 1e-9);
            low += usize::from(coh < 0.999);
        }
        assert!(
            low > 10,
            "the noise shows in the coherence: {low} bins below 0.999"
        );
    }
}
