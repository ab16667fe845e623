//! The confidence meter of a live run: [`analysis::confidence::Meter`] fed from the logger's
//! sample tap (every written sample, whether or not a dashboard shows them), read by the
//! plain status line, the dashboard and the summary. With `--until-confident` it ends the run
//! through the run's stop flag, as `q` and Ctrl-C do, and records an `auto_stop` event.
//!
//! The meter estimates the profile's excitation -> response transmission with the report's
//! definitions (Hann, half overlap, linear mean) on segments of [`Tracker::nperseg`] samples,
//! so `analyze report --nperseg N` on the recording checks the same numbers.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex, MutexGuard};

use analysis::confidence::{Meter, MeterStatus, Prediction, Target, percent};
use analysis::spectral::WelchSettings;

use crate::logger::SampleTap;

/// Samples held before the channels are known (the first snapshot): about a minute at 1 kHz
/// of 16 channels; beyond that the meter starts later.
const PENDING_VALUES: usize = 1 << 20;

/// The data time after which the prediction is kept for the summary [s].
pub const PREDICT_AT_S: f64 = 10.0;

/// What the tracker is set up with.
#[derive(Debug, Clone)]
pub struct TrackerSettings {
    pub target: Target,
    /// The transmission's input and output fields.
    pub excitation: String,
    pub response: String,
    /// Welch segment length [samples]; `None`: the dashboard's (2 s, rounded up to a power of two).
    pub nperseg: Option<usize>,
    /// Set the stop flag once every band is met (`--until-confident`).
    pub stop_when_met: bool,
}

/// The meter of one run; shared between the tap (writer thread) and the status readers.
#[derive(Debug)]
pub struct Tracker {
    settings: TrackerSettings,
    columns: Option<(usize, usize, usize)>,
    meter: Option<Meter>,
    pending: Vec<(Vec<f64>, Vec<f64>)>,
    pending_values: usize,
    /// Why there is no meter (a missing field, a bad rate), once.
    problem: Option<String>,
    rejected_batches: u64,
    stopped: bool,
    stop: Option<&'static AtomicBool>,
    events: Option<Sender<datasets::Event>>,
}

/// The tracker as the run shares it.
pub type Shared = Arc<Mutex<Tracker>>;

