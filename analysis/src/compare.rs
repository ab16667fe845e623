//! Many runs of one transmission side by side: the mean |H1| over each band with its interval,
//! and per band whether a run differs from the first (the reference) beyond their combined
//! uncertainty. Pure: transmission estimates in, band statistics out. With the `cli` feature,
//! [`gather`], [`build`] and [`write`] make `analyze compare`'s files.
//!
//! The test ([`TEST_NAME`], its assumptions in [`ASSUMPTIONS`]): on ln(mean |H1| over the band),
//! z = (ln b - ln a) / sqrt(s_a^2 + s_b^2), two-sided, Bonferroni-corrected over the bands x
//! pairs tested. s is the standard error of ln(band mean), from the Bendat & Piersol random
//! error of |H1| per bin, eps = sqrt(1 - g^2) / (|g| sqrt(2 n_d)), with n_d = EDOF / 2: the
//! H1 error of one segment is X* N / |X|^2, and the products X* N of overlapping segments are
//! correlated exactly as the periodograms are (|rho|^2 for Gaussian data), so overlapped
//! segments count as the PSD's equivalent degrees of freedom do (Percival & Walden 292b), not
//! as their number. Neighbouring bins of a windowed estimate are correlated: the errors of bins
//! m apart correlate as r(m) = sum_s (1 - |s|/K) |C(s, m)|^2 / sum_s (1 - |s|/K) |C(s, 0)|^2,
//! C(s, m) the nfft-point DFT at bin m of w(n) w(n + s step) / sum w^2 ([`bin_correlation`]);
//! var(ln band mean) = sum_j sum_l a_j a_l r(j - l), a_j = |H1_j| eps_j / sum |H1|. (Counting
//! independent bins as band width / ENBW instead under-predicts the scatter by 5-15 % for
//! Hann at half overlap: Hann's bins correlate over sum |C(0,m)|^2 = 1.94 bins, not 1.5.)

use statrs::distribution::{ContinuousCDF, Normal};

use crate::error::{AnalysisError, Result};
use crate::frf::Frf;
use crate::metrics::{Band, parse_band};

#[cfg(feature = "cli")]
mod files;
#[cfg(feature = "cli")]
mod plots;
#[cfg(feature = "cli")]
mod run;
#[cfg(feature = "cli")]
pub use files::{build, outputs, write};
#[cfg(feature = "cli")]
pub use run::{CompareData, CompareJob, RunData, gather};

/// The default bands: octaves 1-2, 2-4, 4-8 and 8-16 Hz.
pub const DEFAULT_BANDS: &str = "1-2,2-4,4-8,8-16";

/// The difference test's name, as every output states it.
pub const TEST_NAME: &str = "two-sided z test on ln(band mean |H1|) against the reference run, \
Bonferroni-corrected over bands x pairs; s from the Bendat & Piersol random error of |H1| \
(n_d = EDOF/2), neighbouring bins' correlation from the window";

/// The test's assumptions, as every output states them.
pub const ASSUMPTIONS: [&str; 5] = [
    "the runs are independent records (different excitation and noise realizations)",
    "input and output are jointly stationary and Gaussian over each run",
    "Welch estimates with mean averaging; the output noise is uncorrelated with the input (H1 unbiased)",
    "the random-error formula is a first-order approximation: good for eps <= 0.2 per bin and n_d >= 16 \
(checked against the scatter over 48 seeds at coherence 0.35-0.94); where the coherence deficit 1 - g^2 is mostly \
the window's resolution bias (coherence above ~0.97 on a resonance only a few bins wide), s is overstated and the \
test conservative",
    "the reference is the first run; a run of the same truth is flagged in some band at most ~(1 - level) of the \
time as a family (Bonferroni: conservative when the bands overlap or correlate)",
];

/// The bands of `text`: comma-separated `LO-HI` in Hz.
pub fn parse_bands(text: &str) -> Result<Vec<Band>> {
    let bands = text
        .split(',')
        .filter(|t| !t.trim().is_empty())
        .map(parse_band)
        .collect::<Result<Vec<_>>>()?;
    if bands.is_empty() {
        return Err(AnalysisError::BadSetting {
            name: "bands",
            reason: format!("{text:?} names no band"),
        });
    }
    Ok(bands)
}

