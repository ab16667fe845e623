//! `acquire`: record a rig over a serial port, or the built-in emulated rig over a pty.
//!
//! Exit codes: 0 recorded with nothing lost; 1 error (nothing or only part recorded, the
//! message says which); 2 usage; 3 recorded, but samples were lost or rejected on the way
//! (gaps, CRC failures, resyncs, drops, disconnects: the summary and `health` say which).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use acquire::emulator::{self, EmulatorConfig, EmulatorRecord, EmulatorReport, Faults, Profile, Pty};
use acquire::logger::{Live, LogOptions, LogReport, Logger, Output};
use acquire::wire::Format;
use analysis::tui::{
    self, ChannelInfo, Dashboard, Event as TuiEvent, EventSender, HealthView, Settings, Source,
};
use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use datasets::RecordingWriter;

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
    /// Wire form: binary (COBS frames), text (CSV or name:value lines), or auto.
    #[arg(long, default_value = "auto")]
    format: String,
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
    /// Print the run's report as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// No live view or progress lines.
    #[arg(long, short)]
    quiet: bool,
    /// Plain progress lines instead of the dashboard, even on a terminal.
    #[arg(long)]
    no_dashboard: bool,
    #[command(flatten)]
    rig: RigArgs,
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
    #[command(flatten)]
    rig: RigArgs,
}

/// The emulated rig (used by `emulate` and `--emulate`).
#[derive(Args)]
struct RigArgs {
    /// Rig profile: tandem (Model A) or force (Model B). Emulated rigs default to tandem;
    /// a real rig's is taken from its descriptor unless given here.
    #[arg(long)]
    profile: Option<String>,
    /// Sample rate of the emulated rig [Hz].
    #[arg(long, default_value_t = 1000.0)]
    fs: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Pass band of the base excitation [Hz], e.g. 5-9 for the Liberec bench.
    #[arg(long, default_value = "1-15")]
    band: String,
    /// Standard deviation of the base angle [rad].
    #[arg(long, default_value_t = 0.01)]
    base_std: f64,
    /// Angle sensor noise [rad, standard deviation].
    #[arg(long, default_value_t = 2e-5)]
    angle_noise: f64,
    /// The device clock runs this many ppm fast.
    #[arg(long, default_value_t = 30.0)]
    clock_ppm: f64,
    /// Truth parameters of the emulated rig (a replay parameter file; default: nominal).
    #[arg(long)]
    truth: Option<PathBuf>,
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
    /// Write every byte put on the wire to this file.
    #[arg(long)]
    dump: Option<PathBuf>,
}

/// A number and the unit after it: "1500ms" is (1500, "ms").
fn number_and_unit<'a>(name: &str, text: &'a str, what: &str) -> Result<(f64, &'a str)> {
    let t = text.trim();
    let split = t.find(|c: char| c.is_ascii_alphabetic()).unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let v: f64 = num
        .trim()
        .parse()
        .ok()
        .filter(|v: &f64| v.is_finite() && *v >= 0.0)
        .with_context(|| format!("{name} {text:?}: not {what}"))?;
    Ok((v, unit.trim()))
}

fn parse_duration(name: &str, text: &str) -> Result<Duration> {
    let (v, unit) = number_and_unit(name, text, "a duration (e.g. 90s, 1500ms, 2min, 1h)")?;
    let secs = match unit {
        "" | "s" => v,
        "ms" => v * 1e-3,
        "min" | "m" => v * 60.0,
        "h" => v * 3600.0,
        other => bail!("{name} {text:?}: unknown unit {other:?} (s, ms, min, h)"),
    };
    Ok(Duration::from_secs_f64(secs))
}

fn parse_size(name: &str, text: &str) -> Result<u64> {
    let (v, unit) = number_and_unit(name, text, "a size (e.g. 100MB, 1GiB)")?;
    let factor = match unit {
        "" | "B" => 1.0,
        "kB" | "KB" => 1e3,
        "MB" => 1e6,
        "GB" => 1e9,
        "KiB" => 1024.0,
        "MiB" => 1024.0 * 1024.0,
        "GiB" => 1024.0 * 1024.0 * 1024.0,
        other => bail!("{name} {text:?}: unknown unit {other:?} (B, kB, MB, GB, KiB, MiB, GiB)"),
    };
    if v == 0.0 {
        bail!("{name} {text:?}: a size must be more than 0");
    }
    Ok((v * factor) as u64)
}

