//! MCAP chunks read by hand: the chunk record parsed with every length checked against the
//! bytes that hold it, the records decompressed into a buffer whose size is bounded by what
//! the compressed bytes can produce, the CRC checked, and the inner records walked without a
//! copy. The reader, the linear scan and `recover` all decode chunks here.
//!
//! Why not the `mcap` crate's `ChunkReader`: it allocates the chunk's declared uncompressed size
//! before it decompresses, so one flipped bit in that field asked for 2^56 bytes and aborted the
//! process; and it copies every message into its own allocation, which made reading a recording
//! four times slower than decompressing it.

use std::borrow::Cow;
use std::io::Read;

/// Opcode of a message record.
pub(crate) const OP_MESSAGE: u8 = 0x05;
pub(crate) const OP_MESSAGE_INDEX: u8 = 0x07;

/// The most a zstd frame can expand: a 3-byte block header and one byte make an RLE block of
/// up to 128 KiB (RFC 8878, 3.1.1.2), so at most 32 Ki out per byte in, plus one block for the
/// frame header.
const ZSTD_MAX_RATIO: u64 = 32 * 1024;
/// The most an LZ4 block can expand (a match of 255-byte length runs per byte, plus headers).
const LZ4_MAX_RATIO: u64 = 256;
/// Above this a chunk is decompressed as a stream into a growing buffer rather than into one
/// allocation of its declared size: a damaged size field then costs what the data really is.
const PREALLOCATE_LIMIT: u64 = 256 << 20;

/// A chunk record's header fields and its (compressed) records, borrowed from the file.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Chunk<'a> {
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub uncompressed_size: u64,
    pub uncompressed_crc: u32,
    pub compression: &'a str,
    pub records: &'a [u8],
}

/// Little-endian reads from a slice, each checked against what is left.
struct Cursor<'a> {
    buf: &'a [u8],
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        if n > self.buf.len() {
            return None;
        }
        let (head, rest) = self.buf.split_at(n);
        self.buf = rest;
        Some(head)
    }
    fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes(self.take(2)?.try_into().ok()?))
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    /// A length-prefixed byte string: the length is bounded by the bytes left.
    fn bytes_u32(&mut self) -> Option<&'a [u8]> {
        let n = usize::try_from(self.u32()?).ok()?;
        self.take(n)
    }
    fn bytes_u64(&mut self) -> Option<&'a [u8]> {
        let n = usize::try_from(self.u64()?).ok()?;
        self.take(n)
    }
    fn skip(&mut self, n: usize) -> bool {
        self.take(n).is_some()
    }
    fn string(&mut self) -> bool {
        self.bytes_u32().is_some()
    }
    /// A map of strings: its byte length, then key and value strings that fill it exactly.
    fn string_map(&mut self) -> bool {
        let Some(inner) = self.bytes_u32() else {
            return false;
        };
        let mut m = Cursor { buf: inner };
        while !m.buf.is_empty() {
            if !(m.string() && m.string()) {
                return false;
            }
        }
        true
    }
}

impl<'a> Chunk<'a> {
    /// Parses a chunk record's body (what follows its opcode and length).
    pub fn parse(body: &'a [u8]) -> Result<Self, String> {
        let mut c = Cursor { buf: body };
        let bad = |what: &str| format!("chunk record cut off in its {what}");
        let message_start_time = c.u64().ok_or_else(|| bad("start time"))?;
        let message_end_time = c.u64().ok_or_else(|| bad("end time"))?;
        let uncompressed_size = c.u64().ok_or_else(|| bad("uncompressed size"))?;
        let uncompressed_crc = c.u32().ok_or_else(|| bad("CRC"))?;
        let compression = c.bytes_u32().ok_or_else(|| bad("compression name"))?;
        let compression =
            std::str::from_utf8(compression).map_err(|_| "chunk compression name is not UTF-8".to_owned())?;
        let records = c.bytes_u64().ok_or_else(|| bad("records"))?;
        Ok(Self {
            message_start_time,
            message_end_time,
            uncompressed_size,
            uncompressed_crc,
            compression,
            records,
        })
    }

