//! Transmission functions from cross spectra (H1, H2, Hv with coherence), equivalent degrees
//! of freedom of a Welch estimate, and confidence bands: chi-square for PSDs, the random-error
//! formulas of Bendat & Piersol (Random Data, 4th ed., 9.2) for |H| and its phase.

use statrs::distribution::{ChiSquared, ContinuousCDF, Normal};

use crate::error::{AnalysisError, Result};
use crate::spectral::{C64, CrossSpectra};

/// Base -> frame transmission estimates on the bins of the cross spectra.
#[derive(Debug, Clone, PartialEq)]
pub struct Frf {
    pub f_hz: Vec<f64>,
    /// H1 = Pxy / Pxx (unbiased by output noise).
    pub h1: Vec<C64>,
    /// H2 = Pyy / Pyx (unbiased by input noise).
    pub h2: Vec<C64>,
    /// Hv: magnitude the geometric mean of |H1| and |H2|, phase that of H1.
    pub hv: Vec<C64>,
    pub coherence: Vec<f64>,
    pub segments: usize,
    /// Equivalent degrees of freedom of each spectral estimate.
    pub edof: f64,
}

impl Frf {
    pub fn from_cross(c: &CrossSpectra, window: &[f64]) -> Self {
        let step = c.settings.nperseg - c.settings.noverlap();
        let coherence = c.coherence();
        let mut h1 = Vec::with_capacity(c.pxx.len());
        let mut h2 = Vec::with_capacity(c.pxx.len());
        let mut hv = Vec::with_capacity(c.pxx.len());
        for j in 0..c.pxx.len() {
            let a = if c.pxx[j] > 0.0 {
                c.pxy[j] / c.pxx[j]
            } else {
                C64::new(f64::NAN, f64::NAN)
            };
            let pyx = c.pxy[j].conj();
            let b = if pyx.norm() > 0.0 {
                C64::new(c.pyy[j], 0.0) / pyx
            } else {
                C64::new(f64::NAN, f64::NAN)
            };
            let v = if a.norm() > 0.0 {
                a * (b.norm() / a.norm()).sqrt()
            } else {
                a
            };
            h1.push(a);
            h2.push(b);
            hv.push(v);
        }
        Frf {
            f_hz: c.f_hz.clone(),
            h1,
            h2,
            hv,
            coherence,
            segments: c.segments,
            edof: runs_dof(window, step, &c.runs, c.segments),
        }
    }

    /// |H1| in dB.
    pub fn h1_db(&self) -> Vec<f64> {
        self.h1.iter().map(|h| 20.0 * h.norm().log10()).collect()
    }

    /// Unwrapped phase of H1 [rad].
    pub fn h1_phase_unwrapped(&self) -> Vec<f64> {
        unwrap(&self.h1.iter().map(|h| h.arg()).collect::<Vec<_>>())
    }
}

/// Equivalent degrees of freedom of a Welch estimate with K segments of window `w` every
/// `step` samples (Percival & Walden 1993, eq. 292b): 2K / (1 + 2 sum_m (1 - m/K) rho(m)^2).
pub fn equivalent_dof(w: &[f64], step: usize, k: usize) -> f64 {
    let energy: f64 = w.iter().map(|v| v * v).sum();
    let mut sum = 0.0;
    for m in 1..k {
        let shift = m * step;
        if shift >= w.len() {
            break;
        }
        let rho: f64 = w[..w.len() - shift]
            .iter()
            .zip(&w[shift..])
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / energy;
        sum += (1.0 - m as f64 / k as f64) * rho * rho;
    }
    2.0 * k as f64 / (1.0 + 2.0 * sum)
}

/// The equivalent degrees of freedom of segments laid as independent contiguous `runs` (their
/// segment counts; a gated estimate's pieces): [`equivalent_dof`] of each run, summed (no
/// segment of one run overlaps one of another). Without runs, `segments` as one run.
pub fn runs_dof(w: &[f64], step: usize, runs: &[usize], segments: usize) -> f64 {
    if runs.is_empty() {
        return equivalent_dof(w, step, segments);
    }
    runs.iter().map(|&k| equivalent_dof(w, step, k)).sum()
}

fn check_level(level: f64) -> Result<()> {
    if level > 0.0 && level < 1.0 {
        Ok(())
    } else {
        Err(AnalysisError::BadSetting {
            name: "confidence level",
            reason: format!("{level} must lie in (0, 1)"),
        })
    }
}

