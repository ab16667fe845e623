//! `acquire --until-confident` across real processes: the emulated rig, over several seeds
//! at once, runs until the measured |H1| is as precise as the tolerances ask, then stops
//! itself. (a) each run stops, cleanly, with an `auto_stop` event in its file; (b) `replay` +
//! `analyze report` on the stopped run PASS the same tolerances, with the meter's random
//! error; (c) the time predicted after the first 10 s of data is within ±30 % of the data the
//! run needed. `--max-duration` first: exit 4 and the errors reached.
//!
//! The rig: the emulator's 1-15 Hz excitation with the frame angle's sensor noise raised to
//! 3e-4 rad, so that the coherence over 2-14 Hz is about 0.89 and a 5 % random error of |H1|
//! takes some 30 s of data at the meter's 2048-sample segments (real time: the emulator
//! streams at its rate).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use tests::{ok, p, run};

const TOLERANCES: &str =
    "[tolerances]\nband_hz = \"2-14\"\nmin_coherence = 0.5\nmax_h1_random_error = 0.05\n";
const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("{e}: {text}"))
}

/// One run of seed `seed` until confident (at most 120 s): its file and its `--json` report.
fn until_confident(dir: &Path, tol: &Path, seed: u64) -> (PathBuf, serde_json::Value) {
    let out = dir.join(format!("seed{seed}.mcap"));
    let seed_s = seed.to_string();
    let stdout = ok(
        "acquire",
        &[
            "--emulate",
            "--seed",
            &seed_s,
            "--angle-noise",
            "3e-4",
            "--until-confident",
            "--tolerances",
            p(tol),
            "--max-duration",
            "120s",
            "--json",
            "--quiet",
            "--out",
            p(&out),
        ],
    );
    (out, json(&stdout))
}

