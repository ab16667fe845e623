//! The catalog at lab scale: `datasets list` over 10 000 generated recordings, its `--sql`
//! questions against answers the generator knows, and the summary-only read of each file held
//! to the full open on complete, cut-off, recovered, damaged and garbage files.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;
#[path = "common/lab.rs"]
mod lab;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use datasets::CatalogEntry;
use lab::{DEC_1_NS, Fate, LabRun};

fn datasets(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_datasets"))
        .args(args)
        .output()
        .expect("datasets runs")
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

fn ok_json(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The question of the issue.
const TANDEM_QUESTION: &str = "SELECT path, duration_s FROM runs WHERE profile = 'tandem' AND duration_s > 60 \
     AND gaps = 0 AND start_utc >= '2026-12-01'";

/// What the catalog should say of a run, from the generator's plan alone.
fn readable(r: &LabRun) -> bool {
    matches!(r.fate, Fate::Complete | Fate::CutInSummary)
}

#[test]
fn ten_thousand_recordings_listed_once_each_and_asked_in_sql() {
    // In memory where there is a tmpfs: the writer syncs every file it finishes, and 10 000
    // syncs on a disk take most of the test's time.
    let shm = Path::new("/dev/shm");
    let dir = if shm.is_dir() {
        tempfile::tempdir_in(shm).unwrap()
    } else {
        tempfile::tempdir().unwrap()
    };
    let root = dir.path().join("lab");
    let runs = lab::plan(&root, 10_000);
    lab::write_all(&runs);
    std::fs::write(root.join("notes.txt"), "not a recording").unwrap();

    // Every file once, in path order, with the state its fate gives.
    let listed = ok_json(&datasets(&["list", p(&root), "--json"]));
    let listed = listed.as_array().unwrap();
    assert_eq!(listed.len(), runs.len());
    let by_path: BTreeMap<PathBuf, &serde_json::Value> = listed
        .iter()
        .map(|e| (PathBuf::from(e["path"].as_str().unwrap()), e))
        .collect();
    assert_eq!(by_path.len(), runs.len(), "no path twice");
    let paths: Vec<&str> = listed.iter().map(|e| e["path"].as_str().unwrap()).collect();
    assert!(paths.windows(2).all(|w| w[0] < w[1]), "sorted by path");
    let mut profiles: BTreeMap<String, usize> = BTreeMap::new();
    let mut kinds: BTreeMap<String, usize> = BTreeMap::new();
    for r in &runs {
        let e = by_path[&r.path];
        let state = e["state"].as_str().unwrap();
        match r.fate {
            Fate::Complete => assert_eq!(state, "complete", "{}", r.path.display()),
            Fate::CutInSummary | Fate::CutAfterHeader => assert_eq!(state, "truncated"),
            Fate::Garbage => assert!(state.starts_with("error: ") && state.contains("not an MCAP file")),
        }
        if readable(r) {
            assert_eq!(e["duration_s"], r.duration_s as f64, "{}", r.path.display());
            assert_eq!(e["gaps"], r.gaps);
            assert_eq!(e["frames"], 5);
            assert_eq!(e["model"], r.model());
            assert_eq!(e["operator"], r.operator);
            assert_eq!(e["start_utc"], datasets::utc_rfc3339(r.start_ns));
        }
        *profiles
            .entry(e["profile"].as_str().unwrap().to_owned())
            .or_default() += 1;
        *kinds.entry(e["kind"].as_str().unwrap().to_owned()).or_default() += 1;
    }
    // Counts per profile and kind, from the plan.
    let mut want_profiles: BTreeMap<String, usize> = BTreeMap::new();
    let mut want_kinds: BTreeMap<String, usize> = BTreeMap::new();
    for r in &runs {
        let profile = if readable(r) { r.profile } else { "" };
        *want_profiles.entry(profile.to_owned()).or_default() += 1;
        let kind = match r.fate {
            Fate::Garbage => "",
            Fate::CutAfterHeader => "recording",
            _ if r.simulation => "simulation",
            _ => "recording",
        };
        *want_kinds.entry(kind.to_owned()).or_default() += 1;
    }
    assert_eq!(profiles, want_profiles);
    assert_eq!(kinds, want_kinds);
    assert_eq!(
        want_kinds["simulation"], 250,
        "every 40th run, none of them spoilt"
    );

    // The question: exactly the runs the plan says, 60 s runs not among them.
    let want: BTreeSet<PathBuf> = runs
        .iter()
        .filter(|r| {
            readable(r) && r.profile == "tandem" && r.duration_s > 60 && r.gaps == 0 && r.start_ns >= DEC_1_NS
        })
        .map(|r| r.path.clone())
        .collect();
    assert!(want.len() > 500, "{} runs: a question worth asking", want.len());
    let got = ok_json(&datasets(&["list", p(&root), "--sql", TANDEM_QUESTION, "--json"]));
    let got = got.as_array().unwrap();
    let got_paths: BTreeSet<PathBuf> = got
        .iter()
        .map(|e| PathBuf::from(e["path"].as_str().unwrap()))
        .collect();
    assert_eq!(got_paths.len(), got.len());
    assert_eq!(got_paths, want);
    assert!(
        got.iter()
            .all(|e| e.as_object().unwrap().len() == 2 && e["duration_s"].as_f64().unwrap() > 60.0)
    );

    // The same question as a text table (header, rows, a closing line) and as CSV.
    let csv = dir.path().join("answer.csv");
    let out = datasets(&["list", p(&root), "--sql", TANDEM_QUESTION, "--csv", p(&csv)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(
        lines[0].starts_with("path") && lines[0].ends_with("duration_s"),
        "{}",
        lines[0]
    );
    assert_eq!(lines.len(), want.len() + 3, "header, rows, count, wrote");
    assert!(
        text.contains(&format!("{} rows from 10000 recordings", want.len())),
        "{text}"
    );
    assert_eq!(
        std::fs::read_to_string(&csv).unwrap().lines().count(),
        want.len() + 1
    );

    // Counts by profile and kind in SQL agree with the plan too.
    let counted = ok_json(&datasets(&[
        "list",
        p(&root),
        "--sql",
        "SELECT profile, kind, COUNT(*) AS n FROM runs GROUP BY profile, kind ORDER BY profile, kind",
        "--json",
    ]));
    let mut want_pairs: BTreeMap<(String, String), u64> = BTreeMap::new();
    for r in &runs {
        let e = by_path[&r.path];
        let key = (
            e["profile"].as_str().unwrap().to_owned(),
            e["kind"].as_str().unwrap().to_owned(),
        );
        *want_pairs.entry(key).or_default() += 1;
    }
    let got_pairs: BTreeMap<(String, String), u64> = counted
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            let key = (
                e["profile"].as_str().unwrap().to_owned(),
                e["kind"].as_str().unwrap().to_owned(),
            );
            (key, e["n"].as_u64().unwrap())
        })
        .collect();
    assert_eq!(got_pairs, want_pairs);
}

/// A failure: exit code 1, exactly one line on stderr naming `needle`, no panic.
fn assert_fails(out: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr:?}");
    assert!(stderr.contains(needle), "{needle:?} in {stderr:?}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_bad_query_is_one_line_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let runs = lab::plan(dir.path(), 4);
    lab::write_all(&runs);
    let d = p(dir.path());
    let out_file = dir.path().join("never.csv");
    for (query, needle) in [
        ("SELEC path FROM runs", "SQL query"),
        ("SELECT no_such_column FROM runs", "no_such_column"),
        ("SELECT path FROM walks", "walks"),
        ("SELECT path FROM runs WHERE", "SQL query"),
    ] {
        assert_fails(
            &datasets(&["list", d, "--sql", query, "--csv", p(&out_file)]),
            needle,
        );
        assert!(!out_file.exists(), "no output after a failed query");
    }
    // A good one over the same folder.
    let got = ok_json(&datasets(&[
        "list",
        d,
        "--sql",
        "SELECT run_id FROM runs ORDER BY run_id",
        "--json",
    ]));
    assert_eq!(got.as_array().unwrap().len(), 4);
    assert_eq!(got[0]["run_id"], "run-00000");
}

/// The catalog's row of `path` equals the row of the full open; whether the summary alone
/// gave it.
fn same_row(path: &Path) -> (CatalogEntry, bool) {
    let fast = CatalogEntry::of(path);
    let full = CatalogEntry::of_full(path);
    assert_eq!(fast, full, "{}", path.display());
    (fast, CatalogEntry::of_summary(path).is_some())
}

fn assert_same_row(path: &Path) -> CatalogEntry {
    same_row(path).0
}

#[test]
fn the_summary_read_equals_the_full_open_on_every_kind_of_file() {
    let dir = tempfile::tempdir().unwrap();
    // A simulation of the lab's templates, and the format tests' sample (every metadata
    // record, attachments, two channels, many chunks).
    let sim = lab::plan(dir.path(), 4).remove(3);
    assert!(sim.simulation);
    lab::write(&sim);
    let sample = dir.path().join("sample.mcap");
    common::write_sample(&sample, 3000, 16 * 1024);
    for (file, frames) in [(&sim.path, 5), (&sample, 3000 + 750)] {
        let (row, from_summary) = same_row(file);
        assert_eq!((row.state.as_str(), row.frames), ("complete", frames));
        assert!(from_summary, "a complete file is read from its summary");
        let mut summary_reads = 0;
        let bytes = std::fs::read(file).unwrap();
        let spoilt = dir.path().join("spoilt.mcap");
        // Every cut-off prefix of the small file, and a stride of the large one: none has a
        // summary the fast path may take (so each row is the full open's, by its scan).
        let step = (bytes.len() / 400).max(1);
        for len in (0..bytes.len()).step_by(step) {
            std::fs::write(&spoilt, &bytes[..len]).unwrap();
            assert!(
                CatalogEntry::of_summary(&spoilt).is_none(),
                "{} cut at {len}",
                file.display()
            );
            assert_same_row(&spoilt);
        }
        // A flipped bit at every byte (small) or a stride of bytes (large): in the header, the
        // records, the chunks, the summary, the footer.
        for at in (0..bytes.len()).step_by(step) {
            let mut b = bytes.clone();
            b[at] ^= 1 << (at % 8);
            std::fs::write(&spoilt, &b).unwrap();
            summary_reads += usize::from(same_row(&spoilt).1);
        }
        // Flips in the chunks and message indexes leave the summary whole: those files are
        // still read from it (and must give the full open's row).
        assert!(summary_reads > 0, "{}", file.display());
    }
    // A recovered file (rebuilt from a cut one), garbage, an empty file, a FIFO.
    let bytes = std::fs::read(&sample).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let recovered = dir.path().join("recovered.mcap");
    datasets::recover(&cut, &recovered, false).unwrap();
    let (row, from_summary) = same_row(&recovered);
    assert!(row.state == "complete" && from_summary);
    assert_eq!(assert_same_row(&cut).state, "truncated");
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"junk").unwrap();
    assert!(assert_same_row(&junk).state.starts_with("error: "));
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    assert!(assert_same_row(&empty).state.starts_with("error: "));
    let fifo = dir.path().join("fifo.mcap");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    assert!(assert_same_row(&fifo).state.contains("FIFO"));
}
