//! Reading recordings: open (indexed through the summary, or by a linear scan when the file was
//! cut off), channels and metadata, streaming frames of one channel over a time range, columns.
//!
//! The file is memory-mapped; frames are decompressed one chunk at a time, so memory stays
//! bounded by the chunk size whatever the file size (the mapped pages are the page cache's).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mcap::records::{self, Record};

use crate::chunk::{self, Chunk, Message, OP_MESSAGE, OP_MESSAGE_INDEX};
use crate::error::{DatasetError, IoContext, Result};
use crate::events::{EVENT_MESSAGE_ENCODING, EVENTS_TOPIC, Event};
use crate::layout::{ChannelLayout, MESSAGE_ENCODING};
use crate::meta::{self, MetadataRecord};

/// MCAP magic and the opcodes this crate walks by hand (recovery shares them).
pub(crate) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
pub(crate) const OP_CHUNK: u8 = 0x06;
pub(crate) const OP_FOOTER: u8 = 0x02;
pub(crate) const OP_DATA_END: u8 = 0x0F;

/// A half-open range of host receive times (`log_time`), ns since the Unix epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TimeRange {
    pub start_ns: u64,
    pub end_ns: u64,
}

impl TimeRange {
    pub const ALL: TimeRange = TimeRange {
        start_ns: 0,
        end_ns: u64::MAX,
    };
    pub fn new(start_ns: u64, end_ns: u64) -> Self {
        Self { start_ns, end_ns }
    }
    pub fn contains(&self, t: u64) -> bool {
        self.start_ns <= t && t < self.end_ns
    }
    fn overlaps(&self, first: u64, last: u64) -> bool {
        first < self.end_ns && last >= self.start_ns
    }
}

/// One channel of a recording.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ChannelInfo {
    #[serde(skip)]
    mcap_id: u16,
    pub topic: String,
    pub layout: ChannelLayout,
    pub frames: u64,
}

/// An attachment (rig configuration, parameter file).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AttachmentData {
    pub name: String,
    pub media_type: String,
    pub log_time_ns: u64,
    pub data: Vec<u8>,
}

/// A complete chunk of the file.
#[derive(Debug, Clone, Copy)]
struct ChunkRef {
    offset: usize,
    end: usize,
    first_ns: u64,
    last_ns: u64,
    /// Position of the chunk's message index offsets in [`Recording::message_indexes`]
    /// (`usize::MAX` for a chunk found by the linear scan: no index).
    index: usize,
}

/// How complete the file is.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum Completeness {
    /// Summary and footer present.
    Complete,
    /// The file ends early (a crash or a copy cut short): frames are read up to the last
    /// complete chunk.
    Truncated { valid_bytes: u64 },
    /// A record in the middle is unreadable; frames are read up to it.
    Damaged { offset: u64, reason: String },
}

/// One frame as read from a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedFrame {
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    data: Vec<u8>,
}

impl RecordedFrame {
    fn view(&self) -> crate::layout::FrameView<'_> {
        crate::layout::FrameView::new_unchecked(&self.data)
    }
    /// Device sample counter.
    pub fn seq(&self) -> u64 {
        self.view().seq()
    }
    /// Device sample time [s].
    pub fn device_time_s(&self) -> f64 {
        self.view().device_time_s()
    }
    /// Value of field `index` of the channel's layout.
    pub fn value(&self, index: usize) -> f64 {
        self.view().value(index)
    }
    pub fn values(&self) -> Vec<f64> {
        self.view().values().collect()
    }
    /// The encoded CDR message, as stored.
    pub fn payload(&self) -> &[u8] {
        &self.data
    }
}

/// An open recording.
pub struct Recording {
    path: PathBuf,
    map: memmap2::Mmap,
    completeness: Completeness,
    channels: Vec<ChannelInfo>,
    chunks: Vec<ChunkRef>,
    /// Per chunk of the summary's chunk index: (channel id, file offset of the channel's message
    /// index record after the chunk). The message index gives each chunk's frame count, so
    /// that a full read can place every chunk's frames straight into their final columns.
    message_indexes: Vec<Vec<(u16, u64)>>,
    metadata: Vec<records::Metadata>,
    attachments: Vec<AttachmentData>,
    time_bounds: Option<(u64, u64)>,
    /// The `/events` channel's MCAP id and message count, if the run has events.
    events: Option<(u16, u64)>,
}

impl std::fmt::Debug for Recording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recording")
            .field("path", &self.path)
            .field("completeness", &self.completeness)
            .field("channels", &self.channels)
            .finish_non_exhaustive()
    }
}

