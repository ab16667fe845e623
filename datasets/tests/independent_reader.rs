//! The python `mcap` reader with its official ROS 2 decoder (no gyrorig code) reads what Rust
//! wrote: every value bit for bit, the schemas, units, metadata and attachments.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use common::*;
use sha2::Digest;

#[test]
fn python_mcap_reader_decodes_every_frame_and_record_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let expected = write_sample(&path, 5_000, 32 * 1024);
    let v = python_dump(&path, "python");
    assert_doctor_passes(&path);

    // Frames: python yields file order; compare as a set in (log_time, topic) order.
    let mut got: Vec<(String, u64, u64, u64, u64, Vec<u64>)> = v["messages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            (
                m[0].as_str().unwrap().to_owned(),
                m[1].as_u64().unwrap(),
                m[2].as_u64().unwrap(),
                m[3].as_u64().unwrap(),
                m[4].as_u64().unwrap(),
                m[5].as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_u64().unwrap())
                    .collect(),
            )
        })
        .collect();
    got.sort_by(|a, b| (a.1, &a.0).cmp(&(b.1, &b.0)));
    assert_eq!(got.len(), expected.frames.len());
    assert_eq!(got, sorted(expected.frames));

    // Schemas and units.
    let rig = &v["channels"]["/rig/samples"];
    assert_eq!(rig["schema"], "gyrorig/msg/RigSamples");
    assert_eq!(rig["schema_encoding"], "ros2msg");
    assert_eq!(rig["message_encoding"], "cdr");
    let names: Vec<&str> = rig["fields"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    let mut want = vec!["seq", "device_time_s"];
    let layout = rig_layout();
    want.extend(layout.field_names());
    assert_eq!(names, want);
    assert_eq!(v["channels"]["/sim/tandem"]["metadata"]["unit.p1_pa"], "Pa");

    // Metadata records, key for key, as the Rust mapping writes them.
    let map = |m: std::collections::BTreeMap<String, String>| serde_json::to_value(m).unwrap();
    for (key, record) in [
        ("run", datasets::to_map(&expected.run).unwrap()),
        ("rig", datasets::to_map(&expected.rig).unwrap()),
        ("health", datasets::to_map(&expected.health).unwrap()),
        ("provenance", datasets::to_map(&expected.provenance).unwrap()),
    ] {
        assert_eq!(v["metadata"][key], map(record), "{key}");
    }
    assert_eq!(v["metadata"]["run"]["operator"], "Jana");
    assert_eq!(v["metadata"]["rig"]["sample_rate_hz"], "1000.0");

    for (name, media, data) in &expected.attachments {
        let a = &v["attachments"][name];
        assert_eq!(a["media_type"], media.as_str());
        assert_eq!(a["sha256"], datasets::hex(&sha2::Sha256::digest(data)));
    }
}
