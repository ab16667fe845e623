//! `analyze report --batch`: a directory of runs, simulations paired by their provenance, an
//! unreadable file; the index's verdicts and links, the exit code, and `analyze verify` on a
//! report the batch wrote.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn analyze(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_analyze"))
        .args(args)
        .output()
        .unwrap()
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// A 20 s synthetic run with its own seed: run id `synth-SEED`.
fn run(path: &Path, seed: u64) {
    datasets::synth::write_synth(
        path,
        &datasets::synth::SynthSpec {
            seconds: 20.0,
            seed,
            frame_noise_std_rad: 1e-4,
            start_time_ns: 1_767_225_600_000_000_000 + seed * 3_600_000_000_000,
            ..Default::default()
        },
        false,
    )
    .unwrap();
}

/// The cells of the index.csv line of `run`.
fn csv_row(csv: &str, run: &str) -> Vec<String> {
    let line = csv
        .lines()
        .find(|l| l.starts_with(&format!("{run},")))
        .unwrap_or_else(|| panic!("{run} not in {csv}"));
    line.split(',').map(str::to_owned).collect()
}

#[test]
fn a_batch_reports_every_run_pairs_simulations_and_indexes_the_verdicts() {
    let dir = tempfile::tempdir().unwrap();
    let runs = dir.path().join("runs");
    std::fs::create_dir_all(runs.join("day2")).unwrap();
    run(&runs.join("a.mcap"), 1);
    run(&runs.join("day2/b.mcap"), 2);
    run(&runs.join("c.mcap"), 3);
    // b's simulation is close (PASS), c's is twice the response (FAIL); a has none.
    common::fake_sim(&runs.join("day2/b.mcap"), &runs.join("day2/b-sim.mcap"), 1.01);
    common::fake_sim(&runs.join("c.mcap"), &runs.join("c-sim.mcap"), 2.0);
    std::fs::write(runs.join("broken.mcap"), b"not a recording at all").unwrap();
    let tol = dir.path().join("tol.toml");
    std::fs::write(&tol, "[tolerances]\nmin_fit_percent = 80\n").unwrap();
    let out = dir.path().join("out");
    let batch = |extra: &[&str]| {
        let mut args = vec![
            "report",
            "--batch",
            p(&runs),
            "--out",
            p(&out),
            "--tolerances",
            p(&tol),
        ];
        args.extend(extra);
        analyze(&args)
    };

    let o = batch(&[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "a report errored: {stderr}");
    assert_eq!(
        String::from_utf8_lossy(&o.stdout),
        format!(
            "4 reports, 1 pass, 1 fail, 1 errors, written to {}\n",
            out.join("index.html").display()
        )
    );
    assert_eq!(
        stderr.lines().next().unwrap(),
        format!(
            "analyze: {}: not an MCAP file (no MCAP magic at the start)",
            runs.join("broken.mcap").display()
        )
    );

    let csv = std::fs::read_to_string(out.join("index.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "{csv}");
    assert!(csv.starts_with("run,verdict,run_id,start_time_utc,duration_s,simulation,report,note\n"));
    let a = csv_row(&csv, "a.mcap");
    assert_eq!(
        a[1..4],
        ["no simulation", "synth-1", "2026-01-01T01:00:00.000000000Z"],
        "{a:?}"
    );
    // 20 s at 1 kHz: 20000 frames, the last 19.999 s after the first.
    assert_eq!(a[4], "19.999");
    assert_eq!(a[5..7], ["", "a/report.html"]);
    let b = csv_row(&csv, "day2/b.mcap");
    assert_eq!(b[1..3], ["PASS", "synth-2"]);
    assert_eq!(b[5..7], ["day2/b-sim.mcap", "day2/b/report.html"]);
    let c = csv_row(&csv, "c.mcap");
    assert_eq!(c[1..3], ["FAIL", "synth-3"]);
    assert_eq!(c[5], "c-sim.mcap");
    let broken = csv_row(&csv, "broken.mcap");
    assert_eq!(broken[1], "ERROR");
    assert!(!broken[7].is_empty(), "the error is shown: {broken:?}");

    // The index links each report, relative to itself; each link resolves to a file.
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    let links: Vec<&str> = html
        .split("<a href=\"")
        .skip(1)
        .map(|s| s.split('"').next().unwrap())
        .collect();
    assert_eq!(links, ["a/report.html", "c/report.html", "day2/b/report.html"]);
    for l in &links {
        assert!(out.join(l).is_file(), "{l}");
    }
    for verdict in [
        "<td class=\"PASS\">PASS</td>",
        "<td class=\"FAIL\">FAIL</td>",
        "<td class=\"ERROR\">ERROR</td>",
    ] {
        assert_eq!(html.matches(verdict).count(), 1, "{verdict}");
    }
    // Every file of `analyze report`, report.json included.
    let mut names: Vec<String> = std::fs::read_dir(out.join("day2/b"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    let mut want = analysis::report::outputs(true);
    want.sort();
    assert_eq!(names, want);

    // A report the batch wrote verifies.
    let o = analyze(&["verify", p(&out.join("day2/b"))]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stdout));
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("verified: "));

    // Again: the index exists; with --force and no broken file, a failed verdict is exit 4.
    let o = batch(&[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("index.csv: already exists (use --force"));
    std::fs::remove_file(runs.join("broken.mcap")).unwrap();
    // A second simulation of b: which one is meant is not known, and the index says so.
    common::fake_sim(&runs.join("day2/b.mcap"), &runs.join("b-sim2.mcap"), 1.02);
    let o = batch(&["--force"]);
    assert_eq!(o.status.code(), Some(4), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("3 reports, 0 pass, 1 fail, 0 errors"));
    let csv = std::fs::read_to_string(out.join("index.csv")).unwrap();
    let b = csv_row(&csv, "day2/b.mcap");
    assert_eq!(b[1], "no simulation");
    assert_eq!(b[5], "");
    // The note holds a comma: quoted, as CSV quotes.
    assert!(
        csv.contains(",\"no simulation: b-sim2.mcap, day2/b-sim.mcap simulate it (ambiguous)\"\n"),
        "{csv}"
    );
}

#[test]
fn batch_refuses_a_file_or_a_simulation_beside_it() {
    for args in [
        &["report", "--batch", "runs", "run.mcap", "--out", "o"][..],
        &["report", "--batch", "runs", "--sim", "s.mcap", "--out", "o"][..],
    ] {
        let o = analyze(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.starts_with("error: the argument '--batch <DIR>' cannot be used with"),
            "{err}"
        );
    }
    let o = analyze(&["report", "--out", "o"]);
    assert_eq!(o.status.code(), Some(2));
}
