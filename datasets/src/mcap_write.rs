//! The MCAP records the recording writer emits, and the pipeline that compresses and writes
//! chunks (MCAP spec, <https://mcap.dev/spec>).
//!
//! The writing thread appends message records straight into the uncompressed records of the
//! open chunk ([`OpenChunk`]) and keeps its message index. A full chunk goes to a [`Pipeline`]:
//! either compressed and written on the writing thread, or handed to one compressor thread
//! that writes the Chunk and its MessageIndex records in file order while the writing thread
//! fills the next chunk. The hand-over channel holds one chunk, so at most three chunk buffers
//! exist (filling, queued, compressing); used buffers come back to be filled again.
//!
//! The compressor thread owns the file. It stops at its first I/O error, raises a flag the
//! writing thread reads on every call, and hands the error back when it is joined.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;

/// The MCAP magic that opens and closes every file.
pub(crate) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const ATTACHMENT: u8 = 0x09;
    pub const ATTACHMENT_INDEX: u8 = 0x0A;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

/// Bytes of a message record before its data: opcode, length, channel id, sequence, log and
/// publish time.
const MESSAGE_HEADER_BYTES: usize = 1 + 8 + 2 + 4 + 8 + 8;

/// Little-endian field writers for record bodies.
trait Put {
    fn u16(&mut self, v: u16);
    fn u32(&mut self, v: u32);
    fn u64(&mut self, v: u64);
    /// A string or byte string with a u32 length prefix.
    fn str(&mut self, s: &[u8]);
    /// A map of strings: its byte length (u32), then each key and value.
    fn str_map<'a>(&mut self, map: impl IntoIterator<Item = (&'a String, &'a String)>);
}

impl Put for Vec<u8> {
    fn u16(&mut self, v: u16) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn str(&mut self, s: &[u8]) {
        self.u32(s.len() as u32);
        self.extend_from_slice(s);
    }
    fn str_map<'a>(&mut self, map: impl IntoIterator<Item = (&'a String, &'a String)>) {
        let at = self.len();
        self.u32(0);
        for (k, v) in map {
            self.str(k.as_bytes());
            self.str(v.as_bytes());
        }
        let len = (self.len() - at - 4) as u32;
        self[at..at + 4].copy_from_slice(&len.to_le_bytes());
    }
}

/// Appends one record (opcode, u64 length, body) to `out`.
fn record(out: &mut Vec<u8>, op: u8, body: impl FnOnce(&mut Vec<u8>)) {
    out.push(op);
    let at = out.len();
    out.u64(0);
    body(out);
    let len = (out.len() - at - 8) as u64;
    out[at..at + 8].copy_from_slice(&len.to_le_bytes());
}

/// The Header record.
pub(crate) fn header(profile: &str, library: &str) -> Vec<u8> {
    let mut out = Vec::new();
    record(&mut out, op::HEADER, |b| {
        b.str(profile.as_bytes());
        b.str(library.as_bytes());
    });
    out
}

/// A schema as the writer keeps it for the summary.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct SchemaRecord {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

impl SchemaRecord {
    fn write(&self, out: &mut Vec<u8>) {
        record(out, op::SCHEMA, |b| {
            b.u16(self.id);
            b.str(self.name.as_bytes());
            b.str(self.encoding.as_bytes());
            b.str(&self.data);
        });
    }
}

/// A channel as the writer keeps it for the summary.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct ChannelRecord {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub metadata: std::collections::BTreeMap<String, String>,
}

impl ChannelRecord {
    fn write(&self, out: &mut Vec<u8>) {
        record(out, op::CHANNEL, |b| {
            b.u16(self.id);
            b.u16(self.schema_id);
            b.str(self.topic.as_bytes());
            b.str(self.message_encoding.as_bytes());
            b.str_map(&self.metadata);
        });
    }
}

/// A Metadata record.
pub(crate) fn metadata(name: &str, map: &std::collections::BTreeMap<String, String>) -> Vec<u8> {
    let mut out = Vec::new();
    record(&mut out, op::METADATA, |b| {
        b.str(name.as_bytes());
        b.str_map(map);
    });
    out
}

/// What the summary needs to know of an attachment.
#[derive(Debug, Clone)]
pub(crate) struct AttachmentInfo {
    pub log_time: u64,
    pub create_time: u64,
    pub name: String,
    pub media_type: String,
    pub data_size: u64,
}

