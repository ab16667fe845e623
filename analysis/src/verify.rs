//! `analyze verify` (feature `cli`): a report re-computed from what its manifest records, every
//! file compared byte for byte. The inputs are checked first (each must still have its
//! SHA-256); then the report is made again, with exactly the recorded settings and the same
//! code as `analyze report` ([`report::make`]), into a temporary directory, and each output
//! is compared with the report's file and with its recorded hash. The first difference is
//! named: a table's row, column and both values, a text file's line.

use std::fmt;
use std::path::{Path, PathBuf};

use crate::error::{AnalysisError, Result};
use crate::report::{self, InputFile, Manifest, OutputFile};
use crate::stream::StreamMode;

/// What `analyze verify` found.
#[derive(Debug, Clone, PartialEq)]
pub enum Verification {
    /// Every output reproduced bit for bit.
    Verified {
        files: usize,
        dir: PathBuf,
        recording: PathBuf,
        sha256: String,
        /// Made with other versions than these (which still reproduce it).
        versions: Option<String>,
    },
    /// The first item that differs, one line.
    NotVerified { item: String, versions: Option<String> },
}

impl Verification {
    pub fn verified(&self) -> bool {
        matches!(self, Verification::Verified { .. })
    }
}

impl fmt::Display for Verification {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Verification::Verified {
                files,
                dir,
                recording,
                sha256,
                versions,
            } => {
                write!(
                    f,
                    "verified: {files} files of {} reproduced bit for bit from {} (sha256 {sha256})",
                    dir.display(),
                    recording.display()
                )?;
                if let Some(v) = versions {
                    write!(f, "\nnote: the report was made with other versions ({v})")?;
                }
                Ok(())
            }
            Verification::NotVerified { item, versions } => {
                write!(f, "not verified: {item}")?;
                if let Some(v) = versions {
                    write!(f, " (the versions differ: {v})")?;
                }
                Ok(())
            }
        }
    }
}

fn short(hash: &str) -> String {
    format!("{}…", hash.get(..8).unwrap_or(hash))
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> AnalysisError {
    let path = path.to_path_buf();
    move |source| AnalysisError::Io { path, source }
}

/// The versions recorded that differ from this build's, as `analyze 0.1.0 -> 0.2.0, ...`.
fn versions_differ(m: &Manifest) -> Option<String> {
    let now = report::versions();
    let mut keys: Vec<&String> = m.versions.keys().chain(now.keys()).collect();
    keys.sort();
    keys.dedup();
    let none = "none".to_owned();
    let diff: Vec<String> = keys
        .into_iter()
        .filter_map(|k| {
            let (a, b) = (m.versions.get(k).unwrap_or(&none), now.get(k).unwrap_or(&none));
            (a != b).then(|| format!("{k} {a} -> {b}"))
        })
        .collect();
    (!diff.is_empty()).then(|| diff.join(", "))
}

/// A short piece of `line` around byte `at`, for a message.
fn excerpt(line: &str, at: usize) -> String {
    let start = line
        .char_indices()
        .map(|(i, _)| i)
        .rfind(|&i| i + 30 <= at)
        .unwrap_or(0);
    let piece: String = line[start..].chars().take(80).collect();
    let more = if start + piece.len() < line.len() {
        "…"
    } else {
        ""
    };
    format!("{}{piece}{more}", if start > 0 { "…" } else { "" })
}

fn first_diff(a: &str, b: &str) -> usize {
    a.char_indices()
        .zip(b.chars())
        .find(|((_, x), y)| x != y)
        .map_or(a.len().min(b.len()), |((i, _), _)| i)
}

/// The first line where `file` and `new` differ (1-based), both lines in part.
pub fn text_difference(file: &str, new: &str) -> String {
    let (mut a, mut b) = (file.lines(), new.lines());
    let mut n = 0;
    loop {
        n += 1;
        match (a.next(), b.next()) {
            (Some(x), Some(y)) if x == y => continue,
            (Some(x), Some(y)) => {
                let at = first_diff(x, y);
                return format!(
                    "line {n}: the file has `{}`, re-computed `{}`",
                    excerpt(x, at),
                    excerpt(y, at)
                );
            }
            (Some(x), None) => {
                return format!("line {n}: the file has `{}`, re-computed ends", excerpt(x, 0));
            }
            (None, Some(y)) => return format!("line {n}: the file ends, re-computed `{}`", excerpt(y, 0)),
            (None, None) => return "the line endings differ".to_owned(),
        }
    }
}

/// A CSV table's first differing cell: row, column and both values.
pub fn csv_difference(file: &str, new: &str) -> String {
    let (mut a, mut b) = (file.lines(), new.lines());
    let (ha, hb) = (a.next().unwrap_or(""), b.next().unwrap_or(""));
    if ha != hb {
        return format!("the header differs: the file has `{ha}`, re-computed `{hb}`");
    }
    let names: Vec<&str> = hb.split(',').collect();
    // Rows count from 1, below the header (line 1).
    let mut row = 1;
    loop {
        match (a.next(), b.next()) {
            (Some(x), Some(y)) if x == y => row += 1,
            (Some(x), Some(y)) => {
                let (xs, ys): (Vec<&str>, Vec<&str>) = (x.split(',').collect(), y.split(',').collect());
                let col = (0..xs.len().max(ys.len()))
                    .find(|&j| xs.get(j) != ys.get(j))
                    .unwrap_or(0);
                let name = names.get(col).copied().unwrap_or("?");
                let first = format!(
                    "{} = {}",
                    names.first().copied().unwrap_or("?"),
                    ys.first().copied().unwrap_or("")
                );
                return format!(
                    "row {row} (line {}, {first}), column {name}: the file has {}, re-computed {}",
                    row + 1,
                    xs.get(col).copied().unwrap_or("nothing"),
                    ys.get(col).copied().unwrap_or("nothing")
                );
            }
            (None, None) => return "the line endings differ".to_owned(),
            _ => {
                return format!(
                    "the file has {} rows, re-computed {}",
                    file.lines().count().saturating_sub(1),
                    new.lines().count().saturating_sub(1)
                );
            }
        }
    }
}

/// A Parquet table's first differing value, else the first differing byte.
fn parquet_difference(file: &Path, new: &Path, fb: &[u8], nb: &[u8]) -> String {
    let byte = || {
        let at = fb
            .iter()
            .zip(nb)
            .position(|(x, y)| x != y)
            .unwrap_or(fb.len().min(nb.len()));
        format!("byte {at} differs (the values read are the same)")
    };
    let (a, b) = match (
        datasets::table::read_f64_columns(file),
        datasets::table::read_f64_columns(new),
    ) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) => return format!("the file is not a readable table ({})", datasets::error_line(&e)),
        (_, Err(_)) => return byte(),
    };
    let names = |t: &[(String, Vec<f64>)]| t.iter().map(|c| c.0.clone()).collect::<Vec<_>>().join(",");
    if names(&a) != names(&b) {
        return format!(
            "the columns differ: the file has {}, re-computed {}",
            names(&a),
            names(&b)
        );
    }
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        if x.len() != y.len() {
            return format!("the file has {} rows, re-computed {}", x.len(), y.len());
        }
        if let Some(row) = x.iter().zip(y).position(|(p, q)| p.to_bits() != q.to_bits()) {
            return format!(
                "row {}, column {name}: the file has {:?}, re-computed {:?}",
                row + 1,
                x[row],
                y[row]
            );
        }
    }
    byte()
}

