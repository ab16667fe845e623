//! The catalog's read of one recording: its footer, its summary section and the records the
//! summary indexes besides chunks (metadata, checked attachments), with a few positioned
//! reads: the last 64 KiB of the file, and an indexed record outside them. No map, no chunk,
//! no message index.
//!
//! It answers only for a file that [`Recording::open`](crate::Recording::open) would open
//! through its summary, and then with what that open would give; for anything else (no
//! summary, a summary that does not read cleanly, an unreadable indexed record, a file that
//! is no recording) it answers `None`, and the catalog opens the file the full way, which
//! gives the state or the error of the file.

use std::os::unix::fs::FileExt;
use std::path::Path;

use mcap::sans_io::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};

use crate::meta::{Health, MetadataRecord, Provenance, RigInfo, RunInfo, from_map};
use crate::reader::{MAGIC, channel_info, is_events, record_at, summary_records_fit_in};

/// The end of the file read first: the whole of a small recording, the footer and summary of
/// most others.
const WINDOW: u64 = 64 * 1024;
/// A summary or a metadata record larger than this is left to the full open.
const MOST: u64 = 256 << 20;

/// What the catalog shows of a complete, indexed recording.
#[derive(Debug)]
pub(crate) struct SummaryParts {
    pub size_bytes: u64,
    pub time_bounds: Option<(u64, u64)>,
    /// (topic, frames), by channel id.
    pub channels: Vec<(String, u64)>,
    pub run: Option<RunInfo>,
    pub rig: Option<RigInfo>,
    pub health: Option<Health>,
    pub provenance: Option<Provenance>,
}

/// The bytes of a file from `base` to its end.
struct Tail {
    file: std::fs::File,
    len: u64,
    base: u64,
    bytes: Vec<u8>,
}

impl Tail {
    fn read(file: std::fs::File, len: u64, base: u64) -> Option<Self> {
        let mut bytes = vec![0; usize::try_from(len.checked_sub(base)?).ok()?];
        file.read_exact_at(&mut bytes, base).ok()?;
        Some(Self {
            file,
            len,
            base,
            bytes,
        })
    }

    /// `n` bytes at `offset`, from the tail if it holds them, else read.
    fn at(&self, offset: u64, n: u64) -> Option<std::borrow::Cow<'_, [u8]>> {
        let end = offset.checked_add(n).filter(|&e| e <= self.len)?;
        if offset >= self.base {
            let from = usize::try_from(offset - self.base).ok()?;
            let to = usize::try_from(end - self.base).ok()?;
            return Some(std::borrow::Cow::Borrowed(&self.bytes[from..to]));
        }
        if n > MOST {
            return None;
        }
        let mut buf = vec![0; usize::try_from(n).ok()?];
        self.file.read_exact_at(&mut buf, offset).ok()?;
        Some(std::borrow::Cow::Owned(buf))
    }
}

/// The catalog's parts of the recording at `path`, or `None`: open it the full way.
pub(crate) fn read(path: &Path) -> Option<SummaryParts> {
    // open_input refuses a FIFO or a device before opening it (which could block).
    let file = crate::error::open_input(path).ok()?;
    let len = file.metadata().ok()?.len();
    let mut tail = Tail::read(file, len, len.saturating_sub(WINDOW))?;
    if tail.at(0, MAGIC.len() as u64)?.as_ref() != MAGIC {
        return None;
    }
    // The footer: opcode, length, summary start, summary offset start, CRC; then the magic.
    let footer = tail.bytes.len().checked_sub(MAGIC.len() + 29)?;
    let start = u64::from_le_bytes(tail.bytes.get(footer + 9..footer + 17)?.try_into().ok()?);
    if start == 0 {
        return None;
    }
    if start < tail.base {
        if len - start > MOST {
            return None;
        }
        tail = Tail::read(tail.file, len, start)?;
    }
    // As Recording::open: the summary's records are checked before mcap's parser reads them.
    if !summary_records_fit_in(&tail.bytes, tail.base) {
        return None;
    }
    let summary = summary_of(&tail)?;
    let stats = summary.stats.as_ref()?;
    let mut ids: Vec<_> = summary.channels.keys().copied().collect();
    ids.sort_unstable();
    let mut channels = Vec::with_capacity(ids.len());
    for id in ids {
        let frames = stats.channel_message_counts.get(&id).copied().unwrap_or(0);
        if is_events(&summary.channels[&id]) {
            continue;
        }
        let info = channel_info(&summary.channels[&id], frames).ok()?;
        channels.push((info.topic, info.frames));
    }
    let records = metadata_records(&tail, &summary)?;
    Some(SummaryParts {
        size_bytes: len,
        time_bounds: (stats.message_count > 0).then_some((stats.message_start_time, stats.message_end_time)),
        channels,
        run: last(&records)?,
        rig: last(&records)?,
        health: last(&records)?,
        provenance: last(&records)?,
    })
}

