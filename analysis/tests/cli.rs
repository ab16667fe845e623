//! The `analyze` binary as a user runs it, on reference recordings with known answers.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use std::path::Path;
use std::process::{Command, Output};

use datasets::synth::{SynthSpec, write_synth};
use datasets::{ChannelLayout, Field, Frame, WriterOptions};

use common::{analyze, assert_fails, p};

fn json(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn spectra_and_frf_recover_the_synthetic_system() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("synth.mcap");
    let spec = SynthSpec {
        seconds: 300.0,
        seed: 4,
        ..SynthSpec::default()
    };
    write_synth(&run, &spec, false).unwrap();
    // White base angle, std 0.01 rad at 1 kHz: density 1e-4 / 500 rad^2/Hz.
    let v = json(&analyze(&[
        "spectra",
        p(&run),
        "--fields",
        "base_angle_rad",
        "--json",
    ]));
    let psd = floats(&v["base_angle_rad"]["psd"]);
    let mean = psd[1..psd.len() - 1].iter().sum::<f64>() / (psd.len() - 2) as f64;
    assert!((mean / 2e-7 - 1.0).abs() < 0.02, "{mean}");
    // H1 equals the digital biquad that made the data; coherence 1 away from the resonance.
    let v = json(&analyze(&["frf", p(&run), "--nperseg", "16384", "--json"]));
    let f = floats(&v["f_hz"]);
    let (h1, coh) = (floats(&v["h1_abs"]), floats(&v["coherence"]));
    let q = spec.biquad();
    let mut checked = 0;
    for j in 0..f.len() {
        // Away from the resonance: its memory (1/(zeta w0) = 1.7 s against 16 s segments) biases
        // H1 by about a percent within a few Hz of f0 = 1.9 Hz.
        if f[j] < 5.0 || f[j] > 100.0 {
            continue;
        }
        let (re, im) = q.response(f[j], spec.fs_hz);
        let want = (re * re + im * im).sqrt();
        assert!(
            (h1[j] / want - 1.0).abs() < 0.01,
            "f {}: |H1| {} vs {want}",
            f[j],
            h1[j]
        );
        assert!(coh[j] > 0.99, "f {}: coherence {}", f[j], coh[j]);
        checked += 1;
    }
    assert!(checked > 1000, "{checked}");
    let table = dir.path().join("frf.parquet");
    assert!(
        analyze(&["frf", p(&run), "--parquet", p(&table)])
            .status
            .success()
    );
    let df = datasets::table::read_parquet(&table).unwrap();
    assert_eq!(df.height(), 2049);
    assert!(df.column("h1_db").is_ok() && df.column("coherence").is_ok());
    let text = String::from_utf8(analyze(&["frf", p(&run), "--band", "5-9"]).stdout).unwrap();
    assert!(
        text.contains("band 5-9 Hz") && text.contains("model |T|"),
        "{text}"
    );
}

#[test]
fn metrics_pass_and_fail_against_tolerances() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run.mcap");
    common::noisy_run(&run);
    // The "simulation" here is the measurement itself renamed: fit 100 %, FRF error 0.
    let sim = dir.path().join("sim.mcap");
    common::fake_sim(&run, &sim, 1.0);
    let good = dir.path().join("good.toml");
    std::fs::write(
        &good,
        "[tolerances]\nmin_fit_percent = 99.0\nmax_frf_error = 1e-6\nmax_band_transmissibility = 0.5\n",
    )
    .unwrap();
    let v = json(&analyze(&[
        "metrics",
        p(&run),
        "--sim",
        p(&sim),
        "--tolerances",
        p(&good),
        "--json",
    ]));
    assert_eq!(v["pass"], true);
    assert!((v["fit_percent"].as_f64().unwrap() - 100.0).abs() < 1e-9);
    let strict = dir.path().join("strict.toml");
    std::fs::write(
        &strict,
        "[tolerances]\nband_hz = \"5-9\"\nmax_band_transmissibility = 0.01\n",
    )
    .unwrap();
    let out = analyze(&["metrics", p(&run), "--sim", p(&sim), "--tolerances", p(&strict)]);
    assert_eq!(out.status.code(), Some(4), "a failed tolerance");
    assert!(String::from_utf8_lossy(&out.stdout).contains("FAIL max |H1| in band"));
}

