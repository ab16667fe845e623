use std::path::PathBuf;

/// Everything that can go wrong with a recording. Each variant names the file (where there is
/// one) and the problem. A variant that wraps a cause says only its own part: the cause is its
/// `source()`, and [`error_line`] prints the chain. Messages name no command-line flag: the
/// binaries add their hints.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{path}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: is a {kind}, not a recording file")]
    NotAFile { path: PathBuf, kind: &'static str },
    #[error("{path}: not an MCAP file (no MCAP magic at the start)")]
    NotMcap { path: PathBuf },
    #[error("{path}: MCAP error")]
    Mcap {
        path: PathBuf,
        #[source]
        source: mcap::McapError,
    },
    #[error("{path}: no channel {topic:?} (channels: {available})")]
    MissingChannel {
        path: PathBuf,
        topic: String,
        available: String,
    },
    #[error("channel {topic:?}: unknown schema {schema_name:?} ({encoding}): {reason}")]
    UnknownSchema {
        topic: String,
        schema_name: String,
        encoding: String,
        reason: String,
    },
    #[error(
        "field name {name:?} is not valid (lower-case letter first, then [a-z0-9_], no '__', no trailing '_')"
    )]
    BadFieldName { name: String },
    #[error("topic {topic:?} is not valid: {reason}")]
    BadTopic { topic: String, reason: String },
    #[error("channel {topic:?}: frame has {got} values, the channel has {expected} fields")]
    FieldCount {
        topic: String,
        expected: usize,
        got: usize,
    },
    #[error("channel {topic:?}: message of {got} bytes, the schema needs {expected}")]
    MessageSize {
        topic: String,
        expected: usize,
        got: usize,
    },
    #[error("channel {topic:?}: CDR header {got}, not the little-endian encapsulation 00 01 00 00")]
    MessageHeader { topic: String, got: String },
    #[error("{path}: chunk at byte {offset}")]
    InChunk {
        path: PathBuf,
        offset: u64,
        #[source]
        source: Box<DatasetError>,
    },
    #[error("{path}: already exists")]
    OutputExists { path: PathBuf },
    #[error("{what}: not a gyrorig event: {reason}")]
    BadEvent { what: String, reason: String },
    #[error("the recording writer is finished; no more writes")]
    WriterFinished,
    #[error("the recording writer failed earlier ({first_error}); no more writes")]
    WriterFailed { first_error: String },
    #[error("channel id {id} was not added to this writer")]
    UnknownChannelId { id: u16 },
    #[error("metadata record {record:?}: key {key:?}: {reason}")]
    Metadata {
        record: String,
        key: String,
        reason: String,
    },
    #[error("{path}: metadata record {record:?} is missing")]
    MissingMetadata { path: PathBuf, record: String },
    #[error("{path}: file is cut off after {valid_bytes} bytes")]
    Truncated { path: PathBuf, valid_bytes: u64 },
    #[error("{path}: the summary counts {summary} frames on {topic}, its chunks hold {found}")]
    CountMismatch {
        path: PathBuf,
        topic: String,
        summary: u64,
        found: u64,
    },
    #[error("{path}: unreadable after byte {offset}: {reason}")]
    Damaged {
        path: PathBuf,
        offset: u64,
        reason: String,
    },
    #[error("{path}: not a TDMS file (no TDSm tag at the start)")]
    NotTdms { path: PathBuf },
    /// A TDMS file whose structure cannot be read: a bad tag, a length that does not fit.
    #[error("{path}: TDMS structure unreadable at byte {offset}: {reason}")]
    TdmsFormat {
        path: PathBuf,
        offset: u64,
        reason: String,
    },
    /// A TDMS feature this reader does not read (DAQmx raw data, a scale type, ...).
    #[error("{path}: channel {channel:?}: {what} is not supported")]
    TdmsUnsupported {
        path: PathBuf,
        channel: String,
        what: String,
    },
    #[error("{path}: channel {channel:?} holds {kind} values, not numbers")]
    NotNumeric {
        path: PathBuf,
        channel: String,
        kind: &'static str,
    },
    #[error("{path}: the selected channels differ in length ({lengths})")]
    UnequalLengths { path: PathBuf, lengths: String },
    #[error("{path}: no channel number {index} (the source has {count})")]
    NoSourceChannel {
        path: PathBuf,
        index: usize,
        count: usize,
    },
    #[error("{path}: rows were read for other channels before; a source reads one selection")]
    SelectionChanged { path: PathBuf },
    #[error("{path}: cannot import a {ext:?} file (known: .tdms, .csv, .tsv, .txt)")]
    UnknownImportFormat { path: PathBuf, ext: String },
    #[error("{path}: {reason}")]
    SourceHeader { path: PathBuf, reason: String },
    #[error("{path}: line {line}, column {column} ({name}): {text:?} is not a number")]
    SourceCell {
        path: PathBuf,
        line: u64,
        column: usize,
        name: String,
        text: String,
    },
    #[error("{path}: line {line}: {got} cells, the header has {expected}")]
    SourceRow {
        path: PathBuf,
        line: u64,
        expected: usize,
        got: usize,
    },
    #[error("{path}: line {line} is longer than {max_bytes} bytes (is this a text file?)")]
    SourceLineTooLong {
        path: PathBuf,
        line: u64,
        max_bytes: usize,
    },
    #[error("{path}: line {line}: the time {reason}")]
    SourceTime {
        path: PathBuf,
        line: u64,
        reason: String,
    },
    #[error("{path}: the source gives no time base (no time column, no sample interval)")]
    NoTimeBase { path: PathBuf },
    #[error("{path}: the channels to import have different sample intervals ({intervals})")]
    MixedTimeBase { path: PathBuf, intervals: String },
    #[error("{path}: the source gives its own time base; a sample rate is for sources without one")]
    TimeBaseGiven { path: PathBuf },
    #[error(
        "{path}: the profile {profile} needs the field {field:?}, and no source channel maps to it (source channels: {channels})"
    )]
    MissingField {
        path: PathBuf,
        profile: String,
        field: String,
        channels: String,
    },
    #[error("{path}: no source channel {channel:?} (source channels: {channels})")]
    UnknownSourceChannel {
        path: PathBuf,
        channel: String,
        channels: String,
    },
    #[error("{path}: the source has no value channels")]
    NoSourceChannels { path: PathBuf },
    #[error("{path}: no channel to import (left out: {skipped})")]
    NothingToImport { path: PathBuf, skipped: String },
    #[error("{path}: line {line}: {reason}")]
    SensorsFile {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("{path}: sensor {field:?}: {reason}")]
    BadSensor {
        path: PathBuf,
        field: String,
        reason: String,
    },
    #[error("{path}: sensor {field:?} is for a field that is not recorded (fields: {fields})")]
    SensorNotImported {
        path: PathBuf,
        field: String,
        fields: String,
    },
    #[error("{path}: sensor {field:?} takes {sensor_unit:?}, the source states {source_unit:?}")]
    UnitMismatch {
        path: PathBuf,
        field: String,
        sensor_unit: String,
        source_unit: String,
    },
    #[error("{out}: import failed, nothing was written")]
    ImportFailed {
        out: PathBuf,
        #[source]
        source: Box<DatasetError>,
    },
    #[error("invalid setting {name}: {reason}")]
    BadSetting { name: &'static str, reason: String },
    #[cfg(feature = "polars")]
    #[error("{path}: table error")]
    Table {
        path: PathBuf,
        #[source]
        source: polars::error::PolarsError,
    },
    /// A catalog query that polars could not parse or run (its message, on one line).
    #[cfg(feature = "polars")]
    #[error("SQL query: {reason}")]
    Query { reason: String },
}

