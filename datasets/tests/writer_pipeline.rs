//! The writer's own MCAP records and its compressor thread: every codec, on the writing thread
//! and overlapped, read back bit for bit by our reader and by the python `mcap` reader (and
//! checked by `pymcap-cli doctor`); a copy taken right after `flush()` holds every frame so
//! far; a file cut anywhere reads up to its last complete chunk; a write error of the
//! compressor thread is a typed error at the next call, then the writer stays refused.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use std::path::Path;

use common::*;
use datasets::{
    ChannelLayout, Completeness, Compression, DatasetError, Field, Frame, Recording, RunInfo, TimeRange,
    WriterOptions,
};
use rand::{Rng, SeedableRng};

type Row = (String, u64, u64, u64, u64, Vec<u64>);

fn layouts(channels: usize) -> Vec<ChannelLayout> {
    (0..channels)
        .map(|c| {
            ChannelLayout::new(
                &format!("/rig/c{c}"),
                "gyrorig/msg/Bench",
                (0..1 + c % 5)
                    .map(|i| Field::new(&format!("v{i}_pa"), "Pa", "value"))
                    .collect(),
            )
            .unwrap()
        })
        .collect()
}

/// Writes `n` frames round-robin over `channels` channels, a metadata record before and after
/// them and an attachment in between; returns the frames as written.
fn write_run(path: &Path, options: WriterOptions, n: u64, channels: usize) -> Vec<Row> {
    let mut w = options.create(path).unwrap();
    let run = RunInfo {
        run_id: "run-1".into(),
        operator: "Ida".into(),
        ..RunInfo::default()
    };
    w.write_metadata(&run).unwrap();
    let layouts = layouts(channels);
    let ids: Vec<_> = layouts.iter().map(|l| w.add_channel(l).unwrap()).collect();
    let mut rows = Vec::new();
    for i in 0..n {
        let c = (i % channels as u64) as usize;
        let values: Vec<f64> = (0..layouts[c].fields.len()).map(|j| value(i, j)).collect();
        let t = T0 + i * 1_000_000;
        let dev = i as f64 * 1e-3;
        w.write_frame(
            ids[c],
            &Frame {
                seq: i,
                device_time_s: dev,
                log_time_ns: t + 7,
                publish_time_ns: t,
                values: &values,
            },
        )
        .unwrap();
        rows.push((
            layouts[c].topic.clone(),
            t + 7,
            t,
            i,
            dev.to_bits(),
            values.iter().map(|v| v.to_bits()).collect(),
        ));
        if i == n / 2 {
            w.attach("mid.bin", "application/octet-stream", &[1, 2, 3, 255], t)
                .unwrap();
        }
    }
    w.write_metadata(&datasets::Health::default()).unwrap();
    assert_eq!(w.finish().unwrap().frames, n);
    sorted(rows)
}

fn python_rows(path: &Path) -> (Vec<Row>, serde_json::Value) {
    let v = python_dump(path, "python mcap reader");
    // A message is [topic, log, publish, seq, device time bits, [value bits]]: a Row.
    let rows: Vec<Row> = serde_json::from_value(v["messages"].clone()).unwrap();
    (sorted(rows), v)
}

fn options(compression: Compression, threads: u32, chunk_size: u64) -> WriterOptions {
    WriterOptions::new()
        .compression(compression)
        .compression_threads(threads)
        .chunk_size(chunk_size)
}

