//! `analyze tui RUN.mcap [--sim SIM.mcap]`: a recording in the dashboard, played back at a
//! pace (rate, loop, start offset) and free to scroll when paused.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use analysis::AnalysisError;
use analysis::sensors::SensorsView;
use analysis::tui::{self, ChannelInfo, Dashboard, Event, EventSender, HealthView, Settings, Source};
use anyhow::{Context, bail};
use datasets::{Columns, Health};
use vocab::Profile;

#[derive(clap::Args)]
pub struct TuiArgs {
    file: PathBuf,
    /// The simulated recording to overlay (`replay RUN.mcap --out SIM.mcap`).
    #[arg(long, conflicts_with = "params")]
    sim: Option<PathBuf>,
    /// Step this model (a replay parameter file) live beside the playback instead: its
    /// response in the traces and |H1|, its fit and FRF error in the title.
    #[arg(long, value_name = "params.toml")]
    params: Option<PathBuf>,
    #[command(flatten)]
    io: super::Transmission,
    #[arg(long, default_value = vocab::topic::SIM_TANDEM)]
    sim_topic: String,
    /// A second run whose |H1| and coherence (whole record) are drawn beside this one's in the
    /// transmission view.
    #[arg(long, value_name = "B.mcap")]
    compare: Option<PathBuf>,
    /// Playback speed: 1 is the recorded pace, 10 ten times faster.
    #[arg(long, default_value_t = 1.0)]
    rate: f64,
    /// Start this far into the recording [s].
    #[arg(long, default_value_t = 0.0)]
    start: f64,
    /// Play again from the start at the end.
    #[arg(long = "loop")]
    looped: bool,
    /// Initial time window of the traces [s].
    #[arg(long, default_value_t = 10.0)]
    window: f64,
    /// How the live spectra average: linear, or exponential:TAU (e.g. exponential:10s) for a
    /// view that follows the rig.
    #[arg(long, value_name = "MODE", default_value = "linear", value_parser = analysis::tui::live_average)]
    average: analysis::spectral::Average,
}

/// One source as rows, ready to hand out in slices.
struct Rows {
    channels: Vec<ChannelInfo>,
    t: Vec<f64>,
    seq: Vec<u64>,
    values: Vec<f64>,
    fs_hz: f64,
}

impl Rows {
    fn from_columns(c: &Columns) -> Self {
        let n = c.len();
        let t0 = c.device_time_s.first().copied().unwrap_or(0.0);
        let mut values = Vec::with_capacity(n * c.fields.len());
        for i in 0..n {
            values.extend(c.fields.iter().map(|f| f.2[i]));
        }
        let span = c.device_time_s.last().copied().unwrap_or(t0) - t0;
        let frames = c.seq.last().copied().unwrap_or(0) - c.seq.first().copied().unwrap_or(0);
        Self {
            channels: c.fields.iter().map(|f| ChannelInfo::new(&f.0, &f.1)).collect(),
            t: c.device_time_s.iter().map(|t| t - t0).collect(),
            seq: c.seq.clone(),
            values,
            fs_hz: if span > 0.0 { frames as f64 / span } else { 0.0 },
        }
    }

    fn width(&self) -> usize {
        self.channels.len()
    }
}

/// A channel loaded for playback ([`load`]).
struct Loaded {
    rows: Rows,
    health: Option<Health>,
    /// The integrity note of a recording that is not whole.
    note: Option<String>,
    /// The rig's sensors, judged at the run's start.
    sensors: Option<SensorsView>,
    /// The recording's `/events`, their device time on the playback's axis (from the first
    /// frame); those past the frames are left out.
    events: Vec<datasets::Event>,
}

