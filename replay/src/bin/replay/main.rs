//! `replay`: drive recorded excitation through a simulated platform and write the simulated
//! channels with provenance; print a model's modes; run the papers' scenarios.
//!
//! Exit codes (mapped in `main` only): 0 done; 1 error (one line per failure on stderr; in a
//! batch the other jobs are still written); 2 bad usage.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};
use datasets::{
    ChannelLayout, Field, Frame, Provenance, Recording, RigInfo, RunInfo, TimeRange, WriterOptions,
};
use rayon::prelude::*;
use replay::engine::{self, InitialCondition, Interpolation, ReplaySettings};
use replay::integrate::Integrator;
use replay::linear;
use replay::params::{ForceParams, ParamFile, TandemParams, TwoAxisParams};
use replay::{ReplayError, scenario};
use sha2::Digest;

mod calibrate;
mod tune;

#[derive(Parser)]
#[command(
    name = "replay",
    version,
    about = "Replay recorded excitation through a simulated platform (gyrorig)",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Model {
    Tandem,
    Force,
    /// Two decoupled tandem axes (fields base_angle_outer_rad and base_angle_inner_rad).
    TwoAxis,
}

impl Model {
    fn name(self) -> &'static str {
        match self {
            Model::Tandem => "tandem",
            Model::Force => "force",
            Model::TwoAxis => "two_axis",
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Method {
    Tsit5,
    Dopri5,
    Rk4,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Interp {
    Linear,
    Zoh,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Initial {
    Rest,
    Static,
}

#[derive(Args)]
struct RunArgs {
    /// Recordings to replay.
    inputs: Vec<PathBuf>,
    /// Replay every recording below DIR (files ending in .sim.mcap are skipped).
    #[arg(long, value_name = "DIR")]
    batch: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "tandem")]
    model: Model,
    /// Parameter file (TOML, [tandem] / [force] tables); default: MODEL.md's PROPOSED set.
    #[arg(long, value_name = "FILE")]
    params: Option<PathBuf>,
    /// Several parameter files: every input is replayed with each (in parallel).
    #[arg(long, value_name = "FILE", num_args = 1.., conflicts_with = "params")]
    sweep: Vec<PathBuf>,
    /// Output file (one job) or directory (several); default: beside the input, *.sim.mcap.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Channel with the excitation (default: the first /excitation or /rig channel with the field).
    #[arg(long)]
    topic: Option<String>,
    /// Field with the excitation (default: base_angle_rad for tandem, body_angle_rad for force).
    #[arg(long)]
    field: Option<String>,
    #[arg(long, value_enum, default_value = "tsit5")]
    integrator: Method,
    #[arg(long, default_value_t = 1e-8)]
    rtol: f64,
    #[arg(long, default_value_t = 1e-10)]
    atol: f64,
    /// RK4 step [s].
    #[arg(long, default_value_t = 1e-4)]
    dt: f64,
    #[arg(long, value_enum, default_value = "linear")]
    interpolation: Interp,
    #[arg(long, value_enum, default_value = "rest")]
    initial: Initial,
    /// Replay across gaps of the device counter (interpolating over them).
    #[arg(long)]
    allow_gaps: bool,
    /// Overwrite existing outputs.
    #[arg(long)]
    force: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Modes, natural and nutation frequencies and the stability verdict of a model.
    Modes {
        #[arg(long, value_enum, default_value = "tandem")]
        model: Model,
        #[arg(long)]
        params: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Feedback gains that minimize an objective under stability with a margin, or (--map) the
    /// stability map over two gains.
    Tune(Box<tune::TuneArgs>),
    /// Estimate model parameters from a recorded run (output error, Levenberg-Marquardt), with
    /// their uncertainty and the fit before and after; writes a parameter file.
    Calibrate(Box<calibrate::CalibrateArgs>),
    /// The papers' scenarios, without a recording.
    Scenario {
        /// force-lock, force-sine, force-rate, tandem-sweep, tandem-tilt, tandem-stiction, or all.
        name: String,
        #[arg(long)]
        params: Option<PathBuf>,
        /// Write the scenario's time series to this MCAP file.
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        json: bool,
        #[arg(long)]
        force: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => datasets::exit_on_error("replay", e.as_ref()),
    }
}

fn out(text: &str) -> anyhow::Result<()> {
    Ok(datasets::write_stdout(text)?)
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Some(Command::Modes { model, params, json }) => modes(model, params.as_deref(), json),
        Some(Command::Tune(args)) => tune::run(&args),
        Some(Command::Calibrate(args)) => calibrate::run(&args),
        Some(Command::Scenario {
            name,
            params,
            out: path,
            json,
            force,
        }) => scenarios(&name, params.as_deref(), path.as_deref(), json, force),
        None => replay_files(&cli.run),
    }
}

fn load_params(path: Option<&Path>) -> anyhow::Result<ParamFile> {
    match path {
        None => Ok(ParamFile {
            tandem: Some(TandemParams::default()),
            force: Some(ForceParams::default()),
            two_axis: Some(TwoAxisParams::default()),
        }),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
            let mut file = ParamFile::parse(&text).with_context(|| format!("{}", p.display()))?;
            file.tandem.get_or_insert_with(TandemParams::default);
            file.force.get_or_insert_with(ForceParams::default);
            file.two_axis.get_or_insert_with(TwoAxisParams::default);
            Ok(file)
        }
    }
}

fn modes(model: Model, params: Option<&Path>, json: bool) -> anyhow::Result<()> {
    let file = load_params(params)?;
    let source = params.map_or("MODEL.md defaults".to_owned(), |p| p.display().to_string());
    let (report, text) = match model {
        Model::Tandem => tandem_modes(&file.tandem.unwrap_or_default(), "tandem", &source)?,
        Model::TwoAxis => {
            let two = file.two_axis.unwrap_or_default();
            let (outer, outer_text) = tandem_modes(&two.outer, "two-axis, outer axis", &source)?;
            let (inner, inner_text) = tandem_modes(&two.inner, "two-axis, inner axis", &source)?;
            (
                serde_json::json!({"outer": outer, "inner": inner}),
                format!("{outer_text}\n{inner_text}"),
            )
        }
        Model::Force => {
            let p = file.force.unwrap_or_default();
            p.validate()?;
            let p3 = linear::force_p3(&p);
            let roots = p3.roots();
            let m = linear::modes(&roots);
            let routh = linear::routh(&p3);
            let (kp_max, f_c) = linear::force_kp_max(&p);
            let stable = routh.stable();
            let report = serde_json::json!({
                "model": "force", "parameters": source,
                "nutation_frequency_hz_open_loop": linear::force_nutation_hz(&p),
                "modes": m, "p3_high_first": p3.high_first(), "routh": routh,
                "kp_max_n_m_per_rad": kp_max, "crossing_frequency_hz": f_c, "stable": stable,
            });
            let mut t = format!("model force ({source}), controller {:?}\n", p.controller);
            t += &format!(
                "open-loop nutation        {:.4} Hz\n",
                linear::force_nutation_hz(&p)
            );
            t += &modes_table(&m);
            t += &format!("P3 (s^3 .. s^0): {:?}\n", p3.high_first());
            t += &format!(
                "k_p,max = {kp_max:.4} N m/rad (k_d = {}), crossing at {f_c:.4} Hz\n",
                p.k_d_n_m_s_per_rad
            );
            t += &format!("verdict: {}\n", if stable { "STABLE" } else { "UNSTABLE" });
            (report, t)
        }
    };
    if json {
        out(&format!("{}\n", serde_json::to_string_pretty(&report)?))
    } else {
        out(&text)
    }
}

fn tandem_modes(p: &TandemParams, label: &str, source: &str) -> anyhow::Result<(serde_json::Value, String)> {
    p.validate()?;
    let ss = match p.spring {
        replay::params::SpringModel::Servo => linear::tandem_servo_state_space(p),
        _ => linear::tandem_state_space(p),
    };
    let eig = linear::eigenvalues(&ss.a);
    let m = linear::modes(&eig);
    let delta = linear::tandem_polys(p).delta;
    let routh = linear::routh(&delta);
    let (lhs, rhs) = linear::tandem_stability_rule(p);
    let stable = eig.iter().all(|l| l.re < 0.0);
    let report = serde_json::json!({
        "model": label, "parameters": source,
        "passive_frequency_hz": linear::tandem_passive_hz(p),
        "nutation_frequency_hz_approx": linear::tandem_nutation_hz(p),
        "modes": m,
        "characteristic_polynomial_high_first": delta.high_first(),
        "routh": routh,
        "stability_rule": {"feedback_rate_per_s": lhs, "damping_rate_per_s": rhs, "holds": lhs < rhs},
        "stable": stable,
    });
    let mut t = format!("model {label} ({source})\n");
    t += &format!(
        "no-gyro frame frequency   {:.4} Hz\n",
        linear::tandem_passive_hz(p)
    );
    t += &format!(
        "nutation (approximation)  {:.4} Hz\n",
        linear::tandem_nutation_hz(p)
    );
    t += &modes_table(&m);
    t += &format!(
        "characteristic polynomial (s^n .. s^0): {:?}\n",
        delta.high_first()
    );
    t += &format!(
        "Routh first column: {:?}, {} sign changes\n",
        routh
            .first_column
            .iter()
            .map(|v| format!("{v:.6e}"))
            .collect::<Vec<_>>(),
        routh.sign_changes
    );
    t += &format!(
        "stability rule (k_c + k_k)/2H = {lhs:.4} /s {} b/J_x + b_d/J_d = {rhs:.4} /s\n",
        if lhs < rhs { "<" } else { ">=" }
    );
    t += &format!("verdict: {}\n", if stable { "STABLE" } else { "UNSTABLE" });
    Ok((report, t))
}

fn modes_table(m: &[linear::Mode]) -> String {
    let mut t = "modes (one line per real pole or complex pair):\n      Re [1/s]     Im [1/s]    f_n [Hz]   f_d [Hz]    zeta\n".to_owned();
    for m in m {
        t += &format!(
            "  {:>12.4} {:>12.4} {:>10.4} {:>10.4} {:>8.4}\n",
            m.re, m.im, m.freq_hz, m.damped_freq_hz, m.zeta
        );
    }
    t
}

fn scenarios(
    name: &str,
    params: Option<&Path>,
    path: Option<&Path>,
    json: bool,
    force: bool,
) -> anyhow::Result<()> {
    let file = load_params(params)?;
    let (tandem, force_p) = (file.tandem.unwrap_or_default(), file.force.unwrap_or_default());
    let names: Vec<&str> = if name == "all" {
        scenario::NAMES.to_vec()
    } else {
        vec![name]
    };
    if names.len() > 1 && path.is_some() {
        bail!("--out takes one scenario, not all");
    }
    let outcomes: Vec<scenario::Outcome> = names
        .par_iter()
        .map(|n| match scenario::run(n, &tandem, &force_p) {
            Some(r) => r.map_err(anyhow::Error::from),
            None => Err(anyhow::anyhow!(
                "unknown scenario {n:?} (known: {}, all)",
                scenario::NAMES.join(", ")
            )),
        })
        .collect::<anyhow::Result<_>>()?;
    if json {
        out(&format!("{}\n", serde_json::to_string_pretty(&outcomes)?))?;
    } else {
        for o in &outcomes {
            let mut t = format!(
                "{}: {}\n  {:<44} {:>14} {:>14}  unit\n",
                o.name, o.description, "quantity", "simulated", "analytic"
            );
            for r in &o.rows {
                let fmt = |v: f64| {
                    if v.is_nan() {
                        "-".to_owned()
                    } else {
                        format!("{v:.6}")
                    }
                };
                t += &format!(
                    "  {:<44} {:>14} {:>14}  {}\n",
                    r.quantity,
                    fmt(r.simulated),
                    r.analytic.map_or("-".to_owned(), fmt),
                    r.unit
                );
            }
            out(&t)?;
        }
    }
    if let (Some(path), Some(o)) = (path, outcomes.first()) {
        let n = write_series(path, o, force)?;
        out(&format!(
            "wrote {n} frames of /sim/scenario to {}\n",
            path.display()
        ))?;
    }
    Ok(())
}

fn write_series(path: &Path, o: &scenario::Outcome, force: bool) -> anyhow::Result<u64> {
    let fields = o
        .series
        .channels
        .iter()
        .map(|(n, u, _)| Field::new(n, u, &o.name))
        .collect();
    let layout = ChannelLayout::new("/sim/scenario", "gyrorig/msg/SimScenario", fields)?;
    let mut w = WriterOptions::new()
        .overwrite(force)
        .flush_interval(None)
        .create(path)?;
    w.write_metadata(&RunInfo {
        run_id: o.name.clone(),
        note: o.description.clone(),
        tool: "replay scenario".into(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        start_time_utc: datasets::utc_rfc3339(0),
        ..RunInfo::default()
    })?;
    let ch = w.add_channel(&layout)?;
    let mut values = vec![0.0; o.series.channels.len()];
    for (i, &t) in o.series.t_s.iter().enumerate() {
        for (v, (_, _, col)) in values.iter_mut().zip(&o.series.channels) {
            *v = col[i];
        }
        let ns = (t * 1e9).round() as u64;
        w.write_frame(
            ch,
            &Frame {
                seq: i as u64,
                device_time_s: t,
                log_time_ns: ns,
                publish_time_ns: ns,
                values: &values,
            },
        )?;
    }
    Ok(w.finish()?.frames)
}

/// One replay to do.
struct Job {
    input: PathBuf,
    params_path: Option<PathBuf>,
    output: PathBuf,
}

fn replay_files(a: &RunArgs) -> anyhow::Result<()> {
    let mut inputs = a.inputs.clone();
    if let Some(dir) = &a.batch {
        let entries = datasets::catalog::scan(dir)?;
        inputs.extend(
            entries
                .into_iter()
                .map(|e| e.path)
                .filter(|p| !p.to_string_lossy().ends_with(".sim.mcap")),
        );
    }
    if inputs.is_empty() {
        bail!(
            "no recordings given (replay RUN.mcap, --batch DIR, or a subcommand: modes, scenario; see --help)"
        );
    }
    let param_sets: Vec<Option<PathBuf>> = if a.sweep.is_empty() {
        vec![a.params.clone()]
    } else {
        a.sweep.iter().cloned().map(Some).collect()
    };
    // Settings and parameter files are checked before any work, so a typo fails fast.
    settings(a).integrator.validate()?;
    for p in param_sets.iter().flatten() {
        load_params(Some(p))?;
    }
    let many = inputs.len() * param_sets.len() > 1;
    if many {
        if let Some(o) = &a.out {
            std::fs::create_dir_all(o).with_context(|| format!("{}", o.display()))?;
        }
    }
    let mut jobs = Vec::new();
    for input in &inputs {
        for ps in &param_sets {
            let stem = input
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let suffix = match (ps, param_sets.len() > 1) {
                (Some(p), true) => format!(
                    ".{}",
                    p.file_stem()
                        .map(|s| s.to_string_lossy().into_owned())
                        .unwrap_or_default()
                ),
                _ => String::new(),
            };
            let name = format!("{stem}{suffix}.sim.mcap");
            let output = match (&a.out, many) {
                (Some(o), false) => o.clone(),
                (Some(o), true) => o.join(name),
                (None, _) => input.with_file_name(name),
            };
            jobs.push(Job {
                input: input.clone(),
                params_path: ps.clone(),
                output,
            });
        }
    }
    let bar = if std::io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} replay [{bar:30}] {pos}/{len} samples ({eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };
    let results: Vec<(PathBuf, anyhow::Result<String>)> = jobs
        .par_iter()
        .map(|job| (job.input.clone(), replay_one(a, job, bar.as_ref())))
        .collect();
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    // An error names its input once.
    let named = |input: &Path, e: &anyhow::Error| {
        let text = datasets::error_line(e.as_ref());
        if text.contains(&input.display().to_string()) {
            text
        } else {
            format!("{}: {text}", input.display())
        }
    };
    if let [(input, Err(e))] = results.as_slice() {
        bail!("{}", named(input, e));
    }
    let mut failed = 0;
    for (input, r) in results {
        match r {
            Ok(line) => out(&format!("{line}\n"))?,
            Err(e) => {
                failed += 1;
                eprintln!("replay: {}", named(&input, &e));
            }
        }
    }
    if failed > 0 {
        bail!("{failed} of {} replays failed", jobs.len());
    }
    Ok(())
}

fn settings(a: &RunArgs) -> ReplaySettings {
    ReplaySettings {
        integrator: match a.integrator {
            Method::Tsit5 => Integrator::Tsit5 {
                rtol: a.rtol,
                atol: a.atol,
            },
            Method::Dopri5 => Integrator::Dopri5 {
                rtol: a.rtol,
                atol: a.atol,
            },
            Method::Rk4 => Integrator::Rk4 { dt_s: a.dt },
        },
        interpolation: match a.interpolation {
            Interp::Linear => Interpolation::Linear,
            Interp::Zoh => Interpolation::ZeroOrderHold,
        },
        initial: match a.initial {
            Initial::Rest => InitialCondition::Rest,
            Initial::Static => InitialCondition::Static,
        },
    }
}

/// Replays one recording; returns the summary line.
fn replay_one(a: &RunArgs, job: &Job, bar: Option<&indicatif::ProgressBar>) -> anyhow::Result<String> {
    if job.output.exists() && !a.force {
        bail!(
            "{}: already exists (use --force to overwrite)",
            job.output.display()
        );
    }
    let file = load_params(job.params_path.as_deref())?;
    let rec = Recording::open(&job.input)?;
    let field = a.field.clone().unwrap_or_else(|| {
        match a.model {
            Model::Tandem => "base_angle_rad",
            Model::Force => "body_angle_rad",
            Model::TwoAxis => "base_angle_outer_rad",
        }
        .to_owned()
    });
    let topic = match &a.topic {
        Some(t) => t.clone(),
        None => {
            let mut candidates: Vec<_> = rec
                .channels()
                .iter()
                .filter(|c| c.layout.field_index(&field).is_some())
                .collect();
            candidates.sort_by_key(|c| !c.topic.starts_with("/excitation/"));
            match candidates.first() {
                Some(c) => c.topic.clone(),
                None => bail!(
                    "{}: no channel has the field {field:?} (channels: {})",
                    job.input.display(),
                    rec.channels()
                        .iter()
                        .map(|c| c.topic.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            }
        }
    };
    let cols = rec.read_columns(&topic, TimeRange::ALL)?;
    let Some(values) = cols.field(&field) else {
        bail!("{}: channel {topic} has no field {field:?}", job.input.display());
    };
    if !a.allow_gaps {
        if let Some(i) = cols.seq.windows(2).position(|w| w[1] != w[0] + 1) {
            let (from, to) = (cols.seq[i], cols.seq[i + 1]);
            return Err(ReplayError::Gap {
                index: i + 1,
                from,
                to,
                missing: to.saturating_sub(from + 1),
            }
            .into());
        }
    }
    let t0 = cols.device_time_s.first().copied().unwrap_or(0.0);
    let t: Vec<f64> = cols.device_time_s.iter().map(|t| t - t0).collect();
    let s = settings(a);
    if let Some(b) = bar {
        b.inc_length(t.len() as u64);
    }
    let started = Instant::now();
    let mut done = 0usize;
    let mut progress = |n: usize| {
        if let Some(b) = bar {
            b.inc((n - done) as u64);
        }
        done = n;
    };
    let (layout, rows, params_toml, lock_samples): (ChannelLayout, Vec<Vec<f64>>, String, u64) = match a.model
    {
        Model::Tandem => {
            let p = file.tandem.clone().unwrap_or_default();
            let sim = engine::replay_tandem_with_progress(&p, &s, &t, values, &mut progress)?;
            let layout = ChannelLayout::new(
                "/sim/tandem",
                "gyrorig/msg/SimTandem",
                vec![
                    Field::new("frame_angle_rad", "rad", "simulated frame angle q1, absolute"),
                    Field::new("precession_angle_rad", "rad", "simulated precession angle q2"),
                    Field::new(
                        "pendulum_angle_rad",
                        "rad",
                        "simulated pendulum angle q3, absolute",
                    ),
                    Field::new("spring_deflection_rad", "rad", "q1 - phi0"),
                    Field::new(
                        "sensor_angle_rad",
                        "rad",
                        "apparent-vertical sensor output q3 - q1",
                    ),
                    Field::new("air_torque_n_m", "N m", "suspension torque on the frame"),
                    Field::new("p1_pa", "Pa", "spring 1 pressure"),
                    Field::new("p2_pa", "Pa", "spring 2 pressure"),
                ],
            )?;
            let cols = vec![
                sim.frame_angle_rad,
                sim.precession_angle_rad,
                sim.pendulum_angle_rad,
                sim.spring_deflection_rad,
                sim.sensor_angle_rad,
                sim.air_torque_n_m,
                sim.p1_pa,
                sim.p2_pa,
            ];
            let toml = ParamFile {
                tandem: Some(p),
                force: None,
                two_axis: None,
            }
            .to_toml();
            (layout, cols, toml, sim.lock_flag_samples)
        }
        Model::TwoAxis => {
            let two = file.two_axis.clone().unwrap_or_default();
            let Some(inner_values) = cols.field("base_angle_inner_rad") else {
                bail!(
                    "{}: channel {topic} has no field \"base_angle_inner_rad\" for the inner axis",
                    job.input.display()
                );
            };
            let (outer, inner) = engine::replay_two_axis(&two, &s, &t, values, inner_values)?;
            progress(t.len());
            let layout = ChannelLayout::new(
                "/sim/two_axis",
                "gyrorig/msg/SimTwoAxis",
                vec![
                    Field::new(
                        "frame_angle_outer_rad",
                        "rad",
                        "simulated outer gimbal angle, absolute",
                    ),
                    Field::new(
                        "precession_angle_outer_rad",
                        "rad",
                        "simulated outer tandem precession",
                    ),
                    Field::new(
                        "frame_angle_inner_rad",
                        "rad",
                        "simulated bed angle about the inner axis, absolute",
                    ),
                    Field::new(
                        "precession_angle_inner_rad",
                        "rad",
                        "simulated inner tandem precession",
                    ),
                ],
            )?;
            let lock = outer.lock_flag_samples + inner.lock_flag_samples;
            let cols = vec![
                outer.frame_angle_rad,
                outer.precession_angle_rad,
                inner.frame_angle_rad,
                inner.precession_angle_rad,
            ];
            let toml = ParamFile {
                tandem: None,
                force: None,
                two_axis: Some(two),
            }
            .to_toml();
            (layout, cols, toml, lock)
        }
        Model::Force => {
            let p = file.force.clone().unwrap_or_default();
            let md = rec
                .channel(&topic)
                .ok()
                .and_then(|c| c.layout.field_index("disturbance_torque_n_m"))
                .map(|_| ());
            let dist = md.and_then(|_| cols.field("disturbance_torque_n_m"));
            let sim = engine::replay_force(&p, &s, &t, values, dist)?;
            progress(t.len());
            let layout = ChannelLayout::new(
                "/sim/force",
                "gyrorig/msg/SimForce",
                vec![
                    Field::new(
                        "platform_angle_rad",
                        "rad",
                        "simulated platform angle alpha, in space",
                    ),
                    Field::new(
                        "platform_rel_body_rad",
                        "rad",
                        "simulated platform angle theta, relative to the body",
                    ),
                    Field::new("precession_angle_rad", "rad", "simulated precession angle beta"),
                    Field::new("motor_torque_n_m", "N m", "platform-axis motor torque M_u"),
                    Field::new("torquer_torque_n_m", "N m", "precession-axis torque M_tau"),
                ],
            )?;
            let cols = vec![
                sim.platform_angle_rad,
                sim.platform_rel_body_rad,
                sim.precession_angle_rad,
                sim.motor_torque_n_m,
                sim.torquer_torque_n_m,
            ];
            let toml = ParamFile {
                tandem: None,
                force: Some(p),
                two_axis: None,
            }
            .to_toml();
            (layout, cols, toml, sim.lock_flag_samples)
        }
    };
    let sim_seconds = started.elapsed().as_secs_f64();

    // Write: frames aligned with the input's, then provenance with the hash of what was written.
    let run = rec.metadata::<RunInfo>()?.unwrap_or_default();
    let mut w = WriterOptions::new()
        .overwrite(a.force)
        .flush_interval(None)
        .create(&job.output)?;
    w.write_metadata(&RunInfo {
        run_id: format!("{}-sim-{}", run.run_id, a.model.name()),
        tool: "replay".into(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        note: format!(
            "{} replayed through the {} model",
            job.input.display(),
            a.model.name()
        ),
        ..run.clone()
    })?;
    if let Some(rig) = rec.metadata::<RigInfo>()? {
        w.write_metadata(&rig)?;
    }
    w.attach(
        "params.toml",
        "application/toml",
        params_toml.as_bytes(),
        run.start_time_ns,
    )?;
    let ch = w.add_channel(&layout)?;
    let mut hasher = sha2::Sha256::new();
    let mut buf = Vec::new();
    let mut values = vec![0.0; rows.len()];
    for i in 0..cols.len() {
        for (v, col) in values.iter_mut().zip(&rows) {
            *v = col[i];
        }
        layout.encode(cols.seq[i], cols.device_time_s[i], &values, &mut buf)?;
        hasher.update(&buf);
        w.write_frame(
            ch,
            &Frame {
                seq: cols.seq[i],
                device_time_s: cols.device_time_s[i],
                log_time_ns: cols.log_time_ns[i],
                publish_time_ns: cols.publish_time_ns[i],
                values: &values,
            },
        )?;
    }
    let mut settings_map: std::collections::BTreeMap<String, String> = s.describe().into_iter().collect();
    settings_map.insert("input_topic".into(), topic.clone());
    settings_map.insert("input_field".into(), field.clone());
    settings_map.insert("allow_gaps".into(), a.allow_gaps.to_string());
    w.write_metadata(&Provenance {
        input_file: job.input.display().to_string(),
        input_sha256: datasets::file_sha256(&job.input)?,
        model: a.model.name().into(),
        parameters: params_toml,
        solver: s.integrator.describe(),
        settings: settings_map,
        output_sha256: datasets::hex(&hasher.finalize()),
        tool_version: env!("CARGO_PKG_VERSION").into(),
    })?;
    let summary = w.finish()?;
    let span = t.last().copied().unwrap_or(0.0);
    Ok(format!(
        "wrote {} frames of {} to {} ({} model, {}, {:.1} s simulated in {:.2} s: {:.0}x real time{})",
        summary.frames,
        layout.topic,
        job.output.display(),
        a.model.name(),
        s.integrator.describe(),
        span,
        sim_seconds,
        span / sim_seconds.max(1e-9),
        if lock_samples > 0 {
            format!("; WARNING: precession beyond 80 deg in {lock_samples} samples")
        } else {
            String::new()
        }
    ))
}
