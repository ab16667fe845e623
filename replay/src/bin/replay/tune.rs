//! `replay tune`: optimal feedback gains under stability with a margin, and the stability map.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use rayon::prelude::*;
use replay::linear;
use replay::params::ParamFile;
use replay::tune::{self, Cell, Constraints, Gain, Objective, Plant};

use crate::{Model, load_params, out};

#[derive(Args)]
pub struct TuneArgs {
    #[arg(long, value_enum, default_value = "tandem")]
    model: Model,
    /// Parameter file to start from (default: MODEL.md's values).
    #[arg(long)]
    params: Option<PathBuf>,
    /// The gains to tune: kc,kk[,kcd,kkd,b_delta] (tandem) or kp,kd (force).
    #[arg(long, default_value = "kc,kk")]
    free: String,
    /// band-mean:LO-HI, band-max:LO-HI, rms:PSD.parquet[#column] (the excitation's PSD from
    /// `analyze spectra RUN.mcap --parquet F`, or a CSV with f_hz and a PSD column), or settling.
    #[arg(long, default_value = "band-mean:5-9")]
    objective: String,
    /// Every pole's real part must be below -SIGMA [1/s].
    #[arg(long, default_value_t = 0.5)]
    sigma_min: f64,
    /// Limit of the static precession under --tilt-deg of base tilt [deg] (tandem).
    #[arg(long)]
    max_precession_deg: Option<f64>,
    #[arg(long, default_value_t = 5.0)]
    tilt_deg: f64,
    /// Bounds, e.g. kc=1:500,kk=0.1:200 (default: a hundredth to a hundred times the start).
    #[arg(long)]
    bounds: Option<String>,
    /// Stability map over two gains instead of tuning: e.g. kc,kk.
    #[arg(long)]
    map: Option<String>,
    /// Map ranges, e.g. 0:400 (default: 0 to four times the start value).
    #[arg(long)]
    x_range: Option<String>,
    #[arg(long)]
    y_range: Option<String>,
    /// Grid points per axis of the map.
    #[arg(long, default_value_t = 200)]
    steps: usize,
    /// Tuned parameter file (tuning), or directory for map.parquet, map.csv, map.svg (map).
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    json: bool,
    /// Overwrite existing outputs.
    #[arg(long)]
    force: bool,
}

fn plant_of(model: Model, params: Option<&Path>) -> anyhow::Result<(Plant, ParamFile)> {
    let file = load_params(params)?;
    let plant = match model {
        Model::Tandem => Plant::Tandem(file.tandem.clone().unwrap_or_default()),
        Model::Force => Plant::Force(file.force.clone().unwrap_or_default()),
        Model::TwoAxis => bail!("--model two-axis: tune each axis as --model tandem with its own --params"),
    };
    Ok((plant, file))
}

fn gains(list: &str) -> anyhow::Result<Vec<Gain>> {
    list.split(',')
        .map(|s| {
            Gain::parse(s.trim()).with_context(|| {
                format!("--free/--map: unknown gain {s:?} (kc, kk, kcd, kkd, b_delta for tandem; kp, kd for force)")
            })
        })
        .collect()
}

fn range(name: &str, text: &str) -> anyhow::Result<(f64, f64)> {
    let (a, b) = text
        .split_once(':')
        .and_then(|(a, b)| Some((a.trim().parse::<f64>().ok()?, b.trim().parse::<f64>().ok()?)))
        .with_context(|| format!("{name} {text:?}: expected LOW:HIGH"))?;
    if !(a.is_finite() && b.is_finite() && b > a) {
        bail!("{name} {text:?}: need LOW < HIGH");
    }
    Ok((a, b))
}

