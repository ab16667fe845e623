//! The dashboard's state and its event handling (no terminal here).

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};

use crate::spectral::{Average, WelchSettings, WelchStream};

/// Where samples come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The rig (or its recording).
    Measured,
    /// The model's replay of the same excitation, sample for sample.
    Simulated,
}

/// A channel's name and SI unit.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    pub name: String,
    pub unit: String,
}

impl ChannelInfo {
    pub fn new(name: impl Into<String>, unit: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            unit: unit.into(),
        }
    }
}

/// What the health panel shows (the acquisition's counters, copied out by the producer).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HealthView {
    pub elapsed_s: f64,
    pub frames: u64,
    /// Sample rate from the device counter and clock [Hz].
    pub fs_device_hz: f64,
    pub jitter_rms_s: f64,
    pub jitter_max_s: f64,
    pub gaps: u64,
    pub frames_missing: u64,
    pub crc_failures: u64,
    pub framing_errors: u64,
    pub resyncs: u64,
    /// Frames dropped on the host.
    pub drops: u64,
    pub disconnects: u64,
    pub connected: bool,
    pub drift_ppm: f64,
    pub file: Option<String>,
    pub file_bytes: u64,
    /// The last fault, with its time [s since start].
    pub last_fault: Option<(f64, String)>,
    /// Samples at or beyond 98 % of full scale, and stuck runs, per channel that had any.
    pub overloads: std::collections::BTreeMap<String, u64>,
    pub stuck_runs: std::collections::BTreeMap<String, u64>,
    /// The channels out of their normal zone (`acquire --limits`): "ALARM precession_angle_rad".
    pub limits: Vec<String>,
}

impl From<&datasets::Health> for HealthView {
    /// The recorded counters (frames, rate, jitter, gaps, CRC and framing errors, resyncs,
    /// drops, disconnects); what only the producer knows (elapsed time, link state, drift, the
    /// file, the last fault) is left at its default for it to set:
    /// `HealthView { elapsed_s, connected, ..HealthView::from(&health) }`.
    fn from(h: &datasets::Health) -> Self {
        HealthView {
            frames: h.frames,
            fs_device_hz: h.fs_device_hz,
            jitter_rms_s: h.jitter_rms_s,
            jitter_max_s: h.jitter_max_s,
            gaps: h.gaps,
            frames_missing: h.frames_missing,
            crc_failures: h.crc_failures,
            framing_errors: h.framing_errors,
            resyncs: h.resyncs,
            drops: h.drops,
            disconnects: h.disconnects,
            overloads: h.overloads.clone(),
            stuck_runs: h.stuck_runs.clone(),
            ..HealthView::default()
        }
    }
}

/// Everything the loop reacts to: one closed set.
#[derive(Debug, Clone)]
pub enum Event {
    Key(KeyEvent),
    /// The terminal changed size (the next frame is drawn to the new size).
    Resize,
    /// Nothing happened; lets a caller advance the loop.
    Tick,
    /// The channels of a source (sent before its first samples, and again when they change).
    Channels {
        source: Source,
        channels: Vec<ChannelInfo>,
        fs_hz: f64,
    },
    /// Frames of a source: `t_s[i]` and the row `values[i * channels .. (i + 1) * channels]`.
    Samples {
        source: Source,
        t_s: Vec<f64>,
        values: Vec<f64>,
    },
    Health(HealthView),
    /// The rig's sensors (its rig record's), judged at the run's start (a recording) or now
    /// (a live run): an expired calibration is a warning in the title and the health panel.
    Sensors(crate::sensors::SensorsView),
    /// The confidence meter after its latest average (`acquire --tolerances`), with its target:
    /// the health panel shows each band's random error, 95 % band and the time still needed.
    Confidence(Box<(ConfidenceStatus, ConfidenceTarget)>),
    /// A message for the status line.
    Status(String),
    /// A recording's `/events` (playback): each is shown as the playback passes it.
    Recorded(Vec<datasets::Event>),
    /// The producer has finished (with why).
    End(String),
}

pub use crate::confidence::{MeterStatus as ConfidenceStatus, Target as ConfidenceTarget};

/// What the loop does after an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Quit,
}

/// The panels, in `tab` order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Panel {
    Traces,
    Psd,
    /// A platform run's H1 matrix (only then in the tab order).
    Matrix,
    Frf,
    Health,
}

