//! What every wire decoder shares: the events it yields, the counters it keeps, the sequence
//! tracking, and the choice between the binary and the text protocol.

use crate::error::Fault;
use crate::protocol::{self, Descriptor};
use crate::text::TextDecoder;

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

/// Which wire form a port speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Binary,
    Text,
    /// Binary if a zero byte comes first, text if printable lines do.
    Auto,
}

impl Format {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "binary" => Some(Format::Binary),
            "text" => Some(Format::Text),
            "auto" => Some(Format::Auto),
            _ => None,
        }
    }
}

/// Bytes an auto-detecting decoder looks at before it decides for binary.
pub const AUTO_DETECT_BYTES: usize = 8192;

/// The decoder for a format.
pub fn decoder(format: Format) -> Box<dyn WireDecoder> {
    match format {
        Format::Binary => Box::new(protocol::Decoder::new()),
        Format::Text => Box::new(TextDecoder::new()),
        Format::Auto => Box::new(AutoDecoder::default()),
    }
}

/// Holds the first bytes until the form is clear, then hands everything to that decoder.
#[derive(Default)]
struct AutoDecoder {
    held: Vec<u8>,
    inner: Option<Box<dyn WireDecoder>>,
    /// The counters while undecided: only the bytes held.
    empty: WireCounters,
}

impl AutoDecoder {
    /// Decided by the first decisive byte of the first [`AUTO_DETECT_BYTES`], in order, so
    /// that the choice never depends on how the bytes were chunked: a zero byte means binary;
    /// a second newline with only printable text before it means text.
    fn decide(held: &[u8]) -> Option<Format> {
        let mut newlines = 0;
        let mut printable = true;
        for &b in held.iter().take(AUTO_DETECT_BYTES) {
            match b {
                0 => return Some(Format::Binary),
                b'\n' => {
                    newlines += 1;
                    if newlines == 2 && printable {
                        return Some(Format::Text);
                    }
                }
                b'\r' | b'\t' | 0x20..0x7f => {}
                _ => printable = false,
            }
        }
        (held.len() >= AUTO_DETECT_BYTES).then_some(Format::Binary)
    }
}

impl WireDecoder for AutoDecoder {
    fn push(&mut self, bytes: &[u8], sink: &mut dyn FnMut(Event<'_>)) {
        if let Some(inner) = &mut self.inner {
            inner.push(bytes, sink);
            return;
        }
        self.held.extend_from_slice(bytes);
        self.empty.bytes = self.held.len() as u64;
        if let Some(format) = Self::decide(&self.held) {
            let mut inner = decoder(format);
            inner.push(&std::mem::take(&mut self.held), sink);
            self.inner = Some(inner);
        }
    }
    fn counters(&self) -> &WireCounters {
        self.inner.as_ref().map_or(&self.empty, |d| d.counters())
    }
    fn reset_link(&mut self) {
        match &mut self.inner {
            Some(d) => d.reset_link(),
            None => {
                self.held.clear();
                self.empty = WireCounters::default();
            }
        }
    }
    fn descriptor(&self) -> Option<&Descriptor> {
        self.inner.as_ref().and_then(|d| d.descriptor())
    }
}
