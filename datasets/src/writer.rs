//! The recording writer: options builder, channels, frames, metadata, attachments, periodic
//! flush, idempotent `finish()`.
//!
//! Frames are encoded straight into the open chunk's records (see `mcap_write`); a full chunk
//! is compressed by compressor threads while the next one fills, and written in file order (or
//! compressed and written on the writing thread, with `compression_threads(0)`).
//!
//! Crash safety: every complete chunk is written to the file in order, and `flush()` closes the
//! current chunk and returns once it and everything before it are handed to the operating
//! system. The writer flushes whenever the flush interval (default 1 s) has passed since the
//! last flush, checked on every 64th write and on each [`RecordingWriter::tick`] (which a
//! writer fed slowly calls, as `acquire`'s logger does on every message and every 50 ms
//! timeout), so a process killed at any moment leaves every frame older than about one
//! interval in complete chunks.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::error::{DatasetError, IoContext, Result, create_output};
use crate::events::{
    EVENT_MESSAGE_ENCODING, EVENT_SCHEMA, EVENT_SCHEMA_ENCODING, EVENT_SCHEMA_NAME, EVENTS_TOPIC, Event,
};
use crate::layout::{ChannelLayout, MESSAGE_ENCODING, SCHEMA_ENCODING};
use crate::mcap_write::{
    self, AttachmentInfo, ChannelRecord, Codec, FileSink, OpenChunk, Pipeline, RecordKind, SchemaRecord,
};
use crate::meta::{self, MetadataRecord};

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    Zstd,
    Lz4,
    None,
}

/// How to write a recording; consumed by [`WriterOptions::create`].
#[derive(Debug, Clone)]
pub struct WriterOptions {
    chunk_size: u64,
    compression: Compression,
    compression_level: u32,
    compression_threads: u32,
    flush_interval: Option<Duration>,
    overwrite: bool,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            chunk_size: 1 << 20,
            compression: Compression::Zstd,
            compression_level: 1,
            compression_threads: 2,
            flush_interval: Some(Duration::from_secs(1)),
            overwrite: false,
        }
    }
}

impl WriterOptions {
    pub fn new() -> Self {
        Self::default()
    }
    /// Target uncompressed chunk size in bytes (default 1 MiB).
    pub fn chunk_size(mut self, bytes: u64) -> Self {
        self.chunk_size = bytes;
        self
    }
    pub fn compression(mut self, compression: Compression) -> Self {
        self.compression = compression;
        self
    }
    /// Compressor level (default 1: for zstd the fastest, and on rig data also the smallest;
    /// see docs/BENCHMARKS.md).
    pub fn compression_level(mut self, level: u32) -> Self {
        self.compression_level = level;
        self
    }
    /// Where chunks are compressed and written: 0 on the writing thread; 1 on one thread of the
    /// writer's own, which compresses and writes chunk N while the writing thread fills chunk
    /// N+1; n > 1 on n compressor threads, and one more thread writes their chunks in file
    /// order (default 2: zstd level 1 on one thread is slower than the writing thread). The
    /// queues are bounded: memory stays at about 2n + 3 chunks.
    pub fn compression_threads(mut self, threads: u32) -> Self {
        self.compression_threads = threads;
        self
    }
    /// Close the current chunk when this much wall time has passed since the last flush;
    /// `None` flushes only when a chunk is full (for derived files that can be made again).
    pub fn flush_interval(mut self, interval: Option<Duration>) -> Self {
        self.flush_interval = interval;
        self
    }
    /// Replace an existing file instead of refusing.
    pub fn overwrite(mut self, overwrite: bool) -> Self {
        self.overwrite = overwrite;
        self
    }

