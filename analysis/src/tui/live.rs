//! The live model overlay of the dashboard (issue 21 item 1): with a model
//! ([`Dashboard::with_live_model`], the `live-model` feature), every measured batch also steps
//! the model from its excitation ([`crate::live_model::LiveModel`]); the simulated response
//! goes in as the simulated source (traces and |H1| beside the measured ones, as a recording's
//! replay would), and the fit and FRF error are shown in the title, updated with every average.

use super::app::Dashboard;

/// The numbers the title shows.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LiveNumbers {
    pub fit_percent: f64,
    pub frf_error: f64,
    pub averages: usize,
}

/// The model, once the measured channels are known, and what it said last.
#[derive(Debug, Default)]
pub(crate) struct Live {
    #[cfg(feature = "live-model")]
    spec: Option<LiveSpec>,
    #[cfg(feature = "live-model")]
    model: Option<crate::live_model::LiveModel>,
    pub numbers: Option<LiveNumbers>,
    /// Why the model stopped (it diverged, a time went back), if it did.
    pub stopped: Option<String>,
}

/// What the dashboard steps: the model's parameters and the replay's settings.
#[cfg(feature = "live-model")]
#[derive(Debug, Clone)]
pub struct LiveSpec {
    pub params: crate::live_model::LiveParams,
    pub replay: replay::engine::ReplaySettings,
}

impl Dashboard {
    /// Steps `spec`'s model live beside the measurement.
    #[cfg(feature = "live-model")]
    pub fn with_live_model(mut self, spec: LiveSpec) -> Self {
        self.live = Some(Live {
            spec: Some(spec),
            ..Live::default()
        });
        self
    }

    /// The live model's last numbers (none without a model or before its first average).
    pub fn live_numbers(&self) -> Option<LiveNumbers> {
        self.live.as_ref().and_then(|l| l.numbers)
    }

    /// Why the live model stopped, if it did.
    pub fn live_stopped(&self) -> Option<&str> {
        self.live.as_ref().and_then(|l| l.stopped.as_deref())
    }

    /// The measured channels are known (again): the model starts afresh, its response the
    /// simulated source's one channel.
    pub(crate) fn start_live(&mut self, fs_hz: f64) {
        #[cfg(feature = "live-model")]
        {
            let Some(live) = self.live.as_mut() else { return };
            let Some(spec) = live.spec.clone() else { return };
            let (lo_hz, hi_hz) = self.settings.band_hz;
            let welch = crate::spectral::WelchSettings {
                average: self.settings.average,
                ..crate::spectral::WelchSettings::new(
                    fs_hz,
                    super::compare::segment_samples(&self.settings, fs_hz),
                )
            };
            let band = crate::metrics::Band { lo_hz, hi_hz };
            match crate::live_model::LiveModel::new(
                spec.params,
                spec.replay,
                welch,
                band,
                self.settings.min_coherence,
            ) {
                Ok(m) => {
                    live.model = Some(m);
                    live.numbers = None;
                    live.stopped = None;
                    let unit = self
                        .measured
                        .channels
                        .iter()
                        .find(|c| c.name == self.settings.response)
                        .map_or_else(String::new, |c| c.unit.clone());
                    let response = super::ChannelInfo::new(self.settings.response.clone(), unit);
                    self.handle(super::Event::Channels {
                        source: super::Source::Simulated,
                        channels: vec![response],
                        fs_hz,
                    });
                }
                Err(e) => live.stopped = Some(e.to_string()),
            }
        }
        #[cfg(not(feature = "live-model"))]
        let _ = fs_hz;
    }

    /// One measured batch through the model (its excitation `x`, response `y`; the platform's
    /// three base inputs from the rows `values` of `width` channels); the simulated response
    /// is fed in as the simulated source (the platform's lags the batch by its spline's
    /// lookahead: the frames that came, at their samples' times).
    pub(crate) fn step_live(&mut self, t: &[f64], x: &[f64], y: &[f64], values: &[f64], width: usize) {
        #[cfg(feature = "live-model")]
        {
            let base: Option<Vec<Vec<f64>>> = if self
                .live
                .as_ref()
                .and_then(|l| l.model.as_ref())
                .is_some_and(|m| m.is_platform())
            {
                let index = |n: &str| self.measured.channels.iter().position(|c| c.name == n);
                let columns: Option<Vec<usize>> =
                    vocab::field::PLATFORM_INPUTS.iter().map(|n| index(n)).collect();
                match columns {
                    Some(cs) => Some(
                        cs.iter()
                            .map(|&c| values.chunks_exact(width).map(|r| r[c]).collect())
                            .collect(),
                    ),
                    None => {
                        if let Some(live) = self.live.as_mut() {
                            live.stopped = Some(format!(
                                "live model stopped: the platform model needs {}",
                                vocab::field::PLATFORM_INPUTS.join(", ")
                            ));
                            live.model = None;
                        }
                        return;
                    }
                }
            } else {
                None
            };
            let Some(live) = self.live.as_mut() else { return };
            let Some(model) = live.model.as_mut() else { return };
            let pushed = match &base {
                Some(b) => model
                    .push_platform(t, [&b[0], &b[1], &b[2]], x, y)
                    .map(|(ts, s)| (ts.to_vec(), s.to_vec())),
                None => model.push(t, x, y).map(|s| (t.to_vec(), s.to_vec())),
            };
            let (t_sim, sims) = match pushed {
                Ok(v) => v,
                Err(e) => {
                    live.stopped = Some(format!("live model stopped: {e}"));
                    live.model = None;
                    return;
                }
            };
            live.numbers = model.fit().map(|f| LiveNumbers {
                fit_percent: f.fit_percent,
                frf_error: f.frf_error,
                averages: f.averages,
            });
            if !t_sim.is_empty() {
                self.handle(super::Event::Samples {
                    source: super::Source::Simulated,
                    t_s: t_sim,
                    values: sims,
                });
            }
        }
        #[cfg(not(feature = "live-model"))]
        let _ = (t, x, y, values, width);
    }
}
