//! TDMS import benchmark: samples/s read through `Source` from a 1 h, 16-channel, 1 kHz f64
//! TDMS file in the layouts LabVIEW writes (one segment a second: 1000 values a channel, the
//! metadata in the first segment only; and one large segment), side by side with python
//! nptdms reading the same file into numpy arrays (tools/bench/nptdms_read.py).
//!
//! Run: `cargo bench -p datasets --no-default-features --bench tdms` (add `-- --seconds N`
//! for another length, `-- --no-python` to skip nptdms). Results: docs/BENCHMARKS.md.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a bench binary: fail loudly

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use datasets::import::{Source, open_tdms};

const CHANNELS: usize = 16;
const RATE: usize = 1000;

fn string(out: &mut Vec<u8>, s: &str) {
    out.extend((s.len() as u32).to_le_bytes());
    out.extend(s.as_bytes());
}

/// Lead-in: tag, ToC, version 4713, next-segment offset, raw data offset.
fn lead_in(out: &mut impl Write, toc: u32, meta: &[u8], data_len: u64) {
    let mut b = Vec::with_capacity(28);
    b.extend(b"TDSm");
    b.extend(toc.to_le_bytes());
    b.extend(4713u32.to_le_bytes());
    b.extend((meta.len() as u64 + data_len).to_le_bytes());
    b.extend((meta.len() as u64).to_le_bytes());
    out.write_all(&b).unwrap();
    out.write_all(meta).unwrap();
}

/// Metadata of the file, a group and 16 f64 channels of `values` values a segment.
fn metadata(values: u64) -> Vec<u8> {
    let mut m = Vec::new();
    m.extend((2 + CHANNELS as u32).to_le_bytes());
    string(&mut m, "/");
    m.extend(u32::MAX.to_le_bytes());
    m.extend(0u32.to_le_bytes());
    string(&mut m, "/'rig'");
    m.extend(u32::MAX.to_le_bytes());
    m.extend(0u32.to_le_bytes());
    for c in 0..CHANNELS {
        string(&mut m, &format!("/'rig'/'ch{c:02}'"));
        m.extend(20u32.to_le_bytes());
        m.extend(10u32.to_le_bytes()); // f64
        m.extend(1u32.to_le_bytes());
        m.extend(values.to_le_bytes());
        m.extend(1u32.to_le_bytes());
        string(&mut m, "wf_increment");
        m.extend(10u32.to_le_bytes());
        m.extend((1.0 / RATE as f64).to_le_bytes());
    }
    m
}

/// Sensor-like value of channel `c` at sample `i`: a sine plus 16-bit quantization.
fn value(c: usize, i: usize) -> f64 {
    let t = i as f64 / RATE as f64;
    let x = 0.01 * (2.0 * std::f64::consts::PI * (1.0 + c as f64) * t).sin();
    (x * 32768.0).round() / 32768.0 + c as f64
}

/// Writes `seconds` s of data: a segment a second (`one_segment` false) or one segment.
fn write_file(path: &Path, seconds: usize, one_segment: bool) {
    let mut out = std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(path).unwrap());
    let per_segment = if one_segment { seconds * RATE } else { RATE };
    let segments = seconds * RATE / per_segment;
    let data_len = (per_segment * CHANNELS * 8) as u64;
    let meta = metadata(per_segment as u64);
    let mut buf = Vec::with_capacity(per_segment * 8);
    for s in 0..segments {
        // kTocMetaData | kTocNewObjList | kTocRawData first; then raw data only, as LabVIEW
        // writes a segment whose channels have not changed.
        if s == 0 {
            lead_in(&mut out, 0b1110, &meta, data_len);
        } else {
            lead_in(&mut out, 0b1000, &[], data_len);
        }
        for c in 0..CHANNELS {
            buf.clear();
            for i in s * per_segment..(s + 1) * per_segment {
                buf.extend(value(c, i).to_le_bytes());
            }
            out.write_all(&buf).unwrap();
        }
    }
    out.flush().unwrap();
}

