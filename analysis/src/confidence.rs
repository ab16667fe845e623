//! The confidence meter: how precise the measured |H1| is, band by band, and how long a run
//! must go on until it is as precise as the tolerances ask. Pure: spectra in, numbers out.
//!
//! - **Per bin**, Bendat & Piersol's normalized random error of |H1| (Random Data, 4th ed.,
//!   9.2): ε = √(1 − γ²) / (|γ| √(2 n_d)), with n_d = edof / 2 the Welch estimate's equivalent
//!   number of averages, corrected for the overlap of its segments
//!   ([`crate::frf::equivalent_dof`]): the same n_d as the report's confidence bands
//!   ([`crate::frf::frf_band`]), so that the meter and the report say the same.
//! - **Per band**: the RMS of ε over the band's coherent bins (γ² ≥ `min_coherence`, the bins
//!   the FRF error uses too). The band meets its tolerance when its mean coherence (over all
//!   its bins) is at least `min_coherence`, it has a coherent bin, and its ε is at most
//!   `max_h1_random_error`, and the estimate has at least [`MIN_SEGMENTS`] averages: the
//!   coherence of few averages is biased towards 1 (of one segment it is 1 exactly, and ε 0).
//!   The 95 % band of |H1| is ±1.96 ε (normal approximation).
//! - **Prediction**: at fixed coherence ε ∝ 1/√n_d, so the band needs n_d (ε / ε_max)²
//!   averages; the segments K that give them are the least K whose `equivalent_dof / 2`
//!   reaches that, and the data they take (K − 1) hop + nperseg samples. The assumption is the
//!   coherence: it is taken as it is now (an estimate from few averages scatters, and is
//!   biased up by about (1 − γ²)² / n_d). A band below its coherence limit has no prediction:
//!   more averages do not raise the coherence.

use crate::error::{AnalysisError, Result};
use crate::frf::equivalent_dof;
use crate::metrics::{Band, Tolerances, parse_band};
use crate::spectral::{CrossSpectra, WelchSettings, WelchStream};

/// The fewest segments before a band can be met (and the least a prediction says).
pub const MIN_SEGMENTS: usize = 16;

/// The two-sided 95 % normal quantile: the half-width of the 95 % band of |H1| is `Z95 ε`.
pub const Z95: f64 = 1.959_963_984_540_054;

/// Bendat & Piersol's normalized random error of |H1| at coherence `g2` (γ²) with `nd`
/// averages; infinite where there is no coherence.
pub fn random_error(g2: f64, nd: f64) -> f64 {
    if g2 > 0.0 && nd > 0.0 {
        ((1.0 - g2).max(0.0) / g2).sqrt() / (2.0 * nd).sqrt()
    } else {
        f64::INFINITY
    }
}

/// What the random-error tolerance asks: a largest ε per band, a coherence limit, the bands.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Target {
    /// Largest normalized random error of |H1| (a fraction of |H1|, one standard deviation).
    pub max_error: f64,
    pub min_coherence: f64,
    pub bands: Vec<Band>,
}

impl Target {
    /// The target of `max_h1_random_error` in `tol` (`None` without it): the bands of
    /// `random_error_bands_hz`, else `band_hz`; the coherence limit `min_coherence`, else
    /// [`crate::validation::DEFAULT_MIN_COHERENCE`].
    pub fn of(tol: &Tolerances) -> Result<Option<Self>> {
        let Some(max_error) = tol.max_h1_random_error else {
            return Ok(None);
        };
        let bands = match &tol.random_error_bands_hz {
            Some(list) => list.iter().map(|b| parse_band(b)).collect::<Result<Vec<_>>>()?,
            None => vec![tol.band()?],
        };
        let t = Self {
            max_error,
            min_coherence: tol
                .min_coherence
                .unwrap_or(crate::validation::DEFAULT_MIN_COHERENCE),
            bands,
        };
        t.validate()?;
        Ok(Some(t))
    }

    pub fn validate(&self) -> Result<()> {
        if !(self.max_error.is_finite() && self.max_error > 0.0) {
            return Err(AnalysisError::BadSetting {
                name: "max_h1_random_error",
                reason: format!("{} must be a fraction of |H1| > 0", self.max_error),
            });
        }
        if !(self.min_coherence >= 0.0 && self.min_coherence < 1.0) {
            return Err(AnalysisError::BadSetting {
                name: "min_coherence",
                reason: format!("{} must lie in [0, 1)", self.min_coherence),
            });
        }
        if self.bands.is_empty() {
            return Err(AnalysisError::BadSetting {
                name: "random_error_bands_hz",
                reason: "no band given".into(),
            });
        }
        Ok(())
    }
}

