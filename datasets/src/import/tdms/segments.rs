//! The structure of a TDMS file: every segment's lead-in and metadata (from the file, or from
//! its `.tdms_index` when that agrees), the objects and their properties, and where each
//! channel's values lie in the raw data. No raw data is read here.

use std::collections::HashMap;
use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::Path;
use std::sync::Arc;

use super::metadata::{Object, make_layout, read_metadata};
use super::types::{Cursor, DataType};
use crate::error::{DatasetError, IoContext, Result};

const LEAD_IN: u64 = 28;
const TOC_META_DATA: u32 = 1 << 1;
const TOC_NEW_OBJ_LIST: u32 = 1 << 2;
const TOC_RAW_DATA: u32 = 1 << 3;
pub(super) const TOC_INTERLEAVED: u32 = 1 << 5;
pub(super) const TOC_BIG_ENDIAN: u32 = 1 << 6;
/// An index file larger than this is not read (it would be metadata only: never so large).
const MAX_INDEX_FILE: u64 = 256 << 20;
/// One channel's place in every chunk of a segment: the first value at `offset` bytes into
/// the chunk, then one each `stride` bytes.
#[derive(Debug, Clone)]
pub(super) struct Entry {
    pub(super) object: usize,
    pub(super) data_type: DataType,
    pub(super) values: u64,
    pub(super) offset: u64,
    pub(super) stride: u64,
    /// A digital line: the value is this bit of the raw value.
    pub(super) bit: Option<u8>,
}

/// The raw data layout of a segment (shared by the segments that repeat it).
#[derive(Debug)]
pub(super) struct Layout {
    pub(super) entries: Vec<Entry>,
    pub(super) chunk_bytes: u64,
    pub(super) big_endian: bool,
    /// Rows of one value per channel (never for DAQmx: nptdms reads those as chunks).
    pub(super) interleaved: bool,
}

#[derive(Debug, Clone)]
pub(super) struct Segment {
    pub(super) data_pos: u64,
    pub(super) whole_chunks: u64,
    /// Values per entry in a last, partial chunk (an incomplete last segment only).
    pub(super) partial: Option<Vec<u64>>,
    pub(super) layout: Arc<Layout>,
}

impl Segment {
    pub(super) fn chunks(&self) -> u64 {
        self.whole_chunks + u64::from(self.partial.is_some())
    }
    pub(super) fn values_in_chunk(&self, entry: usize, chunk: u64) -> u64 {
        match &self.partial {
            Some(p) if chunk == self.whole_chunks => p.get(entry).copied().unwrap_or(0),
            _ => self.layout.entries.get(entry).map_or(0, |e| e.values),
        }
    }
}

/// The whole structure of a file.
#[derive(Debug, Default)]
pub(super) struct Structure {
    pub(super) objects: Vec<Object>,
    pub(super) segments: Vec<Segment>,
    /// What was odd but readable (an incomplete last segment), for the run record.
    pub(super) notes: Vec<String>,
    pub(super) used_index_file: bool,
}

pub(super) struct LeadIn {
    pub(super) toc: u32,
    pos: u64,
    raw_offset: u64,
    end: u64,
    incomplete: bool,
    bytes: [u8; 24],
}

/// The lead-ins of the data file, checked against its size.
/// A closed segment that states more bytes than the file holds is read, as nptdms reads it,
/// as an incomplete last segment to the end of the file (noted in `notes`).
fn lead_ins(file: &File, path: &Path, file_len: u64, notes: &mut Vec<String>) -> Result<Vec<LeadIn>> {
    if file_len == 0 {
        return Err(DatasetError::NotTdms {
            path: path.to_path_buf(),
        });
    }
    let mut out = Vec::new();
    let mut pos = 0u64;
    while pos < file_len {
        let truncated = DatasetError::Truncated {
            path: path.to_path_buf(),
            valid_bytes: pos,
        };
        if file_len - pos < LEAD_IN {
            return Err(truncated);
        }
        let mut b = [0u8; 28];
        file.read_exact_at(&mut b, pos).at(path)?;
        if &b[..4] != b"TDSm" {
            return Err(if pos == 0 {
                DatasetError::NotTdms {
                    path: path.to_path_buf(),
                }
            } else {
                DatasetError::TdmsFormat {
                    path: path.to_path_buf(),
                    offset: pos,
                    reason: "no TDSm tag where the previous segment ends".into(),
                }
            });
        }
        let mut lead = parse_lead_in(&b);
        let meta_end = pos + LEAD_IN;
        let end = match meta_end.checked_add(lead.next_offset) {
            Some(e) if !lead.incomplete && e <= file_len => e,
            _ => {
                if !lead.incomplete {
                    notes.push(format!(
                        "the segment at byte {pos} states {} bytes but the file ends after {}: read to the end of the file as far as whole values go",
                        lead.next_offset,
                        file_len - meta_end
                    ));
                    lead.incomplete = true;
                }
                file_len
            }
        };
        if lead.raw_offset > end - meta_end {
            return Err(if lead.incomplete {
                truncated
            } else {
                DatasetError::TdmsFormat {
                    path: path.to_path_buf(),
                    offset: pos,
                    reason: format!(
                        "raw data offset {} beyond the segment's {} bytes",
                        lead.raw_offset,
                        end - meta_end
                    ),
                }
            });
        }
        let mut bytes = [0u8; 24];
        bytes.copy_from_slice(&b[4..]);
        out.push(LeadIn {
            pos,
            toc: lead.toc,
            raw_offset: lead.raw_offset,
            end,
            incomplete: lead.incomplete,
            bytes,
        });
        if lead.incomplete {
            break;
        }
        pos = end;
    }
    Ok(out)
}