/// Correlation r(m), m = 0..=max_lag bins, of the random errors of H1 at bins m apart, for a
/// Welch estimate with window `w`, a new segment every `step` samples, `segments` of them and
/// an `nfft`-point FFT (see the module docs); r(0) = 1.
pub fn bin_correlation(w: &[f64], step: usize, segments: usize, nfft: usize, max_lag: usize) -> Vec<f64> {
    let n = w.len();
    let energy: f64 = w.iter().map(|v| v * v).sum();
    let k = segments.max(1) as f64;
    let lags = max_lag.min(nfft / 2) + 1;
    let mut sum = vec![0.0; lags];
    let mut s = 0;
    while s * step.max(1) < n && s < segments.max(1) {
        let shift = s * step;
        let weight = if s == 0 { 1.0 } else { 2.0 * (1.0 - s as f64 / k) };
        for (m, total) in sum.iter_mut().enumerate() {
            let (mut re, mut im) = (0.0, 0.0);
            for i in 0..n - shift {
                let v = w[i] * w[i + shift];
                let phase = -2.0 * std::f64::consts::PI * ((m * i) % nfft) as f64 / nfft as f64;
                re += v * phase.cos();
                im += v * phase.sin();
            }
            *total += weight * (re * re + im * im) / (energy * energy);
        }
        if step == 0 {
            break;
        }
        s += 1;
    }
    let norm = sum[0];
    sum.iter()
        .map(|v| if norm > 0.0 { v / norm } else { 0.0 })
        .collect()
}

/// One run's |H1| over one band.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BandStat {
    pub band: Band,
    pub bins: usize,
    /// Mean of |H1| over the band's bins.
    pub mean_h1: f64,
    /// Standard error of ln(mean_h1).
    pub se_ln: f64,
    /// Interval of the mean at the confidence level: mean exp(-+ z se_ln).
    pub lo: f64,
    pub hi: f64,
    pub mean_coherence: f64,
    /// Largest per-bin random error eps of |H1| in the band.
    pub max_eps: f64,
    /// Within the approximation's range (max_eps <= 0.2, n_d >= 16).
    pub valid: bool,
}

/// A run against the reference over one band.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BandDifference {
    pub band: Band,
    /// mean |H1| of the run / that of the reference.
    pub ratio: f64,
    /// Simultaneous interval of the ratio (at the Bonferroni-corrected level).
    pub ratio_lo: f64,
    pub ratio_hi: f64,
    /// (ln run - ln reference) / sqrt(s_run^2 + s_ref^2).
    pub z: f64,
    /// Two-sided p-value of z (not corrected).
    pub p: f64,
    /// p < (1 - level) / (bands x pairs).
    pub differs: bool,
}

/// Every run's band statistics and each run against the first.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BandComparison {
    pub level: f64,
    /// bands x pairs tested.
    pub tests: usize,
    /// Per-test significance (1 - level) / tests.
    pub alpha_each: f64,
    /// |z| above which a band differs.
    pub z_critical: f64,
    /// Per run, per band.
    pub runs: Vec<Vec<BandStat>>,
    /// Per run after the first, per band.
    pub differences: Vec<Vec<BandDifference>>,
}

impl BandComparison {
    pub fn any_differs(&self) -> bool {
        self.differences.iter().flatten().any(|d| d.differs)
    }
}

fn normal() -> Result<Normal> {
    Normal::new(0.0, 1.0).map_err(|e| AnalysisError::BadSetting {
        name: "normal",
        reason: e.to_string(),
    })
}

fn check_level(level: f64) -> Result<()> {
    if level > 0.0 && level < 1.0 {
        return Ok(());
    }
    Err(AnalysisError::BadSetting {
        name: "confidence level",
        reason: format!("{level} must lie in (0, 1)"),
    })
}

