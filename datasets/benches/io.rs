//! Recording I/O benchmark: frames/s written and read into columns, bytes per frame on disk,
//! the message encodings compared, and the python `mcap` reader on the same file.
//!
//! Run: `cargo bench -p datasets --no-default-features --bench io` (add `-- --frames N` for
//! another size, `-- --no-python` to skip the python baseline, `-- --write-only` to time only
//! the writer; the frames' values are made before the timed writes). Results: docs/BENCHMARKS.md.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a bench binary: fail loudly

use std::path::Path;
use std::time::Instant;

use datasets::{ChannelLayout, Field, Frame, Recording, TimeRange, WriterOptions};

const T0: u64 = 1_767_225_600_000_000_000;

fn layout() -> ChannelLayout {
    ChannelLayout::new(
        "/rig/samples",
        "gyrorig/msg/RigSamples",
        (0..10)
            .map(|i| Field::new(&format!("ch{i}_rad"), "rad", "bench channel"))
            .collect(),
    )
    .unwrap()
}

/// Sensor-like values: a few sines plus 16-bit ADC quantization noise, as a rig sends them.
fn values(i: u64, out: &mut [f64; 10], rng: &mut u64) {
    let t = i as f64 * 1e-3;
    for (j, v) in out.iter_mut().enumerate() {
        *rng ^= *rng << 13;
        *rng ^= *rng >> 7;
        *rng ^= *rng << 17;
        let noise = ((*rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 1e-3;
        let x = 0.01 * (2.0 * std::f64::consts::PI * (1.0 + j as f64) * t).sin() + noise;
        *v = (x * 32768.0).round() / 32768.0;
    }
}

/// Writer settings from the command line (`--compression zstd|lz4|none --level N --threads N`),
/// the writer's defaults otherwise.
fn options(args: &[String]) -> WriterOptions {
    let arg = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1));
    let mut o = WriterOptions::new().overwrite(true);
    if let Some(c) = arg("--compression") {
        o = o.compression(match c.as_str() {
            "lz4" => datasets::Compression::Lz4,
            "none" => datasets::Compression::None,
            _ => datasets::Compression::Zstd,
        });
    }
    if let Some(l) = arg("--level") {
        o = o.compression_level(l.parse().unwrap());
    }
    if let Some(t) = arg("--threads") {
        o = o.compression_threads(t.parse().unwrap());
    }
    o
}

/// Every frame's values, made before any write is timed (making them costs more than writing
/// them: ten sines a frame).
fn all_values(n: u64) -> Vec<[f64; 10]> {
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    (0..n)
        .map(|i| {
            let mut v = [0.0; 10];
            values(i, &mut v, &mut rng);
            v
        })
        .collect()
}

/// Writes the frames of `values` with `options`; the wall time from create to finish [s].
fn write_file(path: &Path, values: &[[f64; 10]], options: &WriterOptions) -> f64 {
    let start = Instant::now();
    let mut w = options.clone().create(path).unwrap();
    let ch = w.add_channel(&layout()).unwrap();
    for (i, v) in (0u64..).zip(values) {
        let t = T0 + i * 1_000_000;
        w.write_frame(
            ch,
            &Frame {
                seq: i,
                device_time_s: i as f64 * 1e-3,
                log_time_ns: t + 50_000,
                publish_time_ns: t,
                values: v,
            },
        )
        .unwrap();
    }
    w.finish().unwrap();
    start.elapsed().as_secs_f64()
}

fn read_columns(path: &Path) -> (f64, usize, f64) {
    let start = Instant::now();
    let rec = Recording::open(path).unwrap();
    let cols = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
    let secs = start.elapsed().as_secs_f64();
    let checksum: f64 = cols.fields.iter().map(|(_, _, v)| v.iter().sum::<f64>()).sum();
    (secs, cols.len(), checksum)
}

/// Encodes frame `i` with values `v` into a buffer.
type Encoder<'a> = &'a dyn Fn(u64, &[f64; 10], &mut Vec<u8>);

/// Writes `n` frames as raw MCAP messages of one encoding; returns (encode+write s, bytes).
fn write_encoded(path: &Path, n: u64, encoding: &str, encode: Encoder<'_>) -> (f64, u64) {
    let start = Instant::now();
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .compression_level(1)
        .compression_threads(0)
        .create(file)
        .unwrap();
    let schema = w.add_schema("Bench", "bench", b"").unwrap();
    let ch = w
        .add_channel(schema, "/rig/samples", encoding, &Default::default())
        .unwrap();
    let mut v = [0.0; 10];
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    let mut buf = Vec::new();
    for i in 0..n {
        values(i, &mut v, &mut rng);
        buf.clear();
        encode(i, &v, &mut buf);
        let t = T0 + i * 1_000_000;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: i as u32,
                log_time: t,
                publish_time: t,
            },
            &buf,
        )
        .unwrap();
    }
    w.finish().unwrap();
    drop(w);
    (
        start.elapsed().as_secs_f64(),
        std::fs::metadata(path).unwrap().len(),
    )
}

