//! `analyze report` end to end: the files it writes, its tables read back, and the HTML opened
//! in a real browser (Debian's chromium, headless), whose screenshot must show the plots.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use std::path::Path;
use std::process::Command;

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// `analyze report RUN --sim SIM --tolerances TOL --out OUT`, ready for more arguments.
fn report_command(run: &Path, sim: &Path, tol: &Path, out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_analyze"));
    c.args([
        "report",
        p(run),
        "--sim",
        p(sim),
        "--tolerances",
        p(tol),
        "--out",
        p(out),
    ]);
    c
}

#[test]
fn report_files_tables_and_browser_rendering() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run.mcap");
    common::noisy_run(&run);
    let sim = dir.path().join("sim.mcap");
    common::fake_sim(&run, &sim, 1.1);
    let tol = dir.path().join("tol.toml");
    std::fs::write(&tol, "[tolerances]\nmax_frf_error = 0.2\nmin_fit_percent = 80\n").unwrap();
    let out = dir.path().join("report");
    let o = report_command(&run, &sim, &tol, &out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("verdict PASS"));

    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert_eq!(html.matches("<svg").count(), 6, "six inline plots");
    for needle in [
        "Acquisition health",
        "Analysis settings",
        "Provenance of the simulation",
        "Fit metrics",
        "PASS",
        "equivalent degrees of freedom",
        "analytic FRF parameters</th><td>the simulation's (",
    ] {
        assert!(html.contains(needle), "{needle}");
    }
    // gain 1.1: H1_sim = 1.1 H1_meas in every bin, so the FRF error is 0.1/1.1 = 0.0909
    assert!(html.contains("<td>0.0909</td>"), "FRF error shown");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("![") && md.contains("frf_magnitude.svg") && md.contains("| fit [%] |"),
        "{md}"
    );
    assert!(
        std::fs::read_to_string(out.join("psd.svg"))
            .unwrap()
            .starts_with("<svg")
    );
    let frf = datasets::table::read_parquet(&out.join("frf.parquet")).unwrap();
    assert_eq!(frf.height(), 2049);
    let m = datasets::table::read_parquet(&out.join("metrics.parquet")).unwrap();
    let err = m.column("frf_error").unwrap().f64().unwrap().get(0).unwrap();
    assert!((err - 0.1 / 1.1).abs() < 1e-9, "{err}");
    let csv = std::fs::read_to_string(out.join("spectra.csv")).unwrap();
    assert!(csv.starts_with("f_hz,psd_input,"), "{}", &csv[..60]);

    // A second report refuses to overwrite the first.
    let again = Command::new(env!("CARGO_BIN_EXE_analyze"))
        .args(["report", p(&run), "--out", p(&out)])
        .output()
        .unwrap();
    assert_eq!(again.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&again.stderr).contains("already exists"));

    // The browser: a screenshot of the page must show the plots' lines, not a blank page.
    let common::Screenshot {
        blue,
        red,
        dark,
        total,
        ..
    } = common::screenshot(&out.join("report.html"), dir.path(), 4200);
    assert!(
        blue > total / 200,
        "measured curves drawn: {blue} blue pixels of {total}"
    );
    assert!(
        red > total / 1000,
        "simulated curves drawn: {red} red pixels of {total}"
    );
    assert!(
        dark > total / 500,
        "text and axes drawn: {dark} dark pixels of {total}"
    );
}

#[test]
fn a_runs_events_are_drawn_on_the_traces_and_listed_in_a_table() {
    use datasets::{Event, EventKind, Level, Recording, TimeRange};
    let dir = tempfile::tempdir().unwrap();
    let plain = dir.path().join("plain.mcap");
    common::noisy_run(&plain);
    let cols = Recording::open(&plain)
        .unwrap()
        .read_columns("/rig/samples", TimeRange::ALL)
        .unwrap();
    let (t0, ns0) = (cols.device_time_s[0], cols.log_time_ns[0]);
    let at = |s: f64| ns0 + (s * 1e9) as u64;
    let mut events = Vec::new();
    // Two markers in the traces' first 10 s (one without a device time: placed by its host
    // time), a fault, and 250 limit crossings later on: more than the table lists.
    let mut m = Event::new(at(2.5), EventKind::Marker, Level::Info, "marker 1: valve opened");
    m.device_time_s = Some(t0 + 2.5);
    events.push(m);
    events.push(Event::new(
        at(6.0),
        EventKind::Marker,
        Level::Info,
        "marker 2: door shut",
    ));
    let mut f = Event::new(at(4.0), EventKind::Fault, Level::Warning, "CRC mismatch");
    f.device_time_s = Some(t0 + 4.0);
    events.push(f);
    for k in 0..250 {
        let s = 12.0 + 0.1 * k as f64;
        let mut e = Event::new(
            at(s),
            EventKind::Limit,
            Level::Warning,
            format!("frame_angle_rad WARN {k}"),
        );
        e.channel = Some("frame_angle_rad".into());
        e.value = Some(0.01);
        e.device_time_s = Some(t0 + s);
        events.push(e);
    }
    let run = dir.path().join("events.mcap");
    common::with_events(&plain, &run, &events);

    let report = |file: &Path, out: &Path| {
        let o = Command::new(env!("CARGO_BIN_EXE_analyze"))
            .args(["report", p(file), "--out", p(out)])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(out.join("report.html")).unwrap()
    };
    let out = dir.path().join("report");
    let html = report(&run, &out);

    for needle in [
        "<h2>Events (2 marker, 1 fault, 250 limit; time from the first frame)</h2>",
        "<tr><th>2.500 s</th><td>marker (info): marker 1: valve opened</td></tr>",
        "<tr><th>6.000 s</th><td>marker (info): marker 2: door shut</td></tr>",
        "limit (warning): frame_angle_rad WARN 196</td>",
        "53 more events not listed",
    ] {
        assert!(html.contains(needle), "{needle}");
    }
    assert!(!html.contains("WARN 197<"), "the table stops at 200");
    // On the traces: the markers' notes as SVG text, the kinds in the legend.
    let traces = std::fs::read_to_string(out.join("traces.svg")).unwrap();
    // (plotters writes a text element's content on a line of its own)
    for needle in [
        "marker 1: valve opened",
        "marker 2: door shut",
        "\nmarker\n",
        "\nlink fault\n",
    ] {
        assert!(traces.contains(needle), "{needle} in traces.svg");
    }
    assert!(
        !traces.contains("\nlimit crossing\n"),
        "the crossings are after the traces' 10 s"
    );

    // In the browser: the marker lines are there in their colour, and not without events.
    let shot = |html: &Path| common::screenshot(html, dir.path(), 4200);
    let with = shot(&out.join("report.html"));
    let plain_out = dir.path().join("plain-report");
    report(&plain, &plain_out);
    let without = shot(&plain_out.join("report.html"));
    assert!(
        with.purple > 200 && without.purple < with.purple / 10,
        "marker pixels: {} with events, {} without",
        with.purple,
        without.purple
    );
}

