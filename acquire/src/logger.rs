//! The live logger: a named reader thread owns the port and the decoder and stamps every read
//! at the driver boundary; the calling thread maps device time to host time, tracks health,
//! and writes the frames through `datasets`. A bounded queue sits between them: the reader
//! never waits for the disk, and a frame it could not hand over is counted as dropped
//! (`queue_full`), never silently lost.
//!
//! The reader is generic over the link ([`Logger::run_on`]: anything that reads and writes),
//! so that the logger runs on a serial port ([`Logger::run`]) or, in tests, on bytes in memory.
//!
//! Faults: a read error or hang-up (cable pulled) closes the port; the reader reopens the
//! path every [`REOPEN_EVERY`] and logging resumes, the gap counted by the device counter.
//! Stopping (Ctrl-C, SIGTERM, the duration, the source ending) drains what the port still
//! holds, writes `health`, and finishes the file; a killed process loses at most the writer's
//! flush interval.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use datasets::{
    ChannelId, ChannelLayout, Field, Frame, Health, HealthTracker, RecordingWriter, RigInfo, RunInfo,
    WriterOptions,
};

use vocab::Profile;
use vocab::topic::{RIG_SAMPLES, RIG_SAMPLES_SCHEMA};

use crate::clock::ClockMap;
use crate::error::{AcquireError, Result};
use crate::overload::{FullScale, OverloadDetector};
use crate::wire::{self, Descriptor, Event, Format, WireCounters, binary};

/// How often a closed port is tried again.
pub const REOPEN_EVERY: Duration = Duration::from_millis(100);
/// Batches the queue holds (each one read of the port).
pub const QUEUE_BATCHES: usize = 4096;
/// A drain ends after the port was quiet this long...
pub const DRAIN_QUIET: Duration = Duration::from_millis(250);
/// ...or, for a rig that streams on, this long after a stop (Ctrl-C, SIGTERM, the duration):
/// what the port held when the stop came is recorded, what the rig sends after is not.
pub const DRAIN_AFTER_STOP: Duration = Duration::from_millis(100);
/// The longest drain after the source said it is done (the in-process emulator).
pub const DRAIN_AFTER_SOURCE: Duration = Duration::from_secs(2);
/// After a read shorter than this, the reader pauses until about this many bytes could have
/// come (at the recent byte rate) before it reads again.
pub const COALESCE_BYTES: usize = 2048;
/// The longest such pause: at most this much is added to a frame's receive time stamp.
pub const COALESCE: Duration = Duration::from_millis(10);
/// How often a rig without a descriptor is asked for one.
pub const REQUEST_EVERY: Duration = Duration::from_millis(500);

/// Where the recording goes.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// A directory: the next free `run-NNNN.mcap` in it.
    Dir(PathBuf),
    File(PathBuf),
}

/// Everything a logging run needs to know.
#[derive(Debug, Clone)]
pub struct LogOptions {
    pub port: String,
    pub baud: u32,
    pub format: Format,
    pub output: Output,
    pub overwrite: bool,
    /// Stop after this long (host time from the start).
    pub duration: Option<Duration>,
    pub note: String,
    pub operator: String,
    /// Rig profile recorded in `rig` (default: the descriptor's).
    pub profile: Option<Profile>,
    /// Start a new numbered file after this long...
    pub split_every: Option<Duration>,
    /// ...or after this many bytes of frames.
    pub split_bytes: Option<u64>,
    /// Give up when no descriptor (binary) or no sample (text) came within this long.
    pub start_timeout: Duration,
    /// Writer flush interval: what a killed process may lose (0.9 s, so that with the
    /// 50 ms loop a kill -9 loses less than 1 s).
    pub flush_interval: Duration,
    /// `sensors.toml`: the channels it lists are recorded as `(counts - offset) /
    /// sensitivity`, from the wire's raw counts (the descriptor's scale and offset undone);
    /// the file is attached to every part file and kept in its `rig` record.
    pub sensors: Option<datasets::SensorFile>,
    /// One value held this long on a channel is a stuck run ([`crate::overload`]).
    pub stuck_after: Duration,
    /// `limits.toml`: its levels checked on every written sample (after `sensors`), each
    /// crossing a `limit` event; attached to every part file.
    pub limits: Option<crate::limits::LimitFile>,
    /// End the run (as a stop does) at the first alarm of `limits`, with an `auto_stop` event.
    pub stop_on_alarm: bool,
    /// Record only triggered captures ([`crate::trigger`]); the run ends after the last.
    pub trigger: Option<crate::trigger::TriggerSettings>,
}

impl LogOptions {
    pub fn new(port: &str, output: Output) -> Self {
        Self {
            port: port.to_string(),
            baud: 921_600,
            format: Format::Auto,
            output,
            overwrite: false,
            duration: None,
            note: String::new(),
            operator: std::env::var("USER").unwrap_or_default(),
            profile: None,
            split_every: None,
            split_bytes: None,
            start_timeout: Duration::from_secs(5),
            flush_interval: Duration::from_millis(900),
            sensors: None,
            stuck_after: Duration::from_millis(500),
            limits: None,
            stop_on_alarm: false,
            trigger: None,
        }
    }
}

/// The shortest `split_every`: a shorter one makes files faster than they are worth.
pub const MIN_SPLIT_EVERY: Duration = Duration::from_secs(1);
/// The smallest `split_bytes` (1 MB), for the same reason.
pub const MIN_SPLIT_BYTES: u64 = 1_000_000;

impl LogOptions {
    /// Refuses settings that would record nothing or nonsense (a zero duration, splits of
    /// less than [`MIN_SPLIT_EVERY`] or [`MIN_SPLIT_BYTES`]) and an output file that exists
    /// (without `overwrite`), before anything is opened.
    pub fn check(&self) -> Result<()> {
        let bad = |name: &'static str, reason: String| Err(AcquireError::Setting { name, reason });
        if self.duration.is_some_and(|d| d.is_zero()) {
            return bad("duration", "0 s (nothing would be recorded)".into());
        }
        if self.stuck_after.is_zero() {
            return bad("stuck_after", "0 s (every sample would be stuck)".into());
        }
        if let Some(d) = self.split_every
            && d < MIN_SPLIT_EVERY
        {
            return bad(
                "split_every",
                format!("{} s (at least {} s)", d.as_secs_f64(), MIN_SPLIT_EVERY.as_secs()),
            );
        }
        if let Some(b) = self.split_bytes
            && b < MIN_SPLIT_BYTES
        {
            return bad("split_bytes", format!("{b} bytes (at least 1 MB)"));
        }
        if let Some(t) = &self.trigger {
            t.check()?;
            if self.split_every.is_some() || self.split_bytes.is_some() {
                return bad(
                    "trigger",
                    "a triggered run keeps its captures in one file (no splits)".into(),
                );
            }
        }
        if self.stop_on_alarm
            && !self.limits.as_ref().is_some_and(|l| {
                l.limits
                    .values()
                    .any(|v| v.alarm_above.is_some() || v.alarm_below.is_some())
            })
        {
            return bad(
                "stop_on_alarm",
                "no alarm level to stop on (limits.toml with alarm_above or alarm_below)".into(),
            );
        }
        self.check_outputs()
    }

