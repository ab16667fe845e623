//! `limits.toml`: warn and alarm levels per channel, checked live on every written sample.
//!
//! ```toml
//! [limit.precession_angle_rad]
//! warn_above = 1.047    # 60°, in the channel's SI unit (after sensors.toml)
//! alarm_above = 1.396   # 80°
//! hysteresis = 0.035    # back by this much to leave a zone (default 0)
//! abs = true            # judge |x| (default false)
//! # warn_below / alarm_below for levels below
//! ```
//!
//! Every key is checked (an unknown one is an error naming it), each channel needs a level,
//! and the levels must be ordered: `alarm_below < warn_below < warn_above < alarm_above` for
//! those given, the hysteresis not negative and smaller than the gap between a channel's levels.
//! A channel the rig's descriptor does not name is an error when the descriptor comes
//! ([`LimitFile::check_fields`]). The zones and crossings are [`state`]'s; [`Monitor`] turns
//! them into `/events` ([`datasets::EventKind::Limit`]).

pub mod state;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::{AcquireError, Result};
pub use state::{Crossing, Levels, LimitState, Zone};

/// A parsed and checked `limits.toml`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LimitFile {
    pub path: PathBuf,
    /// The file's text as read (attached to the recording as [`datasets::LIMITS_ATTACHMENT`]).
    pub text: String,
    /// Channel -> its levels.
    pub limits: BTreeMap<String, Levels>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    #[serde(default)]
    limit: BTreeMap<String, RawLimit>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLimit {
    warn_above: Option<f64>,
    alarm_above: Option<f64>,
    warn_below: Option<f64>,
    alarm_below: Option<f64>,
    #[serde(default)]
    hysteresis: f64,
    #[serde(default)]
    abs: bool,
}

impl LimitFile {
    /// Reads and checks a `limits.toml`.
    pub fn read(path: &Path) -> Result<Self> {
        use std::io::Read;
        let mut text = String::new();
        datasets::open_input(path)?
            .read_to_string(&mut text)
            .map_err(|source| AcquireError::Io {
                what: path.display().to_string(),
                source,
            })?;
        Self::parse(path, &text)
    }

    /// Parses and checks the text of a `limits.toml` read from `path`.
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let raw: RawFile = toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            AcquireError::LimitsFile {
                path: path.to_path_buf(),
                line: line.unwrap_or(0),
                reason: e.message().replace('\n', " "),
            }
        })?;
        if raw.limit.is_empty() {
            return Err(AcquireError::LimitsFile {
                path: path.to_path_buf(),
                line: 0,
                reason: "no [limit.CHANNEL] table".into(),
            });
        }
        let mut limits = BTreeMap::new();
        for (channel, r) in raw.limit {
            let bad = |reason: String| AcquireError::BadLimit {
                path: path.to_path_buf(),
                channel: channel.clone(),
                reason,
            };
            let named = [
                ("alarm_below", r.alarm_below),
                ("warn_below", r.warn_below),
                ("warn_above", r.warn_above),
                ("alarm_above", r.alarm_above),
            ];
            let given: Vec<(&str, f64)> = named.iter().filter_map(|&(n, v)| v.map(|v| (n, v))).collect();
            if given.is_empty() {
                return Err(bad(
                    "no level (warn_above, alarm_above, warn_below or alarm_below)".into(),
                ));
            }
            for &(n, v) in &given {
                if !v.is_finite() {
                    return Err(bad(format!("{n} {v} is not a finite number")));
                }
            }
            for w in given.windows(2) {
                if w[0].1 >= w[1].1 {
                    return Err(bad(format!(
                        "{} {} must be below {} {} (alarm_below < warn_below < warn_above < alarm_above)",
                        w[0].0, w[0].1, w[1].0, w[1].1
                    )));
                }
            }
            if !(r.hysteresis.is_finite() && r.hysteresis >= 0.0) {
                return Err(bad(format!("hysteresis {} must be 0 or more", r.hysteresis)));
            }
            if let Some(w) = given.windows(2).find(|w| w[1].1 - w[0].1 <= r.hysteresis) {
                return Err(bad(format!(
                    "hysteresis {} is not smaller than the gap between {} and {}",
                    r.hysteresis, w[0].0, w[1].0
                )));
            }
            if r.abs && given.iter().any(|&(_, v)| v < 0.0) {
                return Err(bad(
                    "abs = true with a negative level (|x| is never below 0)".into()
                ));
            }
            limits.insert(
                channel.clone(),
                Levels {
                    warn_above: r.warn_above,
                    alarm_above: r.alarm_above,
                    warn_below: r.warn_below,
                    alarm_below: r.alarm_below,
                    hysteresis: r.hysteresis,
                    abs: r.abs,
                },
            );
        }
        Ok(Self {
            path: path.to_path_buf(),
            text: text.to_owned(),
            limits,
        })
    }

    /// Refuses a limit on a channel that is not among `known` (the rig's descriptor).
    pub fn check_fields<'a>(&self, known: impl Iterator<Item = &'a str> + Clone) -> Result<()> {
        for channel in self.limits.keys() {
            if !known.clone().any(|k| k == channel) {
                return Err(AcquireError::LimitChannel {
                    path: self.path.clone(),
                    channel: channel.clone(),
                    channels: known.collect::<Vec<_>>().join(", "),
                });
            }
        }
        Ok(())
    }
}

