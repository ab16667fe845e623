//! Exponential and peak-hold averaging against their recursive definitions over SciPy's own
//! per-segment spectra, the streamed exponential against the batch one, and the resolution
//! given as lines or Δf on the command line.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use analysis::spectral::{Average, Welch, WelchSettings, WelchStream};
use common::{analyze, assert_fails, noisy_run, p};
use serde_json::{Value, json};

fn noise(n: usize, seed: u64) -> Vec<f64> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.random::<f64>() - 0.5).collect()
}

fn signals() -> (Vec<f64>, Vec<f64>) {
    let n = 20_011;
    let x = noise(n, 21);
    let e = noise(n, 22);
    // y: x through a short FIR plus noise whose level grows along the record, so that an
    // exponential average (weighted to the end) differs from the linear one.
    let y = (0..n)
        .map(|i| 0.7 * x[i] - 0.4 * x[i.saturating_sub(3)] + (0.05 + 0.5 * i as f64 / n as f64) * e[i])
        .collect();
    (x, y)
}

#[track_caller]
fn assert_close(name: &str, ours: &[f64], theirs: &[f64]) {
    assert_eq!(ours.len(), theirs.len(), "{name} length");
    let peak = theirs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        assert!(
            (a - b).abs() <= 1e-10 * b.abs() + 1e-12 * peak,
            "{name}[{i}]: {a} vs {b}"
        );
    }
}

fn settings(average: Average) -> WelchSettings {
    WelchSettings {
        noverlap: Some(128),
        average,
        ..WelchSettings::new(512.0, 256)
    }
}

#[test]
fn exponential_and_peak_hold_follow_their_definitions_over_scipys_segments() {
    let (x, y) = signals();
    let tau_s = 2.0; // step 0.25 s: alpha = 0.1175, linear for the first 8 of 155 segments
    let dir = tempfile::tempdir().unwrap();
    let (xp, yp) = (dir.path().join("x.f64"), dir.path().join("y.f64"));
    std::fs::write(&xp, x.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>()).unwrap();
    std::fs::write(&yp, y.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>()).unwrap();
    let case = json!({"fs": 512.0, "window": "hann", "nperseg": 256, "noverlap": 128, "tau_s": tau_s});
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tools/pycheck/averaging.py");
    let out = std::process::Command::new(std::env::var("PYTHON").unwrap_or_else(|_| "python3".into()))
        .args([script, p(&xp), p(&yp), &case.to_string()])
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "scipy: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    let arr = |k: &str| {
        r[k].as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect::<Vec<_>>()
    };
    assert_eq!(r["segments"], 155);

    let e = Welch::new(settings(Average::Exponential { tau_s }))
        .unwrap()
        .cross(&x, &y)
        .unwrap();
    assert_close("exp pxx", &e.pxx, &arr("exp_pxx"));
    assert_close("exp pyy", &e.pyy, &arr("exp_pyy"));
    assert_close(
        "exp pxy.re",
        &e.pxy.iter().map(|v| v.re).collect::<Vec<_>>(),
        &arr("exp_pxy_re"),
    );
    assert_close(
        "exp pxy.im",
        &e.pxy.iter().map(|v| v.im).collect::<Vec<_>>(),
        &arr("exp_pxy_im"),
    );
    // The confidence bands' count is the equivalent number of averages (about 16 here, not 155).
    let n_eff = r["exp_n_eff"].as_f64().unwrap();
    assert!((15.0..18.0).contains(&n_eff), "{n_eff}");
    assert_eq!(e.segments, n_eff.floor() as usize);
    assert!(e.coherence().iter().all(|c| (0.0..=1.0 + 1e-12).contains(c)));
    // Weighted to the end, where y is noisier: its PSD is above the linear mean's.
    let mean = Welch::new(settings(Average::Mean))
        .unwrap()
        .cross(&x, &y)
        .unwrap();
    let (se, sm) = (e.pyy.iter().sum::<f64>(), mean.pyy.iter().sum::<f64>());
    assert!(se > 1.2 * sm, "exponential {se} vs linear {sm}");

    let peak = Welch::new(settings(Average::PeakHold)).unwrap();
    let (px, py) = (peak.auto(&x).unwrap(), peak.auto(&y).unwrap());
    assert_close("peak pxx", &px.pxx, &arr("peak_pxx"));
    assert_close("peak pyy", &py.pxx, &arr("peak_pyy"));
    assert_eq!(px.segments, 155);
    let err = peak.cross(&x, &y).unwrap_err().to_string();
    assert!(err.contains("peak hold"), "{err}");
    // A NaN in a segment used is an error, not a line the maximum passed over.
    let mut bad = x.clone();
    bad[5000] = f64::NAN;
    let err = peak.auto(&bad).unwrap_err().to_string();
    assert!(err.contains("5000"), "{err}");
}

