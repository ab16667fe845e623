//! The operator's marker in a real terminal (tmux): `m` in `acquire`'s live dashboard, a note
//! typed and Enter, and the note in the recording's `/events` after the run, read by the
//! python `mcap` reader as well as by `datasets`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::Duration;

use datasets::{EventKind, Recording};
use tests::{Tmux, bin, p};

const WAIT: Duration = Duration::from_secs(30);

#[test]
fn m_and_a_note_in_the_live_dashboard_is_a_marker_in_the_recording() {
    if !Tmux::available() {
        panic!("tmux is not installed (.ci/run installs it)");
    }
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("marked.mcap");
    let code = dir.path().join("exit");
    let limits = dir.path().join("limits.toml");
    // A level the emulated base angle (0.01 rad rms) crosses within seconds.
    std::fs::write(
        &limits,
        "[limit.base_angle_rad]\nwarn_above = 0.015\nhysteresis = 0.001\nabs = true\n",
    )
    .unwrap();
    let cmd = format!(
        "{} --emulate --duration 120s --limits {} --out {}; echo $? > {}",
        p(&bin("acquire")),
        p(&limits),
        p(&run),
        p(&code)
    );
    let t = Tmux::start("marker", 200, 60, &cmd);
    t.wait_for(&[" LIVE ", "m mark"], WAIT);
    // The limit's state shows in the health panel once crossed.
    t.wait_for(&["WARN base_angle_rad"], WAIT);
    t.keys(&["m"]);
    t.wait_for(&["marker note:", "enter records, esc cancels"], WAIT);
    t.keys(&["valve", "Space", "opened", "Enter"]);
    t.wait_for(&["marker 1: valve opened recorded at t ="], WAIT);
    t.keys(&["q"]);
    let t0 = std::time::Instant::now();
    while !code.exists() {
        assert!(t0.elapsed() < WAIT, "acquire did not end");
        std::thread::sleep(Duration::from_millis(100));
    }
    let rc: i32 = std::fs::read_to_string(&code).unwrap().trim().parse().unwrap();
    assert_eq!(rc, 0, "{}", t.history());

    let rec = Recording::open(&run).unwrap();
    let events = rec.events().unwrap();
    let markers: Vec<_> = events.iter().filter(|e| e.kind == EventKind::Marker).collect();
    assert_eq!(markers.len(), 1, "{events:?}");
    assert_eq!(markers[0].text, "marker 1: valve opened");
    assert!(events.iter().any(|e| e.kind == EventKind::Limit), "{events:?}");

    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tools/pycheck/mcap_dump.py");
    let out = std::process::Command::new(std::env::var("PYTHON").unwrap_or_else(|_| "python3".into()))
        .args([script, p(&run)])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let dump: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let py: Vec<&str> = dump["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"]["kind"] == "marker")
        .map(|e| e["event"]["message"].as_str().unwrap())
        .collect();
    assert_eq!(py, ["marker 1: valve opened"]);
}