#[test]
fn bad_inputs_are_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let run = short_run(dir.path(), "run.mcap");
    assert_fails(
        &analyze(&["spectra", p(&run), "--window", "kaiser"]),
        "unknown window \"kaiser\"",
    );
    assert_fails(
        &analyze(&["spectra", p(&run), "--nperseg", "256", "--noverlap", "256"]),
        "noverlap = 256 must be less than nperseg = 256",
    );
    assert_fails(
        &analyze(&["spectra", p(&run), "--nperseg", "4096"]),
        "2000 samples are fewer than nperseg = 4096",
    );
    assert_fails(
        &analyze(&["frf", p(&run), "--input", "nope_rad"]),
        "no field \"nope_rad\"",
    );
    assert_fails(&analyze(&["frf", p(&run), "--band", "9-5"]), "band");
    assert_fails(
        &analyze(&["spectra", p(&run), "--topic", "/rig/other"]),
        "no channel \"/rig/other\"",
    );
    // Zeros, and a gap in the device counter.
    let odd = dir.path().join("odd.mcap");
    let layout = ChannelLayout::new(
        "/rig/samples",
        "gyrorig/msg/RigSamples",
        vec![
            Field::new("base_angle_rad", "rad", ""),
            Field::new("frame_angle_rad", "rad", ""),
        ],
    )
    .unwrap();
    let mut w = WriterOptions::new().create(&odd).unwrap();
    let ch = w.add_channel(&layout).unwrap();
    for s in (0..3000u64).chain(3100..6000) {
        let t = s as f64 * 1e-3;
        let ns = 1_000_000_000 + s * 1_000_000;
        w.write_frame(
            ch,
            &Frame {
                seq: s,
                device_time_s: t,
                log_time_ns: ns,
                publish_time_ns: ns,
                values: &[0.0, (7.0 * t).sin()],
            },
        )
        .unwrap();
    }
    w.finish().unwrap();
    // Ungated, the gap is refused; gated (the default), the segments go around it.
    assert_fails(
        &analyze(&["frf", p(&odd), "--no-gate"]),
        "sampling is not uniform: 1 gap(s) in the device counter, 100 samples missing",
    );
    assert_fails(&analyze(&["frf", p(&odd)]), "base_angle_rad is all zero");
    let v = json(&analyze(&[
        "spectra",
        p(&odd),
        "--fields",
        "frame_angle_rad",
        "--nperseg",
        "512",
        "--json",
    ]));
    // 3000 and 2900 frames: 10 and 10 segments of 512 every 256; the span of 6000 holds 22,
    // of which those touching frames 3000..3100 (positions 2745..3355 overlap) went.
    let g = &v["frame_angle_rad"]["gate"];
    assert_eq!(
        (g["kept"].as_u64(), g["nominal"].as_u64()),
        (Some(20), Some(22)),
        "{g}"
    );
    assert_eq!(g["dropped"]["gap"].as_u64(), Some(3), "{g}");
    assert_fails(
        &analyze(&["frf", p(&odd), "--resample"]),
        "base_angle_rad is all zero",
    );
    let v = json(&analyze(&[
        "spectra",
        p(&odd),
        "--fields",
        "frame_angle_rad",
        "--resample",
        "--json",
    ]));
    assert!(v["frame_angle_rad"]["segments"].as_u64().unwrap() > 0);
}

/// A synthetic recording of 2 s (2000 frames) as `dir/name`.
fn short_run(dir: &Path, name: &str) -> std::path::PathBuf {
    let run = dir.join(name);
    let spec = SynthSpec {
        seconds: 2.0,
        ..SynthSpec::default()
    };
    write_synth(&run, &spec, false).unwrap();
    run
}

/// `datasets/examples/emulated-60s.mcap` cut at half its length, in `dir`.
fn half_recording(dir: &Path) -> std::path::PathBuf {
    let whole = Path::new(env!("CARGO_MANIFEST_DIR")).join("../datasets/examples/emulated-60s.mcap");
    let bytes = std::fs::read(whole).unwrap();
    let half = dir.join("half.mcap");
    std::fs::write(&half, &bytes[..bytes.len() / 2]).unwrap();
    half
}

#[test]
fn lengths_beyond_the_record_or_the_cap_are_one_line_errors() {
    // Once an impossible allocation that aborted (exit 134).
    let dir = tempfile::tempdir().unwrap();
    let run = short_run(dir.path(), "run.mcap");
    let run = p(&run);
    for (args, needle) in [
        (
            &["frf", run, "--nfft", "100000000000"][..],
            "invalid setting nfft: 100000000000 is more than 4194304 (2^22)",
        ),
        (
            &["frf", run, "--nperseg", "256", "--nfft", "8192"],
            "invalid setting nfft: 8192 is more than 16 times nperseg = 256",
        ),
        (
            &["spectra", run, "--nperseg", "100000000000"],
            "2000 samples are fewer than nperseg = 100000000000",
        ),
        (
            &["spectra", run, "--noverlap", "100000000000"],
            "noverlap = 100000000000 must be less than nperseg = 128",
        ),
    ] {
        assert_fails(&analyze(args), needle);
    }
}

