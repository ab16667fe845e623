//! `acquire`: record a rig over a serial port, or the built-in emulated rig over a pty.
//! Parses the arguments, runs [`acquire::session::record`] (or the emulator, or the port list)
//! and prints; the recording itself is the library's.
//!
//! Exit codes: 0 recorded with nothing lost; 1 error (nothing or only part recorded, the
//! message says which); 2 usage; 3 recorded, but samples were lost or rejected on the way
//! (gaps, CRC failures, resyncs, drops, disconnects: the summary and `health` say which);
//! 4 recorded, but `--until-confident` ended (`--max-duration`, Ctrl-C, the source) before
//! the tolerances were met: `analyze`'s "a tolerance failed", and as there 4 wins over 3 (the
//! summary says both).
//! 5 recorded, and stopped on an alarm of `--limits` (`--stop-on-alarm`; the summary names the
//! channel and value). 5 comes before 4 and 3: a run stopped on an alarm says so first, its losses
//! are in the summary as ever.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use acquire::AcquireError;
use acquire::confidence::{self, Tracker, TrackerSettings};
use acquire::dashboard::LiveDashboard;
use acquire::emulator::{self, EmulatorConfig, Faults, Pty};
use acquire::logger::{Live, LogOptions, Output};
use acquire::session::{self, Emulation, Settings};
use acquire::wire::Format;
use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Parser, Subcommand};
use replay::params::FrameModel;
use vocab::{Band, Profile};

static STOP: AtomicBool = AtomicBool::new(false);

#[derive(Parser)]
#[command(
    name = "acquire",
    version,
    about = "Record a rig over a serial port (or the built-in emulated rig) into an MCAP file",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    record: RecordArgs,
}

#[derive(Subcommand)]
enum Command {
    /// List the serial ports of this machine.
    Ports,
    /// Run the emulated rig on a pseudo-terminal until Ctrl-C (or --duration).
    Emulate(Box<EmulateArgs>),
}

