//! `analyze verify`: a report re-computed from its report.json and compared bit for bit; each
//! kind of tampering (an input, a setting, an output) caught and named. The hashes the
//! messages show are checked against coreutils' `sha256sum`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn example() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../datasets/examples")
}

fn analyze(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_analyze"))
        .current_dir(cwd)
        .args(args)
        .output()
        .unwrap()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn sha256sum(path: &Path) -> String {
    let o = Command::new("sha256sum").arg(path).output().unwrap();
    assert!(o.status.success());
    stdout(&o).split(' ').next().unwrap().to_owned()
}

/// A lab directory: `runs/run.mcap` (a copy of the example), `runs/sim.mcap` (its frame angle
/// times 1.01), `p.toml` (the example's truth), `tol.toml` (the example's tolerances), and
/// the report `rep` made there with relative paths. Returns the directory.
fn lab() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("runs")).unwrap();
    std::fs::copy(example().join("emulated-60s.mcap"), d.join("runs/run.mcap")).unwrap();
    common::fake_sim(&d.join("runs/run.mcap"), &d.join("runs/sim.mcap"), 1.01);
    std::fs::copy(example().join("truth.toml"), d.join("p.toml")).unwrap();
    std::fs::copy(example().join("tolerances.toml"), d.join("tol.toml")).unwrap();
    let o = analyze(
        d,
        &[
            "report",
            "runs/run.mcap",
            "--sim",
            "runs/sim.mcap",
            "--params",
            "p.toml",
            "--tolerances",
            "tol.toml",
            "--out",
            "rep",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout(&o).contains("verdict PASS"), "{}", stdout(&o));
    dir
}

/// `analyze verify DIR` from `cwd`: exit code and stdout.
fn verify(cwd: &Path, dir: &str) -> (Option<i32>, String) {
    let o = analyze(cwd, &["verify", dir]);
    (o.status.code(), stdout(&o))
}

fn not_verified(cwd: &Path, dir: &str) -> String {
    let (code, out) = verify(cwd, dir);
    assert_eq!(code, Some(4), "{out}");
    assert_eq!(out.lines().count(), 1, "{out}");
    assert!(out.starts_with("not verified: "), "{out}");
    out
}

fn edit(path: &Path, from: &str, to: &str) -> String {
    let old = std::fs::read_to_string(path).unwrap();
    assert!(old.contains(from), "{from:?} not in {}", path.display());
    std::fs::write(path, old.replacen(from, to, 1)).unwrap();
    old
}