/// mcap's summary reader driven over the tail, as `mcap::Summary::read` drives it over a
/// whole file (a read before the tail is no summary this reader accepts).
fn summary_of(tail: &Tail) -> Option<mcap::Summary> {
    use std::io::SeekFrom;
    let mut reader =
        SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(tail.len));
    let mut pos: u64 = 0;
    while let Some(event) = reader.next_event() {
        match event.ok()? {
            SummaryReadEvent::ReadRequest(n) => {
                let from = usize::try_from(pos.checked_sub(tail.base)?).ok()?;
                let have = tail.bytes.get(from..).unwrap_or_default();
                let k = n.min(have.len());
                reader.insert(n)[..k].copy_from_slice(&have[..k]);
                reader.notify_read(k);
                pos += k as u64;
            }
            SummaryReadEvent::SeekRequest(to) => {
                pos = match to {
                    SeekFrom::Start(p) => p,
                    SeekFrom::End(d) => tail.len.checked_add_signed(d)?,
                    SeekFrom::Current(d) => pos.checked_add_signed(d)?,
                };
                reader.notify_seeked(pos);
            }
        }
    }
    reader.finish()
}

/// The bytes of the record an index points at, checked as the full open checks them (the
/// record fits its own lengths before mcap's parser reads it).
fn indexed(tail: &Tail, offset: u64, length: u64) -> Option<std::borrow::Cow<'_, [u8]>> {
    let bytes = tail.at(offset, length)?;
    let (op, body) = record_at(&bytes, 0)?;
    // The index's length must be its record's, as the full open checks.
    if body.end != bytes.len() {
        return None;
    }
    crate::chunk::check_record(op, &bytes[body]).ok()?;
    Some(bytes)
}

/// Every metadata record the summary indexes, in its order, as the full open reads them; and
/// every attachment checked as it checks them (a damaged one makes it fail), then dropped.
/// Every record, not only the catalog's four: an index's name need not be its record's.
fn metadata_records(tail: &Tail, summary: &mcap::Summary) -> Option<Vec<mcap::records::Metadata>> {
    let mut records = Vec::with_capacity(summary.metadata_indexes.len());
    for index in &summary.metadata_indexes {
        let bytes = indexed(tail, index.offset, index.length)?;
        let here = mcap::records::MetadataIndex {
            offset: 0,
            ..index.clone()
        };
        records.push(mcap::read::metadata(&bytes, &here).ok()?);
    }
    for index in &summary.attachment_indexes {
        let bytes = indexed(tail, index.offset, index.length)?;
        let here = mcap::records::AttachmentIndex {
            offset: 0,
            ..index.clone()
        };
        mcap::read::attachment(&bytes, &here).ok()?;
    }
    Some(records)
}

/// The last metadata record of type `T` (as `Recording::metadata` finds it): `Some(None)` if
/// there is none, `None` if it does not read as a `T` (the full open says why).
fn last<T: MetadataRecord>(records: &[mcap::records::Metadata]) -> Option<Option<T>> {
    match records.iter().rev().find(|m| m.name == T::NAME) {
        None => Some(None),
        Some(m) => from_map::<T>(&m.metadata).ok().map(Some),
    }
}