#[test]
fn the_streamed_exponential_average_is_the_batch_one_bit_for_bit() {
    let (x, y) = signals();
    let s = settings(Average::Exponential { tau_s: 1.5 });
    let batch = Welch::new(s).unwrap().cross(&x, &y).unwrap();
    let mut stream = WelchStream::new(s).unwrap();
    let mut at = 0;
    for (i, len) in [1usize, 255, 256, 3000, 17, 9000].iter().cycle().enumerate() {
        if at >= x.len() {
            break;
        }
        let end = (at + len + i).min(x.len());
        stream.feed(&x[at..end], &y[at..end]).unwrap();
        at = end;
    }
    let streamed = stream.finish().unwrap();
    assert_eq!(streamed.pxx, batch.pxx);
    assert_eq!(streamed.pyy, batch.pyy);
    assert_eq!(streamed.pxy, batch.pxy);
    assert_eq!(streamed.segments, batch.segments);
    for a in [Average::Median, Average::PeakHold] {
        assert!(WelchStream::new(settings(a)).is_err(), "{a}");
    }
}

#[test]
fn a_long_time_constant_is_the_linear_mean() {
    let (x, y) = signals();
    let e = Welch::new(settings(Average::Exponential { tau_s: 1e9 }))
        .unwrap()
        .cross(&x, &y)
        .unwrap();
    let m = Welch::new(settings(Average::Mean))
        .unwrap()
        .cross(&x, &y)
        .unwrap();
    assert_close("pxx", &e.pxx, &m.pxx);
    assert_close(
        "pxy.re",
        &e.pxy.iter().map(|v| v.re).collect::<Vec<_>>(),
        &m.pxy.iter().map(|v| v.re).collect::<Vec<_>>(),
    );
    assert_eq!(e.segments, m.segments);
}

#[test]
fn averages_parse_as_written_and_name_what_is_wrong() {
    assert_eq!(Average::parse("linear"), Ok(Average::Mean));
    assert_eq!(Average::parse("median"), Ok(Average::Median));
    assert_eq!(Average::parse("peak-hold"), Ok(Average::PeakHold));
    assert_eq!(
        Average::parse("exponential:10s"),
        Ok(Average::Exponential { tau_s: 10.0 })
    );
    assert_eq!(
        Average::parse("exp:500ms"),
        Ok(Average::Exponential { tau_s: 0.5 })
    );
    for bad in ["exponential", "exp:0s", "exp:soon", "rms"] {
        assert!(Average::parse(bad).is_err(), "{bad}");
    }
}

#[test]
fn resolution_as_lines_or_df_and_the_averages_on_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run.mcap");
    noisy_run(&run);
    let text = |args: &[&str]| {
        let out = analyze(args);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    // The synthetic run is sampled at 1 kHz.
    assert!(text(&["spectra", p(&run), "--lines", "400"]).contains("nperseg 1024,"));
    assert!(text(&["spectra", p(&run), "--lines", "1600"]).contains("nperseg 4096,"));
    let df = text(&["frf", p(&run), "--df", "0.5"]);
    assert!(df.contains("resolution 0.5000 Hz"), "{df}");
    let exp = text(&["spectra", p(&run), "--average", "exponential:5s"]);
    assert!(exp.contains("exponential, tau 5 s average"), "{exp}");
    let peak = text(&["spectra", p(&run), "--average", "peak-hold", "--json"]);
    let v: Value = serde_json::from_str(&peak).unwrap();
    assert!(v["base_angle_rad"]["lo"][3].is_null(), "a peak hold has no band");
    // Usage errors (exit 2) for what clap can tell; the average a command cannot use, exit 1.
    for args in [
        vec!["spectra", p(&run), "--lines", "300"],
        vec!["spectra", p(&run), "--lines", "400", "--nperseg", "512"],
        vec!["spectra", p(&run), "--average", "exp"],
        vec!["spectra", p(&run), "--average", "median", "--median"],
    ] {
        let out = analyze(&args);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert_fails(&analyze(&["frf", p(&run), "--average", "peak-hold"]), "peak hold");
    assert_fails(&analyze(&["frf", p(&run), "--df", "600"]), "resolution");
}
