//! Tap tests end to end: the emulated rig taps its base (`--excitation tap`), `acquire
//! --trigger` records three captures, `analyze frf --segments triggered` averages them under
//! the exponential window, and `replay --capture 2` replays capture 2 alone.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use datasets::{Recording, TimeRange};
use replay::linear::{C64, tandem_polys};
use replay::params::TandemParams;
use tests::{ok, p, run};

const PRE: usize = 200;
const POST: usize = 2500;

/// Three captures of 0.1 rad taps every 3 s (sensor noise off: the quantization stays).
fn tap_run(dir: &std::path::Path) -> std::path::PathBuf {
    let out = dir.join("taps.mcap");
    ok(
        "acquire",
        &[
            "--emulate",
            "--quiet",
            "--duration",
            "30s",
            "--excitation",
            "tap",
            "--tap-every",
            "3s",
            "--base-std",
            "0.1",
            "--angle-noise",
            "0",
            "--trigger",
            "base_angle_rad > 0.05",
            "--pretrigger",
            "0.2s",
            "--posttrigger",
            "2.5s",
            "--rearm",
            "3",
            "--out",
            p(&out),
        ],
    );
    out
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

#[test]
fn tap_captures_give_the_shifted_transfer_function_and_replay_one_capture() {
    let dir = tempfile::tempdir().unwrap();
    let rec_path = tap_run(dir.path());
    let tau = 0.5;
    let v: serde_json::Value = serde_json::from_str(&ok(
        "analyze",
        &[
            "frf",
            p(&rec_path),
            "--segments",
            "triggered",
            "--exp-window",
            "0.5s",
            "--json",
        ],
    ))
    .unwrap();
    assert_eq!(v["captures"], 3);
    assert_eq!(v["added_damping_sigma_per_s"].as_f64(), Some(1.0 / tau));
    let (f, re, im) = (floats(&v["f_hz"]), floats(&v["h1_re"]), floats(&v["h1_im"]));
    // The emulator's truth (MODEL.md's nominal set), linearized, at s = j omega + 1/tau: the
    // Laplace shift of the windowed input and output; and at j omega, which it is not.
    let polys = tandem_polys(&TandemParams::default());
    let t = |s: C64| polys.t_num.eval(s) / polys.delta.eval(s);
    let (mut worst, mut worst_unshifted) = (0.0f64, 0.0f64);
    for j in (0..f.len()).filter(|&j| (2.0..=30.0).contains(&f[j])) {
        let h1 = C64::new(re[j], im[j]);
        let w = 2.0 * std::f64::consts::PI * f[j];
        let shifted = t(C64::new(1.0 / tau, w));
        worst = worst.max((h1 - shifted).norm() / shifted.norm());
        let plain = t(C64::new(0.0, w));
        worst_unshifted = worst_unshifted.max((h1 - plain).norm() / plain.norm());
    }
    eprintln!("2-30 Hz: |H1 - T(jw + 1/tau)| / |T| <= {worst:.4}; against T(jw): {worst_unshifted:.4}");
    // Tolerance: 5 % over 2-30 Hz (the tap, the nonlinear model at 0.1 rad, the 2e-5 rad
    // quantization and the sampled base all leave their part).
    assert!(worst < 0.05, "{worst}");
    assert!(
        worst_unshifted > 2.0 * worst,
        "the shift is what is measured: {worst_unshifted} vs {worst}"
    );

    // replay --capture 2: capture 2's frames exactly (its counters read back independently).
    let rec = Recording::open(&rec_path).unwrap();
    let cols = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
    let mut starts = vec![0];
    starts.extend((1..cols.seq.len()).filter(|&k| cols.seq[k] != cols.seq[k - 1] + 1));
    assert_eq!(starts.len(), 3);
    let second = &cols.seq[starts[1]..starts[2]];
    assert_eq!(second.len(), PRE + POST);
    let sim = dir.path().join("capture2.sim.mcap");
    ok("replay", &[p(&rec_path), "--capture", "2", "--out", p(&sim)]);
    let out = Recording::open(&sim).unwrap();
    let topic = out
        .channels()
        .iter()
        .map(|c| c.topic.clone())
        .find(|t| t.starts_with("/sim/"))
        .unwrap();
    let sim_cols = out.read_columns(&topic, TimeRange::ALL).unwrap();
    assert_eq!(sim_cols.seq, second, "exactly capture 2's frames");
    // Out of range, and a file without captures: one line each, non-zero.
    for (input, k) in [(&rec_path, "4"), (&rec_path, "0"), (&sim, "1")] {
        let o = run(
            "replay",
            &[p(input), "--capture", k, "--out", p(&dir.path().join("no.mcap"))],
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{k}: {err}");
        assert!(
            err.trim().lines().count() == 1 && err.contains("capture"),
            "{k}: {err}"
        );
    }
}