impl Panel {
    /// The tab order of every run; a platform run's [`Panel::Matrix`] comes after the PSD.
    pub const ALL: [Panel; 4] = [Panel::Traces, Panel::Psd, Panel::Frf, Panel::Health];
    pub fn title(self) -> &'static str {
        match self {
            Panel::Traces => "traces",
            Panel::Psd => "PSD",
            Panel::Matrix => "H1 matrix",
            Panel::Frf => "transmission |H1|",
            Panel::Health => "acquisition health",
        }
    }
}

/// What the dashboard is set up with.
#[derive(Debug, Clone)]
pub struct Settings {
    pub title: String,
    /// The input of the transmission estimate (the base excitation).
    pub excitation: String,
    /// Its output (the frame angle).
    pub response: String,
    /// The precession angle, watched for the gyro lock.
    pub precession: String,
    /// Precession magnitude at which the lock warning shows [rad].
    pub lock_warn_rad: f64,
    /// Band over which the coherence is watched [Hz].
    pub band_hz: (f64, f64),
    /// Mean coherence in the band below which the warning shows.
    pub min_coherence: f64,
    /// Initial time window of the traces [s].
    pub window_s: f64,
    /// Samples kept for the traces [s of data].
    pub history_s: f64,
    /// Welch segment length [s] (rounded up to a power of two of samples).
    pub segment_s: f64,
    /// How the live spectra average: linear (every segment alike) or exponential (a view
    /// that follows the rig); the others need every segment at once.
    pub average: Average,
    pub max_traces: usize,
    /// End the loop when the producer ends (live runs); otherwise stay until `q`.
    pub quit_on_end: bool,
    /// Set while paused, for a producer that pauses with the display (playback).
    pub pause_flag: Option<Arc<AtomicBool>>,
    /// A recording played back (not a live run): its pace and its length [s], for the title.
    pub playback: Option<Playback>,
    /// Where the operator's markers (`m`) and the warnings shown (when they begin and clear)
    /// go, as `/events` of the run (a live run; `None`: `m` says there is no run to mark).
    pub events: Option<std::sync::mpsc::Sender<datasets::Event>>,
}

/// What the title says of a recording played back: `PLAYBACK ×8` and where in the file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Playback {
    /// Times the recorded pace.
    pub rate: f64,
    /// The recording's length [s].
    pub duration_s: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            title: "gyrorig".into(),
            excitation: "base_angle_rad".into(),
            response: "frame_angle_rad".into(),
            precession: "precession_angle_rad".into(),
            lock_warn_rad: 60f64.to_radians(),
            band_hz: (5.0, 9.0),
            min_coherence: 0.5,
            window_s: 10.0,
            history_s: 120.0,
            segment_s: 2.0,
            average: Average::Mean,
            max_traces: 8,
            quit_on_end: true,
            pause_flag: None,
            playback: None,
            events: None,
        }
    }
}

/// One source's frames in bounded ring buffers.
#[derive(Debug, Default)]
pub(crate) struct Stream {
    pub channels: Vec<ChannelInfo>,
    pub fs_hz: f64,
    pub t: VecDeque<f64>,
    pub cols: Vec<VecDeque<f64>>,
    pub cap: usize,
    pub frames: u64,
}

impl Stream {
    fn configure(&mut self, channels: Vec<ChannelInfo>, fs_hz: f64, history_s: f64) {
        let cap = ((history_s * fs_hz.max(1.0)) as usize).clamp(16, 50_000_000 / channels.len().max(1));
        self.cols = channels
            .iter()
            .map(|_| VecDeque::with_capacity(cap.min(1 << 16)))
            .collect();
        self.t = VecDeque::with_capacity(cap.min(1 << 16));
        self.channels = channels;
        self.fs_hz = fs_hz;
        self.cap = cap;
    }

    /// Takes whole rows (a batch whose length is not a multiple of the channels is cut).
    fn push(&mut self, t: &[f64], values: &[f64]) -> usize {
        let n_ch = self.channels.len();
        if n_ch == 0 {
            return 0;
        }
        let rows = t.len().min(values.len() / n_ch);
        for (i, &ti) in t.iter().take(rows).enumerate() {
            if self.t.len() == self.cap {
                self.t.pop_front();
                for c in &mut self.cols {
                    c.pop_front();
                }
            }
            self.t.push_back(ti);
            for (c, &v) in self.cols.iter_mut().zip(&values[i * n_ch..(i + 1) * n_ch]) {
                c.push_back(v);
            }
        }
        self.frames += rows as u64;
        rows
    }

    pub fn index(&self, name: &str) -> Option<usize> {
        self.channels.iter().position(|c| c.name == name)
    }