#[test]
fn a_cut_recording_is_said_on_stderr_in_the_output_and_in_the_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    let half = half_recording(dir.path());
    let note = format!("{}: TRUNCATED after ", half.display());
    let warned = |out: &Output| {
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "data lost: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(
            stderr.starts_with(&format!("analyze: warning: {note}")),
            "{stderr}"
        );
    };
    for args in [
        &["spectra", p(&half), "--fields", "base_angle_rad"][..],
        &["frf", p(&half)][..],
    ] {
        let out = analyze(args);
        warned(&out);
        let text = String::from_utf8(out.stdout).unwrap();
        assert!(
            text.lines()
                .nth(2)
                .unwrap()
                .starts_with(&format!("WARNING: {note}")),
            "{text}"
        );
        let out = analyze(&[args, &["--json"]].concat());
        warned(&out);
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert!(v["integrity"][0].as_str().unwrap().starts_with(&note), "{v}");
    }
    // metrics: the cut recording against a whole simulation of it; a failed tolerance wins.
    let sim = dir.path().join("sim.mcap");
    common::fake_sim(&half, &sim, 1.0);
    let out = analyze(&["metrics", p(&half), "--sim", p(&sim), "--json"]);
    warned(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["integrity"].as_array().unwrap().len(), 1, "{v}");
    let strict = dir.path().join("strict.toml");
    std::fs::write(&strict, "[tolerances]\nmax_band_transmissibility = 1e-9\n").unwrap();
    let out = analyze(&["metrics", p(&half), "--sim", p(&sim), "--tolerances", p(&strict)]);
    assert_eq!(out.status.code(), Some(4));
    // A whole recording: no warning, no field.
    let whole = short_run(dir.path(), "whole.mcap");
    let out = analyze(&["frf", p(&whole), "--json"]);
    assert!(out.stderr.is_empty());
    assert_eq!(json(&out).get("integrity"), None);
}

#[test]
fn a_model_beyond_its_arithmetic_is_an_error_naming_the_file() {
    // Each value passes the parameter file's checks; together the linearized model overflows
    // (once a |T| of NaN, exit 0).
    let dir = tempfile::tempdir().unwrap();
    let run = short_run(dir.path(), "run.mcap");
    let params = dir.path().join("huge.toml");
    std::fs::write(
        &params,
        "[tandem]\nj_f_kg_m2 = 1e99\nj_o_kg_m2 = 1e99\nj_pp_kg_m2 = 1e99\n",
    )
    .unwrap();
    let want = format!("analyze: {}: the linearized model's |T| at ", params.display());
    let out_dir = dir.path().join("report");
    let frf = analyze(&["frf", p(&run), "--params", p(&params)]);
    let report = analyze(&["report", p(&run), "--params", p(&params), "--out", p(&out_dir)]);
    for out in [frf, report] {
        assert_fails(
            &out,
            "(not a finite number): j_o_kg_m2 = 1e+99 and j_pp_kg_m2 = 1e+99 overflow its arithmetic",
        );
        assert!(String::from_utf8_lossy(&out.stderr).starts_with(&want));
    }
    assert!(!out_dir.exists(), "no report written");
    let big = dir.path().join("big.toml");
    std::fs::write(&big, "[tandem]\nh_n_m_s = 1e308\n").unwrap();
    assert_fails(&analyze(&["frf", p(&run), "--params", p(&big)]), "h_n_m_s");
}

/// `analyze ARGS` with a deadline: a command that blocks (on a FIFO, say) fails the test.
fn analyze_within(args: &[&str], secs: u64) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_analyze"))
        .args(args)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(secs);
    while child.try_wait().unwrap().is_none() {
        if std::time::Instant::now() > deadline {
            child.kill().unwrap();
            panic!("analyze {args:?} still running after {secs} s");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn a_fifo_or_a_directory_is_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("fifo.mcap");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    for cmd in ["tui", "frf", "spectra"] {
        assert_fails(
            &analyze_within(&[cmd, p(&fifo)], 20),
            "is a FIFO, not a recording file",
        );
        assert_fails(
            &analyze_within(&[cmd, p(dir.path())], 20),
            "is a directory, not a recording file",
        );
    }
}
