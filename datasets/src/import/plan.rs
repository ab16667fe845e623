//! Which source channel becomes which recording field, in which unit, with which sensor.
//!
//! Every source channel is imported: as the field `--map` names for it; else under its own
//! name when that is a valid field name; else under its name made one (lower case, `_` for
//! every other character: `Voltage 1` -> `voltage_1`). A channel whose name cannot be made a
//! field name, or whose field another channel already has, is skipped and listed. With
//! `only_mapped`, only the mapped channels are imported (the others listed as not mapped).

use std::collections::BTreeMap;
use std::path::Path;

use crate::error::{DatasetError, Result};
use crate::layout::{Field, check_field_name};
use crate::meta::Sensor;
use crate::sensors::SensorFile;

use super::source::SourceInfo;

/// One imported field.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Planned {
    /// Index into the source's channels.
    pub channel: usize,
    pub field: Field,
    pub sensor: Option<Sensor>,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct Plan {
    pub fields: Vec<Planned>,
    /// Source channels not imported, with the reason.
    pub skipped: Vec<String>,
    pub profile: String,
}

/// The unit a field name's suffix states, as `acquire`'s text rigs read it.
pub(crate) fn suffix_unit(name: &str) -> &'static str {
    const SUFFIXES: [(&str, &str); 8] = [
        ("_rad_per_s", "rad/s"),
        ("_rad", "rad"),
        ("_pa", "Pa"),
        ("_n_m", "N m"),
        ("_deg", "deg"),
        ("_v", "V"),
        ("_m", "m"),
        ("_s", "s"),
    ];
    SUFFIXES
        .iter()
        .find(|(suffix, _)| name.ends_with(suffix))
        .map_or("1", |(_, unit)| unit)
}

/// A channel name made a field name, if it can be.
pub(crate) fn sanitize(name: &str) -> Option<String> {
    let mut out = String::new();
    for c in name.trim().chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c.to_ascii_lowercase());
        } else if !out.ends_with('_') && !out.is_empty() {
            out.push('_');
        }
    }
    while out.ends_with('_') {
        out.pop();
    }
    if out.starts_with(|c: char| c.is_ascii_digit()) {
        out.insert_str(0, "ch_");
    }
    (check_field_name(&out).is_ok() && out != "seq" && out != "device_time_s").then_some(out)
}

pub(crate) fn plan(
    path: &Path,
    info: &SourceInfo,
    map: &[(String, String)],
    only_mapped: bool,
    unreadable: &dyn Fn(usize) -> Option<String>,
    profile: Option<vocab::Profile>,
    sensors: Option<&SensorFile>,
) -> Result<Plan> {
    let channels = || {
        info.channels
            .iter()
            .map(|c| c.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    if info.channels.is_empty() {
        return Err(DatasetError::NoSourceChannels {
            path: path.to_path_buf(),
        });
    }
    let mut mapped: BTreeMap<usize, &str> = BTreeMap::new();
    for (i, (field, channel)) in map.iter().enumerate() {
        check_field_name(field)?;
        if map[..i].iter().any(|(f, _)| f == field) {
            return Err(DatasetError::BadSetting {
                name: "map",
                reason: format!("field {field:?} is mapped twice"),
            });
        }
        let Some(index) = info.channels.iter().position(|c| &c.name == channel) else {
            return Err(DatasetError::UnknownSourceChannel {
                path: path.to_path_buf(),
                channel: channel.clone(),
                channels: channels(),
            });
        };
        if mapped.insert(index, field).is_some() {
            return Err(DatasetError::BadSetting {
                name: "map",
                reason: format!("channel {channel:?} is mapped twice"),
            });
        }
    }
    let mut plan = Plan::default();
    let taken = |plan: &Plan, name: &str| {
        plan.fields.iter().any(|p| p.field.name == name) || map.iter().any(|(f, _)| f == name)
    };
    for (i, ch) in info.channels.iter().enumerate() {
        let name = match mapped.get(&i) {
            Some(field) => (*field).to_owned(),
            None if only_mapped => {
                plan.skipped.push(format!("{:?} (not mapped)", ch.name));
                continue;
            }
            None if ch.len == Some(0) => {
                plan.skipped.push(format!("{:?} (empty)", ch.name));
                continue;
            }
            None if let Some(why) = unreadable(i) => {
                plan.skipped.push(format!("{:?} ({why})", ch.name));
                continue;
            }
            None => match sanitize(&ch.name) {
                Some(n) if !taken(&plan, &n) => n,
                Some(n) => {
                    plan.skipped
                        .push(format!("{:?} (its field {n:?} is taken)", ch.name));
                    continue;
                }
                None => {
                    plan.skipped
                        .push(format!("{:?} (no field name can be made of it)", ch.name));
                    continue;
                }
            },
        };
        let sensor = sensors.and_then(|s| s.get(&name)).cloned();
        if let Some(s) = sensors {
            s.check_unit(&name, ch.unit.as_deref())?;
        }
        let unit = match (&sensor, &ch.unit) {
            (Some(s), _) => s.unit.clone(),
            (None, Some(u)) => u.clone(),
            (None, None) => suffix_unit(&name).to_owned(),
        };
        let description = match &ch.unit {
            Some(u) => format!("{} channel {:?} [{u}]", info.format, ch.name),
            None => format!("{} channel {:?}", info.format, ch.name),
        };
        plan.fields.push(Planned {
            channel: i,
            field: Field::new(&name, &unit, &description),
            sensor,
        });
    }
    if plan.fields.is_empty() {
        return Err(DatasetError::NothingToImport {
            path: path.to_path_buf(),
            skipped: plan.skipped.join(", "),
        });
    }
    let names = || plan.fields.iter().map(|p| p.field.name.as_str());
    if let Some(s) = sensors {
        s.check_fields(names())?;
    }
    plan.profile = match profile {
        Some(p) => {
            for field in [p.excitation_field(), p.response_field()] {
                if !names().any(|n| n == field) {
                    return Err(DatasetError::MissingField {
                        path: path.to_path_buf(),
                        profile: p.name().to_owned(),
                        field: field.to_owned(),
                        channels: channels(),
                    });
                }
            }
            p.name().to_owned()
        }
        None => vocab::Profile::from_fields(names()).name().to_owned(),
    };
    Ok(plan)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_become_field_names() {
        assert_eq!(sanitize("Voltage 1").as_deref(), Some("voltage_1"));
        assert_eq!(sanitize("base_angle_rad").as_deref(), Some("base_angle_rad"));
        assert_eq!(sanitize("Acc/X (g)").as_deref(), Some("acc_x_g"));
        assert_eq!(sanitize("1st").as_deref(), Some("ch_1st"));
        assert_eq!(sanitize("µ").as_deref(), None);
        assert_eq!(sanitize("seq"), None);
        assert_eq!(suffix_unit("p1_pa"), "Pa");
    }
}