pub type Result<T, E = DatasetError> = std::result::Result<T, E>;

pub(crate) trait IoContext<T> {
    fn at(self, path: &std::path::Path) -> Result<T>;
}

impl<T> IoContext<T> for std::result::Result<T, std::io::Error> {
    fn at(self, path: &std::path::Path) -> Result<T> {
        self.map_err(|source| DatasetError::Io {
            path: path.to_path_buf(),
            source,
        })
    }
}

impl<T> IoContext<T> for std::result::Result<T, mcap::McapError> {
    fn at(self, path: &std::path::Path) -> Result<T> {
        self.map_err(|source| match source {
            mcap::McapError::Io(source) => DatasetError::Io {
                path: path.to_path_buf(),
                source,
            },
            source => DatasetError::Mcap {
                path: path.to_path_buf(),
                source,
            },
        })
    }
}

/// Opens an input file for reading, after making sure it is a regular file: opening a FIFO
/// would block until a writer comes (forever, for a stray FIFO), and a directory or device is
/// no recording. The one place inputs are opened.
pub fn open_input(path: &std::path::Path) -> Result<std::fs::File> {
    use std::os::unix::fs::FileTypeExt;
    let meta = std::fs::metadata(path).at(path)?;
    let t = meta.file_type();
    let kind = if t.is_file() {
        return std::fs::File::open(path).at(path);
    } else if t.is_dir() {
        "directory"
    } else if t.is_fifo() {
        "FIFO"
    } else if t.is_socket() {
        "socket"
    } else if t.is_block_device() || t.is_char_device() {
        "device"
    } else {
        "special file"
    };
    Err(DatasetError::NotAFile {
        path: path.to_path_buf(),
        kind,
    })
}

/// Refuses (unless `overwrite`) an output path that exists, even as a dangling link: the check
/// a command makes for every output before its work starts, so that a long run never ends in
/// "already exists". [`create_output`] makes the same refusal when it creates the file.
pub fn check_output(path: &std::path::Path, overwrite: bool) -> Result<()> {
    if !overwrite && path.symlink_metadata().is_ok() {
        return Err(DatasetError::OutputExists {
            path: path.to_path_buf(),
        });
    }
    Ok(())
}

