//! Triggered capture end to end: the emulated rig (a real pty) taps or steps its base, `acquire
//! --trigger` records only the captures, and the recording read back holds, by its own seq
//! column, exactly the requested pre- and post-trigger samples around the sample where the
//! level is crossed, with one `trigger` event per capture.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use common::{acquire, p, run, stderr};
use datasets::{EventKind, Health, Recording, TimeRange, TriggerRecord};

const PRE: u64 = 200;
const POST: u64 = 400;
const LEVEL: f64 = 0.005;
const AMPLITUDE: f64 = 0.01;

/// Records steps every 0.6 s or taps every 1 s with `condition`, three captures of 0.2 s + 0.4 s.
fn record(dir: &std::path::Path, excitation: &str, condition: &str) -> (Recording, String) {
    let out = dir.join(format!("{excitation}-{}.mcap", condition.contains('>')));
    let o = run(acquire()
        .args([
            "--emulate",
            "--quiet",
            "--duration",
            "20s",
            "--excitation",
            excitation,
        ])
        .args([
            "--step-every",
            "600ms",
            "--tap-every",
            "1s",
            "--tap-width",
            "10ms",
        ])
        .args(["--base-std", &AMPLITUDE.to_string()])
        .args([
            "--trigger",
            condition,
            "--pretrigger",
            "0.2s",
            "--posttrigger",
            "0.4s",
        ])
        .args(["--rearm", "3", "--out", p(&out)]));
    assert_eq!(
        o.status.code(),
        Some(0),
        "ends itself after the last capture: {}",
        stderr(&o)
    );
    (
        Recording::open(&out).unwrap(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
    )
}

#[test]
fn captures_hold_exactly_the_samples_around_the_crossing_for_taps_and_steps() {
    let dir = tempfile::tempdir().unwrap();
    // The sample where the noiseless base first lies beyond the level: a step is at its full
    // height on its first sample (seq = t * fs); a 10 ms half-sine tap of 0.01 rad first exceeds
    // 0.005 rad 2 ms in (0.0059 rad, 40 noise deviations clear).
    let cases: [(&str, &str, [u64; 3]); 3] = [
        ("tap", "base_angle_rad > 0.005", [1002, 2002, 3002]),
        ("step", "base_angle_rad > 0.005", [600, 1800, 3000]),
        ("step", "base_angle_rad < 0.005", [1200, 2400, 3600]),
    ];
    for (excitation, condition, want) in cases {
        let (rec, summary) = record(dir.path(), excitation, condition);
        let cols = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
        let base = cols.field("base_angle_rad").unwrap();
        let rising = condition.contains('>');
        let beyond = |v: f64| if rising { v > LEVEL } else { v < LEVEL };

        // The captures, from the seq column alone: runs of consecutive counter values.
        let mut starts = vec![0];
        starts.extend((1..cols.seq.len()).filter(|&k| cols.seq[k] != cols.seq[k - 1] + 1));
        assert_eq!(starts.len(), 3, "{excitation} {condition}: three captures");
        let mut ends = starts[1..].to_vec();
        ends.push(cols.seq.len());
        let events: Vec<_> = rec
            .events()
            .unwrap()
            .into_iter()
            .filter(|e| e.kind == EventKind::Trigger)
            .collect();
        assert_eq!(events.len(), 3, "{events:?}");
        for (i, (&a, &b)) in starts.iter().zip(&ends).enumerate() {
            assert_eq!((b - a) as u64, PRE + POST, "{excitation} {condition} capture {i}");
            let k = a + PRE as usize;
            // The trigger sample is the first beyond the level, by the recorded values.
            assert!(
                beyond(base[k]) && !beyond(base[k - 1]),
                "{excitation} {condition} {i}"
            );
            assert!(
                base[a..k].iter().all(|&v| !beyond(v)),
                "no earlier crossing in the pre-trigger"
            );
            assert_eq!(cols.seq[k], want[i], "{excitation} {condition} capture {i}");
            let e = &events[i];
            assert_eq!(e.device_time_s, Some(cols.device_time_s[k]), "{e:?}");
            assert_eq!(
                (e.channel.as_deref(), e.value),
                (Some("base_angle_rad"), Some(LEVEL))
            );
            assert!(e.text.contains(&format!("capture {} of 3", i + 1)), "{}", e.text);
        }

        let t: TriggerRecord = rec.metadata().unwrap().unwrap();
        assert_eq!(
            (t.pre_samples, t.post_samples, t.captures, t.rearm),
            (PRE, POST, 3, 3)
        );
        assert_eq!(t.slope, if rising { "rising" } else { "falling" });
        let h: Health = rec.metadata().unwrap().unwrap();
        assert_eq!(h.frames, cols.seq.len() as u64);
        assert_eq!(
            (h.gaps, h.frames_missing),
            (0, 0),
            "between captures is no loss: {h:?}"
        );
        assert_eq!(h.frames + h.not_captured, h.last_seq - h.first_seq + 1, "{h:?}");
        assert!(
            h.last_seq >= want[2] + POST - 1,
            "the run went on to the last capture's end: {h:?}"
        );
        assert!(summary.contains("captures 3 of 3"), "{summary}");
    }
}

#[test]
fn bad_trigger_arguments_are_one_line_and_a_nonzero_exit() {
    let never = std::env::temp_dir().join("never-written-trigger.mcap");
    for (args, needle) in [
        (vec!["--trigger", "base_angle_rad"], "not CHANNEL > LEVEL"),
        (
            vec!["--trigger", "base_angle_rad >= 1"],
            "only > (rising) and < (falling)",
        ),
        (vec!["--trigger", "base_angle_rad > one"], "is not a number"),
        (
            vec!["--trigger", "nope_rad > 1"],
            "nope_rad is not a channel of the rig",
        ),
        (
            vec!["--trigger", "base_angle_rad > 1", "--hysteresis", "-1"],
            "--hysteresis",
        ),
        (
            vec!["--trigger", "base_angle_rad > 1", "--posttrigger", "0s"],
            "--posttrigger",
        ),
        (
            vec!["--trigger", "base_angle_rad > 1", "--pretrigger", "soon"],
            "--pretrigger",
        ),
        (vec!["--trigger", "base_angle_rad > 1", "--rearm", "0"], "--rearm"),
        (
            vec!["--trigger", "base_angle_rad > 1", "--pretrigger", "5h"],
            "at most 60 s",
        ),
        (
            vec!["--trigger", "base_angle_rad > 0"],
            "needed with a level of 0",
        ),
        (
            vec!["--trigger", "base_angle_rad > 1", "--split-every", "5s"],
            "one file",
        ),
        (vec!["--excitation", "tap", "--tap-width", "5s"], "--tap-width"),
    ] {
        let o = run(acquire()
            .args(["--emulate", "--duration", "1s", "--quiet", "--out", p(&never)])
            .args(&args));
        let err = stderr(&o);
        assert_ne!(o.status.code(), Some(0), "{args:?}");
        assert!(
            err.contains(needle) && err.trim().lines().count() == 1,
            "{args:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// A tap test where the first tap comes after the start timeout (5 s): the frames left out
/// before it are frames received, so the run waits for its capture instead of calling the rig
/// silent.
#[test]
fn a_first_trigger_after_the_start_timeout_is_waited_for() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("late.mcap");
    let o = run(acquire()
        .args(["--emulate", "--quiet", "--duration", "20s", "--excitation", "tap"])
        .args(["--tap-every", "6s", "--tap-width", "10ms"])
        .args(["--base-std", &AMPLITUDE.to_string()])
        .args(["--trigger", "base_angle_rad > 0.005", "--pretrigger", "0.2s"])
        .args(["--posttrigger", "0.4s", "--out", p(&out)]));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let rec = Recording::open(&out).unwrap();
    let cols = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
    assert_eq!(cols.seq.len() as u64, PRE + POST);
    // The first tap at 6 s, first beyond the level 2 ms in.
    assert_eq!(cols.seq[PRE as usize], 6002);
}