/// Two-sided chi-square confidence band of a PSD with `edof` degrees of freedom:
/// [nu P / chi2(1 - a/2), nu P / chi2(a/2)] with a = 1 - level.
pub fn psd_band(p: &[f64], edof: f64, level: f64) -> Result<(Vec<f64>, Vec<f64>)> {
    check_level(level)?;
    let chi = ChiSquared::new(edof).map_err(|e| AnalysisError::BadSetting {
        name: "degrees of freedom",
        reason: e.to_string(),
    })?;
    let a = 1.0 - level;
    let (lo_q, hi_q) = (chi.inverse_cdf(1.0 - a / 2.0), chi.inverse_cdf(a / 2.0));
    Ok((
        p.iter().map(|v| edof * v / lo_q).collect(),
        p.iter().map(|v| edof * v / hi_q).collect(),
    ))
}

/// Confidence band of |H| and the phase's half-width [rad], from the normalized random error
/// eps = sqrt(1 - gamma^2) / (|gamma| sqrt(2 n_d)) with n_d = edof / 2 averages.
pub fn frf_band(
    h: &[C64],
    coherence: &[f64],
    edof: f64,
    level: f64,
) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    check_level(level)?;
    let z = Normal::new(0.0, 1.0)
        .map_err(|e| AnalysisError::BadSetting {
            name: "normal",
            reason: e.to_string(),
        })?
        .inverse_cdf(0.5 + level / 2.0);
    let nd = edof / 2.0;
    let mut lo = Vec::with_capacity(h.len());
    let mut hi = Vec::with_capacity(h.len());
    let mut phase = Vec::with_capacity(h.len());
    for (hj, &g2) in h.iter().zip(coherence) {
        let eps = if g2 > 0.0 {
            ((1.0 - g2).max(0.0) / g2).sqrt() / (2.0 * nd).sqrt()
        } else {
            f64::INFINITY
        };
        let m = hj.norm();
        lo.push((m * (1.0 - z * eps)).max(0.0));
        hi.push(m * (1.0 + z * eps));
        phase.push((z * eps).min(std::f64::consts::PI));
    }
    Ok((lo, hi, phase))
}

/// numpy.unwrap: remove jumps larger than pi.
pub fn unwrap(phase: &[f64]) -> Vec<f64> {
    let tau = 2.0 * std::f64::consts::PI;
    let mut out = Vec::with_capacity(phase.len());
    let mut offset = 0.0;
    for (i, &p) in phase.iter().enumerate() {
        if i > 0 {
            let d = p - phase[i - 1];
            if d > std::f64::consts::PI {
                offset -= tau * ((d + std::f64::consts::PI) / tau).floor();
            } else if d < -std::f64::consts::PI {
                offset += tau * ((-d + std::f64::consts::PI) / tau).floor();
            }
        }
        out.push(p + offset);
    }
    out
}

/// The phase of `h` [rad] at the bins whose coherence is at least `min`, unwrapped across
/// those bins only; NaN at the others (an incoherent bin's phase is noise, and unwrapping
/// through it runs the curve off by whole turns). The whole is then moved by whole turns so
/// that its first coherent bin lies nearest `reference` there (the model's phase, say).
pub fn phase_where_coherent(h: &[C64], coherence: &[f64], min: f64, reference: Option<&[f64]>) -> Vec<f64> {
    let tau = 2.0 * std::f64::consts::PI;
    let mut out = vec![f64::NAN; h.len()];
    let coherent: Vec<usize> = (0..h.len().min(coherence.len()))
        .filter(|&i| coherence[i] >= min && h[i].norm().is_finite())
        .collect();
    let wrapped: Vec<f64> = coherent.iter().map(|&i| h[i].arg()).collect();
    let unwrapped = unwrap(&wrapped);
    let shift = match (coherent.first(), unwrapped.first(), reference) {
        (Some(&i), Some(&p), Some(r)) if r.get(i).is_some_and(|v| v.is_finite()) => {
            tau * ((r[i] - p) / tau).round()
        }
        _ => 0.0,
    };
    for (&i, p) in coherent.iter().zip(unwrapped) {
        out[i] = p + shift;
    }
    out
}

