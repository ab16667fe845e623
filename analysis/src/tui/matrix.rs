//! The platform's H1 matrix in the dashboard (issue 20 item 6). When the measured channels
//! hold the platform's three base inputs and at least one of its bed outputs
//! (`vocab::field::PLATFORM_INPUTS`, `PLATFORM_OUTPUTS`), every measured batch also feeds a
//! [`MatrixStream`]; at each new segment the H1 matrix is estimated ([`Mimo::estimate`]) and
//! made drawable: per path its |H| over the well-conditioned bins, and over the watched band
//! its mean |H| and partial coherence, per output its multiple coherence, and the bins whose
//! inputs are too collinear to tell the paths apart. The three direct paths and the six cross
//! terms side by side are what shows whether the papers' decomposition holds on this run.
//!
//! The matrix is the linear (mean) average whatever the dashboard's `--average` (its degrees
//! of freedom are a mean's); it restarts its grid at the faults that restart the single-path
//! estimate's (a time gap, a link fault, an overload).

use vocab::field::{PLATFORM_DIRECT_INPUT, PLATFORM_INPUTS, PLATFORM_OUTPUTS};

use super::app::{ChannelInfo, Dashboard, band_view};
use crate::mimo::{BinFlag, MatrixStream, Mimo, MimoSettings};
use crate::spectral::WelchSettings;

/// The running estimate and its drawable view.
#[derive(Debug)]
pub(crate) struct Matrix {
    stream: MatrixStream,
    /// The inputs' indices in the measured channels.
    inputs: [usize; 3],
    /// The outputs shown: (index in `PLATFORM_OUTPUTS`, index in the measured channels).
    outputs: Vec<(usize, usize)>,
    /// The last sample time fed [s] and the sample interval, for the gaps.
    last_t: Option<f64>,
    dt_s: f64,
    pub view: Option<MatrixView>,
    /// Why there is no estimate yet, or why it stopped growing.
    pub note: String,
}

/// One path's numbers over the watched band.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PathBand {
    /// Mean |H| over the band's well-conditioned bins (NaN without any).
    pub abs: f64,
    /// Mean partial coherence over them.
    pub partial: f64,
}

/// The estimate made ready for drawing (computed when a segment is added).
#[derive(Debug, Clone, Default)]
pub(crate) struct MatrixView {
    pub averages: f64,
    /// The outputs shown, as indices into `PLATFORM_OUTPUTS`.
    pub outputs: Vec<usize>,
    /// Per output shown and input: (log10 f, log10 |H|) of the well-conditioned bins.
    pub curves: Vec<[Vec<(f64, f64)>; 3]>,
    pub band: Vec<[PathBand; 3]>,
    /// Per output shown: the mean multiple coherence over the band.
    pub band_multiple: Vec<f64>,
    /// Bins in the band, those flagged (ill-conditioned or singular), and the largest κ.
    pub band_bins: usize,
    pub flagged: usize,
    pub max_condition: f64,
    pub f_range: (f64, f64),
    pub band_range: (f64, f64),
}

impl MatrixView {
    /// Whether output `o` (an index into `PLATFORM_OUTPUTS`) is directly driven by input `i`.
    pub fn direct(o: usize, i: usize) -> bool {
        PLATFORM_DIRECT_INPUT[o] == i
    }
}

impl Matrix {
    /// The estimate of a platform run's channels, if these are one's.
    pub fn for_channels(channels: &[ChannelInfo], welch: WelchSettings) -> Option<Self> {
        let index = |n: &str| channels.iter().position(|c| c.name == n);
        let inputs = [
            index(PLATFORM_INPUTS[0])?,
            index(PLATFORM_INPUTS[1])?,
            index(PLATFORM_INPUTS[2])?,
        ];
        let outputs: Vec<(usize, usize)> = PLATFORM_OUTPUTS
            .iter()
            .enumerate()
            .filter_map(|(o, n)| index(n).map(|c| (o, c)))
            .collect();
        if outputs.is_empty() {
            return None;
        }
        let stream = MatrixStream::new(welch, 3, outputs.len()).ok()?;
        Some(Self {
            stream,
            inputs,
            outputs,
            last_t: None,
            dt_s: 1.0 / welch.fs_hz,
            view: None,
            note: "collecting the first segments…".into(),
        })
    }

    /// The segment counts of the estimate's runs (one more after each restart).
    #[cfg(test)]
    pub fn stream_runs(&self) -> Vec<usize> {
        self.stream.runs()
    }

    /// A fault: the grid starts again after it.
    pub fn restart(&mut self) {
        self.stream.restart();
    }

    /// Feeds the rows `values` (`width` channels each) at times `t`; true if a segment was
    /// added.
    fn feed(&mut self, t: &[f64], values: &[f64], width: usize) -> bool {
        let before = self.stream.segments();
        let mut from = 0;
        for (i, &ti) in t.iter().enumerate() {
            if self.last_t.is_some_and(|p| ti - p > 1.5 * self.dt_s) {
                self.push(&values[from * width..i * width], width);
                self.stream.restart();
                from = i;
            }
            self.last_t = Some(ti);
        }
        self.push(&values[from * width..t.len() * width], width);
        self.stream.segments() != before
    }