/// The bins of `band` on `f_hz` (an error naming the band if it has none or reaches above
/// `nyquist_hz`).
pub fn band_bins(f_hz: &[f64], band: Band, nyquist_hz: f64) -> Result<Vec<usize>> {
    if band.hi_hz > nyquist_hz {
        return Err(AnalysisError::BadSetting {
            name: "bands",
            reason: format!("band {band} Hz reaches above the Nyquist frequency {nyquist_hz} Hz"),
        });
    }
    // Neither the mean (bin 0) nor the Nyquist bin: H1's random error does not hold there.
    let bins: Vec<usize> = (1..f_hz.len())
        .filter(|&j| band.contains(f_hz[j]) && f_hz[j] < nyquist_hz)
        .collect();
    if bins.is_empty() {
        return Err(AnalysisError::BadSetting {
            name: "bands",
            reason: format!("band {band} Hz holds no frequency bin (resolution too coarse?)"),
        });
    }
    Ok(bins)
}

/// One run's statistic over `bins` (see the module docs); `r` from [`bin_correlation`].
pub fn band_stat(frf: &Frf, band: Band, bins: &[usize], r: &[f64], level: f64) -> Result<BandStat> {
    check_level(level)?;
    let nd = frf.edof / 2.0;
    let mags: Vec<f64> = bins.iter().map(|&j| frf.h1[j].norm()).collect();
    if let Some(k) = mags.iter().position(|m| !m.is_finite()) {
        return Err(AnalysisError::BadSetting {
            name: "bands",
            reason: format!(
                "band {band} Hz: |H1| is undefined at {} Hz (no input power there)",
                frf.f_hz[bins[k]]
            ),
        });
    }
    let eps: Vec<f64> = bins
        .iter()
        .map(|&j| {
            let g2 = frf.coherence[j];
            if g2 > 0.0 {
                ((1.0 - g2).max(0.0) / g2).sqrt() / (2.0 * nd).sqrt()
            } else {
                f64::INFINITY
            }
        })
        .collect();
    let total: f64 = mags.iter().sum();
    let a: Vec<f64> = mags.iter().zip(&eps).map(|(m, e)| m * e / total).collect();
    let mut var = 0.0;
    for (i, ai) in a.iter().enumerate() {
        for (l, al) in a.iter().enumerate() {
            let lag = i.abs_diff(l);
            let rho = r.get(lag).copied().unwrap_or(0.0);
            if rho != 0.0 {
                var += ai * al * rho;
            }
        }
    }
    let se = var.sqrt();
    let mean = total / bins.len() as f64;
    let zq = normal()?.inverse_cdf(0.5 + level / 2.0);
    let max_eps = eps.iter().fold(0.0f64, |m, e| m.max(*e));
    Ok(BandStat {
        band,
        bins: bins.len(),
        mean_h1: mean,
        se_ln: se,
        lo: mean * (-zq * se).exp(),
        hi: mean * (zq * se).exp(),
        mean_coherence: bins.iter().map(|&j| frf.coherence[j]).sum::<f64>() / bins.len() as f64,
        max_eps,
        valid: max_eps <= 0.2 && nd >= 16.0,
    })
}