/// Locks `t`, a poisoned lock taken as it is (the meter's state stays consistent: it is
/// replaced whole per average).
pub fn lock(t: &Shared) -> MutexGuard<'_, Tracker> {
    t.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Tracker {
    /// A tracker; `stop` is the run's stop flag (set when met, if `stop_when_met`).
    pub fn new(settings: TrackerSettings, stop: &'static AtomicBool) -> Shared {
        Arc::new(Mutex::new(Self {
            settings,
            columns: None,
            meter: None,
            pending: Vec::new(),
            pending_values: 0,
            problem: None,
            rejected_batches: 0,
            stopped: false,
            stop: Some(stop),
            events: None,
        }))
    }

    /// Where the `auto_stop` event goes (the logger's event sender).
    pub fn set_events(&mut self, tx: Sender<datasets::Event>) {
        self.events = Some(tx);
    }

    pub fn target(&self) -> &Target {
        &self.settings.target
    }

    /// The segment length at `fs_hz`.
    pub fn nperseg(&self, fs_hz: f64) -> usize {
        self.settings
            .nperseg
            .unwrap_or_else(|| analysis::tui::segment_samples(&analysis::tui::Settings::default(), fs_hz))
    }

    /// The segment length in use (once the channels are known).
    pub fn nperseg_used(&self) -> Option<usize> {
        self.meter.as_ref().map(|m| m.settings().nperseg)
    }

    /// Sets the channels (the descriptor's, in row order) and the rate, once: the samples
    /// held so far are fed then.
    pub fn configure(&mut self, channels: &[String], fs_hz: f64) {
        if self.columns.is_some() || self.problem.is_some() || channels.is_empty() || fs_hz <= 0.0 {
            return;
        }
        let find = |name: &str| channels.iter().position(|c| c == name);
        let (Some(x), Some(y)) = (find(&self.settings.excitation), find(&self.settings.response)) else {
            self.problem = Some(format!(
                "no confidence meter: the rig has no {} or {}",
                self.settings.excitation, self.settings.response
            ));
            return;
        };
        let ws = WelchSettings::new(fs_hz, self.nperseg(fs_hz));
        match Meter::new(ws, self.settings.target.clone()) {
            Ok(m) => self.meter = Some(m),
            Err(e) => {
                self.problem = Some(format!("no confidence meter: {}", datasets::error_line(&e)));
                return;
            }
        }
        self.columns = Some((x, y, channels.len()));
        for (t, v) in std::mem::take(&mut self.pending) {
            self.feed(&t, &v);
        }
    }

    /// Takes one written batch: device times and rows of values.
    pub fn feed(&mut self, t: &[f64], values: &[f64]) {
        let (Some((xi, yi, n_ch)), Some(m)) = (self.columns, self.meter.as_mut()) else {
            if self.problem.is_none() && self.pending_values + values.len() <= PENDING_VALUES {
                self.pending_values += values.len();
                self.pending.push((t.to_vec(), values.to_vec()));
            }
            return;
        };
        let rows = t.len().min(values.len() / n_ch);
        let (x, y): (Vec<f64>, Vec<f64>) = values
            .chunks_exact(n_ch)
            .take(rows)
            .map(|r| (r[xi], r[yi]))
            .unzip();
        match m.feed(&x, &y) {
            Ok(true) => {}
            Ok(false) => return,
            Err(_) => {
                self.rejected_batches += 1;
                return;
            }
        }
        if self.settings.stop_when_met && !self.stopped && m.met_at().is_some() {
            self.stopped = true;
            if let Some(s) = self.stop {
                s.store(true, Ordering::SeqCst);
            }
            if let (Some(tx), Some(st)) = (&self.events, m.met_at()) {
                let now = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
                let mut e = datasets::Event::new(
                    now,
                    datasets::EventKind::AutoStop,
                    datasets::Level::Info,
                    format!("confident: {}", reached(st, &self.settings.target)),
                );
                e.device_time_s = t.last().copied().filter(|v| v.is_finite());
                let _ = tx.send(e);
            }
        }
    }

    /// The latest status (`None` before the first average).
    pub fn status(&self) -> Option<&MeterStatus> {
        self.meter.as_ref().and_then(Meter::status)
    }

    /// The status when every band was first met.
    pub fn met_at(&self) -> Option<&MeterStatus> {
        self.meter.as_ref().and_then(Meter::met_at)
    }

    /// The prediction made after [`PREDICT_AT_S`] of data.
    pub fn prediction(&self) -> Option<Prediction> {
        self.meter.as_ref().and_then(|m| m.prediction_after(PREDICT_AT_S))
    }

    /// The run stopped itself.
    pub fn stopped(&self) -> bool {
        self.stopped
    }

    /// The compact form for the plain status line.
    pub fn line(&self) -> String {
        match (self.status(), &self.problem) {
            (_, Some(p)) => p.clone(),
            (Some(s), None) => s.line(&self.settings.target),
            (None, None) => "ε: waiting for the first average".into(),
        }
    }

    /// The summary's lines: what was reached, when, and the prediction after 10 s;
    /// `max_duration` when the run ended by it [s].
    pub fn summary(&self, until_confident: bool, max_duration: Option<f64>) -> String {
        let target = &self.settings.target;
        let mut s = String::new();
        if let Some(p) = &self.problem {
            return format!("{p}\n");
        }
        let seg = self.nperseg_used().map_or(String::new(), |n| {
            format!(" (nperseg {n}: check with `analyze report --nperseg {n}`)")
        });
        match (self.met_at(), self.status()) {
            (Some(m), _) => s.push_str(&format!(
                "confident after {:.1} s of data{seg}: {}\n",
                m.data_s,
                reached(m, target)
            )),
            (None, Some(st)) => {
                let why = match (until_confident, max_duration) {
                    (true, Some(d)) => format!("--max-duration {d} s came first"),
                    (true, None) => "the run ended first: Ctrl-C, q or the source".into(),
                    (false, _) => "not reached".into(),
                };
                s.push_str(&format!(
                    "tolerances NOT met ({why}) after {:.1} s of data{seg}: {}",
                    st.data_s,
                    reached(st, target)
                ));
                match st.needed_s {
                    Some(n) => s.push_str(&format!("; about {n:.0} s of data would do\n")),
                    None => s.push('\n'),
                }
            }
            (None, None) => s.push_str("tolerances NOT met: no average was complete\n"),
        }
        if let Some(p) = self.prediction() {
            match p.needed_s {
                Some(n) => s.push_str(&format!(
                    "  predicted after {:.1} s of data: {n:.1} s in all\n",
                    p.data_s
                )),
                None => s.push_str(&format!(
                    "  no prediction after {:.1} s of data: coherence below its limit\n",
                    p.data_s
                )),
            }
        }
        s
    }

    /// The summary for `--json`.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "target": self.settings.target,
            "nperseg": self.nperseg_used(),
            "met": self.met_at().is_some(),
            "stopped_itself": self.stopped,
            "met_at": self.met_at(),
            "last": self.status(),
            "predicted_after_10s": self.prediction(),
            "problem": self.problem,
            "rejected_batches": self.rejected_batches,
        })
    }
}

