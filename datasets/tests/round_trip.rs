//! Write -> read gives the same frames, metadata and attachments, bit for bit.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use std::path::Path;

use common::*;
use datasets::{Completeness, DatasetError, Frame, Recording, TimeRange, WriterOptions};

/// The sample recording of `n` frames written in `dir` and opened.
fn open_sample(dir: &Path, n: u64, chunk_size: u64) -> Recording {
    let path = dir.join("run.mcap");
    write_sample(&path, n, chunk_size);
    Recording::open(&path).unwrap()
}

#[test]
fn frames_metadata_and_attachments_round_trip_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let expected = write_sample(&path, 20_000, 64 * 1024);
    let rec = Recording::open(&path).unwrap();
    assert_eq!(rec.completeness(), &Completeness::Complete);
    assert_eq!(read_all(&rec), sorted(expected.frames.clone()));
    assert_eq!(rec.require_metadata::<datasets::RunInfo>().unwrap(), expected.run);
    assert_eq!(rec.require_metadata::<datasets::RigInfo>().unwrap(), expected.rig);
    assert_eq!(
        rec.require_metadata::<datasets::Health>().unwrap(),
        expected.health
    );
    assert_eq!(
        rec.require_metadata::<datasets::Provenance>().unwrap(),
        expected.provenance
    );
    let got: Vec<_> = rec
        .attachments()
        .iter()
        .map(|a| (a.name.clone(), a.media_type.clone(), a.data.clone()))
        .collect();
    assert_eq!(got, expected.attachments);
    assert_eq!(rec.channel("/rig/samples").unwrap().layout, rig_layout());
    assert_eq!(rec.channel("/sim/tandem").unwrap().frames, 5_000);
}

#[test]
fn column_batches_concatenate_to_the_columns_and_equal_the_frame_stream() {
    let dir = tempfile::tempdir().unwrap();
    let rec = open_sample(dir.path(), 20_000, 16 * 1024);
    for topic in ["/rig/samples", "/sim/tandem"] {
        for range in [
            TimeRange::ALL,
            TimeRange::new(T0 + 3_000_000_000, T0 + 11_500_000_000),
        ] {
            let whole = rec.read_columns(topic, range).unwrap();
            let mut joined = datasets::Columns::default();
            let mut batches = 0;
            for b in rec.column_batches(topic, range).unwrap() {
                let b = b.unwrap();
                if joined.fields.is_empty() {
                    joined = b;
                } else {
                    joined.append(b);
                }
                batches += 1;
            }
            assert!(batches > 1, "{topic}: a long recording comes in several batches");
            assert_eq!(joined, whole, "{topic}");
            // The stream of single frames holds the same values, bit for bit.
            let streamed: Vec<_> = rec.frames(topic, range).unwrap().map(Result::unwrap).collect();
            assert_eq!(streamed.len(), whole.len());
            for (i, f) in streamed.iter().enumerate() {
                assert_eq!(f.seq(), whole.seq[i]);
                assert_eq!(f.log_time_ns, whole.log_time_ns[i]);
                for (j, (_, _, col)) in whole.fields.iter().enumerate() {
                    assert_eq!(f.value(j).to_bits(), col[i].to_bits());
                }
            }
        }
    }
}

#[test]
fn columns_and_time_ranges_select_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let rec = open_sample(dir.path(), 10_000, 16 * 1024);
    let all = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
    assert_eq!(all.len(), 10_000);
    assert_eq!(
        all.field("ch3_rad").unwrap()[17].to_bits(),
        value(17, 3).to_bits()
    );
    // [2.5 s, 7.5 s) of log time: frames 2500..7500 (log time is t + 1234 ns)
    let range = TimeRange::new(T0 + 2_500_000_000, T0 + 7_500_000_000);
    let part = rec.read_columns("/rig/samples", range).unwrap();
    assert_eq!(part.seq.first(), Some(&2500));
    assert_eq!(part.seq.last(), Some(&7499));
    assert_eq!(part.len(), 5000);
    assert!(part.log_time_ns.iter().all(|&t| range.contains(t)));
    let none = rec.read_columns("/rig/samples", TimeRange::new(0, T0)).unwrap();
    assert!(none.is_empty());
}

#[test]
fn missing_channel_names_the_file_and_the_channels_there_are() {
    let dir = tempfile::tempdir().unwrap();
    let rec = open_sample(dir.path(), 10, 1 << 20);
    let err = rec.frames("/rig/nope", TimeRange::ALL).unwrap_err().to_string();
    assert!(
        err.contains("run.mcap") && err.contains("/rig/nope") && err.contains("/sim/tandem"),
        "{err}"
    );
}

#[test]
fn writer_refuses_existing_files_writes_after_finish_and_wrong_frames() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    std::fs::write(&path, b"precious").unwrap();
    let err = WriterOptions::new().create(&path).unwrap_err();
    assert!(matches!(err, DatasetError::OutputExists { .. }), "{err}");
    assert_eq!(std::fs::read(&path).unwrap(), b"precious");

    let mut w = WriterOptions::new().overwrite(true).create(&path).unwrap();
    let ch = w.add_channel(&rig_layout()).unwrap();
    let frame = Frame {
        seq: 0,
        device_time_s: 0.0,
        log_time_ns: 1,
        publish_time_ns: 1,
        values: &[1.0; 3],
    };
    assert!(matches!(
        w.write_frame(ch, &frame),
        Err(DatasetError::FieldCount {
            expected: 10,
            got: 3,
            ..
        })
    ));
    let first = w.finish().unwrap();
    assert_eq!(w.finish().unwrap(), first, "finish is idempotent");
    let frame = Frame {
        values: &[0.0; 10],
        ..frame
    };
    assert!(matches!(
        w.write_frame(ch, &frame),
        Err(DatasetError::WriterFinished)
    ));
    assert!(Recording::open(&path).unwrap().channels().len() == 1);
}

#[test]
fn not_mcap_and_foreign_schemas_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"hello, I am not an MCAP file at all").unwrap();
    let err = Recording::open(&junk).unwrap_err();
    assert!(
        matches!(err, DatasetError::NotMcap { .. }) && err.to_string().contains("junk.mcap"),
        "{err}"
    );
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    assert!(matches!(
        Recording::open(&empty),
        Err(DatasetError::NotMcap { .. })
    ));

    // A valid MCAP file with a JSON channel: not ours.
    let foreign = dir.path().join("foreign.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&foreign).unwrap())).unwrap();
    let schema = w.add_schema("Pose", "jsonschema", b"{}").unwrap();
    let ch = w
        .add_channel(schema, "/rig/pose", "json", &Default::default())
        .unwrap();
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: 0,
            publish_time: 0,
        },
        b"{}",
    )
    .unwrap();
    w.finish().unwrap();
    drop(w);
    let err = Recording::open(&foreign).unwrap_err();
    assert!(matches!(err, DatasetError::UnknownSchema { .. }), "{err}");
    assert!(err.to_string().contains("/rig/pose"), "{err}");
}