impl Recording {
    /// Opens a recording: indexed if it has a summary, otherwise by a linear scan up to the
    /// last complete record.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = crate::error::open_input(&path)?;
        let len = file.metadata().at(&path)?.len();
        if len < MAGIC.len() as u64 {
            return Err(DatasetError::NotMcap { path });
        }
        // SAFETY: the map is read-only and private to this process. A file truncated by
        // another process while mapped would fault on access; recordings are only appended to
        // while being written, and readers of a live file read its complete prefix.
        #[allow(unsafe_code)]
        let map = unsafe { memmap2::Mmap::map(&file) }.at(&path)?;
        if &map[..MAGIC.len()] != MAGIC {
            return Err(DatasetError::NotMcap { path });
        }
        // The summary's records are checked before mcap's parser reads them (see
        // chunk::parse_record); a summary that fails the check is read as if it were absent.
        let summary_ok = summary_records_fit(&map);
        let summary = if summary_ok {
            mcap::Summary::read(&map)
        } else {
            Ok(None)
        };
        match summary {
            Ok(Some(summary)) if summary.stats.is_some() => Self::from_summary(path, map, &summary),
            _ => Self::scan(path, map),
        }
    }

    fn from_summary(path: PathBuf, map: memmap2::Mmap, summary: &mcap::Summary) -> Result<Self> {
        let counts = summary
            .stats
            .as_ref()
            .map(|s| s.channel_message_counts.clone())
            .unwrap_or_default();
        let mut channels = Vec::new();
        let mut ids: Vec<_> = summary.channels.keys().copied().collect();
        ids.sort_unstable();
        let mut events = None;
        for id in ids {
            let ch = &summary.channels[&id];
            let n = counts.get(&id).copied().unwrap_or(0);
            if is_events(ch) {
                events = Some((id, n));
                continue;
            }
            channels.push(channel_info(ch, n)?);
        }
        let mut chunks: Vec<ChunkRef> = summary
            .chunk_indexes
            .iter()
            .enumerate()
            .map(|(index, c)| ChunkRef {
                offset: c.chunk_start_offset as usize,
                end: (c.chunk_start_offset + c.chunk_length) as usize,
                first_ns: c.message_start_time,
                last_ns: c.message_end_time,
                index,
            })
            .collect();
        chunks.sort_by_key(|c| c.offset);
        let message_indexes = summary
            .chunk_indexes
            .iter()
            .map(|c| c.message_index_offsets.iter().map(|(&k, &v)| (k, v)).collect())
            .collect();
        let mut metadata = Vec::new();
        for index in &summary.metadata_indexes {
            check_indexed(&map, index.offset, index.length, &path)?;
            metadata.push(mcap::read::metadata(&map, index).at(&path)?);
        }
        let mut attachments = Vec::new();
        for index in &summary.attachment_indexes {
            check_indexed(&map, index.offset, index.length, &path)?;
            let a = mcap::read::attachment(&map, index).at(&path)?;
            attachments.push(AttachmentData {
                name: a.name,
                media_type: a.media_type,
                log_time_ns: a.log_time,
                data: a.data.into_owned(),
            });
        }
        let time_bounds = summary
            .stats
            .as_ref()
            .filter(|s| s.message_count > 0)
            .map(|s| (s.message_start_time, s.message_end_time));
        Ok(Self {
            path,
            map,
            completeness: Completeness::Complete,
            channels,
            chunks,
            message_indexes,
            metadata,
            attachments,
            time_bounds,
            events,
        })
    }

    /// Linear scan of a file without a usable summary: every complete record up to the first
    /// one that is cut off or unreadable.
    fn scan(path: PathBuf, map: memmap2::Mmap) -> Result<Self> {
        let mut schemas: BTreeMap<u16, std::sync::Arc<mcap::Schema<'static>>> = BTreeMap::new();
        let mut channels: Vec<ChannelInfo> = Vec::new();
        let mut chunks = Vec::new();
        let mut metadata = Vec::new();
        let mut attachments = Vec::new();
        let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
        let mut time_bounds: Option<(u64, u64)> = None;
        let mut events: Option<u16> = None;
        let mut completeness = None;
        let mut scratch = Vec::new();
        let mut add_record = |record: Record<'_>,
                              channels: &mut Vec<ChannelInfo>,
                              counts: &mut BTreeMap<u16, u64>,
                              time_bounds: &mut Option<(u64, u64)>|
         -> Result<()> {
            match record {
                Record::Schema { header, data } => {
                    schemas.insert(
                        header.id,
                        std::sync::Arc::new(mcap::Schema {
                            id: header.id,
                            name: header.name,
                            encoding: header.encoding,
                            data: std::borrow::Cow::Owned(data.into_owned()),
                        }),
                    );
                }
                Record::Channel(c)
                    if !channels.iter().any(|ch| ch.mcap_id == c.id) && events != Some(c.id) =>
                {
                    let channel = mcap::Channel {
                        id: c.id,
                        topic: c.topic,
                        schema: schemas.get(&c.schema_id).cloned(),
                        message_encoding: c.message_encoding,
                        metadata: c.metadata,
                    };
                    if is_events(&channel) {
                        events = Some(channel.id);
                    } else {
                        channels.push(channel_info(&channel, 0)?);
                    }
                }
                Record::Message { header, .. } => {
                    count_message(header.channel_id, header.log_time, counts, time_bounds)
                }
                _ => {}
            }
            Ok(())
        };
        let mut pos = MAGIC.len();
        while completeness.is_none() {
            let (op, body) = match record_at(&map, pos) {
                Some(record) => record,
                None => {
                    completeness = Some(Completeness::Truncated {
                        valid_bytes: pos as u64,
                    });
                    break;
                }
            };
            let record_end = body.end;
            if op == OP_FOOTER {
                // A footer without a usable summary: still every record before it is here.
                completeness = Some(Completeness::Complete);
                break;
            }
            let damaged = |reason: String| Completeness::Damaged {
                offset: pos as u64,
                reason,
            };
            match chunk::parse_record(op, &map[body.clone()]) {
                Ok(Record::Chunk { .. }) => {
                    // Only a chunk that decodes to the end (size and CRC checked) counts.
                    let decoded = Chunk::parse(&map[body.clone()]).and_then(|chunk| {
                        let out = chunk.decompress(&mut scratch)?;
                        let mut inner = Vec::new();
                        for r in chunk::records(&out) {
                            let (op, rec) = r?;
                            if op == OP_MESSAGE {
                                let m = Message::parse(rec)?;
                                inner.push(Inner::Message(m.channel_id, m.log_time));
                            } else {
                                let rec = chunk::parse_record(op, rec)?;
                                inner.push(Inner::Other(rec.into_owned()));
                            }
                        }
                        Ok((chunk.message_start_time, chunk.message_end_time, inner))
                    });
                    let (first, last, inner) = match decoded {
                        Ok(d) => d,
                        Err(reason) => {
                            completeness = Some(damaged(reason));
                            break;
                        }
                    };
                    for rec in inner {
                        match rec {
                            Inner::Message(channel, t) => {
                                count_message(channel, t, &mut counts, &mut time_bounds)
                            }
                            Inner::Other(rec) => {
                                add_record(rec, &mut channels, &mut counts, &mut time_bounds)?
                            }
                        }
                    }
                    chunks.push(ChunkRef {
                        offset: pos,
                        end: record_end,
                        first_ns: first,
                        last_ns: last,
                        index: usize::MAX,
                    });
                }
                Ok(Record::Metadata(m)) => metadata.push(m),
                Ok(Record::Attachment { header, data, .. }) => attachments.push(AttachmentData {
                    name: header.name,
                    media_type: header.media_type,
                    log_time_ns: header.log_time,
                    data: data.into_owned(),
                }),
                Ok(Record::DataEnd(_)) => {}
                Ok(other) => add_record(other, &mut channels, &mut counts, &mut time_bounds)?,
                Err(e) => {
                    completeness = Some(damaged(e.to_string()));
                    break;
                }
            }
            pos = record_end;
        }
        for ch in &mut channels {
            ch.frames = counts.get(&ch.mcap_id).copied().unwrap_or(0);
        }
        let events = events.map(|id| (id, counts.get(&id).copied().unwrap_or(0)));
        Ok(Self {
            path,
            map,
            completeness: completeness.unwrap_or(Completeness::Complete),
            channels,
            chunks,
            message_indexes: Vec::new(),
            metadata,
            attachments,
            time_bounds,
            events,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// File size in bytes.
    pub fn size_bytes(&self) -> u64 {
        self.map.len() as u64
    }

    pub fn completeness(&self) -> &Completeness {
        &self.completeness
    }

    /// One line that a command reading this recording must show when the file is not whole:
    /// cut off, damaged, or rebuilt by `recover` (whose `health` record says so). `None` for
    /// a complete recording that was never recovered.
    pub fn integrity_note(&self) -> Option<String> {
        let path = self.path.display();
        match &self.completeness {
            Completeness::Truncated { valid_bytes } => Some(format!(
                "{path}: TRUNCATED after {valid_bytes} bytes: only the frames up to its last complete chunk are read"
            )),
            Completeness::Damaged { offset, reason } => Some(format!(
                "{path}: DAMAGED at byte {offset} ({reason}): only the frames before it are read"
            )),
            Completeness::Complete => match self.metadata::<crate::meta::Health>() {
                Ok(Some(h)) if h.recovered => Some(format!(
                    "{path}: RECOVERED by `datasets recover`: {} frames known missing",
                    h.frames_missing
                )),
                _ => None,
            },
        }
    }

    pub fn channels(&self) -> &[ChannelInfo] {
        &self.channels
    }

    /// The channel on `topic`, or an error that lists the channels there are.
    pub fn channel(&self, topic: &str) -> Result<&ChannelInfo> {
        self.channels
            .iter()
            .find(|c| c.topic == topic)
            .ok_or_else(|| DatasetError::MissingChannel {
                path: self.path.clone(),
                topic: topic.to_owned(),
                available: if self.channels.is_empty() {
                    "none".to_owned()
                } else {
                    self.channels
                        .iter()
                        .map(|c| c.topic.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                },
            })
    }

    /// First and last `log_time` of any message, ns.
    pub fn time_bounds(&self) -> Option<(u64, u64)> {
        self.time_bounds
    }

    /// All metadata records, in file order.
    pub fn metadata_records(&self) -> impl Iterator<Item = (&str, &BTreeMap<String, String>)> {
        self.metadata.iter().map(|m| (m.name.as_str(), &m.metadata))
    }

    /// The last metadata record of type `T`, if any.
    pub fn metadata<T: MetadataRecord>(&self) -> Result<Option<T>> {
        self.metadata
            .iter()
            .rev()
            .find(|m| m.name == T::NAME)
            .map(|m| meta::from_map::<T>(&m.metadata))
            .transpose()
    }

    /// The last metadata record of type `T`, or an error naming the file.
    pub fn require_metadata<T: MetadataRecord>(&self) -> Result<T> {
        self.metadata::<T>()?
            .ok_or_else(|| DatasetError::MissingMetadata {
                path: self.path.clone(),
                record: T::NAME.to_owned(),
            })
    }

    pub fn attachments(&self) -> &[AttachmentData] {
        &self.attachments
    }

    /// The run's events (`/events`), in time order; none if it has none. With a message
    /// index, only the chunks that hold events are opened.
    pub fn events(&self) -> Result<Vec<Event>> {
        let Some((id, count)) = self.events else {
            return Ok(Vec::new());
        };
        let mut out = Vec::new();
        let mut scratch = Vec::new();
        for c in &self.chunks {
            if let Some(offsets) = self.message_indexes.get(c.index)
                && !offsets.is_empty()
                && !offsets.iter().any(|(i, _)| *i == id)
            {
                continue;
            }
            let damaged = |reason: String| DatasetError::Damaged {
                path: self.path.clone(),
                offset: c.offset as u64,
                reason,
            };
            let records = decode_chunk_at(&self.map, *c, &mut scratch).map_err(damaged)?;
            for r in chunk::records(&records) {
                let (op, body) = r.map_err(damaged)?;
                if op != OP_MESSAGE {
                    continue;
                }
                let m = Message::parse(body).map_err(damaged)?;
                if m.channel_id == id {
                    let what = format!("{}: event {}", self.path.display(), out.len() + 1);
                    out.push(Event::from_json(m.data, &what)?);
                }
            }
            chunk::recycle(records, &mut scratch);
        }
        if out.len() as u64 != count {
            return Err(DatasetError::CountMismatch {
                path: self.path.clone(),
                topic: EVENTS_TOPIC.to_owned(),
                summary: count,
                found: out.len() as u64,
            });
        }
        out.sort_by_key(|e| e.time_ns);
        Ok(out)
    }

    /// The chunks whose time span overlaps `range`, in file order.
    fn chunks_in(&self, range: TimeRange) -> Vec<ChunkRef> {
        self.chunks
            .iter()
            .filter(|c| range.overlaps(c.first_ns, c.last_ns))
            .copied()
            .collect()
    }

    /// Streams the frames of `topic` whose `log_time` is in `range`, in file order.
    pub fn frames(&self, topic: &str, range: TimeRange) -> Result<FrameIter<'_>> {
        let channel = self.channel(topic)?;
        let chunks = self.chunks_in(range).into_iter();
        Ok(FrameIter {
            recording: self,
            channel,
            range,
            chunks,
            current: None,
            chunk_offset: 0,
            scratch: Vec::new(),
            yielded: 0,
            failed: false,
        })
    }

    /// Reads the frames of `topic` in `range` into columns: the chunks are decompressed and
    /// decoded in parallel, straight into columns (for a full read of an indexed file, straight
    /// into their final place), in file order (the result does not depend on the number of
    /// threads). The first damaged chunk in file order is the error, as [`Recording::frames`]
    /// would meet it.
    pub fn read_columns(&self, topic: &str, range: TimeRange) -> Result<Columns> {
        let channel = self.channel(topic)?;
        if range == TimeRange::ALL
            && let Some(counts) = self.chunk_counts(channel)
            && let Some(cols) = self.read_placed(channel, &counts)?
        {
            return Ok(cols);
        }
        // The summary's count is only a hint (a damaged one asked for a capacity overflow,
        // found by the fuzz target): at most what the file could hold at a 16:1 compression
        // of its frames; beyond that the columns grow as the frames come.
        let n = if range == TimeRange::ALL {
            channel.frames.min(self.most_frames(channel)) as usize
        } else {
            0
        };
        let mut cols = Columns::with_capacity(&channel.layout, n);
        let mut batches = self.column_batches(topic, range)?;
        while let Some(parts) = batches.next_parts() {
            for part in parts? {
                cols.append(part);
            }
        }
        Ok(cols)
    }

    /// The most frames of `channel` the file could hold at a 16:1 compression of its records.
    fn most_frames(&self, channel: &ChannelInfo) -> u64 {
        let record_len = (9 + 22 + channel.layout.message_len()) as u64;
        (self.map.len() as u64).saturating_mul(16) / record_len
    }

    /// The frames of `channel` in each chunk, from the message index records after the chunks;
    /// `None` unless every chunk has a readable index and the counts add up to the summary's
    /// (then the caller reads without them).
    fn chunk_counts(&self, channel: &ChannelInfo) -> Option<Vec<usize>> {
        if channel.frames > self.most_frames(channel) {
            return None;
        }
        let mut counts = Vec::with_capacity(self.chunks.len());
        for c in &self.chunks {
            let offsets = self.message_indexes.get(c.index)?;
            let n = match offsets.iter().find(|(id, _)| *id == channel.mcap_id) {
                None => 0,
                Some(&(_, offset)) => {
                    let (op, body) = record_at(&self.map, usize::try_from(offset).ok()?)?;
                    let body = &self.map[body];
                    let id = u16::from_le_bytes(body.get(..2)?.try_into().ok()?);
                    let len = u32::from_le_bytes(body.get(2..6)?.try_into().ok()?) as usize;
                    if op != OP_MESSAGE_INDEX
                        || id != channel.mcap_id
                        || len % 16 != 0
                        || 6 + len > body.len()
                    {
                        return None;
                    }
                    len / 16
                }
            };
            counts.push(n);
        }
        (counts.iter().map(|&n| n as u64).sum::<u64>() == channel.frames).then_some(counts)
    }

    /// A full read with each chunk's frames decoded in parallel into their final place in the
    /// columns (no join). `Ok(None)` when a chunk holds another count of frames than its index
    /// says before any damaged chunk (the caller then reads without the counts, and meets the
    /// same errors).
    fn read_placed(&self, channel: &ChannelInfo, counts: &[usize]) -> Result<Option<Columns>> {
        use rayon::prelude::*;
        let n: usize = counts.iter().sum();
        let mut cols = Columns::zeroed(&channel.layout, n);
        let mut parts = cols.split_mut(counts);
        let results: Vec<Result<bool>> = self
            .chunks
            .par_iter()
            .zip(parts.par_iter_mut())
            .map_init(Vec::new, |scratch, (c, part)| {
                fill_chunk(&self.map, *c, channel, part, scratch, &self.path)
            })
            .collect();
        drop(parts);
        for r in results {
            if !r? {
                return Ok(None);
            }
        }
        Ok(Some(cols))
    }

    /// The frames of `topic` in `range` as a stream of column batches, a few chunks each
    /// (decoded in parallel, in file order): for a consumer that goes through a long recording
    /// in bounded memory. Concatenated, the batches are [`Recording::read_columns`]; a full
    /// read ends with the same check of the summary's frame count.
    pub fn column_batches(&self, topic: &str, range: TimeRange) -> Result<ColumnBatches<'_>> {
        let channel = self.channel(topic)?;
        let chunks = self.chunks_in(range);
        Ok(ColumnBatches {
            recording: self,
            channel,
            range,
            chunks,
            next: 0,
            per_batch: 2 * rayon::current_num_threads().max(1),
            found: 0,
            done: false,
        })
    }

    /// The frames found on a channel against the count in the summary: a damaged chunk index
    /// (an index record lost to a flipped opcode, say) must not silently drop frames.
    fn check_count(&self, channel: &ChannelInfo, found: u64) -> Result<()> {
        if found == channel.frames {
            return Ok(());
        }
        Err(DatasetError::CountMismatch {
            path: self.path.clone(),
            topic: channel.topic.clone(),
            summary: channel.frames,
            found,
        })
    }
}

/// Whether `ch` is a run's `/events` channel (JSON events, not frames).
pub(crate) fn is_events(ch: &mcap::Channel<'_>) -> bool {
    ch.topic == EVENTS_TOPIC && ch.message_encoding == EVENT_MESSAGE_ENCODING
}

pub(crate) fn channel_info(ch: &mcap::Channel<'_>, frames: u64) -> Result<ChannelInfo> {
    let unknown = |encoding: &str, reason: &str| DatasetError::UnknownSchema {
        topic: ch.topic.clone(),
        schema_name: ch.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
        encoding: encoding.to_owned(),
        reason: reason.to_owned(),
    };
    if ch.message_encoding != MESSAGE_ENCODING {
        return Err(unknown(&ch.message_encoding, "message encoding is not cdr"));
    }
    let Some(schema) = &ch.schema else {
        return Err(unknown("", "channel has no schema"));
    };
    let text =
        std::str::from_utf8(&schema.data).map_err(|_| unknown(&schema.encoding, "schema is not UTF-8"))?;
    let layout = ChannelLayout::from_schema(&ch.topic, &schema.name, &schema.encoding, text)?;
    Ok(ChannelInfo {
        mcap_id: ch.id,
        topic: ch.topic.clone(),
        layout,
        frames,
    })
}

/// The record an index points at fits its own lengths, and the index's length is the
/// record's (mcap's parser slices the file by the index's offset and length).
fn check_indexed(map: &[u8], offset: u64, length: u64, path: &Path) -> Result<()> {
    let damaged = |reason: String| DatasetError::Damaged {
        path: path.to_path_buf(),
        offset,
        reason,
    };
    let pos = usize::try_from(offset).map_err(|_| damaged("index offset beyond the file".into()))?;
    let (op, body) =
        record_at(map, pos).ok_or_else(|| damaged("index points past the end of the file".into()))?;
    if length != (body.end - pos) as u64 {
        return Err(damaged(format!(
            "index gives the record {length} bytes, the record has {}",
            body.end - pos
        )));
    }
    chunk::check_record(op, &map[body]).map_err(damaged)
}

/// Every record between the footer's summary start and the footer fits its own lengths.
pub(crate) fn summary_records_fit(map: &[u8]) -> bool {
    summary_records_fit_in(map, 0)
}

/// [`summary_records_fit`] on the end of a file: `tail` holds its bytes from `base` on (the
/// catalog reads no more of a file than its summary); a summary that starts before `base`
/// does not fit.
pub(crate) fn summary_records_fit_in(tail: &[u8], base: u64) -> bool {
    let map = tail;
    // The footer: opcode, length, summary start, summary offset start, CRC; then the magic.
    let footer_len = 1 + 8 + 8 + 8 + 4;
    let Some(footer) = map.len().checked_sub(MAGIC.len() + footer_len) else {
        return false;
    };
    let start = u64::from_le_bytes(map[footer + 9..footer + 17].try_into().unwrap_or([0; 8]));
    if start == 0 {
        return true;
    }
    let Some(Ok(mut pos)) = start.checked_sub(base).map(usize::try_from) else {
        return false;
    };
    while pos < footer {
        let Some((op, body)) = record_at(map, pos) else {
            return false;
        };
        if chunk::check_record(op, &map[body.clone()]).is_err() {
            return false;
        }
        pos = body.end;
    }
    true
}

/// What a chunk held, for the linear scan: messages counted, other records added.
enum Inner {
    Message(u16, u64),
    Other(Record<'static>),
}

fn count_message(
    channel: u16,
    log_time: u64,
    counts: &mut BTreeMap<u16, u64>,
    time_bounds: &mut Option<(u64, u64)>,
) {
    *counts.entry(channel).or_default() += 1;
    *time_bounds = Some(match *time_bounds {
        None => (log_time, log_time),
        Some((a, b)) => (a.min(log_time), b.max(log_time)),
    });
}

/// The top-level record starting at `pos`: opcode, then a u64 length, then the body; `None` if
/// nothing complete starts there (the end of the valid data).
pub(crate) fn record_at(buf: &[u8], pos: usize) -> Option<(u8, std::ops::Range<usize>)> {
    let head = buf.get(pos..pos.checked_add(9)?)?;
    let len = usize::try_from(u64::from_le_bytes(head[1..9].try_into().ok()?)).ok()?;
    let end = (pos + 9).checked_add(len)?;
    (end <= buf.len()).then_some((head[0], pos + 9..end))
}

/// Frames of one channel over a time range; see [`Recording::frames`].
pub struct FrameIter<'a> {
    recording: &'a Recording,
    channel: &'a ChannelInfo,
    range: TimeRange,
    chunks: std::vec::IntoIter<ChunkRef>,
    /// The records of the chunk being read, and how far.
    current: Option<(std::borrow::Cow<'a, [u8]>, usize)>,
    chunk_offset: usize,
    scratch: Vec<u8>,
    /// Frames yielded, to hold against the summary's count at the end of a full read.
    yielded: u64,
    failed: bool,
}

impl std::fmt::Debug for FrameIter<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrameIter")
            .field("topic", &self.channel.topic)
            .field("range", &self.range)
            .field("chunks_left", &self.chunks.len())
            .finish_non_exhaustive()
    }
}