#[derive(serde::Serialize, serde::Deserialize)]
struct JsonFrame {
    seq: u64,
    device_time_s: f64,
    values: [f64; 10],
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: u64 = args
        .iter()
        .position(|a| a == "--frames")
        .and_then(|i| args.get(i + 1))
        .map_or(3_600_000, |s| s.parse().unwrap());
    let python = !args.iter().any(|a| a == "--no-python");
    // `--read FILE [--topic T]`: only read an existing recording into columns, best of 5
    // (for a profiler, or a user's own file).
    if let Some(file) = args
        .iter()
        .position(|a| a == "--read")
        .and_then(|i| args.get(i + 1))
    {
        let topic = args
            .iter()
            .position(|a| a == "--topic")
            .and_then(|i| args.get(i + 1))
            .map_or("/rig/samples", String::as_str);
        let mut best = f64::INFINITY;
        let mut frames = 0;
        for _ in 0..5 {
            let start = Instant::now();
            let rec = Recording::open(file).unwrap();
            frames = rec.read_columns(topic, TimeRange::ALL).unwrap().len();
            best = best.min(start.elapsed().as_secs_f64());
        }
        println!(
            "read {file} {topic}: {frames} frames in {best:.3} s, {:.2} M frames/s into columns (best of 5, {} threads)",
            frames as f64 / best / 1e6,
            rayon::current_num_threads()
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bench.mcap");

    println!("# datasets I/O benchmark: {n} frames of 10 channels (1 h at 1 kHz)");
    let frames = all_values(n);
    let write_s = (0..3)
        .map(|_| write_file(&path, &frames, &options(&args)))
        .fold(f64::INFINITY, f64::min);
    let size = std::fs::metadata(&path).unwrap().len();
    println!(
        "write     {:>8.3} s  {:>7.2} M frames/s  {:.2} bytes/frame on disk ({:.1} MB) (best of 3)",
        write_s,
        n as f64 / write_s / 1e6,
        size as f64 / n as f64,
        size as f64 / 1e6
    );
    if args.iter().any(|a| a == "--write-only") {
        return;
    }
    drop(frames);
    let mut best = f64::INFINITY;
    let mut checksum = 0.0;
    for _ in 0..3 {
        let (s, len, sum) = read_columns(&path);
        assert_eq!(len as u64, n);
        best = best.min(s);
        checksum = sum;
    }
    println!(
        "read      {:>8.3} s  {:>7.2} M frames/s into columns (best of 3)",
        best,
        n as f64 / best / 1e6
    );

    // Encodings, on a tenth of the frames, same values, zstd chunks, one thread.
    let m = (n / 10).max(1000);
    let cdr = layout();
    let cdr_enc = |i: u64, v: &[f64; 10], out: &mut Vec<u8>| cdr.encode(i, i as f64 * 1e-3, v, out).unwrap();
    let json_enc = |i: u64, v: &[f64; 10], out: &mut Vec<u8>| {
        serde_json::to_writer(
            out,
            &JsonFrame {
                seq: i,
                device_time_s: i as f64 * 1e-3,
                values: *v,
            },
        )
        .unwrap();
    };
    // proto3: field 1 uint64 seq (varint), 2 double device_time_s, 3.. double values (fixed64).
    let proto_enc = |i: u64, v: &[f64; 10], out: &mut Vec<u8>| {
        out.push(0x08);
        let mut x = i;
        while x >= 0x80 {
            out.push((x as u8) | 0x80);
            x >>= 7;
        }
        out.push(x as u8);
        out.push((2 << 3) | 1);
        out.extend_from_slice(&(i as f64 * 1e-3).to_le_bytes());
        for (k, val) in v.iter().enumerate() {
            out.push((((3 + k) as u8) << 3) | 1);
            out.extend_from_slice(&val.to_le_bytes());
        }
    };
    println!("encodings ({m} frames, zstd chunks): write time, bytes/frame on disk, decode time");
    for (name, enc) in [
        ("cdr", &cdr_enc as Encoder<'_>),
        ("protobuf", &proto_enc),
        ("json", &json_enc),
    ] {
        let p = dir.path().join(format!("enc-{name}.mcap"));
        let (s, bytes) = write_encoded(&p, m, name, enc);
        let data = std::fs::read(&p).unwrap();
        let start = Instant::now();
        let mut sum = 0.0;
        for msg in mcap::MessageStream::new(&data).unwrap() {
            let msg = msg.unwrap();
            sum += match name {
                "cdr" => cdr.view(&msg.data).unwrap().value(3),
                "json" => serde_json::from_slice::<JsonFrame>(&msg.data).unwrap().values[3],
                _ => f64::from_le_bytes(
                    msg.data[msg.data.len() - 62..msg.data.len() - 54]
                        .try_into()
                        .unwrap(),
                ),
            };
        }
        let decode = start.elapsed().as_secs_f64();
        println!(
            "  {name:<9} write {:>6.3} s ({:>5.2} M/s)  {:>6.2} bytes/frame  decode {:>6.3} s ({:>5.2} M/s)  [{sum:.3}]",
            s,
            m as f64 / s / 1e6,
            bytes as f64 / m as f64,
            decode,
            m as f64 / decode / 1e6
        );
    }

    if python {
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tools/bench/py_read_columns.py");
        let out = std::process::Command::new("python3")
            .arg(script)
            .arg(&path)
            .output();
        match out {
            Ok(o) if o.status.success() => {
                let text = String::from_utf8_lossy(&o.stdout);
                let secs: f64 = text.trim().parse().unwrap_or(f64::NAN);
                println!(
                    "python    {:>8.3} s  {:>7.3} M frames/s into columns (mcap + mcap-ros2-support): Rust is {:.0}x faster",
                    secs,
                    n as f64 / secs / 1e6,
                    secs / best
                );
            }
            Ok(o) => println!(
                "python baseline failed: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            ),
            Err(e) => println!("python baseline not run: {e}"),
        }
    }
    println!("(checksum {checksum:.6})");
}