    /// Refuses (without `overwrite`) a run whose output exists: the file, or with splits a
    /// numbered part of it (`STEM-NNN.mcap`). A directory's next `run-NNNN` is free by
    /// construction.
    pub fn check_outputs(&self) -> Result<()> {
        let Output::File(f) = &self.output else {
            return Ok(());
        };
        if self.overwrite {
            return Ok(());
        }
        let exists = |path: &Path| {
            Err(datasets::DatasetError::OutputExists {
                path: path.to_path_buf(),
            }
            .into())
        };
        if f.exists() {
            return exists(f);
        }
        if self.split_every.is_none() && self.split_bytes.is_none() {
            return Ok(());
        }
        let stem = f.with_extension("");
        let (dir, name) = (
            stem.parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new(".")),
            stem.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
        );
        let Ok(entries) = std::fs::read_dir(dir) else {
            return Ok(());
        };
        for e in entries.flatten() {
            let n = e.file_name();
            let part = n
                .to_str()
                .and_then(|n| n.strip_prefix(name.as_str()))
                .and_then(|r| r.strip_prefix('-'))
                .and_then(|r| r.strip_suffix(".mcap"));
            if part.is_some_and(|p| p.len() >= 3 && p.bytes().all(|b| b.is_ascii_digit())) {
                return exists(&e.path());
            }
        }
        Ok(())
    }
}

/// Frames dropped on the host side, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HostDrops {
    /// The writer fell behind and the queue was full.
    pub queue_full: u64,
}

/// A snapshot for the live view.
#[derive(Debug, Clone, Default)]
pub struct Live {
    pub elapsed_s: f64,
    pub health: Health,
    pub file: Option<PathBuf>,
    pub file_bytes: u64,
    pub connected: bool,
    pub disconnects: u64,
    pub drift_ppm: f64,
    /// The last fault seen, with its host time [s since start].
    pub last_fault: Option<(f64, String)>,
    /// The channel names, in descriptor order (empty before the descriptor).
    pub channels: Vec<String>,
    /// Their units.
    pub units: Vec<String>,
    /// The descriptor's nominal sample rate [Hz] (0 before the descriptor).
    pub nominal_rate_hz: f64,
    /// The last sample's values, in channel order.
    pub last_values: Vec<f64>,
    /// The sensors of the rig record last written (`--sensors`; empty without).
    pub sensors: std::collections::BTreeMap<String, datasets::Sensor>,
    /// The channels out of their normal zone (`--limits`): "ALARM precession_angle_rad".
    pub limits: Vec<String>,
    /// A triggered run's captures: (taken, asked for).
    pub captures: Option<(u32, u32)>,
}

impl Live {
    /// The one-line progress report: counts, rate, losses and the file size, with the port's
    /// state and a fault of the last three seconds.
    pub fn line(&self) -> String {
        let h = &self.health;
        let mut s = format!(
            "{:7.1} s  {} frames  {:.2} Hz  gaps {}  crc {}  resyncs {}  drops {}  {:.1} MB",
            self.elapsed_s,
            h.frames,
            h.fs_device_hz,
            h.gaps,
            h.crc_failures,
            h.resyncs,
            h.drops,
            mb(self.file_bytes)
        );
        if !self.connected {
            s.push_str("  PORT LOST, reconnecting");
        }
        if let Some((t, f)) = &self.last_fault
            && self.elapsed_s - t < 3.0
        {
            s.push_str(&format!("  last fault: {f}"));
        }
        if !self.limits.is_empty() {
            s.push_str(&format!("  {}", self.limits.join(", ")));
        }
        if let Some((n, of)) = self.captures {
            s.push_str(&format!("  captures {n}/{of}"));
        }
        s
    }
}

fn mb(bytes: u64) -> f64 {
    bytes as f64 / 1e6
}

/// What a finished run did.
#[derive(Debug, Clone, Default)]
pub struct LogReport {
    pub files: Vec<PathBuf>,
    pub health: Health,
    pub wire: WireCounters,
    pub host_drops: HostDrops,
    pub disconnects: u64,
    pub drift_ppm: f64,
    pub elapsed_s: f64,
    /// CPU time of this process over the run [s] (Linux; 0 elsewhere).
    pub cpu_s: f64,
    /// The alarm that stopped the run (`stop_on_alarm`).
    pub alarm_stop: Option<crate::limits::AlarmStop>,
    /// Events written to `/events`, by kind.
    pub events: BTreeMap<datasets::EventKind, u64>,
    /// A triggered run's captures: (taken, asked for).
    pub captures: Option<(u32, u32)>,
}

impl LogReport {
    /// Samples the device sent that are not in the recording: the device counter's gaps,
    /// which include frames rejected on the wire, dropped on the host, or sent while the
    /// cable was out.
    pub fn samples_lost(&self) -> u64 {
        self.health.frames_missing
    }
    /// True when anything was lost or rejected.
    pub fn lossy(&self) -> bool {
        self.samples_lost() > 0
            || self.health.crc_failures > 0
            || self.health.resyncs > 0
            || self.disconnects > 0
    }