impl FrameIter<'_> {
    fn damaged(&mut self, offset: usize, reason: String) -> Option<Result<RecordedFrame>> {
        self.failed = true;
        Some(Err(DatasetError::Damaged {
            path: self.recording.path.clone(),
            offset: offset as u64,
            reason,
        }))
    }
}

impl Iterator for FrameIter<'_> {
    type Item = Result<RecordedFrame>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        loop {
            if let Some((records, pos)) = &mut self.current {
                let mut walk = chunk::records(&records[*pos..]);
                match walk.next() {
                    Some(Ok((op, body))) => {
                        *pos = records.len() - walk.rest_len();
                        if op != OP_MESSAGE {
                            continue;
                        }
                        let m = match Message::parse(body) {
                            Ok(m) => m,
                            Err(reason) => return self.damaged(self.chunk_offset, reason),
                        };
                        if m.channel_id != self.channel.mcap_id || !self.range.contains(m.log_time) {
                            continue;
                        }
                        if let Err(e) = self.channel.layout.view(m.data) {
                            self.failed = true;
                            return Some(Err(DatasetError::InChunk {
                                path: self.recording.path.clone(),
                                offset: self.chunk_offset as u64,
                                source: Box::new(e),
                            }));
                        }
                        self.yielded += 1;
                        return Some(Ok(RecordedFrame {
                            log_time_ns: m.log_time,
                            publish_time_ns: m.publish_time,
                            data: m.data.to_vec(),
                        }));
                    }
                    Some(Err(reason)) => return self.damaged(self.chunk_offset, reason),
                    None => {
                        if let Some((done, _)) = self.current.take() {
                            chunk::recycle(done, &mut self.scratch);
                        }
                    }
                }
                continue;
            }
            let Some(next) = self.chunks.next() else {
                self.failed = true;
                if self.range != TimeRange::ALL {
                    return None;
                }
                return self
                    .recording
                    .check_count(self.channel, self.yielded)
                    .err()
                    .map(Err);
            };
            self.chunk_offset = next.offset;
            match decode_chunk_at(&self.recording.map, next, &mut self.scratch) {
                Ok(records) => self.current = Some((records, 0)),
                Err(reason) => return self.damaged(next.offset, reason),
            }
        }
    }
}

