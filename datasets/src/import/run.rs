//! `datasets import`: a source file (any [`Source`]) into the recording layout `acquire`
//! writes: the `/rig/samples` channel (`seq`, `device_time_s`, one field per imported
//! channel, SI units) and the `run`, `rig` and `health` records.
//!
//! - Time: a source's sample interval (TDMS), its time column (CSV) or the rate the user
//!   gives. A time column is never resampled: `device_time_s` is each row's time, and `seq`
//!   counts nominal sample intervals (the median interval of the first rows), so a missing
//!   sample shows as a gap and an uneven column as jitter in the `health` record, as for a
//!   live run ([`HealthTracker`]).
//! - Start: the source's absolute time where it gives one, else the file's modification time
//!   (the run record's note says which).
//! - Output: written to a temporary name beside the output and renamed at the end; on an
//!   error the partial file is removed and the error says nothing was written.

use std::path::{Path, PathBuf};

use super::plan::{Plan, plan};
use super::source::{Source, TimeBase};
use crate::error::{DatasetError, Result, check_output};
use crate::health::HealthTracker;
use crate::layout::ChannelLayout;
use crate::meta::{Health, RigInfo, RunInfo, utc_rfc3339};
use crate::overload::{FullScale, OverloadDetector};
use crate::sensors::{SENSORS_ATTACHMENT, SensorFile, apply};
use crate::writer::{Frame, WriterOptions};
use std::collections::BTreeMap;

/// One value held this long is a stuck run, as `acquire`'s default `--stuck-after`.
const STUCK_AFTER_S: f64 = 0.5;

/// Rows read and written per batch.
pub const BATCH_ROWS: usize = 8192;
/// Intervals the nominal interval of a time column is the median of.
const NOMINAL_FROM: usize = 10_000;

/// What to import, and how.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ImportSettings {
    pub source: PathBuf,
    pub out: PathBuf,
    /// The profile whose excitation and response fields must be there (`None`: no check;
    /// the profile is told from the fields).
    pub profile: Option<vocab::Profile>,
    /// `(FIELD, CHANNEL)`: the source channel CHANNEL becomes the field FIELD.
    pub map: Vec<(String, String)>,
    pub sensors: Option<PathBuf>,
    /// The sample rate of a source that gives no time base.
    pub rate_hz: Option<f64>,
    /// Import only the channels `map` names (a TDMS file's other groups may hold channels
    /// of another rate or length).
    pub only_mapped: bool,
    pub overwrite: bool,
}

/// What an import wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportSummary {
    pub out: PathBuf,
    pub format: &'static str,
    pub frames: u64,
    /// `(field, source channel)`, in the recording's order.
    pub fields: Vec<(String, String)>,
    /// Source channels not imported, with the reason.
    pub skipped: Vec<String>,
    pub profile: String,
    /// The nominal sample rate (the time base's).
    pub sample_rate_hz: f64,
    pub health: Health,
    pub start_time_utc: String,
    /// `the source` or `the file's modification time`.
    pub start_from: &'static str,
    /// Fields calibrated with `sensors.toml`.
    pub calibrated: Vec<String>,
}

/// Opens a source by its extension: `.tdms`; `.csv`, `.tsv`, `.txt` (and LabVIEW's `.lvm`).
pub fn open_source(path: &Path) -> Result<Box<dyn Source>> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "tdms" => Ok(Box::new(super::tdms::open_source(path)?)),
        "csv" | "tsv" | "txt" | "lvm" => Ok(Box::new(super::csv::open_source(path)?)),
        _ => Err(DatasetError::UnknownImportFormat {
            path: path.to_path_buf(),
            ext: if ext.is_empty() {
                String::new()
            } else {
                format!(".{ext}")
            },
        }),
    }
}

/// Imports `settings.source` into `settings.out`.
pub fn import(settings: &ImportSettings) -> Result<ImportSummary> {
    check_output(&settings.out, settings.overwrite)?;
    if let Some(rate) = settings.rate_hz {
        if !(rate.is_finite() && rate > 0.0) {
            return Err(DatasetError::BadSetting {
                name: "rate",
                reason: format!("{rate} Hz is not a positive rate"),
            });
        }
    }
    let sensors = settings.sensors.as_deref().map(SensorFile::read).transpose()?;
    let mut source = open_source(&settings.source)?;
    import_from(source.as_mut(), settings, sensors.as_ref())
}

