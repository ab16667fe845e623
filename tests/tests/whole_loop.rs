//! The whole loop across real processes: the emulated rig over a pty -> `acquire` -> MCAP ->
//! `replay` -> `analyze report`, checked against the analytic FRF and the report's verdict;
//! replays byte for byte reproducible (read back by the independent python `mcap` reader);
//! and `replay calibrate` finding an emulated rig's truth.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::Command;

use tests::{ok, p, run};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn tolerances() -> PathBuf {
    workspace().join("datasets/examples/tolerances.toml")
}

fn record(dir: &Path, name: &str, secs: u32, truth: Option<&Path>) -> PathBuf {
    let out = dir.join(format!("{name}.mcap"));
    let duration = format!("{secs}s");
    let mut args = vec!["--emulate", "--duration", &duration, "--quiet", "--out", p(&out)];
    if let Some(t) = truth {
        args.extend(["--truth", p(t)]);
    }
    ok("acquire", &args);
    out
}

/// `analyze report RUN --sim SIM [--params P] --tolerances (the example's) --out DIR`.
fn report(run_file: &Path, sim: &Path, params: Option<&Path>, dir: &Path) -> std::process::Output {
    let mut args = vec!["report", p(run_file), "--sim", p(sim)];
    if let Some(f) = params {
        args.extend(["--params", p(f)]);
    }
    let tol = tolerances();
    args.extend(["--tolerances", p(&tol), "--out", p(dir)]);
    run("analyze", &args)
}

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap()
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

/// Bins of 1-15 Hz with coherence >= 0.95: relative |H1| error to the analytic FRF (mean),
/// and the share of them whose 95 % band holds the analytic value.
fn agreement(frf: &serde_json::Value) -> (usize, f64, f64) {
    let (f, h, a, c) = (
        floats(&frf["f_hz"]),
        floats(&frf["h1_abs"]),
        floats(&frf["analytic_abs"]),
        floats(&frf["coherence"]),
    );
    let (lo, hi) = (floats(&frf["h1_abs_lo"]), floats(&frf["h1_abs_hi"]));
    let bins: Vec<usize> = (0..f.len())
        .filter(|&i| (1.0..=15.0).contains(&f[i]) && c[i] >= 0.95)
        .collect();
    let err = bins.iter().map(|&i| (h[i] - a[i]).abs() / a[i]).sum::<f64>() / bins.len() as f64;
    let inside = bins.iter().filter(|&&i| a[i] >= lo[i] && a[i] <= hi[i]).count() as f64 / bins.len() as f64;
    (bins.len(), err, inside)
}

#[test]
fn the_nominal_rig_matches_the_analytic_frf_and_passes_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let run_file = record(dir.path(), "nominal", 30, None);
    let sim = dir.path().join("nominal.sim.mcap");
    ok("replay", &[p(&run_file), "--out", p(&sim)]);
    // Measured transmission against the linearized model's, over the coherent band.
    let frf = json(&ok("analyze", &["frf", p(&run_file), "--json"]));
    let (bins, err, inside) = agreement(&frf);
    assert!(bins >= 20, "{bins} coherent bins");
    assert!(err < 0.02, "mean |H1| error to the analytic FRF {err}");
    assert!(
        inside >= 0.8,
        "the analytic FRF inside the 95 % band in {inside} of the bins"
    );
    // The report: written, and the verdict PASS (exit 0).
    let dir_r = dir.path().join("report");
    let out = report(&run_file, &sim, None, &dir_r);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("verdict PASS"));
    let md = std::fs::read_to_string(dir_r.join("report.md")).unwrap();
    assert!(md.contains("PASS") && !md.contains("FAIL"), "{md}");
    assert!(dir_r.join("report.html").exists());
}