/// One band's random error of |H1|.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BandError {
    pub band: Band,
    /// Bins in the band, and those with coherence >= the limit.
    pub bins: usize,
    pub coherent_bins: usize,
    /// Mean coherence over the band's bins.
    pub mean_coherence: f64,
    /// RMS of ε over the coherent bins (infinite without one).
    pub error: f64,
}

impl BandError {
    /// The band's coherence is at its limit: mean coherence >= `min_coherence`, and a coherent bin.
    pub fn coherent(&self, min_coherence: f64) -> bool {
        self.coherent_bins > 0 && self.mean_coherence >= min_coherence
    }
    /// The half-width of the 95 % band of |H1| (a fraction of |H1|).
    pub fn half_width_95(&self) -> f64 {
        Z95 * self.error
    }
}

/// The random error over `band` of an estimate with coherence `coherence` on bins `f_hz` and
/// `nd` averages; an error when no bin lies in the band.
pub fn band_error(
    f_hz: &[f64],
    coherence: &[f64],
    nd: f64,
    band: Band,
    min_coherence: f64,
) -> Result<BandError> {
    let (mut bins, mut coherent, mut sum_g2, mut sum_e2) = (0usize, 0usize, 0.0, 0.0);
    for (&f, &g2) in f_hz.iter().zip(coherence) {
        if !band.contains(f) {
            continue;
        }
        bins += 1;
        let g2 = if g2.is_finite() { g2 } else { 0.0 };
        sum_g2 += g2;
        if g2 >= min_coherence && g2 > 0.0 {
            coherent += 1;
            sum_e2 += random_error(g2, nd).powi(2);
        }
    }
    if bins == 0 {
        return Err(AnalysisError::BadSetting {
            name: "band",
            reason: format!("no frequency bin in {}-{} Hz", band.lo_hz, band.hi_hz),
        });
    }
    Ok(BandError {
        band,
        bins,
        coherent_bins: coherent,
        mean_coherence: sum_g2 / bins as f64,
        error: if coherent > 0 {
            (sum_e2 / coherent as f64).sqrt()
        } else {
            f64::INFINITY
        },
    })
}

/// The least number of segments whose `equivalent_dof / 2` reaches `nd` (window `w`, hop
/// `step`), from a first guess `k0`; at most `cap`.
pub fn segments_for(w: &[f64], step: usize, nd: f64, k0: usize, cap: usize) -> usize {
    let nd_of = |k: usize| equivalent_dof(w, step, k) / 2.0;
    let mut k = k0.clamp(1, cap);
    while k < cap && nd_of(k) < nd {
        k = (k + 1).max(k + k / 64);
    }
    while k > 1 && nd_of(k - 1) >= nd {
        k -= 1;
    }
    k
}

/// One band of the meter's status.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BandStatus {
    #[serde(flatten)]
    pub error: BandError,
    pub half_width_95: f64,
    pub met: bool,
    /// Data the band needs in all [s], predicted (`None` below its coherence limit).
    pub needed_s: Option<f64>,
}

/// The meter after its latest average.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MeterStatus {
    /// Data fed so far [s] (samples / fs).
    pub data_s: f64,
    pub segments: usize,
    /// n_d = edof / 2.
    pub averages: f64,
    pub bands: Vec<BandStatus>,
    /// Every band meets its tolerance.
    pub met: bool,
    /// Data needed until every band is met [s], predicted (`None` if a band has no prediction).
    pub needed_s: Option<f64>,
}

impl MeterStatus {
    /// Predicted data still to come [s] until every band is met (0 once met).
    pub fn remaining_s(&self) -> Option<f64> {
        if self.met {
            return Some(0.0);
        }
        self.needed_s.map(|n| (n - self.data_s).max(0.0))
    }

    /// The compact form for a progress line: `ε 5-9 Hz 6.1%/5% ±12% γ² 0.89 | ~14 s to go`.
    pub fn line(&self, target: &Target) -> String {
        let mut s = String::new();
        for b in &self.bands {
            let e = &b.error;
            s.push_str(&format!(
                "ε {}-{} Hz {}/{:.1}% ±{} γ² {:.2}  ",
                e.band.lo_hz,
                e.band.hi_hz,
                percent(e.error),
                100.0 * target.max_error,
                percent(b.half_width_95),
                e.mean_coherence
            ));
        }
        match (self.met, self.remaining_s()) {
            (true, _) => s.push_str("| confident"),
            (false, Some(r)) => s.push_str(&format!("| ~{r:.0} s to go")),
            (false, None) => s.push_str("| coherence below its limit: no prediction"),
        }
        s
    }
}