#[derive(Args)]
struct RecordArgs {
    /// Serial port to record (a device, or a pty such as `acquire emulate` makes).
    #[arg(long, required_unless_present = "emulate")]
    port: Option<String>,
    /// Record the built-in emulated rig, over a real pseudo-terminal.
    #[arg(long, conflicts_with = "port")]
    emulate: bool,
    #[arg(long, default_value_t = 921_600)]
    baud: u32,
    /// Wire form.
    #[arg(long, value_enum, default_value_t = Format::Auto)]
    format: Format,
    /// Output directory (next run-NNNN.mcap in it) or file (ending in .mcap).
    #[arg(long, default_value = "runs")]
    out: PathBuf,
    /// Replace an existing output file.
    #[arg(long)]
    force: bool,
    /// Stop after this long: 90, 90s, 1500ms, 2min, 1h.
    #[arg(long)]
    duration: Option<String>,
    #[arg(long, default_value = "")]
    note: String,
    /// Operator name for the `run` record (default: $USER).
    #[arg(long)]
    operator: Option<String>,
    /// Start a new numbered file after this long.
    #[arg(long)]
    split_every: Option<String>,
    /// Start a new numbered file after this size: 100MB, 1GiB, bytes.
    #[arg(long)]
    split_size: Option<String>,
    /// Give up if no descriptor (or text sample) came within this long.
    #[arg(long, default_value = "5s")]
    start_timeout: String,
    /// Calibrate the channels it lists: (raw counts - offset) / sensitivity; attached to
    /// every file and kept in its `rig` record.
    #[arg(long, value_name = "sensors.toml")]
    sensors: Option<PathBuf>,
    /// One value held this long on a channel counts as a stuck sensor (overloads are samples at
    /// or beyond 98 % of a channel's full scale: its sensor's, else its converter's rails).
    #[arg(long, default_value = "0.5s")]
    stuck_after: String,
    /// Warn and alarm levels per channel, checked on every sample; each crossing is a
    /// `limit` event in /events; attached to every file.
    #[arg(long, value_name = "limits.toml")]
    limits: Option<PathBuf>,
    /// End the run (as q / Ctrl-C do) at the first alarm of --limits; exit code 5.
    #[arg(long, requires = "limits")]
    stop_on_alarm: bool,
    /// Add an operator marker to /events each time this signal comes: SIGUSR1 or SIGUSR2
    /// (`kill -USR1 PID`).
    #[arg(long, value_name = "SIGNAL", value_parser = acquire::marks::MarkSignal::parse)]
    mark_on: Option<acquire::marks::MarkSignal>,
    /// Record only triggered captures: 'CHANNEL > LEVEL' fires on the first sample above LEVEL
    /// (rising), 'CHANNEL < LEVEL' on the first below it (falling); each capture is a `trigger`
    /// event. The run ends after the last capture (--rearm).
    #[arg(long, value_name = "'CHANNEL > LEVEL'")]
    trigger: Option<String>,
    /// How far on the other side of LEVEL the signal must have been before the trigger arms
    /// (default: 10 % of |LEVEL|).
    #[arg(long, requires = "trigger", allow_negative_numbers = true)]
    hysteresis: Option<f64>,
    /// Samples kept before the trigger sample: round(PRETRIGGER * fs).
    #[arg(long, requires = "trigger", default_value = "0.5s")]
    pretrigger: String,
    /// Samples from the trigger sample on: round(POSTTRIGGER * fs), the trigger sample first.
    #[arg(long, requires = "trigger", default_value = "5s")]
    posttrigger: String,
    /// Captures in the file: the trigger arms again after each until N are taken.
    #[arg(long, requires = "trigger", default_value_t = 1)]
    rearm: u32,
    /// Print the run's report as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// No live view or progress lines.
    #[arg(long, short)]
    quiet: bool,
    /// Plain progress lines instead of the dashboard, even on a terminal.
    #[arg(long)]
    no_dashboard: bool,
    /// How the dashboard's spectra average: linear, or exponential:TAU (e.g. exponential:10s)
    /// to follow a rig that changes during the run.
    #[arg(long, value_name = "MODE", default_value = "linear", value_parser = analysis::tui::live_average)]
    average: analysis::spectral::Average,
    /// Step this model (a replay parameter file) live beside the measurement: its response in
    /// the traces and |H1|, its fit and FRF error in the dashboard's title.
    #[arg(long, value_name = "params.toml")]
    params: Option<PathBuf>,
    /// The confidence meter's target: the `[tolerances]` file of `analyze report`, its
    /// `max_h1_random_error` (with `band_hz` or `random_error_bands_hz`, `min_coherence`).
    #[arg(long, value_name = "FILE")]
    tolerances: Option<PathBuf>,
    /// End the run once every band meets its random-error tolerance and coherence limit
    /// (without --tolerances: max_h1_random_error 0.05 over 5-9 Hz, min_coherence 0.5);
    /// its time limit is --max-duration.
    #[arg(long, conflicts_with = "duration")]
    until_confident: bool,
    /// With --until-confident: give up after this long (exit 4: not confident).
    #[arg(long, requires = "until_confident", conflicts_with = "duration")]
    max_duration: Option<String>,
    /// The confidence meter's Welch segment [samples] (default: the dashboard's, 2 s rounded
    /// up to a power of two); `analyze report --nperseg N` checks the same numbers.
    #[arg(long, value_name = "N")]
    nperseg: Option<usize>,
    #[command(flatten)]
    rig: RigArgs,
}

/// The target of `--until-confident` without `--tolerances`.
const DEFAULT_CONFIDENCE: &str =
    "[tolerances]\nband_hz = \"5-9\"\nmin_coherence = 0.5\nmax_h1_random_error = 0.05\n";

