//! `analyze`: spectra, transmission functions and fit metrics of recordings.
//!
//! Exit codes (mapped in `main` only): 0 done (and every tolerance passed); 1 error (one line on
//! stderr); 2 bad usage; 4 finished, but a tolerance check failed.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use analysis::frf::{Frf, frf_band, psd_band};
use analysis::metrics::{self, Band, Check, Tolerances};
use analysis::sampling;
use analysis::spectral::{Average, C64, Detrend, Scaling, Welch, WelchSettings};
use analysis::window::WindowKind;
use anyhow::{Context, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};
use datasets::{Columns, Recording, TimeRange};
use rayon::prelude::*;

#[derive(Parser)]
#[command(
    name = "analyze",
    version,
    about = "Spectra, transmission functions and fit metrics of gyrorig recordings"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum DetrendArg {
    None,
    Constant,
    Linear,
}

/// Which channel of the measured recording, and which of its fields are the transmission's
/// input and output (shared by `frf`, `metrics`, `report` and `tui`).
#[derive(Args, Clone)]
pub struct Transmission {
    /// Channel of the measured recording.
    #[arg(long, default_value = "/rig/samples")]
    pub topic: String,
    /// Field that excites the platform: the transmission's input.
    #[arg(long, default_value = "base_angle_rad")]
    pub input: String,
    /// Field that responds: the transmission's output.
    #[arg(long, default_value = "frame_angle_rad")]
    pub output: String,
}

#[derive(Args, Clone)]
struct SpectralArgs {
    /// Segment length [samples] (default: 4096, or the largest power of two giving 8 segments).
    #[arg(long)]
    nperseg: Option<usize>,
    /// Overlap [samples] (default nperseg/2).
    #[arg(long)]
    noverlap: Option<usize>,
    /// FFT length (zero padding; default nperseg).
    #[arg(long)]
    nfft: Option<usize>,
    /// hann, hamming, blackman, flattop, boxcar, tukey[:alpha].
    #[arg(long, default_value = "hann")]
    window: String,
    #[arg(long, value_enum, default_value = "constant")]
    detrend: DetrendArg,
    /// Power spectrum [unit^2] instead of density [unit^2/Hz].
    #[arg(long)]
    spectrum: bool,
    /// Median averaging instead of the mean.
    #[arg(long)]
    median: bool,
    /// Resample onto a uniform grid when the sampling is not uniform (otherwise an error).
    #[arg(long)]
    resample: bool,
    /// Confidence level of the bands.
    #[arg(long, default_value_t = 0.95)]
    level: f64,
    #[arg(long)]
    json: bool,
    /// Also write the result as a Parquet table.
    #[arg(long, value_name = "FILE")]
    parquet: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// A recording in the terminal dashboard (measured beside simulated), played back at a
    /// pace: space pauses, arrows scroll, ? shows the keys.
    Tui(Box<tui::TuiArgs>),
    /// Welch PSD of each field of a channel, with chi-square confidence bands.
    Spectra {
        file: PathBuf,
        #[arg(long, default_value = "/rig/samples")]
        topic: String,
        /// Fields (comma-separated; default: every field).
        #[arg(long, value_delimiter = ',')]
        fields: Vec<String>,
        #[command(flatten)]
        spectral: SpectralArgs,
    },
    /// Transmission input -> output: H1, H2, coherence, bands, and the linearized model's FRF.
    Frf {
        file: PathBuf,
        #[command(flatten)]
        io: Transmission,
        /// Band for the summary, LO-HI in Hz.
        #[arg(long, default_value = "5-9")]
        band: String,
        /// Tandem parameter file for the analytic FRF (default: MODEL.md's set).
        #[arg(long)]
        params: Option<PathBuf>,
        #[command(flatten)]
        spectral: SpectralArgs,
    },
    /// The validation report: HTML (inline SVG plots) and Markdown, with Parquet/CSV tables.
    Report {
        file: PathBuf,
        #[arg(long)]
        sim: Option<PathBuf>,
        #[arg(long)]
        tolerances: Option<PathBuf>,
        /// Tandem parameter file for the analytic FRF (default: the simulation's, else MODEL.md's).
        #[arg(long)]
        params: Option<PathBuf>,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        force: bool,
        #[command(flatten)]
        io: Transmission,
        #[arg(long, default_value = "/sim/tandem")]
        sim_topic: String,
        #[command(flatten)]
        spectral: SpectralArgs,
    },
    /// Measured against simulated: fit %, RMS attenuation, FRF error weighted by coherence, band
    /// transmissibility, and pass/fail against a tolerance file.
    Metrics {
        file: PathBuf,
        /// The simulated recording (`replay RUN.mcap --out SIM.mcap`).
        #[arg(long)]
        sim: PathBuf,
        #[arg(long)]
        tolerances: Option<PathBuf>,
        #[command(flatten)]
        io: Transmission,
        #[arg(long, default_value = "/sim/tandem")]
        sim_topic: String,
        #[command(flatten)]
        spectral: SpectralArgs,
    },
}

enum Outcome {
    Done,
    ChecksFailed,
}

/// Measured against simulated.
struct Comparison {
    fit: f64,
    att_m: f64,
    att_s: f64,
    frf_err: f64,
    used: usize,
    min_coh: f64,
    band: Band,
    bmean: f64,
    bmax: f64,
    smean: f64,
    smax: f64,
    checks: Vec<Check>,
    simf: Frf,
    peak_m: f64,
    peak_s: f64,
}

