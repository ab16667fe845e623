//! The I/O shell around the numeric core (feature `cli`): a channel of a recording read and
//! checked before any FFT (its sampling uniform, or resampled on request), the tolerance and
//! parameter files, and tables written out. Every error names the file (and channel) it is about.
//! A recording that is not whole (cut off, damaged, rebuilt by `recover`) is read as far as it
//! goes, and says so: [`Integrity`]. Every file is written whole or not at all: [`publish`].

use std::path::{Path, PathBuf};

use datasets::table::{TableFormat, write_columns};
use datasets::{Columns, Completeness, Health, Recording, TimeRange};

use crate::error::{AnalysisError, Result};

/// Each event's device time [s]: its own, else that of the first frame logged (host time) at
/// or after it, else `None` (after the last frame, or no frames).
pub fn event_times(events: &[datasets::Event], c: &Columns) -> Vec<Option<f64>> {
    events
        .iter()
        .map(|e| {
            e.device_time_s.filter(|t| t.is_finite()).or_else(|| {
                let i = c.log_time_ns.partition_point(|&t| t < e.time_ns);
                c.device_time_s.get(i).copied()
            })
        })
        .collect()
}
use crate::metrics::Tolerances;
use crate::sampling;
use crate::stream::{self, StreamMode};

/// Tolerated deviation of the device time stamps from the counter's grid, as a fraction of the
/// sampling interval.
pub const SAMPLING_TOLERANCE: f64 = 0.05;

/// How a channel's sampling is dealt with before spectra.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sampling {
    /// Integrity-gated (the default): gaps, counter faults, link faults, clock steps and
    /// overloads are mapped ([`Signals::faults`]) and the spectra are laid around them.
    Gate,
    /// A record whose sampling is not uniform is an error (no gate).
    Strict,
    /// A record whose sampling is not uniform is resampled onto a uniform grid (no gate).
    Resample,
}

impl Sampling {
    /// Resampling asked for wins (it is today's whole-record resampling, ungated); else the
    /// gate unless it is off.
    pub fn of(resample: bool, gate: bool) -> Self {
        match (resample, gate) {
            (true, _) => Sampling::Resample,
            (false, true) => Sampling::Gate,
            (false, false) => Sampling::Strict,
        }
    }
}

/// A channel's columns with the sampling checked (or resampled), its rate and what the check
/// found. Streamed ([`load_with`]), the columns hold only the first frames (the first 10 s, at
/// most all of them) and the commands go through the recording again for the rest.
#[derive(Debug, Clone)]
pub struct Signals {
    /// The recording it came from.
    pub path: PathBuf,
    /// Every frame, or when `streamed` the first ones.
    pub columns: Columns,
    /// Frames in the channel (as read: all of them, or up to where a cut-off file ends).
    pub frames: usize,
    /// The columns are the first frames only: the rest is read again, chunk by chunk.
    pub streamed: bool,
    /// The columns were resampled onto a uniform grid (in memory: not what the file holds).
    pub resampled: bool,
    /// Rate from the device counter over the device time span [Hz].
    pub fs_hz: f64,
    /// One line on the sampling (and the resampling, when done).
    pub note: String,
    /// Set when the recording is not whole: what was read is not all there was.
    pub integrity: Option<Integrity>,
    /// With the gate ([`Sampling::Gate`]): where the record is not clean, every frame mapped
    /// (also when streamed); `None` without the gate.
    pub faults: Option<datasets::FaultMap>,
}

/// A recording that is not whole: cut off, damaged, or rebuilt by `datasets recover`. What a
/// command reads from it is only part of the run, and the command must say so.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Integrity {
    /// `TRUNCATED`, `DAMAGED` or `RECOVERED`.
    pub kind: &'static str,
    /// The one line to show, naming the file ([`Recording::integrity_note`]).
    pub note: String,
}

impl Integrity {
    /// `None` for a whole recording.
    pub fn of(rec: &Recording) -> Option<Self> {
        let note = rec.integrity_note()?;
        let kind = match rec.completeness() {
            Completeness::Truncated { .. } => "TRUNCATED",
            Completeness::Damaged { .. } => "DAMAGED",
            Completeness::Complete => "RECOVERED",
        };
        Some(Self { kind, note })
    }
}

