//! A lab's folder of small recordings, generated from a few templates: tandem and force rigs,
//! durations around a minute, start dates over two months, some runs with gaps in their health,
//! a few simulations (a provenance record), a few files cut off and a few that are no recording.
//! Shared by `tests/catalog.rs` and `examples/lab_catalog.rs` (the benchmark's folder); each run
//! says what it is, so that a test can compute its expected answers without the catalog.
#![allow(dead_code)]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

use std::path::{Path, PathBuf};

use datasets::{
    ChannelLayout, Field, Frame, Health, Provenance, RigInfo, RunInfo, WriterOptions, utc_rfc3339,
};

/// 2026-11-01T00:00:00Z, ns since the Unix epoch (`date -u -d 2026-11-01 +%s` = 1793491200).
pub const NOV_1_NS: u64 = 1_793_491_200_000_000_000;
/// 2026-12-01T00:00:00Z (30 days later).
pub const DEC_1_NS: u64 = NOV_1_NS + 30 * 86_400 * 1_000_000_000;
/// Durations of the templates [s], exactly 60 among them.
pub const DURATIONS_S: [u64; 7] = [20, 45, 60, 61, 90, 150, 300];

/// What was written to a file, and how it was spoilt.
#[derive(Debug, Clone, PartialEq, Eq, Copy)]
pub enum Fate {
    Complete,
    /// Cut inside its summary: every record of the data section is still there.
    CutInSummary,
    /// Cut after its header: nothing but the header record.
    CutAfterHeader,
    /// Not a recording at all (bytes without the MCAP magic).
    Garbage,
}

#[derive(Debug, Clone)]
pub struct LabRun {
    pub path: PathBuf,
    pub index: usize,
    pub profile: &'static str,
    pub simulation: bool,
    pub duration_s: u64,
    pub start_ns: u64,
    pub gaps: u64,
    pub operator: &'static str,
    pub fate: Fate,
}

impl LabRun {
    /// The model a simulation's provenance names.
    pub fn model(&self) -> String {
        if self.simulation {
            format!("{}_linear", self.profile)
        } else {
            String::new()
        }
    }
}

/// The plan of `n` runs below `dir`: `dir/<profile>/<yyyy-mm-dd>/run-<i>.mcap`.
pub fn plan(dir: &Path, n: usize) -> Vec<LabRun> {
    (0..n)
        .map(|i| {
            let profile = if i % 3 == 2 { "force" } else { "tandem" };
            let day = (i * 7919) % 61;
            let start_ns = NOV_1_NS + day as u64 * 86_400_000_000_000 + (i as u64 % 86_000) * 1_000_000_000;
            let fate = match i {
                i if i % 1000 == 999 => Fate::Garbage,
                i if i % 1000 == 500 => Fate::CutInSummary,
                i if i % 2000 == 1234 => Fate::CutAfterHeader,
                _ => Fate::Complete,
            };
            let date = &utc_rfc3339(start_ns)[..10];
            LabRun {
                path: dir.join(profile).join(date).join(format!("run-{i:05}.mcap")),
                index: i,
                profile,
                simulation: i % 40 == 3,
                duration_s: DURATIONS_S[i % 7],
                start_ns,
                gaps: if i % 11 == 4 { 1 + i as u64 % 3 } else { 0 },
                operator: ["ana", "ben", "chen"][i % 5 % 3],
                fate,
            }
        })
        .collect()
}

fn layout(profile: &str) -> ChannelLayout {
    let fields = match profile {
        "force" => vec![Field::new("force_n", "N", "load cell")],
        _ => vec![
            Field::new("base_angle_rad", "rad", "base encoder"),
            Field::new("frame_angle_rad", "rad", "frame encoder"),
        ],
    };
    ChannelLayout::new("/rig/samples", "gyrorig/msg/RigSamples", fields).unwrap()
}

/// Writes one run: five frames over its duration, run/rig/health records, provenance for a
/// simulation; then spoils it as planned.
pub fn write(run: &LabRun) {
    std::fs::create_dir_all(run.path.parent().unwrap()).unwrap();
    if run.fate == Fate::Garbage {
        let bytes: Vec<u8> = (0..500u32).map(|k| (k * 37 + run.index as u32) as u8).collect();
        std::fs::write(&run.path, bytes).unwrap();
        return;
    }
    let mut w = WriterOptions::new()
        .compression_threads(0)
        .flush_interval(None)
        .create(&run.path)
        .unwrap();
    w.write_metadata(&RunInfo {
        run_id: format!("run-{:05}", run.index),
        start_time_ns: run.start_ns,
        start_time_utc: utc_rfc3339(run.start_ns),
        operator: run.operator.into(),
        note: format!("template {}", run.index % 7),
        tool: if run.simulation { "replay" } else { "acquire" }.into(),
        tool_version: "0".into(),
        ..RunInfo::default()
    })
    .unwrap();
    w.write_metadata(&RigInfo {
        profile: run.profile.into(),
        source: if run.simulation {
            "synthetic"
        } else {
            "/dev/ttyUSB0"
        }
        .into(),
        sample_rate_hz: 1000.0,
        ..RigInfo::default()
    })
    .unwrap();
    let lay = layout(run.profile);
    let ch = w.add_channel(&lay).unwrap();
    let step_ns = run.duration_s * 1_000_000_000 / 4;
    let values = vec![0.25; lay.fields.len()];
    for k in 0..5u64 {
        let t = run.start_ns + k * step_ns;
        w.write_frame(
            ch,
            &Frame {
                seq: k,
                device_time_s: (k * step_ns) as f64 / 1e9,
                log_time_ns: t,
                publish_time_ns: t,
                values: &values,
            },
        )
        .unwrap();
    }
    w.write_metadata(&Health {
        frames: 5,
        last_seq: 4,
        fs_device_hz: 1000.0,
        duration_s: run.duration_s as f64,
        gaps: run.gaps,
        frames_missing: run.gaps * 10,
        ..Health::default()
    })
    .unwrap();
    if run.simulation {
        w.write_metadata(&Provenance {
            input_file: "base.mcap".into(),
            model: run.model(),
            solver: "rk4".into(),
            ..Provenance::default()
        })
        .unwrap();
    }
    w.finish().unwrap();
    let len = std::fs::metadata(&run.path).unwrap().len();
    let cut = match run.fate {
        Fate::CutInSummary => Some(len - 40),
        Fate::CutAfterHeader => Some(100),
        _ => None,
    };
    if let Some(cut) = cut {
        let f = std::fs::OpenOptions::new().write(true).open(&run.path).unwrap();
        f.set_len(cut).unwrap();
    }
}

/// Writes every planned run, on many threads: the writer syncs each file it finishes, and the
/// syncs wait on the disk, not the CPU.
pub fn write_all(runs: &[LabRun]) {
    use rayon::prelude::*;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(16).build().unwrap();
    pool.install(|| runs.par_iter().for_each(write));
}