/// Column batches of one channel; see [`Recording::column_batches`].
pub struct ColumnBatches<'a> {
    recording: &'a Recording,
    channel: &'a ChannelInfo,
    range: TimeRange,
    chunks: Vec<ChunkRef>,
    next: usize,
    per_batch: usize,
    found: u64,
    done: bool,
}

impl std::fmt::Debug for ColumnBatches<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ColumnBatches")
            .field("topic", &self.channel.topic)
            .field("chunks_left", &(self.chunks.len() - self.next))
            .finish_non_exhaustive()
    }
}

impl ColumnBatches<'_> {
    /// The next batch as the columns of its chunks, in file order and not yet joined (so
    /// that `read_columns` copies each frame once, into its own columns); the first damaged
    /// chunk in file order is the error.
    fn next_parts(&mut self) -> Option<Result<Vec<Columns>>> {
        use rayon::prelude::*;
        if self.done {
            return None;
        }
        let rec = self.recording;
        if self.next == self.chunks.len() {
            self.done = true;
            if self.range != TimeRange::ALL {
                return None;
            }
            return rec.check_count(self.channel, self.found).err().map(Err);
        }
        let end = (self.next + self.per_batch).min(self.chunks.len());
        let parts: Result<Vec<Columns>> = self.chunks[self.next..end]
            .par_iter()
            .map_init(Vec::new, |scratch, c| {
                chunk_columns(&rec.map, *c, self.channel, self.range, scratch, &rec.path)
            })
            .collect();
        self.next = end;
        match &parts {
            Ok(p) => self.found += p.iter().map(|c| c.len() as u64).sum::<u64>(),
            Err(_) => self.done = true,
        }
        Some(parts)
    }
}

