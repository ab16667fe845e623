//! The binary wire form (docs/PROTOCOL.md): COBS-delimited frames, each ending in a
//! CRC-32 of its bytes; a descriptor frame names the channels, their units and scales; sample
//! frames carry a sequence counter, a device time stamp and the raw channel values.
//!
//! [`Decoder`] does no I/O: the serial reader, the emulator's byte dumps, the tests and the fuzz
//! target all push bytes into the same code. It keeps at most one frame's bytes
//! ([`MAX_ENCODED_BYTES`]) and a bounded backlog, whatever it is fed.

use super::{Channel, Event, Sample, SeqTracker, WireCounters, WireDecoder};
use crate::error::{Fault, FramingReason, ProtocolError};

/// The protocol version this crate speaks (byte 1 of the descriptor).
pub const PROTOCOL_VERSION: u8 = 1;
/// Frame type byte of a sample frame.
pub const FRAME_SAMPLE: u8 = 0x01;
/// Frame type byte of a descriptor frame.
pub const FRAME_DESCRIPTOR: u8 = 0x02;
/// Frame type byte of the host's request for a descriptor (host to device).
pub const FRAME_REQUEST_DESCRIPTOR: u8 = 0x10;
/// Largest decoded frame, CRC included.
pub const MAX_FRAME_BYTES: usize = 4096;
/// Largest encoded frame (COBS overhead), delimiter excluded.
pub const MAX_ENCODED_BYTES: usize = MAX_FRAME_BYTES + MAX_FRAME_BYTES / 254 + 1;
/// Channels a descriptor may name.
pub const MAX_CHANNELS: usize = 64;
/// Longest channel name, unit or profile, in bytes of UTF-8.
pub const MAX_TEXT_BYTES: usize = 64;
/// CRC-checked sample frames kept while no descriptor has arrived yet.
pub const BACKLOG_FRAMES: usize = 4096;

const CRC_BYTES: usize = 4;
const SAMPLE_HEADER_BYTES: usize = 1 + 4 + 8;

/// How a channel's raw value is sent in a binary frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    I16,
    I32,
    F32,
}

impl Encoding {
    pub fn code(self) -> u8 {
        match self {
            Encoding::I16 => 1,
            Encoding::I32 => 2,
            Encoding::F32 => 3,
        }
    }
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            1 => Some(Encoding::I16),
            2 => Some(Encoding::I32),
            3 => Some(Encoding::F32),
            _ => None,
        }
    }
    pub fn bytes(self) -> usize {
        match self {
            Encoding::I16 => 2,
            Encoding::I32 | Encoding::F32 => 4,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Encoding::I16 => "i16",
            Encoding::I32 => "i32",
            Encoding::F32 => "f32",
        }
    }
}

/// One channel as a binary descriptor announces it: SI value = offset + scale * raw.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelSpec {
    pub name: String,
    pub unit: String,
    pub encoding: Encoding,
    pub scale: f64,
    pub offset: f64,
}

impl ChannelSpec {
    /// The raw value the device sends for an SI value: rounded to the ADC step and clamped to
    /// the encoding's range (that is the quantization a real converter does).
    pub fn quantize(&self, value_si: f64) -> f64 {
        let raw = (value_si - self.offset) / self.scale;
        match self.encoding {
            Encoding::I16 => raw.round().clamp(i16::MIN as f64, i16::MAX as f64),
            Encoding::I32 => raw.round().clamp(i32::MIN as f64, i32::MAX as f64),
            Encoding::F32 => raw as f32 as f64,
        }
    }

    /// The SI value of a raw value.
    pub fn to_si(&self, raw: f64) -> f64 {
        self.offset + self.scale * raw
    }
}