/// An Attachment record, its CRC over every field before it.
pub(crate) fn attachment(info: &AttachmentInfo, data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len() + 64);
    record(&mut out, op::ATTACHMENT, |b| {
        let start = b.len();
        b.u64(info.log_time);
        b.u64(info.create_time);
        b.str(info.name.as_bytes());
        b.str(info.media_type.as_bytes());
        b.u64(data.len() as u64);
        b.extend_from_slice(data);
        let crc = crc32fast::hash(&b[start..]);
        b.u32(crc);
    });
    out
}

/// The chunk being filled: its uncompressed records and, per channel, the message index.
#[derive(Debug, Default)]
pub(crate) struct OpenChunk {
    records: Vec<u8>,
    /// Index `i` holds channel id `i + 1`: (log time, offset in `records`) of each message.
    index: Vec<Vec<(u64, u64)>>,
    /// Log time bounds of the messages, `None` before the first.
    bounds: Option<(u64, u64)>,
    /// The compressed records, once compressed (the buffer travels and is reused with the chunk).
    packed: Vec<u8>,
}

impl OpenChunk {
    /// Uncompressed bytes of records so far.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    /// Empties the chunk, keeping its buffers.
    fn clear(&mut self) {
        self.records.clear();
        self.index.iter_mut().for_each(Vec::clear);
        self.bounds = None;
    }

    pub fn push_schema(&mut self, schema: &SchemaRecord) {
        schema.write(&mut self.records);
    }

    pub fn push_channel(&mut self, channel: &ChannelRecord) {
        channel.write(&mut self.records);
    }

    /// Appends a Message record and indexes it. `channel_id` is at least 1.
    pub fn push_message(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) {
        let offset = self.records.len() as u64;
        let mut head = [0u8; MESSAGE_HEADER_BYTES];
        head[0] = op::MESSAGE;
        head[1..9].copy_from_slice(&((MESSAGE_HEADER_BYTES - 9 + data.len()) as u64).to_le_bytes());
        head[9..11].copy_from_slice(&channel_id.to_le_bytes());
        head[11..15].copy_from_slice(&sequence.to_le_bytes());
        head[15..23].copy_from_slice(&log_time.to_le_bytes());
        head[23..31].copy_from_slice(&publish_time.to_le_bytes());
        self.records.extend_from_slice(&head);
        self.records.extend_from_slice(data);
        let slot = usize::from(channel_id).saturating_sub(1);
        if self.index.len() <= slot {
            self.index.resize_with(slot + 1, Vec::new);
        }
        self.index[slot].push((log_time, offset));
        self.bounds = Some(match self.bounds {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
    }
}

/// Chunk compression as the pipeline applies it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Codec {
    Zstd(i32),
    Lz4(u32),
    None,
}

impl Codec {
    fn name(self) -> &'static str {
        match self {
            Codec::Zstd(_) => "zstd",
            Codec::Lz4(_) => "lz4",
            Codec::None => "",
        }
    }
}

/// Compresses chunks, with its compression context kept from chunk to chunk.
struct Compressor {
    codec: Codec,
    zstd: Option<zstd::bulk::Compressor<'static>>,
}

impl Compressor {
    fn new(codec: Codec) -> std::io::Result<Self> {
        let zstd = match codec {
            Codec::Zstd(level) => Some(zstd::bulk::Compressor::new(level)?),
            _ => None,
        };
        Ok(Self { codec, zstd })
    }

    /// Compresses the chunk's records into its `packed` buffer (nothing for [`Codec::None`]);
    /// returns the CRC of the uncompressed records.
    fn compress(&mut self, chunk: &mut OpenChunk) -> std::io::Result<u32> {
        let records = &chunk.records;
        let crc = crc32fast::hash(records);
        let mut packed = std::mem::take(&mut chunk.packed);
        packed.clear();
        match (self.codec, &mut self.zstd) {
            (Codec::Zstd(_), Some(z)) => {
                packed.reserve(zstd::zstd_safe::compress_bound(records.len()));
                let done = z.compress_to_buffer(records.as_slice(), &mut packed);
                chunk.packed = packed;
                done?;
            }
            (Codec::Lz4(level), _) => {
                let mut encoder = lz4::EncoderBuilder::new()
                    .level(level)
                    .block_checksum(lz4::liblz4::BlockChecksum::NoBlockChecksum)
                    .build(packed)?;
                encoder.write_all(records)?;
                let (out, result) = encoder.finish();
                chunk.packed = out;
                result?;
            }
            _ => chunk.packed = packed,
        }
        Ok(crc)
    }
}