    /// The run's summary for a person: each file with its size, the rate, the losses by kind
    /// and the CPU time.
    pub fn summary(&self) -> String {
        let h = &self.health;
        let mut s = String::new();
        for f in &self.files {
            let size = std::fs::metadata(f).map_or(0, |m| m.len());
            s.push_str(&format!("recorded {} ({:.2} MB)\n", f.display(), mb(size)));
        }
        s.push_str(&format!(
            "  {} frames over {:.2} s at {:.3} Hz (device counter), jitter {:.1} us rms, clock drift {:+.1} ppm\n",
            h.frames,
            h.duration_s,
            h.fs_device_hz,
            h.jitter_rms_s * 1e6,
            self.drift_ppm
        ));
        s.push_str(&format!(
            "  lost {} samples: {} gaps, {} CRC failures, {} resyncs, {} dropped ({}), {} disconnects\n",
            self.samples_lost(),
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
            self.disconnects
        ));
        if !h.overloads.is_empty() || !h.stuck_runs.is_empty() {
            let list = |m: &BTreeMap<String, u64>| {
                m.iter()
                    .map(|(k, v)| format!("{k} {v}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            s.push_str(&format!(
                "  OVERLOADS (samples at or beyond 98 % of full scale): {}; stuck runs: {}\n",
                if h.overloads.is_empty() {
                    "none".into()
                } else {
                    list(&h.overloads)
                },
                if h.stuck_runs.is_empty() {
                    "none".into()
                } else {
                    list(&h.stuck_runs)
                },
            ));
        }
        if let Some((n, of)) = self.captures {
            s.push_str(&format!(
                "  captures {n} of {of}; {} frames not captured (between captures: no loss)\n",
                h.not_captured
            ));
        }
        if !self.events.is_empty() {
            let list: Vec<String> = self.events.iter().map(|(k, n)| format!("{n} {k}")).collect();
            s.push_str(&format!("  events: {}\n", list.join(", ")));
        }
        if let Some(a) = &self.alarm_stop {
            s.push_str(&format!("  {}\n", a.line()));
        }
        if self.elapsed_s > 0.0 && self.cpu_s > 0.0 {
            s.push_str(&format!(
                "  cpu {:.2} s in {:.1} s ({:.2} % of a core)\n",
                self.cpu_s,
                self.elapsed_s,
                100.0 * self.cpu_s / self.elapsed_s
            ));
        }
        s
    }
}

/// Called before each file is finished, with the writer and whether it is the run's last file.
pub type FinishHook<'a> = dyn FnMut(&mut RecordingWriter, bool) -> Result<()> + 'a;

/// What the reader hands over.
enum Msg {
    Samples(Batch),
    Descriptor(Descriptor),
    Disconnected { host_ns: u64, reason: String },
    Reconnected,
    Counters(WireCounters),
    Done(WireCounters),
}

/// The samples of one read, all stamped with that read's host time.
struct Batch {
    host_ns: u64,
    seqs: Vec<u64>,
    device_s: Vec<f64>,
    values: Vec<f64>,
    fault: Option<String>,
    counters: WireCounters,
}

/// Host wall clock at a monotonic instant.
#[derive(Debug, Clone, Copy)]
struct HostClock {
    epoch_ns: u64,
    at: Instant,
}

impl HostClock {
    fn new() -> Self {
        let epoch_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        Self {
            epoch_ns,
            at: Instant::now(),
        }
    }
    fn now_ns(&self) -> u64 {
        self.epoch_ns + self.at.elapsed().as_nanos() as u64
    }
}

/// Reader states, set by the logger.
#[derive(Debug, Default)]
struct ReaderControl {
    /// Read until the port is quiet (or the drain's time is up), then end.
    drain: AtomicBool,
    /// How long a drain may last, from when it was asked for [ms].
    drain_ms: std::sync::atomic::AtomicU64,
    /// End now.
    abort: AtomicBool,
}

/// Opens (and after a loss, reopens) the link the reader reads.
type Opener<P> = Box<dyn FnMut() -> Result<P> + Send>;

struct Reader<P> {
    opts: LogOptions,
    clock: HostClock,
    tx: SyncSender<Msg>,
    control: Arc<ReaderControl>,
    queue_full: Arc<Mutex<u64>>,
    open: Opener<P>,
}

impl<P: Read + Write> Reader<P> {
    fn run(mut self, mut port: P) {
        let mut decoder = wire::decoder(self.opts.format);
        let mut buf = vec![0u8; 1 << 16];
        let mut pending: Vec<Msg> = Vec::new();
        // A rig sends its descriptor at start: ask only if none came within REQUEST_EVERY.
        let mut last_request = Instant::now();
        let mut quiet_since = Instant::now();
        let mut drain_started: Option<Instant> = None;
        let mut last_read = Instant::now();
        let mut byte_rate = 0.0f64;
        let wants_descriptor = self.opts.format != Format::Text;
        loop {
            if self.control.abort.load(Ordering::Relaxed) {
                break;
            }
            if self.control.drain.load(Ordering::SeqCst) {
                let since = *drain_started.get_or_insert_with(Instant::now);
                let limit = Duration::from_millis(self.control.drain_ms.load(Ordering::SeqCst));
                if quiet_since.elapsed() >= DRAIN_QUIET || since.elapsed() >= limit {
                    break;
                }
            }
            if wants_descriptor && decoder.descriptor().is_none() && last_request.elapsed() >= REQUEST_EVERY {
                let _ = port.write_all(&binary::request_descriptor());
                last_request = Instant::now();
            }
            let n = match port.read(&mut buf) {
                Ok(0) => Err("end of file on the port".to_string()),
                Ok(n) => Ok(n),
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                    if !pending.is_empty() {
                        self.flush(&mut pending);
                    }
                    let _ = self.tx.try_send(Msg::Counters(*decoder.counters()));
                    continue;
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => Err(e.to_string()),
            };
            let n = match n {
                Ok(n) => n,
                Err(_) if self.control.drain.load(Ordering::Relaxed) => break,
                Err(reason) => {
                    let host_ns = self.clock.now_ns();
                    let _ = self.tx.send(Msg::Disconnected { host_ns, reason });
                    drop(port);
                    match self.reopen() {
                        Some(p) => {
                            port = p;
                            decoder.reset_link();
                            let _ = self.tx.send(Msg::Reconnected);
                            last_request = Instant::now();
                            continue;
                        }
                        None => {
                            let _ = self.tx.send(Msg::Done(*decoder.counters()));
                            return;
                        }
                    }
                }
            };
            quiet_since = Instant::now();
            let host_ns = self.clock.now_ns();
            let mut batch = new_batch(host_ns);
            decoder.push(&buf[..n], &mut |e| match e {
                Event::Sample(s) => {
                    batch.seqs.push(s.seq);
                    batch.device_s.push(s.device_time_s.unwrap_or(f64::NAN));
                    batch.values.extend_from_slice(s.values);
                }
                Event::Descriptor(d) => {
                    let done = std::mem::replace(&mut batch, new_batch(host_ns));
                    if !done.seqs.is_empty() {
                        pending.push(Msg::Samples(done));
                    }
                    pending.push(Msg::Descriptor(d.clone()));
                }
                Event::Fault(f) => batch.fault = Some(f.to_string()),
            });
            batch.counters = *decoder.counters();
            pending.push(Msg::Samples(batch));
            self.flush(&mut pending);
            // A trickle: let about COALESCE_BYTES gather before the next read (never longer
            // than COALESCE), so that a 1 kHz rig sending frame by frame costs a hundred
            // wake-ups a second, not thousands. A busy port is read again at once.
            let dt = last_read.elapsed().as_secs_f64().max(1e-6);
            last_read = Instant::now();
            byte_rate = 0.8 * byte_rate + 0.2 * (n as f64 / dt);
            if n < COALESCE_BYTES {
                let pause = (COALESCE_BYTES as f64 / byte_rate.max(1.0)).min(COALESCE.as_secs_f64());
                std::thread::sleep(Duration::from_secs_f64(pause));
            }
        }
        let _ = self.tx.send(Msg::Done(*decoder.counters()));
    }

    /// Hands messages over; samples the queue has no room for are counted, not waited for.
    fn flush(&self, pending: &mut Vec<Msg>) {
        for msg in pending.drain(..) {
            match msg {
                Msg::Samples(b) => {
                    let n = b.seqs.len() as u64;
                    match self.tx.try_send(Msg::Samples(b)) {
                        Ok(()) => {}
                        Err(TrySendError::Full(_)) => {
                            if let Ok(mut q) = self.queue_full.lock() {
                                *q += n;
                            }
                        }
                        Err(TrySendError::Disconnected(_)) => return,
                    }
                }
                other => {
                    let _ = self.tx.send(other);
                }
            }
        }
    }

    fn reopen(&mut self) -> Option<P> {
        loop {
            if self.control.abort.load(Ordering::Relaxed) || self.control.drain.load(Ordering::Relaxed) {
                return None;
            }
            std::thread::sleep(REOPEN_EVERY);
            if let Ok(p) = (self.open)() {
                return Some(p);
            }
        }
    }
}

fn new_batch(host_ns: u64) -> Batch {
    Batch {
        host_ns,
        seqs: Vec::new(),
        device_s: Vec::new(),
        values: Vec::new(),
        fault: None,
        counters: WireCounters::default(),
    }
}

/// The next free `run-NNNN` stem in a directory.
pub fn next_run_stem(dir: &Path) -> String {
    let mut max = 0u32;
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let name = e.file_name();
            let name = name.to_string_lossy();
            if let Some(n) = name
                .strip_prefix("run-")
                .and_then(|r| r.get(..4))
                .and_then(|d| d.parse().ok())
            {
                max = max.max(n);
            }
        }
    }
    format!("run-{:04}", max + 1)
}

/// The file being written and what it needs at its end.
struct OpenFile {
    writer: RecordingWriter,
    channel: ChannelId,
    health: HealthTracker,
    opened_at: Instant,
    first_counters: WireCounters,
    first_drops: HostDrops,
    first_disconnects: u64,
    /// The run's overload and stuck counts when the file was opened.
    first_overloads: (Counts, Counts),
}

