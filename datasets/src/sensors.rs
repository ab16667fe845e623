//! `sensors.toml`: the calibration of a rig's sensors, one table per recording field.
//!
//! ```toml
//! # The frame angle encoder: 1000 counts per rad, zero at count 12.
//! [sensor.frame_angle_rad]
//! sensitivity = 1000.0        # source units per SI unit (required, finite, non-zero)
//! source_unit = "counts"      # the unit of the raw values (checked against the source's unit)
//! unit = "rad"                # the SI unit of the field (required)
//! offset = 12                 # the source value at zero, in source units (default 0)
//! serial = "ENC-0042"
//! model = "AMT-103"
//! calibrated = 2025-06-01     # a TOML date, or the text "2025-06-01"
//! interval_days = 365         # valid through calibrated + interval_days
//! full_scale = 0.6            # |SI value| up to this, in the SI unit
//! ```
//!
//! `SI = (source - offset) / sensitivity` ([`Sensor`]). The table key is the field name of the
//! recording (`datasets import`'s field, `acquire`'s channel). Every key is checked: a key this
//! format does not know is an error (a misspelt `sensitivty` must not drop a calibration
//! silently), and so is a sensitivity that is zero or not finite, or a date that is no date.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::{DatasetError, Result};
use crate::meta::{Calibration, RigInfo, Sensor, civil_day};

/// The name of the attachment that holds the `sensors.toml` a recording was calibrated with.
pub const SENSORS_ATTACHMENT: &str = "sensors.toml";

/// A parsed and checked `sensors.toml`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SensorFile {
    /// Where it was read from (for error messages).
    pub path: PathBuf,
    /// The file's text, as it was read (kept in the rig record and attached).
    pub text: String,
    /// Field name -> its sensor.
    pub sensors: BTreeMap<String, Sensor>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    #[serde(default)]
    sensor: BTreeMap<String, RawSensor>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSensor {
    sensitivity: f64,
    #[serde(default)]
    source_unit: String,
    unit: String,
    #[serde(default)]
    offset: f64,
    #[serde(default)]
    serial: String,
    #[serde(default)]
    model: String,
    calibrated: Option<toml::Value>,
    interval_days: Option<u32>,
    full_scale: Option<f64>,
}

impl SensorFile {
    /// Reads and checks a `sensors.toml`.
    pub fn read(path: &Path) -> Result<Self> {
        use std::io::Read;
        let mut text = String::new();
        crate::open_input(path)?
            .read_to_string(&mut text)
            .map_err(|source| DatasetError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        Self::parse(path, &text)
    }

    /// Parses and checks the text of a `sensors.toml` read from `path`.
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let raw: RawFile = toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            DatasetError::SensorsFile {
                path: path.to_path_buf(),
                line: line.unwrap_or(0),
                reason: e.message().replace('\n', " "),
            }
        })?;
        let mut sensors = BTreeMap::new();
        for (field, s) in raw.sensor {
            let bad = |reason: String| DatasetError::BadSensor {
                path: path.to_path_buf(),
                field: field.clone(),
                reason,
            };
            if !(s.sensitivity.is_finite() && s.sensitivity != 0.0) {
                return Err(bad(format!(
                    "sensitivity {} must be a finite, non-zero number",
                    s.sensitivity
                )));
            }
            if !s.offset.is_finite() {
                return Err(bad(format!("offset {} is not a finite number", s.offset)));
            }
            if s.unit.trim().is_empty() {
                return Err(bad("unit is empty".into()));
            }
            if let Some(fs) = s.full_scale {
                if !(fs.is_finite() && fs > 0.0) {
                    return Err(bad(format!("full_scale {fs} must be a positive number")));
                }
            }
            let calibrated = match &s.calibrated {
                None => String::new(),
                Some(toml::Value::String(text)) => text.trim().to_owned(),
                Some(toml::Value::Datetime(d)) => match (d.date, d.time) {
                    (Some(date), None) => date.to_string(),
                    _ => return Err(bad(format!("calibrated {d} is not a date (YYYY-MM-DD)"))),
                },
                Some(other) => {
                    return Err(bad(format!("calibrated {other} is not a date (YYYY-MM-DD)")));
                }
            };
            if !calibrated.is_empty() && civil_day(&calibrated).is_none() {
                return Err(bad(format!(
                    "calibrated {calibrated:?} is not a date (YYYY-MM-DD)"
                )));
            }
            if s.interval_days.is_some() && calibrated.is_empty() {
                return Err(bad("interval_days without calibrated".into()));
            }
            sensors.insert(
                field.clone(),
                Sensor {
                    sensitivity: s.sensitivity,
                    source_unit: s.source_unit.trim().to_owned(),
                    unit: s.unit.trim().to_owned(),
                    offset: s.offset,
                    serial: s.serial,
                    model: s.model,
                    calibrated,
                    interval_days: s.interval_days,
                    full_scale: s.full_scale,
                },
            );
        }
        Ok(SensorFile {
            path: path.to_path_buf(),
            text: text.to_owned(),
            sensors,
        })
    }

    /// The sensor of a field, if the file lists it.
    pub fn get(&self, field: &str) -> Option<&Sensor> {
        self.sensors.get(field)
    }

    /// A field's source value in SI units; a field the file does not list passes unchanged.
    pub fn apply(&self, field: &str, value: f64) -> f64 {
        match self.sensors.get(field) {
            Some(s) => apply(s, value),
            None => value,
        }
    }

    /// Puts the sensors, the file's text and their linear calibrations into a rig record.
    pub fn fill(&self, rig: &mut RigInfo) {
        for (field, s) in &self.sensors {
            rig.calibration.insert(field.clone(), calibration(s));
        }
        rig.sensors = self.sensors.clone();
        rig.sensors_toml = self.text.clone();
    }

    /// The first field the file lists that `known` does not hold, with the fields it holds:
    /// a calibration for a field that is not there is a mistake, not something to skip.
    pub fn check_fields<'a>(&self, known: impl Iterator<Item = &'a str> + Clone) -> Result<()> {
        for field in self.sensors.keys() {
            if !known.clone().any(|k| k == field) {
                return Err(DatasetError::SensorNotImported {
                    path: self.path.clone(),
                    field: field.clone(),
                    fields: known.collect::<Vec<_>>().join(", "),
                });
            }
        }
        Ok(())
    }

    /// Refuses a sensor whose `source_unit` differs from the unit the source states, where
    /// both are given.
    pub fn check_unit(&self, field: &str, source_unit: Option<&str>) -> Result<()> {
        let (Some(s), Some(unit)) = (self.sensors.get(field), source_unit) else {
            return Ok(());
        };
        let unit = unit.trim();
        if !s.source_unit.is_empty() && !unit.is_empty() && s.source_unit != unit {
            return Err(DatasetError::UnitMismatch {
                path: self.path.clone(),
                field: field.to_owned(),
                sensor_unit: s.source_unit.clone(),
                source_unit: unit.to_owned(),
            });
        }
        Ok(())
    }
}