impl Signals {
    /// The gate for an estimate from `channels` (their overloads, every break); `None`
    /// without the gate.
    pub fn gate(&self, channels: &[&str]) -> Option<crate::gate::Gate> {
        self.faults.as_ref().map(|m| crate::gate::Gate::of(m, channels))
    }

    /// How the channel was loaded: to load it again the same way.
    pub fn sampling(&self) -> Sampling {
        if self.faults.is_some() {
            Sampling::Gate
        } else if self.resampled {
            Sampling::Resample
        } else {
            Sampling::Strict
        }
    }

    /// The values of field `name`; the error lists the fields there are.
    pub fn field(&self, name: &str) -> Result<&[f64]> {
        self.columns.field(name).ok_or_else(|| self.no_field(name))
    }

    /// The error of [`Signals::field`] for a field `name` that is not there.
    pub fn no_field(&self, name: &str) -> AnalysisError {
        AnalysisError::NoField {
            path: self.path.clone(),
            topic: self.columns.topic.clone(),
            field: name.to_owned(),
            fields: self.field_names(),
        }
    }

    /// The field names in layout order.
    pub fn field_names(&self) -> Vec<String> {
        self.columns.fields.iter().map(|f| f.0.clone()).collect()
    }

    /// The unit of field `name` ("" for none or no such field).
    pub fn unit(&self, name: &str) -> &str {
        self.columns
            .fields
            .iter()
            .find(|f| f.0 == name)
            .map_or("", |f| f.1.as_str())
    }

    /// An error unless `simulated` holds the same frames (device counters) as these (both
    /// in memory; streamed, the commands compare the counters as they go).
    pub fn same_frames(&self, simulated: &Signals) -> Result<()> {
        if self.columns.seq == simulated.columns.seq {
            Ok(())
        } else {
            Err(self.frames_differ(simulated))
        }
    }

    /// The error of [`Signals::same_frames`].
    pub fn frames_differ(&self, simulated: &Signals) -> AnalysisError {
        AnalysisError::FramesDiffer {
            measured: self.path.clone(),
            simulated: simulated.path.clone(),
        }
    }

    /// The layout index of field `name` (the error of [`Signals::field`] if there is none).
    pub fn field_index(&self, name: &str) -> Result<usize> {
        self.columns
            .fields
            .iter()
            .position(|f| f.0 == name)
            .ok_or_else(|| self.no_field(name))
    }
}

/// Opens `path` and reads channel `topic`, at least two frames of it (`purpose` says what for,
/// in the error).
fn read_channel(path: &Path, topic: &str, purpose: &'static str) -> Result<(Recording, Columns)> {
    let rec = Recording::open(path)?;
    let cols = rec.read_columns(topic, TimeRange::ALL)?;
    if cols.len() < 2 {
        return Err(AnalysisError::TooFewFrames {
            path: path.to_path_buf(),
            topic: topic.to_owned(),
            frames: cols.len(),
            purpose,
        });
    }
    Ok((rec, cols))
}

