//! The recording writer: options builder, channels, frames, metadata, attachments, periodic
//! flush, idempotent `finish()`.
//!
//! Crash safety: the MCAP writer streams each chunk to the file as it fills, and `flush()`
//! closes the current chunk. The writer flushes whenever the flush interval (default 1 s) has
//! passed since the last flush, on each write and on [`RecordingWriter::tick`], so a process
//! killed at any moment leaves every frame older than about one interval in complete chunks.

use std::borrow::Cow;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::error::{DatasetError, IoContext, Result, create_output};
use crate::layout::{ChannelLayout, MESSAGE_ENCODING, SCHEMA_ENCODING};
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
            compression_threads: 0,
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
    /// zstd worker threads (default 0: compression runs on the writing thread, which measured
    /// fastest, since every chunk ends a zstd frame and a worker cannot run ahead; an
    /// acquisition also leaves the other cores to the port reader and the dashboard).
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
        let file = create_output(&path, self.overwrite)?;
        let compression = match self.compression {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::None => None,
        };
        let mcap_writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("gyrorig-datasets ", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            .compression_level(self.compression_level)
            .compression_threads(self.compression_threads)
            .chunk_size(Some(self.chunk_size))
            .create(BufWriter::with_capacity(1 << 16, file))
            .at(&path)?;
        Ok(RecordingWriter {
            path,
            inner: Some(mcap_writer),
            failed: None,
            channels: Vec::new(),
            buf: Vec::new(),
            flush_interval: self.flush_interval,
            last_flush: Instant::now(),
            unflushed: false,
            frames_written: 0,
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
    inner: Option<mcap::Writer<BufWriter<File>>>,
    failed: Option<String>,
    channels: Vec<(u16, ChannelLayout)>,
    buf: Vec<u8>,
    flush_interval: Option<Duration>,
    last_flush: Instant,
    unflushed: bool,
    frames_written: u64,
}

impl std::fmt::Debug for RecordingWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingWriter")
            .field("path", &self.path)
            .field("frames_written", &self.frames_written)
            .field("finished", &self.inner.is_none())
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

    fn writer(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>> {
        if let Some(first_error) = &self.failed {
            return Err(DatasetError::WriterFailed {
                first_error: first_error.clone(),
            });
        }
        self.inner.as_mut().ok_or(DatasetError::WriterFinished)
    }

    /// Runs one MCAP operation; a failure poisons the writer.
    fn guarded<T>(
        &mut self,
        op: impl FnOnce(&mut mcap::Writer<BufWriter<File>>) -> mcap::McapResult<T>,
    ) -> Result<T> {
        let writer = self.writer()?;
        match op(writer) {
            Ok(v) => Ok(v),
            Err(e) => {
                let err = Err::<T, _>(e).at(&self.path);
                if let Err(e) = &err {
                    self.failed = Some(crate::error_line(e));
                }
                err
            }
        }
    }

    /// Adds a channel (its schema, and its units as channel metadata).
    pub fn add_channel(&mut self, layout: &ChannelLayout) -> Result<ChannelId> {
        let schema_text = layout.schema_text();
        let metadata = layout.channel_metadata();
        let id = self.guarded(|w| {
            let schema_id = w.add_schema(&layout.schema_name, SCHEMA_ENCODING, schema_text.as_bytes())?;
            w.add_channel(schema_id, &layout.topic, MESSAGE_ENCODING, &metadata)
        })?;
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
        let header = mcap::records::MessageHeader {
            channel_id: mcap_id,
            sequence: frame.seq as u32,
            log_time: frame.log_time_ns,
            publish_time: frame.publish_time_ns,
        };
        let buf = std::mem::take(&mut self.buf);
        let result = self.guarded(|w| w.write_to_known_channel(&header, &buf));
        self.buf = buf;
        result?;
        self.frames_written += 1;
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

    /// Closes the current chunk and hands everything to the operating system.
    pub fn flush(&mut self) -> Result<()> {
        self.guarded(|w| w.flush())?;
        self.last_flush = Instant::now();
        self.unflushed = false;
        Ok(())
    }

    /// Writes a typed metadata record.
    pub fn write_metadata<T: MetadataRecord>(&mut self, record: &T) -> Result<()> {
        let metadata = mcap::records::Metadata {
            name: T::NAME.to_owned(),
            metadata: meta::to_map(record)?,
        };
        self.guarded(|w| w.write_metadata(&metadata))
    }

    /// Attaches a file's bytes (rig configuration, model parameters).
    pub fn attach(&mut self, name: &str, media_type: &str, data: &[u8], time_ns: u64) -> Result<()> {
        let attachment = mcap::Attachment {
            log_time: time_ns,
            create_time: time_ns,
            name: name.to_owned(),
            media_type: media_type.to_owned(),
            data: Cow::Borrowed(data),
        };
        self.guarded(|w| w.attach(&attachment))
    }

    /// Writes the summary and closes the file. Idempotent: later calls return the same summary.
    pub fn finish(&mut self) -> Result<WriteSummary> {
        if let Some(mut writer) = self.inner.take() {
            if let Some(first_error) = &self.failed {
                return Err(DatasetError::WriterFailed {
                    first_error: first_error.clone(),
                });
            }
            let finished = writer.finish().at(&self.path);
            let flushed = finished.and_then(|_| {
                use std::io::Write;
                let mut file = writer.into_inner();
                file.flush().at(&self.path)?;
                file.get_ref().sync_data().at(&self.path)
            });
            if let Err(e) = &flushed {
                self.failed = Some(crate::error_line(e));
            }
            flushed?;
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

impl Drop for RecordingWriter {
    fn drop(&mut self) {
        // The fallback for a writer that was not finished: an error here has nowhere to go.
        if self.inner.is_some() && self.failed.is_none() {
            let _ = self.finish();
        }
    }
}
