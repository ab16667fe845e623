//! `analyze compare`'s outputs: the report (sections, plots, tolerance verdicts; rendered by
//! [`crate::report::render`]), the band table, the JSON and the printed text, and the files.

use std::path::Path;

use datasets::table::TableFormat;

use crate::compare::plots::{PLOTS, plots};
use crate::compare::{ASSUMPTIONS, CompareData, TEST_NAME};
use crate::error::{AnalysisError, Result};
use crate::recording;
use crate::report::{Rendered, ReportInput, Section, Verdict};

/// The files `analyze compare` writes into its directory.
pub fn outputs() -> Vec<String> {
    let mut names = vec!["compare.html".to_owned(), "compare.md".to_owned()];
    names.extend(PLOTS.iter().map(|p| format!("{p}.svg")));
    names.extend(["bands.parquet", "bands.csv", "compare.json"].map(String::from));
    names
}

/// The comparison in every form: the report's content, the band table, the JSON and the text.
#[derive(Debug, Clone)]
pub struct CompareOutput {
    pub input: ReportInput,
    /// `bands.parquet` / `bands.csv`: one row per run and band.
    pub table: Vec<(String, Vec<f64>)>,
    pub json: serde_json::Value,
    /// The short band table and which bands differ, for stdout.
    pub text: String,
    /// Every tolerance check of every run passed (true without any).
    pub pass: bool,
    pub any_differs: bool,
}

fn kv(k: impl Into<String>, v: impl std::fmt::Display) -> (String, String) {
    (k.into(), v.to_string())
}

/// Which runs differ in which bands: "B in 4-8, 8-16 Hz; C in 1-2 Hz".
fn differing(d: &CompareData) -> Option<String> {
    let parts: Vec<String> = d
        .bands
        .differences
        .iter()
        .enumerate()
        .filter_map(|(i, diffs)| {
            let bands: Vec<String> = diffs
                .iter()
                .filter(|b| b.differs)
                .map(|b| b.band.to_string())
                .collect();
            (!bands.is_empty()).then(|| format!("{} in {} Hz", d.runs[i + 1].label, bands.join(", ")))
        })
        .collect();
    (!parts.is_empty()).then(|| parts.join("; "))
}

