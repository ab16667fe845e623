//! The `datasets` binary as a user runs it: outputs, exit codes, one-line errors, no panics.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

use std::path::Path;
use std::process::{Command, Output};

fn datasets(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_datasets"))
        .args(args)
        .output()
        .expect("datasets runs")
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// A failure: the given exit code, exactly one line on stderr naming `needle`, no panic.
fn assert_fails(out: &Output, code: i32, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "stderr: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr:?}");
    assert!(stderr.contains(needle), "{needle:?} in {stderr:?}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn synth_is_deterministic_and_info_describes_it() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    let b = dir.path().join("b.mcap");
    for f in [&a, &b] {
        let out = datasets(&[
            "synth",
            "--out",
            p(f),
            "--seconds",
            "5",
            "--fs",
            "500",
            "--seed",
            "7",
        ]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(String::from_utf8_lossy(&out.stdout).contains("wrote 2500 frames"));
    }
    assert_eq!(
        std::fs::read(&a).unwrap(),
        std::fs::read(&b).unwrap(),
        "same seed, same bytes"
    );

    let out = datasets(&["info", p(&a), "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["channels"][0]["topic"], "/rig/samples");
    assert_eq!(v["channels"][0]["frames"], 2500);
    assert_eq!(v["channels"][0]["fields"][1]["unit"], "rad");
    assert_eq!(v["health"]["frames"], 2500);
    assert_eq!(v["completeness"]["state"], "complete");
    let human = String::from_utf8(datasets(&["info", p(&a)]).stdout).unwrap();
    assert!(
        human.contains("frame_angle_rad") && human.contains("fs 500.0000 Hz"),
        "{human}"
    );
}

#[test]
fn bad_inputs_give_one_line_errors_and_keep_existing_files() {
    let dir = tempfile::tempdir().unwrap();
    let existing = dir.path().join("exists.mcap");
    std::fs::write(&existing, b"keep").unwrap();
    assert_fails(&datasets(&["synth", "--out", p(&existing)]), 1, "already exists");
    assert_eq!(std::fs::read(&existing).unwrap(), b"keep");
    assert_fails(&datasets(&["info", p(&existing)]), 1, "not an MCAP file");
    assert_fails(
        &datasets(&["info", p(&dir.path().join("nope.mcap"))]),
        1,
        "nope.mcap",
    );
    assert_fails(
        &datasets(&["list", p(&dir.path().join("nodir"))]),
        1,
        "not a directory",
    );
    assert_fails(
        &datasets(&["synth", "--out", p(&dir.path().join("x.mcap")), "--fs=-3"]),
        1,
        "fs",
    );
    assert_eq!(datasets(&["frobnicate"]).status.code(), Some(2));
    let out = datasets(&["synth", "--out", p(&existing), "--seconds", "1", "--force"]);
    assert!(out.status.success());
    let good = existing;
    assert_fails(
        &datasets(&[
            "export",
            p(&good),
            "--topic",
            "/rig/none",
            "--csv",
            p(&dir.path().join("o.csv")),
        ]),
        1,
        "/rig/samples",
    );
}

#[test]
fn list_catalogs_every_file_with_its_state_and_writes_parquet() {
    let dir = tempfile::tempdir().unwrap();
    let runs = dir.path().join("runs");
    std::fs::create_dir_all(runs.join("day2")).unwrap();
    let good = runs.join("good.mcap");
    assert!(
        datasets(&["synth", "--out", p(&good), "--seconds", "3"])
            .status
            .success()
    );
    let bytes = std::fs::read(&good).unwrap();
    std::fs::write(runs.join("day2/cut.mcap"), &bytes[..bytes.len() * 2 / 3]).unwrap();
    std::fs::write(runs.join("junk.mcap"), b"junk").unwrap();
    let table = dir.path().join("catalog.parquet");
    let out = datasets(&["list", p(&runs), "--parquet", p(&table)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("complete") && text.contains("truncated") && text.contains("error: "),
        "{text}"
    );
    assert!(text.contains("3 recordings"), "{text}");
    let df = datasets::table::read_parquet(&table).unwrap();
    assert_eq!(df.height(), 3);
    let frames = df.column("frames").unwrap().u64().unwrap();
    assert_eq!(frames.get(1), Some(3000), "good.mcap sorts after day2/cut.mcap");
    // A second list refuses to overwrite the table unless --force.
    assert_fails(
        &datasets(&["list", p(&runs), "--parquet", p(&table)]),
        1,
        "already exists",
    );
    assert!(
        datasets(&["list", p(&runs), "--parquet", p(&table), "--force"])
            .status
            .success()
    );
}

#[test]
fn export_writes_every_frame_to_parquet_and_csv() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run.mcap");
    assert!(
        datasets(&["synth", "--out", p(&run), "--seconds", "2", "--noise", "0.001"])
            .status
            .success()
    );
    let pq = dir.path().join("run.parquet");
    let out = datasets(&["export", p(&run), "--parquet", p(&pq)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let df = datasets::table::read_parquet(&pq).unwrap();
    let cols = datasets::Recording::open(&run)
        .unwrap()
        .read_columns("/rig/samples", datasets::TimeRange::ALL)
        .unwrap();
    assert_eq!(df.height(), 2000);
    let frame: Vec<f64> = df
        .column("frame_angle_rad")
        .unwrap()
        .f64()
        .unwrap()
        .into_no_null_iter()
        .collect();
    assert_eq!(
        frame.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        cols.field("frame_angle_rad")
            .unwrap()
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    );

    let csv = dir.path().join("run.csv");
    assert!(datasets(&["export", p(&run), "--csv", p(&csv)]).status.success());
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("log_time_ns,publish_time_ns,seq,device_time_s,base_angle_rad,frame_angle_rad")
    );
    let row: Vec<&str> = lines.nth(10).unwrap().split(',').collect();
    assert_eq!(row[2], "10");
    assert_eq!(
        row[5].parse::<f64>().unwrap().to_bits(),
        cols.field("frame_angle_rad").unwrap()[10].to_bits()
    );
}

#[test]
fn recover_of_a_cut_file_exits_3_and_of_a_complete_file_0() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run.mcap");
    assert!(
        datasets(&["synth", "--out", p(&run), "--seconds", "150"])
            .status
            .success()
    );
    let fixed = dir.path().join("fixed.mcap");
    let out = datasets(&["recover", p(&run), p(&fixed)]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&run).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let info = String::from_utf8(datasets(&["info", p(&cut)]).stdout).unwrap();
    assert!(info.contains("TRUNCATED"), "{info}");
    let fixed2 = dir.path().join("fixed2.mcap");
    let out = datasets(&["recover", p(&cut), p(&fixed2), "--json"]);
    assert_eq!(out.status.code(), Some(3), "finished with data loss");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["frames_saved"].as_u64().unwrap() > 1000);
    let info = String::from_utf8(datasets(&["info", p(&fixed2)]).stdout).unwrap();
    assert!(
        info.contains("complete") && info.contains("rebuilt by recover"),
        "{info}"
    );
}

#[test]
fn kill_9_during_a_live_recording_loses_at_most_the_flush_interval() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("live.mcap");
    let mut child = Command::new(env!("CARGO_BIN_EXE_datasets"))
        .args([
            "synth",
            "--realtime",
            "--seconds",
            "60",
            "--fs",
            "1000",
            "--out",
            p(&run),
        ])
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(3300));
    child.kill().unwrap(); // SIGKILL
    let killed_at_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    child.wait().unwrap();
    let fixed = dir.path().join("fixed.mcap");
    let report = datasets::recover(&run, &fixed, false).unwrap();
    let rec = datasets::Recording::open(&fixed).unwrap();
    let cols = rec
        .read_columns("/rig/samples", datasets::TimeRange::ALL)
        .unwrap();
    let last = *cols.log_time_ns.last().expect("frames saved");
    let lost_s = (killed_at_ns - last) as f64 * 1e-9;
    assert!(
        lost_s <= 1.1,
        "lost the last {lost_s:.3} s (saved {} frames)",
        report.frames_saved
    );
    assert!(report.frames_saved >= 2000, "{report:?}");
    assert_eq!(
        cols.seq,
        (0..cols.len() as u64).collect::<Vec<_>>(),
        "no gap inside what was saved"
    );
}

#[test]
fn a_fifo_or_a_directory_is_refused_at_once_never_opened() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("stray.mcap");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    // Reading a FIFO would block until a writer comes: the command must answer at once.
    assert_fails(
        &datasets(&["info", p(&fifo)]),
        1,
        "is a FIFO, not a recording file",
    );
    assert_fails(
        &datasets(&["info", p(dir.path())]),
        1,
        "is a directory, not a recording file",
    );
    // The catalog lists the FIFO as an error and goes on.
    let good = dir.path().join("good.mcap");
    let out = datasets(&["synth", "--out", p(&good), "--seconds", "1"]);
    assert!(out.status.success());
    let listed = datasets(&["list", p(dir.path())]);
    assert!(
        listed.status.success(),
        "{}",
        String::from_utf8_lossy(&listed.stderr)
    );
    let text = String::from_utf8_lossy(&listed.stdout);
    assert!(
        text.contains("good.mcap") && text.contains("stray.mcap"),
        "{text}"
    );
}

#[test]
fn an_export_of_a_cut_off_recording_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole.mcap");
    assert!(
        datasets(&["synth", "--out", p(&whole), "--seconds", "120"])
            .status
            .success()
    );
    let bytes = std::fs::read(&whole).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = datasets(&["export", p(&cut), "--csv", p(&dir.path().join("cut.csv"))]);
    assert!(out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.starts_with("datasets: warning: ") && stderr.contains("TRUNCATED after"),
        "{stderr}"
    );
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    let out = datasets(&["export", p(&whole), "--csv", p(&dir.path().join("whole.csv"))]);
    assert!(out.status.success() && out.stderr.is_empty());
}