#[cfg(feature = "cli")] // `analysis::report::outputs`
#[test]
fn a_report_refuses_any_existing_output_and_says_it_is_on_a_cut_recording() {
    let dir = tempfile::tempdir().unwrap();
    let whole = Path::new(env!("CARGO_MANIFEST_DIR")).join("../datasets/examples/emulated-60s.mcap");
    let bytes = std::fs::read(whole).unwrap();
    let half = dir.path().join("half.mcap");
    std::fs::write(&half, &bytes[..bytes.len() / 2]).unwrap();
    let sim = dir.path().join("sim.mcap");
    common::fake_sim(&half, &sim, 1.0);
    let tol = dir.path().join("tol.toml");
    std::fs::write(&tol, "[tolerances]\nmin_fit_percent = 99\n").unwrap();
    let out = dir.path().join("report");
    let report = |extra: &[&str]| {
        report_command(&half, &sim, &tol, &out)
            .args(extra)
            .output()
            .unwrap()
    };
    let listing = || {
        let mut names: Vec<String> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        names
    };
    // One table of an earlier report, no report.html: refused, and nothing touched.
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("spectra.csv"), "earlier").unwrap();
    let o = report(&[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.ends_with(&format!(
            "analyze: {}: already exists (use --force to overwrite)\n",
            out.join("spectra.csv").display()
        )),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("spectra.csv")).unwrap(),
        "earlier"
    );
    assert_eq!(listing(), ["spectra.csv"]);

    // With --force every output is replaced, and no temporary file is left.
    let o = report(&["--force"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "finished, but data was lost: {stderr}");
    let note = format!("{}: TRUNCATED after ", half.display());
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with(&format!("analyze: warning: {note}")),
        "{stderr}"
    );
    assert!(
        String::from_utf8_lossy(&o.stdout).ends_with("; verdict PASS (on a TRUNCATED recording)\n"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let mut want = analysis::report::outputs(true);
    want.sort();
    assert_eq!(listing(), want);
    assert!(
        std::fs::read_to_string(out.join("spectra.csv"))
            .unwrap()
            .starts_with("f_hz,psd_input,")
    );
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    for needle in [
        format!("<p class=\"fail\">WARNING: {note}"),
        "Verdict: <span class=\"pass\">PASS (on a TRUNCATED recording)</span>".to_owned(),
        format!("<tr><th>integrity</th><td>{note}"),
    ] {
        assert!(html.contains(&needle), "{needle}");
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## Verdict: PASS (on a TRUNCATED recording)"), "{md}");
}

/// Without a simulation the measurement's own tolerance (`max_h1_random_error`) still judges:
/// its checks are in the verdict table, and a limit the run cannot meet fails the report.
#[test]
fn a_report_without_a_simulation_still_checks_the_random_error_of_h1() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run.mcap");
    common::noisy_run(&run);
    for (limit, code, verdict) in [("0.5", 0, "PASS"), ("1e-6", 4, "FAIL")] {
        let tol = dir.path().join(format!("tol-{verdict}.toml"));
        std::fs::write(
            &tol,
            format!("[tolerances]\nband_hz = \"5-9\"\nmin_coherence = 0.5\nmax_h1_random_error = {limit}\n"),
        )
        .unwrap();
        let out = dir.path().join(format!("report-{verdict}"));
        let o = Command::new(env!("CARGO_BIN_EXE_analyze"))
            .args(["report", p(&run), "--tolerances", p(&tol), "--out", p(&out)])
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(code),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let manifest: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
        assert_eq!(manifest["headline"]["verdict"], verdict);
        let html = std::fs::read_to_string(out.join("report.html")).unwrap();
        assert!(html.contains("|H1| random error 5-9 Hz") && html.contains("mean coherence 5-9 Hz"));
    }
}
