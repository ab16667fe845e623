//! Overloads and stuck runs, end to end through a real pty: the emulator's converter given a
//! lower full scale (`--overload-at`) clips the base angle; the host counts exactly the
//! samples the emulator generated at or beyond 98 % of it, and its events begin where the
//! recorded column, read back here, says each run begins.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

use std::process::{Command, Stdio};

use datasets::{EmulatorRecord, EventKind, Health, Level, Recording, TimeRange};

/// Maximal runs of consecutive `true`s that are at least `min` long.
fn runs(flags: impl Iterator<Item = bool>, min: usize) -> usize {
    let (mut n, mut len) = (0, 0);
    for f in flags.chain(std::iter::once(false)) {
        if f {
            len += 1;
        } else {
            if len >= min {
                n += 1;
            }
            len = 0;
        }
    }
    n
}

#[test]
fn overloads_and_stuck_runs_are_counted_exactly_and_recorded_as_events() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("over.mcap");
    let full_scale = 0.015;
    let o = Command::new(env!("CARGO_BIN_EXE_acquire"))
        .args([
            "--emulate",
            "--duration",
            "3s",
            "--seed",
            "5",
            "--quiet",
            "--stuck-after",
            "8ms",
        ])
        .args(["--overload-at", &format!("base_angle_rad={full_scale}")])
        .args(["--out", out.to_str().unwrap()])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "an overload is no loss: {err}");
    let rec = Recording::open(&out).unwrap();
    let h: Health = rec.metadata().unwrap().unwrap();
    let emu: EmulatorRecord = rec.metadata().unwrap().unwrap();
    assert_eq!(h.frames, 3000, "{h:?}");

    // The emulator's own count of what it clipped, and the host's.
    let injected = emu.overloads["base_angle_rad"];
    assert!(injected > 30, "{emu:?}");
    assert_eq!(h.overloads.get("base_angle_rad"), Some(&injected), "{h:?}");
    assert_eq!(h.overloads.len(), 1, "only the clipped channel: {h:?}");
    assert!(h.overload_checked.iter().any(|c| c == "base_angle_rad"), "{h:?}");

    // From the recorded column: overload runs, and runs of one held value of 8 samples or more.
    let cols = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
    let base = cols.field("base_angle_rad").unwrap();
    let over = |v: &f64| v.abs() >= 0.98 * full_scale;
    assert_eq!(base.iter().filter(|v| over(v)).count() as u64, injected);
    let overload_runs = runs(base.iter().map(over), 1);
    let held: Vec<bool> = std::iter::once(false)
        .chain(base.windows(2).map(|w| w[0].to_bits() == w[1].to_bits()))
        .collect();
    // A run of L equal values is L-1 `held` after its first; 8 samples make 7.
    let stuck = runs(held.iter().copied(), 7);
    assert!(stuck > 0, "clipping holds the rail for a while");
    assert_eq!(
        h.stuck_runs.get("base_angle_rad").copied().unwrap_or(0),
        stuck as u64,
        "{h:?}"
    );

    let events = rec.events().unwrap();
    let of = |level: Level, prefix: &str| {
        events
            .iter()
            .filter(|e| e.kind == EventKind::Overload && e.level == level && e.text.starts_with(prefix))
            .filter(|e| e.channel.as_deref() == Some("base_angle_rad"))
            .count()
    };
    assert_eq!(of(Level::Error, "OVERLOAD"), overload_runs);
    assert_eq!(of(Level::Warning, "STUCK"), stuck);
    // Each run that ends before the record does has its end event.
    let ends_inside = overload_runs - usize::from(base.last().is_some_and(over));
    assert_eq!(of(Level::Info, "OVERLOAD"), ends_inside);
    // Each begin event's device time is a sample where a run begins, each end event's the
    // first sample after one; read back, the runs are the recorded column's, frame for frame.
    let t = &cols.device_time_s;
    for e in events.iter().filter(|e| e.text.starts_with("OVERLOAD")) {
        let k = t.iter().position(|&x| Some(x) == e.device_time_s).unwrap();
        if e.level == Level::Error {
            assert!(over(&base[k]) && (k == 0 || !over(&base[k - 1])), "{e:?}");
        } else {
            assert!(!over(&base[k]) && k > 0 && over(&base[k - 1]), "{e:?}");
        }
    }
    let map = datasets::FaultMap::of(&cols.seq, t, &events);
    let from_column: Vec<usize> = (0..base.len()).filter(|&k| over(&base[k])).collect();
    let from_map: Vec<usize> = map.overloads.iter().flat_map(|r| r.frames.clone()).collect();
    assert_eq!(from_map, from_column);
    let summary = String::from_utf8_lossy(&o.stdout);
    assert!(
        summary.contains(&format!(
            "OVERLOADS (samples at or beyond 98 % of full scale): base_angle_rad {injected}"
        )),
        "{summary}"
    );
}

#[test]
fn a_bad_overload_setting_is_one_line_and_a_nonzero_exit() {
    for (args, needle) in [
        (vec!["--overload-at", "base_angle_rad"], "not FIELD=VALUE"),
        (vec!["--overload-at", "base_angle_rad=x"], "is not a number"),
        (vec!["--overload-at", "base_angle_rad=-1"], "full scale > 0"),
        (vec!["--overload-at", "nope_rad=0.1"], "not a channel of the rig"),
        (vec!["--stuck-after", "0s"], "stuck"),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_acquire"))
            .args(["--emulate", "--duration", "1s", "--quiet", "--out"])
            .arg(std::env::temp_dir().join("never-written.mcap"))
            .args(&args)
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_ne!(o.status.code(), Some(0), "{args:?}");
        assert!(
            err.contains(needle) && err.trim().lines().count() == 1,
            "{args:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}