#[allow(clippy::too_many_arguments)]
fn compare(
    file: &Path,
    m: &Signals,
    sim: &Path,
    s: &Signals,
    input: &str,
    output: &str,
    welch: &Welch,
    meas: &Frf,
    tol: &Tolerances,
) -> anyhow::Result<Comparison> {
    let band = tol.band()?;
    let (x, y) = (field(m, input, file)?, field(m, output, file)?);
    let ys = field(s, output, sim)?;
    if m.cols.seq != s.cols.seq {
        bail!(
            "{} and {}: the simulated frames are not the measured ones (device counters differ); replay this recording",
            file.display(),
            sim.display()
        );
    }
    let simf = Frf::from_cross(&welch.cross(x, ys)?, welch.window());
    let min_coh = tol.min_coherence.unwrap_or(0.5);
    let fit = metrics::nrmse_fit_percent(y, ys)?;
    let att_m = metrics::rms_attenuation(x, y)?;
    let att_s = metrics::rms_attenuation(x, ys)?;
    let (frf_err, used) =
        metrics::weighted_frf_error(&meas.f_hz, &meas.h1, &simf.h1, &meas.coherence, band, min_coh)?;
    let (bmean, bmax, _) = metrics::band_transmissibility(&meas.f_hz, &meas.h1, band)?;
    let (smean, smax, _) = metrics::band_transmissibility(&simf.f_hz, &simf.h1, band)?;
    let mut checks = Vec::new();
    if let Some(l) = tol.max_band_transmissibility {
        checks.push(Check::at_most("max |H1| in band", bmax, l));
    }
    if let Some(l) = tol.max_mean_band_transmissibility {
        checks.push(Check::at_most("mean |H1| in band", bmean, l));
    }
    if let Some(l) = tol.min_fit_percent {
        checks.push(Check::at_least("fit [%]", fit, l));
    }
    if let Some(l) = tol.max_frf_error {
        checks.push(Check::at_most("coherence-weighted FRF error", frf_err, l));
    }
    let peak = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let (peak_m, peak_s) = (peak(y), peak(ys));
    Ok(Comparison {
        peak_m,
        peak_s,
        fit,
        att_m,
        att_s,
        frf_err,
        used,
        min_coh,
        band,
        bmean,
        bmax,
        smean,
        smax,
        checks,
        simf,
    })
}

fn read_tolerances(path: Option<&Path>) -> anyhow::Result<Tolerances> {
    match path {
        Some(p) => Ok(Tolerances::parse(
            &std::fs::read_to_string(p).with_context(|| p.display().to_string())?,
        )
        .with_context(|| p.display().to_string())?),
        None => Ok(Tolerances::default()),
    }
}

mod tui;

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(Outcome::Done) => ExitCode::SUCCESS,
        Ok(Outcome::ChecksFailed) => ExitCode::from(4),
        Err(e) => datasets::exit_on_error("analyze", e.as_ref()),
    }
}

fn out(text: &str) -> anyhow::Result<()> {
    Ok(datasets::write_stdout(text)?)
}

/// A channel's columns with the sampling checked (or resampled), and its rate.
struct Signals {
    cols: Columns,
    fs_hz: f64,
    note: String,
}

fn load(path: &Path, topic: &str, resample: bool) -> anyhow::Result<Signals> {
    let rec = Recording::open(path)?;
    let cols = rec.read_columns(topic, TimeRange::ALL)?;
    if cols.len() < 2 {
        bail!(
            "{}: {topic} has {} frames, too few to analyze",
            path.display(),
            cols.len()
        );
    }
    let report = sampling::check(&cols.seq, &cols.device_time_s, 0.05)?;
    let mut note = format!(
        "sampling: {} frames at {:.4} Hz (device counter), max deviation {:.2e} s, {} gaps",
        report.samples,
        report.fs_hz,
        report.max_deviation_s,
        report.gaps.len()
    );
    match report.require_uniform() {
        Ok(()) => Ok(Signals {
            cols,
            fs_hz: report.fs_hz,
            note,
        }),
        Err(e) if !resample => Err(anyhow::Error::from(e).context(format!("{}: {topic}", path.display()))),
        Err(_) => {
            let fs = report.fs_hz;
            let mut r = Columns {
                topic: cols.topic.clone(),
                ..Columns::default()
            };
            for (name, unit, v) in &cols.fields {
                r.fields.push((
                    name.clone(),
                    unit.clone(),
                    sampling::resample_uniform(&cols.device_time_s, v, fs),
                ));
            }
            let n = r.fields.first().map_or(0, |f| f.2.len());
            r.device_time_s = (0..n).map(|i| cols.device_time_s[0] + i as f64 / fs).collect();
            r.seq = (0..n as u64).collect();
            note += "; RESAMPLED onto a uniform grid (linear interpolation)";
            Ok(Signals {
                cols: r,
                fs_hz: fs,
                note,
            })
        }
    }
}