    /// Creates the file (and its folder, if missing) and the writer.
    pub fn create(self, path: impl AsRef<Path>) -> Result<RecordingWriter> {
        let path = path.as_ref().to_path_buf();
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).at(parent)?;
        }
        if self.chunk_size == 0 {
            return Err(DatasetError::BadSetting {
                name: "chunk_size",
                reason: "must be > 0".into(),
            });
        }
        let codec =
            match self.compression {
                Compression::Zstd => Codec::Zstd(i32::try_from(self.compression_level).map_err(|_| {
                    DatasetError::BadSetting {
                        name: "compression_level",
                        reason: format!("{} is not a zstd level", self.compression_level),
                    }
                })?),
                Compression::Lz4 => Codec::Lz4(self.compression_level),
                Compression::None => Codec::None,
            };
        let file = create_output(&path, self.overwrite)?;
        let header = mcap_write::header("ros2", concat!("gyrorig-datasets ", env!("CARGO_PKG_VERSION")));
        let pipeline = FileSink::new(file, codec, &header)
            .and_then(|sink| Pipeline::new(sink, self.compression_threads))
            .at(&path)?;
        Ok(RecordingWriter {
            path,
            pipeline,
            finished: false,
            failed: None,
            channels: Vec::new(),
            schemas: Vec::new(),
            mcap_channels: Vec::new(),
            message_counts: Vec::new(),
            bounds: None,
            chunk: OpenChunk::default(),
            chunk_size: usize::try_from(self.chunk_size).unwrap_or(usize::MAX),
            buf: Vec::new(),
            flush_interval: self.flush_interval,
            last_flush: Instant::now(),
            unflushed: false,
            frames_written: 0,
            events: None,
        })
    }
}

/// A channel added to a [`RecordingWriter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ChannelId(usize);

/// One sample frame to write.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// Device sample counter.
    pub seq: u64,
    /// Device sample time on the device clock [s].
    pub device_time_s: f64,
    /// Host receive time, ns since the Unix epoch: the MCAP `log_time`.
    pub log_time_ns: u64,
    /// Device sample time mapped to the host clock, ns since the Unix epoch: `publish_time`.
    pub publish_time_ns: u64,
    /// One value per field of the channel, SI units.
    pub values: &'a [f64],
}

/// What a finished writer wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WriteSummary {
    pub path: PathBuf,
    pub frames: u64,
}

/// Writes one recording. Writes after `finish()` or after a failed write are refused.
pub struct RecordingWriter {
    path: PathBuf,
    pipeline: Pipeline,
    finished: bool,
    failed: Option<String>,
    /// Per [`ChannelId`]: its MCAP channel id and layout.
    channels: Vec<(u16, ChannelLayout)>,
    schemas: Vec<SchemaRecord>,
    /// The MCAP channels, ids 1, 2, ... in order.
    mcap_channels: Vec<ChannelRecord>,
    /// Messages per MCAP channel, in the order of `mcap_channels`.
    message_counts: Vec<u64>,
    /// Log time bounds of every message written.
    bounds: Option<(u64, u64)>,
    chunk: OpenChunk,
    chunk_size: usize,
    buf: Vec<u8>,
    flush_interval: Option<Duration>,
    last_flush: Instant,
    unflushed: bool,
    frames_written: u64,
    /// The `/events` channel's MCAP id once an event was written, and the events written.
    events: Option<(u16, u32)>,
}

impl std::fmt::Debug for RecordingWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingWriter")
            .field("path", &self.path)
            .field("frames_written", &self.frames_written)
            .field("finished", &self.finished)
            .finish_non_exhaustive()
    }
}

