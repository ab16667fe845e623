//! The I/O shell around the numeric core (feature `cli`): a channel of a recording read and
//! checked before any FFT (its sampling uniform, or resampled on request), the tolerance and
//! parameter files, and tables written out. Every error names the file (and channel) it is about.

use std::path::{Path, PathBuf};

use datasets::table::{TableFormat, write_columns};
use datasets::{Columns, Health, Recording, TimeRange};

use crate::error::{AnalysisError, Result};
use crate::metrics::Tolerances;
use crate::sampling;

/// Tolerated deviation of the device time stamps from the counter's grid, as a fraction of the
/// sampling interval.
pub const SAMPLING_TOLERANCE: f64 = 0.05;

/// A channel's columns with the sampling checked (or resampled), its rate and what the check
/// found.
#[derive(Debug, Clone)]
pub struct Signals {
    /// The recording it came from.
    pub path: PathBuf,
    pub columns: Columns,
    /// Rate from the device counter over the device time span [Hz].
    pub fs_hz: f64,
    /// One line on the sampling (and the resampling, when done).
    pub note: String,
}

impl Signals {
    /// The values of field `name`; the error lists the fields there are.
    pub fn field(&self, name: &str) -> Result<&[f64]> {
        self.columns.field(name).ok_or_else(|| AnalysisError::NoField {
            path: self.path.clone(),
            topic: self.columns.topic.clone(),
            field: name.to_owned(),
            fields: self.field_names(),
        })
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

    /// An error unless `simulated` holds the same frames (device counters) as these.
    pub fn same_frames(&self, simulated: &Signals) -> Result<()> {
        if self.columns.seq == simulated.columns.seq {
            Ok(())
        } else {
            Err(AnalysisError::FramesDiffer {
                measured: self.path.clone(),
                simulated: simulated.path.clone(),
            })
        }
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
/// the device counter, and, when it is not uniform, an error ([`AnalysisError::is_non_uniform`])
/// or, with `resample`, the whole record linearly interpolated onto a uniform grid.
pub fn load(path: &Path, topic: &str, resample: bool) -> Result<Signals> {
    let (_, cols) = read_channel(path, topic, "analyze")?;
    let report = sampling::check(&cols.seq, &cols.device_time_s, SAMPLING_TOLERANCE)?;
    let mut note = format!(
        "sampling: {} frames at {:.4} Hz (device counter), max deviation {:.2e} s, {} gaps",
        report.samples,
        report.fs_hz,
        report.max_deviation_s,
        report.gaps.len()
    );
    let fs_hz = report.fs_hz;
    let columns = match report.require_uniform() {
        Ok(()) => cols,
        Err(e) if !resample => {
            return Err(AnalysisError::InChannel {
                path: path.to_path_buf(),
                topic: topic.to_owned(),
                source: Box::new(e),
            });
        }
        Err(_) => {
            note += "; RESAMPLED onto a uniform grid (linear interpolation)";
            resampled(&cols, fs_hz)
        }
    };
    Ok(Signals {
        path: path.to_path_buf(),
        columns,
        fs_hz,
        note,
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

/// A channel for playback (the dashboard): its columns, the device times increasing, and the
/// recording's health record if it has one.
pub fn load_playback(path: &Path, topic: &str) -> Result<(Columns, Option<Health>)> {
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
    Ok((cols, health))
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

/// Named columns as a table file (Parquet or CSV); an existing file is an error unless
/// `overwrite`.
pub fn write_table<S: AsRef<str>>(
    columns: &[(S, Vec<f64>)],
    path: &Path,
    format: TableFormat,
    overwrite: bool,
) -> Result<()> {
    let refs: Vec<(&str, &[f64])> = columns.iter().map(|(n, v)| (n.as_ref(), v.as_slice())).collect();
    Ok(write_columns(&refs, path, format, overwrite)?)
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
        let e = load(&path, vocab::topic::RIG_SAMPLES, false).unwrap_err();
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
        let s = load(&path, vocab::topic::RIG_SAMPLES, true).unwrap();
        assert!(
            s.note
                .ends_with("RESAMPLED onto a uniform grid (linear interpolation)"),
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
        let m = load(&a, vocab::topic::RIG_SAMPLES, false).unwrap();
        assert!((m.fs_hz - 1000.0).abs() < 1e-6, "{}", m.fs_hz);
        assert!(
            m.note.starts_with("sampling: 300 frames at 1000.0000 Hz"),
            "{}",
            m.note
        );
        assert!(m.same_frames(&m.clone()).is_ok());
        let s = load(&b, vocab::topic::RIG_SAMPLES, false).unwrap();
        assert!(matches!(
            m.same_frames(&s),
            Err(AnalysisError::FramesDiffer { .. })
        ));
        let (cols, health) = load_playback(&a, vocab::topic::RIG_SAMPLES).unwrap();
        assert_eq!((cols.len(), health), (300, None));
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