/// Channel `topic` of the recording at `path`, ready for spectra: its sampling checked against
/// the device counter. Gated, the faults are mapped (the counter's gaps and reversals, the
/// link-fault and overload events, and clock steps) and nothing is refused; otherwise a
/// sampling that is not uniform is an error ([`AnalysisError::is_non_uniform`]) or, with
/// [`Sampling::Resample`], the whole record linearly interpolated onto a uniform grid.
pub fn load(path: &Path, topic: &str, sampling: Sampling) -> Result<Signals> {
    let (rec, cols) = read_channel(path, topic, "analyze")?;
    let integrity = Integrity::of(&rec);
    let report = sampling::check(&cols.seq, &cols.device_time_s, SAMPLING_TOLERANCE)?;
    let faults = if sampling == Sampling::Gate {
        let (events, _) = gate_events(&rec);
        let mut map = datasets::FaultMap::of(&cols.seq, &cols.device_time_s, &events);
        let mut steps = Vec::new();
        sampling::ClockCheck::new(report.fs_hz, SAMPLING_TOLERANCE).push(
            &cols.seq,
            &cols.device_time_s,
            &mut steps,
        );
        for at in steps {
            map.add_break(at, datasets::BreakKind::Clock);
        }
        Some(map)
    } else {
        None
    };
    checked(
        path,
        topic,
        report,
        integrity,
        sampling,
        faults.as_ref(),
        |fs_hz| Ok(resampled(&cols, fs_hz)),
    )
    .map(|(report, columns, note, integrity)| Signals {
        note: note + &unreadable_events_note(sampling, &rec),
        path: path.to_path_buf(),
        frames: columns.as_ref().map_or(cols.len(), Columns::len),
        resampled: columns.is_some(),
        columns: columns.unwrap_or(cols),
        streamed: false,
        fs_hz: report.fs_hz,
        integrity,
        faults,
    })
}

/// The run's events for the gate: those that read, or none (a damaged `/events` costs the
/// analysis nothing: the gate then works from the counter and the clock alone) with why.
fn gate_events(rec: &Recording) -> (Vec<datasets::Event>, Option<String>) {
    match rec.events() {
        Ok(e) => (e, None),
        Err(e) => (Vec::new(), Some(datasets::error_line(&e))),
    }
}

/// The note's words when the gate could not read the events.
fn unreadable_events_note(sampling: Sampling, rec: &Recording) -> String {
    match (sampling, gate_events(rec).1) {
        (Sampling::Gate, Some(why)) => format!(
            "; the events do not read ({why}): gated on the counter and the clock only, no link faults or overloads"
        ),
        _ => String::new(),
    }
}

/// The note's words on a gated record's faults: `""` for a clean one.
fn faults_note(map: &datasets::FaultMap) -> String {
    if map.is_clean() {
        return String::new();
    }
    let mut kinds = std::collections::BTreeMap::<&str, usize>::new();
    for b in &map.breaks {
        *kinds.entry(b.kind.as_str()).or_default() += 1;
    }
    let mut parts: Vec<String> = kinds.iter().map(|(k, n)| format!("{n} {k}")).collect();
    if !map.overloads.is_empty() {
        parts.push(format!("{} overload runs", map.overloads.len()));
    }
    format!(
        "; GATED: segments only on the clean stretches between the faults ({})",
        parts.join(", ")
    )
}

/// What the sampling check decides, in memory or streamed: the report, the resampled columns
/// (from `resample`, only when the sampling is not uniform and resampling was asked for), the
/// note, and the integrity; or the error naming the channel.
type Checked = (
    sampling::SamplingReport,
    Option<Columns>,
    String,
    Option<Integrity>,
);

fn checked(
    path: &Path,
    topic: &str,
    report: sampling::SamplingReport,
    integrity: Option<Integrity>,
    sampling: Sampling,
    faults: Option<&datasets::FaultMap>,
    resampled: impl FnOnce(f64) -> Result<Columns>,
) -> Result<Checked> {
    let mut note = format!(
        "sampling: {} frames at {:.4} Hz (device counter), max deviation {:.2e} s, {} gaps",
        report.samples,
        report.fs_hz,
        report.max_deviation_s,
        report.gaps.len()
    );
    if let Some(map) = faults {
        note += &faults_note(map);
        return Ok((report, None, note, integrity));
    }
    let columns = match report.require_uniform() {
        Ok(()) => None,
        Err(e) if sampling != Sampling::Resample => {
            return Err(AnalysisError::InChannel {
                path: path.to_path_buf(),
                topic: topic.to_owned(),
                source: Box::new(e),
            });
        }
        Err(_) => {
            note += "; RESAMPLED onto a uniform grid (linear interpolation), not gated";
            Some(resampled(report.fs_hz)?)
        }
    };
    Ok((report, columns, note, integrity))
}