/// A fraction as a percentage with one decimal (`inf` when there is none).
pub fn percent(v: f64) -> String {
    if v.is_finite() {
        format!("{:.1}%", 100.0 * v)
    } else {
        "inf".into()
    }
}

/// The prediction at one moment: the data so far and the total predicted then [s].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Prediction {
    pub data_s: f64,
    pub needed_s: Option<f64>,
}

/// The live meter: a streaming Welch estimate of input -> output, evaluated against the
/// target once per new average (never per sample).
#[derive(Debug)]
pub struct Meter {
    stream: WelchStream,
    window: Vec<f64>,
    target: Target,
    fed: usize,
    status: Option<MeterStatus>,
    history: Vec<Prediction>,
    met_at: Option<MeterStatus>,
}

impl Meter {
    /// `settings` must average linearly (the report's mean); the target is checked.
    pub fn new(settings: WelchSettings, target: Target) -> Result<Self> {
        if settings.average != crate::spectral::Average::Mean {
            return Err(AnalysisError::BadSetting {
                name: "average",
                reason: "the confidence meter averages linearly, as the report does".into(),
            });
        }
        target.validate()?;
        let stream = WelchStream::new(settings)?;
        let window = settings.window.make(settings.nperseg, settings.symmetric_window);
        Ok(Self {
            stream,
            window,
            target,
            fed: 0,
            status: None,
            history: Vec::new(),
            met_at: None,
        })
    }

    pub fn target(&self) -> &Target {
        &self.target
    }
    pub fn settings(&self) -> &WelchSettings {
        self.stream.settings()
    }

    /// Feeds paired samples (non-finite ones refused, as an error, and nothing taken); true
    /// when a new average came in and the status was evaluated.
    pub fn feed(&mut self, x: &[f64], y: &[f64]) -> Result<bool> {
        let before = self.stream.segments();
        self.stream.push(x, y)?;
        self.fed += x.len();
        if self.stream.segments() == before {
            return Ok(false);
        }
        let c = self.stream.estimate()?;
        let s = self.evaluate(&c)?;
        self.history.push(Prediction {
            data_s: s.data_s,
            needed_s: s.needed_s,
        });
        if s.met && self.met_at.is_none() {
            self.met_at = Some(s.clone());
        }
        self.status = Some(s);
        Ok(true)
    }

    /// The status of the estimate `c` (whose data ends at the samples fed so far).
    fn evaluate(&self, c: &CrossSpectra) -> Result<MeterStatus> {
        let s = &c.settings;
        let step = s.nperseg - s.noverlap();
        let k = c.segments;
        let nd = equivalent_dof(&self.window, step, k) / 2.0;
        let coherence = c.coherence();
        let fs = s.fs_hz;
        let mut bands = Vec::with_capacity(self.target.bands.len());
        for &band in &self.target.bands {
            let e = band_error(&c.f_hz, &coherence, nd, band, self.target.min_coherence)?;
            let coherent = e.coherent(self.target.min_coherence);
            let met = coherent && e.error <= self.target.max_error && k >= MIN_SEGMENTS;
            let needed_s = coherent.then(|| {
                let nd_needed = nd * (e.error / self.target.max_error).powi(2);
                let guess = (k as f64 * nd_needed / nd).ceil() as usize;
                let kn = segments_for(&self.window, step, nd_needed, guess, 1 << 40).max(MIN_SEGMENTS);
                ((kn - 1) * step + s.nperseg) as f64 / fs
            });
            bands.push(BandStatus {
                half_width_95: e.half_width_95(),
                error: e,
                met,
                needed_s,
            });
        }
        let met = bands.iter().all(|b| b.met);
        let needed_s = bands
            .iter()
            .map(|b| b.needed_s)
            .try_fold(0.0f64, |m, n| n.map(|n| m.max(n)));
        Ok(MeterStatus {
            data_s: self.fed as f64 / fs,
            segments: k,
            averages: nd,
            bands,
            met,
            needed_s,
        })
    }

    /// The status after the latest average (`None` before the first).
    pub fn status(&self) -> Option<&MeterStatus> {
        self.status.as_ref()
    }
    /// The status when every band first met its tolerance.
    pub fn met_at(&self) -> Option<&MeterStatus> {
        self.met_at.as_ref()
    }
    /// The first prediction made with at least `data_s` seconds of data.
    pub fn prediction_after(&self, data_s: f64) -> Option<Prediction> {
        self.history.iter().find(|p| p.data_s >= data_s).copied()
    }
}

#[cfg(test)]
#[path = "confidence_tests.rs"]
mod tests;
