//! What can go wrong in acquisition. Wire faults ([`Fault`]) are counted and the stream goes
//! on; [`AcquireError`] ends a run (or keeps it from starting) with a one-line message.

/// Why a segment of bytes was no frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FramingReason {
    /// The COBS code bytes do not add up.
    Cobs,
    /// Shorter than a type byte and a CRC.
    TooShort,
    /// Longer than any frame may be.
    Oversize,
    /// A text line that is no sample (a non-number, a wrong field count).
    BadLine,
}

impl FramingReason {
    pub fn name(self) -> &'static str {
        match self {
            FramingReason::Cobs => "cobs",
            FramingReason::TooShort => "too_short",
            FramingReason::Oversize => "oversize",
            FramingReason::BadLine => "bad_line",
        }
    }
}

/// A fault on the wire; each is counted once in the decoder's counters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Fault {
    #[error("CRC mismatch: frame says {expected:#010x}, bytes give {got:#010x}")]
    Crc { expected: u32, got: u32 },
    #[error("{len} bytes that are no frame ({})", reason.name())]
    Framing { reason: FramingReason, len: usize },
    #[error("sample frame of {got} bytes, the descriptor says {expected}")]
    Length { expected: usize, got: usize },
    #[error("device counter jumps from {from} to {to}")]
    Gap { from: u64, to: u64 },
    #[error("device counter goes back from {from} to {to}")]
    SeqReversal { from: u64, to: u64 },
    #[error("bad descriptor: {reason}")]
    Descriptor { reason: String },
    #[error("sample dropped: no descriptor yet and the backlog is full")]
    NoDescriptor,
}

/// Errors of the protocol's encoder side.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtocolError {
    #[error("descriptor: {reason}")]
    Descriptor { reason: String },
    #[error("sample has {got} values, the descriptor names {expected} channels")]
    ValueCount { expected: usize, got: usize },
}

/// What ends an acquisition run or keeps it from starting. Each variant says its own part;
/// a cause is its `source()` (`datasets::error_line` prints the chain). No message names a
/// command-line flag: the binary adds its hints.
#[derive(Debug, thiserror::Error)]
pub enum AcquireError {
    #[error("port {port}: not found (is the rig plugged in? `acquire ports` lists ports)")]
    PortMissing { port: String },
    #[error("port {port}: busy (another program has it open)")]
    PortBusy { port: String },
    #[error("port {port}")]
    Port {
        port: String,
        #[source]
        source: serialport::Error,
    },
    #[error(
        "no descriptor from the rig on {port} within {waited_s:.1} s ({bytes} bytes, {framing} framing errors, {crc} CRC failures)"
    )]
    NoDescriptor {
        port: String,
        waited_s: f64,
        bytes: u64,
        framing: u64,
        crc: u64,
    },
    #[error("no data from the rig on {port} within {waited_s:.1} s")]
    Silent { port: String, waited_s: f64 },
    /// A file of the run (the recording, the wire dump, a report) could not be written or
    /// exists; the dataset error names the file.
    #[error(transparent)]
    Recording(#[from] datasets::DatasetError),
    #[error("emulator: {reason}")]
    Emulator { reason: String },
    /// The emulator's truth parameters make a linearized model with a pole at or right of the
    /// imaginary axis (`replay::linear::stability_margin`): the emulated rig would diverge.
    #[error(
        "the linearized {profile} model of the truth parameters is unstable (largest pole real part {max_re_per_s:+.4} 1/s)"
    )]
    UnstableTruth {
        profile: vocab::Profile,
        max_re_per_s: f64,
    },
    /// The emulated rig's model left its physical bounds mid-run.
    #[error("emulator: the model diverged at sample {sample} ({channel} = {value:e})")]
    Diverged {
        sample: u64,
        channel: String,
        value: f64,
    },
    /// The emulated rig's model steps slower than real time.
    #[error("emulator: the model falls behind real time ({behind_s:.1} s behind at sample {sample})")]
    BehindRealTime { sample: u64, behind_s: f64 },
    #[error("pseudo-terminal: {what}")]
    Pty {
        what: &'static str,
        #[source]
        source: Option<serialport::Error>,
    },
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
    #[error("model")]
    Model(#[from] replay::ReplayError),
    /// A `limits.toml` that is no TOML of the format (an unknown key, a wrong type).
    #[error("{}: line {line}: {reason}", path.display())]
    LimitsFile {
        path: std::path::PathBuf,
        line: usize,
        reason: String,
    },
    /// A channel's levels that cannot be checked (none, unordered, a bad hysteresis).
    #[error("{}: [limit.{channel}]: {reason}", path.display())]
    BadLimit {
        path: std::path::PathBuf,
        channel: String,
        reason: String,
    },
    /// A limit on a channel the rig does not have.
    #[error("{}: [limit.{channel}]: the rig has no such channel (it has {channels})", path.display())]
    LimitChannel {
        path: std::path::PathBuf,
        channel: String,
        channels: String,
    },
    /// A setting out of range: `name` is the setting's field (`fs_hz`, `band_hz`, ...).
    #[error("invalid setting {name}: {reason}")]
    Setting { name: &'static str, reason: String },
    #[error("{what}")]
    Io {
        what: String,
        #[source]
        source: std::io::Error,
    },
}

pub type Result<T, E = AcquireError> = std::result::Result<T, E>;
