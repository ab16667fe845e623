//! `analyze`: spectra, transmission functions and fit metrics of recordings.
//!
//! Exit codes (mapped in `main` only): 0 done (and every tolerance passed); 1 error (one line on
//! stderr); 2 bad usage; 4 finished, but a tolerance check failed.

use std::io::Write;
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
}

#[derive(Subcommand)]
enum Command {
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
        #[arg(long, default_value = "/rig/samples")]
        topic: String,
        #[arg(long, default_value = "base_angle_rad")]
        input: String,
        #[arg(long, default_value = "frame_angle_rad")]
        output: String,
        /// Band for the summary, LO-HI in Hz.
        #[arg(long, default_value = "5-9")]
        band: String,
        /// Tandem parameter file for the analytic FRF (default: MODEL.md's set).
        #[arg(long)]
        params: Option<PathBuf>,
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
        #[arg(long, default_value = "/rig/samples")]
        topic: String,
        #[arg(long, default_value = "/sim/tandem")]
        sim_topic: String,
        #[arg(long, default_value = "base_angle_rad")]
        input: String,
        #[arg(long, default_value = "frame_angle_rad")]
        output: String,
        #[command(flatten)]
        spectral: SpectralArgs,
    },
}

enum Outcome {
    Done,
    ChecksFailed,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(Outcome::Done) => ExitCode::SUCCESS,
        Ok(Outcome::ChecksFailed) => ExitCode::from(4),
        Err(e) => {
            if e.downcast_ref::<std::io::Error>()
                .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
            {
                return ExitCode::SUCCESS;
            }
            eprintln!("analyze: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn out(text: &str) -> anyhow::Result<()> {
    let mut stdout = std::io::stdout().lock();
    stdout.write_all(text.as_bytes())?;
    stdout.flush()?;
    Ok(())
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
            for name in &names {
                let x = field(&s, name, &file)?;
                not_all_zero(x, name)?;
                let c = welch.cross(x, x)?;
                let frf = Frf::from_cross(&c, welch.window());
                let (lo, hi) = psd_band(&c.pxx, frf.edof, spectral.level)?;
                let peak = c
                    .pxx
                    .iter()
                    .enumerate()
                    .skip(1)
                    .fold((0, 0.0), |m, (i, &v)| if v > m.1 { (i, v) } else { m });
                let unit = s
                    .cols
                    .fields
                    .iter()
                    .find(|f| &f.0 == name)
                    .map_or("", |f| f.1.as_str());
                text += &format!(
                    "  {:<26} {:>9} {:>8.1} {:>12.4e} {:>12.4} {:>10}\n",
                    name,
                    c.segments,
                    frf.edof,
                    metrics::rms(x),
                    c.f_hz[peak.0],
                    format!("{unit}^2/Hz")
                );
                json.insert(
                    name.clone(),
                    serde_json::json!({"f_hz": c.f_hz, "psd": c.pxx, "lo": lo, "hi": hi, "segments": c.segments, "edof": frf.edof, "unit": unit}),
                );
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
            topic,
            input,
            output,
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
            if spectral.json {
                let v = serde_json::json!({
                    "f_hz": frf.f_hz,
                    "h1_re": frf.h1.iter().map(|h| h.re).collect::<Vec<_>>(),
                    "h1_im": frf.h1.iter().map(|h| h.im).collect::<Vec<_>>(),
                    "h1_abs": frf.h1.iter().map(|h| h.norm()).collect::<Vec<_>>(),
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
            topic,
            sim_topic,
            input,
            output,
            spectral,
        } => {
            let tol = match &tolerances {
                Some(p) => {
                    Tolerances::parse(&std::fs::read_to_string(p).with_context(|| p.display().to_string())?)
                        .with_context(|| p.display().to_string())?
                }
                None => Tolerances::default(),
            };
            let band = tol.band()?;
            let m = load(&file, &topic, spectral.resample)?;
            let s = load(&sim, &sim_topic, spectral.resample)?;
            let (x, y) = (field(&m, &input, &file)?, field(&m, &output, &file)?);
            let ys = field(&s, &output, &sim)?;
            if m.cols.seq != s.cols.seq {
                bail!(
                    "{} and {}: the simulated frames are not the measured ones (device counters differ); replay this recording",
                    file.display(),
                    sim.display()
                );
            }
            not_all_zero(x, &input)?;
            let ws = settings(&spectral, m.fs_hz, m.cols.len())?;
            let welch = Welch::new(ws)?;
            let meas = Frf::from_cross(&welch.cross(x, y)?, welch.window());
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
            let pass = checks.iter().all(|c| c.pass);
            if spectral.json {
                let v = serde_json::json!({
                    "fit_percent": fit, "rms_attenuation_measured": att_m, "rms_attenuation_simulated": att_s,
                    "frf_error": frf_err, "frf_error_bins": used, "min_coherence": min_coh, "band": band,
                    "band_mean_h1_measured": bmean, "band_max_h1_measured": bmax,
                    "band_mean_h1_simulated": smean, "band_max_h1_simulated": smax,
                    "checks": checks, "pass": pass,
                });
                out(&format!("{v}\n"))?;
            } else {
                let mut t = format!("{} against {}\n{}\n", file.display(), sim.display(), m.note);
                t += &format!("fit (NRMSE, whole record, replay's initial condition)  {fit:.2} %\n");
                t +=
                    &format!("RMS attenuation {output}/{input}: measured {att_m:.5}, simulated {att_s:.5}\n");
                t += &format!(
                    "band {}-{} Hz: |H1| measured mean {bmean:.5} max {bmax:.5}; simulated mean {smean:.5} max {smax:.5}\n",
                    band.lo_hz, band.hi_hz
                );
                t += &format!(
                    "FRF error weighted by coherence ({used} bins with coherence >= {min_coh}): {frf_err:.4}\n"
                );
                for c in &checks {
                    t += &format!(
                        "{} {:<32} {:.5} {} {}\n",
                        if c.pass { "PASS" } else { "FAIL" },
                        c.name,
                        c.value,
                        c.relation,
                        c.limit
                    );
                }
                if checks.is_empty() {
                    t += "no tolerances given (--tolerances FILE): nothing to pass or fail\n";
                }
                out(&t)?;
            }
            Ok(if pass {
                Outcome::Done
            } else {
                Outcome::ChecksFailed
            })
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