/// A channel as rows, its health record, the integrity note of a recording that is not
/// whole (said on stderr here, and shown in the dashboard as its last fault), and the rig's
/// sensors judged at the run's start.
fn load(path: &Path, topic: &str) -> anyhow::Result<Loaded> {
    let pb = analysis::recording::load_playback(path, topic).map_err(|e| match e {
        AnalysisError::NotIncreasing { .. } => {
            anyhow::anyhow!("{e}; `analyze spectra --resample` tells where")
        }
        e => e.into(),
    })?;
    super::warn(&pb.integrity);
    let note = pb.integrity.map(|i| i.note);
    // Events that cannot be read do not cost the playback: a warning, and none shown.
    let all = match datasets::Recording::open(path)?.events() {
        Ok(e) => e,
        Err(e) => {
            eprintln!(
                "analyze tui: warning: {}: the run's events could not be read: {e}",
                path.display()
            );
            Vec::new()
        }
    };
    let t0 = pb.columns.device_time_s.first().copied().unwrap_or(0.0);
    let events = analysis::recording::event_times(&all, &pb.columns)
        .into_iter()
        .zip(all)
        .filter_map(|(t, e)| {
            t.map(|t| datasets::Event {
                device_time_s: Some(t - t0),
                ..e
            })
        })
        .collect();
    Ok(Loaded {
        events,
        rows: Rows::from_columns(&pb.columns),
        health: pb.health,
        note,
        sensors: pb.sensors,
    })
}

