//! A segment's metadata: its objects (new, or carried over from earlier segments with their
//! raw data index "same as before" or "no data"), their properties, and the raw data layout
//! they give the segment.

use std::collections::{BTreeMap, HashMap};

use super::daqmx::{self, DaqmxIndex};
use super::segments::{Entry, Layout, LeadIn, TOC_BIG_ENDIAN, TOC_INTERLEAVED};
use super::types::{Cursor, DataType};
use crate::error::Result;

const NO_DATA: u32 = 0xFFFF_FFFF;
const SAME_AS_BEFORE: u32 = 0;

/// A TDMS object: the file (`/`), a group (`/'g'`) or a channel (`/'g'/'c'`).
#[derive(Debug, Clone, Default)]
pub(super) struct Object {
    pub(super) group: Option<String>,
    pub(super) channel: Option<String>,
    pub(super) properties: BTreeMap<String, String>,
    /// The last raw data index read for it, for "same as before".
    last_index: Option<RawIndex>,
    /// Data types its segments hold (the first, and any other that differs).
    pub(super) types: Vec<DataType>,
    /// It holds DAQmx raw data.
    pub(super) daqmx: bool,
    /// Why its values cannot be read (a DAQmx layout this reader does not read).
    pub(super) unsupported: Option<String>,
    pub(super) len: u64,
    /// `wf_start_time`, ns since the Unix epoch.
    pub(super) start_ns: Option<i64>,
    /// A raw data index of type void with values: no values to read (refused as not numeric).
    pub(super) void_values: bool,
}

#[derive(Debug, Clone, PartialEq)]
struct RawIndex {
    data_type: DataType,
    values: u64,
    bytes: u64,
    daqmx: Option<Box<DaqmxIndex>>,
}

/// Object path `/'group'/'channel'` into its parts (`''` is a quote inside a name).
fn split_path(p: &str) -> Option<Vec<String>> {
    let mut parts = Vec::new();
    let mut chars = p.chars().peekable();
    if p == "/" {
        return Some(parts);
    }
    while let Some(c) = chars.next() {
        if c != '/' || chars.next() != Some('\'') {
            return None;
        }
        let mut name = String::new();
        loop {
            match chars.next()? {
                '\'' if chars.peek() == Some(&'\'') => {
                    chars.next();
                    name.push('\'');
                }
                '\'' => break,
                c => name.push(c),
            }
        }
        parts.push(name);
    }
    Some(parts)
}

pub(super) fn read_metadata(
    cur: &mut Cursor<'_>,
    objects: &mut Vec<Object>,
    by_path: &mut HashMap<String, usize>,
    list: &mut Vec<(usize, bool)>,
    in_list: &mut HashMap<usize, usize>,
) -> Result<()> {
    let count = cur.u32()?;
    // Each object takes at least 12 bytes: a bad count fails at the end of the block.
    for _ in 0..count {
        let obj_path = cur.string()?;
        let header = cur.u32()?;
        let id = match by_path.get(&obj_path) {
            Some(&id) => id,
            None => {
                let parts = split_path(&obj_path).filter(|p| p.len() <= 2).ok_or_else(|| {
                    cur.error(format!("object path {obj_path:?} is not /'group'/'channel'"))
                })?;
                let mut parts = parts.into_iter();
                objects.push(Object {
                    group: parts.next(),
                    channel: parts.next(),
                    ..Object::default()
                });
                by_path.insert(obj_path.clone(), objects.len() - 1);
                objects.len() - 1
            }
        };
        let has_data = match header {
            NO_DATA => false,
            SAME_AS_BEFORE => {
                if objects[id].last_index.is_none() {
                    return Err(cur.error(format!(
                        "{obj_path}: raw data index \"same as before\" with none before"
                    )));
                }
                true
            }
            // Bytes 69 12 00 00 and 6A 12 00 00 (NI's document says 69 13 for the digital
            // line scaler; NI's files and nptdms have 6A 12).
            daqmx::FORMAT_CHANGING | daqmx::DIGITAL_LINE => {
                let d = daqmx::read_index(cur, header, &obj_path)?;
                let o = &mut objects[id];
                o.daqmx = true;
                if o.unsupported.is_none() {
                    o.unsupported = d.unsupported.clone();
                }
                if !o.types.contains(&d.data_type) {
                    o.types.push(d.data_type);
                }
                o.last_index = Some(RawIndex {
                    data_type: DataType::DaqmxRaw,
                    values: d.values,
                    bytes: 0,
                    daqmx: Some(Box::new(d)),
                });
                true
            }
            _ => {
                let ix = read_raw_index(cur, &obj_path)?;
                let o = &mut objects[id];
                o.void_values |= ix.data_type == DataType::Void && ix.values > 0;
                if !o.types.contains(&ix.data_type) {
                    o.types.push(ix.data_type);
                }
                o.last_index = Some(ix);
                true
            }
        };
        match in_list.get(&id).and_then(|&i| list.get_mut(i)) {
            Some(slot) => slot.1 = has_data,
            None => {
                in_list.insert(id, list.len());
                list.push((id, has_data));
            }
        }
        let n_props = cur.u32()?;
        for _ in 0..n_props {
            let name = cur.string()?;
            let code = cur.u32()?;
            let value = if code == 0x44 {
                let (secs, frac) = cur.timestamp()?;
                if name == "wf_start_time" {
                    objects[id].start_ns = super::types::timestamp_ns(secs, frac);
                }
                super::types::timestamp_text(secs, frac)
            } else {
                cur.value_text(code)?
            };
            objects[id].properties.insert(name, value);
        }
    }
    Ok(())
}

