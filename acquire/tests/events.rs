#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! `/events` of real runs through the real binary over the emulator's pty: the crossings of
//! `--limits` against those computed here from the recorded samples, `--stop-on-alarm`, the
//! markers of `--mark-on SIGUSR1`, read back by `datasets` and by the python `mcap` reader.

mod common;
use common::{acquire, p, run, stderr};

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use datasets::{EventKind, Level, Recording, TimeRange};

/// The python `mcap` reader's view of the file (tools/pycheck/mcap_dump.py).
fn python_dump(path: &Path) -> serde_json::Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tools/pycheck/mcap_dump.py");
    let out = Command::new(std::env::var("PYTHON").unwrap_or_else(|_| "python3".into()))
        .arg(script)
        .arg(path)
        .output()
        .expect("python3 runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The levels of one channel as the test reads them (its own copy of the rule in
/// README/limits.toml: enter strictly beyond a level, leave only back past it by the
/// hysteresis).
#[derive(Clone, Copy)]
struct Rule {
    warn: f64,
    alarm: f64,
    h: f64,
    abs: bool,
}

/// (index of the sample, zone after it: 0 normal, 1 warn, 2 alarm) at every change of zone.
fn crossings(rule: Rule, xs: &[f64]) -> Vec<(usize, u8)> {
    let mut zone = 0u8;
    let mut out = Vec::new();
    for (i, &x) in xs.iter().enumerate() {
        let x = if rule.abs { x.abs() } else { x };
        let mut next = zone;
        // Down first, one zone at a time, while the sample is back past the level by h ...
        if next == 2 && x <= rule.alarm - rule.h {
            next = 1;
        }
        if next == 1 && x <= rule.warn - rule.h {
            next = 0;
        }
        // ... then up to whatever the sample is beyond.
        if x > rule.alarm {
            next = 2;
        } else if x > rule.warn && next < 1 {
            next = 1;
        }
        if next != zone {
            out.push((i, next));
            zone = next;
        }
    }
    out
}

fn zone_of(level: Level) -> u8 {
    match level {
        Level::Info => 0,
        Level::Warning => 1,
        Level::Error => 2,
    }
}

const LIMITS: &str = "# the base angle's magnitude: 2 and 3 sigma of the emulated excitation (0.01 rad)
[limit.base_angle_rad]
warn_above = 0.02
alarm_above = 0.03
hysteresis = 0.002
abs = true

# the frame angle, signed, with levels it may or may not reach
[limit.frame_angle_rad]
warn_above = 0.004
alarm_above = 0.008
hysteresis = 0.0005
";

fn rules() -> [(&'static str, Rule); 2] {
    [
        (
            "base_angle_rad",
            Rule {
                warn: 0.02,
                alarm: 0.03,
                h: 0.002,
                abs: true,
            },
        ),
        (
            "frame_angle_rad",
            Rule {
                warn: 0.004,
                alarm: 0.008,
                h: 0.0005,
                abs: false,
            },
        ),
    ]
}

#[test]
fn limit_crossings_in_events_are_those_of_the_recorded_samples() {
    let dir = tempfile::tempdir().unwrap();
    let limits = dir.path().join("limits.toml");
    std::fs::write(&limits, LIMITS).unwrap();
    let out = dir.path().join("run.mcap");
    let o = run(acquire().args([
        "--emulate",
        "--duration",
        "6s",
        "--seed",
        "7",
        "--limits",
        p(&limits),
        "--out",
        p(&out),
    ]));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));

    let rec = Recording::open(&out).unwrap();
    let cols = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
    let events = rec.events().unwrap();
    let mut total = 0;
    for (name, rule) in rules() {
        let col = &cols.fields.iter().find(|f| f.0 == name).unwrap().2;
        let want: Vec<(u64, u64, u8)> = crossings(rule, col)
            .into_iter()
            .map(|(i, z)| (cols.device_time_s[i].to_bits(), col[i].to_bits(), z))
            .collect();
        let got: Vec<(u64, u64, u8)> = events
            .iter()
            .filter(|e| e.kind == EventKind::Limit && e.channel.as_deref() == Some(name))
            .map(|e| {
                (
                    e.device_time_s.unwrap().to_bits(),
                    e.value.unwrap().to_bits(),
                    zone_of(e.level),
                )
            })
            .collect();
        assert_eq!(got, want, "{name}: the crossings, in order, to the bit");
        total += want.len();
    }
    let base = crossings(rules()[0].1, &cols.fields[0].2);
    assert!(
        base.iter().any(|c| c.1 == 2) && base.iter().any(|c| c.1 == 0),
        "the run reaches the base angle's alarm and comes back: {base:?}"
    );
    assert_eq!(
        events.iter().filter(|e| e.kind == EventKind::Limit).count(),
        total,
        "no other limit events"
    );
    // The limits the run used are attached as they were.
    let att = rec
        .attachments()
        .iter()
        .find(|a| a.name == datasets::LIMITS_ATTACHMENT)
        .expect("limits.toml attached");
    assert_eq!(att.data, LIMITS.as_bytes());

    // The python reader sees the same events as foxglove.Log JSON.
    let dump = python_dump(&out);
    let py: Vec<&serde_json::Value> = dump["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"]["kind"] == "limit")
        .collect();
    assert_eq!(py.len(), total);
    for e in &py {
        assert_eq!(
            (e["topic"].as_str(), e["schema"].as_str()),
            (Some("/events"), Some("foxglove.Log"))
        );
        assert!(
            e["event"]["message"]
                .as_str()
                .unwrap()
                .contains(e["event"]["channel"].as_str().unwrap())
        );
    }
    assert!(dump["attachments"][datasets::LIMITS_ATTACHMENT].is_object());
}