#[test]
fn every_codec_on_either_thread_reads_back_bit_for_bit_by_ours_and_python() {
    let dir = tempfile::tempdir().unwrap();
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        // Compressor threads change when chunks are written, never what: the same bytes.
        let inline = dir.path().join(format!("{compression:?}-0.mcap"));
        let written = write_run(&inline, options(compression, 0, 8 * 1024), 3_000, 7);
        let bytes = std::fs::read(&inline).unwrap();
        let mut path = inline.clone();
        for threads in [1, 2, 3] {
            path = dir.path().join(format!("{compression:?}-{threads}.mcap"));
            assert_eq!(
                write_run(&path, options(compression, threads, 8 * 1024), 3_000, 7),
                written
            );
            let same = std::fs::read(&path).unwrap() == bytes;
            assert!(same, "{compression:?}: threads 0 and {threads} differ");
        }

        let rec = Recording::open(&path).unwrap();
        assert_eq!(rec.completeness(), &Completeness::Complete);
        assert_eq!(read_all(&rec), written, "{compression:?}");
        let cols = rec.read_columns("/rig/c3", TimeRange::ALL).unwrap();
        let want: Vec<u64> = written
            .iter()
            .filter(|r| r.0 == "/rig/c3")
            .map(|r| r.5[3])
            .collect();
        let got: Vec<u64> = cols.field("v3_pa").unwrap().iter().map(|v| v.to_bits()).collect();
        assert_eq!(got, want);
        assert_eq!(rec.metadata::<RunInfo>().unwrap().unwrap().operator, "Ida");
        assert_eq!(rec.attachments()[0].data, [1, 2, 3, 255]);

        let (rows, v) = python_rows(&path);
        assert_eq!(rows, written, "python: {compression:?}");
        assert_eq!(v["metadata"]["run"]["operator"], "Ida");
        assert_eq!(v["channels"]["/rig/c4"]["metadata"]["unit.v4_pa"], "Pa");
        assert!(v["attachments"]["mid.bin"].is_object());
        assert_doctor_passes(&path);

        // The summary, by the mcap crate: one chunk index per chunk, counts per channel.
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let stats = summary.stats.as_ref().unwrap();
        assert_eq!(stats.message_count, 3_000);
        assert_eq!(stats.channel_message_counts.values().sum::<u64>(), 3_000);
        assert_eq!(stats.chunk_count as usize, summary.chunk_indexes.len());
        assert!(
            summary.chunk_indexes.len() > 10,
            "{}",
            summary.chunk_indexes.len()
        );
        assert_eq!((stats.metadata_count, stats.attachment_count), (2, 1));
    }
}

#[test]
fn many_channels_and_an_empty_recording_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("many.mcap");
    let written = write_run(&path, options(Compression::Zstd, 1, 4 * 1024), 2_000, 300);
    let rec = Recording::open(&path).unwrap();
    assert_eq!(rec.channels().len(), 300);
    assert_eq!(read_all(&rec), written);
    assert_eq!(python_rows(&path).0, written);
    assert_doctor_passes(&path);

    let path = dir.path().join("empty.mcap");
    let mut w = options(Compression::Zstd, 1, 1 << 20).create(&path).unwrap();
    w.add_channel(&rig_layout()).unwrap();
    w.finish().unwrap();
    let rec = Recording::open(&path).unwrap();
    assert_eq!(rec.completeness(), &Completeness::Complete);
    assert_eq!(rec.read_columns("/rig/samples", TimeRange::ALL).unwrap().len(), 0);
    assert!(python_rows(&path).0.is_empty());
    assert_doctor_passes(&path);
}

#[test]
fn a_copy_taken_after_flush_holds_every_frame_written_so_far() {
    let dir = tempfile::tempdir().unwrap();
    for threads in [0, 1, 2] {
        let path = dir.path().join(format!("live-{threads}.mcap"));
        let mut w = options(Compression::Zstd, threads, 2 * 1024)
            .flush_interval(None)
            .create(&path)
            .unwrap();
        let ch = w.add_channel(&rig_layout()).unwrap();
        let values = [0.25; 10];
        let mut n = 0u64;
        for batch in [1u64, 7, 500, 1, 2_000, 33] {
            for _ in 0..batch {
                let t = T0 + n * 1_000;
                let frame = Frame {
                    seq: n,
                    device_time_s: 0.0,
                    log_time_ns: t,
                    publish_time_ns: t,
                    values: &values,
                };
                w.write_frame(ch, &frame).unwrap();
                n += 1;
            }
            w.flush().unwrap();
            let copy = dir.path().join("copy.mcap");
            std::fs::copy(&path, &copy).unwrap();
            let rec = Recording::open(&copy).unwrap();
            assert!(
                matches!(rec.completeness(), Completeness::Truncated { .. }),
                "no summary yet: {:?}",
                rec.completeness()
            );
            let cols = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
            assert_eq!(
                cols.len() as u64,
                n,
                "threads {threads}: after flush at {n} frames"
            );
            assert_eq!(cols.seq.last().copied(), Some(n - 1));
        }
        w.finish().unwrap();
    }
}