    /// The chunk's records, decompressed into `scratch` (reused between chunks) unless they are
    /// stored uncompressed; their size and CRC checked.
    pub fn decompress(&self, scratch: &mut Vec<u8>) -> Result<Cow<'a, [u8]>, String> {
        let size = self.uncompressed_size;
        let compressed = self.records.len() as u64;
        let max = match self.compression {
            "" => compressed,
            "zstd" => compressed.saturating_add(1).saturating_mul(ZSTD_MAX_RATIO),
            "lz4" => compressed.saturating_add(1).saturating_mul(LZ4_MAX_RATIO),
            other => {
                return Err(format!(
                    "chunk compression {other:?} is not supported (zstd, lz4, none)"
                ));
            }
        };
        if size > max {
            return Err(format!(
                "chunk claims {size} uncompressed bytes from {compressed} {} bytes, more than they can hold",
                if self.compression.is_empty() {
                    "stored"
                } else {
                    self.compression
                }
            ));
        }
        let out: Cow<'a, [u8]> = match self.compression {
            "" => Cow::Borrowed(self.records),
            "zstd" if size <= PREALLOCATE_LIMIT => {
                scratch.clear();
                scratch.reserve_exact(size as usize);
                let zstd_error = |e: std::io::Error| format!("chunk does not decompress (zstd: {e})");
                let n = zstd::bulk::Decompressor::new()
                    .and_then(|mut d| d.decompress_to_buffer(self.records, scratch))
                    .map_err(zstd_error)?;
                if n as u64 != size {
                    return Err(format!("chunk decompresses to {n} bytes, its header says {size}"));
                }
                Cow::Owned(std::mem::take(scratch))
            }
            "zstd" => {
                let decoder = zstd::stream::read::Decoder::with_buffer(self.records)
                    .map_err(|e| format!("chunk does not decompress (zstd: {e})"))?;
                Cow::Owned(read_bounded(decoder, size, scratch, "zstd")?)
            }
            _ => {
                let decoder = lz4::Decoder::new(self.records)
                    .map_err(|e| format!("chunk does not decompress (lz4: {e})"))?;
                Cow::Owned(read_bounded(decoder, size, scratch, "lz4")?)
            }
        };
        if out.len() as u64 != size {
            return Err(format!(
                "chunk holds {} bytes of records, its header says {size}",
                out.len()
            ));
        }
        if self.uncompressed_crc != 0 {
            let crc = crc32fast::hash(&out);
            if crc != self.uncompressed_crc {
                return Err(format!(
                    "chunk CRC mismatch (stored {:#010x}, computed {crc:#010x})",
                    self.uncompressed_crc
                ));
            }
        }
        Ok(out)
    }
}

/// Reads `decoder` to its end into `scratch`, refusing more than `size` bytes; the buffer
/// grows with the data, not with the declared size.
fn read_bounded(
    decoder: impl Read,
    size: u64,
    scratch: &mut Vec<u8>,
    codec: &str,
) -> Result<Vec<u8>, String> {
    scratch.clear();
    scratch.reserve(size.min(PREALLOCATE_LIMIT) as usize);
    let n = decoder
        .take(size.saturating_add(1))
        .read_to_end(scratch)
        .map_err(|e| format!("chunk does not decompress ({codec}: {e})"))?;
    if n as u64 > size {
        return Err(format!(
            "chunk decompresses to more than the {size} bytes its header says"
        ));
    }
    Ok(std::mem::take(scratch))
}

/// Parses a record with `mcap::parse_record` after checking that every length-prefixed field
/// fits in the record's body: the parser allocates a string's declared length before reading
/// it, so a damaged length asked for gigabytes (found by the `recording` fuzz target).
pub(crate) fn parse_record(op: u8, body: &[u8]) -> Result<mcap::records::Record<'_>, String> {
    check_record(op, body)?;
    mcap::parse_record(op, body).map_err(|e| e.to_string())
}

/// Every variable-length field of a record of opcode `op` fits in `body` (MCAP spec, records).
pub(crate) fn check_record(op: u8, body: &[u8]) -> Result<(), String> {
    let mut c = Cursor { buf: body };
    let fits = match op {
        // Header: profile, library.
        0x01 => c.string() && c.string(),
        // Schema: id, name, encoding, data.
        0x03 => c.skip(2) && c.string() && c.string() && c.bytes_u32().is_some(),
        // Channel: id, schema id, topic, message encoding, metadata.
        0x04 => c.skip(4) && c.string() && c.string() && c.string_map(),
        // Chunk: times, uncompressed size and CRC, compression, records.
        0x06 => c.skip(28) && c.string() && c.bytes_u64().is_some(),
        // Message index: channel id, records.
        0x07 => c.skip(2) && c.bytes_u32().is_some(),
        // Chunk index: 4 times and offsets, message index offsets, its length, compression.
        0x08 => c.skip(32) && c.bytes_u32().is_some() && c.skip(8) && c.string(),
        // Attachment: log and create time, name, media type, data.
        0x09 => c.skip(16) && c.string() && c.string() && c.bytes_u64().is_some(),
        // Attachment index: offset, length, times, data size, name, media type.
        0x0A => c.skip(40) && c.string() && c.string(),
        // Statistics: counts and times, then the channel message counts.
        0x0B => c.skip(42) && c.bytes_u32().is_some(),
        // Metadata: name, map.
        0x0C => c.string() && c.string_map(),
        // Metadata index: offset, length, name.
        0x0D => c.skip(16) && c.string(),
        // Footer, message, summary offset, data end, unknown: no
        // length the parser allocates by.
        _ => true,
    };
    if fits {
        Ok(())
    } else {
        Err(format!("record 0x{op:02x}: a length inside it runs past its end"))
    }
}