/// The confidence meter's target: from `--tolerances`, or the default with `--until-confident`.
fn confidence_target(args: &RecordArgs) -> Result<Option<analysis::confidence::Target>> {
    if args.nperseg.is_some() && args.tolerances.is_none() && !args.until_confident {
        return Err(anyhow!(
            "--nperseg sets the confidence meter's segment: it needs --tolerances or --until-confident"
        ));
    }
    let tol = match &args.tolerances {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).with_context(|| format!("--tolerances {}", path.display()))?;
            analysis::metrics::Tolerances::parse(&text)
                .with_context(|| format!("--tolerances {}", path.display()))?
        }
        None if args.until_confident => analysis::metrics::Tolerances::parse(DEFAULT_CONFIDENCE)?,
        None => return Ok(None),
    };
    let target = analysis::confidence::Target::of(&tol)?;
    if target.is_none()
        && let Some(path) = &args.tolerances
    {
        let what = if args.until_confident {
            "nothing for --until-confident to wait for"
        } else {
            "no confidence meter"
        };
        return Err(anyhow!(
            "--tolerances {}: no max_h1_random_error: {what}",
            path.display()
        ));
    }
    if args.nperseg.is_some_and(|n| n < 16) {
        return Err(anyhow!(
            "--nperseg {}: must be at least 16",
            args.nperseg.unwrap_or(0)
        ));
    }
    Ok(target)
}

#[derive(Args)]
struct EmulateArgs {
    /// Make this path a symlink to the pty's slave end (re-pointed after a disconnect).
    #[arg(long)]
    link: Option<PathBuf>,
    /// Stop after this long of samples.
    #[arg(long)]
    duration: Option<String>,
    /// Write a JSON report of what was sent and injected here when done.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Replace existing --dump and --report files.
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    rig: RigArgs,
}