/// The first alarm of a run stopped by it (`--stop-on-alarm`).
#[derive(Debug, Clone, PartialEq)]
pub struct AlarmStop {
    pub channel: String,
    pub value: f64,
    pub level: f64,
    pub above: bool,
    pub device_time_s: f64,
}

impl AlarmStop {
    /// One line for the summary.
    pub fn line(&self) -> String {
        format!(
            "stopped on alarm: {} = {} {} {} at {:.3} s (device time)",
            self.channel,
            self.value,
            if self.above { "above" } else { "below" },
            self.level,
            self.device_time_s
        )
    }
}

/// The limits of a run, against the channels of its descriptor: each written sample in,
/// limit events out.
#[derive(Debug, Clone)]
pub struct Monitor {
    /// (column in the descriptor's rows, channel, state).
    watched: Vec<(usize, String, LimitState)>,
}

impl Monitor {
    /// The monitor of `file` over a rig whose rows hold `channels` in this order.
    pub fn new(file: &LimitFile, channels: &[&str]) -> Result<Self> {
        file.check_fields(channels.iter().copied())?;
        let watched = file
            .limits
            .iter()
            .filter_map(|(name, levels)| {
                let col = channels.iter().position(|c| c == name)?;
                Some((col, name.clone(), LimitState::new(*levels)))
            })
            .collect();
        Ok(Self { watched })
    }

    /// Feeds rows of `n_ch` values with their device times; `crossed` gets every crossing with
    /// its channel and device time, in sample order.
    pub fn feed(
        &mut self,
        device_s: &[f64],
        values: &[f64],
        n_ch: usize,
        crossed: &mut dyn FnMut(&str, &Crossing, f64),
    ) {
        if n_ch == 0 {
            return;
        }
        for (row, &t) in values.chunks_exact(n_ch).zip(device_s) {
            for (col, name, state) in &mut self.watched {
                if let Some(c) = row.get(*col).and_then(|&v| state.step(v)) {
                    crossed(name, &c, t);
                }
            }
        }
    }

    /// The channels out of their normal zone, for the live view: "ALARM precession_angle_rad".
    pub fn active(&self) -> Vec<String> {
        self.watched
            .iter()
            .filter(|(_, _, s)| s.zone != Zone::Normal)
            .map(|(_, n, s)| format!("{} {n}", s.zone.name()))
            .collect()
    }
}

/// The `/events` event of a crossing on `channel` at host time `time_ns`: kind `limit`, level
/// error (into alarm), warning (into warn) or info (back to normal).
pub fn crossing_event(
    channel: &str,
    c: &Crossing,
    device_time_s: f64,
    time_ns: u64,
    abs: bool,
) -> datasets::Event {
    use datasets::{Event, EventKind, Level};
    let level = match c.to {
        Zone::Alarm => Level::Error,
        Zone::Warn => Level::Warning,
        Zone::Normal => Level::Info,
    };
    let what = if abs {
        format!("|{channel}|")
    } else {
        channel.to_owned()
    };
    let side = if c.above { "above" } else { "below" };
    let text = if c.to > c.from {
        format!("{what} {}: {} {side} {}", c.to.name(), c.value, c.level)
    } else {
        let back = if c.above { "below" } else { "above" };
        format!(
            "{what} back to {} from {}: {} {back} {} by the hysteresis",
            c.to.name(),
            c.from.name(),
            c.value,
            c.level
        )
    };
    let mut e = Event::new(time_ns, EventKind::Limit, level, text);
    e.channel = Some(channel.to_owned());
    e.value = Some(c.value);
    e.device_time_s = Some(device_time_s);
    e
}