    pub fn first_t(&self) -> Option<f64> {
        self.t.front().copied()
    }

    pub fn last_t(&self) -> Option<f64> {
        self.t.back().copied()
    }

    /// Indices of the samples with t0 <= t <= t1.
    pub fn range(&self, t0: f64, t1: f64) -> std::ops::Range<usize> {
        let a = self.t.partition_point(|&t| t < t0);
        let b = self.t.partition_point(|&t| t <= t1);
        a..b.max(a)
    }
}

/// Spectra made ready for drawing: log10 coordinates, computed when samples arrive.
#[derive(Debug, Clone, Default)]
pub(crate) struct SpectraView {
    pub averages: usize,
    /// Gated: segments kept of the nominal ones on the time span fed, once a fault has
    /// restarted the grid (`None` before any).
    pub kept: Option<(usize, usize)>,
    pub resolution_hz: f64,
    /// (log10 f, log10 Pxx) of the excitation, and of the response.
    pub pxx: Vec<(f64, f64)>,
    pub pyy: Vec<(f64, f64)>,
    /// (log10 f, log10 |H1|).
    pub h1: Vec<(f64, f64)>,
    /// (log10 f, coherence).
    pub coherence: Vec<(f64, f64)>,
    /// |H1| where the coherence reaches its limit, in runs of neighbouring bins (each drawn
    /// as a line: a line across an incoherent stretch would draw what was not measured).
    pub h1_coherent: Vec<Vec<(f64, f64)>>,
    /// Set when there were too many runs to draw as lines: `h1_coherent` is one run of points.
    pub coherent_as_points: bool,
    /// |H1| where it does not (drawn grey, as points).
    pub h1_incoherent: Vec<(f64, f64)>,
    /// (log10 f, phase of H1 [deg], wrapped to (-180, 180]) of the coherent bins only: a
    /// phase unwrapped through noise runs off to thousands of degrees.
    pub phase_deg: Vec<(f64, f64)>,
    pub band_coherence: f64,
    pub band_h1: f64,
    /// log10 of the first and last frequency.
    pub f_range: (f64, f64),
    /// log10 of the excited band's view: the band widened an octave each side, within
    /// `f_range` (the default frequency axis; `f` shows all).
    pub band_range: (f64, f64),
}

/// Runs of neighbouring bins longer than this many are drawn as lines; past it (a noise-
/// like coherence flickering at the limit) the coherent bins are points too.
const MAX_COHERENT_RUNS: usize = 64;

/// The dashboard: what is shown and how the keys change it.
pub struct Dashboard {
    pub(crate) settings: Settings,
    pub(crate) measured: Stream,
    pub(crate) simulated: Stream,
    welch: Option<WelchStream>,
    welch_sim: Option<WelchStream>,
    /// The measured stream's first and last sample times fed to the estimate [s], and the
    /// faults that restarted its grid (a time gap in the samples, a link fault or an overload
    /// in the health counters).
    gate_span: Option<(f64, f64)>,
    gate_restarts: usize,
    /// Excitation samples waiting for their simulated response (paired by position).
    pending_exc: VecDeque<f64>,
    pub(crate) spectra: Option<SpectraView>,
    pub(crate) sim_spectra: Option<SpectraView>,
    /// A second run shown beside this one in the FRF view (`--compare`).
    pub(crate) compared: Option<super::compare::Compared>,
    pub(crate) health: Option<HealthView>,
    /// The rig's sensors and their expired calibrations' warnings.
    pub(crate) sensors: Option<(crate::sensors::SensorsView, Vec<String>)>,
    /// Elapsed time at which the gap or CRC counters last went up.
    pub(crate) last_gap_at: Option<f64>,
    pub(crate) last_crc_at: Option<f64>,
    /// Per channel: elapsed time at which its overload or stuck count last went up.
    pub(crate) last_overload_at: std::collections::BTreeMap<String, f64>,
    /// Chosen channels (indices into the measured channels).
    pub(crate) chosen: Vec<usize>,
    pub(crate) window_s: f64,
    pub(crate) paused: bool,
    /// The right edge of the traces while paused.
    pub(crate) view_end: Option<f64>,
    pub(crate) focus: Panel,
    pub(crate) expanded: bool,
    pub(crate) help: bool,
    /// The FRF's frequency axis over every bin (`f`) rather than the excited band.
    pub(crate) all_frequencies: bool,
    pub(crate) chooser: Option<usize>,
    pub(crate) status: String,
    pub(crate) ended: Option<String>,
    /// Batches the display had to skip because it fell behind (set by the loop).
    pub(crate) display_drops: u64,
    pub(crate) bad_samples: u64,
    /// The live model overlay, if one was given ([`Dashboard::with_live_model`]).
    pub(crate) live: Option<super::live::Live>,
    /// A platform run's H1 matrix ([`super::matrix`]).
    pub(crate) matrix: Option<super::matrix::Matrix>,
    /// The confidence meter's latest status and its target (computed by the producer).
    pub(crate) confidence: Option<Box<(ConfidenceStatus, ConfidenceTarget)>>,
    /// The note being typed after `m` (Enter records it, Esc cancels).
    pub(crate) note: Option<String>,
    /// The warnings recorded as begun and not yet cleared, by key.
    pub(crate) warnings_on: std::collections::BTreeMap<String, String>,
    /// A recording's events (playback), in time order, with their time on the traces' axis.
    pub(crate) recorded: Vec<(f64, datasets::Event)>,
    /// Markers recorded from this dashboard.
    pub(crate) markers: u64,
}