    fn push(&mut self, rows: &[f64], width: usize) {
        if rows.is_empty() {
            return;
        }
        let column = |c: usize| -> Vec<f64> { rows.chunks_exact(width).map(|r| r[c]).collect() };
        let xs: Vec<Vec<f64>> = self.inputs.iter().map(|&c| column(c)).collect();
        let ys: Vec<Vec<f64>> = self.outputs.iter().map(|&(_, c)| column(c)).collect();
        let xr: Vec<&[f64]> = xs.iter().map(Vec::as_slice).collect();
        let yr: Vec<&[f64]> = ys.iter().map(Vec::as_slice).collect();
        if let Err(e) = self.stream.push(&xr, &yr) {
            // A batch with a non-finite sample is left out (and the grid restarted after it).
            self.note = format!("a batch left out: {e}");
            self.stream.restart();
        }
    }

    /// The estimate over the band `band_hz`, or why there is none yet.
    fn estimate(&mut self, band_hz: (f64, f64)) {
        let est = self
            .stream
            .matrix()
            .and_then(|m| Mimo::estimate(&m, self.stream.window(), &MimoSettings::default()));
        match est {
            Ok(est) => self.view = Some(view(&est, &self.outputs, band_hz)),
            Err(e) => {
                self.note = match e {
                    crate::AnalysisError::TooFewAverages { .. } => format!(
                        "collecting: {} segments, the three inputs need more than 3 averages",
                        self.stream.segments()
                    ),
                    e => e.to_string(),
                }
            }
        }
    }
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

fn view(est: &Mimo, outputs: &[(usize, usize)], (lo, hi): (f64, f64)) -> MatrixView {
    let f = &est.f_hz;
    let band: Vec<usize> = (1..f.len()).filter(|&j| f[j] >= lo && f[j] <= hi).collect();
    let ok: Vec<usize> = band
        .iter()
        .copied()
        .filter(|&j| est.flag[j] == BinFlag::Ok)
        .collect();
    let q = est.inputs;
    let mut v = MatrixView {
        averages: est.averages,
        outputs: outputs.iter().map(|&(o, _)| o).collect(),
        band_bins: band.len(),
        flagged: est.flagged(band.iter().copied()),
        max_condition: band.iter().map(|&j| est.condition[j]).fold(f64::NAN, f64::max),
        f_range: (
            f.get(1).copied().unwrap_or(1.0).log10(),
            f.last().copied().unwrap_or(10.0).max(1e-9).log10(),
        ),
        ..MatrixView::default()
    };
    v.band_range = band_view(v.f_range, (lo, hi));
    for o in 0..outputs.len() {
        let mut curves: [Vec<(f64, f64)>; 3] = Default::default();
        let mut paths = [PathBand {
            abs: f64::NAN,
            partial: f64::NAN,
        }; 3];
        for i in 0..q.min(3) {
            let k = o * q + i;
            curves[i] = (1..f.len())
                .filter(|&j| est.flag[j] == BinFlag::Ok && est.h[k][j].norm() > 0.0)
                .map(|j| (f[j].log10(), est.h[k][j].norm().log10()))
                .collect();
            paths[i] = PathBand {
                abs: mean(ok.iter().map(|&j| est.h[k][j].norm())),
                partial: mean(ok.iter().map(|&j| est.partial[k][j])),
            };
        }
        v.curves.push(curves);
        v.band.push(paths);
        v.band_multiple
            .push(mean(band.iter().map(|&j| est.multiple[o][j])));
    }
    v
}

impl Dashboard {
    /// The measured channels changed: a platform run's matrix starts afresh (none otherwise).
    pub(crate) fn start_matrix(&mut self, fs_hz: f64) {
        self.matrix = if fs_hz.is_finite() && fs_hz > 0.0 {
            let n = super::compare::segment_samples(&self.settings, fs_hz);
            Matrix::for_channels(&self.measured.channels, WelchSettings::new(fs_hz, n))
        } else {
            None
        };
    }

    /// A measured batch (whole rows) into the matrix; the view is made again at a new segment.
    pub(crate) fn feed_matrix(&mut self, t: &[f64], values: &[f64], width: usize) {
        let band = self.settings.band_hz;
        if let Some(m) = self.matrix.as_mut()
            && m.feed(t, values, width)
        {
            m.estimate(band);
        }
    }

    /// Whether this is a platform run (its H1 matrix is shown).
    pub fn shows_matrix(&self) -> bool {
        self.matrix.is_some()
    }

    /// The matrix's band means: per output shown (its name), the direct path's mean |H|, the
    /// largest cross term's partial coherence, and the multiple coherence.
    pub fn matrix_summary(&self) -> Vec<(&'static str, f64, f64, f64)> {
        let Some(v) = self.matrix.as_ref().and_then(|m| m.view.as_ref()) else {
            return Vec::new();
        };
        v.outputs
            .iter()
            .enumerate()
            .map(|(r, &o)| {
                let d = PLATFORM_DIRECT_INPUT[o];
                let cross = (0..3)
                    .filter(|&i| i != d)
                    .map(|i| v.band[r][i].partial)
                    .fold(f64::NAN, f64::max);
                (PLATFORM_OUTPUTS[o], v.band[r][d].abs, cross, v.band_multiple[r])
            })
            .collect()
    }
}