/// Plays the recording in the dashboard; true if a recording read is not whole (data lost).
pub fn run(a: TuiArgs) -> anyhow::Result<bool> {
    if !(a.rate.is_finite() && a.rate > 0.0) {
        bail!(
            "--rate {}: expected a speed above 0 (1 = the recorded pace)",
            a.rate
        );
    }
    if !(a.window.is_finite() && a.window > 0.0) {
        bail!("--window {}: expected a length above 0 s", a.window);
    }
    let Loaded {
        rows: meas,
        health,
        note: meas_note,
        sensors,
        events,
    } = load(&a.file, &a.io.topic)?;
    // A force stabilizer's or a platform's recording: its own names, unless the user gave others.
    let mut a = a;
    let own = vocab::Fields {
        input: std::mem::take(&mut a.io.input),
        output: std::mem::take(&mut a.io.output),
        sim_topic: std::mem::take(&mut a.sim_topic),
    }
    .follow(meas.channels.iter().map(|c| c.name.as_str()));
    (a.io.input, a.io.output, a.sim_topic) = (own.input, own.output, own.sim_topic);
    let mut sim_note = None;
    let sim = match &a.sim {
        Some(p) => {
            let Loaded { rows: s, note, .. } = load(p, &a.sim_topic)?;
            sim_note = note;
            if s.seq != meas.seq {
                return Err(AnalysisError::FramesDiffer {
                    measured: a.file.clone(),
                    simulated: p.clone(),
                }
                .into());
            }
            Some(s)
        }
        None => None,
    };
    let live = match &a.params {
        Some(p) => {
            let profile = Profile::from_fields(meas.channels.iter().map(|c| c.name.as_str()));
            let file = replay::params::ParamFile::load(p).context("--params")?;
            let missing = || format!("--params {}: no [{profile}] parameters", p.display());
            let params = match profile {
                Profile::Tandem => {
                    analysis::live_model::LiveParams::Tandem(Box::new(file.tandem.with_context(missing)?))
                }
                Profile::Force => analysis::live_model::LiveParams::Force(file.force.with_context(missing)?),
                Profile::Platform => analysis::live_model::LiveParams::Platform {
                    params: Box::new(file.platform.with_context(missing)?),
                    output: vocab::layout::SIM_PLATFORM
                        .field_names()
                        .position(|n| n == a.io.output)
                        .with_context(|| {
                            format!(
                                "--params: the platform model has no output {} (it has {})",
                                a.io.output,
                                vocab::layout::SIM_PLATFORM
                                    .field_names()
                                    .collect::<Vec<_>>()
                                    .join(", ")
                            )
                        })?,
                },
            };
            Some(analysis::tui::LiveSpec {
                params,
                replay: replay::engine::ReplaySettings::default(),
            })
        }
        None => None,
    };
    let duration = meas.t.last().copied().unwrap_or(0.0);
    if !(a.start.is_finite() && a.start >= 0.0 && a.start < duration) {
        bail!(
            "--start {}: expected 0 to {duration:.1} s (the recording's length)",
            a.start
        );
    }
    let settings = Settings {
        excitation: a.io.input.clone(),
        response: a.io.output.clone(),
        average: a.average,
        ..Settings::default()
    };
    let compared = a
        .compare
        .as_ref()
        .map(|b| compared_run(b, &a.io, &settings))
        .transpose()?;
    if !std::io::stdout().is_terminal() {
        bail!("analyze tui needs a terminal: stdout is not one (use `analyze report` for files)");
    }
    let not_whole = meas_note.or(sim_note);
    let lost = not_whole.is_some();
    let paused = Arc::new(AtomicBool::new(false));
    let stop = Arc::new(AtomicBool::new(false));
    let name = a
        .file
        .file_name()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let mut app = Dashboard::new(Settings {
        title: format!("analyze tui · {name}"),
        excitation: a.io.input.clone(),
        response: a.io.output.clone(),
        window_s: a.window,
        // The whole recording (up to ten minutes of it) stays scrollable.
        history_s: (duration + 1.0).min(600.0),
        quit_on_end: false,
        pause_flag: Some(Arc::clone(&paused)),
        playback: Some(analysis::tui::Playback {
            rate: a.rate,
            duration_s: duration,
        }),
        ..settings
    });
    if let Some(spec) = live {
        app = app.with_live_model(spec);
    }
    if let Some(v) = sensors {
        app.handle(Event::Sensors(v));
    }
    if !events.is_empty() {
        app.handle(Event::Recorded(events));
    }
    if let Some((label, frf)) = &compared {
        let abs: Vec<f64> = frf.h1.iter().map(|h| h.norm()).collect();
        app.set_comparison(&run_id(&a.file), label, &frf.f_hz, &abs, &frf.coherence);
    }
    let (tx, rx) = tui::channel(256);
    let player = {
        let tx = tx.clone();
        let (paused, stop) = (Arc::clone(&paused), Arc::clone(&stop));
        let file = (
            a.file.display().to_string(),
            std::fs::metadata(&a.file).map_or(0, |m| m.len()),
        );
        let pace = Pace {
            rate: a.rate,
            start_s: a.start,
            looped: a.looped,
        };
        std::thread::Builder::new()
            .name("analyze-player".into())
            .spawn(move || {
                play(
                    &meas,
                    sim.as_ref(),
                    health.as_ref(),
                    not_whole.as_deref(),
                    pace,
                    &file,
                    &tx,
                    &paused,
                    &stop,
                )
            })
            .context("starting the playback thread")?
    };
    let result = tui::run(&mut app, &rx, &tx, 30.0);
    stop.store(true, Ordering::Relaxed);
    drop(rx);
    let _ = player.join();
    result.context("the terminal")?;
    Ok(lost)
}

/// The recording's run id, else its file name.
fn run_id(path: &Path) -> String {
    datasets::Recording::open(path)
        .ok()
        .and_then(|r| r.metadata::<datasets::RunInfo>().ok().flatten())
        .map(|r| r.run_id)
        .filter(|id| !id.trim().is_empty())
        .unwrap_or_else(|| {
            path.file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
        })
}

/// The second run of `--compare`: its id and its whole-record transmission on the
/// dashboard's segment length.
fn compared_run(
    path: &Path,
    io: &super::Transmission,
    settings: &Settings,
) -> anyhow::Result<(String, analysis::frf::Frf)> {
    let s = analysis::recording::load(path, &io.topic, analysis::recording::Sampling::Strict)
        .map_err(super::hint)?;
    let (x, y) = (s.field(&io.input)?, s.field(&io.output)?);
    analysis::recording::not_all_zero(x, &io.input)?;
    let n = tui::segment_samples(settings, s.fs_hz).min(s.frames);
    let welch = analysis::spectral::Welch::new(analysis::spectral::WelchSettings::new(s.fs_hz, n))?;
    let frf = analysis::frf::Frf::from_cross(&welch.cross(x, y)?, welch.window());
    Ok((run_id(path), frf))
}