/// The report's content, the table, the JSON and the text.
pub fn build(d: &CompareData) -> Result<CompareOutput> {
    let ws = &d.runs[0].settings;
    let c = &d.bands;
    let reference = &d.runs[0].label;
    let nd = d
        .runs
        .iter()
        .map(|r| r.frf.edof / 2.0)
        .fold(f64::INFINITY, f64::min);
    let summary = differing(d);
    let summary_line = match &summary {
        Some(s) => format!("differ beyond the combined uncertainty: {s}"),
        None => "no band differs beyond the combined uncertainty".to_owned(),
    };

    // Text.
    let mut text = String::new();
    for i in d.integrity() {
        text += &format!("WARNING: {}\n", i.note);
    }
    text += &format!("reference: {reference} ({})\n", d.runs[0].path.display());
    text += &format!(
        "test: {TEST_NAME}; level {}, {} tests, per-test alpha {:.4}, |z| > {:.3} differs\n",
        c.level, c.tests, c.alpha_each, c.z_critical
    );
    text += &format!(
        "  {:<10} {:<20} {:>10} {:>23} {:>8} {:>23} {:>7} {:>9}\n",
        "band [Hz]", "run", "mean |H1|", "interval", "ratio", "simultaneous interval", "z", "p"
    );
    for (b, band) in d.job.bands.iter().enumerate() {
        for (i, r) in d.runs.iter().enumerate() {
            let s = &c.runs[i][b];
            text += &format!(
                "  {:<10} {:<20} {:>10.5} {:>23}",
                if i == 0 { band.to_string() } else { String::new() },
                r.label,
                s.mean_h1,
                format!("[{:.5}, {:.5}]", s.lo, s.hi)
            );
            if let Some(x) = i.checked_sub(1).and_then(|k| c.differences[k].get(b)) {
                text += &format!(
                    " {:>8.4} {:>23} {:>7.2} {:>9.2e}{}",
                    x.ratio,
                    format!("[{:.4}, {:.4}]", x.ratio_lo, x.ratio_hi),
                    x.z,
                    x.p,
                    if x.differs { "  DIFFERS" } else { "" }
                );
            }
            text += "\n";
        }
    }
    text += &format!("{summary_line}\n");

    // Table: one row per run and band.
    let mut cols: Vec<(String, Vec<f64>)> = [
        "run",
        "band_lo_hz",
        "band_hi_hz",
        "bins",
        "mean_h1",
        "lo",
        "hi",
        "se_ln",
        "mean_coherence",
        "ratio",
        "ratio_lo",
        "ratio_hi",
        "z",
        "p",
        "differs",
        "sim_mean_h1",
    ]
    .iter()
    .map(|n| ((*n).to_owned(), Vec::new()))
    .collect();
    for (i, r) in d.runs.iter().enumerate() {
        for (b, s) in c.runs[i].iter().enumerate() {
            let x = i.checked_sub(1).and_then(|k| c.differences[k].get(b));
            let nan = f64::NAN;
            let row = [
                i as f64,
                s.band.lo_hz,
                s.band.hi_hz,
                s.bins as f64,
                s.mean_h1,
                s.lo,
                s.hi,
                s.se_ln,
                s.mean_coherence,
                x.map_or(nan, |x| x.ratio),
                x.map_or(nan, |x| x.ratio_lo),
                x.map_or(nan, |x| x.ratio_hi),
                x.map_or(nan, |x| x.z),
                x.map_or(nan, |x| x.p),
                x.map_or(nan, |x| f64::from(u8::from(x.differs))),
                r.sim_band_h1.get(b).copied().unwrap_or(nan),
            ];
            for (col, v) in cols.iter_mut().zip(row) {
                col.1.push(v);
            }
        }
    }

    // JSON.
    let runs_json: Vec<serde_json::Value> = d
        .runs
        .iter()
        .enumerate()
        .map(|(i, r)| {
            serde_json::json!({
                "index": i,
                "label": r.label,
                "path": r.path.display().to_string(),
                "integrity": r.integrity.iter().map(|x| x.note.clone()).collect::<Vec<_>>(),
                "segments": r.frf.segments,
                "edof": r.frf.edof,
                "bands": c.runs[i],
                "vs_reference": i.checked_sub(1).map(|k| &c.differences[k]),
                "simulation": r.sim.as_ref().map(|(p, _)| p.display().to_string()),
                "fit_metrics": r.sim.as_ref().map(|(_, m)| m.json()),
                "sim_band_mean_h1": r.sim.as_ref().map(|_| &r.sim_band_h1),
            })
        })
        .collect();
    let pass = d
        .runs
        .iter()
        .all(|r| r.sim.as_ref().is_none_or(|(_, m)| m.pass()));
    let json = serde_json::json!({
        "reference": reference,
        "input": d.job.input, "output": d.job.output, "topic": d.job.topic,
        "bands": d.job.bands,
        "settings": ws,
        "test": {
            "name": TEST_NAME, "assumptions": ASSUMPTIONS, "level": c.level, "tests": c.tests,
            "alpha_each": c.alpha_each, "z_critical": c.z_critical, "min_n_d": nd,
            "within_validity": c.runs.iter().flatten().all(|s| s.valid),
        },
        "runs": runs_json,
        "any_differs": c.any_differs(),
        "differs": summary,
        "pass": pass,
    });

    // Report.
    let mut sections = vec![Section {
        title: "Summary".into(),
        rows: vec![kv("result", &summary_line), kv("reference", reference)],
    }];
    let mut runs = Section {
        title: "Runs".into(),
        rows: Vec::new(),
    };
    for (i, r) in d.runs.iter().enumerate() {
        runs.rows.push(kv(
            format!("{i}: {}", r.label),
            format!(
                "{} ({} segments, EDOF {:.1}){}",
                r.path.display(),
                r.frf.segments,
                r.frf.edof,
                r.sim
                    .as_ref()
                    .map_or_else(String::new, |(p, _)| format!("; simulated: {}", p.display()))
            ),
        ));
    }
    sections.push(runs);
    let mut test = Section {
        title: "Difference test".into(),
        rows: vec![
            kv("test", TEST_NAME),
            kv(
                "level",
                format!(
                    "{} (family of {} tests: per-test alpha {:.4}, |z| > {:.3})",
                    c.level, c.tests, c.alpha_each, c.z_critical
                ),
            ),
            kv("n_d (EDOF / 2, smallest run)", format!("{nd:.1}")),
        ],
    };
    for (k, a) in ASSUMPTIONS.iter().enumerate() {
        test.rows.push(kv(format!("assumption {}", k + 1), a));
    }
    sections.push(test);
    for (b, band) in d.job.bands.iter().enumerate() {
        let mut s = Section {
            title: format!("Band {band} Hz ({} bins)", c.runs[0][b].bins),
            rows: Vec::new(),
        };
        for (i, r) in d.runs.iter().enumerate() {
            let st = &c.runs[i][b];
            s.rows.push(kv(
                format!("{}: mean |H1|", r.label),
                format!(
                    "{:.5} [{:.5}, {:.5}], coherence {:.3}{}{}",
                    st.mean_h1,
                    st.lo,
                    st.hi,
                    st.mean_coherence,
                    r.sim_band_h1
                        .get(b)
                        .map_or_else(String::new, |v| format!(", simulated {v:.5}")),
                    if st.valid {
                        ""
                    } else {
                        " (outside the approximation's range)"
                    }
                ),
            ));
            if let Some(x) = i.checked_sub(1).and_then(|k| c.differences[k].get(b)) {
                s.rows.push(kv(
                    format!("{} / {reference}", r.label),
                    format!(
                        "{:.4} [{:.4}, {:.4}], z {:.2}, p {:.2e}: {}",
                        x.ratio,
                        x.ratio_lo,
                        x.ratio_hi,
                        x.z,
                        x.p,
                        if x.differs {
                            "DIFFERS"
                        } else {
                            "within the uncertainty"
                        }
                    ),
                ));
            }
        }
        sections.push(s);
    }
    let mut verdicts = Vec::new();
    if d.runs.iter().any(|r| r.sim.is_some()) {
        let mut fit = Section {
            title: "Fit metrics (measured against simulated), side by side".into(),
            rows: Vec::new(),
        };
        let side = |f: &dyn Fn(&crate::validation::Comparison) -> String| {
            d.runs
                .iter()
                .filter_map(|r| r.sim.as_ref().map(|(_, m)| format!("{}: {}", r.label, f(m))))
                .collect::<Vec<_>>()
                .join(" | ")
        };
        fit.rows
            .push(kv("fit [%]", side(&|m| format!("{:.2}", m.fit_percent))));
        fit.rows.push(kv(
            "RMS attenuation measured / simulated",
            side(&|m| {
                format!(
                    "{:.5} / {:.5}",
                    m.rms_attenuation_measured, m.rms_attenuation_simulated
                )
            }),
        ));
        fit.rows.push(kv(
            "FRF error (coherence-weighted)",
            side(&|m| format!("{:.4} over {}-{} Hz", m.frf_error, m.band.lo_hz, m.band.hi_hz)),
        ));
        sections.push(fit);
        for r in &d.runs {
            for ch in r.sim.iter().flat_map(|(_, m)| &m.checks) {
                verdicts.push(Verdict {
                    name: format!("{}: {}", r.label, ch.name),
                    value: format!("{:.5}", ch.value),
                    limit: format!("{} {}", ch.relation, ch.limit),
                    pass: ch.pass,
                });
            }
        }
    }
    sections.push(Section {
        title: "Settings".into(),
        rows: vec![
            kv(
                "transmission",
                format!("{} -> {} on {}", d.job.input, d.job.output, d.job.topic),
            ),
            kv(
                "welch",
                format!(
                    "{} window, nperseg {}, noverlap {}, nfft {}, resolution {:.4} Hz, fs {} Hz",
                    ws.window.scipy_name(),
                    ws.nperseg,
                    ws.noverlap(),
                    ws.nfft(),
                    ws.resolution_hz(),
                    ws.fs_hz
                ),
            ),
        ],
    });
    let labels: Vec<&str> = d.runs.iter().map(|r| r.label.as_str()).collect();
    let input = ReportInput {
        title: format!("Comparison: {}", labels.join(" vs ")),
        warnings: d.integrity().iter().map(|i| i.note.clone()).collect(),
        sections,
        verdicts,
        verdict_note: None,
        plots: plots(d),
        after_plots: Vec::new(),
    };
    Ok(CompareOutput {
        input,
        table: cols,
        json,
        text,
        pass,
        any_differs: c.any_differs(),
    })
}

/// Writes the files of [`outputs`] into `dir` (made if missing), each whole or not at all;
/// `compare.html` last, so that its presence means the rest is there.
pub fn write(dir: &Path, rendered: &Rendered, out: &CompareOutput, overwrite: bool) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| AnalysisError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let text = |name: &str, text: &str| recording::write_text(&dir.join(name), text, overwrite);
    for (name, svg) in &rendered.svgs {
        text(name, svg)?;
    }
    for (ext, format) in [("parquet", TableFormat::Parquet), ("csv", TableFormat::Csv)] {
        recording::write_table(&out.table, &dir.join(format!("bands.{ext}")), format, overwrite)?;
    }
    let json = serde_json::to_string_pretty(&out.json).map_err(|e| AnalysisError::BadSetting {
        name: "compare.json",
        reason: e.to_string(),
    })?;
    text("compare.json", &format!("{json}\n"))?;
    text("compare.md", &rendered.markdown)?;
    text("compare.html", &rendered.html)
}