/// Opens `path` for writing: a new file, or (with `overwrite`) a truncated one. An existing file
/// without `overwrite` is [`DatasetError::OutputExists`] and stays untouched. Every output file
/// of the workspace is created through here.
pub fn create_output(path: &std::path::Path, overwrite: bool) -> Result<std::fs::File> {
    let file = if overwrite {
        std::fs::File::create(path)
    } else {
        std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
    };
    match file {
        Ok(f) => Ok(f),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Err(DatasetError::OutputExists {
            path: path.to_path_buf(),
        }),
        Err(e) => Err(e).at(path),
    }
}

/// An error and its causes on one line, joined by ": ". Each error of this workspace says its
/// own part only and leaves its cause to `source()`, so every cause is said once by
/// construction. For the binaries' one-line error reports.
pub fn error_line(e: &(dyn std::error::Error + 'static)) -> String {
    let mut line = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        line.push_str(": ");
        line.push_str(&c.to_string());
        cause = c.source();
    }
    line
}

/// The first error of type `T` in `e`'s chain (`e` itself included), for a binary that adds a
/// hint about its own flags to a typed error.
pub fn find_cause<'a, T: std::error::Error + 'static>(
    e: &'a (dyn std::error::Error + 'static),
) -> Option<&'a T> {
    if let Some(t) = e.downcast_ref::<T>() {
        return Some(t);
    }
    // An `io::Error` that wraps another: its `source()` skips the wrapped error itself.
    if let Some(inner) = e.downcast_ref::<std::io::Error>().and_then(|io| io.get_ref()) {
        return find_cause(inner);
    }
    e.source().and_then(find_cause)
}

/// How a binary's `main` ends on an error: `program: <the error's line>` on stderr and exit
/// code 1, except that a closed stdout (the reader of a pipe went away, as `| head` does) ends
/// quietly with success, as the coreutils do. For the binaries that print results to stdout
/// (`datasets`, `replay`, `analyze`); `acquire` reports every error, since a link that breaks
/// mid-recording must not end as a success.
pub fn exit_on_error(program: &str, e: &(dyn std::error::Error + 'static)) -> std::process::ExitCode {
    exit_on_error_with(program, e, |_| None)
}

/// [`exit_on_error`] with a hint that the binary appends to the line in brackets: the binary
/// knows its flags (`(use --force to overwrite)`), the library that failed does not.
pub fn exit_on_error_with(
    program: &str,
    e: &(dyn std::error::Error + 'static),
    hint: impl Fn(&(dyn std::error::Error + 'static)) -> Option<String>,
) -> std::process::ExitCode {
    if is_broken_pipe(e) {
        return std::process::ExitCode::SUCCESS;
    }
    match hint(e) {
        Some(h) => eprintln!("{program}: {} ({h})", error_line(e)),
        None => eprintln!("{program}: {}", error_line(e)),
    }
    std::process::ExitCode::FAILURE
}

/// A BrokenPipe anywhere in the chain, also inside an `io::Error` that wraps another (whose
/// `source()` skips the wrapped error itself).
fn is_broken_pipe(e: &(dyn std::error::Error + 'static)) -> bool {
    if let Some(io) = e.downcast_ref::<std::io::Error>() {
        if io.kind() == std::io::ErrorKind::BrokenPipe {
            return true;
        }
        if io.get_ref().is_some_and(|inner| is_broken_pipe(inner)) {
            return true;
        }
    }
    e.source().is_some_and(is_broken_pipe)
}

/// Writes `text` to stdout and flushes it, as an error (not a panic, as `print!` would) when
/// stdout is closed.
pub fn write_stdout(text: &str) -> std::io::Result<()> {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    stdout.write_all(text.as_bytes())?;
    stdout.flush()
}

#[cfg(test)]
mod line_tests {
    use super::*;

    #[test]
    fn each_cause_is_said_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory");
        let e = DatasetError::Io {
            path: "/x.mcap".into(),
            source: io,
        };
        assert_eq!(error_line(&e), "/x.mcap: No such file or directory");
        let outer = std::io::Error::other(e);
        assert_eq!(error_line(&outer), "/x.mcap: No such file or directory");
        let exists = DatasetError::OutputExists {
            path: "/y.mcap".into(),
        };
        let wrapped = std::io::Error::other(exists);
        assert!(matches!(
            find_cause::<DatasetError>(&wrapped),
            Some(DatasetError::OutputExists { .. })
        ));
        assert!(find_cause::<std::fmt::Error>(&wrapped).is_none());
    }

    #[test]
    fn a_closed_pipe_anywhere_in_the_chain_is_success() {
        let pipe = std::io::Error::new(std::io::ErrorKind::BrokenPipe, "Broken pipe");
        let wrapped = std::io::Error::other(pipe);
        assert_eq!(exit_on_error("t", &wrapped), std::process::ExitCode::SUCCESS);
        let other = std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        assert_eq!(exit_on_error("t", &other), std::process::ExitCode::FAILURE);
    }
}