impl Iterator for ColumnBatches<'_> {
    type Item = Result<Columns>;

    fn next(&mut self) -> Option<Self::Item> {
        let layout = &self.channel.layout;
        self.next_parts().map(|parts| {
            let parts = parts?;
            let mut cols = Columns::with_capacity(layout, parts.iter().map(Columns::len).sum());
            for p in parts {
                cols.append(p);
            }
            Ok(cols)
        })
    }
}

/// The decompressed records of the chunk at `chunk` in the file.
fn decode_chunk_at<'m>(
    map: &'m [u8],
    chunk: ChunkRef,
    scratch: &mut Vec<u8>,
) -> std::result::Result<std::borrow::Cow<'m, [u8]>, String> {
    let body = map
        .get(chunk.offset + 9..chunk.end)
        .filter(|_| map.get(chunk.offset) == Some(&OP_CHUNK))
        .ok_or_else(|| "chunk index points outside the file or at another record".to_owned())?;
    Chunk::parse(body)?.decompress(scratch)
}

/// Where a chunk's frames go: columns that grow ([`Columns`]) or a chunk's share of columns
/// sized beforehand ([`ColumnsMut`]).
trait FrameSink {
    /// The chunk holds `bytes` bytes of records (before its frames come).
    fn reserve(&mut self, bytes: usize, record_len: usize);
    /// One frame; `false` when there is no room for it.
    fn frame(&mut self, log_time_ns: u64, publish_time_ns: u64, view: crate::layout::FrameView<'_>) -> bool;
}

impl FrameSink for Columns {
    fn reserve(&mut self, bytes: usize, record_len: usize) {
        // At most this many of the chunk's records can be frames of one channel.
        let n = bytes / record_len;
        self.log_time_ns.reserve(n);
        self.publish_time_ns.reserve(n);
        self.seq.reserve(n);
        self.device_time_s.reserve(n);
        for f in &mut self.fields {
            f.2.reserve(n);
        }
    }
    fn frame(&mut self, log_time_ns: u64, publish_time_ns: u64, view: crate::layout::FrameView<'_>) -> bool {
        self.push_view(log_time_ns, publish_time_ns, view);
        true
    }
}

impl FrameSink for ColumnsMut<'_> {
    fn reserve(&mut self, _bytes: usize, _record_len: usize) {}
    fn frame(&mut self, log_time_ns: u64, publish_time_ns: u64, view: crate::layout::FrameView<'_>) -> bool {
        let k = self.filled;
        if k == self.seq.len() {
            return false;
        }
        self.log_time_ns[k] = log_time_ns;
        self.publish_time_ns[k] = publish_time_ns;
        self.seq[k] = view.seq();
        self.device_time_s[k] = view.device_time_s();
        for (i, col) in self.fields.iter_mut().enumerate() {
            col[k] = view.value(i);
        }
        self.filled = k + 1;
        true
    }
}