/// The logging run: owns the writer side; see the module doc.
pub struct Logger<'a> {
    opts: LogOptions,
    stop: &'a AtomicBool,
    source_done: Option<&'a AtomicBool>,
    clock: HostClock,
    stem: PathBuf,
    part: u32,
    files: Vec<PathBuf>,
    descriptor: Option<Descriptor>,
    file: Option<OpenFile>,
    map: ClockMap,
    health_all: HealthTracker,
    counters: WireCounters,
    host_drops: HostDrops,
    disconnects: u64,
    connected: bool,
    last_fault: Option<(f64, String)>,
    last_values: Vec<f64>,
    /// Per descriptor channel: its descriptor scale and offset and its sensor, where
    /// `sensors.toml` lists it.
    calibration: Vec<Option<Calibrated>>,
    run: RunInfo,
    /// The sensors of the rig record last written, for the live view.
    sensors: std::collections::BTreeMap<String, datasets::Sensor>,
    tap: Option<Box<SampleTap<'a>>>,
    /// The counters when the last file was finished (zero at the start): a file's `health`
    /// counts from there, so that every byte and fault of a run is in exactly one file's.
    file_base: (WireCounters, HostDrops, u64),
    /// Events for `/events` (the logger's own, and those of [`Logger::with_events`]), written
    /// into the open file on the writer's thread; those before the first file wait for it.
    pending_events: Vec<datasets::Event>,
    /// Overloads and stuck runs of the descriptor's channels, and the run's counts by name.
    overload: Option<OverloadDetector>,
    overloads: Counts,
    stuck_runs: Counts,
    /// Queues of events made outside the logger (the dashboard, a signal): see [`Logger::with_events`].
    extra_events: Vec<Receiver<datasets::Event>>,
    /// The limits over the current descriptor's channels.
    monitor: Option<crate::limits::Monitor>,
    alarm_stop: Option<crate::limits::AlarmStop>,
    /// The device time of the last sample written [s].
    last_device_s: Option<f64>,
    events_written: BTreeMap<datasets::EventKind, u64>,
    /// The trigger of a triggered run, once the descriptor named its channel.
    trigger: Option<crate::trigger::Armed>,
}

type Counts = BTreeMap<String, u64>;

/// Sees every batch of samples once it is written: device times [s] (the host's where the
/// rig has no clock) and the rows of values. Runs on the writer's thread: keep it cheap and
/// never block in it.
pub type SampleTap<'a> = dyn FnMut(&[f64], &[f64]) + Send + 'a;

/// A channel `sensors.toml` calibrates: the descriptor's scale and offset, to undo, and whether
/// the wire carries integer counts.
#[derive(Debug, Clone)]
struct Calibrated {
    scale: f64,
    offset: f64,
    counts: bool,
    sensor: datasets::Sensor,
}

impl<'a> Logger<'a> {
    /// `stop` ends the run (Ctrl-C); `source_done`, when set, says the source has sent all it
    /// will (the in-process emulator) and the run ends once the port is drained.
    pub fn new(opts: LogOptions, stop: &'a AtomicBool, source_done: Option<&'a AtomicBool>) -> Result<Self> {
        opts.check()?;
        let stem = match &opts.output {
            Output::Dir(dir) => {
                std::fs::create_dir_all(dir).map_err(|e| AcquireError::Io {
                    what: format!("output directory {}", dir.display()),
                    source: e,
                })?;
                dir.join(next_run_stem(dir))
            }
            Output::File(f) => f.with_extension(""),
        };
        let clock = HostClock::new();
        let run = RunInfo {
            run_id: stem
                .file_name()
                .map_or_else(String::new, |s| s.to_string_lossy().into_owned()),
            start_time_ns: clock.epoch_ns,
            start_time_utc: datasets::utc_rfc3339(clock.epoch_ns),
            operator: opts.operator.clone(),
            note: opts.note.clone(),
            tool: "acquire".into(),
            tool_version: env!("CARGO_PKG_VERSION").into(),
            ..RunInfo::default()
        };
        Ok(Self {
            opts,
            stop,
            source_done,
            clock,
            stem,
            part: 0,
            files: Vec::new(),
            descriptor: None,
            file: None,
            map: ClockMap::new(),
            health_all: HealthTracker::new(),
            counters: WireCounters::default(),
            host_drops: HostDrops::default(),
            disconnects: 0,
            connected: true,
            last_fault: None,
            last_values: Vec::new(),
            calibration: Vec::new(),
            run,
            sensors: Default::default(),
            tap: None,
            file_base: Default::default(),
            pending_events: Vec::new(),
            overload: None,
            overloads: Counts::new(),
            stuck_runs: Counts::new(),
            extra_events: Vec::new(),
            monitor: None,
            alarm_stop: None,
            last_device_s: None,
            events_written: BTreeMap::new(),
            trigger: None,
        })
    }

    /// The detector of `d`'s channels: a sensor's full scale, else an integer converter's rails.
    fn overload_of(&self, d: &Descriptor) -> OverloadDetector {
        let full_scales = d
            .channels
            .iter()
            .map(|c| {
                let sensor = self.opts.sensors.as_ref().and_then(|s| s.get(&c.name));
                match (sensor.and_then(|s| s.full_scale), c.encoding) {
                    (Some(fs), _) => FullScale::Si(fs),
                    (None, "i16") => FullScale::Counts(f64::from(i16::MAX)),
                    (None, "i32") => FullScale::Counts(f64::from(i32::MAX)),
                    _ => FullScale::None,
                }
            })
            .collect();
        let fs = if d.sample_rate_hz > 0.0 {
            d.sample_rate_hz
        } else {
            1000.0
        };
        let stuck_after = (self.opts.stuck_after.as_secs_f64() * fs).round() as u64;
        OverloadDetector::new(full_scales, stuck_after)
    }

    /// Overload and stuck checks of one sample's values (`wire`: as decoded, `si`: as recorded).
    fn check_overloads(&mut self, wire: &[f64], si: &[f64], host_ns: u64, device_time_s: f64) {
        let (Some(det), Some(d)) = (self.overload.as_mut(), self.descriptor.as_ref()) else {
            return;
        };
        for (j, c) in d.channels.iter().enumerate() {
            let (Some(&w), Some(&v)) = (wire.get(j), si.get(j)) else {
                break;
            };
            let raw = if c.scale != 0.0 {
                (w - c.offset) / c.scale
            } else {
                w
            };
            let step = det.observe(j, v, raw);
            if step.overload {
                *self.overloads.entry(c.name.clone()).or_default() += 1;
            }
            if step.stuck_began {
                *self.stuck_runs.entry(c.name.clone()).or_default() += 1;
            }
            let stuck_s = self.opts.stuck_after.as_secs_f64();
            self.pending_events
                .extend(step.events(&c.name, &c.unit, v, stuck_s, host_ns, device_time_s));
        }
    }

    /// Also writes the events that come on `rx` (made before the logger, as the binary's
    /// signal listener and dashboard are), from any thread, within the logger's 50 ms loop;
    /// each is stamped on the logger's host clock when it is taken, as frames are.
    pub fn with_events(mut self, rx: Receiver<datasets::Event>) -> Self {
        self.extra_events.push(rx);
        self
    }

    /// Writes the events sent so far into the open file (if there is one yet). An event without
    /// a device time gets that of the last sample written (the moment it concerns, on the
    /// recording's time axis), where there is one.
    fn write_events(&mut self) -> Result<()> {
        let from = self.pending_events.len();
        for rx in &self.extra_events {
            self.pending_events.extend(rx.try_iter());
        }
        // Events made elsewhere are stamped on the clock the frames are stamped on (their
        // senders read the wall clock, which NTP may have stepped since the run began); they
        // are at most the logger's 50 ms loop late.
        let now = self.clock.now_ns();
        for e in &mut self.pending_events[from..] {
            e.time_ns = now;
            if e.device_time_s.is_none() {
                e.device_time_s = self.last_device_s;
            }
        }
        if let Some(f) = self.file.as_mut() {
            for e in self.pending_events.drain(..) {
                f.writer.write_event(&e)?;
                *self.events_written.entry(e.kind).or_default() += 1;
            }
        }
        Ok(())
    }

