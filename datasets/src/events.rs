//! The `/events` channel: what happened during a run, beside its frames. Operator markers,
//! the dashboard's warnings, link faults, overloads, limit crossings, trigger captures and the
//! auto-stop, each with a host time, a kind, a level and a one-line text (and, where it has
//! one, the channel it concerns, the value and the device time).
//!
//! The encoding is JSON under a JSON Schema named `foxglove.Log`: Foxglove's log panel shows
//! the events as they are (`timestamp`, `level`, `message`, `name`), and the python `mcap`
//! reader gives each one as a JSON text. It is the one channel of a recording that is not a
//! fixed-layout CDR frame: events are rare, of varying length, and read by people.

use serde::{Deserialize, Serialize};

use crate::error::{DatasetError, Result};

/// The name of the attachment that holds the `limits.toml` a run was checked against (its
/// crossings are the run's `limit` events).
pub const LIMITS_ATTACHMENT: &str = "limits.toml";

/// The topic of a recording's events.
pub const EVENTS_TOPIC: &str = "/events";
/// The schema name: Foxglove's log message, whose panel shows it.
pub const EVENT_SCHEMA_NAME: &str = "foxglove.Log";
/// The schema encoding of `/events`.
pub const EVENT_SCHEMA_ENCODING: &str = "jsonschema";
/// The message encoding of `/events`.
pub const EVENT_MESSAGE_ENCODING: &str = "json";

/// The JSON Schema of an event: Foxglove's `foxglove.Log` fields, then gyrorig's own.
pub const EVENT_SCHEMA: &str = r#"{
  "title": "foxglove.Log",
  "description": "A gyrorig run event: a marker, warning, fault, overload, limit crossing, trigger or auto-stop",
  "type": "object",
  "properties": {
    "timestamp": {
      "type": "object",
      "title": "time",
      "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}
    },
    "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal (foxglove.LogLevel)"},
    "message": {"type": "string", "description": "one line for the operator"},
    "name": {"type": "string", "description": "gyrorig.<kind>"},
    "file": {"type": "string"},
    "line": {"type": "integer", "minimum": 0},
    "kind": {"type": "string", "enum": ["marker", "warning", "fault", "overload", "limit", "trigger", "auto_stop"]},
    "channel": {"type": ["string", "null"], "description": "the field it concerns, if one"},
    "value": {"type": ["number", "null"], "description": "the value that made it, in the field's SI unit"},
    "device_time_s": {"type": ["number", "null"], "description": "the device time it concerns [s], if known"}
  }
}"#;

/// What an event is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// An operator's marker (a key in the dashboard, a signal), with an optional note.
    Marker,
    /// A warning the dashboard showed (when it began).
    Warning,
    /// A link fault: a CRC failure, a resync, a disconnect.
    Fault,
    /// A sample at or beyond its channel's full scale, or a stuck run. By level: error where an
    /// overload run begins (its first sample's device time), info where it ends (the first
    /// sample within range again), warning where a stuck run begins. [`crate::faults`] reads
    /// the runs back from these.
    Overload,
    /// A limit of `limits.toml` crossed (or cleared).
    Limit,
    /// A triggered capture.
    Trigger,
    /// The run stopped itself (confident, or an alarm).
    AutoStop,
}

impl EventKind {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Marker => "marker",
            Self::Warning => "warning",
            Self::Fault => "fault",
            Self::Overload => "overload",
            Self::Limit => "limit",
            Self::Trigger => "trigger",
            Self::AutoStop => "auto_stop",
        }
    }
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// How much an event matters; the numbers are `foxglove.LogLevel`'s.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Level {
    Info,
    Warning,
    Error,
}

impl Level {
    fn code(self) -> u8 {
        match self {
            Self::Info => 2,
            Self::Warning => 3,
            Self::Error => 4,
        }
    }
    fn from_code(code: u8) -> Option<Self> {
        match code {
            1 | 2 => Some(Self::Info),
            3 => Some(Self::Warning),
            4 | 5 => Some(Self::Error),
            _ => None,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Info => "info",
            Self::Warning => "warning",
            Self::Error => "error",
        }
    }
}

/// One event of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Host time [ns since the Unix epoch], the message's `log_time` (as a frame's is).
    pub time_ns: u64,
    pub kind: EventKind,
    pub level: Level,
    /// One line for the operator (no line breaks: they are replaced by spaces).
    pub text: String,
    /// The field it concerns (`precession_angle_rad`), if one.
    pub channel: Option<String>,
    /// The value that made it, in the field's SI unit.
    pub value: Option<f64>,
    /// The device time it concerns [s], if known.
    pub device_time_s: Option<f64>,
}