struct Parsed {
    toc: u32,
    next_offset: u64,
    raw_offset: u64,
    incomplete: bool,
}

fn parse_lead_in(b: &[u8; 28]) -> Parsed {
    let toc = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
    let be = toc & TOC_BIG_ENDIAN != 0;
    let u64_at = |i: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&b[i..i + 8]);
        if be {
            u64::from_be_bytes(a)
        } else {
            u64::from_le_bytes(a)
        }
    };
    let next_offset = u64_at(12);
    Parsed {
        toc,
        next_offset,
        raw_offset: u64_at(20),
        incomplete: next_offset == u64::MAX,
    }
}

/// The metadata blocks of `<path>_index`, where it exists and its segments are the file's.
fn index_metadata(path: &Path, leads: &[LeadIn]) -> Option<Vec<u8>> {
    let mut name = path.as_os_str().to_owned();
    name.push("_index");
    // A regular file of a plausible size only (a FIFO would block, a huge file is no index).
    let meta = std::fs::metadata(Path::new(&name)).ok()?;
    if !meta.is_file() || meta.len() > MAX_INDEX_FILE {
        return None;
    }
    let index = std::fs::read(Path::new(&name)).ok()?;
    let mut pos = 0usize;
    for lead in leads {
        let b = index.get(pos..pos + 28)?;
        if &b[..4] != b"TDSh" || b[4..] != lead.bytes {
            return None;
        }
        pos = pos.checked_add(28 + usize::try_from(lead.raw_offset).ok()?)?;
        if pos > index.len() {
            return None;
        }
    }
    (pos == index.len()).then_some(index)
}