    /// The limits' crossings of a written batch as events; the first alarm stops the run when
    /// asked to.
    fn check_limits(&mut self, host_ns: u64, device_s: &[f64], host_s: f64, values: &[f64], n_ch: usize) {
        let Some(m) = self.monitor.as_mut() else { return };
        let mut crossings = Vec::new();
        let t: Vec<f64> = device_s
            .iter()
            .map(|&t| if t.is_nan() { host_s } else { t })
            .collect();
        m.feed(&t, values, n_ch, &mut |ch, c, t| {
            crossings.push((ch.to_owned(), *c, t))
        });
        for (ch, c, t) in crossings {
            let abs = m.is_abs(&ch);
            self.pending_events
                .push(crate::limits::crossing_event(&ch, &c, t, host_ns, abs));
            // A run already stopping (Ctrl-C, q, confident) is not stopped by an alarm in
            // its drain: the crossing is an event, the reason it ended stays the first.
            if self.opts.stop_on_alarm
                && self.alarm_stop.is_none()
                && c.to == crate::limits::Zone::Alarm
                && !self.stop.load(Ordering::Relaxed)
            {
                let stop = crate::limits::AlarmStop {
                    channel: ch.clone(),
                    value: c.value,
                    level: c.level,
                    above: c.above,
                    device_time_s: t,
                };
                let mut e = datasets::Event::new(
                    host_ns,
                    datasets::EventKind::AutoStop,
                    datasets::Level::Error,
                    stop.line(),
                );
                e.channel = Some(ch);
                e.value = Some(c.value);
                e.device_time_s = Some(t);
                self.pending_events.push(e);
                self.alarm_stop = Some(stop);
                // As Ctrl-C: the port is drained and the file finished.
                self.stop.store(true, Ordering::SeqCst);
            }
        }
    }

    /// A link fault as an event.
    fn fault_event(
        &mut self,
        host_ns: u64,
        level: datasets::Level,
        text: String,
        device_time_s: Option<f64>,
    ) {
        let mut e = datasets::Event::new(host_ns, datasets::EventKind::Fault, level, text);
        e.device_time_s = device_time_s.filter(|t| t.is_finite()).or(self.last_device_s);
        self.pending_events.push(e);
    }

    fn path_of_part(&self) -> PathBuf {
        let split = self.opts.split_every.is_some() || self.opts.split_bytes.is_some();
        match (&self.opts.output, split) {
            (Output::File(f), false) => f.clone(),
            _ if split => {
                let stem = self.stem.to_string_lossy();
                PathBuf::from(format!("{stem}-{:03}.mcap", self.part))
            }
            _ => self.stem.with_extension("mcap"),
        }
    }

    fn open_file(&mut self) -> Result<()> {
        let Some(d) = &self.descriptor else { return Ok(()) };
        let path = self.path_of_part();
        let fields = d
            .channels
            .iter()
            .map(|c| {
                let sensor = self.opts.sensors.as_ref().and_then(|s| s.get(&c.name));
                let unit = sensor.map_or(c.unit.as_str(), |s| s.unit.as_str());
                Field::new(&c.name, unit, &format!("{} from the rig", c.name))
            })
            .collect();
        let layout = ChannelLayout::new(RIG_SAMPLES, RIG_SAMPLES_SCHEMA, fields)?;
        let mut writer = WriterOptions::new()
            .overwrite(self.opts.overwrite)
            .flush_interval(Some(self.opts.flush_interval))
            .create(&path)?;
        let channel = writer.add_channel(&layout)?;
        let mut run = self.run.clone();
        if self.part > 0 || self.opts.split_every.is_some() || self.opts.split_bytes.is_some() {
            run.note = format!("{} (part {})", run.note, self.part).trim().to_string();
        }
        writer.write_metadata(&run)?;
        let rig = RigInfo {
            profile: self
                .opts
                .profile
                .map_or_else(|| d.profile.clone(), |p| p.name().to_string()),
            source: self.opts.port.clone(),
            baud: Some(self.opts.baud),
            sample_rate_hz: d.sample_rate_hz,
            channel_map: d
                .channels
                .iter()
                .enumerate()
                .map(|(i, c)| (c.name.clone(), format!("channel {i} ({})", c.encoding)))
                .collect(),
            calibration: d
                .channels
                .iter()
                .map(|c| {
                    (
                        c.name.clone(),
                        datasets::Calibration {
                            scale: c.scale,
                            offset: c.offset,
                            unit: c.unit.clone(),
                        },
                    )
                })
                .collect(),
            ..RigInfo::default()
        };
        let mut rig = rig;
        if let Some(limits) = &self.opts.limits {
            writer.attach(
                datasets::LIMITS_ATTACHMENT,
                "application/toml",
                limits.text.as_bytes(),
                self.clock.epoch_ns,
            )?;
        }
        if let Some(sensors) = &self.opts.sensors {
            sensors.fill(&mut rig);
            writer.attach(
                datasets::SENSORS_ATTACHMENT,
                "application/toml",
                sensors.text.as_bytes(),
                self.clock.epoch_ns,
            )?;
        }
        writer.write_metadata(&rig)?;
        self.sensors = rig.sensors;
        writer.flush()?;
        self.files.push(path);
        self.file = Some(OpenFile {
            writer,
            channel,
            health: HealthTracker::new(),
            opened_at: Instant::now(),
            first_counters: self.file_base.0,
            first_drops: self.file_base.1,
            first_disconnects: self.file_base.2,
            first_overloads: (self.overloads.clone(), self.stuck_runs.clone()),
        });
        self.part += 1;
        Ok(())
    }

    fn health_of(&self, tracker: &HealthTracker, since: (WireCounters, HostDrops, u64)) -> Health {
        let (c0, d0, disc0) = since;
        let c = &self.counters;
        let mut h = tracker.health();
        h.crc_failures = c.crc_failures - c0.crc_failures;
        h.resyncs = c.resyncs - c0.resyncs;
        h.bytes = c.bytes - c0.bytes;
        let mut reasons = BTreeMap::new();
        let mut add = |name: &str, n: u64| {
            if n > 0 {
                reasons.insert(name.to_string(), n);
            }
        };
        add("crc", h.crc_failures);
        add("length", c.length_mismatches - c0.length_mismatches);
        add(
            "no_descriptor",
            c.dropped_no_descriptor - c0.dropped_no_descriptor,
        );
        add("queue_full", self.host_drops.queue_full - d0.queue_full);
        h.drops = reasons.values().sum();
        h.framing_errors = c.framing_errors - c0.framing_errors;
        h.disconnects = self.disconnects - disc0;
        h.drop_reasons = reasons;
        h
    }

    /// `h` with the overload and stuck counts since `since` (the run's, without).
    fn with_overloads(&self, mut h: Health, since: Option<&(Counts, Counts)>) -> Health {
        let less = |now: &Counts, then: Option<&Counts>| -> Counts {
            now.iter()
                .map(|(k, &n)| (k.clone(), n - then.and_then(|t| t.get(k)).copied().unwrap_or(0)))
                .filter(|(_, n)| *n > 0)
                .collect()
        };
        h.overloads = less(&self.overloads, since.map(|s| &s.0));
        h.stuck_runs = less(&self.stuck_runs, since.map(|s| &s.1));
        if let (Some(det), Some(d)) = (&self.overload, &self.descriptor) {
            h.overload_checked = d
                .channels
                .iter()
                .zip(det.full_scales())
                .filter(|(_, fs)| *fs != FullScale::None)
                .map(|(c, _)| c.name.clone())
                .collect();
        }
        h
    }

