//! `analyze report --batch` (feature `cli`): the report of every recording below a directory,
//! made in parallel, each simulation paired with the run it simulates, and an index
//! (`index.html`, `index.csv`) of the verdicts.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use datasets::{Provenance, Recording};
use rayon::prelude::*;

use super::{ReportJob, make};
use crate::error::{AnalysisError, Result};
use crate::recording;
use crate::spectral::SpectralOptions;
use crate::stream::StreamMode;

/// The recordings and where their reports go.
#[derive(Debug, Clone)]
pub struct BatchJob {
    /// Every `.mcap` file below it is a run or (with a provenance record) a simulation.
    pub dir: PathBuf,
    /// Each run's report goes to `out/<run's path below dir, without .mcap>/`.
    pub out: PathBuf,
    pub tolerances: Option<PathBuf>,
    pub params: Option<PathBuf>,
    pub force: bool,
    pub topic: String,
    pub sim_topic: String,
    pub input: String,
    pub output: String,
}

/// A line of the index.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchRow {
    /// The run's path below the batch directory.
    pub run: PathBuf,
    /// `PASS`, `FAIL`, `no tolerances`, `no simulation` or `ERROR`.
    pub verdict: String,
    /// The one-line error of a report that could not be made.
    pub error: Option<String>,
    /// The report's `report.html`, relative to the index (none for an error).
    pub report: Option<PathBuf>,
    pub run_id: Option<String>,
    pub start_time_utc: Option<String>,
    pub duration_s: Option<f64>,
    /// The simulation's path below the batch directory.
    pub simulation: Option<PathBuf>,
    /// Why there is no simulation, when one might have been expected (ambiguous).
    pub note: Option<String>,
    /// The lines of the recordings read that are not whole.
    pub integrity: Vec<String>,
}

/// The reports made and the index written.
#[derive(Debug, Clone)]
pub struct Batch {
    pub rows: Vec<BatchRow>,
    /// Simulations that simulate no run of the directory.
    pub unpaired: Vec<String>,
    pub index: PathBuf,
}

impl Batch {
    pub fn count(&self, verdict: &str) -> usize {
        self.rows.iter().filter(|r| r.verdict == verdict).count()
    }

    /// Some recording read is not whole.
    pub fn lost(&self) -> bool {
        self.rows.iter().any(|r| !r.integrity.is_empty())
    }

    /// `N reports, P pass, F fail, E errors, written to OUT/index.html`.
    pub fn summary(&self) -> String {
        format!(
            "{} reports, {} pass, {} fail, {} errors, written to {}",
            self.rows.len(),
            self.count("PASS"),
            self.count("FAIL"),
            self.count("ERROR"),
            self.index.display()
        )
    }
}

/// The `.mcap` files below `dir`, relative to it, sorted.
fn recordings(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut found = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    let mut seen: std::collections::HashSet<PathBuf> = std::fs::canonicalize(dir).into_iter().collect();
    while let Some(d) = todo.pop() {
        let entries = std::fs::read_dir(&d).map_err(|source| AnalysisError::Io {
            path: d.clone(),
            source,
        })?;
        for e in entries {
            let e = e.map_err(|source| AnalysisError::Io {
                path: d.clone(),
                source,
            })?;
            let path = e.path();
            // A link to a folder is followed once (a loop of links ends at the folder seen).
            if path.is_dir() {
                if std::fs::canonicalize(&path).is_ok_and(|c| seen.insert(c)) {
                    todo.push(path);
                }
            } else if path.extension().is_some_and(|x| x.eq_ignore_ascii_case("mcap"))
                && let Ok(rel) = path.strip_prefix(dir)
            {
                found.push(rel.to_path_buf());
            }
        }
    }
    found.sort();
    Ok(found)
}

enum Kind {
    Run { sha256: String },
    Simulation { input_sha256: String },
    Unreadable(String),
}