/// [`load`], the channel read whole into memory or streamed as `mode` decides (by the frame
/// count in the recording's summary); the commands' results are the same either way. Streamed,
/// the sampling is checked in one pass and only the first frames are kept (the first 10 s at
/// the rate found, for the report's traces); a record that is to be resampled is read whole
/// into memory whatever the mode (the resampling does not stream).
pub fn load_with(path: &Path, topic: &str, sampling: Sampling, mode: StreamMode) -> Result<Signals> {
    let rec = Recording::open(path)?;
    let ch = rec.channel(topic)?;
    let (frames, fields, name) = (ch.frames, ch.layout.fields.len(), ch.topic.clone());
    if frames < 2 || !mode.streams(frames, fields) {
        drop(rec);
        return load(path, topic, sampling);
    }
    let head = |fs_hz: f64| (10.0 * fs_hz) as usize;
    let guess = stream::last_frame_guess(&rec, topic)?.unwrap_or((0, f64::NAN));
    let events = if sampling == Sampling::Gate {
        Some(gate_events(&rec).0)
    } else {
        None
    };
    let events = events.as_deref();
    let pass = match stream::check_sampling(&rec, topic, guess, SAMPLING_TOLERANCE, head, events)? {
        Ok(p) => p,
        Err(Some(last)) => match stream::check_sampling(&rec, topic, last, SAMPLING_TOLERANCE, head, events)?
        {
            Ok(p) => p,
            Err(_) => return load(path, topic, sampling),
        },
        Err(None) => return load(path, topic, sampling),
    };
    let integrity = Integrity::of(&rec);
    let faults = pass.faults;
    let (report, columns, note, integrity) = checked(
        path,
        topic,
        pass.report,
        integrity,
        sampling,
        faults.as_ref(),
        |_| Ok(Columns::default()),
    )?;
    if columns.is_some() {
        // Not uniform, and to be resampled: in memory.
        drop(rec);
        return load(path, topic, sampling);
    }
    let mut head = pass.head;
    head.topic = name;
    Ok(Signals {
        path: path.to_path_buf(),
        columns: head,
        frames: report.samples,
        streamed: true,
        resampled: false,
        fs_hz: report.fs_hz,
        note: note + &unreadable_events_note(sampling, &rec),
        integrity,
        faults,
    })
}

/// A measured and a simulated channel that the commands can go through together: both
/// streamed from their files, or both in memory. A streamed one beside one resampled in
/// memory (which is not what its file holds) is read into memory too; `None` when they are
/// fine as they are.
pub fn in_step(m: &Signals, s: &Signals) -> Result<Option<(Signals, Signals)>> {
    Ok(match (m.streamed, s.streamed) {
        (true, false) if s.resampled => {
            Some((load(&m.path, &m.columns.topic, Sampling::Resample)?, s.clone()))
        }
        (false, true) if m.resampled => {
            Some((m.clone(), load(&s.path, &s.columns.topic, Sampling::Resample)?))
        }
        _ => None,
    })
}

/// The columns on the uniform grid at `fs_hz`, the counter renumbered from 0.
fn resampled(cols: &Columns, fs_hz: f64) -> Columns {
    let values: Vec<&[f64]> = cols.fields.iter().map(|f| f.2.as_slice()).collect();
    let r = sampling::resample_record(&cols.device_time_s, &values, fs_hz);
    let n = r.t_s.len();
    Columns {
        topic: cols.topic.clone(),
        fields: cols
            .fields
            .iter()
            .zip(r.columns)
            .map(|((name, unit, _), v)| (name.clone(), unit.clone(), v))
            .collect(),
        device_time_s: r.t_s,
        seq: (0..n as u64).collect(),
        ..Columns::default()
    }
}

/// A channel for playback (the dashboard): [`load_playback`]'s result.
#[derive(Debug, Clone)]
pub struct Playback {
    /// The device times increasing.
    pub columns: Columns,
    /// The recording's health record, if it has one.
    pub health: Option<Health>,
    /// Set when the recording is not whole.
    pub integrity: Option<Integrity>,
    /// The rig's sensors (its rig record's), judged at the run's start (the run record's;
    /// the epoch without one); `None` without sensors.
    pub sensors: Option<crate::sensors::SensorsView>,
}