/// The runs' band statistics and each run after the first against it. The runs share one
/// frequency grid (the caller checks); `window`, `step` and `nfft` are their Welch settings.
pub fn compare_bands(
    runs: &[&Frf],
    window: &[f64],
    step: usize,
    nfft: usize,
    nyquist_hz: f64,
    bands: &[Band],
    level: f64,
) -> Result<BandComparison> {
    check_level(level)?;
    let Some(first) = runs.first() else {
        return Err(AnalysisError::BadSetting {
            name: "runs",
            reason: "no run to compare".into(),
        });
    };
    if let Some(other) = runs.iter().find(|f| {
        f.f_hz.len() != first.f_hz.len()
            || f.h1.len() != first.h1.len()
            || f.coherence.len() != first.coherence.len()
    }) {
        return Err(AnalysisError::BadSetting {
            name: "runs",
            reason: format!(
                "the runs' spectra have {} and {} bins: compare needs one frequency grid",
                first.f_hz.len(),
                other.f_hz.len()
            ),
        });
    }
    let bins = bands
        .iter()
        .map(|b| band_bins(&first.f_hz, *b, nyquist_hz))
        .collect::<Result<Vec<_>>>()?;
    let widest = bins.iter().map(Vec::len).max().unwrap_or(1);
    let segments = runs.iter().map(|f| f.segments).min().unwrap_or(1);
    // Bins further apart than a few main-lobe widths do not correlate (r < 1e-3 for Hann at 3).
    let lobe = nfft.div_ceil(window.len().max(1));
    let r = bin_correlation(window, step, segments, nfft, widest.min(4 * lobe + 8));
    let stats = runs
        .iter()
        .map(|frf| {
            bands
                .iter()
                .zip(&bins)
                .map(|(b, j)| band_stat(frf, *b, j, &r, level))
                .collect::<Result<Vec<_>>>()
        })
        .collect::<Result<Vec<_>>>()?;
    let tests = (bands.len() * (runs.len() - 1)).max(1);
    let alpha_each = (1.0 - level) / tests as f64;
    let n = normal()?;
    let z_critical = n.inverse_cdf(1.0 - alpha_each / 2.0);
    let differences = stats[1..]
        .iter()
        .map(|run| {
            run.iter()
                .zip(&stats[0])
                .map(|(b, a)| {
                    let d = b.mean_h1.ln() - a.mean_h1.ln();
                    let s = (a.se_ln.powi(2) + b.se_ln.powi(2)).sqrt();
                    let z = d / s;
                    // |z| infinite (no uncertainty, a difference): p = 0, it differs; NaN (no
                    // difference and no uncertainty): it does not.
                    let p = if z.is_nan() {
                        f64::NAN
                    } else if z.is_infinite() {
                        0.0
                    } else {
                        2.0 * (1.0 - n.cdf(z.abs()))
                    };
                    BandDifference {
                        band: a.band,
                        ratio: d.exp(),
                        ratio_lo: (d - z_critical * s).exp(),
                        ratio_hi: (d + z_critical * s).exp(),
                        z,
                        p,
                        differs: !z.is_nan() && z.abs() > z_critical,
                    }
                })
                .collect()
        })
        .collect();
    Ok(BandComparison {
        level,
        tests,
        alpha_each,
        z_critical,
        runs: stats,
        differences,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::window::WindowKind;

    #[test]
    fn hann_bin_correlation_is_analytic() {
        // One segment: r(m) = |DFT(w^2)(m)|^2 / (sum w^2)^2; periodic Hann: w^2 has DFT
        // 3N/8, -N/4, N/16 at bins 0, 1, 2: r = 1, 4/9, 1/36, 0.
        let w = WindowKind::Hann.make(256, false);
        let r = bin_correlation(&w, 128, 1, 256, 3);
        let want = [1.0, 4.0 / 9.0, 1.0 / 36.0, 0.0];
        for (g, e) in r.iter().zip(want) {
            assert!((g - e).abs() < 1e-12, "{r:?}");
        }
        // Boxcar without overlap: bins independent.
        let r = bin_correlation(&[1.0; 64], 64, 10, 64, 2);
        assert!((r[1]).abs() < 1e-12 && (r[2]).abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn bands_parse_and_name_the_bad_one() {
        assert_eq!(parse_bands(DEFAULT_BANDS).unwrap().len(), 4);
        assert!(parse_bands("").is_err() && parse_bands("1-2,x").is_err());
        let f: Vec<f64> = (0..11).map(|i| i as f64).collect();
        let e = band_bins(&f, Band::parse("2.2-2.8").unwrap(), 10.0).unwrap_err();
        assert!(
            e.to_string().contains("band 2.2-2.8 Hz holds no frequency bin"),
            "{e}"
        );
        let e = band_bins(&f, Band::parse("8-16").unwrap(), 10.0).unwrap_err();
        assert!(
            e.to_string().contains("band 8-16 Hz reaches above the Nyquist"),
            "{e}"
        );
    }
}
