//! gyrorig's recording format: one MCAP file per run, and everything that reads or writes one.
//!
//! A recording holds channels (`/rig/...` measured, `/sim/...` simulated, `/excitation/...`
//! known input), each described by a [`ChannelLayout`]: one CDR message per sample frame with the
//! device counter `seq`, the device time and one `float64` per field in SI units, under a
//! `ros2msg` schema that Foxglove, PlotJuggler and the python `mcap` reader decode as they are.
//! Typed metadata records ([`RunInfo`], [`RigInfo`], [`Health`], [`Provenance`]) and attachments
//! travel with the frames. [`RecordingWriter`] writes (chunked, zstd, flushed on a timer so a
//! crash loses at most the last interval); [`Recording`] reads (streaming frames of a channel
//! over a time range, or columns); [`recover()`] rescues a cut-off file; [`catalog`] lists a
//! folder; [`synth`] writes reference data with a known answer. With the `polars` feature,
//! frames and the catalog become DataFrames and Parquet/CSV files.
//!
//! This is the only crate that knows MCAP or polars. It never depends on another gyrorig crate.
//!
//! ```no_run
//! use datasets::{ChannelLayout, Field, Frame, Recording, RecordingWriter, TimeRange};
//! # fn main() -> Result<(), datasets::DatasetError> {
//! let layout = ChannelLayout::new(
//!     "/rig/samples",
//!     "gyrorig/msg/RigSamples",
//!     vec![Field::new("base_angle_rad", "rad", "base angle")],
//! )?;
//! let mut w = RecordingWriter::options().create("run.mcap")?;
//! let ch = w.add_channel(&layout)?;
//! w.write_frame(ch, &Frame { seq: 0, device_time_s: 0.0, log_time_ns: 1, publish_time_ns: 1, values: &[0.1] })?;
//! w.finish()?;
//! let rec = Recording::open("run.mcap")?;
//! let cols = rec.read_columns("/rig/samples", TimeRange::ALL)?;
//! assert_eq!(cols.field("base_angle_rad"), Some(&[0.1][..]));
//! # Ok(()) }
//! ```

pub mod catalog;
mod chunk;
mod error;
pub mod events;
pub mod faults;
mod health;
pub mod import;
mod layout;
mod mcap_write;
mod meta;
pub mod overload;
mod reader;
mod recover;
pub mod sensors;
mod summary;
pub mod synth;
#[cfg(feature = "polars")]
pub mod table;
mod writer;

pub use catalog::{CatalogEntry, RecordingInfo};
pub use error::{
    DatasetError, Result, check_output, create_output, error_line, exit_on_error, exit_on_error_with,
    find_cause, open_input, write_stdout,
};
pub use events::{EVENTS_TOPIC, Event, EventKind, LIMITS_ATTACHMENT, Level};
pub use faults::{Break, BreakKind, FaultMap, FaultScanner, OverloadRun};
pub use health::HealthTracker;
pub use layout::{ChannelLayout, Field, FrameView, MESSAGE_ENCODING, SCHEMA_ENCODING};
pub use meta::{
    Calibration, EmulatorRecord, Health, Injected, MetadataRecord, Provenance, RigInfo, RunInfo, Sensor,
    SynthInfo, TriggerRecord, civil_day, from_map, to_map, utc_rfc3339,
};
pub use reader::{
    AttachmentData, ChannelInfo, ColumnBatches, Columns, Completeness, FrameIter, RecordedFrame, Recording,
    TimeRange,
};
pub use recover::{RecoveryReport, recover};
pub use sensors::{SENSORS_ATTACHMENT, SensorFile};
pub use writer::{ChannelId, Compression, Frame, RecordingWriter, WriteSummary, WriterOptions};

/// SHA-256 of a file, as lower-case hex (for provenance records).
pub fn file_sha256(path: &std::path::Path) -> Result<String> {
    use sha2::Digest;
    use std::io::Read;
    let mut file = open_input(path)?;
    let mut hasher = sha2::Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buf).map_err(|source| DatasetError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(hex(&hasher.finalize()))
}

/// Lower-case hex of bytes.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
