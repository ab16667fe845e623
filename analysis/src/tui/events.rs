//! The dashboard's part in a run's `/events`: the warnings as data (drawn by the view, and in
//! a live run sent once as they begin and once as they clear), the operator's marker prompt
//! (`m`), and a playback's recorded events shown as they pass.

use ratatui::crossterm::event::{KeyCode, KeyEvent};

use super::app::Dashboard;

/// A warning the title shows: what it is about (`key`, stable while it lasts) and its text.
#[derive(Debug, Clone, PartialEq)]
pub struct Warning {
    /// The kind and what it concerns ("NEAR LOCK precession_angle_rad"): a warning begins and
    /// clears by its key, while its text may change (the angle now).
    pub key: String,
    pub text: String,
    pub channel: Option<String>,
    pub value: Option<f64>,
}

/// The longest operator note [characters].
pub const NOTE_MAX: usize = 200;

impl Dashboard {
    /// The note being typed after `m`, if the prompt is open.
    pub fn note(&self) -> Option<&str> {
        self.note.as_deref()
    }

    /// The warnings the title shows now. Each names what it concerns: the link (every
    /// channel), the transmission's pair of channels, or the one channel.
    pub fn warnings(&self) -> Vec<Warning> {
        let mut w = Vec::new();
        let mut add = |key: String, text: String, channel: Option<&str>, value: Option<f64>| {
            w.push(Warning {
                key,
                text,
                channel: channel.map(str::to_owned),
                value,
            });
        };
        if self.gap_just_now() {
            add("LINK GAP".into(), "LINK GAP".into(), None, None);
        }
        if self.crc_just_now() {
            add("LINK CRC".into(), "LINK CRC".into(), None, None);
        }
        if self.coherence_low() {
            let (lo, hi) = self.settings.band_hz;
            let s = &self.settings;
            add(
                format!("LOW COHERENCE {}→{}", s.excitation, s.response),
                format!("LOW COHERENCE {}→{} in {lo}-{hi} Hz", s.excitation, s.response),
                Some(&s.response),
                self.spectra.as_ref().map(|v| v.band_coherence),
            );
        }
        if let Some(v) = self.near_lock() {
            let p = &self.settings.precession;
            add(
                format!("NEAR LOCK {p}"),
                format!("{p} {:.0} deg NEAR LOCK", v.to_degrees()),
                Some(p),
                Some(v),
            );
        }
        let overloaded = self.overloaded_just_now();
        if !overloaded.is_empty() {
            let text = format!("OVERLOAD {}", overloaded.join(", "));
            let one = (overloaded.len() == 1).then(|| overloaded[0]);
            add(text.clone(), text, one, None);
        }
        let expired = self.expired_sensors();
        if !expired.is_empty() {
            let text = format!("CALIBRATION EXPIRED: {}", expired.join(", "));
            add(text.clone(), text, None, None);
        }
        w
    }

    /// Sends a warning once when it begins and once when it clears (a live run).
    pub(crate) fn record_warnings(&mut self) {
        let Some(tx) = self.settings.events.clone() else {
            return;
        };
        let now = self.warnings();
        let now_ns = wall_ns();
        for w in &now {
            if !self.warnings_on.contains_key(&w.key) {
                self.warnings_on.insert(w.key.clone(), w.text.clone());
                let mut e = datasets::Event::new(
                    now_ns,
                    datasets::EventKind::Warning,
                    datasets::Level::Warning,
                    w.text.clone(),
                );
                e.channel = w.channel.clone();
                e.value = w.value;
                let _ = tx.send(e);
            }
        }
        let gone: Vec<String> = self
            .warnings_on
            .keys()
            .filter(|k| !now.iter().any(|w| &w.key == *k))
            .cloned()
            .collect();
        for k in gone {
            if let Some(text) = self.warnings_on.remove(&k) {
                let e = datasets::Event::new(
                    now_ns,
                    datasets::EventKind::Warning,
                    datasets::Level::Info,
                    format!("cleared: {text}"),
                );
                let _ = tx.send(e);
            }
        }
    }

    /// The recorded events the playback has passed in the last `within_s` of its time.
    pub fn recent_events(&self, within_s: f64) -> Vec<&(f64, datasets::Event)> {
        let Some(t) = self.view_end() else {
            return Vec::new();
        };
        let end = self.recorded.partition_point(|(te, _)| *te <= t);
        self.recorded[..end]
            .iter()
            .rev()
            .take_while(|(te, _)| t - te <= within_s)
            .collect()
    }

    /// A recording's events on the traces' time axis, their device time (the producer gives
    /// one to those without: `analyze tui` maps their host time through the frames).
    pub(crate) fn set_recorded(&mut self, events: Vec<datasets::Event>) {
        let mut v: Vec<(f64, datasets::Event)> = events
            .into_iter()
            .filter_map(|e| e.device_time_s.filter(|t| t.is_finite()).map(|t| (t, e)))
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        self.recorded = v;
    }

    /// The note prompt: text, Backspace, Enter records the marker, Esc cancels.
    pub(crate) fn note_key(&mut self, k: KeyEvent) {
        let Some(note) = self.note.as_mut() else { return };
        match k.code {
            KeyCode::Esc => {
                self.note = None;
                self.status = "marker cancelled".into();
            }
            KeyCode::Enter => {
                let text = self.note.take().unwrap_or_default();
                let text = text.trim();
                self.markers += 1;
                let line = if text.is_empty() {
                    format!("marker {}", self.markers)
                } else {
                    format!("marker {}: {text}", self.markers)
                };
                if let Some(tx) = &self.settings.events {
                    let e = datasets::Event::new(
                        wall_ns(),
                        datasets::EventKind::Marker,
                        datasets::Level::Info,
                        line.clone(),
                    );
                    self.status = if tx.send(e).is_ok() {
                        match self.view_end() {
                            Some(t) => format!("{line} recorded at t = {t:.2} s"),
                            None => format!("{line} recorded"),
                        }
                    } else {
                        "the run has ended: marker not recorded".into()
                    };
                }
            }
            KeyCode::Backspace => {
                note.pop();
            }
            KeyCode::Char(c) if !c.is_control() && note.chars().count() < NOTE_MAX => note.push(c),
            _ => {}
        }
    }
}

/// The host's wall clock [ns since the Unix epoch], as the logger stamps frames (0 before it).
fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}