#[test]
fn a_file_cut_anywhere_reads_up_to_its_last_complete_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    for compression in [Compression::Lz4, Compression::None, Compression::Zstd] {
        let path = dir.path().join(format!("whole-{compression:?}.mcap"));
        let written = write_run(&path, options(compression, 1, 16 * 1024), 4_000, 3);
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        // (end of each chunk's record, frames in it), from the file's own index.
        let mut chunks: Vec<(u64, usize)> = summary
            .chunk_indexes
            .iter()
            .map(|c| {
                let n = summary.stream_chunk(&bytes, c).unwrap().count();
                (c.chunk_start_offset + c.chunk_length, n)
            })
            .collect();
        chunks.sort_unstable();
        assert_eq!(chunks.iter().map(|c| c.1).sum::<usize>(), written.len());
        let mut cuts: Vec<u64> = chunks
            .iter()
            .flat_map(|(end, _)| [*end - 1, *end, *end + 1])
            .collect();
        cuts.extend((0..40).map(|_| rng.random_range(9..bytes.len() as u64)));
        let cut_path = dir.path().join("cut.mcap");
        for cut in cuts {
            std::fs::write(&cut_path, &bytes[..cut as usize]).unwrap();
            let expected: usize = chunks
                .iter()
                .take_while(|(end, _)| *end <= cut)
                .map(|(_, n)| n)
                .sum();
            let rec = Recording::open(&cut_path).unwrap();
            let got: usize = rec
                .channels()
                .iter()
                .map(|c| rec.read_columns(&c.topic, TimeRange::ALL).unwrap().len())
                .sum();
            assert_eq!(got, expected, "{compression:?} cut at {cut} of {}", bytes.len());
        }
    }
}

#[test]
fn a_write_error_is_a_typed_error_at_the_next_call_and_the_writer_stays_refused() {
    if !Path::new("/dev/full").exists() {
        eprintln!("no /dev/full here: skipped");
        return;
    }
    for threads in [0, 1, 2] {
        let mut w = options(Compression::Zstd, threads, 1024)
            .flush_interval(None)
            .overwrite(true)
            .create("/dev/full")
            .unwrap();
        let ch = w.add_channel(&rig_layout()).unwrap();
        let values = [1.0; 10];
        let mut first = None;
        for i in 0..100_000u64 {
            let frame = Frame {
                seq: i,
                device_time_s: 0.0,
                log_time_ns: i,
                publish_time_ns: i,
                values: &values,
            };
            let result = w.write_frame(ch, &frame).and_then(|()| w.flush());
            if let Err(e) = result {
                first = Some(e);
                break;
            }
        }
        let first = first.expect("a full device fails a write");
        match &first {
            DatasetError::Io { source, .. } => {
                assert_eq!(source.kind(), std::io::ErrorKind::StorageFull, "{first}")
            }
            other => panic!("threads {threads}: not an I/O error: {other}"),
        }
        let again = w.flush().unwrap_err();
        assert!(matches!(again, DatasetError::WriterFailed { .. }), "{again}");
        assert!(again.to_string().contains("No space left"), "{again}");
        assert!(matches!(w.finish(), Err(DatasetError::WriterFailed { .. })));
        assert!(matches!(w.finish(), Err(DatasetError::WriterFailed { .. })));
    }
}