/// What a binary device announces about itself: sent at start and on request. Decoders hand
/// on its wire-neutral form ([`Descriptor::to_wire`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Descriptor {
    /// Rig profile (`tandem`, `force`, or the firmware's own name).
    pub profile: String,
    /// Ticks per second of the device clock that stamps the samples.
    pub tick_hz: u32,
    /// The nominal sample rate.
    pub sample_rate_hz: f64,
    pub channels: Vec<ChannelSpec>,
}

impl Descriptor {
    /// The wire-neutral form: what the logger records.
    pub fn to_wire(&self) -> super::Descriptor {
        super::Descriptor {
            profile: self.profile.clone(),
            tick_hz: self.tick_hz,
            sample_rate_hz: self.sample_rate_hz,
            channels: self
                .channels
                .iter()
                .map(|c| Channel {
                    name: c.name.clone(),
                    unit: c.unit.clone(),
                    encoding: c.encoding.name(),
                    scale: c.scale,
                    offset: c.offset,
                })
                .collect(),
        }
    }

    /// Bytes of a decoded sample frame under this descriptor, CRC included.
    pub fn sample_frame_bytes(&self) -> usize {
        SAMPLE_HEADER_BYTES + self.channels.iter().map(|c| c.encoding.bytes()).sum::<usize>() + CRC_BYTES
    }

    /// Checks the limits and meanings a decoder relies on.
    pub fn validate(&self) -> Result<(), ProtocolError> {
        let bad = |reason: String| Err(ProtocolError::Descriptor { reason });
        if self.channels.is_empty() || self.channels.len() > MAX_CHANNELS {
            return bad(format!(
                "{} channels (1 to {MAX_CHANNELS} allowed)",
                self.channels.len()
            ));
        }
        if self.tick_hz == 0 {
            return bad("tick rate 0 Hz".into());
        }
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz > 0.0) {
            return bad(format!("sample rate {} Hz", self.sample_rate_hz));
        }
        if self.profile.len() > MAX_TEXT_BYTES {
            return bad(format!("profile name of {} bytes", self.profile.len()));
        }
        let mut seen = std::collections::BTreeSet::new();
        for c in &self.channels {
            if c.name.is_empty() || c.name.len() > MAX_TEXT_BYTES || c.unit.len() > MAX_TEXT_BYTES {
                return bad(format!(
                    "channel name {:?} or unit {:?} empty or too long",
                    c.name, c.unit
                ));
            }
            if !seen.insert(c.name.as_str()) {
                return bad(format!("channel {:?} named twice", c.name));
            }
            if !(c.scale.is_finite() && c.scale != 0.0 && c.offset.is_finite()) {
                return bad(format!(
                    "channel {:?} has scale {} and offset {}",
                    c.name, c.scale, c.offset
                ));
            }
        }
        if self.sample_frame_bytes() > MAX_FRAME_BYTES || self.frame_payload_bytes() > MAX_FRAME_BYTES {
            return bad(format!("frames would exceed {MAX_FRAME_BYTES} bytes"));
        }
        Ok(())
    }

    fn frame_payload_bytes(&self) -> usize {
        let text = |s: &str| 1 + s.len();
        1 + 1
            + 4
            + 8
            + text(&self.profile)
            + 1
            + self
                .channels
                .iter()
                .map(|c| text(&c.name) + text(&c.unit) + 1 + 16)
                .sum::<usize>()
            + CRC_BYTES
    }

    /// Parses a CRC-checked descriptor frame (type byte first, CRC excluded).
    fn parse(body: &[u8]) -> Result<Self, String> {
        let mut r = Cursor { b: body, at: 1 };
        let version = r.u8()?;
        if version != PROTOCOL_VERSION {
            return Err(format!(
                "protocol version {version} (this host speaks {PROTOCOL_VERSION})"
            ));
        }
        let tick_hz = r.u32()?;
        let sample_rate_hz = r.f64()?;
        let profile = r.text()?;
        let n = r.u8()? as usize;
        let mut channels = Vec::with_capacity(n.min(MAX_CHANNELS));
        for _ in 0..n {
            let name = r.text()?;
            let unit = r.text()?;
            let code = r.u8()?;
            let encoding = Encoding::from_code(code).ok_or_else(|| format!("channel encoding {code}"))?;
            let scale = r.f64()?;
            let offset = r.f64()?;
            channels.push(ChannelSpec {
                name,
                unit,
                encoding,
                scale,
                offset,
            });
        }
        if r.at != body.len() {
            return Err(format!("{} bytes after the last channel", body.len() - r.at));
        }
        let d = Descriptor {
            profile,
            tick_hz,
            sample_rate_hz,
            channels,
        };
        d.validate().map_err(|e| match e {
            ProtocolError::Descriptor { reason } => reason,
            other => other.to_string(),
        })?;
        Ok(d)
    }
}

