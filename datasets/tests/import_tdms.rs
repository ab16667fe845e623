//! `datasets import` of TDMS files written by python `nptdms` (no one here wrote them): the
//! LabVIEW layout of one segment a second with a slow channel in another group, NI waveform
//! timing, sensors applied; the values read back equal nptdms's own read of the file.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

use std::path::Path;
use std::process::{Command, Output};

use datasets::{Recording, RigInfo, RunInfo, TimeRange};
use serde_json::Value;

const WRITE: &str = r#"
import hashlib, json, sys
import numpy as np
from nptdms import TdmsFile, TdmsWriter, ChannelObject, GroupObject, RootObject
path = sys.argv[1]
rng = np.random.default_rng(5)
n = 3000
ai0 = rng.normal(0.0, 1.0, n)
ai1 = 0.5 * ai0 + rng.normal(0.0, 0.1, n)
start = np.datetime64("2026-03-04T05:06:07.250000")
wf = {"wf_increment": 0.001, "wf_start_time": start, "wf_samples": 1000, "unit_string": "V"}
with TdmsWriter(path) as w:
    for k in range(3):  # LabVIEW's "one segment a second"
        seg = [RootObject({"name": "bench day", "author": "lab"}), GroupObject("Rig"),
               ChannelObject("Rig", "AI0", ai0[k * 1000:(k + 1) * 1000], properties=wf),
               ChannelObject("Rig", "AI1", ai1[k * 1000:(k + 1) * 1000], properties=wf)]
        if k == 0:
            seg.append(ChannelObject("Slow", "Temp", np.array([20.0, 20.1, 20.2]),
                                     properties={"wf_increment": 1.0, "unit_string": "degC"}))
        w.write_segment(seg)
with TdmsWriter(path.replace(".tdms", "_text.tdms")) as w:
    w.write_segment([ChannelObject("Rig", "AI0", ai0[:1000], properties=wf),
                     ChannelObject("Rig", "Operator", ["A. Novak"])])
f = TdmsFile.read(path)
print(json.dumps({
    "ai0": [float(v) for v in f["Rig"]["AI0"][:]],
    "ai1": [float(v) for v in f["Rig"]["AI1"][:]],
    "sha256": hashlib.sha256(open(path, "rb").read()).hexdigest(),
}))
"#;

fn datasets(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_datasets"))
        .args(args)
        .output()
        .expect("datasets runs")
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

#[track_caller]
fn assert_fails(out: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr:?}");
    assert!(stderr.contains(needle), "{needle:?} in {stderr:?}");
}

#[test]
fn a_labview_style_tdms_imports_with_its_timing_and_sensors() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("bench.tdms");
    let out = Command::new(std::env::var("PYTHON").unwrap_or_else(|_| "python3".into()))
        .args(["-c", WRITE, p(&src)])
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "nptdms: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let want: Value = serde_json::from_slice(&out.stdout).unwrap();
    let col = |k: &str| {
        want[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect::<Vec<_>>()
    };
    let (ai0, ai1) = (col("ai0"), col("ai1"));
    let run = dir.path().join("run.mcap");
    let map = ["--map", "base_angle_rad=AI0", "--map", "frame_angle_rad=AI1"];

    // Every channel kept but the text one (left out, said in the summary): the slow one is
    // sampled at 1 Hz against 1 kHz, and the import says so.
    let mut args = vec!["import", p(&src), "--out", p(&run), "--profile", "tandem"];
    args.extend(map);
    assert_fails(
        &datasets(&args),
        "the channels to import have different sample intervals (AI0 0.001 s, AI1 0.001 s, Temp 1 s)",
    );
    assert!(!run.exists());
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 2, "only the sources are left: {names:?}");

    let sensors = dir.path().join("sensors.toml");
    std::fs::write(
        &sensors,
        "[sensor.base_angle_rad]\nsensitivity = 2.0\nsource_unit = \"V\"\nunit = \"rad\"\noffset = 0.1\n\
         serial = \"INC-7\"\ncalibrated = 2026-01-10\ninterval_days = 365\n\n\
         [sensor.frame_angle_rad]\nsensitivity = 4.0\nsource_unit = \"V\"\nunit = \"rad\"\n",
    )
    .unwrap();
    args.extend(["--only-mapped", "--sensors", p(&sensors)]);
    let ok = datasets(&args);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    // A text channel beside the numbers is left out, and the summary says why.
    let text = datasets::import::import(&datasets::import::ImportSettings {
        source: dir.path().join("bench_text.tdms"),
        out: dir.path().join("text.mcap"),
        ..Default::default()
    })
    .unwrap();
    assert_eq!(text.frames, 1000);
    assert_eq!(text.fields, [("ai0".to_string(), "AI0".to_string())]);
    assert_eq!(text.skipped, ["\"Operator\" (string values, not numbers)"]);

    let rec = Recording::open(&run).unwrap();
    let cols = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
    let names: Vec<&str> = cols.fields.iter().map(|f| f.0.as_str()).collect();
    assert_eq!(names, ["base_angle_rad", "frame_angle_rad"]);
    let base: Vec<f64> = ai0.iter().map(|v| (v - 0.1) / 2.0).collect();
    let frame: Vec<f64> = ai1.iter().map(|v| v / 4.0).collect();
    assert_eq!(cols.field("base_angle_rad").unwrap(), base);
    assert_eq!(cols.field("frame_angle_rad").unwrap(), frame);
    assert_eq!(cols.seq, (0..3000).collect::<Vec<u64>>());
    let t: Vec<f64> = (0..3000).map(|k| k as f64 * 0.001).collect();
    assert_eq!(cols.device_time_s, t);

    let run_info: RunInfo = rec.metadata().unwrap().unwrap();
    // wf_start_time 2026-03-04T05:06:07.25 UTC
    assert_eq!(run_info.start_time_utc, "2026-03-04T05:06:07.250000000Z");
    assert_eq!(Some(run_info.source_sha256.as_str()), want["sha256"].as_str());
    assert_eq!(run_info.source_file, "bench.tdms");
    let rig: RigInfo = rec.metadata().unwrap().unwrap();
    assert_eq!(rig.profile, "tandem");
    assert_eq!(rig.sample_rate_hz, 1000.0);
    assert_eq!(rig.sensors["base_angle_rad"].serial, "INC-7");
    let health: datasets::Health = rec.metadata().unwrap().unwrap();
    assert_eq!((health.frames, health.gaps), (3000, 0));
}
