//! The `/events` channel: events written between frames read back in time order by the
//! reader (indexed and, for a cut file, by its scan), by the python `mcap` reader with no
//! gyrorig code, and past `pymcap-cli doctor`; the frames around them are untouched.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use common::*;
use datasets::{Event, EventKind, Frame, Level, Recording, RecordingWriter, TimeRange};

fn event(i: u64) -> Event {
    let kinds = [
        EventKind::Marker,
        EventKind::Warning,
        EventKind::Limit,
        EventKind::Fault,
    ];
    let levels = [Level::Info, Level::Warning, Level::Error];
    let mut e = Event::new(
        1_000_000 + i * 7_000_000 + 3,
        kinds[i as usize % kinds.len()],
        levels[i as usize % levels.len()],
        format!("event {i}: précession \"quoted\""),
    );
    if i % 2 == 0 {
        e.channel = Some("precession_angle_rad".into());
        e.value = Some(i as f64 * 0.125 - 1.0);
        e.device_time_s = Some(i as f64 * 0.007);
    }
    e
}

/// 2 000 frames over small chunks with an event every 7th frame; returns the events.
fn write(path: &std::path::Path) -> Vec<Event> {
    let mut w = RecordingWriter::options().chunk_size(4096).create(path).unwrap();
    let ch = w.add_channel(&rig_layout()).unwrap();
    let n_fields = rig_layout().fields.len();
    let mut events = Vec::new();
    for i in 0..2_000u64 {
        let values: Vec<f64> = (0..n_fields).map(|j| value(i, j)).collect();
        let t = 1_000_000 + i * 1_000_000;
        w.write_frame(
            ch,
            &Frame {
                seq: i,
                device_time_s: i as f64 * 1e-3,
                log_time_ns: t,
                publish_time_ns: t,
                values: &values,
            },
        )
        .unwrap();
        if i % 7 == 0 {
            let e = event(i / 7);
            w.write_event(&e).unwrap();
            events.push(e);
        }
    }
    w.finish().unwrap();
    events
}

#[test]
fn events_read_back_exactly_here_and_in_python() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let written = write(&path);
    let rec = Recording::open(&path).unwrap();
    assert_eq!(rec.events().unwrap(), written);
    // The frames are as if no event had been written.
    assert_eq!(rec.channels().len(), 1);
    let cols = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
    assert_eq!(cols.len(), 2_000);
    assert_eq!(rec.frames("/rig/samples", TimeRange::ALL).unwrap().count(), 2_000);

    let v = python_dump(&path, "python");
    assert_doctor_passes(&path);
    assert_eq!(v["messages"].as_array().unwrap().len(), 2_000);
    let got = v["events"].as_array().unwrap();
    assert_eq!(got.len(), written.len());
    for (g, e) in got.iter().zip(&written) {
        assert_eq!(g["topic"], "/events");
        assert_eq!(g["schema"], "foxglove.Log");
        assert_eq!(g["schema_encoding"], "jsonschema");
        assert_eq!(g["log_time"].as_u64(), Some(e.time_ns));
        let m = &g["event"];
        assert_eq!(m["timestamp"]["sec"].as_u64(), Some(e.time_ns / 1_000_000_000));
        assert_eq!(m["timestamp"]["nsec"].as_u64(), Some(e.time_ns % 1_000_000_000));
        assert_eq!(m["message"].as_str(), Some(e.text.as_str()));
        assert_eq!(m["kind"].as_str(), Some(e.kind.as_str()));
        let level = match e.level {
            Level::Info => 2,
            Level::Warning => 3,
            Level::Error => 4,
        };
        assert_eq!(m["level"].as_u64(), Some(level));
        assert_eq!(m["channel"].as_str(), e.channel.as_deref());
        assert_eq!(m["value"].as_f64(), e.value);
    }
}

#[test]
fn a_cut_recording_keeps_the_events_of_its_complete_chunks() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let written = write(&path);
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let rec = Recording::open(&cut).unwrap();
    let events = rec.events().unwrap();
    let frames = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
    // The events kept are the first ones written: every one before the last frame kept, and
    // none written after the frame that follows it (an event beside the cut may go either way).
    let last_t = *frames.log_time_ns.last().unwrap();
    assert_eq!(events[..], written[..events.len()]);
    assert!(events.len() < written.len());
    assert!(
        written
            .iter()
            .filter(|e| e.time_ns < last_t)
            .all(|e| events.contains(e))
    );
    assert!(events.iter().all(|e| e.time_ns < last_t + 1_000_000));
    assert!(events.len() > 10);
}