struct Cursor<'a> {
    b: &'a [u8],
    at: usize,
}

impl Cursor<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], String> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.b.len())
            .ok_or("frame too short")?;
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> Result<u32, String> {
        let mut a = [0; 4];
        a.copy_from_slice(self.take(4)?);
        Ok(u32::from_le_bytes(a))
    }
    fn f64(&mut self) -> Result<f64, String> {
        let mut a = [0; 8];
        a.copy_from_slice(self.take(8)?);
        Ok(f64::from_le_bytes(a))
    }
    fn text(&mut self) -> Result<String, String> {
        let n = self.u8()? as usize;
        let b = self.take(n)?;
        String::from_utf8(b.to_vec()).map_err(|_| "a name is not UTF-8".to_string())
    }
}

/// Builds frames as a device sends them; the emulator's and the firmware reference's encoder.
#[derive(Debug, Default, Clone)]
pub struct Encoder {
    raw: Vec<u8>,
}

impl Encoder {
    pub fn new() -> Self {
        Self::default()
    }

    /// The decoded bytes of a descriptor frame, CRC appended.
    pub fn descriptor_frame(&mut self, d: &Descriptor) -> Result<&mut [u8], ProtocolError> {
        d.validate()?;
        let raw = &mut self.raw;
        raw.clear();
        raw.push(FRAME_DESCRIPTOR);
        raw.push(PROTOCOL_VERSION);
        raw.extend_from_slice(&d.tick_hz.to_le_bytes());
        raw.extend_from_slice(&d.sample_rate_hz.to_le_bytes());
        let text = |raw: &mut Vec<u8>, s: &str| {
            raw.push(s.len() as u8);
            raw.extend_from_slice(s.as_bytes());
        };
        text(raw, &d.profile);
        raw.push(d.channels.len() as u8);
        for c in &d.channels {
            text(raw, &c.name);
            text(raw, &c.unit);
            raw.push(c.encoding.code());
            raw.extend_from_slice(&c.scale.to_le_bytes());
            raw.extend_from_slice(&c.offset.to_le_bytes());
        }
        append_crc(raw);
        Ok(&mut self.raw)
    }

    /// The decoded bytes of a sample frame; `raw_values` are the raw counts (see
    /// [`ChannelSpec::quantize`]), one per descriptor channel.
    pub fn sample_frame(
        &mut self,
        d: &Descriptor,
        seq: u32,
        device_ticks: u64,
        raw_values: &[f64],
    ) -> Result<&mut [u8], ProtocolError> {
        if raw_values.len() != d.channels.len() {
            return Err(ProtocolError::ValueCount {
                expected: d.channels.len(),
                got: raw_values.len(),
            });
        }
        let raw = &mut self.raw;
        raw.clear();
        raw.push(FRAME_SAMPLE);
        raw.extend_from_slice(&seq.to_le_bytes());
        raw.extend_from_slice(&device_ticks.to_le_bytes());
        for (c, &v) in d.channels.iter().zip(raw_values) {
            match c.encoding {
                Encoding::I16 => raw.extend_from_slice(&(v as i16).to_le_bytes()),
                Encoding::I32 => raw.extend_from_slice(&(v as i32).to_le_bytes()),
                Encoding::F32 => raw.extend_from_slice(&(v as f32).to_le_bytes()),
            }
        }
        append_crc(raw);
        Ok(&mut self.raw)
    }
}

