//! `analyze compare`: a 5 % change of |H1| is found where the bands resolve it, runs of the
//! same truth are not flagged (at the stated rate over many seeds), the predicted standard
//! error of ln(band mean |H1|) matches the scatter across seeds, and the command end to end:
//! files, JSON, exit codes, one-line errors, and the HTML in a real browser.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use std::path::Path;

use analysis::compare::{self, BandComparison, DEFAULT_BANDS};
use analysis::frf::Frf;
use analysis::spectral::{Welch, WelchSettings};
use datasets::{ChannelLayout, Field, Frame, RunInfo, WriterOptions};
use statrs::distribution::{ChiSquared, ContinuousCDF};

const FS: f64 = 1000.0;
const NPERSEG: usize = 4096;

fn gauss(n: usize, seed: u64) -> Vec<f64> {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| StandardNormal.sample(&mut rng)).collect()
}

/// Output noise of the runs with a 5 % step: coherence 0.97-0.99 below 8 Hz, ~0.76 over 8-16 Hz.
const STEP_NOISE: f64 = 0.7;
/// Output noise of the same-truth runs: coherence 0.35-0.94 over the bands, where the random
/// error, not the window's resolution bias, makes the coherence deficit.
const SAME_NOISE: f64 = 2.0;

/// The truth: base = white noise through two one-pole low-passes at 30 Hz; frame = base
/// through a resonance (6 Hz, zeta 0.2, bilinear transform) plus white noise of
/// `noise` x rms(base), all times `gain` (a sensor gain: |H1| scales by it, the coherence not).
/// Seeded: the base and the noise of `seed`.
fn run_signals(seconds: f64, seed: u64, gain: f64, noise: f64) -> (Vec<f64>, Vec<f64>) {
    let n = (seconds * FS) as usize;
    let white = gauss(n, 2 * seed);
    let e = gauss(n, 2 * seed + 1);
    let a = (-2.0 * std::f64::consts::PI * 30.0 / FS).exp();
    let (mut p1, mut p2) = (0.0, 0.0);
    let x: Vec<f64> = white
        .iter()
        .map(|w| {
            p1 = a * p1 + (1.0 - a) * w;
            p2 = a * p2 + (1.0 - a) * p1;
            p2
        })
        .collect();
    let (w0, zeta, k) = (2.0 * std::f64::consts::PI * 6.0, 0.2, 2.0 * FS);
    let a0 = k * k + 2.0 * zeta * w0 * k + w0 * w0;
    let (a1, a2) = (
        (2.0 * w0 * w0 - 2.0 * k * k) / a0,
        (k * k - 2.0 * zeta * w0 * k + w0 * w0) / a0,
    );
    let b = [w0 * w0 / a0, 2.0 * w0 * w0 / a0, w0 * w0 / a0];
    let rms = (x.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    let (mut x1, mut x2, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0);
    let y = x
        .iter()
        .zip(&e)
        .map(|(&xi, e)| {
            let yi = b[0] * xi + b[1] * x1 + b[2] * x2 - a1 * y1 - a2 * y2;
            (x2, x1, y2, y1) = (x1, xi, y1, yi);
            gain * (yi + noise * rms * e)
        })
        .collect();
    (x, y)
}

fn frf_of(x: &[f64], y: &[f64]) -> (Frf, Welch) {
    let welch = Welch::new(WelchSettings::new(FS, NPERSEG)).unwrap();
    let frf = Frf::from_cross(&welch.cross(x, y).unwrap(), welch.window());
    (frf, welch)
}

fn compare_pair(a: &Frf, b: &Frf, welch: &Welch) -> BandComparison {
    let bands = compare::parse_bands(DEFAULT_BANDS).unwrap();
    let ws = welch.settings();
    compare::compare_bands(
        &[a, b],
        welch.window(),
        ws.nperseg - ws.noverlap(),
        ws.nfft(),
        FS / 2.0,
        &bands,
        0.95,
    )
    .unwrap()
}

#[test]
fn a_five_percent_gain_is_flagged_where_the_bands_resolve_it() {
    let (x, y) = run_signals(120.0, 100, 1.0, STEP_NOISE);
    let (a, welch) = frf_of(&x, &y);
    let (x, y) = run_signals(120.0, 101, 1.05, STEP_NOISE);
    let (b, _) = frf_of(&x, &y);
    let c = compare_pair(&a, &b, &welch);
    // The coherence is clearly below 1 somewhere: the bands are not trivially tiny.
    let coh: Vec<f64> = c.runs[0].iter().map(|s| s.mean_coherence).collect();
    assert!(coh.iter().any(|g| *g < 0.8), "{coh:?}");
    let mut resolved = 0;
    for ((d, sa), sb) in c.differences[0].iter().zip(&c.runs[0]).zip(&c.runs[1]) {
        let sigma = (sa.se_ln.powi(2) + sb.se_ln.powi(2)).sqrt();
        // The stated ratio covers the truth in every band (simultaneous interval).
        assert!(
            d.ratio_lo <= 1.05 && 1.05 <= d.ratio_hi,
            "{}: {} [{}, {}]",
            d.band,
            d.ratio,
            d.ratio_lo,
            d.ratio_hi
        );
        // Resolved: the 5 % step is more than z_crit + 2 sigma (power > 97 %).
        if 1.05f64.ln() / sigma > c.z_critical + 2.0 {
            resolved += 1;
            assert!(d.differs, "{}: z {} (sigma {sigma})", d.band, d.z);
        }
        eprintln!(
            "band {}: coherence {:.3}, ratio {:.4} [{:.4}, {:.4}], z {:.2}, sigma {:.4}, differs {}",
            d.band, sa.mean_coherence, d.ratio, d.ratio_lo, d.ratio_hi, d.z, sigma, d.differs
        );
    }
    assert!(resolved >= 2, "bands resolving a 5 % step: {resolved}");
    assert!(c.any_differs());
}

#[test]
fn runs_of_the_same_truth_scatter_as_predicted_and_are_not_flagged() {
    const SEEDS: u64 = 48;
    let bands = compare::parse_bands(DEFAULT_BANDS).unwrap().len();
    let mut ln_means = vec![Vec::new(); bands];
    let mut pred_var = vec![0.0; bands];
    // The seeds' estimates in parallel (each is independent of the others).
    use rayon::prelude::*;
    let frfs: Vec<Frf> = (0..SEEDS)
        .into_par_iter()
        .map(|seed| {
            let (x, y) = run_signals(120.0, seed, 1.0, SAME_NOISE);
            frf_of(&x, &y).0
        })
        .collect();
    let welch = Welch::new(WelchSettings::new(FS, NPERSEG)).unwrap();
    // Families of independent pairs (2i, 2i + 1): each flagged at most ~5 % of the time.
    let mut flagged = 0;
    for pair in frfs.chunks(2) {
        let c = compare_pair(&pair[0], &pair[1], &welch);
        flagged += usize::from(c.any_differs());
        for run in &c.runs {
            for (b, s) in run.iter().enumerate() {
                ln_means[b].push(s.mean_h1.ln());
                pred_var[b] += s.se_ln.powi(2) / SEEDS as f64;
            }
        }
    }
    eprintln!("{flagged} of 24 same-truth pairs flagged");
    // Binomial(24, <= 0.05): P(X >= 6) < 0.002.
    assert!(flagged <= 5, "{flagged} of 24 same-truth pairs flagged");
    // The scatter across seeds against the predicted standard error: the sample variance over
    // the predicted one is chi-square(n - 1) / (n - 1); pooled over the bands (independent
    // bins), 99.9 % of it lies in the interval below. A wrong estimate (bins taken as
    // independent: 1.9x the variance for Hann) falls outside.
    let (mut ratio_sum, mut dof) = (0.0, 0.0);
    for b in 0..bands {
        let v = &ln_means[b];
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64;
        let ratio = var / pred_var[b];
        eprintln!(
            "band {b}: empirical sd {:.5}, predicted {:.5}, variance ratio {ratio:.3}",
            var.sqrt(),
            pred_var[b].sqrt()
        );
        let k = (v.len() - 1) as f64;
        let chi = ChiSquared::new(k).unwrap();
        assert!(
            ratio > chi.inverse_cdf(0.0005) / k && ratio < chi.inverse_cdf(0.9995) / k,
            "band {b}: variance ratio {ratio}"
        );
        ratio_sum += ratio * k;
        dof += k;
    }
    let chi = ChiSquared::new(dof).unwrap();
    let pooled = ratio_sum / dof;
    let (lo, hi) = (chi.inverse_cdf(0.0005) / dof, chi.inverse_cdf(0.9995) / dof);
    assert!(
        pooled > lo && pooled < hi,
        "pooled variance ratio {pooled} outside [{lo}, {hi}]"
    );
}

// ---- the command end to end ----

use common::{analyze, assert_fails, p};

/// A recording of the truth (`run_signals`) at `fs`, with run id `id`.
fn write_run(path: &Path, id: &str, seconds: f64, seed: u64, gain: f64, fs: f64) {
    let (x, y) = run_signals(seconds, seed, gain, STEP_NOISE);
    let layout = ChannelLayout::new(
        "/rig/samples",
        "gyrorig/msg/RigSamples",
        vec![
            Field::new("base_angle_rad", "rad", ""),
            Field::new("frame_angle_rad", "rad", ""),
        ],
    )
    .unwrap();
    let mut w = WriterOptions::new().create(path).unwrap();
    let ch = w.add_channel(&layout).unwrap();
    for (i, (xi, yi)) in x.iter().zip(&y).enumerate() {
        let ns = 1_000_000_000 + (i as f64 * 1e9 / fs) as u64;
        w.write_frame(
            ch,
            &Frame {
                seq: i as u64,
                device_time_s: i as f64 / fs,
                log_time_ns: ns,
                publish_time_ns: ns,
                values: &[*xi, *yi],
            },
        )
        .unwrap();
    }
    w.write_metadata(&RunInfo {
        run_id: id.into(),
        start_time_ns: 1_000_000_000,
        start_time_utc: datasets::utc_rfc3339(1_000_000_000),
        operator: "test".into(),
        note: "compare test".into(),
        tool: "analysis tests".into(),
        tool_version: "0".into(),
        ..RunInfo::default()
    })
    .unwrap();
    w.finish().unwrap();
}

#[test]
fn compare_end_to_end_files_exit_codes_errors_and_browser() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (a, same, gained) = (d.join("a.mcap"), d.join("same.mcap"), d.join("gained.mcap"));
    write_run(&a, "run-a", 120.0, 200, 1.0, FS);
    write_run(&same, "run-same", 120.0, 201, 1.0, FS);
    write_run(&gained, "run-gain", 120.0, 202, 1.05, FS);

    // Same truth: written, nothing differs, exit 0 even with --fail-on-difference.
    let out = d.join("same");
    let o = analyze(&[
        "compare",
        p(&a),
        p(&same),
        "--out",
        p(&out),
        "--fail-on-difference",
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("no band differs"), "{stdout}");
    for name in compare::outputs() {
        assert!(out.join(&name).exists(), "{name} written");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    assert_eq!(v["reference"], "run-a");
    assert_eq!(v["any_differs"], false);
    assert!(v["test"]["name"].as_str().unwrap().contains("Bonferroni"));
    assert_eq!(v["test"]["assumptions"].as_array().unwrap().len(), 5);
    assert_eq!(v["runs"].as_array().unwrap().len(), 2);
    assert_eq!(v["runs"][0]["bands"].as_array().unwrap().len(), 4);
    assert!(v["runs"][0]["vs_reference"].is_null() && v["runs"][1]["vs_reference"].is_array());
    let table = datasets::table::read_f64_columns(&out.join("bands.parquet")).unwrap();
    let col = |n: &str| &table.iter().find(|c| c.0 == n).unwrap().1;
    assert_eq!(col("run"), &vec![0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]);
    assert_eq!(col("band_lo_hz")[..4], [1.0, 2.0, 4.0, 8.0]);
    let json_mean = v["runs"][1]["bands"][2]["mean_h1"].as_f64().unwrap();
    assert_eq!(col("mean_h1")[6], json_mean);
    let csv = std::fs::read_to_string(out.join("bands.csv")).unwrap();
    assert!(
        csv.starts_with("run,band_lo_hz,band_hi_hz,bins,mean_h1,lo,hi"),
        "{csv}"
    );
    assert_eq!(csv.lines().count(), 9);

    // Again without --force: refused, one line.
    let o = analyze(&["compare", p(&a), p(&same), "--out", p(&out)]);
    assert_fails(&o, "already exists (use --force to overwrite)");
    let o = analyze(&["compare", p(&a), p(&same), "--out", p(&out), "--force", "--json"]);
    assert!(o.status.success());
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["runs"][1]["label"], "run-same");

    // The 5 % gain: differs, exit 4 with --fail-on-difference, 0 without.
    let out = d.join("gain");
    let o = analyze(&[
        "compare",
        p(&a),
        p(&gained),
        "--out",
        p(&out),
        "--fail-on-difference",
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(4), "{stdout}");
    assert!(
        stdout.contains("DIFFERS") && stdout.contains("run-gain in "),
        "{stdout}"
    );
    let o = analyze(&["compare", p(&a), p(&gained), "--out", p(&out), "--force"]);
    assert_eq!(o.status.code(), Some(0));

    // With a simulation per run: the fit metrics side by side (a gain-0.9 "simulation" of
    // each: fit 100 (1 - 0.1 ||y|| / ||y - mean y||) = 90 % for a zero-mean output).
    let (sim_a, sim_same) = (d.join("a.sim.mcap"), d.join("same.sim.mcap"));
    common::fake_sim(&a, &sim_a, 0.9);
    common::fake_sim(&same, &sim_same, 0.9);
    let out = d.join("sim");
    let o = analyze(&[
        "compare",
        p(&a),
        p(&same),
        "--sim",
        p(&sim_a),
        "--sim",
        p(&sim_same),
        "--out",
        p(&out),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    for run in v["runs"].as_array().unwrap() {
        let fit = run["fit_metrics"]["fit_percent"].as_f64().unwrap();
        assert!((fit - 90.0).abs() < 0.5, "fit {fit}");
        let sim_bands = run["sim_band_mean_h1"].as_array().unwrap();
        let meas = run["bands"][2]["mean_h1"].as_f64().unwrap();
        assert!((sim_bands[2].as_f64().unwrap() / meas - 0.9).abs() < 1e-6);
    }
    let html = std::fs::read_to_string(out.join("compare.html")).unwrap();
    assert!(
        html.contains("Fit metrics") && html.contains("run-a: 9"),
        "fit side by side"
    );

    // A run cut off: compared as far as it goes, said on stderr and in the JSON, exit 3.
    let bytes = std::fs::read(&same).unwrap();
    let cut = d.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 4]).unwrap();
    let out = d.join("cut");
    let o = analyze(&["compare", p(&a), p(&cut), "--out", p(&out)]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "finished, but data was lost: {stderr}");
    assert!(
        stderr.starts_with(&format!("analyze: warning: {}: TRUNCATED", cut.display())),
        "{stderr}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    assert!(
        v["runs"][1]["integrity"][0]
            .as_str()
            .unwrap()
            .contains("TRUNCATED")
    );

    // One-line errors.
    let bad = d.join("bad");
    assert_fails(
        &analyze(&["compare", p(&a), "--out", p(&bad)]),
        "at least two runs, got 1",
    );
    assert_fails(
        &analyze(&["compare", p(&a), p(&same), "--sim", p(&a), "--out", p(&bad)]),
        "1 --sim given for 2 runs",
    );
    // A run with a gap: compare is not gated (one segmenting for every run), so the one
    // line says what helps, --resample, not the gate's flag.
    let gapped = d.join("gapped.mcap");
    common::copy_frames(&a, &gapped, &[], |i| !(20_000..20_100).contains(&i));
    let o = analyze(&["compare", p(&a), p(&gapped), "--out", p(&bad)]);
    assert_fails(&o, "analyze compare averages every segment: pass --resample");
    assert!(!String::from_utf8_lossy(&o.stderr).contains("drop --no-gate"));
    let slow = d.join("slow.mcap");
    write_run(&slow, "run-slow", 60.0, 203, 1.0, 500.0);
    assert_fails(
        &analyze(&["compare", p(&a), p(&slow), "--out", p(&bad)]),
        "give different frequency grids",
    );
    assert_fails(
        &analyze(&[
            "compare",
            p(&a),
            p(&same),
            "--out",
            p(&bad),
            "--bands",
            "1-2,400-600",
        ]),
        "band 400-600 Hz reaches above the Nyquist frequency 500 Hz",
    );
    assert_fails(
        &analyze(&[
            "compare",
            p(&a),
            p(&same),
            "--out",
            p(&bad),
            "--bands",
            "1.01-1.02",
        ]),
        "band 1.01-1.02 Hz holds no frequency bin",
    );
    assert!(!bad.exists(), "no output on an error");

    // The HTML in a real browser: the plots are drawn.
    screenshot_shows_plots(&d.join("gain").join("compare.html"), d);
}

fn screenshot_shows_plots(html: &Path, dir: &Path) {
    let common::Screenshot {
        blue,
        red,
        dark,
        total,
        ..
    } = common::screenshot(html, dir, 5200);
    // Both runs' curves (the reference blue, the other red) in four plots: one 2-px line
    // across a 900-px plot is ~1800 pixels of its colour; a page without plots has none.
    assert!(
        blue > 1500,
        "reference curves drawn: {blue} blue pixels of {total}"
    );
    assert!(
        red > 1500,
        "second run's curves drawn: {red} red pixels of {total}"
    );
    assert!(
        dark > total / 500,
        "text and axes drawn: {dark} dark pixels of {total}"
    );
}
