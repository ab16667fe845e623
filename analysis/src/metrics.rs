//! Fit metrics between measurement and model, and pass/fail against tolerances.
//!
//! - NRMSE fit [%] as MATLAB's `compare` defines it: 100 (1 - ||y - y_model|| / ||y - mean(y)||),
//!   over the whole record (infinite prediction horizon: a pure simulation), with the model's own
//!   initial condition (the replay's, recorded in its provenance).
//! - Coherence-weighted FRF error over a band: sqrt(sum w |H_meas - H_model|^2 / sum w |H_model|^2)
//!   with w = gamma^2 / (1 - gamma^2) (the inverse relative variance of H1), bins below a coherence
//!   threshold left out, and gamma^2 capped at 0.9999 so one bin cannot take all the weight.
//! - Band transmissibility: mean and max |H| over a band; RMS attenuation rms(out) / rms(in).

use crate::error::{AnalysisError, Result};
use crate::spectral::C64;

/// MATLAB `compare` fit in percent.
pub fn nrmse_fit_percent(measured: &[f64], model: &[f64]) -> Result<f64> {
    if measured.len() != model.len() {
        return Err(AnalysisError::LengthMismatch {
            x: measured.len(),
            y: model.len(),
        });
    }
    if measured.is_empty() {
        return Err(AnalysisError::TooFewSamples { got: 0, nperseg: 1 });
    }
    let mean = measured.iter().sum::<f64>() / measured.len() as f64;
    let num = measured
        .iter()
        .zip(model)
        .map(|(y, m)| (y - m).powi(2))
        .sum::<f64>();
    let den = measured.iter().map(|y| (y - mean).powi(2)).sum::<f64>();
    fit_percent_of_sums(num, den)
}

/// [`nrmse_fit_percent`] from its two sums: of (y - y_model)^2 and of (y - mean(y))^2 (a
/// streamed record's, say).
pub fn fit_percent_of_sums(num_sq: f64, den_sq: f64) -> Result<f64> {
    let (num, den) = (num_sq.sqrt(), den_sq.sqrt());
    if den == 0.0 {
        return Err(AnalysisError::AllZero {
            channel: "measured signal (constant)".into(),
        });
    }
    Ok(100.0 * (1.0 - num / den))
}

pub fn rms(x: &[f64]) -> f64 {
    rms_of_sum(x.iter().map(|v| v * v).sum::<f64>(), x.len())
}

/// [`rms`] of `n` values whose squares sum to `sum_sq`.
pub fn rms_of_sum(sum_sq: f64, n: usize) -> f64 {
    if n == 0 { 0.0 } else { (sum_sq / n as f64).sqrt() }
}

/// rms(output) / rms(input) with the means removed.
pub fn rms_attenuation(input: &[f64], output: &[f64]) -> Result<f64> {
    let centred = |x: &[f64]| {
        let m = x.iter().sum::<f64>() / x.len().max(1) as f64;
        rms(&x.iter().map(|v| v - m).collect::<Vec<_>>())
    };
    attenuation_of(centred(input), centred(output))
}

/// [`rms_attenuation`] from the two centred RMS values.
pub fn attenuation_of(input_rms: f64, output_rms: f64) -> Result<f64> {
    let i = input_rms;
    if i == 0.0 {
        return Err(AnalysisError::AllZero {
            channel: "input".into(),
        });
    }
    Ok(output_rms / i)
}

/// A frequency band [lo, hi] in Hz: the shared vocabulary's.
pub use vocab::Band;

/// Parses "5-9" or "5-9Hz" as the `band` setting.
pub fn parse_band(text: &str) -> Result<Band> {
    Band::parse(text).map_err(|source| AnalysisError::BadValue { name: "band", source })
}

/// Mean and max |H| over the band, and the number of bins used.
pub fn band_transmissibility(f_hz: &[f64], h: &[C64], band: Band) -> Result<(f64, f64, usize)> {
    let vals: Vec<f64> = f_hz
        .iter()
        .zip(h)
        .filter(|(f, _)| band.contains(**f))
        .map(|(_, h)| h.norm())
        .collect();
    if vals.is_empty() {
        return Err(AnalysisError::BadSetting {
            name: "band",
            reason: format!("no frequency bin in {}-{} Hz", band.lo_hz, band.hi_hz),
        });
    }
    let mean = vals.iter().sum::<f64>() / vals.len() as f64;
    Ok((mean, vals.iter().fold(0.0f64, |m, v| m.max(*v)), vals.len()))
}

/// Coherence-weighted relative FRF error over a band (see the module docs), and the bins used.
pub fn weighted_frf_error(
    f_hz: &[f64],
    measured: &[C64],
    model: &[C64],
    coherence: &[f64],
    band: Band,
    min_coherence: f64,
) -> Result<(f64, usize)> {
    let (mut num, mut den, mut used) = (0.0, 0.0, 0);
    for j in 0..f_hz
        .len()
        .min(measured.len())
        .min(model.len())
        .min(coherence.len())
    {
        let g2 = coherence[j];
        let coherent = g2.is_finite() && g2 >= min_coherence;
        if !band.contains(f_hz[j]) || !coherent || !measured[j].norm().is_finite() {
            continue;
        }
        let g2 = g2.min(0.9999);
        let w = g2 / (1.0 - g2);
        num += w * (measured[j] - model[j]).norm_sqr();
        den += w * model[j].norm_sqr();
        used += 1;
    }
    if used == 0 || den == 0.0 {
        return Err(AnalysisError::BadSetting {
            name: "band",
            reason: format!(
                "no bin in {}-{} Hz with coherence >= {min_coherence}: nothing to compare",
                band.lo_hz, band.hi_hz
            ),
        });
    }
    Ok(((num / den).sqrt(), used))
}