/// The host's request for a descriptor, ready to write (encoded, delimited).
pub fn request_descriptor() -> Vec<u8> {
    let mut raw = vec![FRAME_REQUEST_DESCRIPTOR];
    append_crc(&mut raw);
    let mut out = Vec::with_capacity(8);
    cobs_frame(&raw, &mut out);
    out
}

/// True when `bytes` (one delimited frame from the host) is a descriptor request.
pub fn is_descriptor_request(frame: &[u8]) -> bool {
    let mut buf = [0u8; 16];
    match cobs::decode(frame, &mut buf) {
        Ok(r) => {
            let f = &buf[..r.frame_size()];
            f.len() == 1 + CRC_BYTES && f[0] == FRAME_REQUEST_DESCRIPTOR && crc_ok(f)
        }
        Err(_) => false,
    }
}

fn append_crc(raw: &mut Vec<u8>) {
    let crc = crc32fast::hash(raw);
    raw.extend_from_slice(&crc.to_le_bytes());
}

fn crc_of(frame: &[u8]) -> (u32, u32) {
    let (body, tail) = frame.split_at(frame.len() - CRC_BYTES);
    let mut a = [0; 4];
    a.copy_from_slice(tail);
    (u32::from_le_bytes(a), crc32fast::hash(body))
}

fn crc_ok(frame: &[u8]) -> bool {
    let (sent, computed) = crc_of(frame);
    sent == computed
}

/// Appends `COBS(raw) 0x00` to `out`.
pub fn cobs_frame(raw: &[u8], out: &mut Vec<u8>) {
    let start = out.len();
    out.resize(start + cobs::max_encoding_length(raw.len()), 0);
    let n = cobs::encode(raw, &mut out[start..]);
    out.truncate(start + n);
    out.push(0);
}

/// The binary decoder. See the module doc and docs/PROTOCOL.md for what each counter means.
#[derive(Debug)]
pub struct Decoder {
    segment: Vec<u8>,
    oversize: bool,
    oversize_len: usize,
    synced: bool,
    in_error_run: bool,
    frame: Vec<u8>,
    values: Vec<f64>,
    descriptor: Option<Descriptor>,
    /// The descriptor in force, in its wire-neutral form.
    announced: Option<super::Descriptor>,
    backlog: Vec<Vec<u8>>,
    seq: SeqTracker,
    counters: WireCounters,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    pub fn new() -> Self {
        Self {
            segment: Vec::with_capacity(MAX_ENCODED_BYTES),
            oversize: false,
            oversize_len: 0,
            synced: false,
            in_error_run: false,
            frame: vec![0; MAX_FRAME_BYTES + 8],
            values: Vec::with_capacity(MAX_CHANNELS),
            descriptor: None,
            announced: None,
            backlog: Vec::new(),
            seq: SeqTracker::default(),
            counters: WireCounters::default(),
        }
    }

    /// Bytes of a segment whose delimiter has not come yet; never more than one frame is kept.
    fn partial(&mut self, bytes: &[u8]) {
        if !self.synced {
            self.counters.startup_discarded_bytes += bytes.len() as u64;
            return;
        }
        if self.oversize {
            self.segment.truncate(0);
            // The length is all that matters now; count it without keeping the bytes.
            self.oversize_len += bytes.len();
            return;
        }
        if self.segment.len() + bytes.len() > MAX_ENCODED_BYTES {
            self.oversize = true;
            self.oversize_len = self.segment.len() + bytes.len();
            self.segment.clear();
            return;
        }
        self.segment.extend_from_slice(bytes);
    }