/// Gives a buffer taken by [`Chunk::decompress`] back to be reused.
pub(crate) fn recycle(out: Cow<'_, [u8]>, scratch: &mut Vec<u8>) {
    if let Cow::Owned(v) = out {
        *scratch = v;
    }
}

/// The records in a decompressed chunk: (opcode, body), every length checked.
pub(crate) fn records(buf: &[u8]) -> Records<'_> {
    Records { buf, failed: false }
}

pub(crate) struct Records<'a> {
    buf: &'a [u8],
    failed: bool,
}

impl Records<'_> {
    /// Bytes not walked yet.
    pub fn rest_len(&self) -> usize {
        self.buf.len()
    }
}

impl<'a> Iterator for Records<'a> {
    type Item = Result<(u8, &'a [u8]), String>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed || self.buf.is_empty() {
            return None;
        }
        let mut c = Cursor { buf: self.buf };
        let record = c.take(1).and_then(|op| Some((op[0], c.bytes_u64()?)));
        match record {
            Some(r) => {
                self.buf = c.buf;
                Some(Ok(r))
            }
            None => {
                self.failed = true;
                Some(Err("a record inside the chunk is cut off".to_owned()))
            }
        }
    }
}

/// A message record's header and data, borrowed from the decompressed chunk.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Message<'a> {
    pub channel_id: u16,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: &'a [u8],
}

