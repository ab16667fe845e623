//! The model beside the measurement, live: the replay's model stepped sample by sample from
//! the measured base excitation as it arrives, and the comparison `analyze metrics` makes
//! afterwards (NRMSE fit over the record so far, coherence-weighted FRF error over the band)
//! updated with every new average. A pure core: samples in, a [`LiveFit`] out.
//!
//! It is the same computation as `replay` followed by `analyze metrics` over the same samples:
//! the model starts at the first sample in the replay's initial condition and is fed the
//! recorded times and base angles (so its output is the replay's, bit for bit, see
//! `replay::engine::TandemStream`); the spectra are the streaming Welch estimate of the same
//! settings; the fit's sums are kept by Welford's update (they differ from the two-pass sums in
//! the last bits only).

use std::collections::VecDeque;

use replay::engine::{ForceStream, ReplaySettings, TandemStream};
use replay::params::{ForceParams, TandemParams};
use replay::platform::PlatformParams;
use replay::platform::stream::PlatformBatches;

use crate::error::{AnalysisError, Result};
use crate::frf::Frf;
use crate::metrics::{self, Band};
use crate::spectral::{Welch, WelchSettings, WelchStream};

fn platform_needs_three() -> AnalysisError {
    AnalysisError::BadSetting {
        name: "live model",
        reason: "the platform model takes its three base inputs (push_platform)".into(),
    }
}

/// The model of the rig.
#[derive(Debug, Clone)]
pub enum LiveParams {
    Tandem(Box<TandemParams>),
    Force(ForceParams),
    /// The whole platform (Model C), driven by the three base channels
    /// ([`LiveModel::push_platform`]); `output` is the compared output's index in
    /// `vocab::layout::SIM_PLATFORM`.
    Platform {
        params: Box<PlatformParams>,
        output: usize,
    },
}

#[derive(Debug, Clone)]
enum Model {
    Tandem(Box<TandemStream>),
    Force(Box<ForceStream>),
    /// Model C's stream, the first sample's time, and the samples (time, excitation, measured
    /// response) whose simulated frame has not come yet: the spline's lookahead holds up to
    /// `LOOKAHEAD + BLOCK` of them.
    Platform {
        stream: Box<PlatformBatches>,
        t0: f64,
        pending: VecDeque<(f64, f64, f64)>,
    },
}

/// The live comparison so far.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LiveFit {
    /// NRMSE fit of the simulated response to the measured one over every sample so far [%].
    pub fit_percent: f64,
    /// Coherence-weighted relative FRF error over the band (NaN until a bin is coherent).
    pub frf_error: f64,
    pub frf_error_bins: usize,
    /// Averages (Welch segments) behind the spectra.
    pub averages: usize,
    /// Samples compared.
    pub samples: u64,
}

/// The model stepped live and compared with the measurement.
#[derive(Debug)]
pub struct LiveModel {
    params: LiveParams,
    settings: ReplaySettings,
    model: Option<Model>,
    measured: WelchStream,
    simulated: WelchStream,
    window: Vec<f64>,
    band: Band,
    min_coherence: f64,
    /// Welford: samples, mean and sum of squared deviations of the measured response; the
    /// sum of squared residuals.
    n: u64,
    mean: f64,
    m2: f64,
    residual_sq: f64,
    fit: Option<LiveFit>,
    /// Samples of this push (inputs), and the simulated outputs, reused.
    xs: Vec<f64>,
    ys: Vec<f64>,
    sims: Vec<f64>,
    /// The platform's: the times of the samples whose frames came in this push.
    times: Vec<f64>,
}