impl Dashboard {
    pub fn new(settings: Settings) -> Self {
        let window_s = settings.window_s;
        Self {
            settings,
            measured: Stream::default(),
            simulated: Stream::default(),
            welch: None,
            gate_span: None,
            gate_restarts: 0,
            welch_sim: None,
            pending_exc: VecDeque::new(),
            spectra: None,
            sim_spectra: None,
            compared: None,
            health: None,
            sensors: None,
            last_gap_at: None,
            last_crc_at: None,
            last_overload_at: Default::default(),
            chosen: Vec::new(),
            window_s,
            paused: false,
            view_end: None,
            focus: Panel::Traces,
            expanded: false,
            all_frequencies: false,
            help: false,
            chooser: None,
            status: String::new(),
            ended: None,
            display_drops: 0,
            bad_samples: 0,
            live: None,
            matrix: None,
            confidence: None,
            note: None,
            warnings_on: Default::default(),
            recorded: Vec::new(),
            markers: 0,
        }
    }

    pub fn paused(&self) -> bool {
        self.paused
    }

    pub fn focus(&self) -> Panel {
        self.focus
    }

    pub fn expanded(&self) -> bool {
        self.expanded
    }

    pub fn help_shown(&self) -> bool {
        self.help
    }

    pub fn window_s(&self) -> f64 {
        self.window_s
    }

    /// Names of the channels shown as traces.
    pub fn chosen(&self) -> Vec<&str> {
        self.chosen
            .iter()
            .filter_map(|&i| self.measured.channels.get(i).map(|c| c.name.as_str()))
            .collect()
    }

    /// Averages in the measured spectra so far.
    pub fn averages(&self) -> usize {
        self.spectra.as_ref().map_or(0, |s| s.averages)
    }

    /// The right edge of the trace window [s].
    pub fn view_end(&self) -> Option<f64> {
        if self.paused {
            self.view_end
        } else {
            self.measured.last_t()
        }
    }

    /// Measured frames held for the traces (bounded by the history).
    pub fn kept_frames(&self) -> usize {
        self.measured.t.len()
    }

    /// The measured band mean of |H1| and of the coherence over the watched band.
    pub fn band_summary(&self) -> Option<(f64, f64)> {
        self.spectra.as_ref().map(|s| (s.band_h1, s.band_coherence))
    }

    pub fn set_display_drops(&mut self, n: u64) {
        self.display_drops = n;
    }

    /// Reacts to one event.
    pub fn handle(&mut self, ev: Event) -> Flow {
        let flow = self.handle_one(ev);
        if self.settings.events.is_some() {
            self.record_warnings();
        }
        flow
    }

    fn handle_one(&mut self, ev: Event) -> Flow {
        match ev {
            Event::Key(k) => return self.key(k),
            Event::Resize | Event::Tick => {}
            Event::Channels {
                source,
                channels,
                fs_hz,
            } => self.channels(source, channels, fs_hz),
            Event::Samples { source, t_s, values } => self.samples(source, &t_s, &values),
            Event::Health(h) => self.health(h),
            Event::Sensors(v) => {
                let warnings = v.warnings();
                self.sensors = Some((v, warnings));
            }
            Event::Confidence(c) => self.confidence = Some(c),
            Event::Status(s) => self.status = s,
            Event::Recorded(events) => self.set_recorded(events),
            Event::End(why) => {
                self.ended = Some(why);
                if self.settings.quit_on_end {
                    return Flow::Quit;
                }
            }
        }
        Flow::Continue
    }

