//! Summaries of one recording ([`RecordingInfo`]) and of a folder of them ([`CatalogEntry`]).
//! A file that cannot be read is listed with its error as its state, never skipped silently.
//!
//! The catalog reads of each file only its summary and the metadata records it shows
//! (`crate::summary`), files in parallel; a file without a usable summary (cut off, damaged,
//! no recording) is opened the full way ([`CatalogEntry::of_full`]), which gives its state.

use std::path::{Path, PathBuf};

use crate::error::{IoContext, Result};
use crate::layout::Field;
use crate::meta::{Health, Provenance, RigInfo, RunInfo};
use crate::reader::{Completeness, Recording};

/// One channel in a [`RecordingInfo`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ChannelSummary {
    pub topic: String,
    pub schema_name: String,
    pub frames: u64,
    pub fields: Vec<Field>,
}

/// Everything `datasets info` shows.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RecordingInfo {
    pub path: PathBuf,
    pub size_bytes: u64,
    pub completeness: Completeness,
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
    pub channels: Vec<ChannelSummary>,
    pub run: Option<RunInfo>,
    pub rig: Option<RigInfo>,
    pub health: Option<Health>,
    pub provenance: Option<Provenance>,
    pub metadata_names: Vec<String>,
    /// (name, media type, bytes)
    pub attachments: Vec<(String, String, usize)>,
}

impl RecordingInfo {
    pub fn of(rec: &Recording) -> Result<Self> {
        Ok(Self {
            path: rec.path().to_path_buf(),
            size_bytes: rec.size_bytes(),
            completeness: rec.completeness().clone(),
            start_ns: rec.time_bounds().map(|b| b.0),
            end_ns: rec.time_bounds().map(|b| b.1),
            channels: rec
                .channels()
                .iter()
                .map(|c| ChannelSummary {
                    topic: c.topic.clone(),
                    schema_name: c.layout.schema_name.clone(),
                    frames: c.frames,
                    fields: c.layout.fields.clone(),
                })
                .collect(),
            run: rec.metadata()?,
            rig: rec.metadata()?,
            health: rec.metadata()?,
            provenance: rec.metadata()?,
            metadata_names: rec.metadata_records().map(|(n, _)| n.to_owned()).collect(),
            attachments: rec
                .attachments()
                .iter()
                .map(|a| (a.name.clone(), a.media_type.clone(), a.data.len()))
                .collect(),
        })
    }

    /// Seconds from the first to the last frame (host time).
    pub fn duration_s(&self) -> f64 {
        duration_s(self.start_ns.zip(self.end_ns))
    }
}

/// Seconds between host time stamps [ns]: divided, not multiplied by 1e-9, so that a whole
/// number of seconds is exact (60e9 * 1e-9 is 60.00000000000001, and `duration_s > 60` would
/// take a one-minute run).
fn duration_s(bounds: Option<(u64, u64)>) -> f64 {
    bounds.map_or(0.0, |(a, b)| b.saturating_sub(a) as f64 / 1e9)
}

/// One row of the catalog.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CatalogEntry {
    pub path: PathBuf,
    /// `complete`, `truncated`, `damaged`, or `error: ...`.
    pub state: String,
    pub run_id: String,
    /// RFC 3339 UTC text of the run's start (`run` record): compares as dates do.
    pub start_utc: String,
    /// The same instant, ns since the Unix epoch (0 when unknown).
    pub start_time_ns: u64,
    pub duration_s: f64,
    pub sample_rate_hz: f64,
    /// The rig profile (`tandem`, `force`, ...; `rig` record).
    pub profile: String,
    /// `simulation` (the file has a `provenance` record), `recording`, or empty when the file
    /// could not be read.
    pub kind: String,
    /// The simulation's model (`provenance` record).
    pub model: String,
    pub operator: String,
    /// Where the frames came from: serial port, `emulator`, `synthetic` (`rig` record).
    pub source: String,
    pub channels: Vec<String>,
    pub frames: u64,
    pub gaps: u64,
    pub frames_missing: u64,
    pub crc_failures: u64,
    pub resyncs: u64,
    pub drops: u64,
    pub size_bytes: u64,
    pub note: String,
}

/// What a row is made of, whichever way the file was read.
struct Parts {
    state: &'static str,
    size_bytes: u64,
    time_bounds: Option<(u64, u64)>,
    channels: Vec<(String, u64)>,
    run: Option<RunInfo>,
    rig: Option<RigInfo>,
    health: Option<Health>,
    provenance: Option<Provenance>,
}

impl CatalogEntry {
    /// The row of the file at `path`: from its summary, or (without a usable one) the full way.
    pub fn of(path: &Path) -> Self {
        Self::of_summary(path).unwrap_or_else(|| Self::of_full(path))
    }