/// Reads every channel through `Source` in batches of `batch` rows; `columns` keeps them (16
/// vectors, as nptdms's arrays), otherwise each batch is summed and dropped (the importer's
/// streaming). Returns (s, samples, sum).
fn read(path: &Path, columns: bool, batch: usize) -> (f64, usize, f64) {
    let start = Instant::now();
    let mut src = open_tdms(path).unwrap();
    let selected: Vec<usize> = (0..src.info().channels.len()).collect();
    let k = selected.len();
    let len = src.info().channels[0].len.unwrap() as usize;
    let mut cols: Vec<Vec<f64>> = if columns {
        (0..k).map(|_| Vec::with_capacity(len)).collect()
    } else {
        Vec::new()
    };
    let (mut times, mut values) = (Vec::new(), Vec::with_capacity(batch * k));
    let mut sum = 0.0;
    let mut samples = 0;
    loop {
        values.clear();
        let rows = src.read_rows(&selected, batch, &mut times, &mut values).unwrap();
        if rows == 0 {
            break;
        }
        samples += rows * k;
        if columns {
            for (j, col) in cols.iter_mut().enumerate() {
                col.extend(values[j..].iter().step_by(k));
            }
        } else {
            sum += values.iter().sum::<f64>();
        }
    }
    let secs = start.elapsed().as_secs_f64();
    if columns {
        sum = cols.iter().map(|c| c.iter().sum::<f64>()).sum();
    }
    (secs, samples, sum)
}

fn peak_rss_mb() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seconds: usize = args
        .iter()
        .position(|a| a == "--seconds")
        .and_then(|i| args.get(i + 1))
        .map_or(3600, |s| s.parse().unwrap());
    let python = !args.iter().any(|a| a == "--no-python");
    let dir = tempfile::tempdir().unwrap();
    println!("# TDMS import benchmark: {seconds} s of {CHANNELS} f64 channels at {RATE} Hz");
    let layouts = [("a segment a second", false), ("one segment", true)];
    let paths: Vec<_> = (0..layouts.len())
        .map(|i| dir.path().join(format!("bench{i}.tdms")))
        .collect();
    for ((_, one), path) in layouts.iter().zip(&paths) {
        write_file(path, seconds, *one);
    }
    // Streaming first, so that the peak RSS is the streaming's (the columns hold the file).
    for ((name, _), path) in layouts.iter().zip(&paths) {
        let size = std::fs::metadata(path).unwrap().len();
        for batch in [4096, 65_536] {
            let best = (0..3)
                .map(|_| read(path, false, batch))
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .unwrap();
            println!(
                "{name} ({:.0} MB), streamed in {batch}-row batches: {:.3} s, {:.1} M samples/s (best of 3)",
                size as f64 / 1e6,
                best.0,
                best.1 as f64 / best.0 / 1e6,
            );
        }
    }
    println!("peak RSS of the streaming reads: {:.0} MB", peak_rss_mb());
    // The whole import, as `datasets import` runs it: read, write the MCAP recording (zstd
    // chunks), health; the output removed between runs.
    for ((name, _), path) in layouts.iter().zip(&paths) {
        let out = dir.path().join("import.mcap");
        let best = (0..2)
            .map(|_| {
                let settings = datasets::import::ImportSettings {
                    source: path.clone(),
                    out: out.clone(),
                    overwrite: true,
                    ..Default::default()
                };
                let t = Instant::now();
                let s = datasets::import::import(&settings).unwrap();
                let secs = t.elapsed().as_secs_f64();
                assert_eq!(s.frames as usize, seconds * RATE);
                secs
            })
            .fold(f64::INFINITY, f64::min);
        let mb = std::fs::metadata(&out).unwrap().len() as f64 / 1e6;
        println!(
            "{name}, whole import into {mb:.0} MB of MCAP: {best:.3} s, {:.1} M samples/s (best of 2)",
            (seconds * RATE * CHANNELS) as f64 / best / 1e6
        );
    }
    println!("peak RSS with the imports: {:.0} MB", peak_rss_mb());
    for ((name, _), path) in layouts.iter().zip(&paths) {
        let (secs, samples, sum) = read(path, true, 4096);
        println!(
            "{name}, into 16 columns: {secs:.3} s, {:.1} M samples/s",
            samples as f64 / secs / 1e6
        );
        if python {
            let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/bench/nptdms_read.py");
            let out = std::process::Command::new("python3")
                .arg(script)
                .arg(path)
                .output()
                .unwrap();
            assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
            let text = String::from_utf8_lossy(&out.stdout);
            let f: Vec<f64> = text.split_whitespace().map(|s| s.parse().unwrap()).collect();
            let (py_s, py_n, py_sum) = (f[0], f[1] as usize, f[2]);
            assert_eq!(py_n, samples, "nptdms read another number of values");
            assert!(
                (py_sum - sum).abs() <= 1e-9 * sum.abs(),
                "checksums {py_sum} vs {sum}"
            );
            println!(
                "{name}, nptdms TdmsFile.read + channel[:]: {py_s:.3} s, {:.1} M samples/s (same values: checksums agree)",
                py_n as f64 / py_s / 1e6,
            );
        }
    }
}