/// The emulated rig (used by `emulate` and `--emulate`).
#[derive(Args)]
struct RigArgs {
    /// Rig profile: tandem (Model A), force (Model B) or platform (Model C). Emulated rigs
    /// default to tandem; a real rig's is taken from its descriptor unless given here.
    #[arg(long, value_enum)]
    profile: Option<Profile>,
    /// Sample rate of the emulated rig [Hz].
    #[arg(long, default_value_t = 1000.0)]
    fs: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Pass band of the base excitation [Hz], e.g. 5-9 for the Liberec bench.
    #[arg(long, default_value = "1-15")]
    band: String,
    /// Standard deviation of the base angle [rad]; with --excitation step or tap, the height
    /// of each step or tap.
    #[arg(long, default_value_t = 0.01)]
    base_std: f64,
    /// Platform rig: standard deviation of the base's vertical motion base_z_m [m] (pitch and
    /// roll take --base-std).
    #[arg(long, default_value_t = 0.005)]
    base_z_std: f64,
    /// Platform rig: correlation coefficient of every pair of its three base inputs (0:
    /// independent; -0.5 < r < 1).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    base_correlation: f64,
    /// Platform rig: displacement sensor noise [m, standard deviation].
    #[arg(long, default_value_t = 1e-6)]
    z_noise: f64,
    /// The base excitation: random (band-limited noise, --band), step (a square wave from
    /// rest, --step-every) or tap (half-sine taps from rest, --tap-every, --tap-width).
    #[arg(long, value_enum, default_value_t = ExcitationArg::Random)]
    excitation: ExcitationArg,
    /// With --excitation step: the time between steps (up at 1x, down at 2x, ...).
    #[arg(long, default_value = "2s")]
    step_every: String,
    /// With --excitation tap: the time between taps (the first at 1x).
    #[arg(long, default_value = "2s")]
    tap_every: String,
    /// With --excitation tap: the width of each half-sine tap.
    #[arg(long, default_value = "10ms")]
    tap_width: String,
    /// Angle sensor noise [rad, standard deviation].
    #[arg(long, default_value_t = 2e-5)]
    angle_noise: f64,
    /// The device clock runs this many ppm fast.
    #[arg(long, default_value_t = 30.0)]
    clock_ppm: f64,
    /// Truth parameters of the emulated rig (a replay parameter file; default: nominal).
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Give the emulated tandem rig MODEL.md 2.11's elastic frame (payload on a torsional
    /// spring, its first flexible mode near 57 Hz): the PROPOSED values, or the --truth file's
    /// j_f2_kg_m2, k_e_n_m_per_rad, b_e_n_m_s_per_rad and m_f2_e_kg_m when one is given.
    #[arg(long)]
    elastic_frame: bool,
    /// Extra noise channels aux1..auxN (load tests).
    #[arg(long, default_value_t = 0)]
    extra_channels: usize,
    /// Probability per frame of a flipped bit.
    #[arg(long, default_value_t = 0.0)]
    bit_error_rate: f64,
    /// Probability per frame of a lost byte.
    #[arg(long, default_value_t = 0.0)]
    drop_byte_rate: f64,
    /// Garbage bursts per second.
    #[arg(long, default_value_t = 0.0)]
    garbage_per_s: f64,
    /// Pull the cable every this long...
    #[arg(long)]
    disconnect_every: Option<String>,
    /// ...for this long.
    #[arg(long, default_value = "1s")]
    disconnect_for: String,
    /// Give FIELD a 16-bit converter whose rails are at VALUE (its SI unit), to inject
    /// overloads: FIELD=VALUE, repeatable.
    #[arg(long, value_name = "FIELD=VALUE")]
    overload_at: Vec<String>,
    /// Write every byte put on the wire to this file.
    #[arg(long)]
    dump: Option<PathBuf>,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ExcitationArg {
    Random,
    Step,
    Tap,
}

/// `text` as a duration, the error naming `flag`.
fn duration(flag: &str, text: &str) -> Result<Duration> {
    vocab::value::parse_duration(text).map_err(|e| anyhow!("{flag} {e}"))
}

/// The emulated rig of the arguments, and the bytes of its truth parameter file (if any).
fn emulator_config(a: &RigArgs) -> Result<(EmulatorConfig, Option<Vec<u8>>)> {
    let profile = a.profile.unwrap_or_default();
    let band = Band::parse(&a.band).map_err(|e| anyhow!("--band {e}"))?;
    let disconnect_every = a
        .disconnect_every
        .as_deref()
        .map(|d| duration("--disconnect-every", d));
    let mut cfg = EmulatorConfig {
        profile,
        fs_hz: a.fs,
        seed: a.seed,
        band_hz: (band.lo_hz, band.hi_hz),
        base_std_rad: a.base_std,
        angle_noise_rad: a.angle_noise,
        clock_ppm: a.clock_ppm,
        extra_channels: a.extra_channels,
        faults: Faults {
            bit_error_rate: a.bit_error_rate,
            drop_byte_rate: a.drop_byte_rate,
            garbage_per_s: a.garbage_per_s,
            disconnect_every_s: disconnect_every.transpose()?.map(|d| d.as_secs_f64()),
            disconnect_for_s: duration("--disconnect-for", &a.disconnect_for)?.as_secs_f64(),
        },
        overload_at: a
            .overload_at
            .iter()
            .map(|s| {
                let (field, value) = s
                    .split_once('=')
                    .ok_or_else(|| anyhow!("--overload-at {s:?}: not FIELD=VALUE"))?;
                let v: f64 = value
                    .trim()
                    .parse()
                    .map_err(|_| anyhow!("--overload-at {s:?}: {value:?} is not a number"))?;
                Ok((field.trim().to_owned(), v))
            })
            .collect::<Result<_>>()?,
        shape: match a.excitation {
            ExcitationArg::Random => emulator::Shape::Random,
            ExcitationArg::Step => emulator::Shape::Step {
                every_s: duration("--step-every", &a.step_every)?.as_secs_f64(),
            },
            ExcitationArg::Tap => emulator::Shape::Tap {
                every_s: duration("--tap-every", &a.tap_every)?.as_secs_f64(),
                width_s: duration("--tap-width", &a.tap_width)?.as_secs_f64(),
            },
        },
        platform: acquire::emulator_platform::PlatformRig {
            base_z_std_m: a.base_z_std,
            base_correlation: a.base_correlation,
            z_noise_m: a.z_noise,
            ..Default::default()
        },
        ..EmulatorConfig::default()
    };
    let mut truth_file = None;
    if let Some(path) = &a.truth {
        let file = replay::params::ParamFile::load(path).context("--truth")?;
        let missing = || format!("--truth {}: no [{profile}] parameters", path.display());
        match profile {
            Profile::Tandem => cfg.tandem = file.tandem.with_context(missing)?,
            Profile::Force => cfg.force = file.force.with_context(missing)?,
            Profile::Platform => cfg.platform.params = file.platform.with_context(missing)?,
        }
        truth_file = Some(std::fs::read(path).with_context(|| format!("--truth {}", path.display()))?);
        if a.elastic_frame {
            cfg.tandem.frame = FrameModel::Elastic;
        }
        // An unstable truth would diverge: refused here, its file named.
        cfg.validate()
            .with_context(|| format!("--truth {}", path.display()))?;
    }
    if a.elastic_frame {
        if profile != Profile::Tandem {
            bail!("--elastic-frame is an option of the tandem rig (Model A), not of --profile {profile}");
        }
        cfg.tandem.frame = FrameModel::Elastic;
    }
    cfg.validate()?;
    Ok((cfg, truth_file))
}

/// The live model of `--params` for `profile`'s rig.
fn live_spec(path: &Path, profile: Profile) -> Result<analysis::tui::LiveSpec> {
    let file = replay::params::ParamFile::load(path).context("--params")?;
    let missing = || format!("--params {}: no [{profile}] parameters", path.display());
    let params = match profile {
        Profile::Tandem => {
            analysis::live_model::LiveParams::Tandem(Box::new(file.tandem.with_context(missing)?))
        }
        Profile::Force => analysis::live_model::LiveParams::Force(file.force.with_context(missing)?),
        Profile::Platform => analysis::live_model::LiveParams::Platform {
            params: Box::new(file.platform.with_context(missing)?),
            // The dashboard compares the platform's own response (bed pitch).
            output: vocab::layout::SIM_PLATFORM
                .field_names()
                .position(|n| n == Profile::Platform.response_field())
                .unwrap_or(0),
        },
    };
    Ok(analysis::tui::LiveSpec {
        params,
        replay: replay::engine::ReplaySettings::default(),
    })
}

/// The wire dump, created through the one checked path (an existing file needs `force`).
fn open_dump(path: Option<&Path>, force: bool) -> Result<Option<std::io::BufWriter<std::fs::File>>> {
    path.map(|p| Ok(std::io::BufWriter::new(session::create_output(p, force)?)))
        .transpose()
}

fn install_signals() -> Result<()> {
    let first = std::sync::OnceLock::<std::time::Instant>::new();
    ctrlc::set_handler(move || {
        let at = *first.get_or_init(std::time::Instant::now);
        // A second Ctrl-C: the user wants out now (the file keeps what was flushed). Signals
        // within half a second of the first are the same event: a closed terminal sends
        // SIGHUP from the kernel and from its owner (tmux, sshd) at once.
        if at.elapsed() > Duration::from_millis(500) {
            std::process::exit(130);
        }
        STOP.store(true, Ordering::SeqCst);
    })
    .context("installing the Ctrl-C handler")
}

/// Prints `text` on stdout; a reader that went away (`| head`) ends the output, not the run.
fn print(text: &str) -> Result<()> {
    match datasets::write_stdout(text) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.context("writing to stdout"),
    }
}