impl Monitor {
    /// Whether `channel`'s levels judge |x|.
    pub fn is_abs(&self, channel: &str) -> bool {
        self.watched.iter().any(|(_, n, s)| n == channel && s.levels.abs)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn parse(text: &str) -> Result<LimitFile> {
        LimitFile::parse(Path::new("limits.toml"), text)
    }

    #[test]
    fn a_file_with_levels_parses_and_bad_ones_name_the_problem() {
        let f = parse(
            "[limit.precession_angle_rad]\nwarn_above = 1.047\nalarm_above = 1.396\nhysteresis = 0.035\nabs = true\n",
        )
        .unwrap();
        let l = f.limits["precession_angle_rad"];
        assert_eq!(
            (l.warn_above, l.alarm_above, l.abs),
            (Some(1.047), Some(1.396), true)
        );
        for (text, words) in [
            ("[limit.x]\nwarn_abve = 1\n", vec!["limits.toml", "warn_abve"]),
            ("[limit.x]\nhysteresis = 0.1\n", vec!["x", "no level"]),
            (
                "[limit.x]\nwarn_above = 2\nalarm_above = 1\n",
                vec!["x", "warn_above 2 must be below alarm_above 1"],
            ),
            (
                "[limit.x]\nwarn_below = 1\nwarn_above = 0.5\n",
                vec!["warn_below 1 must be below warn_above"],
            ),
            (
                "[limit.x]\nwarn_above = 1\nalarm_above = 1.1\nhysteresis = 0.2\n",
                vec!["hysteresis 0.2"],
            ),
            (
                "[limit.x]\nwarn_above = 1\nhysteresis = -1\n",
                vec!["hysteresis -1"],
            ),
            ("[limit.x]\nwarn_below = -1\nabs = true\n", vec!["abs"]),
            ("[limits.x]\nwarn_above = 1\n", vec!["limits"]),
            ("", vec!["no [limit.CHANNEL]"]),
        ] {
            let e = parse(text).unwrap_err().to_string();
            assert!(!e.contains('\n'), "{e}");
            for w in words {
                assert!(e.contains(w), "{text:?}: {e}");
            }
        }
    }

    #[test]
    fn a_channel_the_rig_does_not_have_is_an_error_naming_both() {
        let f = parse("[limit.gyro_lock]\nwarn_above = 0.5\n").unwrap();
        let e = Monitor::new(&f, &["base_angle_rad", "frame_angle_rad"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("gyro_lock") && e.contains("frame_angle_rad"), "{e}");
    }

    #[test]
    fn the_monitor_reports_crossings_in_sample_order_with_their_times() {
        let f = parse("[limit.b]\nwarn_above = 1.0\nalarm_above = 2.0\nhysteresis = 0.5\n").unwrap();
        let mut m = Monitor::new(&f, &["a", "b"]).unwrap();
        let t = [0.0, 0.1, 0.2, 0.3];
        // 1.4 leaves the alarm (not above 2.0 - 0.5), holds warn (above 1.0 - 0.5).
        let rows = [9.0, 1.5, 9.0, 2.5, 9.0, 1.4, 9.0, 0.4];
        let mut got = Vec::new();
        m.feed(&t, &rows, 2, &mut |ch, c, t| {
            got.push((ch.to_owned(), c.to, c.value, t))
        });
        assert_eq!(
            got,
            vec![
                ("b".into(), Zone::Warn, 1.5, 0.0),
                ("b".into(), Zone::Alarm, 2.5, 0.1),
                ("b".into(), Zone::Warn, 1.4, 0.2),
                ("b".into(), Zone::Normal, 0.4, 0.3),
            ]
        );
        assert!(m.active().is_empty());
        let e = crossing_event("b", &m.clone().watched[0].2.step(3.0).unwrap(), 1.0, 5, false);
        assert_eq!(e.level, datasets::Level::Error);
        assert_eq!(e.text, "b ALARM: 3 above 2");
    }
}