fn settings(a: &SpectralArgs, fs: f64, n: usize) -> anyhow::Result<WelchSettings> {
    let nperseg = match a.nperseg {
        Some(n) => n,
        None => {
            let mut p = 4096usize;
            while p > 16 && n < 8 * p {
                p /= 2;
            }
            p
        }
    };
    Ok(WelchSettings {
        fs_hz: fs,
        window: WindowKind::parse(&a.window)?,
        symmetric_window: false,
        nperseg,
        noverlap: a.noverlap,
        nfft: a.nfft,
        detrend: match a.detrend {
            DetrendArg::None => Detrend::None,
            DetrendArg::Constant => Detrend::Constant,
            DetrendArg::Linear => Detrend::Linear,
        },
        scaling: if a.spectrum {
            Scaling::Spectrum
        } else {
            Scaling::Density
        },
        onesided: true,
        average: if a.median { Average::Median } else { Average::Mean },
    })
}

fn field<'a>(s: &'a Signals, name: &str, path: &Path) -> anyhow::Result<&'a [f64]> {
    s.cols.field(name).with_context(|| {
        format!(
            "{}: {} has no field {name:?} (fields: {})",
            path.display(),
            s.cols.topic,
            s.cols
                .fields
                .iter()
                .map(|f| f.0.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )
    })
}

fn not_all_zero(x: &[f64], name: &str) -> anyhow::Result<()> {
    if x.iter().all(|v| *v == 0.0) {
        bail!("{name} is all zero: no spectrum to estimate");
    }
    Ok(())
}

