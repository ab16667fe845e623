//! Any bytes as a recording: opening, reading every channel (as columns and as a stream) and
//! `recover` must end in a value or an error, never a panic, an abort or a hang. Seed it with
//! real recordings (`datasets/examples/*.mcap`, the crash-safety tests' cut files).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let dir = std::env::temp_dir().join(format!("gyrorig-fuzz-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let input = dir.join("input.mcap");
    if std::fs::write(&input, data).is_err() {
        return;
    }
    if let Ok(rec) = datasets::Recording::open(&input) {
        let topics: Vec<String> = rec.channels().iter().map(|c| c.topic.clone()).collect();
        for t in &topics {
            let cols = rec.read_columns(t, datasets::TimeRange::ALL);
            let Ok(frames) = rec.frames(t, datasets::TimeRange::ALL) else {
                continue;
            };
            let results: Vec<_> = frames.collect();
            // The column reader and the stream agree: all of it, or an error in both.
            match cols {
                Ok(cols) => {
                    assert_eq!(results.len(), cols.len());
                    assert!(results.iter().all(Result::is_ok));
                }
                Err(_) => assert!(results.last().is_some_and(Result::is_err)),
            }
        }
        let _ = datasets::RecordingInfo::of(&rec);
    }
    let out = dir.join("recovered.mcap");
    if datasets::recover(&input, &out, true).is_ok() {
        // What recover writes is always a readable, complete file.
        let rec = datasets::Recording::open(&out).expect("recover wrote an unreadable file");
        assert_eq!(rec.completeness(), &datasets::Completeness::Complete);
    }
});