fn emulator_config(a: &RigArgs) -> Result<(EmulatorConfig, String)> {
    let name = a.profile.as_deref().unwrap_or("tandem");
    let profile =
        Profile::parse(name).with_context(|| format!("--profile {name:?}: expected tandem or force"))?;
    let (lo, hi) = a
        .band
        .trim_end_matches("Hz")
        .split_once('-')
        .and_then(|(l, h)| Some((l.trim().parse::<f64>().ok()?, h.trim().parse::<f64>().ok()?)))
        .with_context(|| format!("--band {:?}: expected LOW-HIGH in Hz, e.g. 5-9", a.band))?;
    let mut cfg = EmulatorConfig {
        profile,
        fs_hz: a.fs,
        seed: a.seed,
        band_hz: (lo, hi),
        base_std_rad: a.base_std,
        angle_noise_rad: a.angle_noise,
        clock_ppm: a.clock_ppm,
        extra_channels: a.extra_channels,
        faults: Faults {
            bit_error_rate: a.bit_error_rate,
            drop_byte_rate: a.drop_byte_rate,
            garbage_per_s: a.garbage_per_s,
            disconnect_every_s: a
                .disconnect_every
                .as_deref()
                .map(|d| parse_duration("--disconnect-every", d).map(|d| d.as_secs_f64()))
                .transpose()?,
            disconnect_for_s: parse_duration("--disconnect-for", &a.disconnect_for)?.as_secs_f64(),
        },
        ..EmulatorConfig::default()
    };
    let mut truth_text = String::new();
    if let Some(path) = &a.truth {
        truth_text = std::fs::read_to_string(path).with_context(|| format!("--truth {}", path.display()))?;
        let file =
            replay::params::ParamFile::parse(&truth_text).with_context(|| format!("{}", path.display()))?;
        match profile {
            Profile::Tandem => {
                cfg.tandem = file
                    .tandem
                    .with_context(|| format!("{}: no [tandem] parameters", path.display()))?
            }
            Profile::Force => {
                cfg.force = file
                    .force
                    .with_context(|| format!("{}: no [force] parameters", path.display()))?
            }
        }
    }
    cfg.validate()?;
    Ok((cfg, truth_text))
}

fn open_dump(path: &Option<PathBuf>) -> Result<Option<std::io::BufWriter<std::fs::File>>> {
    path.as_ref()
        .map(|p| {
            std::fs::File::create(p)
                .map(std::io::BufWriter::new)
                .with_context(|| format!("--dump {}", p.display()))
        })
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

fn mb(bytes: u64) -> f64 {
    bytes as f64 / 1e6
}

fn live_line(l: &Live) -> String {
    let h = &l.health;
    let mut s = format!(
        "{:7.1} s  {} frames  {:.2} Hz  gaps {}  crc {}  resyncs {}  drops {}  {:.1} MB",
        l.elapsed_s,
        h.frames,
        h.fs_device_hz,
        h.gaps,
        h.crc_failures,
        h.resyncs,
        h.drops,
        mb(l.file_bytes)
    );
    if !l.connected {
        s.push_str("  PORT LOST, reconnecting");
    }
    if let Some((t, f)) = &l.last_fault
        && l.elapsed_s - t < 3.0
    {
        s.push_str(&format!("  last fault: {f}"));
    }
    s
}

/// The live dashboard on its own thread: fed without blocking from the logger, it stops the
/// run when the user quits.
struct LiveDashboard {
    tx: EventSender,
    handle: std::thread::JoinHandle<std::io::Result<()>>,
    channels_sent: bool,
}

impl LiveDashboard {
    fn start(profile: &str) -> Result<Self> {
        let mut settings = Settings {
            title: "acquire".into(),
            quit_on_end: true,
            ..Settings::default()
        };
        if profile == "force" {
            settings.excitation = "body_angle_rad".into();
            settings.response = "platform_angle_rad".into();
        }
        let (tx, rx) = tui::channel(1024);
        let input_tx = tx.clone();
        let handle = std::thread::Builder::new()
            .name("acquire-dashboard".into())
            .spawn(move || {
                let mut app = Dashboard::new(settings);
                let r = tui::run(&mut app, &rx, &input_tx, 30.0);
                // The user quit (or the run ended): either way the run stops, cleanly.
                STOP.store(true, Ordering::SeqCst);
                r
            })
            .context("starting the dashboard thread")?;
        Ok(Self {
            tx,
            handle,
            channels_sent: false,
        })
    }

    fn live(&mut self, l: &Live) {
        if !self.channels_sent && !l.channels.is_empty() {
            let channels = l
                .channels
                .iter()
                .zip(l.units.iter().chain(std::iter::repeat(&String::new())))
                .map(|(n, u)| ChannelInfo::new(n.clone(), u.clone()))
                .collect();
            let fs = if l.health.fs_device_hz > 0.0 {
                l.health.fs_device_hz
            } else {
                l.nominal_rate_hz
            };
            // Not waiting for room: retried on the next snapshot if the queue is full.
            self.channels_sent = self.tx.try_control(TuiEvent::Channels {
                source: Source::Measured,
                channels,
                fs_hz: fs,
            });
        }
        let h = &l.health;
        self.tx.data(TuiEvent::Health(HealthView {
            elapsed_s: l.elapsed_s,
            frames: h.frames,
            fs_device_hz: h.fs_device_hz,
            jitter_rms_s: h.jitter_rms_s,
            jitter_max_s: h.jitter_max_s,
            gaps: h.gaps,
            frames_missing: h.frames_missing,
            crc_failures: h.crc_failures,
            framing_errors: h.framing_errors,
            resyncs: h.resyncs,
            drops: h.drops,
            disconnects: l.disconnects,
            connected: l.connected,
            drift_ppm: l.drift_ppm,
            file: l.file.as_ref().map(|p| p.display().to_string()),
            file_bytes: l.file_bytes,
            last_fault: l.last_fault.clone(),
        }));
    }

    /// Samples go to the display only once it knows the channels.
    fn tap(&self) -> impl FnMut(&[f64], &[f64]) + Send + 'static {
        let tx = self.tx.clone();
        move |t: &[f64], v: &[f64]| {
            tx.data(TuiEvent::Samples {
                source: Source::Measured,
                t_s: t.to_vec(),
                values: v.to_vec(),
            });
        }
    }

    /// Ends the view (if the user has not) and puts the terminal back.
    fn finish(self, why: &str) {
        self.tx.control(TuiEvent::End(why.into()));
        drop(self.tx);
        // Not eprintln!: the terminal may be the reason the dashboard ended (gone), and the
        // run must still finish.
        use std::io::Write as _;
        let mut err = std::io::stderr();
        match self.handle.join() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = writeln!(err, "acquire: the dashboard ended ({e}); the recording went on");
            }
            Err(_) => {
                let _ = writeln!(err, "acquire: the dashboard panicked; the recording went on");
            }
        }
    }
}