    fn channels(&mut self, source: Source, channels: Vec<ChannelInfo>, fs_hz: f64) {
        let history = self.settings.history_s;
        match source {
            Source::Measured => {
                if self.measured.channels == channels && self.measured.fs_hz == fs_hz {
                    return;
                }
                self.measured.configure(channels, fs_hz, history);
                self.chosen = (0..self.measured.channels.len())
                    .take(self.settings.max_traces)
                    .collect();
                self.welch = self.new_welch(fs_hz);
                self.spectra = None;
                self.pending_exc.clear();
                self.start_matrix(fs_hz);
                self.start_live(fs_hz);
            }
            Source::Simulated => {
                if self.simulated.channels == channels && self.simulated.fs_hz == fs_hz {
                    return;
                }
                self.simulated.configure(channels, fs_hz, history);
                self.welch_sim = self.new_welch(fs_hz);
                self.sim_spectra = None;
                self.pending_exc.clear();
            }
        }
    }

    fn new_welch(&self, fs_hz: f64) -> Option<WelchStream> {
        if !(fs_hz.is_finite() && fs_hz > 0.0) {
            return None;
        }
        let n = super::compare::segment_samples(&self.settings, fs_hz);
        WelchStream::new(WelchSettings {
            average: self.settings.average,
            ..WelchSettings::new(fs_hz, n)
        })
        .ok()
    }

    fn samples(&mut self, source: Source, t: &[f64], values: &[f64]) {
        let stream = match source {
            Source::Measured => &mut self.measured,
            Source::Simulated => &mut self.simulated,
        };
        let n_ch = stream.channels.len();
        let rows = stream.push(t, values);
        if rows == 0 {
            return;
        }
        let values = &values[..rows * n_ch];
        if source == Source::Measured {
            self.feed_matrix(&t[..rows], values, n_ch);
        }
        let column = |s: &Stream, name: &str| -> Option<Vec<f64>> {
            let i = s.index(name)?;
            Some(values.chunks_exact(n_ch).map(|r| r[i]).collect())
        };
        match source {
            Source::Measured => {
                let (Some(x), Some(y)) = (
                    column(&self.measured, &self.settings.excitation),
                    column(&self.measured, &self.settings.response),
                ) else {
                    return;
                };
                if !self.simulated.channels.is_empty() {
                    self.pending_exc.extend(&x);
                    let cap = self.measured.cap;
                    while self.pending_exc.len() > cap {
                        self.pending_exc.pop_front();
                    }
                }
                if self.welch.is_some() {
                    let before = self.welch.as_ref().map_or(0, WelchStream::segments);
                    // Gated: a time gap between samples restarts the grid after it.
                    let dt = 1.0 / self.measured.fs_hz.max(f64::MIN_POSITIVE);
                    let mut from = 0;
                    let mut prev = self.gate_span.map(|s| s.1);
                    for (i, &ti) in t[..rows].iter().enumerate() {
                        if prev.is_some_and(|p| ti - p > 1.5 * dt) {
                            self.feed_measured(&x[from..i], &y[from..i]);
                            self.restart_gate();
                            from = i;
                        }
                        prev = Some(ti);
                    }
                    self.feed_measured(&x[from..], &y[from..]);
                    if let Some(&last) = t[..rows].last() {
                        let first = self.gate_span.map_or(t[0], |s| s.0);
                        self.gate_span = Some((first, last));
                    }
                    if self.welch.as_ref().map_or(0, WelchStream::segments) != before {
                        self.spectra = self.view_of(false);
                    }
                }
                self.step_live(&t[..rows], &x, &y, values, n_ch);
            }
            Source::Simulated => {
                let Some(y) = column(&self.simulated, &self.settings.response) else {
                    return;
                };
                let k = y.len().min(self.pending_exc.len());
                let x: Vec<f64> = self.pending_exc.drain(..k).collect();
                if let Some(w) = self.welch_sim.as_mut() {
                    let before = w.segments();
                    if w.push(&x, &y[..k]).is_err() {
                        self.bad_samples += k as u64;
                    }
                    if w.segments() != before {
                        self.sim_spectra = self.view_of(true);
                    }
                }
            }
        }
    }

    /// Feeds measured excitation and response to the estimate.
    fn feed_measured(&mut self, x: &[f64], y: &[f64]) {
        if let Some(w) = self.welch.as_mut()
            && !x.is_empty()
            && w.push(x, y).is_err()
        {
            self.bad_samples += x.len() as u64;
        }
    }