/// `5-9 Hz: ε 4.9% <= 5.0% (±9.6% at 95 %), coherence 0.89 >= 0.5; ...`
fn reached(s: &MeterStatus, t: &Target) -> String {
    s.bands
        .iter()
        .map(|b| {
            let e = &b.error;
            format!(
                "{}-{} Hz: |H1| random error {} {} {} (±{} at 95 %), coherence {:.3} {} {}",
                e.band.lo_hz,
                e.band.hi_hz,
                percent(e.error),
                if e.error <= t.max_error { "<=" } else { ">" },
                percent(t.max_error),
                percent(b.half_width_95),
                e.mean_coherence,
                if e.coherent(t.min_coherence) { ">=" } else { "<" },
                t.min_coherence
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// The logger's tap that feeds `tracker`, then `next` (the dashboard's), if any.
pub fn tap(tracker: &Shared, mut next: Option<Box<SampleTap<'static>>>) -> Box<SampleTap<'static>> {
    let tracker = Arc::clone(tracker);
    Box::new(move |t: &[f64], v: &[f64]| {
        lock(&tracker).feed(t, v);
        if let Some(n) = next.as_mut() {
            n(t, v);
        }
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;
    use analysis::metrics::Band;

    fn settings(stop_when_met: bool) -> TrackerSettings {
        TrackerSettings {
            target: Target {
                max_error: 0.05,
                min_coherence: 0.5,
                bands: vec![Band::parse("20-200").unwrap()],
            },
            excitation: "x".into(),
            response: "y".into(),
            nperseg: Some(256),
            stop_when_met,
        }
    }

    /// Rows (t, [junk, y, x]) of a white x and y = x + 0.3 noise, from a fixed generator.
    fn batch(from: usize, n: usize) -> (Vec<f64>, Vec<f64>) {
        let r = |i: usize, k: u64| {
            let h = (i as u64 ^ k).wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(23);
            (h >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let t = (from..from + n).map(|i| i as f64 / 1000.0).collect();
        let v = (from..from + n)
            .flat_map(|i| [7.0, r(i, 1) + 0.3 * r(i, 2), r(i, 1)])
            .collect();
        (t, v)
    }

    #[test]
    fn samples_before_the_channels_are_kept_and_the_run_stops_once_met() {
        static STOP: AtomicBool = AtomicBool::new(false);
        let shared = Tracker::new(settings(true), &STOP);
        let (tx, rx) = std::sync::mpsc::channel();
        lock(&shared).set_events(tx);
        let mut tap = tap(&shared, None);
        let (t, v) = batch(0, 3000);
        tap(&t, &v);
        assert!(lock(&shared).status().is_none(), "no channels yet");
        let names: Vec<String> = ["junk", "y", "x"].iter().map(|s| s.to_string()).collect();
        lock(&shared).configure(&names, 1000.0);
        // The held samples went in: 3000 samples of 256-sample segments at half overlap.
        let s = lock(&shared).status().unwrap().clone();
        assert_eq!(s.segments, (3000 - 128) / 128);
        assert!(!s.met && !STOP.load(Ordering::SeqCst));
        let mut at = 3000;
        while !STOP.load(Ordering::SeqCst) && at < 1_000_000 {
            let (t, v) = batch(at, 500);
            tap(&t, &v);
            at += 500;
        }
        let tr = lock(&shared);
        assert!(tr.stopped() && tr.met_at().is_some_and(|m| m.bands[0].error.error <= 0.05));
        let e = rx.try_recv().unwrap();
        assert_eq!(e.kind, datasets::EventKind::AutoStop);
        assert!(
            e.text.starts_with("confident: 20-200 Hz: |H1| random error"),
            "{}",
            e.text
        );
        assert!(
            tr.summary(true, None).starts_with("confident after "),
            "{}",
            tr.summary(true, None)
        );
        assert_eq!(tr.to_json()["met"], true);
        assert_eq!(tr.nperseg_used(), Some(256));
    }

    #[test]
    fn a_rig_without_the_fields_says_so_and_never_stops() {
        static STOP: AtomicBool = AtomicBool::new(false);
        let shared = Tracker::new(settings(true), &STOP);
        lock(&shared).configure(&["a".to_string(), "b".to_string()], 1000.0);
        let (t, v) = batch(0, 100);
        lock(&shared).feed(&t, &v[..200]);
        let tr = lock(&shared);
        assert_eq!(tr.line(), "no confidence meter: the rig has no x or y");
        assert!(tr.summary(true, None).contains("no confidence meter") && !STOP.load(Ordering::SeqCst));
    }
}