    fn finish_file(&mut self, hook: &mut FinishHook<'_>, last: bool) -> Result<()> {
        let Some(mut f) = self.file.take() else {
            return Ok(());
        };
        if let Some(t) = self.trigger.as_mut() {
            let all = &mut self.health_all;
            t.finish(&mut |h| {
                f.health.not_captured(h.seq, h.device_time_s, h.log_time_ns);
                all.not_captured(h.seq, h.device_time_s, h.log_time_ns);
            });
        }
        let health = self.health_of(&f.health, (f.first_counters, f.first_drops, f.first_disconnects));
        let health = self.with_overloads(health, Some(&f.first_overloads));
        self.file_base = (self.counters, self.host_drops, self.disconnects);
        let result = hook(&mut f.writer, last);
        if let Some(t) = &self.trigger {
            f.writer.write_metadata(&t.record())?;
        }
        f.writer.write_metadata(&health)?;
        f.writer.finish()?;
        result
    }

    fn live(&self) -> Live {
        let file_bytes = self
            .files
            .last()
            .and_then(|p| std::fs::metadata(p).ok())
            .map_or(0, |m| m.len());
        let health = self.with_overloads(
            self.health_of(
                &self.health_all,
                (WireCounters::default(), HostDrops::default(), 0),
            ),
            None,
        );
        Live {
            elapsed_s: self.clock.at.elapsed().as_secs_f64(),
            health,
            file: self.files.last().cloned(),
            file_bytes,
            connected: self.connected,
            disconnects: self.disconnects,
            drift_ppm: self.map.drift_ppm(),
            last_fault: self.last_fault.clone(),
            channels: self
                .descriptor
                .as_ref()
                .map(|d| d.channels.iter().map(|c| c.name.clone()).collect())
                .unwrap_or_default(),
            units: self
                .descriptor
                .as_ref()
                .map(|d| d.channels.iter().map(|c| c.unit.clone()).collect())
                .unwrap_or_default(),
            nominal_rate_hz: self.descriptor.as_ref().map_or(0.0, |d| d.sample_rate_hz),
            last_values: self.last_values.clone(),
            sensors: self.sensors.clone(),
            limits: self.monitor.as_ref().map(|m| m.active()).unwrap_or_default(),
            captures: self.trigger.as_ref().map(crate::trigger::Armed::captures),
        }
    }

    /// The calibration of a descriptor's channels; a sensor for a channel the rig does not
    /// have is an error.
    fn calibration_of(&self, d: &Descriptor) -> Result<Vec<Option<Calibrated>>> {
        let Some(sensors) = &self.opts.sensors else {
            return Ok(Vec::new());
        };
        sensors.check_fields(d.channels.iter().map(|c| c.name.as_str()))?;
        Ok(d.channels
            .iter()
            .map(|c| {
                sensors.get(&c.name).map(|s| Calibrated {
                    scale: c.scale,
                    offset: c.offset,
                    counts: matches!(c.encoding, "i16" | "i32"),
                    sensor: s.clone(),
                })
            })
            .collect())
    }

    fn write_batch(&mut self, b: &Batch) -> Result<()> {
        let calibrated: Vec<f64>;
        let values_in: &[f64] = if self.calibration.iter().any(Option::is_some) && !b.seqs.is_empty() {
            let n_ch = b.values.len() / b.seqs.len();
            calibrated = b
                .values
                .iter()
                .enumerate()
                .map(|(i, &v)| match self.calibration.get(i % n_ch) {
                    // The wire's raw counts (the descriptor's scale and offset undone, and an
                    // integer encoding's count made whole again: exact), then the sensor's.
                    Some(Some(c)) => {
                        let raw = (v - c.offset) / c.scale;
                        datasets::sensors::apply(&c.sensor, if c.counts { raw.round() } else { raw })
                    }
                    _ => v,
                })
                .collect();
            &calibrated
        } else {
            &b.values
        };
        self.counters = b.counters;
        if let Some(f) = &b.fault {
            let t = b.host_ns.saturating_sub(self.clock.epoch_ns) as f64 * 1e-9;
            self.last_fault = Some((t, f.clone()));
            let (text, dev) = (f.clone(), b.device_s.first().copied());
            self.fault_event(b.host_ns, datasets::Level::Warning, text, dev);
        }
        if b.seqs.is_empty() {
            return Ok(());
        }
        if self.file.is_none() {
            self.open_file()?;
        }
        let Some(f) = self.file.as_mut() else {
            return Ok(());
        };
        let n_ch = values_in.len() / b.seqs.len();
        let host_s = (b.host_ns - self.clock.epoch_ns) as f64 * 1e-9;
        for (i, (&seq, &dev)) in b.seqs.iter().zip(&b.device_s).enumerate() {
            // A rig without a clock (text lines without a time column): the host's.
            let device_time_s = if dev.is_nan() { host_s } else { dev };
            self.map.observe(device_time_s, host_s);
            let values = &values_in[i * n_ch..(i + 1) * n_ch];
            if let Some(t) = self.trigger.as_mut() {
                let held = crate::trigger::Held {
                    seq,
                    device_time_s,
                    log_time_ns: b.host_ns,
                    values: values.to_vec(),
                };
                let (map, epoch_ns) = (&self.map, self.clock.epoch_ns);
                let all = &mut self.health_all;
                let fired = t.feed(held, &mut |h: crate::trigger::Held, captured| {
                    if !captured {
                        f.health.not_captured(h.seq, h.device_time_s, h.log_time_ns);
                        all.not_captured(h.seq, h.device_time_s, h.log_time_ns);
                        return Ok(());
                    }
                    f.health.observe(h.seq, h.device_time_s, h.log_time_ns);
                    all.observe(h.seq, h.device_time_s, h.log_time_ns);
                    let publish_s = map.map(h.device_time_s).max(0.0);
                    f.writer.write_frame(
                        f.channel,
                        &Frame {
                            seq: h.seq,
                            device_time_s: h.device_time_s,
                            log_time_ns: h.log_time_ns,
                            publish_time_ns: (epoch_ns + (publish_s * 1e9) as u64).min(h.log_time_ns),
                            values: &h.values,
                        },
                    )
                })?;
                if let Some(e) = fired {
                    self.pending_events.push(e);
                }
                continue;
            }
            let publish_s = self.map.map(device_time_s).max(0.0);
            // The device time on the host clock says when the sample was taken, so it cannot be
            // later than when its bytes were received; where the clock map runs ahead of that
            // (its fit still settling, a read stamped early), it is held at the receive time,
            // as MCAP requires publish_time <= log_time.
            let publish_time_ns = (self.clock.epoch_ns + (publish_s * 1e9) as u64).min(b.host_ns);
            f.health.observe(seq, device_time_s, b.host_ns);
            self.health_all.observe(seq, device_time_s, b.host_ns);
            f.writer.write_frame(
                f.channel,
                &Frame {
                    seq,
                    device_time_s,
                    log_time_ns: b.host_ns,
                    publish_time_ns,
                    values,
                },
            )?;
        }
        if self.overload.is_some() {
            for (i, &dev) in b.device_s.iter().enumerate() {
                let device_time_s = if dev.is_nan() { host_s } else { dev };
                let rows = i * n_ch..(i + 1) * n_ch;
                self.check_overloads(
                    &b.values[rows.clone()],
                    &values_in[rows],
                    b.host_ns,
                    device_time_s,
                );
            }
        }
        self.last_values.clear();
        self.last_values
            .extend_from_slice(&values_in[values_in.len() - n_ch..]);
        self.last_device_s = b.device_s.last().map(|&t| if t.is_nan() { host_s } else { t });
        self.check_limits(b.host_ns, &b.device_s, host_s, values_in, n_ch);
        if self.trigger.as_ref().is_some_and(crate::trigger::Armed::done) {
            // As a confident run: the last capture is whole, the run ends (and drains).
            self.stop.store(true, Ordering::SeqCst);
        }
        if let Some(tap) = self.tap.as_mut() {
            if b.device_s.iter().any(|t| t.is_nan()) {
                let t: Vec<f64> = b
                    .device_s
                    .iter()
                    .map(|&t| if t.is_nan() { host_s } else { t })
                    .collect();
                tap(&t, values_in);
            } else {
                tap(&b.device_s, values_in);
            }
        }
        Ok(())
    }