fn record(args: RecordArgs) -> Result<ExitCode> {
    // A directory, or a new path without .mcap: a directory of runs. Anything else: the file.
    let is_dir =
        args.out.is_dir() || (!args.out.exists() && args.out.extension().is_none_or(|e| e != "mcap"));
    let output = if is_dir {
        Output::Dir(args.out.clone())
    } else {
        Output::File(args.out.clone())
    };
    let mut opts = LogOptions::new(args.port.as_deref().unwrap_or(""), output);
    opts.baud = args.baud;
    opts.format = args.format;
    opts.overwrite = args.force;
    opts.duration = match (&args.duration, &args.max_duration) {
        (Some(d), _) => Some(duration("--duration", d)?),
        (None, Some(d)) => Some(duration("--max-duration", d)?),
        (None, None) => None,
    };
    let target = confidence_target(&args)?;
    let opts_max_s = opts
        .duration
        .filter(|_| args.max_duration.is_some())
        .map(|d| d.as_secs_f64());
    opts.note = args.note.clone();
    if let Some(op) = &args.operator {
        opts.operator = op.clone();
    }
    opts.split_every = args
        .split_every
        .as_deref()
        .map(|d| duration("--split-every", d))
        .transpose()?;
    opts.split_bytes = args
        .split_size
        .as_deref()
        .map(|s| vocab::value::parse_size(s).map_err(|e| anyhow!("--split-size {e}")))
        .transpose()?;
    opts.start_timeout = duration("--start-timeout", &args.start_timeout)?;
    opts.stuck_after = duration("--stuck-after", &args.stuck_after)?;
    opts.sensors = args
        .sensors
        .as_deref()
        .map(datasets::SensorFile::read)
        .transpose()?;
    opts.limits = args
        .limits
        .as_deref()
        .map(acquire::limits::LimitFile::read)
        .transpose()?;
    opts.stop_on_alarm = args.stop_on_alarm;
    opts.trigger = args
        .trigger
        .as_deref()
        .map(|t| -> Result<_> {
            Ok(acquire::trigger::TriggerSettings {
                condition: acquire::trigger::Condition::parse(t)?,
                hysteresis: args.hysteresis,
                pretrigger: duration("--pretrigger", &args.pretrigger)?,
                posttrigger: duration("--posttrigger", &args.posttrigger)?,
                rearm: args.rearm,
            })
        })
        .transpose()?;
    // Bad settings and existing outputs are refused before anything runs or is created.
    opts.check()?;
    install_signals()?;
    // Events from outside the logger: the signal's markers, the dashboard's markers and warnings.
    let (events_tx, events_rx) = std::sync::mpsc::channel();
    if let Some(signal) = args.mark_on {
        acquire::marks::listen(signal, events_tx.clone())?;
    }

    // Bad emulator flags are refused before the terminal is taken over.
    let emulation = if args.emulate {
        let (config, truth_file) = emulator_config(&args.rig)?;
        let dump = open_dump(args.rig.dump.as_deref(), args.force)?;
        Some(Emulation {
            config,
            truth_file,
            dump: dump.map(|d| Box::new(d) as Box<dyn std::io::Write + Send>),
        })
    } else {
        opts.profile = args.rig.profile;
        None
    };
    let profile = match &emulation {
        Some(e) => Some(e.config.profile),
        None => args.rig.profile,
    };
    let tracker = target.map(|target| {
        let p = profile.unwrap_or_default();
        Tracker::new(
            TrackerSettings {
                target,
                excitation: p.excitation_field().into(),
                response: p.response_field().into(),
                nperseg: args.nperseg,
                stop_when_met: args.until_confident,
            },
            &STOP,
        )
    });
    let tty = std::io::stderr().is_terminal() && !args.quiet;
    let dashboard = tty
        && !args.json
        && !args.no_dashboard
        && std::io::stdout().is_terminal()
        && std::env::var("TERM").is_ok_and(|t| !t.is_empty() && t != "dumb");
    let live = args
        .params
        .as_deref()
        .map(|p| live_spec(p, profile.unwrap_or_default()))
        .transpose()?;
    if live.is_some() && !dashboard {
        eprintln!("acquire: --params: the live model runs in the dashboard, and this run has none");
    }
    let mut dash = if dashboard {
        Some(LiveDashboard::start(
            profile,
            args.average,
            live,
            &STOP,
            events_tx.clone(),
        )?)
    } else {
        None
    };
    let tap = dash.as_ref().map(LiveDashboard::tap);
    let tap = match &tracker {
        Some(t) => Some(confidence::tap(t, tap)),
        None => tap,
    };
    let mut shown_segments = 0;
    let bar = (tty && dash.is_none()).then(|| {
        let b = indicatif::ProgressBar::new_spinner();
        b.enable_steady_tick(Duration::from_millis(250));
        b
    });
    let mut last_line = std::time::Instant::now();
    let quiet = args.quiet;
    let mut on_live = |l: &Live| {
        // The meter's compact form after the run's line, once it is set up.
        let mut meter = String::new();
        if let Some(t) = &tracker {
            let mut t = confidence::lock(t);
            let fs = if l.nominal_rate_hz > 0.0 {
                l.nominal_rate_hz
            } else {
                l.health.fs_device_hz
            };
            t.configure(&l.channels, fs);
            meter = format!("  {}", t.line());
            if let (Some(d), Some(s)) = (dash.as_ref(), t.status())
                && s.segments != shown_segments
            {
                shown_segments = s.segments;
                d.confidence(s, t.target());
            }
        }
        match &bar {
            _ if dash.is_some() => {
                if let Some(d) = dash.as_mut() {
                    d.live(l);
                }
            }
            Some(b) => b.set_message(format!("{}{meter}", l.line())),
            None if !quiet && last_line.elapsed() >= Duration::from_secs(5) => {
                last_line = std::time::Instant::now();
                eprintln!("{}{meter}", l.line());
            }
            None => {}
        }
    };
    if let Some(t) = &tracker {
        confidence::lock(t).set_events(events_tx.clone());
    }
    drop(events_tx);
    let settings = Settings {
        log: opts,
        emulation,
        events: Some(events_rx),
    };
    let outcome = session::record(settings, &STOP, &mut on_live, tap);
    if let Some(d) = dash.take() {
        let why = match &outcome {
            Ok(o) if o.log.alarm_stop.is_some() => "stopped on alarm",
            _ => "run finished",
        };
        d.finish(why);
    }
    let outcome = outcome?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    // --max-duration came first when the run lasted it (a second's slack for the drain);
    // shorter, it was Ctrl-C, `q` or the source that ended it.
    let lasted_s = outcome.log.health.duration_s.max(outcome.log.elapsed_s);
    let max_s = opts_max_s.filter(|&d| lasted_s >= d - 1.0);
    let confident = tracker
        .as_ref()
        .is_none_or(|t| confidence::lock(t).met_at().is_some());
    if args.json {
        let mut v = outcome.to_json();
        if let Some(t) = &tracker {
            v["confidence"] = confidence::lock(t).to_json();
        }
        print(&format!("{v}\n"))?;
    } else {
        let mut text = outcome.log.summary();
        if let Some(t) = &tracker {
            text += &confidence::lock(t).summary(args.until_confident, max_s);
        }
        print(&text)?;
    }
    Ok(if outcome.log.alarm_stop.is_some() {
        ExitCode::from(5)
    } else if args.until_confident && !confident {
        ExitCode::from(4)
    } else if outcome.lossy() {
        ExitCode::from(3)
    } else {
        ExitCode::SUCCESS
    })
}