fn run(cli: Cli) -> anyhow::Result<Outcome> {
    match cli.command {
        Command::Tui(a) => {
            tui::run(*a)?;
            Ok(Outcome::Done)
        }
        Command::Spectra {
            file,
            topic,
            fields,
            spectral,
        } => {
            let s = load(&file, &topic, spectral.resample)?;
            let names: Vec<String> = if fields.is_empty() {
                s.cols.fields.iter().map(|f| f.0.clone()).collect()
            } else {
                fields
            };
            let ws = settings(&spectral, s.fs_hz, s.cols.len())?;
            let welch = Welch::new(ws)?;
            let mut json = serde_json::Map::new();
            let mut text = format!(
                "{}\n{}\nwelch: {} window, nperseg {}, noverlap {}, nfft {}, resolution {:.4} Hz\n",
                file.display(),
                s.note,
                ws.window.scipy_name(),
                ws.nperseg,
                ws.noverlap(),
                ws.nfft(),
                ws.resolution_hz()
            );
            text += &format!(
                "  {:<26} {:>9} {:>8} {:>12} {:>12} {:>10}\n",
                "field", "segments", "edof", "rms", "peak [Hz]", "unit"
            );
            // Channels are independent: estimate them in parallel, report them in order.
            let results: Vec<anyhow::Result<(String, serde_json::Value)>> = names
                .par_iter()
                .map(|name| {
                    let x = field(&s, name, &file)?;
                    not_all_zero(x, name)?;
                    let c = welch.cross(x, x)?;
                    let frf = Frf::from_cross(&c, welch.window());
                    let (lo, hi) = psd_band(&c.pxx, frf.edof, spectral.level)?;
                    let peak =
                        c.pxx.iter().enumerate().skip(1).fold((0, 0.0), |m, (i, &v)| if v > m.1 { (i, v) } else { m });
                    let unit = s.cols.fields.iter().find(|f| &f.0 == name).map_or("", |f| f.1.as_str());
                    let line = format!(
                        "  {:<26} {:>9} {:>8.1} {:>12.4e} {:>12.4} {:>10}\n",
                        name,
                        c.segments,
                        frf.edof,
                        metrics::rms(x),
                        c.f_hz[peak.0],
                        format!("{unit}^2/Hz")
                    );
                    let v = serde_json::json!({"f_hz": c.f_hz, "psd": c.pxx, "lo": lo, "hi": hi, "segments": c.segments, "edof": frf.edof, "unit": unit});
                    Ok((line, v))
                })
                .collect();
            for (name, r) in names.iter().zip(results) {
                let (line, v) = r?;
                text += &line;
                json.insert(name.clone(), v);
            }
            if let Some(path) = &spectral.parquet {
                let mut cols: Vec<(String, Vec<f64>)> = Vec::new();
                for (i, name) in names.iter().enumerate() {
                    let v = &json[name.as_str()];
                    let get = |k: &str| {
                        v[k].as_array()
                            .map(|a| a.iter().filter_map(|x| x.as_f64()).collect::<Vec<f64>>())
                            .unwrap_or_default()
                    };
                    if i == 0 {
                        cols.push(("f_hz".into(), get("f_hz")));
                    }
                    cols.push((format!("psd_{name}"), get("psd")));
                    cols.push((format!("psd_{name}_lo"), get("lo")));
                    cols.push((format!("psd_{name}_hi"), get("hi")));
                }
                let refs: Vec<(&str, &[f64])> =
                    cols.iter().map(|(n, v)| (n.as_str(), v.as_slice())).collect();
                datasets::table::write_columns(&refs, path, datasets::table::TableFormat::Parquet, false)?;
            }
            if spectral.json {
                json.insert("settings".into(), serde_json::to_value(ws)?);
                out(&format!("{}\n", serde_json::Value::Object(json)))?;
            } else {
                out(&text)?;
            }
            Ok(Outcome::Done)
        }
        Command::Frf {
            file,
            io: Transmission { topic, input, output },
            band,
            params,
            spectral,
        } => {
            let band = Band::parse(&band)?;
            let s = load(&file, &topic, spectral.resample)?;
            let (x, y) = (field(&s, &input, &file)?, field(&s, &output, &file)?);
            not_all_zero(x, &input)?;
            not_all_zero(y, &output)?;
            let ws = settings(&spectral, s.fs_hz, s.cols.len())?;
            let welch = Welch::new(ws)?;
            let frf = Frf::from_cross(&welch.cross(x, y)?, welch.window());
            let (lo, hi, phase_hw) = frf_band(&frf.h1, &frf.coherence, frf.edof, spectral.level)?;
            let p = tandem_params(params.as_deref())?;
            let analytic: Vec<C64> = frf
                .f_hz
                .iter()
                .map(|f| {
                    let t = replay::linear::tandem_transmissibility(&p, *f);
                    C64::new(t.re, t.im)
                })
                .collect();
            let (mean, max, bins) = metrics::band_transmissibility(&frf.f_hz, &frf.h1, band)?;
            let (amean, amax, _) = metrics::band_transmissibility(&frf.f_hz, &analytic, band)?;
            if let Some(path) = &spectral.parquet {
                let h1_abs: Vec<f64> = frf.h1.iter().map(|h| h.norm()).collect();
                let h2_abs: Vec<f64> = frf.h2.iter().map(|h| h.norm()).collect();
                let a_abs: Vec<f64> = analytic.iter().map(|h| h.norm()).collect();
                let (db, phase) = (frf.h1_db(), frf.h1_phase_unwrapped());
                let cols: Vec<(&str, &[f64])> = vec![
                    ("f_hz", &frf.f_hz),
                    ("h1_abs", &h1_abs),
                    ("h1_db", &db),
                    ("h1_phase_rad", &phase),
                    ("h2_abs", &h2_abs),
                    ("coherence", &frf.coherence),
                    ("h1_abs_lo", &lo),
                    ("h1_abs_hi", &hi),
                    ("model_abs", &a_abs),
                ];
                datasets::table::write_columns(&cols, path, datasets::table::TableFormat::Parquet, false)?;
            }
            if spectral.json {
                let v = serde_json::json!({
                    "f_hz": frf.f_hz,
                    "h1_re": frf.h1.iter().map(|h| h.re).collect::<Vec<_>>(),
                    "h1_im": frf.h1.iter().map(|h| h.im).collect::<Vec<_>>(),
                    "h1_abs": frf.h1.iter().map(|h| h.norm()).collect::<Vec<_>>(),
                    "h1_db": frf.h1_db(),
                    "h1_phase_rad": frf.h1_phase_unwrapped(),
                    "h2_abs": frf.h2.iter().map(|h| h.norm()).collect::<Vec<_>>(),
                    "coherence": frf.coherence,
                    "h1_abs_lo": lo, "h1_abs_hi": hi, "phase_halfwidth_rad": phase_hw,
                    "analytic_abs": analytic.iter().map(|h| h.norm()).collect::<Vec<_>>(),
                    "segments": frf.segments, "edof": frf.edof, "level": spectral.level,
                    "band": band, "band_mean_h1": mean, "band_max_h1": max,
                    "settings": ws,
                });
                out(&format!("{v}\n"))?;
            } else {
                let mut t = format!(
                    "{}\n{}\n{input} -> {output}: {} segments, edof {:.1}, resolution {:.4} Hz, {} window\n",
                    file.display(),
                    s.note,
                    frf.segments,
                    frf.edof,
                    ws.resolution_hz(),
                    ws.window.scipy_name()
                );
                t += &format!(
                    "band {}-{} Hz ({bins} bins): |H1| mean {mean:.5} max {max:.5}; linearized model mean {amean:.5} max {amax:.5}\n",
                    band.lo_hz, band.hi_hz
                );
                t += &format!(
                    "  {:>9} {:>10} {:>10} {:>10} {:>9} {:>10} {:>10}\n",
                    "f [Hz]", "|H1|", "|H2|", "phase[deg]", "coh", "band lo", "model |T|"
                );
                let phase = frf.h1_phase_unwrapped();
                for j in 0..frf.f_hz.len() {
                    if band.contains(frf.f_hz[j]) {
                        t += &format!(
                            "  {:>9.4} {:>10.5} {:>10.5} {:>10.2} {:>9.4} {:>10.5} {:>10.5}\n",
                            frf.f_hz[j],
                            frf.h1[j].norm(),
                            frf.h2[j].norm(),
                            phase[j].to_degrees(),
                            frf.coherence[j],
                            lo[j],
                            analytic[j].norm()
                        );
                    }
                }
                out(&t)?;
            }
            Ok(Outcome::Done)
        }
        Command::Metrics {
            file,
            sim,
            tolerances,
            io: Transmission { topic, input, output },
            sim_topic,
            spectral,
        } => {
            let tol = read_tolerances(tolerances.as_deref())?;
            let m = load(&file, &topic, spectral.resample)?;
            let s = load(&sim, &sim_topic, spectral.resample)?;
            let (x, y) = (field(&m, &input, &file)?, field(&m, &output, &file)?);
            not_all_zero(x, &input)?;
            let ws = settings(&spectral, m.fs_hz, m.cols.len())?;
            let welch = Welch::new(ws)?;
            let meas = Frf::from_cross(&welch.cross(x, y)?, welch.window());
            let c = compare(&file, &m, &sim, &s, &input, &output, &welch, &meas, &tol)?;
            let pass = c.checks.iter().all(|c| c.pass);
            if let Some(path) = &spectral.parquet {
                write_metrics_table(&c, path, datasets::table::TableFormat::Parquet, false)?;
            }
            if spectral.json {
                let v = serde_json::json!({
                    "fit_percent": c.fit, "rms_attenuation_measured": c.att_m, "rms_attenuation_simulated": c.att_s,
                    "frf_error": c.frf_err, "frf_error_bins": c.used, "min_coherence": c.min_coh, "band": c.band,
                    "band_mean_h1_measured": c.bmean, "band_max_h1_measured": c.bmax,
                    "band_mean_h1_simulated": c.smean, "band_max_h1_simulated": c.smax,
                    "peak_measured": c.peak_m, "peak_simulated": c.peak_s,
                    "checks": c.checks, "pass": pass,
                });
                out(&format!("{v}\n"))?;
            } else {
                let mut t = format!("{} against {}\n{}\n", file.display(), sim.display(), m.note);
                t += &metrics_text(&c, &input, &output);
                out(&t)?;
            }
            Ok(if pass {
                Outcome::Done
            } else {
                Outcome::ChecksFailed
            })
        }
        Command::Report {
            file,
            sim,
            tolerances,
            params,
            out: dir,
            force,
            io: Transmission { topic, input, output },
            sim_topic,
            spectral,
        } => {
            let job = ReportJob {
                file,
                sim,
                tolerances,
                params,
                dir,
                force,
                topic,
                sim_topic,
                input,
                output,
            };
            report(&job, &spectral)
        }
    }
}

