//! The rig's sensors (its rig record's `sensors`, from `sensors.toml`) as the report and the
//! dashboard show them: one line each, and a warning for each calibration that had run out
//! at an instant (the run's start for a recording, now for a live run).

use std::collections::BTreeMap;

use datasets::Sensor;

/// The sensors of a run and the instant their calibrations are judged at.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SensorsView {
    /// Field name -> its sensor.
    pub sensors: BTreeMap<String, Sensor>,
    /// ns since the Unix epoch (UTC).
    pub judged_at_ns: i64,
    /// What that instant is, for the warning: `the run's start`, `today`.
    pub judged_at: String,
}

impl SensorsView {
    /// The warning of each sensor whose calibration had run out at the instant, in field
    /// order: `calibration expired: FIELD (serial S) was due D, before the run's start`.
    pub fn warnings(&self) -> Vec<String> {
        expired(&self.sensors, self.judged_at_ns)
            .into_iter()
            .map(|(field, s)| {
                format!(
                    "calibration expired: {field} (serial {}) was due {}, before {}",
                    or_dash(&s.serial),
                    s.due_date().unwrap_or_default(),
                    self.judged_at
                )
            })
            .collect()
    }
}

/// The sensors whose calibration had run out at `at_ns` (ns since the epoch), in field order.
pub fn expired(sensors: &BTreeMap<String, Sensor>, at_ns: i64) -> Vec<(&str, &Sensor)> {
    sensors
        .iter()
        .filter(|(_, s)| s.expired_at(at_ns) == Some(true))
        .map(|(f, s)| (f.as_str(), s))
        .collect()
}

fn or_dash(s: &str) -> &str {
    if s.trim().is_empty() { "-" } else { s }
}

/// `10.2 mV/rad`: the sensitivity with its units (source units per SI unit).
pub fn sensitivity(s: &Sensor) -> String {
    match (s.source_unit.trim(), s.unit.trim()) {
        ("", "") => format!("{}", s.sensitivity),
        ("", u) => format!("{} per {u}", s.sensitivity),
        (src, u) => format!("{} {src}/{u}", s.sensitivity),
    }
}

/// `±0.5 rad`, or `-` without a full scale.
pub fn full_scale(s: &Sensor) -> String {
    s.full_scale.map_or_else(
        || "-".into(),
        |v| format!("±{v} {}", s.unit).trim_end().to_owned(),
    )
}

/// One sensor on one line: model, serial, sensitivity, offset, full scale, calibrated, due.
pub fn describe(s: &Sensor) -> String {
    let mut line = format!(
        "{}, serial {}: sensitivity {}",
        or_dash(&s.model),
        or_dash(&s.serial),
        sensitivity(s)
    );
    if s.offset != 0.0 {
        line += &format!(", offset {} {}", s.offset, s.source_unit);
    }
    line += &format!(
        ", full scale {}, calibrated {}, due {}",
        full_scale(s),
        or_dash(&s.calibrated),
        s.due_date().unwrap_or_else(|| "-".into())
    );
    line
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn sensor(calibrated: &str) -> Sensor {
        Sensor {
            sensitivity: 10.2,
            source_unit: "mV".into(),
            unit: "rad".into(),
            serial: "SN-7".into(),
            model: "RVDT-2".into(),
            calibrated: calibrated.into(),
            interval_days: Some(365),
            full_scale: Some(0.5),
            ..Sensor::default()
        }
    }

    #[test]
    fn an_expired_calibration_is_warned_naming_field_serial_and_due_date() {
        // 2026-01-01T00:00:00Z; calibrated 2024-06-01 + 365 days = due 2025-06-01.
        let at = 1_767_225_600_000_000_000;
        let view = SensorsView {
            sensors: BTreeMap::from([
                ("base_angle_rad".to_owned(), sensor("2025-09-01")),
                ("frame_angle_rad".to_owned(), sensor("2024-06-01")),
            ]),
            judged_at_ns: at,
            judged_at: "the run's start".into(),
        };
        assert_eq!(
            view.warnings(),
            ["calibration expired: frame_angle_rad (serial SN-7) was due 2025-06-01, before the run's start"]
        );
        assert_eq!(
            describe(&sensor("2024-06-01")),
            "RVDT-2, serial SN-7: sensitivity 10.2 mV/rad, full scale ±0.5 rad, calibrated 2024-06-01, due 2025-06-01"
        );
    }
}