fn emulate(args: EmulateArgs) -> Result<ExitCode> {
    let (cfg, _) = emulator_config(&args.rig)?;
    let duration = args
        .duration
        .as_deref()
        .map(|d| duration("--duration", d))
        .transpose()?;
    if duration.is_some_and(|d| d.is_zero()) {
        return Err(AcquireError::Setting {
            name: "duration",
            reason: "0 s (nothing would be sent)".into(),
        }
        .into());
    }
    // Existing outputs are refused before the run, not after it.
    for path in [&args.rig.dump, &args.report].into_iter().flatten() {
        session::check_output(path, args.force)?;
    }
    install_signals()?;
    let pty = Pty::open(args.link.as_deref())?;
    eprintln!(
        "emulated {} rig at {} Hz on {}{}; Ctrl-C to stop",
        cfg.profile.name(),
        cfg.fs_hz,
        pty.slave_path().display(),
        args.link
            .as_ref()
            .map(|l| format!(" (link {})", l.display()))
            .unwrap_or_default()
    );
    let mut dump = open_dump(args.rig.dump.as_deref(), args.force)?;
    let (report, _pty) = emulator::serve(
        &cfg,
        pty,
        &STOP,
        duration.map(|d| d.as_secs_f64()),
        dump.as_mut().map(|d| d as &mut dyn std::io::Write),
        &mut |p: &Path| eprintln!("link re-made on {}", p.display()),
    )?;
    eprintln!("{}", report.summary());
    if let Some(path) = &args.report {
        let mut file = session::create_output(path, args.force)?;
        std::io::Write::write_all(&mut file, report.to_json().to_string().as_bytes())
            .with_context(|| format!("--report {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

fn ports() -> Result<ExitCode> {
    let ports = acquire::port::list()?;
    if ports.is_empty() {
        eprintln!("no serial ports found (`acquire emulate --link PATH` makes one)");
    }
    let list: String = ports
        .iter()
        .map(|p| format!("{}\t{}\n", p.path, p.kind))
        .collect();
    print(&list)?;
    Ok(ExitCode::SUCCESS)
}

/// The flag of an emulator setting (`AcquireError::Setting` names the field).
fn flag_of(setting: &str) -> &str {
    match setting {
        "fs_hz" => "--fs",
        "band_hz" => "--band",
        "base_std_rad" => "--base-std",
        "base_z_std_m" => "--base-z-std",
        "base_correlation" => "--base-correlation",
        "z_noise_m" => "--z-noise",
        "excitation" => "--excitation",
        "angle_noise_rad" => "--angle-noise",
        "clock_ppm" => "--clock-ppm",
        "bit_error_rate" => "--bit-error-rate",
        "drop_byte_rate" => "--drop-byte-rate",
        "garbage_per_s" => "--garbage-per-s",
        "disconnect_every_s" => "--disconnect-every",
        "extra_channels" => "--extra-channels",
        "overload_at" => "--overload-at",
        "stuck_after" => "--stuck-after",
        "duration" => "--duration",
        "split_every" => "--split-every",
        "split_bytes" => "--split-size",
        "stop_on_alarm" => "--stop-on-alarm",
        "trigger" => "--trigger",
        "hysteresis" => "--hysteresis",
        "posttrigger" => "--posttrigger",
        "rearm" => "--rearm",
        "every_s" => "--step-every/--tap-every",
        "width_s" => "--tap-width",
        other => other,
    }
}

/// The error's line, with the hint of the flag that would help where the library's typed
/// error says which.
fn message(e: &anyhow::Error) -> String {
    use datasets::DatasetError;
    let line = datasets::error_line(e.as_ref());
    let exists = |d: &DatasetError| matches!(d, DatasetError::OutputExists { .. });
    match e.chain().find_map(|c| c.downcast_ref::<AcquireError>()) {
        Some(AcquireError::Setting { name, reason }) => {
            format!("invalid setting {}: {reason}", flag_of(name))
        }
        Some(AcquireError::NoDescriptor { .. }) => {
            format!("{line}; wrong --baud, or a text rig (--format text)?")
        }
        Some(AcquireError::Recording(d)) if exists(d) => format!("{line} (use --force to overwrite)"),
        _ => line,
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    let result = match cli.command {
        Some(Command::Ports) => ports(),
        Some(Command::Emulate(a)) => emulate(*a),
        None => record(cli.record),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("acquire: {}", message(&e));
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_duration_names_its_flag() {
        assert_eq!(
            duration("--duration", "1500ms").unwrap(),
            Duration::from_millis(1500)
        );
        let e = duration("--duration", "soon").unwrap_err().to_string();
        assert!(e.starts_with("--duration \"soon\": not a duration"), "{e}");
        // Once a panic in Duration::from_secs_f64.
        let e = duration("--split-every", "99999999999999999999h")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("--split-every ") && e.contains("longer than"),
            "{e}"
        );
    }

    #[test]
    fn hints_name_the_flag_and_say_the_path_once() {
        let path = PathBuf::from("/tmp/x.mcap");
        let e = anyhow::Error::from(AcquireError::from(datasets::DatasetError::OutputExists {
            path: path.clone(),
        }));
        let m = message(&e);
        assert_eq!(m, "/tmp/x.mcap: already exists (use --force to overwrite)");
        let e = anyhow::Error::from(AcquireError::Setting {
            name: "fs_hz",
            reason: "0 Hz".into(),
        });
        assert_eq!(message(&e), "invalid setting --fs: 0 Hz");
    }
}