#[test]
fn runs_stop_when_confident_pass_their_report_and_were_predicted_after_10_s() {
    let dir = tempfile::tempdir().unwrap();
    let tol = dir.path().join("tolerances.toml");
    std::fs::write(&tol, TOLERANCES).unwrap();
    // The seeds in parallel: each run takes its real time.
    let runs: Vec<(u64, PathBuf, serde_json::Value)> = std::thread::scope(|s| {
        let handles: Vec<_> = SEEDS
            .iter()
            .map(|&seed| {
                let (d, t) = (dir.path(), &tol);
                std::thread::Builder::new()
                    .name(format!("seed-{seed}"))
                    .spawn_scoped(s, move || {
                        let (f, v) = until_confident(d, t, seed);
                        (seed, f, v)
                    })
                    .unwrap()
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let mut table = String::new();
    let mut misses = Vec::new();
    for (seed, file, v) in &runs {
        let c = &v["confidence"];
        // (a) It stopped itself, confident, well before --max-duration, and said so in the file.
        assert_eq!(c["met"], true, "seed {seed}: {v}");
        assert_eq!(c["stopped_itself"], true, "seed {seed}: {v}");
        let needed = c["met_at"]["data_s"].as_f64().unwrap();
        let recorded = v["health"]["duration_s"].as_f64().unwrap();
        assert!(
            recorded < 100.0 && recorded >= needed - 1.0,
            "seed {seed}: {recorded} s recorded, met at {needed} s"
        );
        let rec = datasets::Recording::open(file).unwrap();
        let events = rec.events().unwrap();
        let stop = events
            .iter()
            .find(|e| e.kind == datasets::EventKind::AutoStop)
            .unwrap_or_else(|| panic!("seed {seed}: no auto_stop event in {events:?}"));
        assert!(stop.text.starts_with("confident: 2-14 Hz"), "{}", stop.text);
        let meter_error = c["met_at"]["bands"][0]["error"].as_f64().unwrap();
        assert!(meter_error <= 0.05, "seed {seed}: {meter_error}");
        let nperseg = c["nperseg"].as_u64().unwrap().to_string();
        // (b) The stopped run's report passes the same tolerances, at the meter's segmenting.
        let sim = file.with_extension("sim.mcap");
        ok("replay", &[p(file), "--out", p(&sim)]);
        let report_dir = file.with_extension("report");
        let out = run(
            "analyze",
            &[
                "report",
                p(file),
                "--sim",
                p(&sim),
                "--tolerances",
                p(&tol),
                "--nperseg",
                &nperseg,
                "--out",
                p(&report_dir),
            ],
        );
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success() && text.contains("verdict PASS"),
            "seed {seed}: {text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let metrics = json(&ok(
            "analyze",
            &[
                "metrics",
                p(file),
                "--sim",
                p(&sim),
                "--tolerances",
                p(&tol),
                "--nperseg",
                &nperseg,
                "--json",
            ],
        ));
        let check = metrics["checks"]
            .as_array()
            .unwrap()
            .iter()
            .find(|k| k["name"] == "|H1| random error 2-14 Hz")
            .unwrap_or_else(|| panic!("no random-error check in {metrics}"));
        let report_error = check["value"].as_f64().unwrap();
        assert_eq!(check["pass"], true, "seed {seed}: {check}");
        // The report's file runs a moment past the meter's decision: a few more averages.
        assert!(
            (report_error / meter_error - 1.0).abs() < 0.05,
            "seed {seed}: report {report_error}, meter {meter_error}"
        );
        // (c) The prediction after 10 s against the data the run took.
        let at10 = &c["predicted_after_10s"];
        let predicted = at10["needed_s"].as_f64().unwrap();
        let ratio = predicted / needed;
        table += &format!(
            "seed {seed}: predicted {predicted:.1} s after {:.1} s, needed {needed:.1} s ({:+.0} %); ε meter {:.4}, report {:.4}\n",
            at10["data_s"].as_f64().unwrap(),
            100.0 * (ratio - 1.0),
            meter_error,
            report_error
        );
        if (ratio - 1.0).abs() > 0.3 {
            misses.push(*seed);
        }
    }
    eprint!("{table}");
    assert!(
        misses.is_empty(),
        "predictions off by more than 30 % for seeds {misses:?}:\n{table}"
    );
}

#[test]
fn max_duration_first_is_exit_4_with_the_errors_reached() {
    let dir = tempfile::tempdir().unwrap();
    let tol = dir.path().join("tolerances.toml");
    std::fs::write(&tol, TOLERANCES).unwrap();
    let out = dir.path().join("short.mcap");
    let r = run(
        "acquire",
        &[
            "--emulate",
            "--angle-noise",
            "3e-4",
            "--until-confident",
            "--tolerances",
            p(&tol),
            "--max-duration",
            "6s",
            "--quiet",
            "--out",
            p(&out),
        ],
    );
    let text = String::from_utf8_lossy(&r.stdout);
    assert_eq!(
        r.status.code(),
        Some(4),
        "{text}{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(
        text.contains("tolerances NOT met (--max-duration 6 s came first)")
            && text.contains("2-14 Hz: |H1| random error")
            && text.contains("> 5.0%"),
        "{text}"
    );
    // The file is finished all the same, without an auto_stop.
    let rec = datasets::Recording::open(&out).unwrap();
    assert!(
        rec.events()
            .unwrap()
            .iter()
            .all(|e| e.kind != datasets::EventKind::AutoStop)
    );
    // A tolerance file without the random-error key: nothing to wait for, said before the run.
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../datasets/examples/tolerances.toml");
    let r = run(
        "acquire",
        &[
            "--emulate",
            "--until-confident",
            "--tolerances",
            p(&example),
            "--quiet",
            "--out",
            p(&dir.path().join("x.mcap")),
        ],
    );
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no max_h1_random_error: nothing for --until-confident to wait for"),
        "{err}"
    );
    assert!(!dir.path().join("x.mcap").exists());
}