impl LiveModel {
    /// `welch`: the settings of the spectra (those `analyze metrics` is given); `band` and
    /// `min_coherence`: the FRF error's, as in the tolerances.
    pub fn new(
        params: LiveParams,
        settings: ReplaySettings,
        welch: WelchSettings,
        band: Band,
        min_coherence: f64,
    ) -> Result<Self> {
        match &params {
            LiveParams::Tandem(p) => p.validate(),
            LiveParams::Force(p) => p.validate(),
            LiveParams::Platform { params, output } => {
                if *output >= vocab::layout::SIM_PLATFORM.fields.len() {
                    return Err(AnalysisError::BadSetting {
                        name: "params",
                        reason: format!("the platform model has no output {output}"),
                    });
                }
                params.validate()
            }
        }
        .map_err(|e| AnalysisError::BadSetting {
            name: "params",
            reason: e.to_string(),
        })?;
        let window = Welch::new(welch)?.window().to_vec();
        Ok(Self {
            params,
            settings,
            model: None,
            measured: WelchStream::new(welch)?,
            simulated: WelchStream::new(welch)?,
            window,
            band,
            min_coherence,
            n: 0,
            mean: 0.0,
            m2: 0.0,
            residual_sq: 0.0,
            fit: None,
            xs: Vec::new(),
            ys: Vec::new(),
            sims: Vec::new(),
            times: Vec::new(),
        })
    }

    /// Whether the model is the platform's (fed by [`LiveModel::push_platform`]).
    pub fn is_platform(&self) -> bool {
        matches!(self.params, LiveParams::Platform { .. })
    }

    /// The platform's [`LiveModel::push`]: one batch of times [s], the three base inputs
    /// (z0, φ0, ψ0), the excitation the spectra take (one of them) and the measured response.
    /// The simulated frames lag the samples by the base spline's lookahead: this returns the
    /// times and the simulated responses of the samples whose frames came (in order, each
    /// once), and the comparison is made over those.
    pub fn push_platform(
        &mut self,
        t_s: &[f64],
        base: [&[f64]; 3],
        excitation: &[f64],
        measured: &[f64],
    ) -> Result<(&[f64], &[f64])> {
        let bad = |e: replay::ReplayError| AnalysisError::BadSetting {
            name: "live model",
            reason: e.to_string(),
        };
        let LiveParams::Platform { params, output } = &self.params else {
            return Err(AnalysisError::BadSetting {
                name: "live model",
                reason: "push_platform feeds the platform model only".into(),
            });
        };
        let n = t_s.len();
        if base.iter().any(|c| c.len() != n) || excitation.len() != n || measured.len() != n {
            return Err(AnalysisError::LengthMismatch {
                x: n,
                y: base
                    .iter()
                    .map(|c| c.len())
                    .find(|&l| l != n)
                    .unwrap_or(measured.len()),
            });
        }
        self.times.clear();
        self.sims.clear();
        self.xs.clear();
        self.ys.clear();
        if n == 0 {
            return Ok((&self.times, &self.sims));
        }
        if self.model.is_none() {
            let stream = PlatformBatches::new(params, &self.settings).map_err(bad)?;
            self.model = Some(Model::Platform {
                stream: Box::new(stream),
                t0: t_s[0],
                pending: VecDeque::new(),
            });
        }
        let output = *output;
        let Some(Model::Platform { stream, t0, pending }) = self.model.as_mut() else {
            return Err(AnalysisError::BadSetting {
                name: "live model",
                reason: "the platform model did not start".into(),
            });
        };
        let rel: Vec<f64> = t_s.iter().map(|t| t - *t0).collect();
        pending.extend((0..n).map(|i| (t_s[i], excitation[i], measured[i])));
        let (times, sims, xs, ys) = (&mut self.times, &mut self.sims, &mut self.xs, &mut self.ys);
        let mut lost = false;
        stream
            .push(&rel, base, &mut |frame| match pending.pop_front() {
                Some((t, x, y)) => {
                    times.push(t);
                    sims.push(frame[output]);
                    xs.push(x);
                    ys.push(y);
                }
                None => lost = true,
            })
            .map_err(bad)?;
        if lost {
            return Err(AnalysisError::BadSetting {
                name: "live model",
                reason: "the platform model gave more frames than samples".into(),
            });
        }
        self.fold()?;
        Ok((&self.times, &self.sims))
    }

