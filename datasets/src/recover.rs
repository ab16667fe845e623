//! Rescue of a recording cut off by a crash or damaged on disk: every record that still decodes
//! (chunks only whole, with their CRC checked) is written again into a new, indexed file.
//!
//! A record whose length runs past the end of the file ends the readable data unless a later
//! complete chunk can be found by scanning forward (resynchronization after a damaged length).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::Record;

use crate::chunk::{self, Chunk};
use crate::error::{DatasetError, IoContext, Result, create_output};
use crate::health::HealthTracker;
use crate::layout::ChannelLayout;
use crate::meta::{self, Health, MetadataRecord};

use crate::reader::{MAGIC, OP_CHUNK, OP_DATA_END, OP_FOOTER, record_at};

/// What a recovery saved and lost.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct RecoveryReport {
    pub input: PathBuf,
    pub output: PathBuf,
    pub frames_saved: u64,
    /// Frames known to be lost: the original statistics minus the saved frames where the
    /// statistics survived, otherwise the device-counter gaps of the saved frames.
    pub frames_lost: u64,
    /// Bytes at the end of the file that held no complete record (unknown frames, at most the
    /// writer's last flush interval for a file cut off by a crash).
    pub tail_bytes_lost: u64,
    pub chunks_saved: u64,
    pub chunks_damaged: u64,
    pub records_damaged: u64,
    pub metadata_saved: u64,
    pub attachments_saved: u64,
    /// True when the input had its summary (it was complete, only damaged inside).
    pub input_had_summary: bool,
}

impl RecoveryReport {
    /// Whether anything was or may have been lost. A file without its summary was cut off, so
    /// frames after the cut may have existed even where no partial record is left.
    pub fn lost_anything(&self) -> bool {
        !self.input_had_summary
            || self.frames_lost > 0
            || self.tail_bytes_lost > 0
            || self.chunks_damaged > 0
            || self.records_damaged > 0
    }
}

struct Rebuilder {
    out: mcap::Writer<BufWriter<File>>,
    out_path: PathBuf,
    schemas: HashMap<u16, (String, String, Vec<u8>)>,
    schema_map: HashMap<u16, u16>,
    channels: HashMap<u16, u16>,
    pending_channels: HashMap<u16, mcap::records::Channel>,
    trackers: BTreeMap<u16, (String, HealthTracker)>,
    layouts: HashMap<u16, bool>,
    report: RecoveryReport,
    health_seen: bool,
}

impl Rebuilder {
    fn record(&mut self, record: Record<'_>) -> Result<()> {
        let path = self.out_path.clone();
        match record {
            Record::Schema { header, data } => {
                self.schemas
                    .insert(header.id, (header.name, header.encoding, data.into_owned()));
            }
            Record::Channel(c) => {
                self.pending_channels.insert(c.id, c);
            }
            Record::Message { header, data } => {
                let Some(out_id) = self.channel(header.channel_id)? else {
                    self.report.records_damaged += 1;
                    return Ok(());
                };
                if self.layouts.get(&header.channel_id).copied().unwrap_or(false) && data.len() >= 20 {
                    let seq = u64::from_le_bytes(data[4..12].try_into().unwrap_or([0; 8]));
                    let t = f64::from_le_bytes(data[12..20].try_into().unwrap_or([0; 8]));
                    if let Some((_, tracker)) = self.trackers.get_mut(&header.channel_id) {
                        tracker.observe(seq, t, header.log_time);
                    }
                }
                let header = mcap::records::MessageHeader {
                    channel_id: out_id,
                    ..header
                };
                self.out.write_to_known_channel(&header, &data).at(&path)?;
                self.report.frames_saved += 1;
            }
            Record::Metadata(m) => {
                if m.name == Health::NAME {
                    self.health_seen = true;
                }
                self.out.write_metadata(&m).at(&path)?;
                self.report.metadata_saved += 1;
            }
            Record::Attachment { header, data, .. } => {
                let a = mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                };
                self.out.attach(&a).at(&path)?;
                self.report.attachments_saved += 1;
            }
            _ => {}
        }
        Ok(())
    }

    /// The output id of an input channel, adding it (and its schema) on first use.
    fn channel(&mut self, in_id: u16) -> Result<Option<u16>> {
        if let Some(id) = self.channels.get(&in_id) {
            return Ok(Some(*id));
        }
        let Some(c) = self.pending_channels.get(&in_id).cloned() else {
            return Ok(None);
        };
        let path = self.out_path.clone();
        let mut schema_out = 0;
        let mut ours = false;
        if c.schema_id != 0 {
            let Some((name, encoding, data)) = self.schemas.get(&c.schema_id).cloned() else {
                return Ok(None);
            };
            ours = std::str::from_utf8(&data)
                .ok()
                .and_then(|text| ChannelLayout::from_schema(&c.topic, &name, &encoding, text).ok())
                .is_some();
            schema_out = match self.schema_map.get(&c.schema_id) {
                Some(id) => *id,
                None => {
                    let id = self.out.add_schema(&name, &encoding, &data).at(&path)?;
                    self.schema_map.insert(c.schema_id, id);
                    id
                }
            };
        }
        let id = self
            .out
            .add_channel(schema_out, &c.topic, &c.message_encoding, &c.metadata)
            .at(&path)?;
        self.channels.insert(in_id, id);
        self.layouts.insert(in_id, ours);
        if ours {
            self.trackers
                .insert(in_id, (c.topic.clone(), HealthTracker::new()));
        }
        Ok(Some(id))
    }
}