/// A ChunkIndex record's fields.
#[derive(Debug, Clone)]
struct ChunkIndex {
    start: u64,
    end: u64,
    offset: u64,
    length: u64,
    message_index_offsets: Vec<(u16, u64)>,
    message_index_length: u64,
    compressed_size: u64,
    uncompressed_size: u64,
}

/// The file and everything the summary needs from the data section: owned by whichever
/// thread writes the file.
pub(crate) struct FileSink {
    file: BufWriter<File>,
    /// Bytes written so far: the offset of the next record.
    pos: u64,
    /// CRC of the data section so far (magic included, as the spec and the mcap crate have it).
    crc: crc32fast::Hasher,
    codec: Codec,
    compressor: Compressor,
    index_buf: Vec<u8>,
    chunk_indexes: Vec<ChunkIndex>,
    metadata_indexes: Vec<(u64, u64, String)>,
    attachment_indexes: Vec<(u64, u64, AttachmentInfo)>,
}

/// What a record outside chunks is, for the summary's indexes.
pub(crate) enum RecordKind {
    Metadata(String),
    Attachment(AttachmentInfo),
}

impl FileSink {
    /// Writes the magic and the header record.
    pub fn new(file: File, codec: Codec, header: &[u8]) -> std::io::Result<Self> {
        let mut sink = Self {
            file: BufWriter::with_capacity(1 << 16, file),
            pos: 0,
            crc: crc32fast::Hasher::new(),
            codec,
            compressor: Compressor::new(codec)?,
            index_buf: Vec::new(),
            chunk_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
            attachment_indexes: Vec::new(),
        };
        sink.put(MAGIC)?;
        sink.put(header)?;
        Ok(sink)
    }

    fn put(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.file.write_all(bytes)?;
        self.crc.update(bytes);
        self.pos += bytes.len() as u64;
        Ok(())
    }

    /// Compresses and writes a chunk and its message indexes; the chunk is emptied.
    fn write_chunk(&mut self, chunk: &mut OpenChunk) -> std::io::Result<()> {
        let crc = self.compressor.compress(chunk)?;
        self.write_packed(chunk, crc)
    }

    /// Writes a chunk compressed by [`Compressor::compress`] (`uncompressed_crc` its CRC) and
    /// its message indexes; the chunk is emptied.
    fn write_packed(&mut self, chunk: &mut OpenChunk, uncompressed_crc: u32) -> std::io::Result<()> {
        let records = &chunk.records;
        let data: &[u8] = if self.codec == Codec::None {
            records
        } else {
            &chunk.packed
        };
        let name = self.codec.name();
        let (start, end) = chunk.bounds.unwrap_or((0, 0));
        let offset = self.pos;
        let mut head = Vec::with_capacity(64);
        head.push(op::CHUNK);
        let body_len = 8 + 8 + 8 + 4 + 4 + name.len() + 8 + data.len();
        head.u64(body_len as u64);
        head.u64(start);
        head.u64(end);
        head.u64(records.len() as u64);
        head.u32(uncompressed_crc);
        head.str(name.as_bytes());
        head.u64(data.len() as u64);
        let (compressed_size, uncompressed_size) = (data.len() as u64, records.len() as u64);
        let length = (head.len() + data.len()) as u64;
        self.put(&head)?;
        // Not `put`: `data` borrows the chunk, `put` all of self.
        self.file.write_all(data)?;
        self.crc.update(data);
        self.pos += data.len() as u64;

        let mut index_buf = std::mem::take(&mut self.index_buf);
        index_buf.clear();
        let index_start = self.pos;
        let mut message_index_offsets = Vec::new();
        for (slot, entries) in chunk.index.iter().enumerate() {
            if entries.is_empty() {
                continue;
            }
            let channel_id = (slot + 1) as u16;
            message_index_offsets.push((channel_id, index_start + index_buf.len() as u64));
            record(&mut index_buf, op::MESSAGE_INDEX, |b| {
                b.u16(channel_id);
                b.u32((entries.len() * 16) as u32);
                for &(t, o) in entries {
                    b.u64(t);
                    b.u64(o);
                }
            });
        }
        let written = self.put(&index_buf);
        let message_index_length = index_buf.len() as u64;
        self.index_buf = index_buf;
        written?;
        self.chunk_indexes.push(ChunkIndex {
            start,
            end,
            offset,
            length,
            message_index_offsets,
            message_index_length,
            compressed_size,
            uncompressed_size,
        });
        chunk.clear();
        Ok(())
    }