#[test]
fn a_report_verifies_from_anywhere_and_moved_and_not_without_its_manifest() {
    let lab = lab();
    let d = lab.path();
    let outputs = std::fs::read_dir(d.join("rep")).unwrap().count();
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("rep/report.json")).unwrap()).unwrap();
    assert_eq!(
        manifest["inputs"]["recording"]["sha256"],
        sha256sum(&d.join("runs/run.mcap"))
    );
    assert_eq!(
        manifest["inputs"]["params"]["sha256"],
        sha256sum(&d.join("p.toml"))
    );
    assert_eq!(
        manifest["outputs"].as_array().unwrap().len(),
        outputs - 1,
        "every file but report.json"
    );
    for o in manifest["outputs"].as_array().unwrap() {
        let name = o["name"].as_str().unwrap();
        assert_eq!(o["sha256"], sha256sum(&d.join("rep").join(name)), "{name}");
    }
    assert_eq!(manifest["headline"]["verdict"], "PASS");

    let want = format!(
        "verified: {} files of rep reproduced bit for bit from runs/run.mcap (sha256 {})\n",
        outputs - 1,
        sha256sum(&d.join("runs/run.mcap"))
    );
    assert_eq!(verify(d, "rep"), (Some(0), want.clone()));
    // Made by another version that still reproduces every file: verified, with a note.
    let json = d.join("rep/report.json");
    let recorded = std::fs::read_to_string(&json).unwrap();
    let mut older = manifest.clone();
    older["versions"]["analyze"] = "0.0.9".into();
    std::fs::write(&json, serde_json::to_string_pretty(&older).unwrap()).unwrap();
    let now = env!("CARGO_PKG_VERSION");
    assert_eq!(
        verify(d, "rep"),
        (
            Some(0),
            format!("{want}note: the report was made with other versions (analyze 0.0.9 -> {now})\n")
        )
    );
    std::fs::write(&json, &recorded).unwrap();
    // From another working directory.
    let elsewhere = tempfile::tempdir().unwrap();
    let abs = d.join("rep");
    let (code, out) = verify(elsewhere.path(), abs.to_str().unwrap());
    assert_eq!(code, Some(0), "{out}");
    assert!(out.starts_with("verified: "), "{out}");
    // The report directory moved.
    let moved = elsewhere.path().join("moved");
    std::fs::rename(&abs, &moved).unwrap();
    let (code, out) = verify(elsewhere.path(), "moved");
    assert_eq!(code, Some(0), "{out}");
    assert!(
        out.contains("files of moved reproduced bit for bit from runs/run.mcap"),
        "{out}"
    );
    // Without its manifest: one line, exit 1.
    std::fs::remove_file(moved.join("report.json")).unwrap();
    let o = analyze(elsewhere.path(), &["verify", "moved"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("analyze: moved/report.json"), "{err}");
    // Not JSON: one line, exit 1.
    std::fs::write(moved.join("report.json"), "{").unwrap();
    let o = analyze(elsewhere.path(), &["verify", "moved"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("not a report manifest") && err.lines().count() == 1,
        "{err}"
    );
}

#[test]
fn a_changed_recording_parameter_or_tolerance_file_is_named() {
    let lab = lab();
    let d = lab.path();
    // One byte of the recording, in the middle.
    let run = d.join("runs/run.mcap");
    let before = sha256sum(&run);
    let mut bytes = std::fs::read(&run).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x01;
    std::fs::write(&run, &bytes).unwrap();
    let after = sha256sum(&run);
    assert_eq!(
        not_verified(d, "rep"),
        format!(
            "not verified: recording runs/run.mcap changed (sha256 recorded {}…, now {}…)\n",
            &before[..8],
            &after[..8]
        )
    );
    bytes[mid] ^= 0x01;
    std::fs::write(&run, &bytes).unwrap();
    assert_eq!(verify(d, "rep").0, Some(0), "restored");

    // The parameter file: the line that changed, now and as recorded.
    let old = edit(
        &d.join("p.toml"),
        "k_n_m_per_rad = 401.76",
        "k_n_m_per_rad = 401.77",
    );
    let out = not_verified(d, "rep");
    assert!(
        out.starts_with("not verified: parameter file p.toml changed (sha256 recorded "),
        "{out}"
    );
    assert!(
        out.contains(": line 5: now `k_n_m_per_rad = 401.77`, recorded `k_n_m_per_rad = 401.76`"),
        "{out}"
    );
    std::fs::write(d.join("p.toml"), old).unwrap();

    // The tolerance file.
    edit(
        &d.join("tol.toml"),
        "min_fit_percent = 85.0",
        "min_fit_percent = 99.5",
    );
    let out = not_verified(d, "rep");
    assert!(
        out.starts_with("not verified: tolerance file tol.toml changed (sha256 recorded "),
        "{out}"
    );
    assert!(out.contains("min_fit_percent = 99.5"), "{out}");

    // The simulation gone (checked before the tolerance file).
    std::fs::remove_file(d.join("runs/sim.mcap")).unwrap();
    assert_eq!(
        not_verified(d, "rep"),
        format!(
            "not verified: simulation runs/sim.mcap is missing (looked for {})\n",
            d.join("runs/sim.mcap").display()
        )
    );
}

#[test]
fn an_edited_setting_table_or_page_is_named() {
    let lab = lab();
    let d = lab.path();
    let rep = d.join("rep");
    let json = rep.join("report.json");
    let recorded = std::fs::read_to_string(&json).unwrap();

    // A setting: the re-computation differs from every file; the Markdown's settings line first.
    let mut m: serde_json::Value = serde_json::from_str(&recorded).unwrap();
    assert_eq!(
        m["settings"]["nperseg"],
        serde_json::Value::Null,
        "the default was used"
    );
    m["settings"]["nperseg"] = 2048.into();
    std::fs::write(&json, serde_json::to_string_pretty(&m).unwrap()).unwrap();
    let out = not_verified(d, "rep");
    assert!(
        out.starts_with("not verified: re-computed report.md differs from the report's: line "),
        "{out}"
    );
    // The first line that differs: the gate's account of the segments in the health section
    // (another nperseg lays other segments), above the fit metrics and the settings.
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    let line = 1 + md
        .lines()
        .position(|l| l.starts_with("| integrity-gated averaging |"))
        .unwrap();
    assert!(
        out.contains(&format!(
            ": line {line}: the file has `…y-gated averaging | segments: "
        )),
        "{out}"
    );
    assert_eq!(out.matches("y-gated averaging | segments: ").count(), 2, "{out}");
    // The same by another version: the message says the versions differ.
    m["versions"]["analyze"] = "0.0.9".into();
    std::fs::write(&json, serde_json::to_string_pretty(&m).unwrap()).unwrap();
    let out = not_verified(d, "rep");
    let now = env!("CARGO_PKG_VERSION");
    assert!(
        out.ends_with(&format!(" (the versions differ: analyze 0.0.9 -> {now})\n")),
        "{out}"
    );
    std::fs::write(&json, &recorded).unwrap();

    // A value of a table: its row, column and both values.
    let csv = std::fs::read_to_string(rep.join("frf.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0].split(',').nth(1), Some("h1_abs"));
    let row: Vec<&str> = lines[11].split(',').collect();
    let (f, h1) = (row[0], row[1]);
    let tampered = csv.replacen(
        &lines[11].to_string(),
        &format!("{f},0.5,{}", row[2..].join(",")),
        1,
    );
    std::fs::write(rep.join("frf.csv"), &tampered).unwrap();
    let out = not_verified(d, "rep");
    let now = &sha256sum(&rep.join("frf.csv"))[..8];
    assert!(
        out.starts_with("not verified: frf.csv was changed after the report was made (sha256 recorded "),
        "{out}"
    );
    assert!(
        out.ends_with(&format!(
            ", now {now}…): row 11 (line 12, f_hz = {f}), column h1_abs: the file has 0.5, re-computed {h1}\n"
        )),
        "{out}"
    );
    std::fs::write(rep.join("frf.csv"), &csv).unwrap();

    // What report.json states beside the files: each edit named by its place, the files all
    // reproduced (the parameter file's recorded text, the recording's absolute path, the
    // verdict).
    let m: serde_json::Value = serde_json::from_str(&recorded).unwrap();
    let text = m["inputs"]["params"]["text"].as_str().unwrap().to_owned();
    for (place, value, named) in [
        (
            &["inputs", "params", "text"][..],
            serde_json::Value::from(format!("{text}# edited\n")),
            "report.json's inputs.params.text is ",
        ),
        (
            &["inputs", "recording", "absolute"][..],
            "/elsewhere/run.mcap".into(),
            "report.json's inputs.recording.absolute is \"/elsewhere/run.mcap\", re-computed ",
        ),
        (
            &["headline", "verdict"][..],
            "FAIL".into(),
            "report.json's headline.verdict is \"FAIL\", re-computed \"PASS\"",
        ),
    ] {
        let mut e = m.clone();
        let mut at = &mut e;
        for k in place {
            at = &mut at[*k];
        }
        *at = value;
        std::fs::write(&json, serde_json::to_string_pretty(&e).unwrap()).unwrap();
        let out = not_verified(d, "rep");
        assert!(
            out.starts_with(&format!("not verified: {named}")),
            "{place:?}: {out}"
        );
    }
    std::fs::write(&json, &recorded).unwrap();

    // The page.
    edit(
        &rep.join("report.html"),
        "<h2>Verdict: <span class=\"pass\">PASS",
        "<h2>Verdict: <span class=\"pass\">PAS5",
    );
    let out = not_verified(d, "rep");
    assert!(
        out.starts_with("not verified: report.html was changed after the report was made (sha256 recorded "),
        "{out}"
    );
    assert!(out.contains("PAS5") && out.contains(": line "), "{out}");
}

#[test]
fn a_report_of_a_cut_recording_verifies_from_another_directory() {
    // Its warning names the recording as given (relative), wherever verify opens it from.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bytes = std::fs::read(example().join("emulated-60s.mcap")).unwrap();
    std::fs::write(d.join("half.mcap"), &bytes[..bytes.len() / 2]).unwrap();
    let o = analyze(d, &["report", "half.mcap", "--out", "rep"]);
    assert_eq!(o.status.code(), Some(3), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(d.join("rep/report.html")).unwrap();
    assert!(html.contains("WARNING: half.mcap: TRUNCATED after "));
    let elsewhere = tempfile::tempdir().unwrap();
    let (code, out) = verify(elsewhere.path(), d.join("rep").to_str().unwrap());
    assert_eq!(code, Some(0), "{out}");
    assert!(out.contains("reproduced bit for bit from half.mcap"), "{out}");

    // A byte of a Parquet table flipped: named, with the hashes.
    let table = d.join("rep/spectra.parquet");
    let mut t = std::fs::read(&table).unwrap();
    let at = t.len() / 2;
    t[at] ^= 0xff;
    std::fs::write(&table, &t).unwrap();
    let out = not_verified(d, "rep");
    assert!(
        out.starts_with(
            "not verified: spectra.parquet was changed after the report was made (sha256 recorded "
        ),
        "{out}"
    );
}
