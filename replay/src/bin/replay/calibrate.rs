//! `replay calibrate RUN.mcap`: the tandem parameters with which the model reproduces a run.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;
use datasets::{Recording, TimeRange};
use replay::calibrate::{self, Param, Settings};
use replay::params::{ParamFile, TandemParams};

use crate::{Model, load_params, out};

#[derive(Args)]
pub struct CalibrateArgs {
    /// The recording (base and frame angles of one run).
    file: PathBuf,
    #[arg(long, value_enum, default_value = "tandem")]
    model: Model,
    /// Parameters to estimate: H, k, b, kc, kk, b_delta, j_f, b_p.
    #[arg(long, default_value = "H,k,b,kc,kk")]
    free: String,
    /// Fit only over this band, e.g. 1-15Hz (default: every sample, the whole band).
    #[arg(long)]
    band: Option<String>,
    /// Start from this parameter file (it also holds every fixed parameter; default: MODEL.md's).
    #[arg(long)]
    params: Option<PathBuf>,
    #[arg(long, default_value = "/rig/samples")]
    topic: String,
    #[arg(long, default_value = "base_angle_rad")]
    input: String,
    #[arg(long, default_value = "frame_angle_rad")]
    output: String,
    /// The precession angle, fitted beside the frame angle (it pins k_c and k_k down).
    #[arg(long, default_value = "precession_angle_rad")]
    precession: String,
    /// Fit the frame angle alone.
    #[arg(long)]
    frame_only: bool,
    /// Left out at both ends [s] (the start from rest).
    #[arg(long, default_value_t = 3.0)]
    skip: f64,
    /// Write the calibrated parameter file here (for `replay --params` and `analyze report`).
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    force: bool,
    #[arg(long)]
    json: bool,
}

fn band(text: &str) -> anyhow::Result<(f64, f64)> {
    let t = text.trim().trim_end_matches("Hz").trim_end_matches("hz").trim();
    let (a, b) = t
        .split_once('-')
        .and_then(|(a, b)| Some((a.trim().parse::<f64>().ok()?, b.trim().parse::<f64>().ok()?)))
        .with_context(|| format!("--band {text:?}: expected LO-HI in Hz, e.g. 1-15Hz"))?;
    Ok((a, b))
}

/// The truth of an emulated run (its `emulator` record and `truth.toml`), for the comparison.
fn truth_of(rec: &Recording) -> Option<TandemParams> {
    let (_, emu) = rec.metadata_records().find(|(name, _)| *name == "emulator")?;
    if emu.get("profile").is_some_and(|p| p != "tandem") {
        return None;
    }
    match emu.get("truth").map(String::as_str) {
        Some("nominal") => Some(TandemParams::default()),
        _ => {
            let a = rec.attachments().iter().find(|a| a.name == "truth.toml")?;
            let f = ParamFile::parse(std::str::from_utf8(&a.data).ok()?).ok()?;
            Some(f.tandem.unwrap_or_default())
        }
    }
}