/// A channel for playback (the dashboard): its columns, the device times increasing, the
/// recording's health record if it has one, and whether the recording is whole.
pub fn load_playback(path: &Path, topic: &str) -> Result<Playback> {
    let (rec, cols) = read_channel(path, topic, "show")?;
    if cols
        .device_time_s
        .windows(2)
        .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
    {
        return Err(AnalysisError::NotIncreasing {
            path: path.to_path_buf(),
            topic: topic.to_owned(),
        });
    }
    let health = rec.metadata::<Health>()?;
    let start_ns = rec
        .metadata::<datasets::RunInfo>()?
        .map_or(0, |r| r.start_time_ns);
    let sensors = rec
        .metadata::<datasets::RigInfo>()?
        .filter(|rig| !rig.sensors.is_empty())
        .map(|rig| crate::sensors::SensorsView {
            sensors: rig.sensors,
            judged_at_ns: i64::try_from(start_ns).unwrap_or(i64::MAX),
            judged_at: "the run's start".into(),
        });
    Ok(Playback {
        columns: cols,
        health,
        integrity: Integrity::of(&rec),
        sensors,
    })
}

/// The tolerances in the file at `path` (none: no checks).
pub fn read_tolerances(path: Option<&Path>) -> Result<Tolerances> {
    let Some(p) = path else {
        return Ok(Tolerances::default());
    };
    let text = std::fs::read_to_string(p).map_err(|source| AnalysisError::Io {
        path: p.to_path_buf(),
        source,
    })?;
    Tolerances::parse(&text).map_err(|e| AnalysisError::InFile {
        path: p.to_path_buf(),
        source: Box::new(e),
    })
}

/// The tandem parameters of the parameter file at `path`, MODEL.md's where it has none (or
/// there is no file).
pub fn tandem_params(path: Option<&Path>) -> Result<replay::params::TandemParams> {
    match path {
        None => Ok(replay::params::TandemParams::default()),
        Some(p) => Ok(replay::params::ParamFile::load(p)?.tandem.unwrap_or_default()),
    }
}

/// Named columns as a table file (Parquet or CSV), written whole or not at all ([`publish`]);
/// an existing file is an error unless `overwrite`.
pub fn write_table<S: AsRef<str>>(
    columns: &[(S, Vec<f64>)],
    path: &Path,
    format: TableFormat,
    overwrite: bool,
) -> Result<()> {
    let refs: Vec<(&str, &[f64])> = columns.iter().map(|(n, v)| (n.as_ref(), v.as_slice())).collect();
    publish(path, overwrite, |tmp| {
        Ok(write_columns(&refs, tmp, format, true)?)
    })
}

/// Text as the file `path`, written whole or not at all ([`publish`]); an existing file is an
/// error unless `overwrite`.
pub fn write_text(path: &Path, text: &str, overwrite: bool) -> Result<()> {
    publish(path, overwrite, |tmp| {
        std::fs::write(tmp, text).map_err(|source| AnalysisError::Io {
            path: tmp.to_path_buf(),
            source,
        })
    })
}

/// The one way an output file is made: an existing `path` is an error unless `overwrite`
/// (checked first, before any work); `write` fills a new temporary file in the same directory,
/// which is synced and then renamed onto `path`. A failure on the way (a full disk, say)
/// removes the temporary file and leaves `path` as it was: never a truncated output. Without
/// `overwrite`, the rename refuses a file that appeared meanwhile.
pub fn publish(path: &Path, overwrite: bool, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |source| AnalysisError::Io { path: p, source }
    };
    let exists = || AnalysisError::OutputExists {
        path: path.to_path_buf(),
    };
    refuse_existing(path, overwrite)?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map_or_else(Default::default, |n| n.to_string_lossy());
    // Read-write for all less the umask, as `File::create` makes a file (not tempfile's 0600).
    let tmp = tempfile::Builder::new()
        .prefix(&format!(".{name}."))
        .suffix(".partial")
        .permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666))
        .tempfile_in(dir)
        .map_err(io(path))?;
    write(tmp.path())?;
    std::fs::File::open(tmp.path())
        .and_then(|f| f.sync_all())
        .map_err(io(tmp.path()))?;
    let done = if overwrite {
        tmp.persist(path).map(drop)
    } else {
        tmp.persist_noclobber(path).map(drop)
    };
    match done {
        Ok(()) => Ok(()),
        Err(e) if e.error.kind() == std::io::ErrorKind::AlreadyExists => Err(exists()),
        Err(e) => Err(AnalysisError::Io {
            path: path.to_path_buf(),
            source: e.error,
        }),
    }
}

