//! A file cut off at any offset (inside a chunk, inside the summary, inside a record header)
//! reads up to its last complete chunk; `recover` makes a complete, indexed file of it, which an
//! independent reader reads in full. Damaged chunks are skipped and counted, not fatal.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use std::path::Path;

use common::*;
use datasets::{Completeness, DatasetError, Health, Recording, RunInfo};

/// (end offset of each chunk, frames in it), from the intact file's own index.
fn chunk_table(bytes: &[u8]) -> Vec<(u64, usize)> {
    chunk_starts(bytes)
        .into_iter()
        .map(|(_, end, n)| (end, n))
        .collect()
}

/// (start, end, frames) of each chunk.
fn chunk_starts(bytes: &[u8]) -> Vec<(u64, u64, usize)> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let mut chunks: Vec<_> = summary.chunk_indexes.iter().collect();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    chunks
        .iter()
        .map(|c| {
            let n = summary.stream_chunk(bytes, c).unwrap().count();
            (c.chunk_start_offset, c.chunk_start_offset + c.chunk_length, n)
        })
        .collect()
}

/// Frames expected readable from a copy cut at `cut`: the whole chunks that end before it.
fn expected_prefix(chunks: &[(u64, usize)], cut: u64) -> usize {
    chunks
        .iter()
        .take_while(|(end, _)| *end <= cut)
        .map(|(_, n)| n)
        .sum()
}

fn frames_in(path: &Path) -> usize {
    let rec = Recording::open(path).unwrap();
    rec.channels()
        .iter()
        .map(|c| {
            rec.frames(&c.topic, datasets::TimeRange::ALL)
                .unwrap()
                .collect::<Result<Vec<_>, _>>()
                .unwrap()
                .len()
        })
        .sum()
}

fn python_reads_in_full(path: &Path) -> usize {
    let v = python_dump(path, "python mcap reader failed");
    assert_doctor_passes(path);
    v["messages"].as_array().unwrap().len()
}

#[test]
fn truncated_files_read_to_their_last_complete_chunk_and_recover() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let expected = write_sample(&path, 12_000, 32 * 1024);
    let bytes = std::fs::read(&path).unwrap();
    let chunks = chunk_table(&bytes);
    assert!(chunks.len() > 20, "want many chunks, got {}", chunks.len());
    let total = expected.frames.len();
    let len = bytes.len() as u64;

    // Offsets: header region, every chunk boundary +-1, midpoints of chunks, the summary.
    let mut cuts: Vec<u64> = vec![8, 9, 20, 100, len - 1, len - 8, len - 30];
    let mut prev = 0;
    for (end, _) in &chunks {
        cuts.extend([*end - 1, *end, *end + 1, (prev + end) / 2]);
        prev = *end;
    }
    cuts.extend((1..40).map(|k| len * k / 40));
    cuts.sort_unstable();
    cuts.dedup();

    let mut recovered_checked = 0;
    for (i, &cut) in cuts.iter().enumerate() {
        let cut_path = dir.path().join(format!("cut-{cut}.mcap"));
        std::fs::write(&cut_path, &bytes[..cut as usize]).unwrap();
        let rec = Recording::open(&cut_path).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
        assert!(
            !matches!(rec.completeness(), Completeness::Damaged { .. }),
            "cut at {cut}: {:?}",
            rec.completeness()
        );
        let want = if cut == len {
            total
        } else {
            expected_prefix(&chunks, cut)
        };
        let got = frames_in(&cut_path);
        // Past the last chunk the summary is cut; every frame is still there.
        let want = if cut >= chunks.last().unwrap().0 {
            total
        } else {
            want
        };
        assert_eq!(got, want, "cut at {cut} of {len}");
        // Every reader can say in one line that the file is not whole.
        match rec.completeness() {
            Completeness::Truncated { .. } => {
                let note = rec.integrity_note().unwrap();
                assert!(note.contains("TRUNCATED after") && !note.contains('\n'), "{note}");
            }
            _ => assert_eq!(rec.integrity_note(), None, "cut at {cut}"),
        }
        // The first records (run, rig metadata, attachments) come before any chunk.
        if cut > chunks[0].0 {
            assert_eq!(
                rec.require_metadata::<RunInfo>().unwrap(),
                expected.run,
                "cut at {cut}"
            );
        }

        if i % 4 == 0 || cut == chunks[chunks.len() / 2].0 + 1 {
            let out = dir.path().join(format!("rec-{cut}.mcap"));
            let report = datasets::recover(&cut_path, &out, false).unwrap();
            assert_eq!(report.frames_saved as usize, want, "recover cut at {cut}");
            let fixed = Recording::open(&out).unwrap();
            assert_eq!(fixed.completeness(), &Completeness::Complete);
            assert_eq!(frames_in(&out), want);
            if want > 0 && want < total {
                let h = fixed.require_metadata::<Health>().unwrap();
                assert!(h.recovered, "health rebuilt from the saved frames");
                let note = fixed.integrity_note().unwrap();
                assert!(note.contains("RECOVERED by `datasets recover`"), "{note}");
                assert_eq!(report.frames_lost, 0, "no counter gaps inside the saved prefix");
                assert!(
                    !report.input_had_summary && report.lost_anything(),
                    "cut at {cut}: {report:?}"
                );
            }
            if recovered_checked < 3 && want > 0 {
                assert_eq!(
                    python_reads_in_full(&out),
                    want,
                    "python reads recovered cut at {cut}"
                );
                recovered_checked += 1;
            }
        }
    }
    assert_eq!(recovered_checked, 3);
}