#[test]
fn stop_on_alarm_ends_the_run_at_the_first_alarm_with_exit_5() {
    let dir = tempfile::tempdir().unwrap();
    let limits = dir.path().join("limits.toml");
    std::fs::write(&limits, LIMITS).unwrap();
    let out = dir.path().join("run.mcap");
    let o = run(acquire().args([
        "--emulate",
        "--duration",
        "120s",
        "--seed",
        "7",
        "--limits",
        p(&limits),
        "--stop-on-alarm",
        "--json",
        "--out",
        p(&out),
    ]));
    assert_eq!(o.status.code(), Some(5), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let stop = &report["stopped_on_alarm"];

    let rec = Recording::open(&out).unwrap();
    let cols = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
    assert!(
        cols.seq.len() < 120_000,
        "stopped before the duration: {} frames",
        cols.seq.len()
    );
    // The first alarm, computed here from the recorded samples of either channel.
    let first = rules()
        .iter()
        .filter_map(|(name, rule)| {
            let col = &cols.fields.iter().find(|f| f.0 == *name).unwrap().2;
            crossings(*rule, col)
                .into_iter()
                .find(|c| c.1 == 2)
                .map(|(i, _)| (i, *name, col[i]))
        })
        .min_by_key(|c| c.0)
        .expect("an alarm in the recording");
    assert_eq!(stop["channel"], first.1);
    assert_eq!(stop["value"].as_f64().unwrap().to_bits(), first.2.to_bits());
    assert_eq!(
        stop["device_time_s"].as_f64().unwrap().to_bits(),
        cols.device_time_s[first.0].to_bits()
    );
    let events = rec.events().unwrap();
    let auto: Vec<_> = events.iter().filter(|e| e.kind == EventKind::AutoStop).collect();
    assert_eq!(auto.len(), 1, "{events:?}");
    assert_eq!(auto[0].channel.as_deref(), Some(first.1));
    assert!(auto[0].text.contains(first.1), "{}", auto[0].text);
    // The file was finished as after q: health written, the last frames drained.
    let health: datasets::Health = rec.metadata().unwrap().unwrap();
    assert_eq!(health.frames, cols.seq.len() as u64);
    assert!(cols.seq.len() > first.0, "frames after the alarm were drained");

    // And the human summary says it in a line of its own.
    let out2 = dir.path().join("run2.mcap");
    let o = run(acquire().args([
        "--emulate",
        "--duration",
        "120s",
        "--seed",
        "7",
        "--limits",
        p(&limits),
        "--stop-on-alarm",
        "--quiet",
        "--out",
        p(&out2),
    ]));
    assert_eq!(o.status.code(), Some(5), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.lines()
            .any(|l| l.contains("stopped on alarm: ") && l.contains(first.1)),
        "{text}"
    );
}

#[test]
fn each_sigusr1_to_a_quiet_run_is_one_marker() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.mcap");
    let child = acquire()
        .args([
            "--emulate",
            "--duration",
            "30s",
            "--quiet",
            "--mark-on",
            "SIGUSR1",
            "--out",
            p(&out),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The file exists once the first frames are written, after the listener is installed.
    let t0 = Instant::now();
    while !out.exists() {
        assert!(t0.elapsed() < Duration::from_secs(20), "no file");
        std::thread::sleep(Duration::from_millis(20));
    }
    let pid = child.id().to_string();
    let n = 5;
    for _ in 0..n {
        let k = Command::new("kill").args(["-USR1", &pid]).status().unwrap();
        assert!(k.success());
        // Apart, so that the kernel does not merge two pending signals into one.
        std::thread::sleep(Duration::from_millis(200));
    }
    let k = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(k.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));

    let dump = python_dump(&out);
    let markers: Vec<&serde_json::Value> = dump["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"]["kind"] == "marker")
        .collect();
    assert_eq!(markers.len(), n, "{:?}", dump["events"]);
    let frames: Vec<u64> = dump["messages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m[1].as_u64().unwrap())
        .collect();
    let (first, last) = (frames[0], *frames.last().unwrap());
    for m in &markers {
        let t = m["log_time"].as_u64().unwrap();
        assert!(
            first <= t && t <= last,
            "a marker within the run: {t} not in {first}..{last}"
        );
        assert!(m["event"]["message"].as_str().unwrap().contains("SIGUSR1"));
        assert!(m["event"]["device_time_s"].is_number(), "{m}");
    }
}

#[test]
fn bad_limits_and_marker_signals_are_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        path
    };
    let out = dir.path().join("run.mcap");
    let typo = write("typo.toml", "[limit.base_angle_rad]\nwarn_abve = 0.02\n");
    let unordered = write(
        "order.toml",
        "[limit.base_angle_rad]\nwarn_above = 0.03\nalarm_above = 0.02\n",
    );
    let channel = write("channel.toml", "[limit.gyro_lock]\nwarn_above = 0.5\n");
    let no_alarm = write("warn.toml", "[limit.base_angle_rad]\nwarn_above = 0.02\n");
    for (args, code, words) in [
        (vec!["--limits", p(&typo)], 1, vec!["typo.toml", "warn_abve"]),
        (
            vec!["--limits", p(&unordered)],
            1,
            vec!["warn_above 0.03 must be below alarm_above 0.02"],
        ),
        (
            vec!["--limits", p(&channel)],
            1,
            vec!["gyro_lock", "no such channel", "base_angle_rad"],
        ),
        (
            vec!["--limits", p(&no_alarm), "--stop-on-alarm"],
            1,
            vec!["--stop-on-alarm", "no alarm level"],
        ),
        (vec!["--stop-on-alarm"], 2, vec!["--limits"]),
        (
            vec!["--mark-on", "SIGINT"],
            2,
            vec!["SIGINT", "SIGUSR1 or SIGUSR2"],
        ),
    ] {
        let o = run(acquire()
            .args([
                "--emulate",
                "--duration",
                "2s",
                "--quiet",
                "--out",
                p(&out),
                "--force",
            ])
            .args(&args));
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(code), "{args:?}: {e}");
        for w in words {
            assert!(e.contains(w), "{args:?}: {e}");
        }
        if code == 1 {
            assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
        }
    }
}