/// [`AnalysisError::OutputExists`] if `path` exists (a link too) and not `overwrite`: checked
/// by [`publish`], and by a command before its work, so a long run is not wasted.
pub fn refuse_existing(path: &Path, overwrite: bool) -> Result<()> {
    if !overwrite && path.symlink_metadata().is_ok() {
        return Err(AnalysisError::OutputExists {
            path: path.to_path_buf(),
        });
    }
    Ok(())
}

/// An error if every sample of `x` (field `name`) is zero: no spectrum to estimate.
pub fn not_all_zero(x: &[f64], name: &str) -> Result<()> {
    if x.iter().all(|v| *v == 0.0) {
        return Err(AnalysisError::AllZero {
            channel: name.to_owned(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use datasets::{ChannelLayout, Field, Frame, WriterOptions};

    /// A two-field recording with the given counter values at 1 kHz.
    fn recording(path: &Path, seq: impl Iterator<Item = u64>) {
        let layout = ChannelLayout::new(
            vocab::topic::RIG_SAMPLES,
            vocab::topic::RIG_SAMPLES_SCHEMA,
            vec![
                Field::new("base_angle_rad", "rad", ""),
                Field::new("frame_angle_rad", "rad", ""),
            ],
        )
        .unwrap();
        let mut w = WriterOptions::new().create(path).unwrap();
        let ch = w.add_channel(&layout).unwrap();
        for s in seq {
            let t = s as f64 * 1e-3;
            let ns = 1_000_000_000 + s * 1_000_000;
            w.write_frame(
                ch,
                &Frame {
                    seq: s,
                    device_time_s: t,
                    log_time_ns: ns,
                    publish_time_ns: ns,
                    values: &[t, 2.0 * t],
                },
            )
            .unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn a_gap_is_an_error_or_resampled_on_request() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("gap.mcap");
        recording(&path, (0..100).chain(110..200));
        let e = load(&path, vocab::topic::RIG_SAMPLES, Sampling::Strict).unwrap_err();
        assert!(e.is_non_uniform());
        let line = datasets::error_line(&e);
        assert!(
            line.starts_with(&format!(
                "{}: /rig/samples: sampling is not uniform: 1 gap(s)",
                path.display()
            )),
            "{line}"
        );
        assert!(!line.contains("--"), "no flag in a library message: {line}");
        let s = load(&path, vocab::topic::RIG_SAMPLES, Sampling::Resample).unwrap();
        assert!(
            s.note
                .ends_with("RESAMPLED onto a uniform grid (linear interpolation), not gated"),
            "{}",
            s.note
        );
        // 0 .. 0.199 s at the counter's 1 kHz: 200 samples, renumbered, the ramps kept.
        assert_eq!(s.columns.len(), 200);
        assert_eq!(s.columns.seq, (0..200).collect::<Vec<u64>>());
        let x = s.field("base_angle_rad").unwrap();
        let y = s.field("frame_angle_rad").unwrap();
        for i in 0..200 {
            assert!((x[i] - s.columns.device_time_s[i]).abs() < 1e-9);
            assert!((y[i] - 2.0 * x[i]).abs() < 1e-9);
        }
        assert_eq!(s.unit("frame_angle_rad"), "rad");
        let e = s.field("nope").unwrap_err().to_string();
        assert!(
            e.ends_with("has no field \"nope\" (fields: base_angle_rad, frame_angle_rad)"),
            "{e}"
        );
    }

    #[test]
    fn uniform_channels_load_as_they_are_and_pair_by_counter() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
        recording(&a, 0..300);
        recording(&b, 1..301);
        let m = load(&a, vocab::topic::RIG_SAMPLES, Sampling::Strict).unwrap();
        assert!((m.fs_hz - 1000.0).abs() < 1e-6, "{}", m.fs_hz);
        assert!(
            m.note.starts_with("sampling: 300 frames at 1000.0000 Hz"),
            "{}",
            m.note
        );
        assert!(m.same_frames(&m.clone()).is_ok());
        let s = load(&b, vocab::topic::RIG_SAMPLES, Sampling::Strict).unwrap();
        assert!(matches!(
            m.same_frames(&s),
            Err(AnalysisError::FramesDiffer { .. })
        ));
        let pb = load_playback(&a, vocab::topic::RIG_SAMPLES).unwrap();
        assert_eq!((pb.columns.len(), pb.health, pb.integrity), (300, None, None));
        assert_eq!(m.integrity, None);
        let short = dir.path().join("short.mcap");
        recording(&short, 0..1);
        let e = load_playback(&short, vocab::topic::RIG_SAMPLES).unwrap_err();
        assert!(
            e.to_string()
                .ends_with("/rig/samples has 1 frames, too few to show"),
            "{e}"
        );
    }

    #[test]
    fn an_output_is_written_whole_or_not_at_all() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.csv");
        let names = || {
            let mut n: Vec<String> = std::fs::read_dir(dir.path())
                .unwrap()
                .map(|e| e.unwrap().file_name().into_string().unwrap())
                .collect();
            n.sort();
            n
        };
        write_text(&path, "first", false).unwrap();
        // A write that fails halfway (a full disk, say) leaves the file as it was, and no
        // temporary file.
        let e = publish(&path, true, |tmp| {
            std::fs::write(tmp, "half of the sec").unwrap();
            Err(AnalysisError::Io {
                path: tmp.to_path_buf(),
                source: std::io::Error::from_raw_os_error(28),
            })
        })
        .unwrap_err();
        assert!(datasets::error_line(&e).ends_with("No space left on device (os error 28)"));
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "first");
        assert_eq!(names(), ["out.csv"]);
        // Without overwrite: refused before any work, and at the rename for a file that
        // appeared meanwhile.
        let e = write_text(&path, "second", false).unwrap_err();
        assert!(matches!(e, AnalysisError::OutputExists { .. }), "{e}");
        let late = dir.path().join("late.csv");
        let e = publish(&late, false, |tmp| {
            std::fs::write(&late, "someone else's").unwrap();
            std::fs::write(tmp, "ours").map_err(|source| AnalysisError::Io {
                path: tmp.to_path_buf(),
                source,
            })
        })
        .unwrap_err();
        assert!(matches!(e, AnalysisError::OutputExists { .. }), "{e}");
        assert_eq!(std::fs::read_to_string(&late).unwrap(), "someone else's");
        write_text(&path, "second", true).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "second");
        write_table(&[("x", vec![1.0, 2.0])], &path, TableFormat::Csv, true).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "x\n1.0\n2.0\n");
        assert_eq!(names(), ["late.csv", "out.csv"]);
    }

    #[test]
    fn file_errors_name_the_file_once() {
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("tol.toml");
        std::fs::write(&bad, "[tolerances]\nband_hz = \"9-5\"\n").unwrap();
        let line = datasets::error_line(&read_tolerances(Some(&bad)).unwrap_err());
        assert_eq!(
            line,
            format!(
                "{}: invalid setting band: \"9-5\" is not LO-HI in Hz",
                bad.display()
            )
        );
        let missing = dir.path().join("none.toml");
        let line = datasets::error_line(&read_tolerances(Some(&missing)).unwrap_err());
        assert_eq!(line.matches(&missing.display().to_string()).count(), 1, "{line}");
        assert_eq!(read_tolerances(None).unwrap(), Tolerances::default());
    }
}