/// `(value - offset) / sensitivity`.
pub fn apply(sensor: &Sensor, value: f64) -> f64 {
    (value - sensor.offset) / sensor.sensitivity
}

/// The sensor as the rig record's linear calibration: SI = scale * source + offset.
pub fn calibration(sensor: &Sensor) -> Calibration {
    Calibration {
        scale: 1.0 / sensor.sensitivity,
        offset: -sensor.offset / sensor.sensitivity,
        unit: sensor.unit.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[sensor.frame_angle_rad]
sensitivity = 1000.0
source_unit = "counts"
unit = "rad"
offset = 12
serial = "ENC-0042"
calibrated = 2025-06-01
interval_days = 365
full_scale = 0.6

[sensor.p1_pa]
sensitivity = 2.5e-5
source_unit = "V"
unit = "Pa"
calibrated = "2024-02-29"
"#;

    #[test]
    fn parses_applies_and_fills_the_rig_record() {
        let f = SensorFile::parse(Path::new("s.toml"), GOOD).unwrap();
        let s = f.get("frame_angle_rad").unwrap();
        assert_eq!(s.calibrated, "2025-06-01");
        assert_eq!(s.due_date().as_deref(), Some("2026-06-01"));
        assert_eq!(f.get("p1_pa").unwrap().calibrated, "2024-02-29");
        assert_eq!(f.apply("frame_angle_rad", 1012.0), 1.0);
        assert_eq!(f.apply("p1_pa", 1.0), 1.0 / 2.5e-5);
        assert_eq!(f.apply("other", 3.0), 3.0);
        let mut rig = RigInfo::default();
        f.fill(&mut rig);
        assert_eq!(rig.sensors_toml, GOOD);
        assert_eq!(rig.sensors.len(), 2);
        let c = &rig.calibration["frame_angle_rad"];
        assert_eq!((c.scale, c.offset, c.unit.as_str()), (1e-3, -0.012, "rad"));
        assert!(f.check_unit("p1_pa", Some("V")).is_ok());
        let e = f.check_unit("p1_pa", Some("mV")).unwrap_err().to_string();
        assert!(e.contains("p1_pa") && e.contains("mV"), "{e}");
        let e = f.check_fields(["p1_pa"].into_iter()).unwrap_err().to_string();
        assert!(e.contains("frame_angle_rad"), "{e}");
    }

    #[test]
    fn a_misspelt_key_bad_number_or_date_is_an_error_naming_it() {
        let typo = "[sensor.x_rad]\nsensitivty = 2.0\nunit = \"rad\"\n";
        let e = SensorFile::parse(Path::new("s.toml"), typo)
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.toml") && e.contains("sensitivty"), "{e}");
        assert!(!e.contains('\n'), "{e}");
        for (text, word) in [
            (
                "[sensor.x_rad]\nsensitivity = 0.0\nunit = \"rad\"\n",
                "sensitivity",
            ),
            (
                "[sensor.x_rad]\nsensitivity = nan\nunit = \"rad\"\n",
                "sensitivity",
            ),
            (
                "[sensor.x_rad]\nsensitivity = 1.0\nunit = \"rad\"\ncalibrated = \"2025-02-30\"\n",
                "calibrated",
            ),
            ("[sensors.x_rad]\nsensitivity = 1.0\n", "sensors"),
        ] {
            let e = SensorFile::parse(Path::new("s.toml"), text)
                .unwrap_err()
                .to_string();
            assert!(e.contains(word), "{text}: {e}");
        }
    }
}