/// Imports an opened source (`settings.source` names its file, for the run record).
pub fn import_from(
    source: &mut dyn Source,
    settings: &ImportSettings,
    sensors: Option<&SensorFile>,
) -> Result<ImportSummary> {
    check_output(&settings.out, settings.overwrite)?;
    let path = settings.source.as_path();
    let unreadable = |i: usize| source.unreadable(i);
    let plan = plan(
        path,
        source.info(),
        &settings.map,
        settings.only_mapped,
        &unreadable,
        settings.profile,
        sensors,
    )?;
    let selected: Vec<usize> = plan.fields.iter().map(|p| p.channel).collect();
    let dt_given = match (source.time_for(&selected).0, settings.rate_hz) {
        (TimeBase::Unknown, None) => {
            // No common time base, but the channels have their own: they differ.
            let own: Vec<String> = selected
                .iter()
                .filter_map(|&i| match source.time_for(&[i]).0 {
                    TimeBase::Uniform { dt_s } => {
                        Some(format!("{} {dt_s} s", source.info().channels[i].name))
                    }
                    _ => None,
                })
                .collect();
            if !own.is_empty() {
                return Err(DatasetError::MixedTimeBase {
                    path: path.to_path_buf(),
                    intervals: own.join(", "),
                });
            }
            return Err(DatasetError::NoTimeBase {
                path: path.to_path_buf(),
            });
        }
        (TimeBase::Unknown, Some(rate)) => Some(1.0 / rate),
        (_, Some(_)) => {
            return Err(DatasetError::TimeBaseGiven {
                path: path.to_path_buf(),
            });
        }
        (TimeBase::Uniform { dt_s }, None) => {
            if !(dt_s.is_finite() && dt_s > 0.0) {
                return Err(DatasetError::SourceHeader {
                    path: path.to_path_buf(),
                    reason: format!("sample interval {dt_s} s is not positive"),
                });
            }
            Some(dt_s)
        }
        (TimeBase::Column, None) => None,
    };
    let layout = ChannelLayout::new(
        vocab::topic::RIG_SAMPLES,
        vocab::topic::RIG_SAMPLES_SCHEMA,
        plan.fields.iter().map(|p| p.field.clone()).collect(),
    )?;
    let temp = temp_path(&settings.out);
    let written = write(source, settings, sensors, &plan, &layout, dt_given, &temp);
    let finished = written.and_then(|summary| {
        if !settings.overwrite && settings.out.symlink_metadata().is_ok() {
            return Err(DatasetError::OutputExists {
                path: settings.out.clone(),
            });
        }
        std::fs::rename(&temp, &settings.out).map_err(|source| DatasetError::Io {
            path: settings.out.clone(),
            source,
        })?;
        Ok(summary)
    });
    finished.map_err(|e| {
        let _ = std::fs::remove_file(&temp);
        DatasetError::ImportFailed {
            out: settings.out.clone(),
            source: Box::new(e),
        }
    })
}

/// `.NAME.import-PID` beside `out`.
fn temp_path(out: &Path) -> PathBuf {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "recording.mcap".into());
    out.with_file_name(format!(".{name}.import-{}", std::process::id()))
}

fn mtime_ns(path: &Path) -> Result<u64> {
    let meta = std::fs::metadata(path).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(meta
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos() as u64))
}

/// The nominal interval of a time column: the median of its first intervals.
fn nominal_interval(times: &[f64]) -> Option<f64> {
    let mut d: Vec<f64> = times.windows(2).take(NOMINAL_FROM).map(|w| w[1] - w[0]).collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(f64::total_cmp);
    let m = d[d.len() / 2];
    (m > 0.0).then_some(m)
}