#[test]
fn a_rig_off_nominal_fails_the_report_and_calibration_mends_it() {
    let dir = tempfile::tempdir().unwrap();
    let truth = workspace().join("datasets/examples/truth.toml");
    let run_file = record(dir.path(), "off", 30, Some(&truth));
    let sim = dir.path().join("off.sim.mcap");
    ok("replay", &[p(&run_file), "--out", p(&sim)]);
    let frf = json(&ok("analyze", &["frf", p(&run_file), "--json"]));
    let (_, err, inside) = agreement(&frf);
    assert!(
        err > 0.05 && inside < 0.2,
        "the nominal model must not fit this rig: {err} {inside}"
    );
    let out = report(&run_file, &sim, None, &dir.path().join("report"));
    assert_eq!(out.status.code(), Some(4), "checks failed: exit 4");
    assert!(String::from_utf8_lossy(&out.stdout).contains("verdict FAIL"));
    // Calibrated, replayed with the estimates, reported again: PASS.
    let params = dir.path().join("calibrated.toml");
    ok("replay", &["calibrate", p(&run_file), "--out", p(&params)]);
    let sim2 = dir.path().join("off.calibrated.sim.mcap");
    ok(
        "replay",
        &[p(&run_file), "--params", p(&params), "--out", p(&sim2)],
    );
    let out = report(&run_file, &sim2, Some(&params), &dir.path().join("report2"));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("verdict PASS"));
}

#[test]
fn calibration_recovers_the_truth_within_2_percent_from_a_two_minute_run() {
    let dir = tempfile::tempdir().unwrap();
    let truth = workspace().join("datasets/examples/truth.toml");
    let run_file = record(dir.path(), "two-minutes", 120, Some(&truth));
    for extra in [&[][..], &["--band", "1-15Hz"][..]] {
        let mut args = vec!["calibrate", p(&run_file), "--json"];
        args.extend(extra);
        let v = json(&ok("replay", &args));
        for e in v["estimates"].as_array().unwrap() {
            let (value, want) = (e["value"].as_f64().unwrap(), e["truth"].as_f64().unwrap());
            let err = (value - want) / want;
            assert!(
                err.abs() < 0.02,
                "{extra:?} {}: {value} vs truth {want} ({:+.2} %)",
                e["param"],
                err * 100.0
            );
        }
        assert!(v["fit_after_pct"].as_f64().unwrap() > v["fit_before_pct"].as_f64().unwrap());
    }
}

#[test]
fn two_replays_are_byte_identical_with_the_same_output_hash() {
    let dir = tempfile::tempdir().unwrap();
    let run_file = record(dir.path(), "repro", 10, None);
    let (a, b) = (dir.path().join("a.sim.mcap"), dir.path().join("b.sim.mcap"));
    ok("replay", &[p(&run_file), "--out", p(&a)]);
    ok("replay", &[p(&run_file), "--out", p(&b)]);
    // Read back by the independent reader: every /sim/ message's bytes, and the provenance.
    let script = r#"
import sys, hashlib
from mcap.reader import make_reader
def digest(path):
    r = make_reader(open(path, "rb"))
    h = hashlib.sha256(); n = 0
    for schema, channel, message in r.iter_messages():
        if channel.topic.startswith("/sim/"):
            h.update(message.data); h.update(message.log_time.to_bytes(8, "little")); n += 1
    prov = {m.name: dict(m.metadata) for m in r.iter_metadata()}.get("provenance", {})
    return h.hexdigest(), n, prov.get("output_sha256"), prov.get("input_sha256")
a, b = digest(sys.argv[1]), digest(sys.argv[2])
print(a[1], a[0] == b[0], a[2] == b[2] and a[2] is not None, a[3] == b[3] and a[3] is not None)
"#;
    let out = Command::new("python3")
        .args(["-c", script, p(&a), p(&b)])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python mcap: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let fields: Vec<&str> = text.split_whitespace().collect();
    assert_eq!(fields[1..], ["True", "True", "True"], "{text}");
    assert!(fields[0].parse::<u64>().unwrap() >= 9_000, "{text}");
}

#[test]
fn the_example_recording_is_what_the_readme_says() {
    let example = workspace().join("datasets/examples/emulated-60s.mcap");
    assert!(
        std::fs::metadata(&example).unwrap().len() < 4_000_000,
        "a few MB at most"
    );
    let v = json(&ok("replay", &["calibrate", p(&example), "--json"]));
    for e in v["estimates"].as_array().unwrap() {
        let (value, want) = (e["value"].as_f64().unwrap(), e["truth"].as_f64().unwrap());
        assert!(
            ((value - want) / want).abs() < 0.02,
            "{}: {value} vs {want}",
            e["param"]
        );
    }
}