    /// The row of a complete, indexed recording from its summary and metadata records alone;
    /// `None` for any other file (it needs [`CatalogEntry::of_full`]).
    pub fn of_summary(path: &Path) -> Option<Self> {
        let p = crate::summary::read(path)?;
        Some(Self::from_parts(
            path,
            Parts {
                state: "complete",
                size_bytes: p.size_bytes,
                time_bounds: p.time_bounds,
                channels: p.channels,
                run: p.run,
                rig: p.rig,
                health: p.health,
                provenance: p.provenance,
            },
        ))
    }

    /// The row of the file at `path` from a full open ([`Recording::open`] and
    /// [`RecordingInfo::of`]): what [`CatalogEntry::of`] falls back to, and its reference.
    pub fn of_full(path: &Path) -> Self {
        let info = match Recording::open(path).and_then(|r| RecordingInfo::of(&r)) {
            Ok(info) => info,
            Err(e) => return Self::unreadable(path, format!("error: {}", crate::error_line(&e))),
        };
        let state = match &info.completeness {
            Completeness::Complete => "complete",
            Completeness::Truncated { .. } => "truncated",
            Completeness::Damaged { .. } => "damaged",
        };
        Self::from_parts(
            path,
            Parts {
                state,
                size_bytes: info.size_bytes,
                time_bounds: info.start_ns.zip(info.end_ns),
                channels: info.channels.into_iter().map(|c| (c.topic, c.frames)).collect(),
                run: info.run,
                rig: info.rig,
                health: info.health,
                provenance: info.provenance,
            },
        )
    }

    fn unreadable(path: &Path, state: String) -> Self {
        CatalogEntry {
            path: path.to_path_buf(),
            state,
            run_id: String::new(),
            start_utc: String::new(),
            start_time_ns: 0,
            duration_s: 0.0,
            sample_rate_hz: 0.0,
            profile: String::new(),
            kind: String::new(),
            model: String::new(),
            operator: String::new(),
            source: String::new(),
            channels: Vec::new(),
            frames: 0,
            gaps: 0,
            frames_missing: 0,
            crc_failures: 0,
            resyncs: 0,
            drops: 0,
            size_bytes: std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
            note: String::new(),
        }
    }

    fn from_parts(path: &Path, p: Parts) -> Self {
        let health = p.health.unwrap_or_default();
        let run = p.run.unwrap_or_default();
        let rig = p.rig.unwrap_or_default();
        CatalogEntry {
            path: path.to_path_buf(),
            state: p.state.to_owned(),
            run_id: run.run_id,
            start_utc: run.start_time_utc,
            start_time_ns: run.start_time_ns,
            duration_s: duration_s(p.time_bounds),
            sample_rate_hz: if health.fs_device_hz > 0.0 {
                health.fs_device_hz
            } else {
                rig.sample_rate_hz
            },
            profile: rig.profile,
            kind: if p.provenance.is_some() {
                "simulation"
            } else {
                "recording"
            }
            .to_owned(),
            model: p.provenance.map(|m| m.model).unwrap_or_default(),
            operator: run.operator,
            source: rig.source,
            frames: p.channels.iter().map(|c| c.1).sum(),
            channels: p.channels.into_iter().map(|c| c.0).collect(),
            gaps: health.gaps,
            frames_missing: health.frames_missing,
            crc_failures: health.crc_failures,
            resyncs: health.resyncs,
            drops: health.drops,
            size_bytes: p.size_bytes,
            note: run.note,
        }
    }
}

/// Every `*.mcap` below `dir` (recursively), sorted by path, each read in parallel.
pub fn scan(dir: &Path) -> Result<Vec<CatalogEntry>> {
    use rayon::prelude::*;
    let files = recordings_below(dir)?;
    Ok(files.par_iter().map(|p| CatalogEntry::of(p)).collect())
}

/// Every `*.mcap` below `dir` (recursively), sorted by path: one walk, a `stat` only for a link.
fn recordings_below(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).at(&d)? {
            let entry = entry.at(&d)?;
            let path = entry.path();
            // What the entry is (a link: what it points to); a FIFO, socket or device named
            // *.mcap is listed as the error it is, never opened.
            let is_dir = match entry.file_type() {
                Ok(t) if t.is_symlink() => std::fs::metadata(&path).is_ok_and(|m| m.is_dir()),
                Ok(t) => t.is_dir(),
                Err(_) => std::fs::metadata(&path).is_ok_and(|m| m.is_dir()),
            };
            if is_dir {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap")) {
                files.push(path);
            }
        }
    }
    files.sort();
    Ok(files)
}