fn differs(file: &Path, new: &Path, fb: &[u8], nb: &[u8]) -> String {
    let name = new
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let (ft, nt) = (String::from_utf8_lossy(fb), String::from_utf8_lossy(nb));
    if name.ends_with(".parquet") {
        parquet_difference(file, new, fb, nb)
    } else if name.ends_with(".csv") {
        csv_difference(&ft, &nt)
    } else {
        text_difference(&ft, &nt)
    }
}

/// An input that is gone or changed, named with its kind; a text input's first changed line.
/// The file hashed is the one the re-computation opens: the path as given, from the recorded
/// working directory (the recorded `absolute` is compared with the re-computed one after).
fn input_changed(kind: &str, cwd: &Path, f: &InputFile, text: Option<&str>) -> Result<Option<String>> {
    let shown = f.path.display();
    let opened = cwd.join(&f.path);
    if opened.symlink_metadata().is_err() {
        return Ok(Some(format!(
            "{kind} {shown} is missing (looked for {})",
            opened.display()
        )));
    }
    let now = datasets::file_sha256(&opened)?;
    if now == f.sha256 {
        return Ok(None);
    }
    let mut item = format!(
        "{kind} {shown} changed (sha256 recorded {}, now {})",
        short(&f.sha256),
        short(&now)
    );
    if let Some(recorded) = text {
        let current = std::fs::read(&opened).map_err(io(&opened))?;
        let d = text_difference(&String::from_utf8_lossy(&current), recorded);
        item += &format!(
            ": {}",
            d.replace("the file has", "now")
                .replace("re-computed", "recorded")
        );
    }
    Ok(Some(item))
}

fn json(v: &impl serde::Serialize) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or_default()
}

/// The first place where two JSON values differ: its dotted path and both values.
fn first_difference(
    at: &str,
    a: &serde_json::Value,
    b: &serde_json::Value,
) -> Option<(String, String, String)> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let null = Value::Null;
                first_difference(
                    &format!("{at}.{k}"),
                    x.get(k).unwrap_or(&null),
                    y.get(k).unwrap_or(&null),
                )
            })
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (x, y))| first_difference(&format!("{at}[{i}]"), x, y)),
        _ if a == b => None,
        _ => {
            let show = |v: &Value| {
                let s = v.to_string();
                if s.chars().count() > 80 {
                    format!("{}…", s.chars().take(80).collect::<String>())
                } else {
                    s
                }
            };
            Some((at.to_owned(), show(a), show(b)))
        }
    }
}

