//! `datasets import` in the loop: a synthetic recording exported to CSV by python (no gyrorig
//! code), imported, analysed, replayed and reported as any recording; the FRF the same as on
//! the original.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::process::Command;

use tests::{ok, p, run};

/// The frames of `/rig/samples` as CSV, written by the python `mcap` reader (repr() floats
/// round-trip exactly).
const EXPORT: &str = r#"
import sys
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
with open(sys.argv[1], "rb") as f, open(sys.argv[2], "w") as out:
    out.write("time_s,base_angle_rad,frame_angle_rad\n")
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    for _, ch, _, m in reader.iter_decoded_messages(topics=["/rig/samples"]):
        out.write(f"{m.device_time_s!r},{m.base_angle_rad!r},{m.frame_angle_rad!r}\n")
"#;

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap()
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn python_export(mcap: &Path, csv: &Path) {
    let out = Command::new(std::env::var("PYTHON").unwrap_or_else(|_| "python3".into()))
        .args(["-c", EXPORT, p(mcap), p(csv)])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn an_imported_csv_gives_the_originals_frf_and_replays_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let orig = dir.path().join("orig.mcap");
    ok(
        "datasets",
        &["synth", "--out", p(&orig), "--seconds", "40", "--fs", "500"],
    );
    let csv = dir.path().join("orig.csv");
    python_export(&orig, &csv);
    let imported = dir.path().join("imported.mcap");
    let text = ok(
        "datasets",
        &["import", p(&csv), "--out", p(&imported), "--profile", "tandem"],
    );
    assert!(text.contains("imported 20000 frames"), "{text}");

    let a = json(&ok("analyze", &["frf", p(&orig), "--json"]));
    let b = json(&ok("analyze", &["frf", p(&imported), "--json"]));
    assert_eq!(floats(&a["f_hz"]), floats(&b["f_hz"]));
    let (ha, hb) = (floats(&a["h1_abs"]), floats(&b["h1_abs"]));
    assert_eq!(ha.len(), hb.len());
    assert!(ha.len() > 100, "{} bins", ha.len());
    for (i, (x, y)) in ha.iter().zip(&hb).enumerate() {
        assert!((x - y).abs() <= 1e-12 * x.abs(), "bin {i}: {x} vs {y}");
    }

    let info = json(&ok("datasets", &["info", p(&imported), "--json"]));
    assert_eq!(info["health"]["frames"], 20000);
    assert_eq!(info["health"]["gaps"], 0);
    let sim = dir.path().join("imported.sim.mcap");
    ok("replay", &[p(&imported), "--out", p(&sim)]);
    let report_dir = dir.path().join("report");
    let out = run(
        "analyze",
        &["report", p(&imported), "--sim", p(&sim), "--out", p(&report_dir)],
    );
    // PASS (0) or FAIL (4): the report is made either way, from an imported run unchanged.
    assert!(
        matches!(out.status.code(), Some(0 | 4)),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(report_dir.join("report.md").exists());
}