/// The chunk at `chunk` decompressed into `scratch` and its frames of `channel` in `range`
/// given to `sink` in order: `Ok(false)` if the sink had no room for one.
fn decode_into(
    map: &[u8],
    chunk: ChunkRef,
    channel: &ChannelInfo,
    range: TimeRange,
    scratch: &mut Vec<u8>,
    path: &Path,
    sink: &mut impl FrameSink,
) -> Result<bool> {
    let damaged = |reason: String| DatasetError::Damaged {
        path: path.to_path_buf(),
        offset: chunk.offset as u64,
        reason,
    };
    let records = decode_chunk_at(map, chunk, scratch).map_err(damaged)?;
    // A message record is its 9-byte record head, a 22-byte message header and the frame.
    sink.reserve(records.len(), 9 + 22 + channel.layout.message_len());
    let mut room = true;
    for r in chunk::records(&records) {
        let (op, body) = r.map_err(damaged)?;
        if op != OP_MESSAGE {
            continue;
        }
        let m = Message::parse(body).map_err(damaged)?;
        if m.channel_id != channel.mcap_id || !range.contains(m.log_time) {
            continue;
        }
        let view = channel.layout.view(m.data).map_err(|e| DatasetError::InChunk {
            path: path.to_path_buf(),
            offset: chunk.offset as u64,
            source: Box::new(e),
        })?;
        if !sink.frame(m.log_time, m.publish_time, view) {
            room = false;
            break;
        }
    }
    chunk::recycle(records, scratch);
    release(map, chunk);
    Ok(room)
}