/// Tolerances for pass/fail, from a TOML `[tolerances]` table; absent ones are not checked.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tolerances {
    /// Band for the band checks, "LO-HI" in Hz (default 5-9).
    pub band_hz: Option<String>,
    pub max_band_transmissibility: Option<f64>,
    pub max_mean_band_transmissibility: Option<f64>,
    pub min_fit_percent: Option<f64>,
    pub max_frf_error: Option<f64>,
    pub min_coherence: Option<f64>,
    /// Largest normalized random error of the measured |H1| per band (Bendat & Piersol, a
    /// fraction of |H1|, one standard deviation): see [`crate::confidence`]. The confidence
    /// meter of `acquire` and `--until-confident` wait for it.
    pub max_h1_random_error: Option<f64>,
    /// The bands of `max_h1_random_error`, each "LO-HI" in Hz (default: `band_hz` alone).
    pub random_error_bands_hz: Option<Vec<String>>,
}

#[derive(Debug, Clone, PartialEq, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct TolerancesFile {
    tolerances: Tolerances,
}

impl Tolerances {
    pub fn parse(text: &str) -> Result<Self> {
        let f: TolerancesFile = toml::from_str(text).map_err(|e| AnalysisError::BadSetting {
            name: "tolerances",
            reason: e.message().to_owned(),
        })?;
        if let Some(b) = &f.tolerances.band_hz {
            parse_band(b)?;
        }
        if f.tolerances.random_error_bands_hz.is_some() && f.tolerances.max_h1_random_error.is_none() {
            return Err(AnalysisError::BadSetting {
                name: "random_error_bands_hz",
                reason: "given without max_h1_random_error".into(),
            });
        }
        crate::confidence::Target::of(&f.tolerances)?;
        Ok(f.tolerances)
    }
    /// The band of the band checks (default 5-9 Hz).
    pub fn band(&self) -> Result<Band> {
        parse_band(self.band_hz.as_deref().unwrap_or("5-9"))
    }
}

/// One verdict.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Check {
    pub name: String,
    pub value: f64,
    pub limit: f64,
    /// "<=" or ">="
    pub relation: &'static str,
    pub pass: bool,
}

impl Check {
    pub fn at_most(name: &str, value: f64, limit: f64) -> Self {
        Check {
            name: name.into(),
            value,
            limit,
            relation: "<=",
            pass: value <= limit,
        }
    }
    pub fn at_least(name: &str, value: f64, limit: f64) -> Self {
        Check {
            name: name.into(),
            value,
            limit,
            relation: ">=",
            pass: value >= limit,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_is_matlab_compare() {
        let y = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(nrmse_fit_percent(&y, &y).unwrap(), 100.0);
        // model = mean: 0 %
        assert!((nrmse_fit_percent(&y, &[2.5; 4]).unwrap()).abs() < 1e-12);
        // ||e|| = 1, ||y - mean|| = sqrt(5): 100 (1 - 1/sqrt 5)
        let m = [1.0, 2.0, 3.0, 5.0];
        assert!((nrmse_fit_percent(&y, &m).unwrap() - 100.0 * (1.0 - 1.0 / 5f64.sqrt())).abs() < 1e-12);
        assert!(nrmse_fit_percent(&[1.0; 3], &[1.0; 3]).is_err());
        assert!(nrmse_fit_percent(&y, &[1.0]).is_err());
    }

    #[test]
    fn weighted_error_and_band_values() {
        let f = [4.0, 5.0, 6.0, 7.0, 10.0];
        let model = [C64::new(1.0, 0.0); 5];
        let meas = [
            C64::new(9.0, 0.0),
            C64::new(1.1, 0.0),
            C64::new(1.0, 0.0),
            C64::new(1.0, 0.0),
            C64::new(5.0, 0.0),
        ];
        let coh = [0.99, 0.9, 0.9, 0.1, 0.99];
        let band = Band::parse("5-9Hz").unwrap();
        // only 5 and 6 Hz count (7 Hz below the coherence threshold): sqrt(0.01 / 2)
        let (e, used) = weighted_frf_error(&f, &meas, &model, &coh, band, 0.5).unwrap();
        assert_eq!(used, 2);
        assert!((e - (0.01f64 / 2.0).sqrt()).abs() < 1e-12, "{e}");
        let (mean, max, n) = band_transmissibility(&f, &meas, band).unwrap();
        assert_eq!((n, max), (3, 1.1));
        assert!((mean - 3.1 / 3.0).abs() < 1e-12);
        assert!(weighted_frf_error(&f, &meas, &model, &coh, Band::parse("20-30").unwrap(), 0.5).is_err());
        assert!(Band::parse("9-5").is_err() && Band::parse("five").is_err());
        let e = parse_band("five").unwrap_err();
        assert_eq!(
            datasets::error_line(&e),
            "invalid setting band: \"five\" is not LO-HI in Hz"
        );
    }

    #[test]
    fn tolerances_parse_and_reject_unknown_keys() {
        let t =
            Tolerances::parse("[tolerances]\nmax_band_transmissibility = 0.05\nband_hz = \"5-9\"\n").unwrap();
        assert_eq!(t.max_band_transmissibility, Some(0.05));
        assert!(
            Tolerances::parse("[tolerances]\nmax_band = 1\n")
                .unwrap_err()
                .to_string()
                .contains("max_band")
        );
        assert!(Check::at_most("x", 1.0, 2.0).pass && !Check::at_least("y", 1.0, 2.0).pass);
    }
}