    /// A fault arrived: the measured estimate drops its partial segment and starts its grid
    /// again with the next sample.
    fn restart_gate(&mut self) {
        if let Some(w) = self.welch.as_mut() {
            w.restart();
            self.gate_restarts += 1;
        }
        // The model's estimate beside it leaves the fault out too (its response to the
        // measured excitation across a gap is no more trustworthy than the measurement).
        if let Some(w) = self.welch_sim.as_mut() {
            w.restart();
        }
    }

    /// Segments kept, and the nominal ones on the span fed, once a fault has restarted the grid.
    fn kept(&self) -> Option<(usize, usize)> {
        let (w, (first, last)) = (self.welch.as_ref()?, self.gate_span?);
        if self.gate_restarts == 0 {
            return None;
        }
        let span = ((last - first) * self.measured.fs_hz).round().max(0.0) as usize + 1;
        Some((w.segments(), w.settings().segments(span).max(w.segments())))
    }

    /// Turns the running estimate into drawable points (runs when an average is added).
    fn view_of(&self, sim: bool) -> Option<SpectraView> {
        let w = if sim {
            self.welch_sim.as_ref()
        } else {
            self.welch.as_ref()
        }?;
        let c = w.estimate().ok()?;
        let coh = c.coherence();
        let (lo, hi) = self.settings.band_hz;
        let mut v = SpectraView {
            averages: c.segments,
            kept: if sim { None } else { self.kept() },
            resolution_hz: c.settings.resolution_hz(),
            ..SpectraView::default()
        };
        let (mut n, mut sc, mut sh) = (0usize, 0.0, 0.0);
        let mut last_coherent: Option<usize> = None;
        for (j, &f) in c.f_hz.iter().enumerate() {
            if f <= 0.0 {
                continue;
            }
            let lf = f.log10();
            let h1 = if c.pxx[j] > 0.0 {
                c.pxy[j].norm() / c.pxx[j]
            } else {
                0.0
            };
            if c.pxx[j] > 0.0 {
                v.pxx.push((lf, c.pxx[j].log10()));
            }
            if c.pyy[j] > 0.0 {
                v.pyy.push((lf, c.pyy[j].log10()));
            }
            if h1 > 0.0 {
                v.h1.push((lf, h1.log10()));
            }
            v.coherence.push((lf, coh[j]));
            if h1 > 0.0 {
                if coh[j] >= self.settings.min_coherence {
                    let phase = c.pxy[j].arg().to_degrees();
                    v.phase_deg
                        .push((lf, if phase <= -180.0 { 180.0 } else { phase }));
                    match v.h1_coherent.last_mut() {
                        Some(run) if last_coherent.is_some_and(|l| l + 1 == j) => run.push((lf, h1.log10())),
                        _ => v.h1_coherent.push(vec![(lf, h1.log10())]),
                    }
                    last_coherent = Some(j);
                } else {
                    v.h1_incoherent.push((lf, h1.log10()));
                }
            }
            if f >= lo && f <= hi {
                n += 1;
                sc += coh[j];
                sh += h1;
            }
        }
        if n > 0 {
            v.band_coherence = sc / n as f64;
            v.band_h1 = sh / n as f64;
        } else {
            v.band_coherence = f64::NAN;
            v.band_h1 = f64::NAN;
        }
        if v.h1_coherent.len() > MAX_COHERENT_RUNS {
            v.h1_coherent = vec![v.h1_coherent.concat()];
            v.coherent_as_points = true;
        }
        v.f_range = (
            c.f_hz.get(1).copied().unwrap_or(1.0).log10(),
            c.f_hz.last().copied().unwrap_or(10.0).max(1e-9).log10(),
        );
        v.band_range = band_view(v.f_range, (lo, hi));
        Some(v)
    }