impl RecordingWriter {
    /// Default options.
    pub fn options() -> WriterOptions {
        WriterOptions::new()
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn frames_written(&self) -> u64 {
        self.frames_written
    }

    /// The layout of an added channel.
    pub fn layout(&self, channel: ChannelId) -> Option<&ChannelLayout> {
        self.channels.get(channel.0).map(|(_, l)| l)
    }

    /// Refuses a write after a failure or after `finish()`; surfaces a failure of the
    /// compressor thread (which poisons the writer).
    fn ready(&mut self) -> Result<()> {
        if let Some(first_error) = &self.failed {
            return Err(DatasetError::WriterFailed {
                first_error: first_error.clone(),
            });
        }
        if self.finished {
            return Err(DatasetError::WriterFinished);
        }
        let checked = self.pipeline.check();
        self.poison_on(checked)
    }

    /// A failed write poisons the writer: it is returned, and said in every later refusal.
    fn poison_on<T>(&mut self, result: std::io::Result<T>) -> Result<T> {
        let result = result.at(&self.path);
        if let Err(e) = &result {
            self.failed = Some(crate::error_line(e));
        }
        result
    }

    /// Hands the open chunk, if it holds any record, to the pipeline.
    fn close_chunk(&mut self) -> Result<()> {
        if self.chunk.is_empty() {
            return Ok(());
        }
        let submitted = self.pipeline.submit_chunk(&mut self.chunk);
        self.poison_on(submitted)
    }

    /// Adds a channel (its schema, and its units as channel metadata). A channel equal to one
    /// added before (topic, schema and units) is written once; both ids write to it.
    pub fn add_channel(&mut self, layout: &ChannelLayout) -> Result<ChannelId> {
        self.ready()?;
        let schema = SchemaRecord {
            id: 0,
            name: layout.schema_name.clone(),
            encoding: SCHEMA_ENCODING.to_owned(),
            data: layout.schema_text().into_bytes(),
        };
        let schema_id = match self
            .schemas
            .iter()
            .find(|s| (&s.name, &s.encoding, &s.data) == (&schema.name, &schema.encoding, &schema.data))
        {
            Some(s) => s.id,
            None => {
                let id = next_id(self.schemas.len(), mcap::McapError::TooManySchemas).at(&self.path)?;
                let schema = SchemaRecord { id, ..schema };
                self.chunk.push_schema(&schema);
                self.schemas.push(schema);
                id
            }
        };
        let channel = ChannelRecord {
            id: 0,
            schema_id,
            topic: layout.topic.clone(),
            message_encoding: MESSAGE_ENCODING.to_owned(),
            metadata: layout.channel_metadata(),
        };
        let same = |c: &&ChannelRecord| {
            (c.schema_id, &c.topic, &c.message_encoding, &c.metadata)
                == (
                    channel.schema_id,
                    &channel.topic,
                    &channel.message_encoding,
                    &channel.metadata,
                )
        };
        let id = match self.mcap_channels.iter().find(same) {
            Some(c) => c.id,
            None => {
                let id = next_id(self.mcap_channels.len(), mcap::McapError::TooManyChannels).at(&self.path)?;
                let channel = ChannelRecord { id, ..channel };
                self.chunk.push_channel(&channel);
                self.mcap_channels.push(channel);
                self.message_counts.push(0);
                id
            }
        };
        self.channels.push((id, layout.clone()));
        Ok(ChannelId(self.channels.len() - 1))
    }

    /// Writes one frame to a channel.
    pub fn write_frame(&mut self, channel: ChannelId, frame: &Frame<'_>) -> Result<()> {
        let Some((mcap_id, layout)) = self.channels.get(channel.0) else {
            return Err(DatasetError::UnknownChannelId { id: channel.0 as u16 });
        };
        let mcap_id = *mcap_id;
        layout.encode(frame.seq, frame.device_time_s, frame.values, &mut self.buf)?;
        self.ready()?;
        // As the mcap crate does: a chunk closes before the first record past its target size.
        if self.chunk.len() > self.chunk_size {
            self.close_chunk()?;
        }
        let log_time = frame.log_time_ns;
        self.chunk.push_message(
            mcap_id,
            frame.seq as u32,
            log_time,
            frame.publish_time_ns,
            &self.buf,
        );
        self.message_counts[usize::from(mcap_id) - 1] += 1;
        self.bounds = Some(match self.bounds {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        self.frames_written += 1;
        self.unflushed = true;
        // The clock is read every 64th frame (a clock read cost an eighth of writing a frame):
        // at 1 kHz, a flush comes at most 64 ms after its interval.
        if self.frames_written % 64 == 0 {
            self.tick()
        } else {
            Ok(())
        }
    }

    /// Writes one event on the `/events` channel (added with the first event), in the open
    /// chunk beside the frames: it is as safe from a crash as the frames around it.
    pub fn write_event(&mut self, event: &Event) -> Result<()> {
        self.ready()?;
        let (mcap_id, n) = match self.events {
            Some(e) => e,
            None => {
                let id = next_id(self.schemas.len(), mcap::McapError::TooManySchemas).at(&self.path)?;
                let schema = SchemaRecord {
                    id,
                    name: EVENT_SCHEMA_NAME.to_owned(),
                    encoding: EVENT_SCHEMA_ENCODING.to_owned(),
                    data: EVENT_SCHEMA.as_bytes().to_vec(),
                };
                self.chunk.push_schema(&schema);
                self.schemas.push(schema);
                let cid =
                    next_id(self.mcap_channels.len(), mcap::McapError::TooManyChannels).at(&self.path)?;
                let channel = ChannelRecord {
                    id: cid,
                    schema_id: id,
                    topic: EVENTS_TOPIC.to_owned(),
                    message_encoding: EVENT_MESSAGE_ENCODING.to_owned(),
                    metadata: BTreeMap::new(),
                };
                self.chunk.push_channel(&channel);
                self.mcap_channels.push(channel);
                self.message_counts.push(0);
                (cid, 0)
            }
        };
        if self.chunk.len() > self.chunk_size {
            self.close_chunk()?;
        }
        let t = event.time_ns;
        self.chunk.push_message(mcap_id, n, t, t, &event.to_json());
        self.message_counts[usize::from(mcap_id) - 1] += 1;
        self.bounds = Some(match self.bounds {
            None => (t, t),
            Some((a, b)) => (a.min(t), b.max(t)),
        });
        self.events = Some((mcap_id, n.wrapping_add(1)));
        self.unflushed = true;
        self.tick()
    }

    /// Flushes if the flush interval has passed; call it when no frames arrive for a while.
    pub fn tick(&mut self) -> Result<()> {
        if let Some(interval) = self.flush_interval {
            if self.unflushed && self.last_flush.elapsed() >= interval {
                self.flush()?;
            }
        }
        Ok(())
    }

    /// Closes the current chunk and returns once it and everything written before it are
    /// handed to the operating system (waiting for the compressor thread).
    pub fn flush(&mut self) -> Result<()> {
        self.ready()?;
        self.close_chunk()?;
        let flushed = self.pipeline.flush();
        self.poison_on(flushed)?;
        self.last_flush = Instant::now();
        self.unflushed = false;
        Ok(())
    }

    /// Writes a record outside chunks (closing the open chunk first, as the mcap crate does).
    fn write_indexed(&mut self, bytes: Vec<u8>, kind: RecordKind) -> Result<()> {
        self.ready()?;
        self.close_chunk()?;
        let submitted = self.pipeline.submit_record(bytes, kind);
        self.poison_on(submitted)
    }

    /// Writes a typed metadata record.
    pub fn write_metadata<T: MetadataRecord>(&mut self, record: &T) -> Result<()> {
        let map: BTreeMap<String, String> = meta::to_map(record)?;
        let bytes = mcap_write::metadata(T::NAME, &map);
        self.write_indexed(bytes, RecordKind::Metadata(T::NAME.to_owned()))
    }

    /// Attaches a file's bytes (rig configuration, model parameters).
    pub fn attach(&mut self, name: &str, media_type: &str, data: &[u8], time_ns: u64) -> Result<()> {
        let info = AttachmentInfo {
            log_time: time_ns,
            create_time: time_ns,
            name: name.to_owned(),
            media_type: media_type.to_owned(),
            data_size: data.len() as u64,
        };
        let bytes = mcap_write::attachment(&info, data);
        self.write_indexed(bytes, RecordKind::Attachment(info))
    }

    /// Writes the summary and closes the file. Idempotent: later calls return the same summary.
    pub fn finish(&mut self) -> Result<WriteSummary> {
        if !self.finished {
            self.ready()?;
            self.close_chunk()?;
            self.finished = true;
            let summary = mcap_write::Summary {
                schemas: &self.schemas,
                channels: &self.mcap_channels,
                message_counts: &self.message_counts,
                bounds: self.bounds,
            };
            let finished = self.pipeline.finish(&summary);
            self.poison_on(finished)?;
        } else if let Some(first_error) = &self.failed {
            return Err(DatasetError::WriterFailed {
                first_error: first_error.clone(),
            });
        }
        Ok(WriteSummary {
            path: self.path.clone(),
            frames: self.frames_written,
        })
    }
}

/// The id after `count` ids handed out from 1, or `full` when u16 has none left.
fn next_id(count: usize, full: mcap::McapError) -> std::result::Result<u16, mcap::McapError> {
    u16::try_from(count + 1).map_err(|_| full)
}

impl Drop for RecordingWriter {
    fn drop(&mut self) {
        // The fallback for a writer that was not finished: an error here has nowhere to go.
        if !self.finished && self.failed.is_none() {
            let _ = self.finish();
        }
    }
}
