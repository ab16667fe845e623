//! Inputs the `recording` fuzz target found, kept as regression tests: each must open, read
//! and recover to a value or an error, never an abort or a panic.
//! - `metadata-name-length.mcap`: a metadata record whose name length asked mcap's parser for
//!   3.7 GB (out of memory before `chunk::check_record`);
//! - `summary-frame-count.mcap`: a summary whose frame count overflowed the columns'
//!   capacity (a panic before the count became a bounded hint).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

use datasets::{Recording, TimeRange};

#[test]
fn what_the_fuzzer_found_reads_or_fails_cleanly() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-found");
    let out = tempfile::tempdir().unwrap();
    for name in ["metadata-name-length.mcap", "summary-frame-count.mcap"] {
        let path = dir.join(name);
        if let Ok(rec) = Recording::open(&path) {
            for c in rec.channels() {
                let _ = rec.read_columns(&c.topic, TimeRange::ALL);
                if let Ok(frames) = rec.frames(&c.topic, TimeRange::ALL) {
                    for f in frames {
                        if f.is_err() {
                            break;
                        }
                    }
                }
            }
        }
        let _ = datasets::recover(&path, &out.path().join(name), true);
    }
}