/// An excitation PSD from a table: Parquet (as `analyze spectra --parquet` and `analyze
/// report` write them) or CSV, column `f_hz` and the PSD column named after `#` (default: the
/// base angle's, `psd_base_angle_rad`, else `psd_input`, else the first `psd_` column).
fn read_psd(spec: &str) -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
    let (file, want) = match spec.split_once('#') {
        Some((f, c)) => (f, Some(c)),
        None => (spec, None),
    };
    let path = Path::new(file);
    let columns: Vec<(String, Vec<f64>)> = if path.extension().is_some_and(|e| e == "csv") {
        read_csv(path)?
    } else {
        datasets::table::read_f64_columns(path)?
    };
    let get = |name: &str| columns.iter().find(|(n, _)| n == name).map(|(_, v)| v);
    let f = get("f_hz").with_context(|| format!("{file}: no f_hz column"))?;
    let names: Vec<&str> = columns.iter().map(|(n, _)| n.as_str()).collect();
    let pick = match want {
        Some(c) => c.to_string(),
        None => ["psd_base_angle_rad", "psd_input"]
            .into_iter()
            .find(|n| names.contains(n))
            .map(str::to_string)
            .or_else(|| {
                names
                    .iter()
                    .find(|n| n.starts_with("psd_") && !n.ends_with("_lo") && !n.ends_with("_hi"))
                    .map(|n| n.to_string())
            })
            .with_context(|| format!("{file}: no PSD column (columns: {})", names.join(", ")))?,
    };
    let s =
        get(&pick).with_context(|| format!("{file}: no column {pick:?} (columns: {})", names.join(", ")))?;
    let (mut fs, mut ss) = (Vec::new(), Vec::new());
    for (&a, &b) in f.iter().zip(s) {
        if !(a.is_finite() && b.is_finite() && b >= 0.0) {
            bail!("{file}: column {pick} has a value {b} at {a} Hz (a PSD is finite and >= 0)");
        }
        // DC has no |T| to tune.
        if a > 0.0 {
            fs.push(a);
            ss.push(b);
        }
    }
    if fs.len() < 2 {
        bail!("{file}: fewer than two spectral lines");
    }
    Ok((fs, ss))
}

fn read_csv(path: &Path) -> anyhow::Result<Vec<(String, Vec<f64>)>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(|h| h.trim().to_string())
        .collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
    for (n, line) in lines.enumerate() {
        for (i, v) in line.split(',').enumerate().take(header.len()) {
            let x = v
                .trim()
                .parse::<f64>()
                .with_context(|| format!("{} line {}: {v:?} is not a number", path.display(), n + 2))?;
            cols[i].push(x);
        }
    }
    Ok(header.into_iter().zip(cols).collect())
}

fn objective(text: &str) -> anyhow::Result<Objective> {
    let band = |spec: &str| -> anyhow::Result<(f64, f64)> {
        let (a, b) = spec
            .trim_end_matches("Hz")
            .split_once('-')
            .and_then(|(a, b)| Some((a.trim().parse::<f64>().ok()?, b.trim().parse::<f64>().ok()?)))
            .with_context(|| format!("--objective {text:?}: expected a band LO-HI in Hz"))?;
        if !(a > 0.0 && b > a) {
            bail!("--objective {text:?}: need 0 < LO < HI");
        }
        Ok((a, b))
    };
    Ok(match text.split_once(':') {
        Some(("band-mean", b)) => {
            let (lo_hz, hi_hz) = band(b)?;
            Objective::BandMean { lo_hz, hi_hz }
        }
        Some(("band-max", b)) => {
            let (lo_hz, hi_hz) = band(b)?;
            Objective::BandMax { lo_hz, hi_hz }
        }
        Some(("rms", file)) => {
            let (f_hz, psd) = read_psd(file)?;
            Objective::Rms { f_hz, psd }
        }
        None if text == "settling" => Objective::Settling,
        _ => bail!("--objective {text:?}: expected band-mean:LO-HI, band-max:LO-HI, rms:PSD.csv or settling"),
    })
}

fn hurwitz_text(plant: &Plant) -> (Vec<f64>, String) {
    let d = linear::hurwitz_determinants(&plant.characteristic());
    let t = d
        .iter()
        .enumerate()
        .map(|(i, v)| format!("H{} = {v:.4e}", i + 1))
        .collect::<Vec<_>>()
        .join(", ");
    (d, t)
}