    /// The batch's pairs (`xs`, `ys`, `sims`) into the fit's sums and the spectra; the fit is
    /// made again when a new average completes.
    fn fold(&mut self) -> Result<()> {
        for (&y, &sim) in self.ys.iter().zip(&self.sims) {
            self.n += 1;
            let d = y - self.mean;
            self.mean += d / self.n as f64;
            self.m2 += d * (y - self.mean);
            self.residual_sq += (y - sim) * (y - sim);
        }
        let before = self.measured.segments();
        self.measured.push(&self.xs, &self.ys)?;
        self.simulated.push(&self.xs, &self.sims)?;
        if self.measured.segments() != before {
            self.fit = Some(self.compare()?);
        }
        Ok(())
    }

    /// Steps the model through one batch of samples (times [s], the base excitation and the
    /// measured response) and returns the simulated response at each; the fit is updated when
    /// a new average completes. A model that diverges, or a time that does not increase, is
    /// an error (the comparison stops there).
    pub fn push(&mut self, t_s: &[f64], input: &[f64], measured: &[f64]) -> Result<&[f64]> {
        if self.is_platform() {
            return Err(platform_needs_three());
        }
        self.sims.clear();
        self.xs.clear();
        self.ys.clear();
        for ((&t, &x), &y) in t_s.iter().zip(input).zip(measured) {
            let sim = self.step(t, x)?;
            self.sims.push(sim);
            self.xs.push(x);
            self.ys.push(y);
        }
        self.fold()?;
        Ok(&self.sims)
    }

    fn step(&mut self, t: f64, x: f64) -> Result<f64> {
        let bad = |e: replay::ReplayError| AnalysisError::BadSetting {
            name: "live model",
            reason: e.to_string(),
        };
        let Some(model) = self.model.as_mut() else {
            // The first sample: the model starts there, in the replay's initial condition.
            let (model, y) = match &self.params {
                LiveParams::Tandem(p) => {
                    let s = TandemStream::new(p, &self.settings, t, x).map_err(bad)?;
                    let y = s.outputs().frame_angle_rad;
                    (Model::Tandem(Box::new(s)), y)
                }
                LiveParams::Force(p) => {
                    let s = ForceStream::new(p, &self.settings, t, x).map_err(bad)?;
                    // The platform starts at rest in space, level with the body.
                    (Model::Force(Box::new(s)), x)
                }
                LiveParams::Platform { .. } => return Err(platform_needs_three()),
            };
            self.model = Some(model);
            return Ok(y);
        };
        Ok(match model {
            Model::Tandem(s) => s.push(t, x).map_err(bad)?.frame_angle_rad,
            Model::Force(s) => s.push(t, x).map_err(bad)?.platform_angle_rad,
            Model::Platform { .. } => return Err(platform_needs_three()),
        })
    }

    fn compare(&self) -> Result<LiveFit> {
        let m = Frf::from_cross(&self.measured.estimate()?, &self.window);
        let s = Frf::from_cross(&self.simulated.estimate()?, &self.window);
        let (frf_error, frf_error_bins) =
            metrics::weighted_frf_error(&m.f_hz, &m.h1, &s.h1, &m.coherence, self.band, self.min_coherence)
                .unwrap_or((f64::NAN, 0));
        let fit_percent = metrics::fit_percent_of_sums(self.residual_sq, self.m2).unwrap_or(f64::NAN);
        Ok(LiveFit {
            fit_percent,
            frf_error,
            frf_error_bins,
            averages: self.measured.segments(),
            samples: self.n,
        })
    }

    /// The comparison at the last completed average (none before the first).
    pub fn fit(&self) -> Option<LiveFit> {
        self.fit
    }

    /// The comparison over every sample pushed (the fit to the last sample; the spectra as of
    /// the last completed average): what `analyze metrics` gives on the whole record.
    pub fn fit_now(&self) -> Result<LiveFit> {
        self.compare()
    }
}
