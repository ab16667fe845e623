//! DAQmx raw data: the raw data index NI-DAQmx writes (format-changing or digital-line
//! scalers, then the widths of the raw buffers), and where a channel's values lie in a
//! segment's buffers. Read: one scaler a channel (what DAQmx writes for a plain channel);
//! refused by name: several scalers a channel, scaler types this reader does not know.

use super::segments::Entry;
use super::types::{Cursor, DataType};
use crate::error::Result;

pub(super) const FORMAT_CHANGING: u32 = 0x0000_1269;
pub(super) const DIGITAL_LINE: u32 = 0x0000_126A;

#[derive(Debug, Clone, PartialEq)]
pub(super) struct DaqmxIndex {
    pub(super) data_type: DataType,
    pub(super) values: u64,
    buffer: u32,
    /// Byte of the value in each row of its buffer.
    byte_offset: u64,
    /// The digital line's bit in that byte (digital-line scaler).
    pub(super) bit: Option<u8>,
    widths: Vec<u32>,
    /// Why its values cannot be read, if they cannot.
    pub(super) unsupported: Option<String>,
}

fn scaler_type(code: u32) -> Option<DataType> {
    Some(match code {
        0 => DataType::U8,
        1 => DataType::I8,
        2 => DataType::U16,
        3 => DataType::I16,
        4 => DataType::U32,
        5 => DataType::I32,
        6 => DataType::U64,
        7 => DataType::I64,
        8 => DataType::F32,
        9 => DataType::F64,
        0xFFFF_FFFF => DataType::Timestamp,
        _ => return None,
    })
}

/// Reads a DAQmx raw data index (after its header `header`).
pub(super) fn read_index(cur: &mut Cursor<'_>, header: u32, obj_path: &str) -> Result<DaqmxIndex> {
    let _channel_type = cur.u32()?;
    let dims = cur.u32()?;
    let values = cur.u64()?;
    if dims != 1 {
        return Err(cur.error(format!("{obj_path}: array dimension {dims}, not 1")));
    }
    let scalers = cur.u32()?;
    let digital = header == DIGITAL_LINE;
    // Each scaler is 20 bytes (17 for a digital line): a count that does not fit the
    // metadata fails here, before anything is sized by it.
    let scaler_bytes = if digital { 17 } else { 20 };
    let mut block = Cursor {
        buf: cur.bytes(u64::from(scalers) * scaler_bytes)?,
        pos: 0,
        big_endian: cur.big_endian,
        base: cur.base + cur.pos as u64,
        path: cur.path,
    };
    let mut first = None;
    for _ in 0..scalers {
        let code = block.u32()?;
        let buffer = block.u32()?;
        let offset = block.u32()?;
        if digital {
            block.u8()?;
        } else {
            block.u32()?;
        }
        let _scale_id = block.u32()?;
        first.get_or_insert((code, buffer, offset));
    }
    let n_widths = cur.u32()?;
    let mut widths_block = Cursor {
        buf: cur.bytes(u64::from(n_widths) * 4)?,
        pos: 0,
        big_endian: cur.big_endian,
        base: 0,
        path: cur.path,
    };
    let widths = (0..n_widths)
        .map(|_| widths_block.u32())
        .collect::<Result<Vec<_>>>()?;
    let (code, buffer, offset) = first.unwrap_or((0, 0, 0));
    let data_type = scaler_type(code);
    let unsupported = if scalers != 1 {
        Some(format!("DAQmx raw data with {scalers} scalers"))
    } else if data_type.is_none() {
        Some(format!("DAQmx scaler data type {code}"))
    } else {
        None
    };
    let (byte_offset, bit) = if digital {
        (u64::from(offset / 8), Some((offset % 8) as u8))
    } else {
        (u64::from(offset), None)
    };
    Ok(DaqmxIndex {
        data_type: data_type.unwrap_or(DataType::U8),
        values,
        buffer,
        byte_offset,
        bit,
        widths,
        unsupported,
    })
}

/// The entries and chunk size of a DAQmx segment: its buffers one after the other, each
/// `values × width` bytes (the values of the first channel in it), each channel's value at
/// its byte in every row of its buffer.
pub(super) fn layout(objects: &[(usize, &DaqmxIndex)], cur: &Cursor<'_>) -> Result<(Vec<Entry>, u64)> {
    let Some((_, first)) = objects.first() else {
        return Ok((Vec::new(), 0));
    };
    let widths = &first.widths;
    let mut starts = Vec::with_capacity(widths.len());
    let mut chunk = 0u64;
    for (b, &w) in widths.iter().enumerate() {
        starts.push(chunk);
        let len = objects
            .iter()
            .find(|(_, d)| d.buffer as usize == b)
            .map_or(0, |(_, d)| d.values);
        chunk = len
            .checked_mul(u64::from(w))
            .and_then(|n| chunk.checked_add(n))
            .ok_or_else(|| cur.error("DAQmx buffer size overflows"))?;
    }
    let mut entries = Vec::new();
    for &(id, d) in objects {
        if d.widths != *widths {
            return Err(cur.error("DAQmx channels of one segment with different raw data widths"));
        }
        let (Some(&start), Some(&w)) = (starts.get(d.buffer as usize), widths.get(d.buffer as usize)) else {
            return Err(cur.error(format!("DAQmx raw buffer {} of {}", d.buffer, widths.len())));
        };
        let buffer_len = objects
            .iter()
            .find(|(_, x)| x.buffer == d.buffer)
            .map_or(0, |(_, x)| x.values);
        if d.values != buffer_len {
            return Err(cur.error(format!(
                "DAQmx channels of raw buffer {} with {} and {} values",
                d.buffer, buffer_len, d.values
            )));
        }
        if d.unsupported.is_some() {
            continue;
        }
        if d.data_type.size().is_none_or(|s| s == 0) {
            return Err(cur.error(format!(
                "DAQmx value of a {}-byte type",
                d.data_type.size().unwrap_or(0)
            )));
        }
        if d.byte_offset + d.data_type.size().unwrap_or(0) > u64::from(w) {
            return Err(cur.error(format!("DAQmx value at byte {} of a {w}-byte row", d.byte_offset)));
        }
        entries.push(Entry {
            object: id,
            data_type: d.data_type,
            values: d.values,
            offset: start + d.byte_offset,
            stride: u64::from(w),
            bit: d.bit,
        });
    }
    Ok((entries, chunk))
}