    /// Writes a Metadata or Attachment record and indexes it.
    fn write_indexed(&mut self, bytes: &[u8], kind: RecordKind) -> std::io::Result<()> {
        let offset = self.pos;
        self.put(bytes)?;
        let length = bytes.len() as u64;
        match kind {
            RecordKind::Metadata(name) => self.metadata_indexes.push((offset, length, name)),
            RecordKind::Attachment(info) => self.attachment_indexes.push((offset, length, info)),
        }
        Ok(())
    }

    /// Hands everything written so far to the operating system.
    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }

    /// DataEnd, the summary section, the footer and the closing magic; then the file is
    /// flushed and its data synced to the device.
    pub fn finish(mut self, summary: &Summary<'_>) -> std::io::Result<()> {
        let mut data_end = Vec::new();
        let data_crc = self.crc.clone().finalize();
        record(&mut data_end, op::DATA_END, |b| b.u32(data_crc));
        self.put(&data_end)?;

        let summary_start = self.pos;
        let mut out = Vec::new();
        let mut offsets: Vec<(u8, u64, u64)> = Vec::new();
        let mut group = |out: &mut Vec<u8>, opcode: u8, write: &mut dyn FnMut(&mut Vec<u8>)| {
            let start = out.len();
            write(out);
            if out.len() > start {
                offsets.push((opcode, summary_start + start as u64, (out.len() - start) as u64));
            }
        };
        group(&mut out, op::SCHEMA, &mut |out| {
            summary.schemas.iter().for_each(|s| s.write(out))
        });
        group(&mut out, op::CHANNEL, &mut |out| {
            summary.channels.iter().for_each(|c| c.write(out))
        });
        group(&mut out, op::STATISTICS, &mut |out| {
            record(out, op::STATISTICS, |b| {
                b.u64(summary.message_counts.iter().sum());
                b.u16(summary.schemas.len() as u16);
                b.u32(summary.channels.len() as u32);
                b.u32(self.attachment_indexes.len() as u32);
                b.u32(self.metadata_indexes.len() as u32);
                b.u32(self.chunk_indexes.len() as u32);
                let (start, end) = summary.bounds.unwrap_or((0, 0));
                b.u64(start);
                b.u64(end);
                let at = b.len();
                b.u32(0);
                for (channel, &n) in summary.channels.iter().zip(summary.message_counts) {
                    if n > 0 {
                        b.u16(channel.id);
                        b.u64(n);
                    }
                }
                let len = (b.len() - at - 4) as u32;
                b[at..at + 4].copy_from_slice(&len.to_le_bytes());
            })
        });
        group(&mut out, op::CHUNK_INDEX, &mut |out| {
            for c in &self.chunk_indexes {
                record(out, op::CHUNK_INDEX, |b| {
                    b.u64(c.start);
                    b.u64(c.end);
                    b.u64(c.offset);
                    b.u64(c.length);
                    b.u32((c.message_index_offsets.len() * 10) as u32);
                    for &(id, offset) in &c.message_index_offsets {
                        b.u16(id);
                        b.u64(offset);
                    }
                    b.u64(c.message_index_length);
                    b.str(self.codec.name().as_bytes());
                    b.u64(c.compressed_size);
                    b.u64(c.uncompressed_size);
                });
            }
        });
        group(&mut out, op::ATTACHMENT_INDEX, &mut |out| {
            for (offset, length, a) in &self.attachment_indexes {
                record(out, op::ATTACHMENT_INDEX, |b| {
                    b.u64(*offset);
                    b.u64(*length);
                    b.u64(a.log_time);
                    b.u64(a.create_time);
                    b.u64(a.data_size);
                    b.str(a.name.as_bytes());
                    b.str(a.media_type.as_bytes());
                });
            }
        });
        group(&mut out, op::METADATA_INDEX, &mut |out| {
            for (offset, length, name) in &self.metadata_indexes {
                record(out, op::METADATA_INDEX, |b| {
                    b.u64(*offset);
                    b.u64(*length);
                    b.str(name.as_bytes());
                });
            }
        });
        let summary_offset_start = summary_start + out.len() as u64;
        for (opcode, start, length) in offsets {
            record(&mut out, op::SUMMARY_OFFSET, |b| {
                b.push(opcode);
                b.u64(start);
                b.u64(length);
            });
        }
        // The footer's CRC covers the summary section and the footer up to the CRC itself.
        out.push(op::FOOTER);
        out.u64(8 + 8 + 4);
        out.u64(summary_start);
        out.u64(summary_offset_start);
        let summary_crc = crc32fast::hash(&out);
        out.u32(summary_crc);
        out.extend_from_slice(MAGIC);
        self.put(&out)?;
        self.file.flush()?;
        self.file.get_ref().sync_data()
    }

    fn run(&mut self, job: Job, recycle: Option<&mpsc::Sender<OpenChunk>>) -> std::io::Result<()> {
        match job {
            Job::Chunk(mut chunk) => {
                self.write_chunk(&mut chunk)?;
                if let Some(r) = recycle {
                    // The writer may be gone (a failed or dropped writer): nothing to recycle.
                    let _ = r.send(chunk);
                }
                Ok(())
            }
            Job::Packed(packed) => {
                let (mut chunk, crc) = packed
                    .recv()
                    .map_err(|_| std::io::Error::other("a chunk compressor thread stopped"))??;
                self.write_packed(&mut chunk, crc)?;
                if let Some(r) = recycle {
                    let _ = r.send(chunk);
                }
                Ok(())
            }
            Job::Record(bytes, kind) => self.write_indexed(&bytes, kind),
            Job::Flush => self.flush(),
        }
    }
}

