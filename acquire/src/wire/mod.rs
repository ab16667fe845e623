//! The wire: what every decoder shares, at the root of this module, and the wire forms as
//! leaves on top of it. The root holds the events a decoder yields, the counters it keeps, the
//! sequence tracking, the decoder trait and the wire-neutral channel [`Descriptor`]; it uses no
//! leaf. The leaves use the root and never each other, except [`detect`], which picks one:
//!
//! - [`binary`]: COBS-delimited, CRC-checked frames with i16/i32/f32 values and a scale and
//!   offset per channel (docs/PROTOCOL.md), and the [`binary::Encoder`] a device (or the
//!   emulator) uses;
//! - [`text`]: one sample a line, CSV or `name:value` pairs;
//! - [`detect`]: format auto-detection, and [`decoder`] for a [`Format`].
//!
//! [`decoder`] and [`AUTO_DETECT_BYTES`] are re-exported from [`detect`] for callers (the fuzz
//! target among them); nothing in the root uses them.

pub mod binary;
pub mod detect;
pub mod text;

pub use detect::{AUTO_DETECT_BYTES, decoder};

use crate::error::Fault;

/// One channel as a rig announces it, whatever the wire form: SI value = offset + scale * raw.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    pub name: String,
    pub unit: String,
    /// How the values came over the wire, as the `rig` record names it: `i16`, `i32` or `f32`
    /// (binary), `text` (decimal numbers on a line).
    pub encoding: &'static str,
    pub scale: f64,
    pub offset: f64,
}

/// What a rig announces about itself, whatever the wire form: a binary rig's descriptor frame,
/// a text rig's header line.
#[derive(Debug, Clone, PartialEq)]
pub struct Descriptor {
    /// Rig profile (`tandem`, `force`, or the firmware's own name; empty when not announced).
    pub profile: String,
    /// Ticks per second of the device clock that stamps the samples (0: not announced).
    pub tick_hz: u32,
    /// The nominal sample rate (0: not announced).
    pub sample_rate_hz: f64,
    pub channels: Vec<Channel>,
}

/// One sample as decoded: values in SI units, in descriptor order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample<'a> {
    /// The device's sample counter, unwrapped to 64 bits.
    pub seq: u64,
    /// The device's time stamp, where the protocol carries one.
    pub device_time_s: Option<f64>,
    pub values: &'a [f64],
}

/// What a decoder yields.
#[derive(Debug, Clone, PartialEq)]
pub enum Event<'a> {
    /// A descriptor arrived (also when it repeats one already in force).
    Descriptor(&'a Descriptor),
    Sample(Sample<'a>),
    /// Something was lost or rejected; already counted in [`WireCounters`].
    Fault(Fault),
}

/// Exact counts of what a decoder saw; docs/PROTOCOL.md defines each one.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WireCounters {
    /// Bytes pushed in.
    pub bytes: u64,
    /// Sample frames decoded and yielded.
    pub frames: u64,
    /// Descriptor frames accepted (repeats included).
    pub descriptors: u64,
    /// Well-framed frames whose CRC did not match.
    pub crc_failures: u64,
    /// Segments that were no frame: bad COBS, too short, too long, or a bad text line.
    pub framing_errors: u64,
    /// Runs of consecutive framing errors: each is one loss and regain of synchronization.
    pub resyncs: u64,
    /// Bytes of the framing errors.
    pub discarded_bytes: u64,
    /// Bytes before the first delimiter of a link (the decoder joined mid-frame).
    pub startup_discarded_bytes: u64,
    /// Jumps of the device counter by more than one.
    pub gaps: u64,
    /// Samples those jumps skipped.
    pub frames_missing: u64,
    /// Frames whose counter did not advance (device restart, stale frame).
    pub seq_reversals: u64,
    /// CRC-valid descriptor frames that made no sense.
    pub bad_descriptors: u64,
    /// CRC-valid sample frames whose length did not match the descriptor.
    pub length_mismatches: u64,
    /// CRC-valid frames of a type this host does not know (skipped, for newer firmware).
    pub ignored_frames: u64,
    /// Samples dropped because no descriptor came before the backlog filled.
    pub dropped_no_descriptor: u64,
}

/// Unwraps a device counter of `bits` bits and counts gaps and reversals.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct SeqTracker {
    last: Option<(u64, u64)>,
}

impl SeqTracker {
    pub(crate) fn track(
        &mut self,
        seq: u64,
        bits: u32,
        counters: &mut WireCounters,
        sink: &mut dyn FnMut(Event<'_>),
    ) -> u64 {
        let unwrapped = match self.last {
            None => seq,
            Some((prev_raw, prev)) => {
                let diff = seq.wrapping_sub(prev_raw);
                let step = if bits >= 64 {
                    diff as i64
                } else {
                    // Sign-extend the `bits`-bit difference.
                    let shift = 64 - bits;
                    ((diff << shift) as i64) >> shift
                };
                if step > 0 {
                    if step > 1 {
                        counters.gaps += 1;
                        counters.frames_missing += step as u64 - 1;
                        sink(Event::Fault(Fault::Gap {
                            from: prev,
                            to: prev + step as u64,
                        }));
                    }
                    prev + step as u64
                } else {
                    // A device restart or a stale frame: the unwrapped counter goes on by one
                    // so that the recording stays ordered; the reversal is counted.
                    counters.seq_reversals += 1;
                    sink(Event::Fault(Fault::SeqReversal {
                        from: prev_raw,
                        to: seq,
                    }));
                    prev + 1
                }
            }
        };
        self.last = Some((seq, unwrapped));
        unwrapped
    }
}

/// A decoder of one wire form: bytes in, events out, no I/O.
pub trait WireDecoder: Send {
    /// Feeds bytes as they came off the link; calls `sink` for every event they complete.
    fn push(&mut self, bytes: &[u8], sink: &mut dyn FnMut(Event<'_>));
    fn counters(&self) -> &WireCounters;
    /// The link was closed and opened again: a partial frame is dropped, and the bytes up to
    /// the next delimiter are not counted as a loss of synchronization.
    fn reset_link(&mut self);
    /// The channels in force.
    fn descriptor(&self) -> Option<&Descriptor>;
}

/// Which wire form a port speaks (`acquire --format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// COBS frames with a CRC (docs/PROTOCOL.md).
    Binary,
    /// CSV or `name:value` lines.
    Text,
    /// Binary if a zero byte comes first, text if printable lines do.
    Auto,
}