/// The band the input excites: from the first to the last bin (bin 0 left out) whose PSD is
/// within `below_peak_db` dB of the largest; `None` when no bin has power.
pub fn excited_range(f_hz: &[f64], psd: &[f64], below_peak_db: f64) -> Option<(f64, f64)> {
    let n = f_hz.len().min(psd.len());
    let peak = (1..n)
        .map(|i| psd[i])
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    if peak <= 0.0 {
        return None;
    }
    let floor = peak * 10f64.powf(-below_peak_db / 10.0);
    let first = (1..n).find(|&i| psd[i] >= floor)?;
    let last = (1..n).rev().find(|&i| psd[i] >= floor)?;
    Some((f_hz[first], f_hz[last]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phase_is_unwrapped_across_coherent_bins_only_and_set_beside_the_reference() {
        // A delay: phase -2 pi f tau, many turns over the bins; bins 3..6 incoherent noise.
        let tau = 0.11;
        let f: Vec<f64> = (0..40).map(|i| i as f64).collect();
        let truth: Vec<f64> = f.iter().map(|f| -2.0 * std::f64::consts::PI * f * tau).collect();
        let mut h: Vec<C64> = truth.iter().map(|p| C64::from_polar(1.0, *p)).collect();
        let mut coh = vec![0.9; 40];
        for i in 3..6 {
            coh[i] = 0.1;
            h[i] = C64::new(-1.0, 1e-9 * i as f64);
        }
        coh[0] = 0.0;
        let p = phase_where_coherent(&h, &coh, 0.5, Some(&truth));
        for i in 0..40 {
            if coh[i] < 0.5 {
                assert!(p[i].is_nan(), "bin {i}");
            } else {
                assert!(
                    (p[i] - truth[i]).abs() < 1e-9,
                    "bin {i}: {} vs {}",
                    p[i],
                    truth[i]
                );
            }
        }
        // Without a reference it starts from the first coherent bin's wrapped value.
        let p = phase_where_coherent(&h, &coh, 0.5, None);
        let wrapped1 = h[1].arg();
        assert!((p[1] - wrapped1).abs() < 1e-12);
        assert!((p[39] - p[1] - (truth[39] - truth[1])).abs() < 1e-9);
    }

    #[test]
    fn the_excited_range_is_where_the_psd_is_within_the_given_decibels_of_its_peak() {
        let f: Vec<f64> = (0..100).map(|i| i as f64 * 0.5).collect();
        let psd: Vec<f64> = f
            .iter()
            .map(|&f| if (1.0..=15.0).contains(&f) { 1.0 } else { 1e-4 })
            .collect();
        assert_eq!(excited_range(&f, &psd, 20.0), Some((1.0, 15.0)));
        // bin 0 (the mean) never counts, however large
        let mut dc = psd.clone();
        dc[0] = 1e9;
        assert_eq!(excited_range(&f, &dc, 20.0), Some((1.0, 15.0)));
        assert_eq!(excited_range(&f, &vec![0.0; 100], 20.0), None);
    }
    use crate::window::WindowKind;

    #[test]
    fn edof_of_hann_at_half_overlap() {
        // Percival & Walden: for Hann at 50 % overlap and many segments, nu ~ 2K / 1.056 (Welch 1967: 1.89 K... per K)
        let w = WindowKind::Hann.make(1024, false);
        let nu = equivalent_dof(&w, 512, 1000);
        let ratio = nu / 1000.0;
        assert!((ratio - 1.89).abs() < 0.01, "{ratio}");
        // no overlap: exactly 2K
        assert!((equivalent_dof(&w, 1024, 10) - 20.0).abs() < 1e-12);
    }

    #[test]
    fn chi_square_band_brackets_the_estimate() {
        let (lo, hi) = psd_band(&[1.0], 20.0, 0.95).unwrap();
        // chi2(20): 0.025 and 0.975 quantiles 9.591 and 34.170
        assert!(
            (lo[0] - 20.0 / 34.170).abs() < 1e-3 && (hi[0] - 20.0 / 9.591).abs() < 1e-3,
            "{lo:?} {hi:?}"
        );
        assert!(psd_band(&[1.0], 20.0, 1.5).is_err());
    }

    #[test]
    fn unwrap_matches_numpy_semantics() {
        let p = [3.0, -3.0, 3.1, -3.1];
        let u = unwrap(&p);
        let tau = 2.0 * std::f64::consts::PI;
        assert!((u[1] - (-3.0 + tau)).abs() < 1e-12);
        assert!((u[2] - 3.1).abs() < 1e-12 || (u[2] - (3.1)).abs() < 1e-12);
        assert!((u[3] - (-3.1 + tau)).abs() < 1e-12);
    }
}