    fn wants_split(&self) -> bool {
        let Some(f) = &self.file else { return false };
        self.opts.split_every.is_some_and(|d| f.opened_at.elapsed() >= d)
            || self
                .opts
                .split_bytes
                .is_some_and(|b| std::fs::metadata(f.writer.path()).is_ok_and(|m| m.len() >= b))
    }

    /// Hands every written batch to `tap` as well (the live dashboard).
    pub fn with_tap(mut self, tap: Box<SampleTap<'a>>) -> Self {
        self.tap = Some(tap);
        self
    }

    /// Runs on the serial port of the options until stopped; `on_live` gets a snapshot about
    /// four times a second; `hook` runs before each file is finished. Returns what was recorded
    /// where.
    pub fn run(self, on_live: &mut dyn FnMut(&Live), hook: &mut FinishHook<'_>) -> Result<LogReport> {
        let (port, baud) = (self.opts.port.clone(), self.opts.baud);
        self.run_on(move || crate::port::open(&port, baud), on_live, hook)
    }

    /// [`Logger::run`] on any link: `open` opens it at the start and again after it was lost
    /// (a read error, or a read of 0 bytes). A read that finds nothing within its timeout must
    /// return `ErrorKind::TimedOut`, as a serial port's does.
    pub fn run_on<P, O>(
        mut self,
        mut open: O,
        on_live: &mut dyn FnMut(&Live),
        hook: &mut FinishHook<'_>,
    ) -> Result<LogReport>
    where
        P: Read + Write + Send + 'static,
        O: FnMut() -> Result<P> + Send + 'static,
    {
        let port = open()?;
        let (tx, rx) = sync_channel(QUEUE_BATCHES);
        let control = Arc::new(ReaderControl::default());
        let queue_full = Arc::new(Mutex::new(0u64));
        let reader = Reader {
            opts: self.opts.clone(),
            clock: self.clock,
            tx,
            control: Arc::clone(&control),
            queue_full: Arc::clone(&queue_full),
            open: Box::new(open),
        };
        let handle = std::thread::Builder::new()
            .name("acquire-reader".into())
            .spawn(move || reader.run(port))
            .map_err(|e| AcquireError::Io {
                what: "starting the reader thread".into(),
                source: e,
            })?;
        let cpu0 = cpu_seconds();
        let result = self.main_loop(&rx, &control, &queue_full, on_live);
        control.abort.store(true, Ordering::Relaxed);
        // Whatever the reader still hands over until it has ended is recorded before the file
        // is finished (received while waiting, so that the reader never blocks on a full queue).
        loop {
            let ended = handle.is_finished();
            while let Ok(msg) = rx.try_recv() {
                if let Msg::Samples(b) = msg
                    && result.is_ok()
                {
                    let _ = self.write_batch(&b);
                }
            }
            if ended {
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let _ = handle.join();
        if let Ok(q) = queue_full.lock() {
            self.host_drops.queue_full = *q;
        }
        let events = self.write_events();
        let finished = self.finish_file(hook, true);
        events?;
        result?;
        finished?;
        let health = self.with_overloads(
            self.health_of(
                &self.health_all,
                (WireCounters::default(), HostDrops::default(), 0),
            ),
            None,
        );
        Ok(LogReport {
            files: std::mem::take(&mut self.files),
            health,
            wire: self.counters,
            host_drops: self.host_drops,
            disconnects: self.disconnects,
            drift_ppm: self.map.drift_ppm(),
            elapsed_s: self.clock.at.elapsed().as_secs_f64(),
            cpu_s: cpu_seconds() - cpu0,
            alarm_stop: self.alarm_stop.take(),
            events: std::mem::take(&mut self.events_written),
            captures: self.trigger.as_ref().map(crate::trigger::Armed::captures),
        })
    }

    fn main_loop(
        &mut self,
        rx: &Receiver<Msg>,
        control: &ReaderControl,
        queue_full: &Mutex<u64>,
        on_live: &mut dyn FnMut(&Live),
    ) -> Result<()> {
        let started = Instant::now();
        let mut last_live = Instant::now();
        let mut draining = false;
        loop {
            let source_done = self.source_done.is_some_and(|d| d.load(Ordering::Relaxed));
            let stop_now = self.stop.load(Ordering::Relaxed)
                || source_done
                || self.opts.duration.is_some_and(|d| started.elapsed() >= d);
            if stop_now && !draining {
                draining = true;
                let limit = if source_done {
                    DRAIN_AFTER_SOURCE
                } else {
                    DRAIN_AFTER_STOP
                };
                control.drain_ms.store(limit.as_millis() as u64, Ordering::SeqCst);
                control.drain.store(true, Ordering::SeqCst);
            }
            match rx.recv_timeout(Duration::from_millis(50)) {
                Ok(Msg::Samples(b)) => self.write_batch(&b)?,
                Ok(Msg::Counters(c)) => self.counters = c,
                Ok(Msg::Descriptor(d)) => {
                    if self
                        .descriptor
                        .as_ref()
                        .is_some_and(|cur| cur.channels != d.channels)
                    {
                        // Other channels: they go to a file of their own.
                        let mut no_hook = |_: &mut RecordingWriter, _: bool| Ok(());
                        self.finish_file(&mut no_hook, false)?;
                        if self.opts.split_every.is_none() && self.opts.split_bytes.is_none() {
                            self.opts.split_bytes = Some(u64::MAX);
                        }
                    }
                    self.calibration = self.calibration_of(&d)?;
                    if self
                        .descriptor
                        .as_ref()
                        .is_none_or(|cur| cur.channels != d.channels)
                    {
                        // Other channels: detectors and limits afresh. The same descriptor again
                        // (after a reconnect, or asked for) keeps their state: a channel in a
                        // zone stays in it, with no event.
                        self.overload = Some(self.overload_of(&d));
                        if let Some(limits) = &self.opts.limits {
                            let names: Vec<&str> = d.channels.iter().map(|c| c.name.as_str()).collect();
                            self.monitor = Some(crate::limits::Monitor::new(limits, &names)?);
                        }
                    }
                    if let Some(t) = &self.opts.trigger {
                        if d.sample_rate_hz.is_nan() || d.sample_rate_hz <= 0.0 {
                            return Err(AcquireError::Setting {
                                name: "trigger",
                                reason: "the rig states no sample rate, and captures are counted in samples"
                                    .into(),
                            });
                        }
                        let at = t
                            .condition
                            .channel_index(d.channels.iter().map(|c| c.name.as_str()))?;
                        match self.trigger.as_mut() {
                            Some(armed) => armed.channel = at,
                            None => self.trigger = Some(crate::trigger::Armed::new(t, at, d.sample_rate_hz)),
                        }
                    }
                    self.descriptor = Some(d);
                }
                Ok(Msg::Disconnected { host_ns, reason }) => {
                    self.disconnects += 1;
                    self.connected = false;
                    let t = host_ns.saturating_sub(self.clock.epoch_ns) as f64 * 1e-9;
                    self.last_fault = Some((t, format!("port lost: {reason}")));
                    self.fault_event(
                        host_ns,
                        datasets::Level::Error,
                        format!("port lost: {reason}"),
                        None,
                    );
                    // No capture or pre-trigger spans the loss.
                    if let Some(t) = self.trigger.as_mut() {
                        let all = &mut self.health_all;
                        let file = self.file.as_mut().map(|f| &mut f.health);
                        let mut file = file;
                        t.interrupt(&mut |h| {
                            if let Some(fh) = file.as_deref_mut() {
                                fh.not_captured(h.seq, h.device_time_s, h.log_time_ns);
                            }
                            all.not_captured(h.seq, h.device_time_s, h.log_time_ns);
                        });
                    }
                    if let Some(f) = self.file.as_mut() {
                        let _ = f.writer.flush();
                    }
                }
                Ok(Msg::Reconnected) => {
                    self.connected = true;
                    let now = self.clock.now_ns();
                    self.fault_event(now, datasets::Level::Info, "port back".into(), None);
                }
                Ok(Msg::Done(c)) => {
                    self.counters = c;
                    return Ok(());
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Ok(()),
            }
            self.write_events()?;
            if let Some(f) = self.file.as_mut() {
                f.writer.tick()?;
            }
            if self.wants_split() {
                let mut no_hook = |_: &mut RecordingWriter, _: bool| Ok(());
                self.finish_file(&mut no_hook, false)?;
                self.open_file()?;
            }
            let waited = started.elapsed();
            // Frames a triggered run leaves out before its first capture came in all the same.
            if self.health_all.received() == 0 && waited >= self.opts.start_timeout && !draining {
                let c = self.counters;
                return Err(if c.bytes == 0 {
                    AcquireError::Silent {
                        port: self.opts.port.clone(),
                        waited_s: waited.as_secs_f64(),
                    }
                } else {
                    AcquireError::NoDescriptor {
                        port: self.opts.port.clone(),
                        waited_s: waited.as_secs_f64(),
                        bytes: c.bytes,
                        framing: c.framing_errors,
                        crc: c.crc_failures,
                    }
                });
            }
            if last_live.elapsed() >= Duration::from_millis(250) {
                last_live = Instant::now();
                if let Ok(q) = queue_full.lock() {
                    self.host_drops.queue_full = *q;
                }
                on_live(&self.live());
            }
        }
    }
}

/// CPU time (user + system) of this process [s], from /proc (Linux), else 0.
pub fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // Fields after the parenthesized command name; utime and stime are the 12th and 13th.
    let Some(rest) = stat.rfind(')').map(|i| &stat[i + 1..]) else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // USER_HZ is 100 on every Linux.
    (ticks(11) + ticks(12)) / 100.0
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use std::collections::VecDeque;

    use datasets::{Recording, TimeRange};

    use super::*;
    use crate::wire::binary::{self, ChannelSpec, Encoder, Encoding, cobs_frame};

    /// A link in memory: reads hand out the rig's bytes a chunk at a time, then time out as a
    /// quiet port does; what the host writes is kept.
    struct Duplex {
        from_rig: VecDeque<u8>,
        chunk: usize,
        to_rig: Arc<Mutex<Vec<u8>>>,
    }

    impl Read for Duplex {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            if self.from_rig.is_empty() {
                std::thread::sleep(Duration::from_millis(5));
                return Err(std::io::ErrorKind::TimedOut.into());
            }
            let n = buf.len().min(self.chunk).min(self.from_rig.len());
            for (b, x) in buf.iter_mut().zip(self.from_rig.drain(..n)) {
                *b = x;
            }
            Ok(n)
        }
    }

    impl Write for Duplex {
        fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
            self.to_rig.lock().unwrap().extend_from_slice(bytes);
            Ok(bytes.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn an_encoded_run_through_an_in_memory_link_is_recorded_whole() {
        let ch = |name: &str, encoding, scale| ChannelSpec {
            name: name.into(),
            unit: "rad".into(),
            encoding,
            scale,
            offset: 0.0,
        };
        let d = binary::Descriptor {
            profile: "tandem".into(),
            tick_hz: 1_000_000,
            sample_rate_hz: 1000.0,
            channels: vec![
                ch(vocab::field::BASE_ANGLE_RAD, Encoding::I16, 2e-5),
                ch(vocab::field::FRAME_ANGLE_RAD, Encoding::I32, 1e-6),
            ],
        };
        let raw = |s: u32| [(s % 100) as f64, -(s as f64)];
        let mut enc = Encoder::new();
        let mut bytes = vec![0u8];
        cobs_frame(enc.descriptor_frame(&d).unwrap(), &mut bytes);
        for s in 0..2000u32 {
            cobs_frame(
                enc.sample_frame(&d, s, s as u64 * 1000, &raw(s)).unwrap(),
                &mut bytes,
            );
        }
        let to_rig = Arc::new(Mutex::new(Vec::new()));
        let mut link = Some(Duplex {
            from_rig: bytes.into(),
            chunk: 777,
            to_rig: Arc::clone(&to_rig),
        });

        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("memory.mcap");
        let mut opts = LogOptions::new("memory", Output::File(out.clone()));
        opts.format = Format::Binary;
        let stop = AtomicBool::new(false);
        // The source has sent all it will: the logger drains the link and finishes.
        let done = AtomicBool::new(true);
        let report = Logger::new(opts, &stop, Some(&done))
            .unwrap()
            .run_on(
                move || {
                    link.take().ok_or(AcquireError::PortMissing {
                        port: "memory".into(),
                    })
                },
                &mut |_| {},
                &mut |_, _| Ok(()),
            )
            .unwrap();

        assert_eq!(report.files, vec![out.clone()]);
        assert!(!report.lossy(), "{report:?}");
        assert_eq!((report.wire.frames, report.wire.descriptors), (2000, 1));
        assert!(
            to_rig.lock().unwrap().is_empty(),
            "the descriptor came: none asked for"
        );
        let rec = Recording::open(&out).unwrap();
        let cols = rec.read_columns(RIG_SAMPLES, TimeRange::ALL).unwrap();
        assert_eq!(cols.seq, (0..2000).collect::<Vec<u64>>());
        assert_eq!(cols.device_time_s[1234], 1.234);
        for (i, s) in (0..2000u32).enumerate() {
            let [a, b] = raw(s);
            assert_eq!(cols.fields[0].2[i], 2e-5 * a, "sample {s}");
            assert_eq!(cols.fields[1].2[i], 1e-6 * b, "sample {s}");
            assert!(cols.publish_time_ns[i] <= cols.log_time_ns[i], "sample {s}");
        }
        let rig: RigInfo = rec.metadata().unwrap().unwrap();
        assert_eq!((rig.profile.as_str(), rig.source.as_str()), ("tandem", "memory"));
        assert_eq!(rig.channel_map["base_angle_rad"], "channel 0 (i16)");
        let health: Health = rec.metadata().unwrap().unwrap();
        assert_eq!((health.frames, health.gaps), (2000, 0));
    }
}