fn tandem_params(path: Option<&Path>) -> anyhow::Result<replay::params::TandemParams> {
    match path {
        None => Ok(replay::params::TandemParams::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| p.display().to_string())?;
            let f = replay::params::ParamFile::parse(&text).with_context(|| p.display().to_string())?;
            Ok(f.tandem.unwrap_or_default())
        }
    }
}

/// The metrics as a one-row table.
fn write_metrics_table(
    c: &Comparison,
    path: &Path,
    format: datasets::table::TableFormat,
    overwrite: bool,
) -> anyhow::Result<()> {
    let values = [
        ("fit_percent", c.fit),
        ("rms_attenuation_measured", c.att_m),
        ("rms_attenuation_simulated", c.att_s),
        ("peak_measured", c.peak_m),
        ("peak_simulated", c.peak_s),
        ("frf_error", c.frf_err),
        ("frf_error_bins", c.used as f64),
        ("band_lo_hz", c.band.lo_hz),
        ("band_hi_hz", c.band.hi_hz),
        ("band_mean_h1_measured", c.bmean),
        ("band_max_h1_measured", c.bmax),
        ("band_mean_h1_simulated", c.smean),
        ("band_max_h1_simulated", c.smax),
        ("pass", if c.checks.iter().all(|k| k.pass) { 1.0 } else { 0.0 }),
    ];
    let cols: Vec<(&str, Vec<f64>)> = values.iter().map(|(n, v)| (*n, vec![*v])).collect();
    let refs: Vec<(&str, &[f64])> = cols.iter().map(|(n, v)| (*n, v.as_slice())).collect();
    Ok(datasets::table::write_columns(&refs, path, format, overwrite)?)
}

fn metrics_text(c: &Comparison, input: &str, output: &str) -> String {
    let mut t = format!(
        "fit (NRMSE, whole record, replay's initial condition)  {:.2} %\n",
        c.fit
    );
    t += &format!(
        "RMS attenuation {output}/{input}: measured {:.5}, simulated {:.5}\n",
        c.att_m, c.att_s
    );
    t += &format!(
        "band {}-{} Hz: |H1| measured mean {:.5} max {:.5}; simulated mean {:.5} max {:.5}\n",
        c.band.lo_hz, c.band.hi_hz, c.bmean, c.bmax, c.smean, c.smax
    );
    t += &format!(
        "FRF error weighted by coherence ({} bins with coherence >= {}): {:.4}\n",
        c.used, c.min_coh, c.frf_err
    );
    for ch in &c.checks {
        t += &format!(
            "{} {:<32} {:.5} {} {}\n",
            if ch.pass { "PASS" } else { "FAIL" },
            ch.name,
            ch.value,
            ch.relation,
            ch.limit
        );
    }
    if c.checks.is_empty() {
        t += "no tolerances given (--tolerances FILE): nothing to pass or fail\n";
    }
    t
}

struct ReportJob {
    file: PathBuf,
    sim: Option<PathBuf>,
    tolerances: Option<PathBuf>,
    params: Option<PathBuf>,
    dir: PathBuf,
    force: bool,
    topic: String,
    sim_topic: String,
    input: String,
    output: String,
}

fn kv(k: &str, v: impl std::fmt::Display) -> (String, String) {
    (k.to_owned(), v.to_string())
}