    fn process_encoded(&mut self, enc: &[u8], sink: &mut dyn FnMut(Event<'_>)) {
        if enc.is_empty() {
            return; // back-to-back delimiters: allowed, and meaningless
        }
        if enc.len() > MAX_ENCODED_BYTES {
            self.framing_error(FramingReason::Oversize, enc.len(), sink);
            return;
        }
        let n = match cobs::decode(enc, &mut self.frame) {
            Ok(r) => r.frame_size(),
            Err(cobs::DecodeError::TargetBufTooSmall) => {
                self.framing_error(FramingReason::Oversize, enc.len(), sink);
                return;
            }
            Err(_) => {
                self.framing_error(FramingReason::Cobs, enc.len(), sink);
                return;
            }
        };
        if n < 1 + CRC_BYTES {
            self.framing_error(FramingReason::TooShort, n, sink);
            return;
        }
        let (sent, computed) = crc_of(&self.frame[..n]);
        if sent != computed {
            self.counters.crc_failures += 1;
            self.in_error_run = false;
            sink(Event::Fault(Fault::Crc {
                expected: sent,
                got: computed,
            }));
            return;
        }
        let frame = std::mem::take(&mut self.frame);
        self.valid_frame(&frame[..n], sink);
        self.frame = frame;
    }

    fn framing_error(&mut self, reason: FramingReason, len: usize, sink: &mut dyn FnMut(Event<'_>)) {
        self.counters.framing_errors += 1;
        self.counters.discarded_bytes += len as u64;
        if !self.in_error_run {
            self.in_error_run = true;
            self.counters.resyncs += 1;
        }
        sink(Event::Fault(Fault::Framing { reason, len }));
    }

    /// A CRC-checked frame (CRC included).
    fn valid_frame(&mut self, frame: &[u8], sink: &mut dyn FnMut(Event<'_>)) {
        self.in_error_run = false;
        let body = &frame[..frame.len() - CRC_BYTES];
        match body[0] {
            FRAME_DESCRIPTOR => match Descriptor::parse(body) {
                Ok(d) => {
                    self.counters.descriptors += 1;
                    let announced = d.to_wire();
                    self.descriptor = Some(d);
                    sink(Event::Descriptor(self.announced.insert(announced)));
                    for f in std::mem::take(&mut self.backlog) {
                        self.sample(&f, sink);
                    }
                }
                Err(reason) => {
                    self.counters.bad_descriptors += 1;
                    sink(Event::Fault(Fault::Descriptor { reason }));
                }
            },
            FRAME_SAMPLE => {
                if self.descriptor.is_some() {
                    self.sample(frame, sink);
                } else if self.backlog.len() < BACKLOG_FRAMES {
                    self.backlog.push(frame.to_vec());
                } else {
                    self.counters.dropped_no_descriptor += 1;
                    sink(Event::Fault(Fault::NoDescriptor));
                }
            }
            _ => self.counters.ignored_frames += 1,
        }
    }

    fn sample(&mut self, frame: &[u8], sink: &mut dyn FnMut(Event<'_>)) {
        let Some(d) = &self.descriptor else { return };
        let expected = d.sample_frame_bytes();
        if frame.len() != expected {
            self.counters.length_mismatches += 1;
            sink(Event::Fault(Fault::Length {
                expected,
                got: frame.len(),
            }));
            return;
        }
        let seq = u32::from_le_bytes([frame[1], frame[2], frame[3], frame[4]]);
        let mut t = [0u8; 8];
        t.copy_from_slice(&frame[5..13]);
        let ticks = u64::from_le_bytes(t);
        let device_time_s = ticks as f64 / d.tick_hz as f64;
        self.values.clear();
        let mut at = SAMPLE_HEADER_BYTES;
        for c in &d.channels {
            let b = &frame[at..at + c.encoding.bytes()];
            let raw = match c.encoding {
                Encoding::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
                Encoding::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                Encoding::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            };
            self.values.push(c.to_si(raw));
            at += c.encoding.bytes();
        }
        let seq64 = self.seq.track(seq as u64, 32, &mut self.counters, sink);
        self.counters.frames += 1;
        sink(Event::Sample(Sample {
            seq: seq64,
            device_time_s: Some(device_time_s),
            values: &self.values,
        }));
    }
}

impl WireDecoder for Decoder {
    fn push(&mut self, mut bytes: &[u8], sink: &mut dyn FnMut(Event<'_>)) {
        self.counters.bytes += bytes.len() as u64;
        while !bytes.is_empty() {
            let Some(i) = bytes.iter().position(|&b| b == 0) else {
                self.partial(bytes);
                return;
            };
            let (seg, rest) = (&bytes[..i], &bytes[i + 1..]);
            bytes = rest;
            if !self.synced {
                // Joined mid-frame: what came before the first delimiter is no frame.
                self.counters.startup_discarded_bytes += seg.len() as u64;
                self.segment.clear();
                self.synced = true;
                continue;
            }
            if self.oversize {
                let len = self.oversize_len + seg.len();
                self.segment.clear();
                self.oversize = false;
                self.framing_error(FramingReason::Oversize, len, sink);
            } else if self.segment.is_empty() {
                self.process_encoded(seg, sink);
            } else {
                let mut joined = std::mem::take(&mut self.segment);
                if joined.len() + seg.len() > MAX_ENCODED_BYTES {
                    let len = joined.len() + seg.len();
                    self.framing_error(FramingReason::Oversize, len, sink);
                } else {
                    joined.extend_from_slice(seg);
                    self.process_encoded(&joined, sink);
                }
                joined.clear();
                self.segment = joined;
            }
        }
    }

    fn counters(&self) -> &WireCounters {
        &self.counters
    }

    fn reset_link(&mut self) {
        self.segment.clear();
        self.oversize = false;
        self.synced = false;
        self.in_error_run = false;
    }

    fn descriptor(&self) -> Option<&super::Descriptor> {
        self.announced.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn descriptor() -> Descriptor {
        let ch = |name: &str, unit: &str, encoding, scale| ChannelSpec {
            name: name.into(),
            unit: unit.into(),
            encoding,
            scale,
            offset: 0.5,
        };
        Descriptor {
            profile: "tandem".into(),
            tick_hz: 1_000_000,
            sample_rate_hz: 1000.0,
            channels: vec![
                ch("base_angle_rad", "rad", Encoding::I16, 2e-5),
                ch("frame_angle_rad", "rad", Encoding::I32, 1e-6),
                ch("p1_pa", "Pa", Encoding::F32, 1.0),
            ],
        }
    }

    fn stream(d: &Descriptor, seqs: impl IntoIterator<Item = u32>) -> Vec<u8> {
        let mut enc = Encoder::new();
        let mut wire = vec![0u8]; // a leading delimiter: the decoder is in sync from byte 1
        cobs_frame(enc.descriptor_frame(d).unwrap(), &mut wire);
        for s in seqs {
            let raw = [s as f64 - 100.0, -(s as f64) * 3.0, s as f64 * 0.25];
            cobs_frame(enc.sample_frame(d, s, s as u64 * 1000, &raw).unwrap(), &mut wire);
        }
        wire
    }

    type Decoded = (Vec<(u64, f64, Vec<f64>)>, WireCounters, Vec<Fault>);

    fn decode(wire: &[u8], chunk: usize) -> Decoded {
        let mut dec = Decoder::new();
        let mut out = Vec::new();
        let mut faults = Vec::new();
        for c in wire.chunks(chunk.max(1)) {
            dec.push(c, &mut |e| match e {
                Event::Sample(s) => out.push((s.seq, s.device_time_s.unwrap(), s.values.to_vec())),
                Event::Fault(f) => faults.push(f),
                Event::Descriptor(_) => {}
            });
        }
        (out, *dec.counters(), faults)
    }

    #[test]
    fn round_trip_in_any_chunking() {
        let d = descriptor();
        let wire = stream(&d, 0..500);
        for chunk in [1, 2, 3, 7, 64, 4096, wire.len()] {
            let (out, c, faults) = decode(&wire, chunk);
            assert_eq!(out.len(), 500, "chunk {chunk}");
            assert!(faults.is_empty(), "{faults:?}");
            assert_eq!(
                (c.frames, c.descriptors, c.gaps, c.crc_failures, c.framing_errors),
                (500, 1, 0, 0, 0)
            );
            assert_eq!(c.bytes, wire.len() as u64);
            let (seq, t, v) = &out[321];
            assert_eq!((*seq, *t), (321, 0.321));
            assert_eq!(v, &vec![0.5 + 2e-5 * 221.0, 0.5 + 1e-6 * -963.0, 0.5 + 80.25]);
        }
    }

    #[test]
    fn quantize_rounds_and_clamps_to_the_encoding() {
        let d = descriptor();
        let c = &d.channels[0];
        assert_eq!(c.quantize(0.5 + 2e-5 * 10.4), 10.0);
        assert_eq!(c.quantize(1e9), i16::MAX as f64);
        assert_eq!(c.quantize(-1e9), i16::MIN as f64);
    }

    #[test]
    fn every_bit_flip_is_one_crc_failure_and_one_gap() {
        let d = descriptor();
        let mut enc = Encoder::new();
        let mut wire = vec![0u8];
        cobs_frame(enc.descriptor_frame(&d).unwrap(), &mut wire);
        let n_bits = d.sample_frame_bytes() * 8;
        let mut expected_crc = 0;
        for s in 0..(3 * n_bits as u32) {
            let raw = [1.0, 2.0, 3.0];
            let frame = enc.sample_frame(&d, s, s as u64, &raw).unwrap();
            if s % 3 == 1 {
                let bit = (s / 3) as usize;
                frame[bit / 8] ^= 1 << (bit % 8);
                expected_crc += 1;
            }
            cobs_frame(frame, &mut wire);
        }
        let (out, c, _) = decode(&wire, 100);
        assert_eq!(c.crc_failures, expected_crc);
        assert_eq!((c.gaps, c.frames_missing), (expected_crc, expected_crc));
        assert_eq!((c.framing_errors, c.resyncs), (0, 0));
        assert_eq!(out.len() as u64, 3 * n_bits as u64 - expected_crc);
    }

    #[test]
    fn garbage_is_one_resync_per_burst_and_startup_bytes_are_not() {
        let d = descriptor();
        let good = stream(&d, 0..10);
        let mut wire = b"boot v1.2 ok".to_vec(); // joined mid-stream: no delimiter yet
        wire.extend_from_slice(&good);
        for k in 0..5u8 {
            // Three segments of garbage in one burst: one resync.
            wire.extend_from_slice(&[0xFF, 1, 2, 3, 0, 0xFE, 9, 0, 0x03, 0]);
            let more = stream(&d, (10 + 10 * k as u32)..(20 + 10 * k as u32));
            // Skip the leading delimiter and the repeated descriptor.
            let desc_end = more[1..].iter().position(|&b| b == 0).unwrap() + 2;
            wire.extend_from_slice(&more[desc_end..]);
        }
        let (out, c, _) = decode(&wire, 5);
        assert_eq!(out.len(), 60);
        assert_eq!(c.resyncs, 5);
        assert_eq!(c.framing_errors, 15);
        assert_eq!(c.startup_discarded_bytes, 12);
        assert_eq!((c.gaps, c.crc_failures), (0, 0));
    }

    #[test]
    fn counter_wraps_and_gaps_are_counted_exactly() {
        let d = descriptor();
        let seqs = [u32::MAX - 2, u32::MAX - 1, u32::MAX, 0, 1, 5, 6, 3];
        let (out, c, _) = decode(&stream(&d, seqs), 9);
        let got: Vec<u64> = out.iter().map(|o| o.0).collect();
        let base = (u32::MAX - 2) as u64;
        assert_eq!(
            got,
            vec![
                base,
                base + 1,
                base + 2,
                base + 3,
                base + 4,
                base + 8,
                base + 9,
                base + 10
            ]
        );
        assert_eq!((c.gaps, c.frames_missing, c.seq_reversals), (1, 3, 1));
    }

    #[test]
    fn samples_before_the_descriptor_wait_for_it() {
        let d = descriptor();
        let mut enc = Encoder::new();
        let mut wire = vec![0u8];
        for s in 0..3 {
            cobs_frame(enc.sample_frame(&d, s, 0, &[0.0, 0.0, 0.0]).unwrap(), &mut wire);
        }
        cobs_frame(enc.descriptor_frame(&d).unwrap(), &mut wire);
        cobs_frame(enc.sample_frame(&d, 3, 0, &[0.0, 0.0, 0.0]).unwrap(), &mut wire);
        let (out, c, _) = decode(&wire, 4);
        assert_eq!(out.iter().map(|o| o.0).collect::<Vec<_>>(), vec![0, 1, 2, 3]);
        assert_eq!(c.dropped_no_descriptor, 0);
    }

    #[test]
    fn an_endless_segment_is_one_oversize_error_and_memory_stays_bounded() {
        let d = descriptor();
        let mut dec = Decoder::new();
        let mut faults = Vec::new();
        dec.push(&[0], &mut |_| {});
        let junk = vec![0x55u8; 1 << 20];
        for _ in 0..8 {
            dec.push(&junk, &mut |e| {
                if let Event::Fault(f) = e {
                    faults.push(f)
                }
            });
        }
        assert!(dec.segment.capacity() <= 2 * MAX_ENCODED_BYTES);
        let wire = stream(&d, 0..3);
        let mut n = 0;
        dec.push(&wire, &mut |e| match e {
            Event::Sample(_) => n += 1,
            Event::Fault(f) => faults.push(f),
            _ => {}
        });
        assert_eq!(n, 3);
        assert_eq!(
            faults,
            vec![Fault::Framing {
                reason: FramingReason::Oversize,
                len: 8 << 20
            }]
        );
        assert_eq!(dec.counters().resyncs, 1);
    }

    #[test]
    fn bad_descriptors_are_refused_with_a_reason() {
        let mut d = descriptor();
        d.channels[1].name = d.channels[0].name.clone();
        assert!(Encoder::new().descriptor_frame(&d).is_err());
        let mut d = descriptor();
        d.channels[0].scale = 0.0;
        let err = Encoder::new().descriptor_frame(&d).unwrap_err().to_string();
        assert!(err.contains("base_angle_rad") && err.contains("scale"), "{err}");
    }

    #[test]
    fn crc_and_frame_sizes_are_as_docs_protocol_md_says() {
        assert_eq!(
            crc32fast::hash(b"123456789"),
            0xCBF4_3926,
            "CRC-32/ISO-HDLC check value"
        );
        let mut d = descriptor();
        d.channels = (0..10)
            .map(|i| ChannelSpec {
                name: format!("c{i}"),
                unit: "rad".into(),
                encoding: Encoding::I32,
                scale: 1.0,
                offset: 0.0,
            })
            .collect();
        assert_eq!(d.sample_frame_bytes(), 57);
        let mut wire = Vec::new();
        cobs_frame(
            Encoder::new().sample_frame(&d, 1, 2, &[3.0; 10]).unwrap(),
            &mut wire,
        );
        assert_eq!(wire.len(), 59);
    }

    #[test]
    fn the_descriptor_request_is_recognized() {
        let req = request_descriptor();
        assert_eq!(req.last(), Some(&0));
        assert!(is_descriptor_request(&req[..req.len() - 1]));
        assert!(!is_descriptor_request(&[1, 2, 3]));
    }
}