fn write(
    source: &mut dyn Source,
    settings: &ImportSettings,
    sensors: Option<&SensorFile>,
    plan: &Plan,
    layout: &ChannelLayout,
    dt_given: Option<f64>,
    temp: &Path,
) -> Result<ImportSummary> {
    let path = settings.source.as_path();
    let selected: Vec<usize> = plan.fields.iter().map(|p| p.channel).collect();
    let mut info = source.info().clone();
    (info.time, info.start_time_ns) = source.time_for(&selected);
    let (start_ns, start_from) = match info.start_time_ns.and_then(|t| u64::try_from(t).ok()) {
        Some(t) => (t, "the source"),
        None => (mtime_ns(path)?, "the file's modification time"),
    };
    let (mut times, mut values) = (Vec::new(), Vec::new());
    let mut rows = source.read_rows(&selected, BATCH_ROWS, &mut times, &mut values)?;
    let dt = dt_given.or_else(|| nominal_interval(&times));
    let sample_rate_hz = dt.map_or(0.0, |dt| 1.0 / dt);

    let mut writer = WriterOptions::new()
        .overwrite(true)
        .flush_interval(None)
        .create(temp)?;
    let file_name = path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let mut properties = info.properties.clone();
    for ch in &info.channels {
        for (k, v) in &ch.properties {
            properties.insert(format!("{}/{k}", ch.name), v.clone());
        }
    }
    properties.insert(
        "import/time_base".into(),
        match (info.time, dt_given) {
            (TimeBase::Uniform { dt_s }, _) => format!("uniform, {dt_s} s (the source's)"),
            (TimeBase::Column, _) => "time column".into(),
            (TimeBase::Unknown, Some(dt)) => format!("uniform, {} Hz (given)", 1.0 / dt),
            (TimeBase::Unknown, None) => "none".into(),
        },
    );
    let size = std::fs::metadata(path).ok().map(|m| m.len());
    writer.write_metadata(&RunInfo {
        run_id: format!(
            "import-{}",
            path.file_stem()
                .map_or_else(String::new, |s| s.to_string_lossy().into_owned())
        ),
        start_time_ns: start_ns,
        start_time_utc: utc_rfc3339(start_ns),
        operator: String::new(),
        note: format!(
            "imported from {file_name} ({}); start time from {start_from}",
            info.format
        ),
        tool: "datasets import".into(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        source_file: file_name.clone(),
        source_size_bytes: size,
        source_sha256: crate::file_sha256(path)?,
        source_properties: properties,
    })?;
    let mut rig = RigInfo {
        profile: plan.profile.clone(),
        source: path.display().to_string(),
        baud: None,
        sample_rate_hz,
        ..RigInfo::default()
    };
    for p in &plan.fields {
        rig.channel_map
            .insert(p.field.name.clone(), p.field.description.clone());
    }
    if let Some(s) = sensors {
        s.fill(&mut rig);
        writer.attach(
            SENSORS_ATTACHMENT,
            "application/toml",
            s.text.as_bytes(),
            start_ns,
        )?;
    }
    writer.write_metadata(&rig)?;
    let channel = writer.add_channel(layout)?;

    let width = selected.len();
    // Overloads where a sensor states its full scale, and stuck runs on every channel, as a
    // live run counts them: per channel in `health`, where they begin and end in `/events`.
    let full_scales: Vec<FullScale> = plan
        .fields
        .iter()
        .map(|p| match p.sensor.as_ref().and_then(|s| s.full_scale) {
            Some(fs) => FullScale::Si(fs),
            None => FullScale::None,
        })
        .collect();
    let stuck_after = (STUCK_AFTER_S * dt.map_or(1000.0, |dt| 1.0 / dt)).round() as u64;
    let mut overload = OverloadDetector::new(full_scales.clone(), stuck_after);
    let (mut overloads, mut stuck_runs) = (BTreeMap::new(), BTreeMap::new());
    let mut events = Vec::new();
    let mut health = HealthTracker::new();
    let mut k: u64 = 0;
    let mut prev_seq: Option<u64> = None;
    let mut frame = vec![0.0; width];
    while rows > 0 {
        for r in 0..rows {
            let t = match (info.time, dt_given) {
                (TimeBase::Column, _) => times[r],
                (_, Some(dt)) => k as f64 * dt,
                (_, None) => 0.0,
            };
            let seq = match (info.time, dt) {
                (TimeBase::Column, Some(dt)) => {
                    let s = (t / dt).round().max(0.0) as u64;
                    prev_seq.map_or(s, |p| s.max(p + 1))
                }
                _ => k,
            };
            prev_seq = Some(seq);
            let log_ns = start_ns.saturating_add((t * 1e9).round() as u64);
            for (j, p) in plan.fields.iter().enumerate() {
                let raw = values[r * width + j];
                let v = p.sensor.as_ref().map_or(raw, |s| apply(s, raw));
                frame[j] = v;
                let step = overload.observe(j, v, raw);
                let name = &p.field.name;
                if step.overload {
                    *overloads.entry(name.clone()).or_insert(0u64) += 1;
                }
                if step.stuck_began {
                    *stuck_runs.entry(name.clone()).or_insert(0u64) += 1;
                }
                events.extend(step.events(name, &p.field.unit, v, STUCK_AFTER_S, log_ns, t));
            }
            for e in events.drain(..) {
                writer.write_event(&e)?;
            }
            health.observe(seq, t, log_ns);
            writer.write_frame(
                channel,
                &Frame {
                    seq,
                    device_time_s: t,
                    log_time_ns: log_ns,
                    publish_time_ns: log_ns,
                    values: &frame,
                },
            )?;
            k += 1;
        }
        times.clear();
        values.clear();
        rows = source.read_rows(&selected, BATCH_ROWS, &mut times, &mut values)?;
    }
    let mut health = health.health();
    health.overloads = overloads;
    health.stuck_runs = stuck_runs;
    health.overload_checked = plan
        .fields
        .iter()
        .zip(&full_scales)
        .filter(|(_, fs)| **fs != FullScale::None)
        .map(|(p, _)| p.field.name.clone())
        .collect();
    writer.write_metadata(&health)?;
    let summary = writer.finish()?;
    Ok(ImportSummary {
        out: settings.out.clone(),
        format: info.format,
        frames: summary.frames,
        fields: plan
            .fields
            .iter()
            .map(|p| (p.field.name.clone(), info.channels[p.channel].name.clone()))
            .collect(),
        skipped: plan.skipped.clone(),
        profile: plan.profile.clone(),
        sample_rate_hz,
        health,
        start_time_utc: utc_rfc3339(start_ns),
        start_from,
        calibrated: plan
            .fields
            .iter()
            .filter(|p| p.sensor.is_some())
            .map(|p| p.field.name.clone())
            .collect(),
    })
}
