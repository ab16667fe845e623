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

/// The file offsets of the message index records of `topic`'s channel, in chunk order.
fn message_index_offsets(bytes: &[u8], topic: &str) -> Vec<usize> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let id = summary.channels.values().find(|c| c.topic == topic).unwrap().id;
    let mut indexes: Vec<_> = summary.chunk_indexes.iter().collect();
    indexes.sort_by_key(|c| c.chunk_start_offset);
    indexes
        .iter()
        .filter_map(|c| c.message_index_offsets.get(&id).map(|&o| o as usize))
        .collect()
}

#[test]
fn a_wrong_message_index_count_changes_nothing_that_is_read() {
    // A full read places each chunk's frames by the counts of the message indexes after the
    // chunks. Counts that are wrong (one record shorter than it says) must not change a value:
    // the read falls back to decoding without them.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    write_sample(&path, 20_000, 16 * 1024);
    let good = Recording::open(&path).unwrap();
    let expected = good.read_columns("/rig/samples", TimeRange::ALL).unwrap();
    assert_eq!(expected.len(), 20_000);
    let mut bytes = std::fs::read(&path).unwrap();
    let offsets = message_index_offsets(&bytes, "/rig/samples");
    assert!(offsets.len() > 3, "several chunks");
    // The record: opcode, u64 length, u16 channel id, u32 byte length of 16-byte entries.
    for &at in &offsets[1..3] {
        let len = u32::from_le_bytes(bytes[at + 11..at + 15].try_into().unwrap());
        bytes[at + 11..at + 15].copy_from_slice(&(len - 16).to_le_bytes());
    }
    let damaged = dir.path().join("damaged-index.mcap");
    std::fs::write(&damaged, &bytes).unwrap();
    let rec = Recording::open(&damaged).unwrap();
    assert_eq!(
        rec.read_columns("/rig/samples", TimeRange::ALL).unwrap(),
        expected
    );
    // An index claiming more than the record holds, and one on another channel: the same.
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[offsets[0] + 11..offsets[0] + 15].copy_from_slice(&u32::MAX.to_le_bytes());
    bytes[offsets[2] + 9] ^= 0x40;
    std::fs::write(&damaged, &bytes).unwrap();
    let rec = Recording::open(&damaged).unwrap();
    assert_eq!(
        rec.read_columns("/rig/samples", TimeRange::ALL).unwrap(),
        expected
    );
}

#[test]
fn counts_that_add_up_but_place_wrongly_read_as_without_them() {
    // One chunk's index says one frame less and the summary's count agrees with the sum: the
    // placed read finds the chunk fuller than its room, and the read without the counts then
    // meets the summary's wrong count, as the frame stream does.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    write_sample(&path, 20_000, 16 * 1024);
    let mut bytes = std::fs::read(&path).unwrap();
    let at = message_index_offsets(&bytes, "/rig/samples")[1];
    let len = u32::from_le_bytes(bytes[at + 11..at + 15].try_into().unwrap());
    bytes[at + 11..at + 15].copy_from_slice(&(len - 16).to_le_bytes());
    // The statistics record's count for the channel, one less; the summary CRC cleared (0: none).
    let end = bytes.len() - 8;
    let footer = end - 29;
    let summary_start = u64::from_le_bytes(bytes[footer + 9..footer + 17].try_into().unwrap()) as usize;
    let id = {
        let s = mcap::Summary::read(&bytes).unwrap().unwrap();
        s.channels
            .values()
            .find(|c| c.topic == "/rig/samples")
            .unwrap()
            .id
    };
    let mut pos = summary_start;
    let mut patched = false;
    while pos < footer {
        let op = bytes[pos];
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        let body = pos + 9;
        if op == 0x0B {
            let map_len = u32::from_le_bytes(bytes[body + 42..body + 46].try_into().unwrap()) as usize;
            let mut e = body + 46;
            while e < body + 46 + map_len {
                if u16::from_le_bytes(bytes[e..e + 2].try_into().unwrap()) == id {
                    let n = u64::from_le_bytes(bytes[e + 2..e + 10].try_into().unwrap());
                    bytes[e + 2..e + 10].copy_from_slice(&(n - 1).to_le_bytes());
                    patched = true;
                }
                e += 10;
            }
        }
        pos = body + len;
    }
    assert!(patched, "the statistics record holds the channel's count");
    bytes[end - 4..end].copy_from_slice(&0u32.to_le_bytes());
    let damaged = dir.path().join("damaged-counts.mcap");
    std::fs::write(&damaged, &bytes).unwrap();
    let rec = Recording::open(&damaged).unwrap();
    assert_eq!(rec.channel("/rig/samples").unwrap().frames, 19_999);
    let err = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap_err();
    assert!(
        matches!(
            err,
            DatasetError::CountMismatch {
                summary: 19_999,
                found: 20_000,
                ..
            }
        ),
        "{err}"
    );
    let streamed = rec
        .frames("/rig/samples", TimeRange::ALL)
        .unwrap()
        .last()
        .unwrap();
    assert!(matches!(streamed, Err(DatasetError::CountMismatch { .. })));
}

#[test]
fn an_index_whose_length_is_not_its_records_is_a_damaged_file_not_a_panic() {
    // mcap's parser slices the file by a metadata or attachment index's offset and length;
    // a length that is not the record's (past the end of the file, or a byte off) must be a
    // one-line error of the open and a listed error of the catalog.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    write_sample(&path, 2_000, 16 * 1024);
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let index = summary.metadata_indexes.first().expect("a metadata index");
    // The index record: opcode 0x0D, u64 record length, u64 offset, u64 length, name.
    let at = (0..bytes.len() - 25)
        .find(|&i| bytes[i] == 0x0D && bytes[i + 9..i + 17] == index.offset.to_le_bytes())
        .expect("the metadata index record");
    for length in [u64::MAX - 8, index.length + 1, index.length - 1] {
        let mut b = bytes.clone();
        b[at + 17..at + 25].copy_from_slice(&length.to_le_bytes());
        let bad = dir.path().join("catalog").join("bad-index.mcap");
        std::fs::create_dir_all(bad.parent().unwrap()).unwrap();
        std::fs::write(&bad, &b).unwrap();
        let err = Recording::open(&bad).unwrap_err();
        assert!(matches!(err, DatasetError::Damaged { .. }), "{length}: {err}");
        assert!(!err.to_string().contains('\n'), "{err}");
        let rows = datasets::catalog::scan(bad.parent().unwrap()).unwrap();
        assert_eq!(rows.len(), 1);
        assert!(rows[0].state.starts_with("error: "), "{}", rows[0].state);
    }
}