fn summary(r: &LogReport) -> String {
    let h = &r.health;
    let mut s = String::new();
    for f in &r.files {
        let size = std::fs::metadata(f).map_or(0, |m| m.len());
        s.push_str(&format!("recorded {} ({:.2} MB)\n", f.display(), mb(size)));
    }
    s.push_str(&format!(
        "  {} frames over {:.2} s at {:.3} Hz (device counter), jitter {:.1} us rms, clock drift {:+.1} ppm\n",
        h.frames,
        h.duration_s,
        h.fs_device_hz,
        h.jitter_rms_s * 1e6,
        r.drift_ppm
    ));
    s.push_str(&format!(
        "  lost {} samples: {} gaps, {} CRC failures, {} resyncs, {} dropped ({}), {} disconnects\n",
        r.samples_lost(),
        h.gaps,
        h.crc_failures,
        h.resyncs,
        h.drops,
        if h.drop_reasons.is_empty() {
            "none".to_string()
        } else {
            h.drop_reasons
                .iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        },
        r.disconnects
    ));
    if r.elapsed_s > 0.0 && r.cpu_s > 0.0 {
        s.push_str(&format!(
            "  cpu {:.2} s in {:.1} s ({:.2} % of a core)\n",
            r.cpu_s,
            r.elapsed_s,
            100.0 * r.cpu_s / r.elapsed_s
        ));
    }
    s
}

fn report_json(r: &LogReport, emu: Option<&EmulatorReport>) -> serde_json::Value {
    let mut v = serde_json::json!({
        "files": r.files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        "health": serde_json::to_value(&r.health).unwrap_or_default(),
        "samples_lost": r.samples_lost(),
        "disconnects": r.disconnects,
        "queue_full": r.host_drops.queue_full,
        "framing_errors": r.wire.framing_errors,
        "drift_ppm": r.drift_ppm,
        "elapsed_s": r.elapsed_s,
        "cpu_s": r.cpu_s,
    });
    if let Some(e) = emu {
        v["emulator"] = serde_json::to_value(e.injected).unwrap_or_default();
    }
    v
}

