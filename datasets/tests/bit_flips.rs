//! A seeded bit-flip campaign over a real recording (`datasets/examples/emulated-60s.mcap`, the
//! 60 s emulated run): every flip must end in a correct read or in an error, never an abort
//! or a panic. Before the chunk reader bounded its allocations, about 2.5 % of random flips
//! aborted every reader ("memory allocation of 72057594037927945 bytes failed") and `recover`
//! panicked on "capacity overflow".
//!
//! A "correct read" is checked strictly: a flip that every reader misses must leave every frame
//! of every channel bit-identical (frames are in CRC-checked chunks; only unchecked metadata can
//! change silently).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

use datasets::{Columns, Recording, TimeRange};
use rand::{Rng, SeedableRng};

fn example() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/emulated-60s.mcap")
}

/// Every channel's columns, or the first error.
fn read_everything(path: &Path, stream_too: bool) -> Result<Vec<Columns>, datasets::DatasetError> {
    let rec = Recording::open(path)?;
    let topics: Vec<String> = rec.channels().iter().map(|c| c.topic.clone()).collect();
    let mut all = Vec::new();
    for t in topics {
        let cols = rec.read_columns(&t, TimeRange::ALL)?;
        if !stream_too {
            all.push(cols);
            continue;
        }
        // The streaming reader must agree with the column reader on what it can read.
        let mut streamed = 0;
        for f in rec.frames(&t, TimeRange::ALL)? {
            f?;
            streamed += 1;
        }
        assert_eq!(streamed, cols.len(), "{t}: frames and columns disagree");
        all.push(cols);
    }
    Ok(all)
}

/// Flips bit `bit` of byte `at` of `file` in place.
fn flip(file: &mut std::fs::File, at: u64, bit: u8) {
    let mut b = [0u8];
    file.seek(SeekFrom::Start(at)).unwrap();
    file.read_exact(&mut b).unwrap();
    b[0] ^= 1 << bit;
    file.seek(SeekFrom::Start(at)).unwrap();
    file.write_all(&b).unwrap();
    file.flush().unwrap();
}

#[test]
fn every_bit_flip_reads_correctly_or_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flipped.mcap");
    std::fs::copy(example(), &path).unwrap();
    let original = read_everything(&path, true).unwrap();
    let len = std::fs::metadata(&path).unwrap().len();
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(&path)
        .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(16);

    // Uniform over the file, plus every byte of the first chunk's header fields (the
    // uncompressed size among them) and of the file's last 512 bytes (footer, summary offsets,
    // statistics).
    let mut places: Vec<(u64, u8)> = (0..1200)
        .map(|_| (rng.random_range(0..len), rng.random_range(0..8)))
        .collect();
    let first_chunk = 8
        + 9
        + {
            // The header record comes first: skip it to reach the first chunk's fields.
            let bytes = std::fs::read(&path).unwrap();
            u64::from_le_bytes(bytes[9..17].try_into().unwrap())
        }
        + 9;
    for at in first_chunk..first_chunk + 28 {
        places.push((at, rng.random_range(0..8)));
    }
    for at in len - 512..len {
        places.push((at, rng.random_range(0..8)));
    }

    let (mut same, mut errors, mut recovered) = (0, 0, 0);
    for (i, &(at, bit)) in places.iter().enumerate() {
        flip(&mut file, at, bit);
        match read_everything(&path, i % 10 == 0) {
            Ok(cols) => {
                assert!(
                    cols == original,
                    "flip of bit {bit} at byte {at}: read without an error, but the frames differ"
                );
                same += 1;
            }
            Err(e) => {
                let line = datasets::error_line(&e);
                assert!(!line.contains('\n'), "flip at {at}: a multi-line error: {line}");
                errors += 1;
            }
        }
        // recover must never panic either, and its output must be a readable file.
        if i % 25 == 0 {
            let out = dir.path().join("recovered.mcap");
            if datasets::recover(&path, &out, true).is_ok() {
                Recording::open(&out).unwrap();
                recovered += 1;
            }
        }
        flip(&mut file, at, bit);
    }
    assert_eq!(
        read_everything(&path, true).unwrap(),
        original,
        "the file was restored after the campaign"
    );
    eprintln!(
        "{} flips: {same} read unchanged, {errors} errors; recover wrote {recovered}",
        places.len()
    );
    assert!(errors > 0 && same > 0, "the campaign must reach both outcomes");
}