pub fn run(a: &CalibrateArgs) -> anyhow::Result<()> {
    if a.model != Model::Tandem {
        bail!("--model {}: calibration is for the tandem model", a.model.name());
    }
    let free: Vec<Param> = a
        .free
        .split(',')
        .map(|s| {
            Param::parse(s.trim()).with_context(|| {
                format!("--free: unknown parameter {s:?} (H, k, b, kc, kk, b_delta, j_f, b_p)")
            })
        })
        .collect::<anyhow::Result<_>>()?;
    let band = a.band.as_deref().map(band).transpose()?;
    if !(a.skip.is_finite() && a.skip >= 0.0) {
        bail!("--skip {}: expected seconds, 0 or more", a.skip);
    }
    if let Some(p) = &a.out
        && p.exists()
        && !a.force
    {
        bail!("{}: exists (pass --force to replace it)", p.display());
    }
    let file = load_params(a.params.as_deref())?;
    let start = file.tandem.clone().unwrap_or_default();
    let rec = Recording::open(&a.file)?;
    let cols = rec.read_columns(&a.topic, TimeRange::ALL)?;
    let field = |name: &str| {
        cols.field(name)
            .with_context(|| format!("{}: {} has no field {name:?}", a.file.display(), a.topic))
    };
    let (u, y) = (field(&a.input)?, field(&a.output)?);
    let yp = if a.frame_only {
        None
    } else {
        Some(field(&a.precession).context("pass --frame-only to fit the frame angle alone")?)
    };
    if let Some(i) = cols.seq.windows(2).position(|w| w[1] != w[0] + 1) {
        bail!(
            "{}: the device counter jumps from {} to {} at frame {}; calibration needs gap-free samples (cut the run there)",
            a.file.display(),
            cols.seq[i],
            cols.seq[i + 1],
            i + 1
        );
    }
    let n = cols.len();
    if n < 2 {
        bail!("{}: {} has {n} frames", a.file.display(), a.topic);
    }
    let span = cols.device_time_s[n - 1] - cols.device_time_s[0];
    if span.is_nan() || span <= 0.0 {
        bail!("{}: the device times do not advance", a.file.display());
    }
    let fs = (n - 1) as f64 / span;
    let started = Instant::now();
    let c = calibrate::calibrate(
        &start,
        &free,
        u,
        y,
        yp,
        fs,
        Settings {
            band_hz: band,
            skip_s: a.skip,
        },
    )?;
    let wall_s = started.elapsed().as_secs_f64();
    let truth = truth_of(&rec);
    if let Some(path) = &a.out {
        let mut new_file = file.clone();
        new_file.tandem = Some(c.params.clone());
        let mut text = format!(
            "# calibrated by `replay calibrate {} --free {}{}` on {} s at {fs:.3} Hz: fit {:.2} % -> {:.2} %\n",
            a.file.display(),
            a.free,
            a.band
                .as_deref()
                .map(|b| format!(" --band {b}"))
                .unwrap_or_default(),
            (n as f64 / fs).round(),
            c.fit_before_pct,
            c.fit_after_pct
        );
        for e in &c.estimates {
            let _ = writeln!(
                text,
                "# {} = {} ± {} (1 sigma, noise only)",
                e.key, e.value, e.std
            );
        }
        text += &new_file.to_toml();
        std::fs::write(path, text).with_context(|| format!("{}", path.display()))?;
    }
    if a.json {
        let v = serde_json::json!({
            "estimates": c.estimates.iter().map(|e| {
                let mut j = serde_json::json!({"param": e.param.name(), "key": e.key, "start": e.start, "value": e.value, "std": e.std});
                if let Some(t) = &truth {
                    j["truth"] = e.param.get(t).into();
                }
                j
            }).collect::<Vec<_>>(),
            "correlation": c.correlation,
            "fit_before_pct": c.fit_before_pct,
            "fit_after_pct": c.fit_after_pct,
            "rms_before_rad": c.rms_before_rad,
            "rms_after_rad": c.rms_after_rad,
            "samples": c.samples,
            "residuals": c.residuals,
            "fs_hz": fs,
            "band_hz": band,
            "evaluations": c.evaluations,
            "termination": c.termination,
            "wall_s": wall_s,
            "out": a.out.as_ref().map(|p| p.display().to_string()),
        });
        return out(&format!("{}\n", serde_json::to_string_pretty(&v)?));
    }
    let mut s = format!(
        "calibrated {} on {} samples of {} at {fs:.3} Hz{} ({} model evaluations, {wall_s:.2} s)\n",
        a.file.display(),
        c.samples,
        if yp.is_some() {
            "frame and precession angles"
        } else {
            "the frame angle"
        },
        band.map(|(lo, hi)| format!(", band {lo}-{hi} Hz"))
            .unwrap_or_default(),
        c.evaluations
    );
    let _ = writeln!(
        s,
        "  {:<8} {:>12} {:>12} {:>11} {:>7}{}",
        "param",
        "start",
        "estimate",
        "± 1 sigma",
        "change",
        if truth.is_some() {
            "      truth   error"
        } else {
            ""
        }
    );
    for e in &c.estimates {
        let _ = write!(
            s,
            "  {:<8} {:>12.5} {:>12.5} {:>11.2e} {:>+6.2}%",
            e.param.name(),
            e.start,
            e.value,
            e.std,
            100.0 * (e.value - e.start) / e.start
        );
        if let Some(t) = &truth {
            let tv = e.param.get(t);
            let _ = write!(s, " {tv:>10.5} {:>+6.2}%", 100.0 * (e.value - tv) / tv);
        }
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "  fit {:.2} % -> {:.2} %, residual RMS {:.3e} -> {:.3e} rad{}",
        c.fit_before_pct,
        c.fit_after_pct,
        c.rms_before_rad,
        c.rms_after_rad,
        if band.is_some() { " (in the band)" } else { "" }
    );
    let strongest = (0..c.estimates.len())
        .flat_map(|i| (0..i).map(move |j| (i, j)))
        .max_by(|x, y| {
            c.correlation[x.0][x.1]
                .abs()
                .total_cmp(&c.correlation[y.0][y.1].abs())
        });
    if let Some((i, j)) = strongest {
        let _ = writeln!(
            s,
            "  strongest correlation: {} and {} ({:+.2})",
            c.estimates[i].param.name(),
            c.estimates[j].param.name(),
            c.correlation[i][j]
        );
    }
    if let Some(p) = &a.out {
        let _ = writeln!(s, "wrote {}", p.display());
    }
    out(&s)
}