pub fn run(a: &TuneArgs) -> anyhow::Result<()> {
    let (plant, file) = plant_of(a.model, a.params.as_deref())?;
    let obj = objective(&a.objective)?;
    if let Some(spec) = &a.map {
        return map(a, &plant, spec, &obj);
    }
    let free = gains(&a.free)?;
    plant.check_gains(&free)?;
    let mut bounds: Vec<(f64, f64)> = free
        .iter()
        .map(|&g| {
            let v = plant.get(g);
            if v > 0.0 {
                (v / 100.0, v * 100.0)
            } else {
                (1e-3, 1e3)
            }
        })
        .collect();
    if let Some(spec) = &a.bounds {
        for item in spec.split(',') {
            let (name, r) = item
                .split_once('=')
                .with_context(|| format!("--bounds {item:?}: expected GAIN=LOW:HIGH"))?;
            let g = Gain::parse(name.trim()).with_context(|| format!("--bounds: unknown gain {name:?}"))?;
            let i = free
                .iter()
                .position(|&f| f == g)
                .with_context(|| format!("--bounds: {name} is not in --free"))?;
            let (lo, hi) = range("--bounds", r)?;
            if lo <= 0.0 {
                bail!("--bounds {item:?}: gains are tuned on a log scale, LOW must be > 0");
            }
            bounds[i] = (lo, hi);
        }
    }
    if !(a.sigma_min >= 0.0 && a.sigma_min.is_finite()) {
        bail!("--sigma-min {}: a finite value >= 0", a.sigma_min);
    }
    let constraints = Constraints {
        sigma_min: a.sigma_min,
        max_static_precession_rad: a.max_precession_deg.map(f64::to_radians),
        tilt_rad: a.tilt_deg.to_radians(),
        bounds,
    };
    let t0 = std::time::Instant::now();
    let tuned = tune::tune(&plant, &free, &obj, &constraints)?;
    let wall_s = t0.elapsed().as_secs_f64();
    if !tuned.after.feasible() {
        bail!(
            "no feasible gains found: the best point has a pole at Re = {:.4} /s (need < -{}){}",
            tuned.after.max_re,
            a.sigma_min,
            if tuned.before.feasible() {
                ""
            } else {
                "; the starting point is infeasible too"
            }
        );
    }
    let poles = tuned.plant.poles();
    let (hurwitz, htext) = hurwitz_text(&tuned.plant);
    let mut new_file = file.clone();
    match &tuned.plant {
        Plant::Tandem(p) => new_file.tandem = Some(p.clone()),
        Plant::Force(p) => new_file.force = Some(p.clone()),
    }
    if let Some(path) = &a.out {
        if path.exists() && !a.force {
            bail!("{}: exists (pass --force to replace it)", path.display());
        }
        let mut text = format!(
            "# tuned by `replay tune --model {} --free {} --objective {}` (sigma_min {} /s)\n",
            a.model.name(),
            a.free,
            a.objective,
            a.sigma_min
        );
        text += &new_file.to_toml();
        std::fs::write(path, text).with_context(|| format!("{}", path.display()))?;
    }
    if a.json {
        let v = serde_json::json!({
            "objective": obj.describe(),
            "gains": tuned.gains.iter().map(|(g, b, t)| serde_json::json!({"gain": g.name(), "key": g.key(), "before": b, "after": t})).collect::<Vec<_>>(),
            "before": tuned.before,
            "after": tuned.after,
            "poles": poles.iter().map(|l| [l.re, l.im]).collect::<Vec<_>>(),
            "hurwitz_determinants": hurwitz,
            "iterations": tuned.iterations,
            "evaluations": tuned.evaluations,
            "wall_s": wall_s,
            "out": a.out.as_ref().map(|p| p.display().to_string()),
        });
        return out(&format!("{}\n", serde_json::to_string_pretty(&v)?));
    }
    let mut t = format!(
        "tuned {} for {} (poles left of -{} /s)\n",
        a.model.name(),
        obj.describe(),
        a.sigma_min
    );
    for (g, b, v) in &tuned.gains {
        let _ = writeln!(t, "  {:<8} {:>12.6} -> {:>12.6}   ({})", g.name(), b, v, g.key());
    }
    let _ = writeln!(
        t,
        "  objective {:.6} -> {:.6} ({:+.1} %); slowest pole Re {:.4} -> {:.4} /s",
        tuned.before.objective,
        tuned.after.objective,
        100.0 * (tuned.after.objective / tuned.before.objective - 1.0),
        tuned.before.max_re,
        tuned.after.max_re
    );
    if let Some(q) = tuned.after.static_precession_rad {
        let _ = writeln!(
            t,
            "  static precession under {} deg tilt: {:.3} deg",
            a.tilt_deg,
            q.to_degrees()
        );
    }
    let _ = writeln!(
        t,
        "  poles: {}",
        poles
            .iter()
            .map(|l| format!("{:.3}{:+.3}j", l.re, l.im))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(t, "  Hurwitz determinants: {htext}");
    let _ = writeln!(
        t,
        "  {} iterations, {} evaluations, {:.2} s",
        tuned.iterations, tuned.evaluations, wall_s
    );
    if let Some(p) = &a.out {
        let _ = writeln!(t, "wrote {}", p.display());
    }
    out(&t)
}

fn map(a: &TuneArgs, plant: &Plant, spec: &str, obj: &Objective) -> anyhow::Result<()> {
    let g = gains(spec)?;
    let [gx, gy] = g[..] else {
        bail!("--map {spec:?}: expected two gains, e.g. kc,kk");
    };
    plant.check_gains(&[gx, gy])?;
    let steps = a.steps;
    if !(2..=2000).contains(&steps) {
        bail!("--steps {steps}: 2 to 2000");
    }
    let default_range = |g: Gain| (0.0, 4.0 * plant.get(g).max(1e-3));
    let (x0, x1) = a
        .x_range
        .as_deref()
        .map_or(Ok(default_range(gx)), |r| range("--x-range", r))?;
    let (y0, y1) = a
        .y_range
        .as_deref()
        .map_or(Ok(default_range(gy)), |r| range("--y-range", r))?;
    let axis = |lo: f64, hi: f64| {
        (0..steps)
            .map(|i| lo + (hi - lo) * i as f64 / (steps - 1) as f64)
            .collect::<Vec<_>>()
    };
    let (xs, ys) = (axis(x0, x1), axis(y0, y1));
    let dir = a.out.clone().unwrap_or_else(|| PathBuf::from("map"));
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    let t0 = std::time::Instant::now();
    plant.validate()?;
    let cells: Vec<Cell> = ys
        .par_iter()
        .flat_map_iter(|&y| {
            xs.iter()
                .map(move |&x| tune::map_cell(plant, gx, x, gy, y, obj))
                .collect::<Vec<_>>()
        })
        .collect();
    let wall_s = t0.elapsed().as_secs_f64();
    let col = |f: &dyn Fn(&Cell) -> f64| cells.iter().map(f).collect::<Vec<f64>>();
    let columns = [
        (gx.name(), col(&|c| c.x)),
        (gy.name(), col(&|c| c.y)),
        ("max_re_per_s", col(&|c| c.max_re)),
        ("stable", col(&|c| f64::from(u8::from(c.stable)))),
        ("routh_sign_changes", col(&|c| c.routh_sign_changes as f64)),
        ("objective", col(&|c| c.objective)),
    ];
    let refs: Vec<(&str, &[f64])> = columns.iter().map(|(n, v)| (*n, v.as_slice())).collect();
    for (name, format) in [
        ("map.parquet", datasets::table::TableFormat::Parquet),
        ("map.csv", datasets::table::TableFormat::Csv),
    ] {
        datasets::table::write_columns(&refs, &dir.join(name), format, a.force)?;
    }
    let svg = heat_map(plant, gx, gy, &xs, &ys, &cells, obj).map_err(anyhow::Error::msg)?;
    let svg_path = dir.join("map.svg");
    if svg_path.exists() && !a.force {
        bail!("{}: exists (pass --force to replace it)", svg_path.display());
    }
    std::fs::write(&svg_path, svg).with_context(|| format!("{}", svg_path.display()))?;
    let stable = cells.iter().filter(|c| c.stable).count();
    let routh_agrees = cells
        .iter()
        .filter(|c| c.stable == (c.routh_sign_changes == 0))
        .count();
    let best = cells
        .iter()
        .filter(|c| c.stable && c.objective.is_finite())
        .min_by(|a, b| a.objective.total_cmp(&b.objective));
    if a.json {
        let v = serde_json::json!({
            "x": gx.name(), "y": gy.name(), "steps": steps, "cells": cells.len(), "stable": stable,
            "routh_agrees": routh_agrees, "wall_s": wall_s,
            "best": best.map(|c| serde_json::json!({"x": c.x, "y": c.y, "objective": c.objective})),
            "out": dir.display().to_string(),
        });
        return out(&format!("{}\n", serde_json::to_string_pretty(&v)?));
    }
    let mut t = format!(
        "map of {} over {} {x0}..{x1} x {} {y0}..{y1} ({steps} x {steps}) in {wall_s:.2} s: {stable} of {} cells stable; the Routh table agrees on {routh_agrees}\n",
        obj.describe(),
        gx.name(),
        gy.name(),
        cells.len()
    );
    if let Some(c) = best {
        let _ = writeln!(
            t,
            "  best stable cell: {} = {:.4}, {} = {:.4}, objective {:.6}",
            gx.name(),
            c.x,
            gy.name(),
            c.y,
            c.objective
        );
    }
    let _ = writeln!(t, "wrote {}/map.parquet, map.csv, map.svg", dir.display());
    out(&t)
}

/// The map as an SVG heat map: the objective (log colour scale) where stable, grey where not,
/// black on the cells at the stable region's edge, and the analytic boundary dashed.
fn heat_map(
    plant: &Plant,
    gx: Gain,
    gy: Gain,
    xs: &[f64],
    ys: &[f64],
    cells: &[Cell],
    obj: &Objective,
) -> Result<String, String> {
    use plotters::prelude::*;
    let n = xs.len();
    let (x0, x1, y0, y1) = (xs[0], xs[n - 1], ys[0], ys[ys.len() - 1]);
    let (dx, dy) = ((x1 - x0) / (n - 1) as f64, (y1 - y0) / (ys.len() - 1) as f64);
    let finite: Vec<f64> = cells
        .iter()
        .filter(|c| c.objective.is_finite() && c.objective > 0.0)
        .map(|c| c.objective.log10())
        .collect();
    let (lo, hi) = finite
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    const LEVELS: usize = 32;
    let level = |c: &Cell| -> Option<usize> {
        if !c.stable || !c.objective.is_finite() || c.objective <= 0.0 {
            return None;
        }
        let u = if hi > lo {
            (c.objective.log10() - lo) / (hi - lo)
        } else {
            0.0
        };
        Some(((u * (LEVELS - 1) as f64).round() as usize).min(LEVELS - 1))
    };
    let colour = |l: usize| {
        // From dark blue (low, good) through green to yellow (high).
        let u = l as f64 / (LEVELS - 1) as f64;
        RGBColor(
            (40.0 + 215.0 * u) as u8,
            (40.0 + 180.0 * u.sqrt()) as u8,
            (140.0 * (1.0 - u)) as u8,
        )
    };
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (900, 760)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "{} (grey: unstable, black: edge of the stable region, red dashed: analytic boundary)",
                    obj.describe()
                ),
                ("sans-serif", 15),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0 - dx / 2.0..x1 + dx / 2.0, y0 - dy / 2.0..y1 + dy / 2.0)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(format!("{} [{}]", gx.name(), gx.key()))
            .y_desc(format!("{} [{}]", gy.name(), gy.key()))
            .draw()
            .map_err(|e| e.to_string())?;
        let grey = RGBColor(200, 200, 200);
        for (j, &y) in ys.iter().enumerate() {
            let row = &cells[j * n..(j + 1) * n];
            let mut i = 0;
            while i < n {
                let l = level(&row[i]);
                let mut k = i + 1;
                while k < n && level(&row[k]) == l {
                    k += 1;
                }
                let fill = l.map_or(grey, colour);
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [
                            (xs[i] - dx / 2.0, y - dy / 2.0),
                            (xs[k - 1] + dx / 2.0, y + dy / 2.0),
                        ],
                        fill.filled(),
                    )))
                    .map_err(|e| e.to_string())?;
                i = k;
            }
        }
        // The edge: stable cells with an unstable neighbour.
        let edge: Vec<(f64, f64)> = (0..cells.len())
            .filter(|&k| {
                let (i, j) = (k % n, k / n);
                cells[k].stable
                    && [
                        (i.wrapping_sub(1), j),
                        (i + 1, j),
                        (i, j.wrapping_sub(1)),
                        (i, j + 1),
                    ]
                    .iter()
                    .any(|&(a, b)| a < n && b < ys.len() && !cells[b * n + a].stable)
            })
            .map(|k| (cells[k].x, cells[k].y))
            .collect();
        chart
            .draw_series(edge.iter().map(|&(x, y)| {
                Rectangle::new(
                    [(x - dx / 2.0, y - dy / 2.0), (x + dx / 2.0, y + dy / 2.0)],
                    BLACK.filled(),
                )
            }))
            .map_err(|e| e.to_string())?;
        // The analytic boundary where one exists in closed form.
        let line: Option<Vec<(f64, f64)>> = match (plant, gx, gy) {
            // MODEL.md 2.7's rule (exact for the ideal vertical, a guide with the pendulum).
            (Plant::Tandem(p), Gain::Kc, Gain::Kk) | (Plant::Tandem(p), Gain::Kk, Gain::Kc) => {
                let (_, rhs) = linear::tandem_stability_rule(p);
                let sum = 2.0 * p.h_n_m_s * rhs;
                Some(vec![(sum - y0, y0), (sum - y1, y1)])
            }
            (Plant::Force(p), Gain::Kp, Gain::Kd) => Some(
                ys.iter()
                    .map(|&kd| {
                        let mut q = p.clone();
                        q.k_d_n_m_s_per_rad = kd;
                        (linear::force_kp_max(&q).0, kd)
                    })
                    .collect(),
            ),
            _ => None,
        };
        if let Some(line) = line {
            chart
                .draw_series(DashedLineSeries::new(line, 8, 5, RED.stroke_width(2)))
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(s)
}