    fn health(&mut self, h: HealthView) {
        type Counts = std::collections::BTreeMap<String, u64>;
        let went_up = |now: &Counts, old: Option<&Counts>| {
            now.iter()
                .filter(|(k, n)| old.and_then(|o| o.get(*k)).is_none_or(|o| *n > o))
                .map(|(k, _)| k.clone())
                .collect::<Vec<_>>()
        };
        let mut up = went_up(&h.overloads, self.health.as_ref().map(|o| &o.overloads));
        up.extend(went_up(
            &h.stuck_runs,
            self.health.as_ref().map(|o| &o.stuck_runs),
        ));
        for name in up {
            self.last_overload_at.insert(name, h.elapsed_s);
        }
        // A link fault or an overload of the channels estimated restarts the gate's grid (a
        // gap already has, from the samples' times).
        let overloads = |v: &HealthView| {
            [&self.settings.excitation, &self.settings.response]
                .iter()
                .map(|c| v.overloads.get(c.as_str()).copied().unwrap_or(0))
                .sum::<u64>()
        };
        let faulted = self.health.as_ref().is_some_and(|old| {
            h.crc_failures + h.framing_errors + h.resyncs + h.disconnects
                > old.crc_failures + old.framing_errors + old.resyncs + old.disconnects
                || overloads(&h) > overloads(old)
        });
        if faulted {
            self.restart_gate();
            if let Some(m) = self.matrix.as_mut() {
                m.restart();
            }
        }
        if let Some(old) = &self.health {
            if h.gaps > old.gaps || h.disconnects > old.disconnects {
                self.last_gap_at = Some(h.elapsed_s);
            }
            if h.crc_failures > old.crc_failures || h.resyncs > old.resyncs {
                self.last_crc_at = Some(h.elapsed_s);
            }
        } else {
            if h.gaps > 0 {
                self.last_gap_at = Some(h.elapsed_s);
            }
            if h.crc_failures > 0 || h.resyncs > 0 {
                self.last_crc_at = Some(h.elapsed_s);
            }
        }
        self.health = Some(h);
    }

    /// A gap (or a disconnect) in the last five seconds.
    pub fn gap_just_now(&self) -> bool {
        recent(self.last_gap_at, self.health.as_ref())
    }

    /// The channels whose overload or stuck count went up in the last five seconds.
    pub fn overloaded_just_now(&self) -> Vec<&str> {
        self.last_overload_at
            .iter()
            .filter(|(_, t)| recent(Some(**t), self.health.as_ref()))
            .map(|(k, _)| k.as_str())
            .collect()
    }

    /// A CRC failure or resync in the last five seconds.
    pub fn crc_just_now(&self) -> bool {
        recent(self.last_crc_at, self.health.as_ref())
    }

    /// Mean coherence in the watched band is too low (after four averages).
    pub fn coherence_low(&self) -> bool {
        self.spectra.as_ref().is_some_and(|s| {
            s.averages >= 4 && (s.band_coherence.is_nan() || s.band_coherence < self.settings.min_coherence)
        })
    }

    /// The latest precession angle is near the lock angle.
    /// The fields whose sensor's calibration had expired ([`Event::Sensors`]).
    pub fn expired_sensors(&self) -> Vec<&str> {
        self.sensors.as_ref().map_or_else(Vec::new, |(v, _)| {
            crate::sensors::expired(&v.sensors, v.judged_at_ns)
                .into_iter()
                .map(|(f, _)| f)
                .collect()
        })
    }

    pub fn near_lock(&self) -> Option<f64> {
        let i = self.measured.index(&self.settings.precession)?;
        let v = *self.measured.cols.get(i)?.back()?;
        (v.abs() >= self.settings.lock_warn_rad).then_some(v)
    }

    fn key(&mut self, k: KeyEvent) -> Flow {
        if k.kind == KeyEventKind::Release {
            return Flow::Continue;
        }
        if k.modifiers.contains(KeyModifiers::CONTROL) && matches!(k.code, KeyCode::Char('c' | 'q')) {
            return Flow::Quit;
        }
        if let Some(cursor) = self.chooser {
            return self.chooser_key(k, cursor);
        }
        if self.note.is_some() {
            self.note_key(k);
            return Flow::Continue;
        }
        match k.code {
            KeyCode::Char('q') => return Flow::Quit,
            KeyCode::Char('?') | KeyCode::F(1) => self.help = !self.help,
            KeyCode::Esc => {
                if self.help {
                    self.help = false;
                } else {
                    self.expanded = false;
                }
            }
            KeyCode::Char(' ') | KeyCode::Char('p') => self.toggle_pause(),
            KeyCode::Char('+') | KeyCode::Char('=') => self.zoom(0.5),
            KeyCode::Char('-') | KeyCode::Char('_') => self.zoom(2.0),
            KeyCode::Tab => self.focus = self.next_panel(1),
            KeyCode::BackTab => self.focus = self.next_panel(-1),
            KeyCode::Char('e') | KeyCode::Enter => self.expanded = !self.expanded,
            KeyCode::Char('f') => self.all_frequencies = !self.all_frequencies,
            KeyCode::Left | KeyCode::Char('h') => self.pan(-0.25),
            KeyCode::Right | KeyCode::Char('l') => self.pan(0.25),
            KeyCode::PageUp => self.pan(-1.0),
            KeyCode::PageDown => self.pan(1.0),
            KeyCode::Home if self.paused => {
                if let Some(t0) = self.measured.first_t() {
                    self.view_end = Some(t0 + self.window_s);
                }
            }
            KeyCode::End if self.paused => self.view_end = self.measured.last_t(),
            KeyCode::Char('c') if !self.measured.channels.is_empty() => self.chooser = Some(0),
            KeyCode::Char('m') => {
                if self.settings.events.is_some() {
                    self.note = Some(String::new());
                } else {
                    self.status = "markers are for live runs (acquire)".into();
                }
            }
            _ => {}
        }
        Flow::Continue
    }