/// What the summary section needs from the writing thread.
pub(crate) struct Summary<'a> {
    pub schemas: &'a [SchemaRecord],
    /// In id order, ids 1, 2, ...
    pub channels: &'a [ChannelRecord],
    /// Messages per channel, in the order of `channels`.
    pub message_counts: &'a [u64],
    pub bounds: Option<(u64, u64)>,
}

/// One unit of work for the file.
enum Job {
    /// A chunk for the file thread to compress and write.
    Chunk(OpenChunk),
    /// A chunk a pool thread compresses, to be written when it is done (in file order).
    Packed(mpsc::Receiver<std::io::Result<(OpenChunk, u32)>>),
    Record(Vec<u8>, RecordKind),
    Flush,
}

/// A chunk for a pool thread, and where to send it compressed.
type PoolJob = (OpenChunk, mpsc::SyncSender<std::io::Result<(OpenChunk, u32)>>);

struct Worker {
    jobs: mpsc::SyncSender<Job>,
    /// With more than one compressor: the queue of the compressor threads.
    pool: Option<mpsc::SyncSender<PoolJob>>,
    flushed: mpsc::Receiver<()>,
    recycled: mpsc::Receiver<OpenChunk>,
    failed: Arc<AtomicBool>,
    thread: JoinHandle<std::io::Result<FileSink>>,
}

/// Where chunks and records go: written on the calling thread, or by one compressor thread.
pub(crate) struct Pipeline {
    inner: Inner,
}

enum Inner {
    Inline(Box<FileSink>),
    Threaded(Worker),
    /// Finished, or failed: the error was handed out.
    Done,
}