/// The order outputs are compared in: the Markdown first (every number and setting as text),
/// then the tables, the plots and the HTML.
fn rank(name: &str) -> u8 {
    match name.rsplit('.').next() {
        Some("md") => 0,
        Some("csv") => 1,
        Some("parquet") => 2,
        Some("svg") => 3,
        _ => 4,
    }
}

/// Verifies the report in `dir`: `Err` only when its manifest cannot be read (or a file
/// cannot be read for a reason other than its absence); every difference is a
/// [`Verification::NotVerified`].
pub fn verify(dir: &Path) -> Result<Verification> {
    let m = Manifest::read(dir)?;
    let versions = versions_differ(&m);
    let not = |item: String| -> Result<Verification> {
        Ok(Verification::NotVerified {
            item,
            versions: versions.clone(),
        })
    };
    let i = &m.inputs;
    let checks = [
        ("recording", Some(&i.recording), None),
        ("simulation", i.simulation.as_ref().map(|s| &s.file), None),
        (
            "parameter file",
            i.params.as_ref().map(|t| &t.file),
            i.params.as_ref().map(|t| t.text.as_str()),
        ),
        (
            "tolerance file",
            i.tolerances.as_ref().map(|t| &t.file),
            i.tolerances.as_ref().map(|t| t.text.as_str()),
        ),
    ];
    for (kind, file, text) in checks {
        if let Some(f) = file
            && let Some(item) = input_changed(kind, &m.cwd, f, text)?
        {
            return not(item);
        }
    }

    let tmp = tempfile::tempdir().map_err(io(&std::env::temp_dir()))?;
    let job = m.job(tmp.path());
    let opts = m.settings.options();
    let made = match report::make(&job, &opts, m.settings.resample, StreamMode::Auto, Some(&m.cwd)) {
        Ok(made) => made,
        Err(e) => {
            return not(format!(
                "the report cannot be re-computed from what report.json records: {}",
                datasets::error_line(&e)
            ));
        }
    };
    let names = |o: &[OutputFile]| {
        let mut n: Vec<&str> = o.iter().map(|f| f.name.as_str()).collect();
        n.sort_unstable();
        n.join(", ")
    };
    if names(&m.outputs) != names(&made.manifest.outputs) {
        return not(format!(
            "report.json lists the files {}, the re-computation writes {}",
            names(&m.outputs),
            names(&made.manifest.outputs)
        ));
    }
    let mut recorded: Vec<&OutputFile> = m.outputs.iter().collect();
    recorded.sort_by_key(|o| rank(&o.name));
    for o in recorded {
        let (file, new) = (dir.join(&o.name), tmp.path().join(&o.name));
        let fb = match std::fs::read(&file) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return not(format!("{} is missing from {}", o.name, dir.display()));
            }
            Err(e) => return Err(io(&file)(e)),
        };
        let nb = std::fs::read(&new).map_err(io(&new))?;
        let (fh, nh) = (report::sha256(&fb), report::sha256(&nb));
        if fb != nb {
            let what = if fh == o.sha256 {
                format!("re-computed {} differs from the report's", o.name)
            } else if nh == o.sha256 {
                format!(
                    "{} was changed after the report was made (sha256 recorded {}, now {})",
                    o.name,
                    short(&o.sha256),
                    short(&fh)
                )
            } else {
                format!(
                    "{} differs from its recorded sha256 and from its re-computation",
                    o.name
                )
            };
            return not(format!("{what}: {}", differs(&file, &new, &fb, &nb)));
        }
        if fh != o.sha256 {
            return not(format!(
                "report.json records sha256 {} for {}, the file and its re-computation have {}",
                short(&o.sha256),
                o.name,
                short(&fh)
            ));
        }
    }
    // What report.json states beside the files: the inputs (sizes, paths, the parameter and
    // tolerance files' text, the simulation's provenance hashes), the settings, the headline.
    let sections = [
        ("inputs", json(&m.inputs), json(&made.manifest.inputs)),
        ("settings", json(&m.settings), json(&made.manifest.settings)),
        ("headline", json(&m.headline), json(&made.manifest.headline)),
    ];
    for (name, recorded, now) in sections {
        if let Some((at, a, b)) = first_difference(name, &recorded, &now) {
            return not(format!("report.json's {at} is {a}, re-computed {b}"));
        }
    }
    Ok(Verification::Verified {
        files: m.outputs.len(),
        dir: dir.to_path_buf(),
        recording: m.inputs.recording.path.clone(),
        sha256: m.inputs.recording.sha256.clone(),
        versions,
    })
}