fn kind(path: &Path) -> Kind {
    let read = || -> Result<Kind> {
        let provenance = Recording::open(path)?.metadata::<Provenance>()?;
        Ok(match provenance {
            Some(p) => Kind::Simulation {
                input_sha256: p.input_sha256,
            },
            None => Kind::Run {
                sha256: datasets::file_sha256(path)?,
            },
        })
    };
    read().unwrap_or_else(|e| Kind::Unreadable(datasets::error_line(&e)))
}

/// Percent-encodes what a relative URL cannot hold as it is.
fn href(path: &Path) -> String {
    let mut s = String::new();
    for b in path.to_string_lossy().bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/".contains(&b) {
            s.push(b as char);
        } else {
            s += &format!("%{b:02X}");
        }
    }
    s
}

/// Makes the report of every run below `job.dir` in parallel (one failure stops no other),
/// then writes `index.csv` and `index.html` into `job.out`. Unless `force`, an existing index
/// is an error before anything is made.
pub fn batch(job: &BatchJob, opts: &SpectralOptions, resample: bool, mode: StreamMode) -> Result<Batch> {
    let (html_path, csv_path) = (job.out.join("index.html"), job.out.join("index.csv"));
    if !job.force
        && let Some(path) = [&csv_path, &html_path]
            .into_iter()
            .find(|p| p.symlink_metadata().is_ok())
    {
        return Err(AnalysisError::OutputExists { path: path.clone() });
    }
    let files = recordings(&job.dir)?;
    let kinds: Vec<Kind> = files.par_iter().map(|rel| kind(&job.dir.join(rel))).collect();
    let mut runs_by_hash: BTreeMap<&str, Vec<&Path>> = BTreeMap::new();
    let mut sims_by_input: BTreeMap<&str, Vec<&Path>> = BTreeMap::new();
    for (rel, k) in files.iter().zip(&kinds) {
        match k {
            Kind::Run { sha256 } => runs_by_hash.entry(sha256).or_default().push(rel),
            Kind::Simulation { input_sha256 } => sims_by_input.entry(input_sha256).or_default().push(rel),
            Kind::Unreadable(_) => {}
        }
    }
    let list = |v: &[&Path]| {
        v.iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let unpaired = sims_by_input
        .iter()
        .filter(|(h, _)| !runs_by_hash.contains_key(*h))
        .flat_map(|(h, sims)| {
            sims.iter().map(move |s| {
                format!(
                    "{}: simulates a recording (sha256 {}…) that is not in the directory",
                    s.display(),
                    h.chars().take(8).collect::<String>()
                )
            })
        })
        .collect();
    let rows: Vec<BatchRow> = files
        .par_iter()
        .zip(&kinds)
        .filter(|(_, k)| !matches!(k, Kind::Simulation { .. }))
        .map(|(rel, k)| {
            let mut row = BatchRow {
                run: rel.clone(),
                verdict: "ERROR".into(),
                error: None,
                report: None,
                run_id: None,
                start_time_utc: None,
                duration_s: None,
                simulation: None,
                note: None,
                integrity: Vec::new(),
            };
            let sha = match k {
                Kind::Unreadable(e) => {
                    row.error = Some(e.clone());
                    return row;
                }
                Kind::Run { sha256 } => sha256.as_str(),
                Kind::Simulation { .. } => "",
            };
            let twins = runs_by_hash.get(sha).map_or(0, Vec::len);
            match sims_by_input.get(sha).map(Vec::as_slice) {
                Some([one]) if twins == 1 => row.simulation = Some(one.to_path_buf()),
                Some([one]) => {
                    row.note = Some(format!(
                        "no simulation: {} simulates {twins} identical recordings",
                        one.display()
                    ));
                }
                Some(many) => {
                    row.note = Some(format!("no simulation: {} simulate it (ambiguous)", list(many)));
                }
                None => {}
            }
            let stem = rel.with_extension("");
            let report = ReportJob {
                file: job.dir.join(rel),
                sim: row.simulation.as_ref().map(|s| job.dir.join(s)),
                tolerances: job.tolerances.clone(),
                params: job.params.clone(),
                dir: job.out.join(&stem),
                force: job.force,
                topic: job.topic.clone(),
                sim_topic: job.sim_topic.clone(),
                input: job.input.clone(),
                output: job.output.clone(),
            };
            match make(&report, opts, resample, mode, None) {
                Ok(made) => {
                    let h = made.manifest.headline;
                    row.verdict = h.verdict;
                    row.report = Some(stem.join("report.html"));
                    row.run_id = h.run_id;
                    row.start_time_utc = h.start_time_utc;
                    row.duration_s = h.duration_s;
                    row.integrity = h.integrity;
                }
                Err(e) => row.error = Some(datasets::error_line(&e)),
            }
            row
        })
        .collect();
    let batch = Batch {
        rows,
        unpaired,
        index: html_path.clone(),
    };
    std::fs::create_dir_all(&job.out).map_err(|source| AnalysisError::Io {
        path: job.out.clone(),
        source,
    })?;
    recording::write_text(&csv_path, &index_csv(&batch), job.force)?;
    // The index last, as a report's report.html.
    recording::write_text(&html_path, &index_html(&batch), job.force)?;
    Ok(batch)
}

fn csv_cell(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

fn opt(s: &Option<String>) -> &str {
    s.as_deref().unwrap_or("")
}

fn note(r: &BatchRow) -> String {
    let mut parts: Vec<&str> = r.error.iter().chain(&r.note).map(String::as_str).collect();
    parts.extend(r.integrity.iter().map(String::as_str));
    parts.join("; ")
}

fn cells(r: &BatchRow) -> [String; 8] {
    [
        r.run.display().to_string(),
        r.verdict.clone(),
        opt(&r.run_id).to_owned(),
        opt(&r.start_time_utc).to_owned(),
        r.duration_s.map_or_else(String::new, |d| format!("{d:.3}")),
        r.simulation
            .as_ref()
            .map_or_else(String::new, |s| s.display().to_string()),
        r.report
            .as_ref()
            .map_or_else(String::new, |p| p.display().to_string()),
        note(r),
    ]
}

const HEADER: [&str; 8] = [
    "run",
    "verdict",
    "run_id",
    "start_time_utc",
    "duration_s",
    "simulation",
    "report",
    "note",
];

/// `index.csv`: a line per run.
pub fn index_csv(b: &Batch) -> String {
    let mut s = HEADER.join(",") + "\n";
    for r in &b.rows {
        s += &cells(r).iter().map(|c| csv_cell(c)).collect::<Vec<_>>().join(",");
        s += "\n";
    }
    s
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `index.html`: self-contained, a line per run linking its report.
pub fn index_html(b: &Batch) -> String {
    let mut h = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>Validation reports</title>\n<style>\
body{font-family:sans-serif;max-width:1200px;margin:2em auto;color:#222}\
table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 8px;text-align:left;font-size:14px}\
.PASS{color:#1a7f37;font-weight:bold}.FAIL,.ERROR{color:#c62828;font-weight:bold}\
</style></head><body>\n<h1>Validation reports</h1>\n",
    );
    h += &format!("<p>{}</p>\n<table>\n<tr>", esc(&b.summary()));
    for c in [
        "run",
        "verdict",
        "run id",
        "start (UTC)",
        "duration [s]",
        "simulation",
        "note",
    ] {
        h += &format!("<th>{c}</th>");
    }
    h += "</tr>\n";
    for r in &b.rows {
        let [run, verdict, id, start, duration, sim, _, note] = cells(r);
        let run = match &r.report {
            Some(p) => format!("<a href=\"{}\">{}</a>", href(p), esc(&run)),
            None => esc(&run),
        };
        let class = verdict.split(' ').next().unwrap_or("");
        h += &format!(
            "<tr><td>{run}</td><td class=\"{class}\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            esc(&verdict),
            esc(&id),
            esc(&start),
            esc(&duration),
            esc(&sim),
            esc(&note)
        );
    }
    h += "</table>\n";
    if !b.unpaired.is_empty() {
        h += "<h2>Simulations of no run here</h2>\n<ul>\n";
        for u in &b.unpaired {
            h += &format!("<li>{}</li>\n", esc(u));
        }
        h += "</ul>\n";
    }
    h + "</body></html>\n"
}