impl Pipeline {
    /// `threads` 0: compress and write on the calling thread; 1: on one thread of its own;
    /// more: that many threads compress chunks and one more writes them in file order.
    pub fn new(sink: FileSink, threads: u32) -> std::io::Result<Self> {
        if threads == 0 {
            return Ok(Self {
                inner: Inner::Inline(Box::new(sink)),
            });
        }
        let pool = if threads > 1 {
            let (work, work_rx) = mpsc::sync_channel::<PoolJob>(threads as usize);
            let work_rx = Arc::new(std::sync::Mutex::new(work_rx));
            for _ in 0..threads {
                let mut compressor = Compressor::new(sink.codec)?;
                let work_rx = Arc::clone(&work_rx);
                std::thread::Builder::new()
                    .name("mcap-compress".into())
                    .spawn(move || {
                        loop {
                            let job = match work_rx.lock() {
                                Ok(rx) => rx.recv(),
                                Err(_) => return,
                            };
                            let Ok((mut chunk, done)) = job else { return };
                            let result = compressor.compress(&mut chunk).map(|crc| (chunk, crc));
                            // The file thread may have stopped: it says why itself.
                            let _ = done.send(result);
                        }
                    })?;
            }
            Some(work)
        } else {
            None
        };
        let (jobs, job_rx) = mpsc::sync_channel::<Job>(1);
        let (flush_tx, flushed) = mpsc::sync_channel::<()>(1);
        let (recycle_tx, recycled) = mpsc::channel::<OpenChunk>();
        let failed = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&failed);
        let thread = std::thread::Builder::new()
            .name("mcap-compressor".into())
            .spawn(move || {
                let mut sink = sink;
                for job in job_rx {
                    let flush = matches!(job, Job::Flush);
                    if let Err(e) = sink.run(job, Some(&recycle_tx)) {
                        flag.store(true, Ordering::Release);
                        return Err(e);
                    }
                    if flush && flush_tx.send(()).is_err() {
                        break;
                    }
                }
                Ok(sink)
            })?;
        Ok(Self {
            inner: Inner::Threaded(Worker {
                jobs,
                pool,
                flushed,
                recycled,
                failed,
                thread,
            }),
        })
    }

    /// The compressor thread's error, once it has stopped (joined here).
    fn stopped(&mut self) -> std::io::Error {
        match std::mem::replace(&mut self.inner, Inner::Done) {
            Inner::Threaded(w) => match w.thread.join() {
                Ok(Err(e)) => e,
                Ok(Ok(_)) | Err(_) => std::io::Error::other("the chunk compressor thread stopped"),
            },
            _ => std::io::Error::other("the chunk writer is closed"),
        }
    }

    /// An error of the compressor thread, if it has failed since the last call.
    pub fn check(&mut self) -> std::io::Result<()> {
        match &self.inner {
            Inner::Threaded(w) if w.failed.load(Ordering::Acquire) => Err(self.stopped()),
            _ => Ok(()),
        }
    }

    fn submit(&mut self, job: Job) -> std::io::Result<()> {
        match &mut self.inner {
            Inner::Inline(sink) => sink.run(job, None),
            Inner::Threaded(w) => {
                if w.jobs.send(job).is_err() {
                    return Err(self.stopped());
                }
                Ok(())
            }
            Inner::Done => Err(self.stopped()),
        }
    }

    /// Hands a filled chunk over and returns an empty one to fill (a recycled buffer when the
    /// compressor has one back).
    pub fn submit_chunk(&mut self, chunk: &mut OpenChunk) -> std::io::Result<()> {
        let (fresh, pool) = match &mut self.inner {
            Inner::Inline(sink) => return sink.write_chunk(chunk),
            Inner::Threaded(w) => (w.recycled.try_recv().unwrap_or_default(), w.pool.clone()),
            Inner::Done => return Err(self.stopped()),
        };
        let full = std::mem::replace(chunk, fresh);
        let Some(pool) = pool else {
            return self.submit(Job::Chunk(full));
        };
        let (done, packed) = mpsc::sync_channel(1);
        if pool.send((full, done)).is_err() {
            return Err(std::io::Error::other("the chunk compressor threads stopped"));
        }
        self.submit(Job::Packed(packed))
    }

    pub fn submit_record(&mut self, bytes: Vec<u8>, kind: RecordKind) -> std::io::Result<()> {
        self.submit(Job::Record(bytes, kind))
    }

    /// Returns once every chunk and record submitted before is written to the OS.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.submit(Job::Flush)?;
        if let Inner::Threaded(w) = &self.inner {
            if w.flushed.recv().is_err() {
                return Err(self.stopped());
            }
        }
        Ok(())
    }

    /// Waits for everything submitted and writes the summary on the calling thread.
    pub fn finish(&mut self, summary: &Summary<'_>) -> std::io::Result<()> {
        let sink = match std::mem::replace(&mut self.inner, Inner::Done) {
            Inner::Inline(sink) => *sink,
            Inner::Threaded(w) => {
                drop(w.jobs);
                match w.thread.join() {
                    Ok(result) => result?,
                    Err(_) => return Err(std::io::Error::other("the chunk compressor thread stopped")),
                }
            }
            Inner::Done => return Err(std::io::Error::other("the chunk writer is closed")),
        };
        sink.finish(summary)
    }
}