/// Reads the structure of the TDMS file at `path` (open as `file`, `file_len` bytes).
pub(super) fn read_structure(file: &File, path: &Path, file_len: u64) -> Result<Structure> {
    let mut notes = Vec::new();
    let leads = lead_ins(file, path, file_len, &mut notes)?;
    let index = index_metadata(path, &leads);
    let mut st = Structure {
        used_index_file: index.is_some(),
        notes,
        ..Structure::default()
    };
    let mut by_path: HashMap<String, usize> = HashMap::new();
    // The previous segment's object list: (object, has data this segment).
    let mut list: Vec<(usize, bool)> = Vec::new();
    // Where each object is in `list`.
    let mut in_list: HashMap<usize, usize> = HashMap::new();
    let mut layout: Option<Arc<Layout>> = None;
    // The interleaved and big-endian bits the layout was made for.
    let mut layout_bits = 0u32;
    let mut index_pos = 0usize;
    let mut meta_buf = Vec::new();
    for lead in &leads {
        let meta_pos = lead.pos + LEAD_IN;
        let big_endian = lead.toc & TOC_BIG_ENDIAN != 0;
        let bits = lead.toc & (TOC_INTERLEAVED | TOC_BIG_ENDIAN);
        if lead.toc & TOC_META_DATA != 0 {
            let len = lead.raw_offset as usize; // checked against the file size above
            let meta: &[u8] = match &index {
                Some(ix) => &ix[index_pos + 28..index_pos + 28 + len],
                None => {
                    meta_buf.resize(len, 0);
                    file.read_exact_at(&mut meta_buf, meta_pos).at(path)?;
                    &meta_buf
                }
            };
            let mut cur = Cursor {
                buf: meta,
                pos: 0,
                big_endian,
                base: meta_pos,
                path,
            };
            if lead.toc & TOC_NEW_OBJ_LIST != 0 || layout.is_none() {
                list.clear();
                in_list.clear();
            }
            read_metadata(&mut cur, &mut st.objects, &mut by_path, &mut list, &mut in_list)?;
            layout = Some(Arc::new(make_layout(&st.objects, &list, lead, &cur)?));
            layout_bits = bits;
        } else if layout.is_none() {
            return Err(DatasetError::TdmsFormat {
                path: path.to_path_buf(),
                offset: lead.pos,
                reason: "the first segment has no metadata".into(),
            });
        } else if bits != layout_bits {
            // The previous objects, laid out as this segment's flags say (as nptdms does).
            let cur = Cursor {
                buf: &[],
                pos: 0,
                big_endian,
                base: meta_pos,
                path,
            };
            layout = Some(Arc::new(make_layout(&st.objects, &list, lead, &cur)?));
            layout_bits = bits;
        }
        index_pos += 28 + lead.raw_offset as usize;
        let Some(layout) = layout.clone() else { continue };
        let data_pos = meta_pos + lead.raw_offset;
        let data_len = lead.end - data_pos;
        if lead.toc & TOC_RAW_DATA == 0 || layout.entries.is_empty() {
            continue;
        }
        let chunk = layout.chunk_bytes;
        let err = |reason: String| DatasetError::TdmsFormat {
            path: path.to_path_buf(),
            offset: lead.pos,
            reason,
        };
        if chunk == 0 {
            if data_len != 0 {
                return Err(err(format!(
                    "{data_len} bytes of raw data but no channel with values"
                )));
            }
            continue;
        }
        if layout.interleaved {
            // Interleaved data is rows of one value per channel to the segment's end (as
            // nptdms reads it; chunk boundaries do not show in the bytes).
            let row = layout.entries.first().map_or(1, |e| e.stride.max(1));
            if data_len % row != 0 && !lead.incomplete {
                return Err(err(format!(
                    "{data_len} bytes of interleaved raw data are not a whole number of {row}-byte rows"
                )));
            }
            if data_len % row != 0 {
                st.notes.push(format!(
                    "the last segment (byte {}) was not closed: its last, cut-off row left out",
                    lead.pos
                ));
            }
            let rows = data_len / row;
            let seg = Segment {
                data_pos,
                whole_chunks: 0,
                partial: Some(vec![rows; layout.entries.len()]),
                layout,
            };
            for entry in &seg.layout.entries {
                if let Some(o) = st.objects.get_mut(entry.object) {
                    o.len = o.len.saturating_add(rows);
                }
            }
            st.segments.push(seg);
            continue;
        }
        let whole = data_len / chunk;
        let rest = data_len % chunk;
        let partial = if rest == 0 {
            None
        } else if lead.incomplete {
            st.notes.push(format!(
                "the last segment (byte {}) was not closed: {rest} bytes of a cut-off chunk read as far as whole values go",
                lead.pos
            ));
            Some(partial_counts(&layout, rest))
        } else {
            return Err(err(format!(
                "{data_len} bytes of raw data are not a whole number of {chunk}-byte chunks"
            )));
        };
        let seg = Segment {
            data_pos,
            whole_chunks: whole,
            partial,
            layout,
        };
        for (e, entry) in seg.layout.entries.iter().enumerate() {
            let last = seg.partial.as_ref().and_then(|p| p.get(e)).copied().unwrap_or(0);
            let n = entry.values.saturating_mul(seg.whole_chunks).saturating_add(last);
            if let Some(o) = st.objects.get_mut(entry.object) {
                o.len = o.len.saturating_add(n);
            }
        }
        st.segments.push(seg);
    }
    if leads.last().is_some_and(|l| l.incomplete) && st.notes.is_empty() {
        st.notes
            .push("the last segment was not closed (its length unknown); read to the end of the file".into());
    }
    Ok(st)
}

/// Values per entry in a cut-off chunk of `rest` bytes: as far as whole values go (for
/// contiguous data the channels in order; for DAQmx buffers the rows that are there).
fn partial_counts(layout: &Layout, rest: u64) -> Vec<u64> {
    layout
        .entries
        .iter()
        .map(|e| {
            let size = e.data_type.size().unwrap_or(1).max(1);
            let stride = e.stride.max(size);
            match rest.checked_sub(e.offset + size) {
                Some(room) => (room / stride + 1).min(e.values),
                None => 0,
            }
        })
        .collect()
}