/// The 8000-frame sample in `dir` (as `run.mcap`), and its bytes to damage.
fn sample_bytes(dir: &Path) -> (Expected, Vec<u8>) {
    let path = dir.join("run.mcap");
    let expected = write_sample(&path, 8_000, 32 * 1024);
    (expected, std::fs::read(&path).unwrap())
}

#[test]
fn a_damaged_chunk_is_skipped_and_counted_and_reading_it_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let (expected, mut bytes) = sample_bytes(dir.path());
    let chunks = chunk_table(&bytes);
    let victim = chunks.len() / 2;
    let (end, lost) = chunks[victim];
    let (start, _) = chunks[victim - 1];
    // Scramble bytes in the compressed data of the victim chunk.
    let mid = ((start + end) / 2) as usize;
    for b in &mut bytes[mid..mid + 16] {
        *b ^= 0x5a;
    }
    let broken = dir.path().join("broken.mcap");
    std::fs::write(&broken, &bytes).unwrap();

    let rec = Recording::open(&broken).unwrap();
    let topic = &rec.channels()[0].topic;
    let err = rec
        .frames(topic, datasets::TimeRange::ALL)
        .unwrap()
        .find_map(Result::err)
        .unwrap();
    assert!(
        matches!(err, DatasetError::Damaged { .. }) && err.to_string().contains("broken.mcap"),
        "{err}"
    );

    let out = dir.path().join("fixed.mcap");
    let report = datasets::recover(&broken, &out, false).unwrap();
    assert_eq!(report.chunks_damaged, 1);
    assert_eq!(report.frames_saved as usize, expected.frames.len() - lost);
    assert_eq!(report.frames_lost as usize, lost, "from the surviving statistics");
    assert_eq!(frames_in(&out), expected.frames.len() - lost);
    assert_eq!(python_reads_in_full(&out), expected.frames.len() - lost);
}

#[test]
fn a_damaged_record_length_is_passed_by_resynchronizing_on_the_next_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let (expected, mut bytes) = sample_bytes(dir.path());
    let chunks = chunk_starts(&bytes);
    let (start, _, lost) = chunks[chunks.len() / 3];
    // Corrupt the victim chunk's record length: the framing of the file is broken there.
    bytes[start as usize + 1..start as usize + 9].copy_from_slice(&u64::MAX.to_le_bytes());
    let broken = dir.path().join("broken.mcap");
    std::fs::write(&broken, &bytes).unwrap();

    let out = dir.path().join("fixed.mcap");
    let report = datasets::recover(&broken, &out, false).unwrap();
    assert_eq!(report.records_damaged, 1);
    assert_eq!(report.frames_saved as usize, expected.frames.len() - lost);
    assert_eq!(frames_in(&out), expected.frames.len() - lost);
}

#[test]
fn recover_refuses_to_overwrite_and_rejects_non_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    write_sample(&path, 100, 1 << 20);
    let out = dir.path().join("out.mcap");
    std::fs::write(&out, b"keep me").unwrap();
    assert!(matches!(
        datasets::recover(&path, &out, false),
        Err(DatasetError::OutputExists { .. })
    ));
    assert_eq!(std::fs::read(&out).unwrap(), b"keep me");
    let junk = dir.path().join("junk.bin");
    std::fs::write(&junk, vec![7u8; 1000]).unwrap();
    assert!(matches!(
        datasets::recover(&junk, &dir.path().join("o2.mcap"), false),
        Err(DatasetError::NotMcap { .. })
    ));
}