/// Tells the kernel that this process is done with the mapped pages of `chunk`: they stay in
/// the page cache (for the next reader) but no longer count as this process's memory, so a
/// pass over a 4 GB recording holds a few chunks of it, not all it has read (measured: a 24 h
/// recording streamed through `analyze` had 2.96 GB resident, all of it mapped file).
fn release(map: &[u8], chunk: ChunkRef) {
    #[cfg(unix)]
    if let Some(len) = chunk
        .end
        .checked_sub(chunk.offset)
        .filter(|_| chunk.end <= map.len())
    {
        let start = map.as_ptr() as usize + chunk.offset;
        // Whole pages inside the chunk only: a neighbour's pages stay.
        // SAFETY: sysconf only reads a system constant.
        #[allow(unsafe_code)]
        let page = usize::try_from(unsafe { libc::sysconf(libc::_SC_PAGESIZE) })
            .unwrap_or(4096)
            .max(1);
        let first = start.next_multiple_of(page);
        let end = (start + len) / page * page;
        if end > first {
            // SAFETY: [first, end) lies inside the read-only private mapping of a file that
            // this process never writes; MADV_DONTNEED on it only drops this process's page
            // table entries, and a later read faults the same bytes back in from the file.
            #[allow(unsafe_code)]
            unsafe {
                libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_DONTNEED);
            }
        }
    }
}