impl<'a> Message<'a> {
    /// Parses a message record's body.
    pub fn parse(body: &'a [u8]) -> Result<Self, String> {
        let mut c = Cursor { buf: body };
        let bad = || "message record shorter than its header".to_owned();
        let channel_id = c.u16().ok_or_else(bad)?;
        let _sequence = c.u32().ok_or_else(bad)?;
        let log_time = c.u64().ok_or_else(bad)?;
        let publish_time = c.u64().ok_or_else(bad)?;
        Ok(Self {
            channel_id,
            log_time,
            publish_time,
            data: c.buf,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chunk_body(size: u64, crc: u32, compression: &str, records: &[u8]) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(&1u64.to_le_bytes());
        b.extend_from_slice(&2u64.to_le_bytes());
        b.extend_from_slice(&size.to_le_bytes());
        b.extend_from_slice(&crc.to_le_bytes());
        b.extend_from_slice(&(compression.len() as u32).to_le_bytes());
        b.extend_from_slice(compression.as_bytes());
        b.extend_from_slice(&(records.len() as u64).to_le_bytes());
        b.extend_from_slice(records);
        b
    }

    fn message_record(channel: u16, log: u64, data: &[u8]) -> Vec<u8> {
        let mut body = Vec::new();
        body.extend_from_slice(&channel.to_le_bytes());
        body.extend_from_slice(&7u32.to_le_bytes());
        body.extend_from_slice(&log.to_le_bytes());
        body.extend_from_slice(&(log + 1).to_le_bytes());
        body.extend_from_slice(data);
        let mut r = vec![OP_MESSAGE];
        r.extend_from_slice(&(body.len() as u64).to_le_bytes());
        r.extend_from_slice(&body);
        r
    }

    #[test]
    fn zstd_chunks_round_trip_and_their_records_walk() {
        let mut plain = message_record(3, 100, b"abcd");
        plain.extend(message_record(4, 200, b""));
        let packed = zstd::bulk::compress(&plain, 1).unwrap();
        let body = chunk_body(plain.len() as u64, crc32fast::hash(&plain), "zstd", &packed);
        let chunk = Chunk::parse(&body).unwrap();
        let mut scratch = Vec::new();
        let out = chunk.decompress(&mut scratch).unwrap();
        assert_eq!(&out[..], &plain[..]);
        let recs: Vec<_> = records(&out).collect::<Result<_, _>>().unwrap();
        assert_eq!(recs.len(), 2);
        let m = Message::parse(recs[0].1).unwrap();
        assert_eq!(
            (m.channel_id, m.log_time, m.publish_time, m.data),
            (3, 100, 101, &b"abcd"[..])
        );
        assert!(Message::parse(recs[1].1).unwrap().data.is_empty());
    }

    #[test]
    fn an_impossible_size_is_refused_before_any_allocation() {
        let packed = zstd::bulk::compress(b"hello", 1).unwrap();
        // The bit flip that once asked the allocator for 72057594037927945 bytes.
        let body = chunk_body(72_057_594_037_927_945, 0, "zstd", &packed);
        let e = Chunk::parse(&body)
            .unwrap()
            .decompress(&mut Vec::new())
            .unwrap_err();
        assert!(e.contains("more than they can hold"), "{e}");
        let body = chunk_body(6, 0, "", b"hello");
        assert!(Chunk::parse(&body).unwrap().decompress(&mut Vec::new()).is_err());
    }

    #[test]
    fn a_wrong_size_or_crc_or_codec_is_an_error_not_a_panic() {
        let plain = message_record(1, 5, b"xyz");
        let packed = zstd::bulk::compress(&plain, 1).unwrap();
        let crc = crc32fast::hash(&plain);
        for (size, crc, codec, data) in [
            (plain.len() as u64 - 1, crc, "zstd", &packed[..]),
            (plain.len() as u64 + 1, crc, "zstd", &packed[..]),
            (plain.len() as u64, crc ^ 1, "zstd", &packed[..]),
            (plain.len() as u64, crc, "brotli", &packed[..]),
            (plain.len() as u64, crc, "zstd", &packed[..packed.len() - 2]),
            (plain.len() as u64, crc, "lz4", &packed[..]),
        ] {
            let body = chunk_body(size, crc, codec, data);
            assert!(
                Chunk::parse(&body).unwrap().decompress(&mut Vec::new()).is_err(),
                "{size} {codec}"
            );
        }
        // Every cut of the chunk record is an error.
        let body = chunk_body(plain.len() as u64, crc, "zstd", &packed);
        for cut in 0..body.len() {
            assert!(Chunk::parse(&body[..cut]).is_err(), "cut at {cut}");
        }
    }

    #[test]
    fn large_chunks_stream_and_lz4_reads() {
        let plain: Vec<u8> = (0..100_000u32).flat_map(|i| (i % 251).to_le_bytes()).collect();
        let mut enc = lz4::EncoderBuilder::new().build(Vec::new()).unwrap();
        std::io::Write::write_all(&mut enc, &plain).unwrap();
        let (packed, r) = enc.finish();
        r.unwrap();
        let body = chunk_body(plain.len() as u64, crc32fast::hash(&plain), "lz4", &packed);
        let out = Chunk::parse(&body).unwrap().decompress(&mut Vec::new()).unwrap();
        assert_eq!(&out[..], &plain[..]);
        // The streaming path, as taken above PREALLOCATE_LIMIT.
        let packed = zstd::bulk::compress(&plain, 1).unwrap();
        let dec = zstd::stream::read::Decoder::with_buffer(&packed[..]).unwrap();
        assert_eq!(
            read_bounded(dec, plain.len() as u64, &mut Vec::new(), "zstd").unwrap(),
            plain
        );
        let dec = zstd::stream::read::Decoder::with_buffer(&packed[..]).unwrap();
        assert!(read_bounded(dec, plain.len() as u64 - 1, &mut Vec::new(), "zstd").is_err());
    }

    #[test]
    fn a_record_whose_string_runs_past_its_end_is_refused_before_parsing() {
        // Metadata "run" with one pair, then the same with the name's length damaged (the
        // fuzz target's out-of-memory: the parser would allocate 3.7 GB for it).
        let mut body = Vec::new();
        body.extend_from_slice(&3u32.to_le_bytes());
        body.extend_from_slice(b"run");
        let mut map = Vec::new();
        for s in ["k", "v"] {
            map.extend_from_slice(&(s.len() as u32).to_le_bytes());
            map.extend_from_slice(s.as_bytes());
        }
        body.extend_from_slice(&(map.len() as u32).to_le_bytes());
        body.extend_from_slice(&map);
        assert!(parse_record(0x0C, &body).is_ok());
        let mut bad = body.clone();
        bad[0..4].copy_from_slice(&3_680_987_506u32.to_le_bytes());
        assert!(
            parse_record(0x0C, &bad)
                .unwrap_err()
                .contains("runs past its end")
        );
        let mut bad = body.clone();
        bad[11] = 200; // the first key's length, inside the map
        assert!(check_record(0x0C, &bad).is_err());
        for cut in 0..body.len() {
            assert!(check_record(0x0C, &body[..cut]).is_err(), "cut {cut}");
        }
    }

    #[test]
    fn cut_off_inner_records_end_the_walk_with_an_error() {
        let rec = message_record(1, 5, b"xyz");
        for cut in 1..rec.len() {
            let items: Vec<_> = records(&rec[..cut]).collect();
            assert_eq!(items.len(), 1, "cut {cut}");
            assert!(items[0].is_err(), "cut {cut}");
        }
        assert!(Message::parse(&[0; 21]).is_err());
        assert!(Message::parse(&[0; 22]).is_ok());
    }
}