fn report(job: &ReportJob, spectral: &SpectralArgs) -> anyhow::Result<Outcome> {
    use analysis::report::{Curve, Plot, ReportInput, Section, Verdict};
    use datasets::table::{TableFormat, write_columns};
    let html_path = job.dir.join("report.html");
    if html_path.exists() && !job.force {
        bail!(
            "{}: already exists (use --force to overwrite)",
            html_path.display()
        );
    }
    let tol = read_tolerances(job.tolerances.as_deref())?;
    let band = tol.band()?;
    let m = load(&job.file, &job.topic, spectral.resample)?;
    let (x, y) = (
        field(&m, &job.input, &job.file)?,
        field(&m, &job.output, &job.file)?,
    );
    not_all_zero(x, &job.input)?;
    not_all_zero(y, &job.output)?;
    let ws = settings(spectral, m.fs_hz, m.cols.len())?;
    let welch = Welch::new(ws)?;
    let cross = welch.cross(x, y)?;
    let meas = Frf::from_cross(&cross, welch.window());
    let (px_lo, px_hi) = psd_band(&cross.pxx, meas.edof, spectral.level)?;
    let (py_lo, py_hi) = psd_band(&cross.pyy, meas.edof, spectral.level)?;
    let (h_lo, h_hi, _) = frf_band(&meas.h1, &meas.coherence, meas.edof, spectral.level)?;
    let rec = Recording::open(&job.file)?;
    let info = datasets::RecordingInfo::of(&rec)?;

    // The simulation, its provenance, and the parameters of the analytic FRF.
    let mut sim_data = None;
    let mut params_source = "MODEL.md defaults".to_owned();
    let mut p = replay::params::TandemParams::default();
    if let Some(sim) = &job.sim {
        let s = load(sim, &job.sim_topic, spectral.resample)?;
        let c = compare(
            &job.file,
            &m,
            sim,
            &s,
            &job.input,
            &job.output,
            &welch,
            &meas,
            &tol,
        )?;
        let prov = Recording::open(sim)?.metadata::<datasets::Provenance>()?;
        if let Some(pr) = &prov {
            if let Ok(f) = replay::params::ParamFile::parse(&pr.parameters) {
                if let Some(t) = f.tandem {
                    p = t;
                    params_source = format!("the simulation's ({})", sim.display());
                }
            }
        }
        sim_data = Some((s, c, prov));
    }
    if let Some(path) = &job.params {
        p = tandem_params(Some(path))?;
        params_source = path.display().to_string();
    }
    let analytic: Vec<C64> = meas
        .f_hz
        .iter()
        .map(|f| {
            let t = replay::linear::tandem_transmissibility(&p, *f);
            C64::new(t.re, t.im)
        })
        .collect();

    // Sections.
    let mut sections = Vec::new();
    let mut run = Section {
        title: "Run".into(),
        rows: vec![kv("file", job.file.display())],
    };
    if let Some(r) = &info.run {
        run.rows.extend([
            kv("run id", &r.run_id),
            kv("start (UTC)", &r.start_time_utc),
            kv("operator", &r.operator),
            kv("note", &r.note),
            kv("recorded with", format!("{} {}", r.tool, r.tool_version)),
        ]);
    }
    if let Some(rig) = &info.rig {
        run.rows.extend([
            kv("rig profile", &rig.profile),
            kv("source", &rig.source),
            kv("nominal rate [Hz]", rig.sample_rate_hz),
        ]);
    }
    sections.push(run);
    let mut health = Section {
        title: "Acquisition health".into(),
        rows: vec![kv("sampling check", &m.note)],
    };
    match &info.health {
        Some(h) => health.rows.extend([
            kv("frames", h.frames),
            kv(
                "rate from the device counter [Hz]",
                format!("{:.4}", h.fs_device_hz),
            ),
            kv(
                "jitter rms / max [s]",
                format!("{:.3e} / {:.3e}", h.jitter_rms_s, h.jitter_max_s),
            ),
            kv(
                "gaps (frames missing)",
                format!("{} ({})", h.gaps, h.frames_missing),
            ),
            kv("CRC failures", h.crc_failures),
            kv("resyncs", h.resyncs),
            kv("drops", h.drops),
            kv("rebuilt by recover", h.recovered),
        ]),
        None => health.rows.push(kv("health record", "none in the recording")),
    }
    sections.push(health);
    sections.push(Section {
        title: "Analysis settings".into(),
        rows: vec![
            kv("input -> output", format!("{} -> {}", job.input, job.output)),
            kv("window", ws.window.scipy_name()),
            kv(
                "nperseg / noverlap / nfft",
                format!("{} / {} / {}", ws.nperseg, ws.noverlap(), ws.nfft()),
            ),
            kv("resolution [Hz]", format!("{:.4}", ws.resolution_hz())),
            kv("averages (segments)", meas.segments),
            kv("equivalent degrees of freedom", format!("{:.1}", meas.edof)),
            kv("confidence level", spectral.level),
            kv("band [Hz]", format!("{}-{}", band.lo_hz, band.hi_hz)),
            kv("analytic FRF parameters", &params_source),
        ],
    });
    let (bmean, bmax, _) = metrics::band_transmissibility(&meas.f_hz, &meas.h1, band)?;
    let (amean, amax, _) = metrics::band_transmissibility(&meas.f_hz, &analytic, band)?;
    let mut fit = Section {
        title: "Fit metrics".into(),
        rows: vec![
            kv(
                "|H1| measured in band, mean / max",
                format!("{bmean:.5} / {bmax:.5}"),
            ),
            kv(
                "|T| linearized model in band, mean / max",
                format!("{amean:.5} / {amax:.5}"),
            ),
            kv(
                "RMS attenuation measured",
                format!("{:.5}", metrics::rms_attenuation(x, y)?),
            ),
        ],
    };
    let mut verdicts = Vec::new();
    let mut pass = true;
    if let Some((_, c, prov)) = &sim_data {
        fit.rows.extend([
            kv("fit (NRMSE, whole record) [%]", format!("{:.2}", c.fit)),
            kv("RMS attenuation simulated", format!("{:.5}", c.att_s)),
            kv(
                "peak output, measured / simulated",
                format!("{:.4e} / {:.4e}", c.peak_m, c.peak_s),
            ),
            kv(
                "|H1| simulated in band, mean / max",
                format!("{:.5} / {:.5}", c.smean, c.smax),
            ),
            kv(
                &format!(
                    "FRF error weighted by coherence ({} bins, coherence >= {})",
                    c.used, c.min_coh
                ),
                format!("{:.4}", c.frf_err),
            ),
        ]);
        for ch in &c.checks {
            verdicts.push(Verdict {
                name: ch.name.clone(),
                value: format!("{:.5}", ch.value),
                limit: format!("{} {}", ch.relation, ch.limit),
                pass: ch.pass,
            });
        }
        pass = c.checks.iter().all(|c| c.pass);
        if let Some(pr) = prov {
            let mut rows = vec![
                kv(
                    "simulation file",
                    job.sim
                        .as_ref()
                        .map(|s| s.display().to_string())
                        .unwrap_or_default(),
                ),
                kv("input file", &pr.input_file),
                kv("input sha256", &pr.input_sha256),
                kv("model", &pr.model),
                kv("solver", &pr.solver),
                kv("parameters", pr.parameters.replace('\n', "; ")),
                kv("output sha256", &pr.output_sha256),
                kv("replay version", &pr.tool_version),
            ];
            rows.extend(pr.settings.iter().map(|(k, v)| kv(k, v)));
            sections.push(Section {
                title: "Provenance of the simulation".into(),
                rows,
            });
        }
    }
    sections.insert(2, fit);
    sections.push(Section {
        title: "This report".into(),
        rows: vec![
            kv("analyze version", env!("CARGO_PKG_VERSION")),
            kv("recording sha256", datasets::file_sha256(&job.file)?),
        ],
    });

    // Plots.
    let deg = |v: &[f64]| v.iter().map(|r| r.to_degrees()).collect::<Vec<_>>();
    let t0 = m.cols.device_time_s[0];
    let n_show = (10.0 * m.fs_hz) as usize;
    let n_show = n_show.min(m.cols.len());
    let stride = (n_show / 3000).max(1);
    let idx: Vec<usize> = (0..n_show).step_by(stride).collect();
    let t: Vec<f64> = idx.iter().map(|&i| m.cols.device_time_s[i] - t0).collect();
    let pick = |v: &[f64]| idx.iter().map(|&i| v[i].to_degrees()).collect::<Vec<_>>();
    let mut trace = vec![Curve {
        label: format!("{} measured", job.output),
        x: t.clone(),
        y: pick(y),
        band: None,
    }];
    if let Some((s, _, _)) = &sim_data {
        trace.push(Curve {
            label: format!("{} simulated", job.output),
            x: t.clone(),
            y: pick(field(
                s,
                &job.output,
                job.sim.as_deref().unwrap_or(Path::new("")),
            )?),
            band: None,
        });
    }
    let f = &meas.f_hz;
    let pos: Vec<usize> = (1..f.len()).collect();
    let sel = |v: &[f64]| pos.iter().map(|&i| v[i]).collect::<Vec<_>>();
    let fx = sel(f);
    let mut mag = vec![
        Curve {
            label: "H1 measured".into(),
            x: fx.clone(),
            y: sel(&meas.h1.iter().map(|h| h.norm()).collect::<Vec<_>>()),
            band: Some((sel(&h_lo), sel(&h_hi))),
        },
        Curve {
            label: "linearized model".into(),
            x: fx.clone(),
            y: sel(&analytic.iter().map(|h| h.norm()).collect::<Vec<_>>()),
            band: None,
        },
    ];
    let mut phase = vec![
        Curve {
            label: "H1 measured".into(),
            x: fx.clone(),
            y: sel(&deg(&meas.h1_phase_unwrapped())),
            band: None,
        },
        Curve {
            label: "linearized model".into(),
            x: fx.clone(),
            y: sel(&deg(&analysis::frf::unwrap(
                &analytic.iter().map(|h| h.arg()).collect::<Vec<_>>(),
            ))),
            band: None,
        },
    ];
    let mut coh = vec![Curve {
        label: "measured".into(),
        x: fx.clone(),
        y: sel(&meas.coherence),
        band: None,
    }];
    if let Some((_, c, _)) = &sim_data {
        mag.insert(
            1,
            Curve {
                label: "H1 simulated".into(),
                x: fx.clone(),
                y: sel(&c.simf.h1.iter().map(|h| h.norm()).collect::<Vec<_>>()),
                band: None,
            },
        );
        phase.insert(
            1,
            Curve {
                label: "H1 simulated".into(),
                x: fx.clone(),
                y: sel(&deg(&c.simf.h1_phase_unwrapped())),
                band: None,
            },
        );
        coh.push(Curve {
            label: "simulated".into(),
            x: fx.clone(),
            y: sel(&c.simf.coherence),
            band: None,
        });
    }
    let unit = |name: &str| {
        m.cols
            .fields
            .iter()
            .find(|f| f.0 == name)
            .map_or(String::new(), |f| f.1.clone())
    };
    let plots = vec![
        Plot {
            name: "base".into(),
            title: format!("{} (first {:.0} s)", job.input, t.last().copied().unwrap_or(0.0)),
            x_label: "t [s]".into(),
            y_label: "[deg]".into(),
            log_x: false,
            log_y: false,
            curves: vec![Curve {
                label: format!("{} measured", job.input),
                x: t.clone(),
                y: pick(x),
                band: None,
            }],
        },
        Plot {
            name: "traces".into(),
            title: format!("{} measured and simulated", job.output),
            x_label: "t [s]".into(),
            y_label: "[deg]".into(),
            log_x: false,
            log_y: false,
            curves: trace,
        },
        Plot {
            name: "psd".into(),
            title: format!("PSD with {:.0} % confidence bands", 100.0 * spectral.level),
            x_label: "f [Hz]".into(),
            y_label: format!("[{}^2/Hz]", unit(&job.input)),
            log_x: true,
            log_y: true,
            curves: vec![
                Curve {
                    label: job.input.clone(),
                    x: fx.clone(),
                    y: sel(&cross.pxx),
                    band: Some((sel(&px_lo), sel(&px_hi))),
                },
                Curve {
                    label: job.output.clone(),
                    x: fx.clone(),
                    y: sel(&cross.pyy),
                    band: Some((sel(&py_lo), sel(&py_hi))),
                },
            ],
        },
        Plot {
            name: "frf_magnitude".into(),
            title: format!("|H| {} -> {}", job.input, job.output),
            x_label: "f [Hz]".into(),
            y_label: "|H| [1]".into(),
            log_x: true,
            log_y: true,
            curves: mag,
        },
        Plot {
            name: "frf_phase".into(),
            title: "phase".into(),
            x_label: "f [Hz]".into(),
            y_label: "[deg]".into(),
            log_x: true,
            log_y: false,
            curves: phase,
        },
        Plot {
            name: "coherence".into(),
            title: "coherence".into(),
            x_label: "f [Hz]".into(),
            y_label: "gamma^2".into(),
            log_x: true,
            log_y: false,
            curves: coh,
        },
    ];
    let title = format!(
        "Validation report: {}",
        info.run
            .as_ref()
            .map_or_else(|| job.file.display().to_string(), |r| r.run_id.clone())
    );
    let rendered = analysis::report::render(&ReportInput {
        title,
        sections,
        verdicts: verdicts.clone(),
        plots,
    })
    .map_err(|e| anyhow::anyhow!("drawing the plots: {e}"))?;

    std::fs::create_dir_all(&job.dir).with_context(|| job.dir.display().to_string())?;
    let write = |name: &str, text: &str| -> anyhow::Result<()> {
        let path = job.dir.join(name);
        std::fs::write(&path, text).with_context(|| path.display().to_string())
    };
    write("report.html", &rendered.html)?;
    write("report.md", &rendered.markdown)?;
    for (name, text) in &rendered.svgs {
        write(name, text)?;
    }
    let h1_abs: Vec<f64> = meas.h1.iter().map(|h| h.norm()).collect();
    let h1_phase = meas.h1_phase_unwrapped();
    let a_abs: Vec<f64> = analytic.iter().map(|h| h.norm()).collect();
    let frf_cols: Vec<(&str, &[f64])> = vec![
        ("f_hz", f),
        ("h1_abs", &h1_abs),
        ("h1_abs_lo", &h_lo),
        ("h1_abs_hi", &h_hi),
        ("h1_phase_rad", &h1_phase),
        ("coherence", &meas.coherence),
        ("model_abs", &a_abs),
    ];
    let spectra_cols: Vec<(&str, &[f64])> = vec![
        ("f_hz", f),
        ("psd_input", &cross.pxx),
        ("psd_input_lo", &px_lo),
        ("psd_input_hi", &px_hi),
        ("psd_output", &cross.pyy),
        ("psd_output_lo", &py_lo),
        ("psd_output_hi", &py_hi),
    ];
    for (stem, cols) in [("frf", &frf_cols), ("spectra", &spectra_cols)] {
        write_columns(
            cols,
            &job.dir.join(format!("{stem}.parquet")),
            TableFormat::Parquet,
            true,
        )?;
        write_columns(cols, &job.dir.join(format!("{stem}.csv")), TableFormat::Csv, true)?;
    }
    if let Some((_, c, _)) = &sim_data {
        write_metrics_table(c, &job.dir.join("metrics.parquet"), TableFormat::Parquet, true)?;
        write_metrics_table(c, &job.dir.join("metrics.csv"), TableFormat::Csv, true)?;
    }
    out(&format!(
        "wrote {} (plots inline), {} and {} SVG plots, frf, spectra (and with --sim metrics) tables (.parquet, .csv) to {}{}\n",
        html_path.display(),
        job.dir.join("report.md").display(),
        rendered.svgs.len(),
        job.dir.display(),
        match (&sim_data, verdicts.is_empty(), pass) {
            (None, _, _) => "",
            (Some(_), true, _) => "; no tolerances given, nothing to pass or fail",
            (Some(_), false, true) => "; verdict PASS",
            (Some(_), false, false) => "; verdict FAIL",
        }
    ))?;
    Ok(if pass {
        Outcome::Done
    } else {
        Outcome::ChecksFailed
    })
}
