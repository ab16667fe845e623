//! Summaries of one recording ([`RecordingInfo`]) and of a folder of them ([`CatalogEntry`]).
//! A file that cannot be read is listed with its error as its state, never skipped silently.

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
        match (self.start_ns, self.end_ns) {
            (Some(a), Some(b)) => (b.saturating_sub(a)) as f64 * 1e-9,
            _ => 0.0,
        }
    }
}

/// One row of the catalog.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CatalogEntry {
    pub path: PathBuf,
    /// `complete`, `truncated`, `damaged`, or `error: ...`.
    pub state: String,
    pub run_id: String,
    pub start_utc: String,
    pub duration_s: f64,
    pub sample_rate_hz: f64,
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

impl CatalogEntry {
    fn of(path: &Path) -> Self {
        let empty = |state: String| CatalogEntry {
            path: path.to_path_buf(),
            state,
            run_id: String::new(),
            start_utc: String::new(),
            duration_s: 0.0,
            sample_rate_hz: 0.0,
            channels: Vec::new(),
            frames: 0,
            gaps: 0,
            frames_missing: 0,
            crc_failures: 0,
            resyncs: 0,
            drops: 0,
            size_bytes: std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
            note: String::new(),
        };
        let info = match Recording::open(path).and_then(|r| RecordingInfo::of(&r)) {
            Ok(info) => info,
            Err(e) => return empty(format!("error: {}", crate::error_line(&e))),
        };
        let state = match &info.completeness {
            Completeness::Complete => "complete",
            Completeness::Truncated { .. } => "truncated",
            Completeness::Damaged { .. } => "damaged",
        };
        let health = info.health.clone().unwrap_or_default();
        let run = info.run.clone().unwrap_or_default();
        CatalogEntry {
            state: state.to_owned(),
            run_id: run.run_id,
            start_utc: run.start_time_utc,
            duration_s: info.duration_s(),
            sample_rate_hz: if health.fs_device_hz > 0.0 {
                health.fs_device_hz
            } else {
                info.rig.as_ref().map_or(0.0, |r| r.sample_rate_hz)
            },
            channels: info.channels.iter().map(|c| c.topic.clone()).collect(),
            frames: info.channels.iter().map(|c| c.frames).sum(),
            gaps: health.gaps,
            frames_missing: health.frames_missing,
            crc_failures: health.crc_failures,
            resyncs: health.resyncs,
            drops: health.drops,
            note: run.note,
            ..empty(String::new())
        }
    }
}

/// Every `*.mcap` below `dir` (recursively), sorted by path.
pub fn scan(dir: &Path) -> Result<Vec<CatalogEntry>> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).at(&d)? {
            let entry = entry.at(&d)?;
            let path = entry.path();
            // What the entry is (a link: what it points to); a FIFO, socket or device named
            // *.mcap is listed as the error it is, never opened.
            let is_dir = std::fs::metadata(&path).is_ok_and(|m| m.is_dir());
            if is_dir {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap")) {
                files.push(path);
            }
        }
    }
    files.sort();
    Ok(files.iter().map(|p| CatalogEntry::of(p)).collect())
}
