//! Streamed against in memory: every command's output (text, JSON, tables, the report's files)
//! and exit code are byte-identical with `--stream always` and `--stream never`, on recordings
//! cut into many small chunks (so that segments and blocks cross batch boundaries).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use datasets::{ChannelLayout, Field, Frame, WriterOptions};

fn analyze(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_analyze"))
        .args(args)
        .output()
        .expect("analyze runs")
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// A deterministic broadband sequence in [-0.5, 0.5).
fn noise(i: u64, seed: u64) -> f64 {
    let h = (i ^ seed.wrapping_mul(0xA24B_AED4_963E_E407))
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .rotate_left(23)
        .wrapping_mul(0xD6E8_FEB8_6659_FD93);
    (h >> 11) as f64 / (1u64 << 53) as f64 - 0.5
}

/// A measured run of `n` frames at 1 kHz on /rig/samples (base, frame and a third field), in
/// chunks of `chunk` bytes; `last_log_early`: the last frame's host time before the one
/// before it (its chunk is then not the one with the latest time).
fn run(path: &Path, n: u64, chunk: u64, last_log_early: bool) {
    write_run(path, &(100..100 + n).collect::<Vec<u64>>(), chunk, last_log_early);
}

/// The rig channel these records have: two angles and a rate.
fn rig_layout() -> ChannelLayout {
    ChannelLayout::new(
        vocab::topic::RIG_SAMPLES,
        vocab::topic::RIG_SAMPLES_SCHEMA,
        vec![
            Field::new("base_angle_rad", "rad", ""),
            Field::new("frame_angle_rad", "rad", ""),
            Field::new("base_rate_rad_s", "rad/s", ""),
        ],
    )
    .unwrap()
}

/// [`run`] with the device counter values `seq` (the device time following them).
fn write_run(path: &Path, seq: &[u64], chunk: u64, last_log_early: bool) {
    let layout = rig_layout();
    let mut w = WriterOptions::new().chunk_size(chunk).create(path).unwrap();
    let ch = w.add_channel(&layout).unwrap();
    let mut prev = 0.0;
    let n = seq.len();
    for (i, &s) in seq.iter().enumerate() {
        let x = 0.01 * noise(s, 1);
        let y = 0.6 * x + 0.3 * prev + 1e-4 * noise(s, 2);
        prev = x;
        let mut ns = 1_000_000_000 + s * 1_000_000;
        if last_log_early && i == n - 1 {
            ns -= 5_000_000;
        }
        w.write_frame(
            ch,
            &Frame {
                seq: s,
                device_time_s: 3.0 + s as f64 * 1e-3,
                log_time_ns: ns,
                publish_time_ns: ns,
                values: &[x, y, 2.0 + noise(s, 3)],
            },
        )
        .unwrap();
    }
    w.finish().unwrap();
}

/// [`write_run`] with events: link faults stamped at the device times `links` and overload
/// runs of `base_angle_rad` over the device-time ranges `overloads`.
fn write_run_with_events(path: &Path, seq: &[u64], chunk: u64, links: &[f64], overloads: &[(f64, f64)]) {
    let plain = path.with_extension("plain.mcap");
    write_run(&plain, seq, chunk, false);
    // The same frames again, with the events beside them.
    let rec = datasets::Recording::open(&plain).unwrap();
    let cols = rec
        .read_columns(vocab::topic::RIG_SAMPLES, datasets::TimeRange::ALL)
        .unwrap();
    drop(rec);
    let layout = rig_layout();
    let mut w = WriterOptions::new().chunk_size(chunk).create(path).unwrap();
    let ch = w.add_channel(&layout).unwrap();
    let event = |kind, level, t: f64, channel: Option<&str>| {
        let mut e = datasets::Event::new(1_000_000_000 + ((t - 3.0) * 1e9) as u64, kind, level, "injected");
        e.device_time_s = Some(t);
        e.channel = channel.map(str::to_owned);
        e
    };
    for &t in links {
        w.write_event(&event(
            datasets::EventKind::Fault,
            datasets::Level::Warning,
            t,
            None,
        ))
        .unwrap();
    }
    for &(a, b) in overloads {
        w.write_event(&event(
            datasets::EventKind::Overload,
            datasets::Level::Error,
            a,
            Some("base_angle_rad"),
        ))
        .unwrap();
        w.write_event(&event(
            datasets::EventKind::Overload,
            datasets::Level::Info,
            b,
            Some("base_angle_rad"),
        ))
        .unwrap();
    }
    for i in 0..cols.len() {
        let values: Vec<f64> = cols.fields.iter().map(|f| f.2[i]).collect();
        w.write_frame(
            ch,
            &Frame {
                seq: cols.seq[i],
                device_time_s: cols.device_time_s[i],
                log_time_ns: cols.log_time_ns[i],
                publish_time_ns: cols.log_time_ns[i],
                values: &values,
            },
        )
        .unwrap();
    }
    w.finish().unwrap();
}

/// The outputs of one invocation: exit code, stdout, stderr, and the files it wrote.
#[derive(Debug, PartialEq)]
struct Result {
    code: Option<i32>,
    stdout: Vec<u8>,
    stderr: Vec<u8>,
    files: Vec<(String, Vec<u8>)>,
}

/// Runs `args` (with `{OUT}` the output directory, emptied first) with `--stream MODE`.
fn outputs(args: &[&str], out: &Path, mode: &str) -> Result {
    let _ = std::fs::remove_dir_all(out);
    std::fs::create_dir_all(out).unwrap();
    let args: Vec<String> = args
        .iter()
        .map(|a| a.replace("{OUT}", p(out)))
        .chain(["--stream".to_owned(), mode.to_owned()])
        .collect();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = analyze(&args);
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(out)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    files.sort();
    Result {
        code: o.status.code(),
        stdout: o.stdout,
        stderr: o.stderr,
        files,
    }
}

#[track_caller]
fn same(args: &[&str], out: &Path) -> Result {
    let never = outputs(args, out, "never");
    let always = outputs(args, out, "always");
    assert!(
        never == always,
        "{args:?}: streamed differs\nnever:  {} {}\nalways: {} {}",
        String::from_utf8_lossy(&never.stdout)
            .chars()
            .take(2000)
            .collect::<String>(),
        String::from_utf8_lossy(&never.stderr),
        String::from_utf8_lossy(&always.stdout)
            .chars()
            .take(2000)
            .collect::<String>(),
        String::from_utf8_lossy(&always.stderr),
    );
    never
}

/// A copy of `path` cut at `fraction` of its length.
fn cut(path: &Path, fraction: f64, to: PathBuf) -> PathBuf {
    let bytes = std::fs::read(path).unwrap();
    std::fs::write(&to, &bytes[..(bytes.len() as f64 * fraction) as usize]).unwrap();
    to
}

#[test]
fn every_command_streamed_equals_in_memory_to_the_byte() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    // 20 011 frames in chunks of ~60 frames: 4 chunks a batch, so batches of a few hundred
    // frames, fewer than one segment of 1024.
    let m = dir.path().join("m.mcap");
    run(&m, 20_011, 4096, false);
    let late = dir.path().join("late.mcap");
    run(&late, 5_003, 4096, true);
    let sim = dir.path().join("sim.mcap");
    common::fake_sim(&m, &sim, 1.1);
    let truncated = cut(&m, 0.6, dir.path().join("cut.mcap"));
    let sim_cut = dir.path().join("sim_cut.mcap");
    common::fake_sim(&truncated, &sim_cut, 0.9);
    let tol = dir.path().join("tol.toml");
    std::fs::write(
        &tol,
        "[tolerances]\nmin_fit_percent = 50.0\nmax_frf_error = 0.5\n",
    )
    .unwrap();
    let table = dir.path().join("out/t.parquet");
    let table = p(&table);
    let (m, late, sim, truncated, sim_cut, tol) =
        (p(&m), p(&late), p(&sim), p(&truncated), p(&sim_cut), p(&tol));
    let settings: [&[&str]; 4] = [
        // default nperseg (2048 here): 18 segments, one partial block
        &[],
        // 155 segments: 4 full blocks and a partial one of 27
        &["--nperseg", "256"],
        // a segment longer than a batch, odd overlap, zero padding, linear detrend
        &[
            "--nperseg",
            "1024",
            "--noverlap",
            "301",
            "--nfft",
            "2048",
            "--detrend",
            "linear",
            "--window",
            "hamming",
        ],
        // power spectrum, no overlap: 19 segments
        &["--nperseg", "1000", "--noverlap", "0", "--spectrum"],
    ];
    for s in settings {
        same(&[&["frf", m, "--json", "--parquet", table][..], s].concat(), &out);
        same(&[&["spectra", m, "--parquet", table][..], s].concat(), &out);
        let metrics = [
            "metrics",
            m,
            "--sim",
            sim,
            "--tolerances",
            tol,
            "--json",
            "--parquet",
            table,
        ];
        same(&[&metrics[..], s].concat(), &out);
    }
    let long = settings[2];
    for args in [
        &["frf", late][..],
        &["spectra", late, "--json"],
        &["frf", truncated, "--json"],
        &["spectra", truncated],
        &["metrics", truncated, "--sim", sim_cut, "--tolerances", tol],
        &["report", m, "--sim", sim, "--tolerances", tol, "--out", "{OUT}"],
        &["report", truncated, "--sim", sim_cut, "--out", "{OUT}"],
    ] {
        same(args, &out);
    }
    same(&[&["report", m, "--out", "{OUT}"][..], long].concat(), &out);
    // The outputs are there and say what they should.
    let r = same(&["frf", m, "--nperseg", "256", "--json"], &out);
    assert_eq!(r.code, Some(0));
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(v["segments"], 155);
    let r = same(&["frf", truncated, "--json"], &out);
    assert_eq!(r.code, Some(3), "{}", String::from_utf8_lossy(&r.stderr));
    let r = same(&["report", m, "--sim", sim, "--out", "{OUT}"], &out);
    assert_eq!(r.code, Some(0), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(r.files.iter().any(|f| f.0 == "metrics.csv"), "{:?}", r.files);
    // The median does not stream: the same result whatever the flag.
    same(&["spectra", m, "--median", "--nperseg", "512"], &out);
}

#[test]
fn errors_are_the_same_streamed() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let m = dir.path().join("m.mcap");
    run(&m, 3_001, 4096, false);
    let other = dir.path().join("other.mcap");
    run(&other, 2_999, 4096, false);
    let sim_other = dir.path().join("sim_other.mcap");
    common::fake_sim(&other, &sim_other, 1.0);
    let (m, sim_other) = (p(&m), p(&sim_other));
    for args in [
        &["frf", m, "--input", "nope"][..],
        &["frf", m, "--nperseg", "5000"],
        &["frf", m, "--noverlap", "4096"],
        &["spectra", m, "--fields", "frame_angle_rad,nope"],
        &["metrics", m, "--sim", sim_other],
        &["metrics", m, "--sim", m],
        &["report", m, "--sim", sim_other, "--out", "{OUT}"],
    ] {
        let r = same(args, &out);
        assert_eq!(
            r.code,
            Some(1),
            "{args:?}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
    }
    // A gap in the counter: an error, or resampled (in memory) on request.
    let gap = dir.path().join("gap.mcap");
    let seq: Vec<u64> = (0..2000u64).chain(2010..4000).collect();
    write_run(&gap, &seq, 2048, false);
    let r = same(&["frf", p(&gap), "--no-gate"], &out);
    assert_eq!(r.code, Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("1 gap(s)"));
    let r = same(&["frf", p(&gap), "--resample", "--json"], &out);
    assert_eq!(r.code, Some(0), "{}", String::from_utf8_lossy(&r.stderr));
}

#[test]
fn gated_streamed_equals_gated_in_memory_to_the_byte() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    // Gaps, a link fault and two overload runs of the base angle in 20 000 frames.
    let seq: Vec<u64> = (0..6000u64).chain(6020..13000).chain(13001..20000).collect();
    let m = dir.path().join("faulty.mcap");
    write_run_with_events(
        &m,
        &seq,
        4096,
        &[3.0 + 9.5005],
        &[(3.0 + 4.2, 3.0 + 4.3), (3.0 + 16.0, 3.0 + 16.01)],
    );
    let sim = dir.path().join("sim.mcap");
    common::fake_sim(&m, &sim, 1.1);
    let (m, sim) = (p(&m), p(&sim));
    for s in [
        &[][..],
        &["--nperseg", "256"],
        &["--nperseg", "1000", "--noverlap", "0"],
    ] {
        let r = same(&[&["frf", m, "--json"][..], s].concat(), &out);
        assert_eq!(r.code, Some(0), "{}", String::from_utf8_lossy(&r.stderr));
        let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
        let g = &v["gate"];
        assert!(
            g["kept"].as_u64().unwrap() < g["nominal"].as_u64().unwrap(),
            "{g}"
        );
        for kind in ["gap", "link", "overload"] {
            assert!(g["dropped"][kind].as_u64().unwrap() > 0, "{kind}: {g}");
        }
        same(&[&["spectra", m][..], s].concat(), &out);
        same(&[&["metrics", m, "--sim", sim, "--json"][..], s].concat(), &out);
    }
    let r = same(&["report", m, "--sim", sim, "--out", "{OUT}"], &out);
    assert_eq!(r.code, Some(0), "{}", String::from_utf8_lossy(&r.stderr));
    let manifest = &r.files.iter().find(|f| f.0 == "report.json").unwrap().1;
    let v: serde_json::Value = serde_json::from_slice(manifest).unwrap();
    assert!(
        v["headline"]["gate"]["kept"].as_u64().is_some(),
        "{}",
        v["headline"]
    );
    let html = &r.files.iter().find(|f| f.0 == "report.html").unwrap().1;
    assert!(String::from_utf8_lossy(html).contains("integrity-gated averaging"));
}