    fn chooser_key(&mut self, k: KeyEvent, cursor: usize) -> Flow {
        let n = self.measured.channels.len();
        match k.code {
            KeyCode::Char('q') => return Flow::Quit,
            KeyCode::Esc | KeyCode::Char('c') => self.chooser = None,
            KeyCode::Up | KeyCode::Char('k') => self.chooser = Some(cursor.saturating_sub(1)),
            KeyCode::Down | KeyCode::Char('j') => self.chooser = Some((cursor + 1).min(n.saturating_sub(1))),
            KeyCode::Char(' ') | KeyCode::Enter => {
                if let Some(pos) = self.chosen.iter().position(|&i| i == cursor) {
                    // Keep at least one trace.
                    if self.chosen.len() > 1 {
                        self.chosen.remove(pos);
                    }
                } else if cursor < n {
                    if self.chosen.len() >= self.settings.max_traces {
                        self.status = format!("at most {} traces", self.settings.max_traces);
                    } else {
                        self.chosen.push(cursor);
                        self.chosen.sort_unstable();
                    }
                }
            }
            _ => {}
        }
        Flow::Continue
    }

    fn toggle_pause(&mut self) {
        self.paused = !self.paused;
        self.view_end = if self.paused { self.measured.last_t() } else { None };
        if let Some(f) = &self.settings.pause_flag {
            f.store(self.paused, Ordering::Relaxed);
        }
    }

    fn zoom(&mut self, factor: f64) {
        let fs = self.measured.fs_hz.max(1.0);
        let min = (20.0 / fs).max(0.01);
        let max = (self.measured.cap.max(16) as f64 / fs).max(min);
        self.window_s = (self.window_s * factor).clamp(min, max);
    }

    fn pan(&mut self, windows: f64) {
        if !self.paused {
            self.status = "pause (space) to pan".into();
            return;
        }
        let (Some(first), Some(last)) = (self.measured.first_t(), self.measured.last_t()) else {
            return;
        };
        let end = self.view_end.unwrap_or(last) + windows * self.window_s;
        let lo = (first + self.window_s).min(last);
        self.view_end = Some(end.clamp(lo, last));
    }
}

/// The frequency axis of the excited band `band_hz`: an octave wider each side, within
/// `all` (log10 of the first and last bin); `all` itself when the band is outside it.
pub(crate) fn band_view(all: (f64, f64), band_hz: (f64, f64)) -> (f64, f64) {
    let (lo, hi) = band_hz;
    if !(lo > 0.0 && hi > lo && all.0.is_finite() && all.1.is_finite()) {
        return all;
    }
    let a = (lo / 2.0).log10().max(all.0);
    let b = (hi * 2.0).log10().min(all.1);
    if b > a { (a, b) } else { all }
}

impl Dashboard {
    /// The panel `step` places on in the tab order (the matrix only on a platform run).
    fn next_panel(&self, step: isize) -> Panel {
        let mut order = Vec::with_capacity(Panel::ALL.len() + 1);
        for p in Panel::ALL {
            order.push(p);
            if p == Panel::Psd && self.matrix.is_some() {
                order.push(Panel::Matrix);
            }
        }
        let n = order.len() as isize;
        let i = order.iter().position(|&q| q == self.focus).unwrap_or(0) as isize;
        order[(i + step).rem_euclid(n) as usize]
    }
}

fn recent(at: Option<f64>, h: Option<&HealthView>) -> bool {
    match (at, h) {
        (Some(t), Some(h)) => h.elapsed_s - t <= 5.0,
        _ => false,
    }
}