impl Event {
    /// An event with no channel, value or device time.
    pub fn new(time_ns: u64, kind: EventKind, level: Level, text: impl Into<String>) -> Self {
        Self {
            time_ns,
            kind,
            level,
            text: text.into(),
            channel: None,
            value: None,
            device_time_s: None,
        }
    }

    /// The JSON message of this event.
    pub fn to_json(&self) -> Vec<u8> {
        let wire = Wire {
            timestamp: Stamp {
                sec: self.time_ns / 1_000_000_000,
                nsec: (self.time_ns % 1_000_000_000) as u32,
            },
            level: self.level.code(),
            message: self.text.replace(['\n', '\r'], " "),
            name: format!("gyrorig.{}", self.kind),
            file: String::new(),
            line: 0,
            kind: self.kind,
            channel: self.channel.clone(),
            // JSON has no NaN or infinity: such a value is left out rather than made up.
            value: self.value.filter(|v| v.is_finite()),
            device_time_s: self.device_time_s.filter(|v| v.is_finite()),
        };
        // A struct of strings and numbers always serializes.
        serde_json::to_vec(&wire).unwrap_or_default()
    }

    /// An event from its JSON message (`what` names it in an error).
    pub fn from_json(bytes: &[u8], what: &str) -> Result<Self> {
        let bad = |reason: String| DatasetError::BadEvent {
            what: what.to_owned(),
            reason,
        };
        let w: Wire = serde_json::from_slice(bytes).map_err(|e| bad(e.to_string()))?;
        let level = Level::from_code(w.level).ok_or_else(|| bad(format!("level {} is not 1-5", w.level)))?;
        if w.timestamp.nsec >= 1_000_000_000 {
            return Err(bad(format!(
                "timestamp nsec {} is not below 1e9",
                w.timestamp.nsec
            )));
        }
        let time_ns = w
            .timestamp
            .sec
            .checked_mul(1_000_000_000)
            .and_then(|s| s.checked_add(u64::from(w.timestamp.nsec)))
            .ok_or_else(|| bad(format!("timestamp {} s is beyond 2554", w.timestamp.sec)))?;
        Ok(Self {
            time_ns,
            kind: w.kind,
            level,
            text: w.message,
            channel: w.channel,
            value: w.value,
            device_time_s: w.device_time_s,
        })
    }
}

#[derive(Serialize, Deserialize)]
struct Stamp {
    sec: u64,
    nsec: u32,
}

#[derive(Serialize, Deserialize)]
struct Wire {
    timestamp: Stamp,
    level: u8,
    message: String,
    #[serde(default)]
    name: String,
    #[serde(default)]
    file: String,
    #[serde(default)]
    line: u32,
    kind: EventKind,
    #[serde(default)]
    channel: Option<String>,
    #[serde(default)]
    value: Option<f64>,
    #[serde(default)]
    device_time_s: Option<f64>,
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn an_event_round_trips_and_its_json_is_foxgloves_log() {
        let mut e = Event::new(
            1_734_000_000_123_456_789,
            EventKind::Limit,
            Level::Warning,
            "precession\nover 60°",
        );
        e.channel = Some("precession_angle_rad".into());
        e.value = Some(1.05);
        e.device_time_s = Some(12.5);
        let json = e.to_json();
        let v: serde_json::Value = serde_json::from_slice(&json).unwrap();
        assert_eq!(v["timestamp"]["sec"], 1_734_000_000u64);
        assert_eq!(v["timestamp"]["nsec"], 123_456_789u64);
        assert_eq!(v["level"], 3);
        assert_eq!(v["name"], "gyrorig.limit");
        assert_eq!(v["message"], "precession over 60°");
        let back = Event::from_json(&json, "test").unwrap();
        assert_eq!(
            back,
            Event {
                text: "precession over 60°".into(),
                ..e
            }
        );
    }

    #[test]
    fn a_bad_event_is_an_error_that_names_it() {
        let err = Event::from_json(
            br#"{"timestamp":{"sec":1,"nsec":0},"level":9,"message":"","kind":"marker"}"#,
            "event 3",
        )
        .unwrap_err();
        assert!(
            err.to_string().contains("event 3") && err.to_string().contains("level 9"),
            "{err}"
        );
        let err = Event::from_json(b"{", "event 4").unwrap_err();
        assert!(err.to_string().contains("event 4"), "{err}");
        // A value JSON cannot hold is left out, not written as null-then-misread.
        let mut e = Event::new(5, EventKind::Overload, Level::Error, "x");
        e.value = Some(f64::NAN);
        assert_eq!(Event::from_json(&e.to_json(), "e").unwrap().value, None);
    }
}
