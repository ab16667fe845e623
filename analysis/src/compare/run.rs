//! `analyze compare`'s reading and computing: each run's transmission (read whole or streamed,
//! as the other commands do), the grids checked equal, the band comparison, and with
//! simulations each run's fit metrics.

use std::path::{Path, PathBuf};

use crate::commands;
use crate::compare::{BandComparison, compare_bands};
use crate::error::{AnalysisError, Result};
use crate::frf::{Frf, frf_band};
use crate::metrics::{self, Band};
use crate::recording::{self, Integrity, Signals};
use crate::spectral::{Average, SpectralOptions, Welch, WelchSettings};
use crate::stream::StreamMode;
use crate::validation::Comparison;
use datasets::Recording;

/// What `analyze compare` was asked.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareJob {
    /// The runs, the reference first.
    pub runs: Vec<PathBuf>,
    /// None, or one simulated recording per run, in order.
    pub sims: Vec<PathBuf>,
    pub bands: Vec<Band>,
    pub tolerances: Option<PathBuf>,
    pub dir: PathBuf,
    pub force: bool,
    pub topic: String,
    pub sim_topic: String,
    pub input: String,
    pub output: String,
}

/// One run: its transmission, its |H1| band, and with a simulation the fit metrics.
#[derive(Debug, Clone)]
pub struct RunData {
    pub path: PathBuf,
    /// The run id recorded in the file, else its file name (made unique).
    pub label: String,
    /// The notes of the run's and its simulation's recordings that are not whole.
    pub integrity: Vec<Integrity>,
    pub settings: WelchSettings,
    pub frf: Frf,
    /// |H1| confidence band per bin at the level.
    pub h1_band: (Vec<f64>, Vec<f64>),
    pub sim: Option<(PathBuf, Comparison)>,
    /// Mean simulated |H1| per band (with a simulation).
    pub sim_band_h1: Vec<f64>,
}

/// Everything the outputs show.
#[derive(Debug, Clone)]
pub struct CompareData {
    pub job: CompareJob,
    pub level: f64,
    pub runs: Vec<RunData>,
    pub bands: BandComparison,
}

impl CompareData {
    /// The recordings read that are not whole (runs and simulations).
    pub fn integrity(&self) -> Vec<&Integrity> {
        self.runs.iter().flat_map(|r| &r.integrity).collect()
    }
}

/// The transmission of one loaded channel, read whole or streamed.
fn transmission(
    s: &Signals,
    input: &str,
    output: &str,
    opts: &SpectralOptions,
) -> Result<(WelchSettings, Frf)> {
    let (ws, welch, cross, _) = commands::cross_spectra(s, input, output, opts)?;
    Ok((ws, Frf::from_cross(&cross, welch.window())))
}

fn label_of(path: &Path) -> String {
    let id = Recording::open(path)
        .ok()
        .and_then(|r| datasets::RecordingInfo::of(&r).ok())
        .and_then(|i| i.run)
        .map(|r| r.run_id)
        .filter(|id| !id.trim().is_empty());
    id.unwrap_or_else(|| {
        path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    })
}

/// Labels made unique: a repeated one gets its file's path after it.
fn unique(labels: Vec<String>, paths: &[PathBuf]) -> Vec<String> {
    labels
        .iter()
        .zip(paths)
        .map(|(l, p)| {
            if labels.iter().filter(|m| *m == l).count() > 1 {
                format!("{l} ({})", p.display())
            } else {
                l.clone()
            }
        })
        .collect()
}

/// The two grids agree: as many bins, each within 1 % of the resolution.
fn same_grid(a: &Frf, b: &Frf, resolution_hz: f64) -> bool {
    a.f_hz.len() == b.f_hz.len()
        && a.f_hz
            .iter()
            .zip(&b.f_hz)
            .all(|(x, y)| (x - y).abs() <= 0.01 * resolution_hz)
}