fn record(args: RecordArgs) -> Result<ExitCode> {
    let format = Format::parse(&args.format)
        .with_context(|| format!("--format {:?}: expected binary, text or auto", args.format))?;
    // A directory, or a new path without .mcap: a directory of runs. Anything else: the file.
    let is_dir =
        args.out.is_dir() || (!args.out.exists() && args.out.extension().is_none_or(|e| e != "mcap"));
    let output = if is_dir {
        Output::Dir(args.out.clone())
    } else {
        Output::File(args.out.clone())
    };
    let duration = args
        .duration
        .as_deref()
        .map(|d| parse_duration("--duration", d))
        .transpose()?;
    let mut opts = LogOptions::new(args.port.as_deref().unwrap_or(""), output);
    opts.baud = args.baud;
    opts.format = format;
    opts.overwrite = args.force;
    opts.duration = duration;
    opts.note = args.note.clone();
    if let Some(op) = &args.operator {
        opts.operator = op.clone();
    }
    opts.split_every = args
        .split_every
        .as_deref()
        .map(|d| parse_duration("--split-every", d))
        .transpose()?;
    opts.split_bytes = args
        .split_size
        .as_deref()
        .map(|s| parse_size("--split-size", s))
        .transpose()?;
    opts.start_timeout = parse_duration("--start-timeout", &args.start_timeout)?;
    install_signals()?;

    // Bad emulator flags are refused before the terminal is taken over.
    let emu_cfg = if args.emulate {
        Some(emulator_config(&args.rig)?)
    } else {
        None
    };
    if !args.emulate
        && let Some(p) = &args.rig.profile
    {
        Profile::parse(p).with_context(|| format!("--profile {p:?}: expected tandem or force"))?;
        opts.profile = Some(p.clone());
    }
    let tty = std::io::stderr().is_terminal() && !args.quiet;
    let profile = if args.emulate {
        args.rig.profile.clone().unwrap_or_else(|| "tandem".into())
    } else {
        args.rig.profile.clone().unwrap_or_default()
    };
    let dashboard = tty
        && !args.json
        && !args.no_dashboard
        && std::io::stdout().is_terminal()
        && std::env::var("TERM").is_ok_and(|t| !t.is_empty() && t != "dumb");
    let mut dash = if dashboard {
        Some(LiveDashboard::start(&profile)?)
    } else {
        None
    };
    let tap = dash
        .as_ref()
        .map(|d| Box::new(d.tap()) as Box<acquire::logger::SampleTap<'static>>);
    let bar = (tty && dash.is_none()).then(|| {
        let b = indicatif::ProgressBar::new_spinner();
        b.enable_steady_tick(Duration::from_millis(250));
        b
    });
    let mut last_line = std::time::Instant::now();
    let quiet = args.quiet;
    let mut on_live = |l: &Live| match &bar {
        _ if dash.is_some() => {
            if let Some(d) = dash.as_mut() {
                d.live(l);
            }
        }
        Some(b) => b.set_message(live_line(l)),
        None if !quiet && last_line.elapsed() >= Duration::from_secs(5) => {
            last_line = std::time::Instant::now();
            eprintln!("{}", live_line(l));
        }
        None => {}
    };

    let mut emu_report = None;
    let report = (|| -> Result<LogReport> {
        Ok(if let Some((cfg, truth_text)) = emu_cfg {
            opts.profile = Some(cfg.profile.name().to_string());
            let pty = Pty::open(None)?;
            opts.port = pty.path().display().to_string();
            let emu_duration = opts.duration.take().map(|d| d.as_secs_f64());
            let mut dump = open_dump(&args.rig.dump)?;
            let source_done = AtomicBool::new(false);
            std::thread::scope(|scope| -> Result<LogReport> {
                let cfg_ref = &cfg;
                let done = &source_done;
                let emu = std::thread::Builder::new()
                    .name("acquire-emulator".into())
                    .spawn_scoped(scope, move || {
                        let r = emulator::serve(
                            cfg_ref,
                            pty,
                            &STOP,
                            emu_duration,
                            dump.as_mut().map(|d| d as &mut dyn std::io::Write),
                            &mut |_| {},
                        );
                        done.store(true, Ordering::SeqCst);
                        r
                    })
                    .context("starting the emulator thread")?;
                let mut emu = Some(emu);
                let mut logger = Logger::new(opts, &STOP, Some(&source_done))?;
                if let Some(t) = tap {
                    logger = logger.with_tap(t);
                }
                let mut hook = |w: &mut RecordingWriter, last: bool| -> acquire::Result<()> {
                    if !last {
                        return Ok(());
                    }
                    let Some(handle) = emu.take() else { return Ok(()) };
                    STOP.store(true, Ordering::SeqCst);
                    let (r, _pty) = handle.join().map_err(|_| acquire::AcquireError::Emulator {
                        reason: "the emulator thread panicked".into(),
                    })??;
                    let path = w.path().to_path_buf();
                    let rec = |source| acquire::AcquireError::Recording {
                        path: path.clone(),
                        source,
                    };
                    w.write_metadata(&EmulatorRecord {
                        profile: cfg.profile.name().into(),
                        fs_hz: cfg.fs_hz,
                        seed: cfg.seed,
                        band_hz: format!("{}-{}", cfg.band_hz.0, cfg.band_hz.1),
                        base_std_rad: cfg.base_std_rad,
                        angle_noise_rad: cfg.angle_noise_rad,
                        clock_ppm: cfg.clock_ppm,
                        truth: if truth_text.is_empty() {
                            "nominal".into()
                        } else {
                            "truth.toml".into()
                        },
                        bit_error_rate: cfg.faults.bit_error_rate,
                        drop_byte_rate: cfg.faults.drop_byte_rate,
                        garbage_per_s: cfg.faults.garbage_per_s,
                        injected: r.injected,
                        bytes_sent: r.bytes_sent,
                        descriptors_sent: r.descriptors_sent,
                    })
                    .map_err(rec)?;
                    if !truth_text.is_empty() {
                        w.attach("truth.toml", "application/toml", truth_text.as_bytes(), 0)
                            .map_err(rec)?;
                    }
                    emu_report = Some(r);
                    Ok(())
                };
                let report = logger.run(&mut on_live, &mut hook);
                // On an early error the hook has not run: stop the emulator all the same.
                STOP.store(true, Ordering::SeqCst);
                if let Some(handle) = emu.take() {
                    let _ = handle.join();
                }
                Ok(report?)
            })?
        } else {
            let mut logger = Logger::new(opts, &STOP, None)?;
            if let Some(t) = tap {
                logger = logger.with_tap(t);
            }
            logger.run(&mut on_live, &mut |_, _| Ok(()))?
        })
    })();
    if let Some(d) = dash.take() {
        d.finish("run finished");
    }
    let report = report?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    if args.json {
        println!("{}", report_json(&report, emu_report.as_ref()));
    } else {
        // A closed terminal must not turn a finished recording into a panic.
        use std::io::Write as _;
        let _ = std::io::stdout().write_all(summary(&report).as_bytes());
    }
    Ok(if report.lossy() {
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
        .map(|d| parse_duration("--duration", d))
        .transpose()?;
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
    let mut dump = open_dump(&args.rig.dump)?;
    let (report, _pty) = emulator::serve(
        &cfg,
        pty,
        &STOP,
        duration.map(|d| d.as_secs_f64()),
        dump.as_mut().map(|d| d as &mut dyn std::io::Write),
        &mut |p: &Path| eprintln!("link re-made on {}", p.display()),
    )?;
    let i = report.injected;
    eprintln!(
        "sent {} frames ({} bytes) in {:.1} s; injected {} bit errors, {} dropped bytes, {} garbage bursts, {} disconnects ({} frames unsent); {} bytes not taken by the host",
        i.frames - i.frames_unsent,
        report.bytes_sent,
        report.elapsed_s,
        i.bit_errors,
        i.dropped_bytes,
        i.garbage_bursts,
        i.disconnects,
        i.frames_unsent,
        i.bytes_unheard
    );
    if let Some(path) = &args.report {
        let v = serde_json::json!({
            "injected": serde_json::to_value(i)?,
            "bytes_sent": report.bytes_sent,
            "descriptors_sent": report.descriptors_sent,
            "elapsed_s": report.elapsed_s,
            "outages": report.outages,
        });
        std::fs::write(path, v.to_string()).with_context(|| format!("--report {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

fn ports() -> Result<ExitCode> {
    let ports = acquire::port::list()?;
    if ports.is_empty() {
        eprintln!("no serial ports found (`acquire emulate --link PATH` makes one)");
    }
    for p in ports {
        println!("{}\t{}", p.path, p.kind);
    }
    Ok(ExitCode::SUCCESS)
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
            eprintln!("acquire: {}", datasets::error_line(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_and_sizes_parse_with_units() {
        assert_eq!(parse_duration("d", "90").unwrap(), Duration::from_secs(90));
        assert_eq!(
            parse_duration("d", "1500ms").unwrap(),
            Duration::from_millis(1500)
        );
        assert_eq!(parse_duration("d", "2min").unwrap(), Duration::from_secs(120));
        assert!(parse_duration("d", "2 weeks").is_err());
        assert!(parse_duration("d", "-1s").is_err());
        assert_eq!(parse_size("s", "100MB").unwrap(), 100_000_000);
        assert_eq!(parse_size("s", "1KiB").unwrap(), 1024);
        assert!(parse_size("s", "0").is_err());
    }
}