#[derive(Clone, Copy)]
struct Pace {
    rate: f64,
    start_s: f64,
    looped: bool,
}

/// Hands the rows out at the pace; waits while paused. Health from the recording, with the
/// gaps counted up to the playback position, and `not_whole` (a recording's integrity note) as
/// the last fault.
#[allow(clippy::too_many_arguments)]
fn play(
    m: &Rows,
    s: Option<&Rows>,
    health: Option<&Health>,
    not_whole: Option<&str>,
    pace: Pace,
    file: &(String, u64),
    tx: &EventSender,
    paused: &AtomicBool,
    stop: &AtomicBool,
) {
    let send_channels = |source, r: &Rows| {
        tx.control(Event::Channels {
            source,
            channels: r.channels.clone(),
            fs_hz: r.fs_hz,
        })
    };
    if !send_channels(Source::Measured, m) || s.is_some_and(|s| !send_channels(Source::Simulated, s)) {
        return;
    }
    let n = m.t.len();
    let duration = m.t[n - 1] + 1.0 / m.fs_hz.max(1e-9);
    let mut i = m.t.partition_point(|&t| t < pace.start_s);
    // Data time at the wall-clock origin, and the loop's time offset.
    let (mut origin, mut data0, mut offset) = (Instant::now(), m.t[i], 0.0);
    let mut last_health = Instant::now() - Duration::from_secs(1);
    let (mut gaps, mut missing) = (0u64, 0u64);
    // Sends rows a..b of one source, times shifted by the loop's offset; false once closed.
    let send_step = |source: Source, rows: &Rows, a: usize, b: usize, offset: f64| {
        let w = rows.width();
        tx.control(Event::Samples {
            source,
            t_s: rows.t[a..b].iter().map(|t| t + offset).collect::<Vec<f64>>(),
            values: rows.values[a * w..b * w].to_vec(),
        })
    };
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(20));
        if paused.load(Ordering::Relaxed) {
            // Resume where it stopped.
            origin = Instant::now();
            data0 = m.t.get(i).copied().unwrap_or(m.t[n - 1]);
            continue;
        }
        let now_data = data0 + origin.elapsed().as_secs_f64() * pace.rate;
        let j = m.t.partition_point(|&t| t <= now_data).max(i);
        if j > i {
            for k in i.max(1)..j {
                let d = m.seq[k].saturating_sub(m.seq[k - 1]);
                if d > 1 {
                    gaps += 1;
                    missing += d - 1;
                }
            }
            // Measured first, then the model's same frames: the dashboard pairs them.
            if !send_step(Source::Measured, m, i, j, offset) {
                return;
            }
            if s.is_some_and(|s| !send_step(Source::Simulated, s, i, j, offset)) {
                return;
            }
            i = j;
        }
        if last_health.elapsed() >= Duration::from_millis(250) {
            last_health = Instant::now();
            let h = health.map(HealthView::from).unwrap_or_default();
            tx.data(Event::Health(HealthView {
                elapsed_s: offset + m.t[i.min(n - 1)],
                frames: i as u64,
                fs_device_hz: if h.fs_device_hz > 0.0 {
                    h.fs_device_hz
                } else {
                    m.fs_hz
                },
                gaps,
                frames_missing: missing,
                connected: true,
                drift_ppm: f64::NAN,
                file: Some(file.0.clone()),
                file_bytes: file.1,
                last_fault: not_whole.map(|n| (0.0, n.to_owned())),
                ..h
            }));
        }
        if i >= n {
            if pace.looped {
                offset += duration;
                i = 0;
                (origin, data0) = (Instant::now(), m.t[0]);
                (gaps, missing) = (0, 0);
            } else {
                tx.control(Event::End(
                    "end of recording; q quits, space and arrows scroll".into(),
                ));
                return;
            }
        }
    }
}