/// Reads every run (and simulation), checks the grids and computes the comparison. Unless
/// `force`, an output that exists already is an error first.
pub fn gather(
    job: &CompareJob,
    opts: &SpectralOptions,
    resample: bool,
    mode: StreamMode,
) -> Result<CompareData> {
    if job.runs.len() < 2 {
        return Err(AnalysisError::TooFewRuns { got: job.runs.len() });
    }
    if !job.sims.is_empty() && job.sims.len() != job.runs.len() {
        return Err(AnalysisError::SimCount {
            runs: job.runs.len(),
            sims: job.sims.len(),
        });
    }
    // The test assumes independent runs: one file given twice is not two runs.
    for (i, a) in job.runs.iter().enumerate() {
        let same = |b: &PathBuf| match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
            (Ok(x), Ok(y)) => x == y,
            _ => a == b,
        };
        if let Some(b) = job.runs[i + 1..].iter().find(|b| same(b)) {
            return Err(AnalysisError::BadSetting {
                name: "runs",
                reason: format!(
                    "{} and {} are the same file: the test compares independent runs",
                    a.display(),
                    b.display()
                ),
            });
        }
    }
    if opts.average != Average::Mean {
        return Err(AnalysisError::BadSetting {
            name: "average",
            reason: format!(
                "the difference test assumes linear averaging, not {} (compare supports no other)",
                opts.average
            ),
        });
    }
    if !job.force
        && let Some(path) = super::outputs()
            .into_iter()
            .map(|n| job.dir.join(n))
            .find(|p| p.symlink_metadata().is_ok())
    {
        return Err(AnalysisError::OutputExists { path });
    }
    let tol = recording::read_tolerances(job.tolerances.as_deref())?;
    let labels = unique(job.runs.iter().map(|p| label_of(p)).collect(), &job.runs);
    let mut runs: Vec<RunData> = Vec::with_capacity(job.runs.len());
    for (i, (path, label)) in job.runs.iter().zip(labels).enumerate() {
        let s = recording::load_with(path, &job.topic, recording::Sampling::of(resample, false), mode)?;
        let (settings, frf) = transmission(&s, &job.input, &job.output, opts)?;
        // One grid and one segmenting: the bins' correlation is computed once, from the
        // reference's window, step and FFT length.
        if let Some(first) = runs.first()
            && (!same_grid(&first.frf, &frf, first.settings.resolution_hz())
                || (
                    first.settings.nperseg,
                    first.settings.noverlap(),
                    first.settings.nfft(),
                ) != (settings.nperseg, settings.noverlap(), settings.nfft()))
        {
            return Err(AnalysisError::GridsDiffer {
                reference: first.path.clone(),
                other: path.clone(),
                reference_grid: grid(&first.frf, &first.settings),
                other_grid: grid(&frf, &settings),
            });
        }
        let h1_band = {
            let (lo, hi, _) = frf_band(&frf.h1, &frf.coherence, frf.edof, opts.level)?;
            (lo, hi)
        };
        let mut integrity: Vec<Integrity> = s.integrity.iter().cloned().collect();
        let sim = match job.sims.get(i) {
            None => None,
            Some(sim_path) => {
                let sim = recording::load_with(
                    sim_path,
                    &job.sim_topic,
                    recording::Sampling::of(resample, false),
                    mode,
                )?;
                integrity.extend(sim.integrity.iter().cloned());
                let (c, _) = commands::metrics(&s, &sim, &job.input, &job.output, &tol, opts)?;
                Some((sim_path.clone(), c))
            }
        };
        let sim_band_h1 = match &sim {
            None => Vec::new(),
            Some((_, c)) => job
                .bands
                .iter()
                .map(|b| metrics::band_transmissibility(&c.simulated.f_hz, &c.simulated.h1, *b).map(|m| m.0))
                .collect::<Result<Vec<_>>>()?,
        };
        runs.push(RunData {
            path: path.clone(),
            label,
            integrity,
            settings,
            frf,
            h1_band,
            sim,
            sim_band_h1,
        });
    }
    let ws = runs[0].settings;
    let welch = Welch::new(ws)?;
    let frfs: Vec<&Frf> = runs.iter().map(|r| &r.frf).collect();
    let bands = compare_bands(
        &frfs,
        welch.window(),
        ws.nperseg - ws.noverlap(),
        ws.nfft(),
        ws.fs_hz / 2.0,
        &job.bands,
        opts.level,
    )?;
    Ok(CompareData {
        job: job.clone(),
        level: opts.level,
        runs,
        bands,
    })
}

/// "2049 bins of 0.2441 Hz (fs 1000 Hz)".
fn grid(frf: &Frf, ws: &WelchSettings) -> String {
    format!(
        "{} bins of {:.4} Hz (fs {} Hz, nperseg {}, noverlap {}, nfft {})",
        frf.f_hz.len(),
        ws.resolution_hz(),
        ws.fs_hz,
        ws.nperseg,
        ws.noverlap(),
        ws.nfft()
    )
}