fn read_raw_index(cur: &mut Cursor<'_>, obj_path: &str) -> Result<RawIndex> {
    let code = cur.u32()?;
    let dims = cur.u32()?;
    let values = cur.u64()?;
    let data_type = DataType::from_code(code);
    if dims != 1 {
        return Err(cur.error(format!("{obj_path}: array dimension {dims}, not 1")));
    }
    let bytes = match data_type {
        DataType::Str => cur.u64()?,
        t => match t.size() {
            Some(s) => values
                .checked_mul(s)
                .ok_or_else(|| cur.error(format!("{obj_path}: {values} values overflow")))?,
            None => return Err(cur.error(format!("{obj_path}: unknown data type 0x{code:X}"))),
        },
    };
    Ok(RawIndex {
        data_type,
        values,
        bytes,
        daqmx: None,
    })
}

pub(super) fn make_layout(
    objects: &[Object],
    list: &[(usize, bool)],
    lead: &LeadIn,
    cur: &Cursor<'_>,
) -> Result<Layout> {
    let interleaved = lead.toc & TOC_INTERLEAVED != 0;
    let mut entries = Vec::new();
    let mut offset = 0u64;
    let mut chunk_bytes = 0u64;
    let with_data = list
        .iter()
        .filter(|(_, has)| *has)
        .filter_map(|&(id, _)| Some((id, objects[id].last_index.as_ref()?)));
    let daqmx: Vec<(usize, &DaqmxIndex)> = with_data
        .clone()
        .filter_map(|(id, ix)| Some((id, ix.daqmx.as_deref()?)))
        .collect();
    if !daqmx.is_empty() {
        if daqmx.len() != with_data.count() {
            return Err(cur.error("a segment of DAQmx and other raw data"));
        }
        let (entries, chunk_bytes) = daqmx::layout(&daqmx, cur)?;
        return Ok(Layout {
            entries,
            chunk_bytes,
            big_endian: lead.toc & TOC_BIG_ENDIAN != 0,
            interleaved: false,
        });
    }
    for &(id, has_data) in list {
        let Some(ix) = objects[id].last_index.clone().filter(|_| has_data) else {
            continue;
        };
        // Void values take no bytes and have nothing to read (the channel is refused).
        if (ix.values == 0 && ix.bytes == 0) || ix.data_type == DataType::Void {
            continue;
        }
        let size = ix.data_type.size();
        let stride = match (interleaved, size) {
            (true, Some(s)) => s,
            (true, None) => return Err(cur.error("interleaved raw data with a string channel")),
            (false, s) => s.unwrap_or(0),
        };
        entries.push(Entry {
            object: id,
            data_type: ix.data_type,
            values: ix.values,
            offset,
            stride,
            bit: None,
        });
        let step = if interleaved { stride } else { ix.bytes };
        offset = offset
            .checked_add(step)
            .ok_or_else(|| cur.error("raw data size overflows"))?;
        chunk_bytes = chunk_bytes
            .checked_add(ix.bytes)
            .ok_or_else(|| cur.error("raw data size overflows"))?;
    }
    if interleaved {
        let row = offset;
        if let Some(first) = entries.first().map(|e| e.values) {
            if entries.iter().any(|e| e.values != first) {
                return Err(cur.error("interleaved channels with different numbers of values"));
            }
        }
        for e in &mut entries {
            e.stride = row;
        }
    }
    Ok(Layout {
        entries,
        chunk_bytes,
        big_endian: lead.toc & TOC_BIG_ENDIAN != 0,
        interleaved,
    })
}