/// Decodes a whole chunk; `None` if any part of it fails (size, decompression, CRC, records).
fn decode_chunk(body: &[u8]) -> Option<Vec<Record<'static>>> {
    let chunk = Chunk::parse(body).ok()?;
    let records = chunk.decompress(&mut Vec::new()).ok()?;
    chunk::records(&records)
        .map(|r| {
            let (op, body) = r.ok()?;
            chunk::parse_record(op, body).ok().map(Record::into_owned)
        })
        .collect()
}

/// The next offset after `from` where a complete, decodable chunk starts.
fn resync(buf: &[u8], from: usize) -> Option<usize> {
    (from..buf.len()).find(|&p| {
        buf[p] == OP_CHUNK && record_at(buf, p).is_some_and(|(_, body)| decode_chunk(&buf[body]).is_some())
    })
}

/// Rebuilds `input` into a new indexed file at `output`.
pub fn recover(input: &Path, output: &Path, overwrite: bool) -> Result<RecoveryReport> {
    let file = crate::error::open_input(input)?;
    // SAFETY: read-only private map of a file this process does not modify; see reader.rs.
    #[allow(unsafe_code)]
    let map = unsafe { memmap2::Mmap::map(&file) }.at(input)?;
    if map.len() < MAGIC.len() || &map[..MAGIC.len()] != MAGIC {
        return Err(DatasetError::NotMcap {
            path: input.to_path_buf(),
        });
    }
    if input.canonicalize().ok() == output.canonicalize().ok() && output.exists() {
        return Err(DatasetError::BadSetting {
            name: "output",
            reason: "must not be the input file".into(),
        });
    }
    let summary = if crate::reader::summary_records_fit(&map) {
        mcap::Summary::read(&map)
    } else {
        Ok(None)
    };
    let original_count = match summary {
        Ok(Some(s)) => s.stats.map(|s| s.message_count),
        _ => None,
    };
    let out_file = create_output(output, overwrite)?;
    let out = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(Some(mcap::Compression::Zstd))
        .create(BufWriter::new(out_file))
        .at(output)?;
    let mut rb = Rebuilder {
        out,
        out_path: output.to_path_buf(),
        schemas: HashMap::new(),
        schema_map: HashMap::new(),
        channels: HashMap::new(),
        pending_channels: HashMap::new(),
        trackers: BTreeMap::new(),
        layouts: HashMap::new(),
        report: RecoveryReport {
            input: input.to_path_buf(),
            output: output.to_path_buf(),
            input_had_summary: original_count.is_some(),
            ..RecoveryReport::default()
        },
        health_seen: false,
    };

    let mut pos = MAGIC.len();
    while pos < map.len() {
        let Some((op, body)) = record_at(&map, pos) else {
            // Cut off, or a damaged length: look for a later complete chunk.
            match resync(&map, pos + 1) {
                Some(next) => {
                    rb.report.records_damaged += 1;
                    pos = next;
                    continue;
                }
                None => {
                    rb.report.tail_bytes_lost = (map.len() - pos) as u64;
                    break;
                }
            }
        };
        if op == OP_DATA_END || op == OP_FOOTER {
            break;
        }
        if op == OP_CHUNK {
            match decode_chunk(&map[body.clone()]) {
                Some(records) => {
                    rb.report.chunks_saved += 1;
                    for r in records {
                        rb.record(r)?;
                    }
                }
                None => rb.report.chunks_damaged += 1,
            }
        } else {
            match chunk::parse_record(op, &map[body.clone()]) {
                Ok(r) => rb.record(r.into_owned())?,
                Err(_) => rb.report.records_damaged += 1,
            }
        }
        pos = body.end;
    }

    let gaps: u64 = rb.trackers.values().map(|(_, t)| t.health().frames_missing).sum();
    rb.report.frames_lost = match original_count {
        Some(n) => n.saturating_sub(rb.report.frames_saved),
        None => gaps,
    };
    if !rb.health_seen {
        // The health record is written when a run ends; rebuild what the frames still tell.
        if let Some((_, tracker)) = rb.trackers.values().next() {
            let health = Health {
                recovered: true,
                ..tracker.health()
            };
            let metadata = mcap::records::Metadata {
                name: Health::NAME.to_owned(),
                metadata: meta::to_map(&health)?,
            };
            rb.out.write_metadata(&metadata).at(output)?;
        }
    }
    rb.out.finish().at(output)?;
    let mut file = rb.out.into_inner();
    std::io::Write::flush(&mut file).at(output)?;
    file.get_ref().sync_data().at(output)?;
    Ok(rb.report)
}