/// The frames of one channel in one chunk, decoded straight into columns.
fn chunk_columns(
    map: &[u8],
    chunk: ChunkRef,
    channel: &ChannelInfo,
    range: TimeRange,
    scratch: &mut Vec<u8>,
    path: &Path,
) -> Result<Columns> {
    let mut cols = Columns::with_capacity(&channel.layout, 0);
    decode_into(map, chunk, channel, range, scratch, path, &mut cols)?;
    Ok(cols)
}

/// Decodes the frames of `channel` in one chunk into `part`: `Ok(false)` unless the chunk
/// holds exactly as many as `part` has room for (else its message index was wrong).
fn fill_chunk(
    map: &[u8],
    chunk: ChunkRef,
    channel: &ChannelInfo,
    part: &mut ColumnsMut<'_>,
    scratch: &mut Vec<u8>,
    path: &Path,
) -> Result<bool> {
    let room = decode_into(map, chunk, channel, TimeRange::ALL, scratch, path, part)?;
    Ok(room && part.filled == part.seq.len())
}

/// One chunk's share of [`Columns`], filled in place.
struct ColumnsMut<'a> {
    log_time_ns: &'a mut [u64],
    publish_time_ns: &'a mut [u64],
    seq: &'a mut [u64],
    device_time_s: &'a mut [f64],
    fields: Vec<&'a mut [f64]>,
    /// Frames filled so far.
    filled: usize,
}

/// `s` cut into consecutive pieces of the lengths `counts` (which add up to its length).
fn split_counts<'a, T>(mut s: &'a mut [T], counts: &[usize]) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(counts.len());
    for &n in counts {
        let (head, tail) = std::mem::take(&mut s).split_at_mut(n);
        out.push(head);
        s = tail;
    }
    out
}

/// Frames of one channel as columns: one `Vec` per field plus the times and counter.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Columns {
    pub topic: String,
    pub log_time_ns: Vec<u64>,
    pub publish_time_ns: Vec<u64>,
    pub seq: Vec<u64>,
    pub device_time_s: Vec<f64>,
    /// (field name, unit, values) in layout order.
    pub fields: Vec<(String, String, Vec<f64>)>,
}

impl Columns {
    pub fn with_capacity(layout: &ChannelLayout, n: usize) -> Self {
        Self {
            topic: layout.topic.clone(),
            log_time_ns: Vec::with_capacity(n),
            publish_time_ns: Vec::with_capacity(n),
            seq: Vec::with_capacity(n),
            device_time_s: Vec::with_capacity(n),
            fields: layout
                .fields
                .iter()
                .map(|f| (f.name.clone(), f.unit.clone(), Vec::with_capacity(n)))
                .collect(),
        }
    }

    /// `n` frames of zeros (the memory is only touched as it is filled).
    fn zeroed(layout: &ChannelLayout, n: usize) -> Self {
        Self {
            topic: layout.topic.clone(),
            log_time_ns: vec![0; n],
            publish_time_ns: vec![0; n],
            seq: vec![0; n],
            device_time_s: vec![0.0; n],
            fields: layout
                .fields
                .iter()
                .map(|f| (f.name.clone(), f.unit.clone(), vec![0.0; n]))
                .collect(),
        }
    }

    /// The columns cut into consecutive parts of `counts` frames each (adding up to `len`).
    fn split_mut(&mut self, counts: &[usize]) -> Vec<ColumnsMut<'_>> {
        let mut fields: Vec<std::vec::IntoIter<&mut [f64]>> = self
            .fields
            .iter_mut()
            .map(|f| split_counts(&mut f.2, counts).into_iter())
            .collect();
        split_counts(&mut self.log_time_ns, counts)
            .into_iter()
            .zip(split_counts(&mut self.publish_time_ns, counts))
            .zip(split_counts(&mut self.seq, counts))
            .zip(split_counts(&mut self.device_time_s, counts))
            .map(
                |(((log_time_ns, publish_time_ns), seq), device_time_s)| ColumnsMut {
                    log_time_ns,
                    publish_time_ns,
                    seq,
                    device_time_s,
                    fields: fields.iter_mut().filter_map(Iterator::next).collect(),
                    filled: 0,
                },
            )
            .collect()
    }

    pub fn push(&mut self, frame: &RecordedFrame) {
        self.push_view(frame.log_time_ns, frame.publish_time_ns, frame.view());
    }

    fn push_view(&mut self, log_time_ns: u64, publish_time_ns: u64, view: crate::layout::FrameView<'_>) {
        self.log_time_ns.push(log_time_ns);
        self.publish_time_ns.push(publish_time_ns);
        self.seq.push(view.seq());
        self.device_time_s.push(view.device_time_s());
        for (i, (_, _, col)) in self.fields.iter_mut().enumerate() {
            col.push(view.value(i));
        }
    }

    /// Appends the frames of `other` (the same channel) after these.
    pub fn append(&mut self, mut other: Columns) {
        self.log_time_ns.append(&mut other.log_time_ns);
        self.publish_time_ns.append(&mut other.publish_time_ns);
        self.seq.append(&mut other.seq);
        self.device_time_s.append(&mut other.device_time_s);
        for ((_, _, col), (_, _, more)) in self.fields.iter_mut().zip(&mut other.fields) {
            col.append(more);
        }
    }

    pub fn len(&self) -> usize {
        self.seq.len()
    }

    pub fn is_empty(&self) -> bool {
        self.seq.is_empty()
    }

    /// The values of field `name`.
    pub fn field(&self, name: &str) -> Option<&[f64]> {
        self.fields
            .iter()
            .find(|(n, _, _)| n == name)
            .map(|(_, _, v)| v.as_slice())
    }
}
