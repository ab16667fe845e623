//! TDMS data types, the byte cursor over metadata, property values as text and TDMS timestamps.

use std::path::Path;

use crate::error::{DatasetError, Result};

/// A TDMS data type code (`tdsDataType`) as this reader knows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum DataType {
    Void,
    I8,
    I16,
    I32,
    I64,
    U8,
    U16,
    U32,
    U64,
    F32,
    F64,
    Str,
    Bool,
    Timestamp,
    ComplexF32,
    ComplexF64,
    DaqmxRaw,
    /// A code this reader does not know (extended float, fixed point, ...).
    Other(u32),
}

impl DataType {
    pub(super) fn from_code(code: u32) -> DataType {
        match code {
            0 => DataType::Void,
            1 => DataType::I8,
            2 => DataType::I16,
            3 => DataType::I32,
            4 => DataType::I64,
            5 => DataType::U8,
            6 => DataType::U16,
            7 => DataType::U32,
            8 => DataType::U64,
            9 | 0x19 => DataType::F32,
            10 | 0x1A => DataType::F64,
            0x20 => DataType::Str,
            0x21 => DataType::Bool,
            0x44 => DataType::Timestamp,
            0x08_000C => DataType::ComplexF32,
            0x10_000D => DataType::ComplexF64,
            0xFFFF_FFFF => DataType::DaqmxRaw,
            c => DataType::Other(c),
        }
    }

    /// Bytes a value takes in raw data; `None` for strings (sized by the index) and unknowns.
    pub(super) fn size(self) -> Option<u64> {
        Some(match self {
            DataType::Void => 0,
            DataType::I8 | DataType::U8 | DataType::Bool => 1,
            DataType::I16 | DataType::U16 => 2,
            DataType::I32 | DataType::U32 | DataType::F32 => 4,
            DataType::I64 | DataType::U64 | DataType::F64 | DataType::ComplexF32 => 8,
            DataType::Timestamp | DataType::ComplexF64 => 16,
            DataType::Str | DataType::DaqmxRaw | DataType::Other(_) => return None,
        })
    }

    pub(super) fn is_numeric(self) -> bool {
        matches!(
            self,
            DataType::I8
                | DataType::I16
                | DataType::I32
                | DataType::I64
                | DataType::U8
                | DataType::U16
                | DataType::U32
                | DataType::U64
                | DataType::F32
                | DataType::F64
        )
    }

    pub(super) fn kind(self) -> &'static str {
        match self {
            DataType::Str => "string",
            DataType::Bool => "boolean",
            DataType::Timestamp => "timestamp",
            DataType::ComplexF32 | DataType::ComplexF64 => "complex",
            DataType::Void => "void (untyped)",
            DataType::DaqmxRaw => "DAQmx raw",
            DataType::Other(_) => "unknown-type",
            _ => "numeric",
        }
    }
}

/// Seconds from 1904-01-01 (the TDMS epoch) to 1970-01-01.
const TDMS_TO_UNIX_S: i64 = 2_082_844_800;

/// A TDMS timestamp (i64 s since 1904-01-01 UTC, u64 2^-64 s fractions) as ns since the Unix
/// epoch, `None` where it does not fit an i64.
pub(super) fn timestamp_ns(secs_1904: i64, fraction: u64) -> Option<i64> {
    let (secs_1904, frac_ns) = split_ns(secs_1904, fraction)?;
    secs_1904
        .checked_sub(TDMS_TO_UNIX_S)?
        .checked_mul(1_000_000_000)?
        .checked_add(frac_ns)
}

/// Seconds and the fractions rounded to the nearest ns (writers that keep µs, as nptdms
/// does, store fractions just below the µs), `None` where the seconds overflow.
fn split_ns(secs_1904: i64, fraction: u64) -> Option<(i64, i64)> {
    let ns = ((u128::from(fraction) * 1_000_000_000 + (1u128 << 63)) >> 64) as i64;
    if ns >= 1_000_000_000 {
        Some((secs_1904.checked_add(1)?, ns - 1_000_000_000))
    } else {
        Some((secs_1904, ns))
    }
}

/// A TDMS timestamp as RFC 3339 (UTC, ns), also before 1970 or far out of the i64-ns range.
pub(super) fn timestamp_text(secs_1904: i64, fraction: u64) -> String {
    let (secs, frac_ns) = match split_ns(secs_1904, fraction) {
        Some((s, f)) => (i128::from(s), f),
        None => (i128::from(secs_1904) + 1, 0),
    };
    let secs = secs - i128::from(TDMS_TO_UNIX_S);
    let sod = secs.rem_euclid(86_400);
    // Seconds from an i64 count (plus one) over 86 400: the days fit an i64 with room.
    let days = i64::try_from(secs.div_euclid(86_400)).unwrap_or(i64::MAX);
    let (year, month, day) = crate::meta::civil_from_days(days);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{frac_ns:09}Z",
        sod / 3600,
        (sod / 60) % 60,
        sod % 60
    )
}

/// Reads a TDMS metadata block: every read is bounds-checked, errors name the file offset.
pub(super) struct Cursor<'a> {
    pub(super) buf: &'a [u8],
    pub(super) pos: usize,
    pub(super) big_endian: bool,
    /// File offset of `buf[0]`, for errors.
    pub(super) base: u64,
    pub(super) path: &'a Path,
}

impl<'a> Cursor<'a> {
    pub(super) fn error(&self, reason: impl Into<String>) -> DatasetError {
        DatasetError::TdmsFormat {
            path: self.path.to_path_buf(),
            offset: self.base + self.pos as u64,
            reason: reason.into(),
        }
    }

    pub(super) fn bytes(&mut self, n: u64) -> Result<&'a [u8]> {
        let left = (self.buf.len() - self.pos) as u64;
        if n > left {
            return Err(self.error(format!("{n} bytes needed, the metadata has {left} left")));
        }
        let start = self.pos;
        self.pos += n as usize;
        Ok(&self.buf[start..self.pos])
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N]> {
        let b = self.bytes(N as u64)?;
        let mut a = [0u8; N];
        a.copy_from_slice(b);
        if self.big_endian {
            a.reverse();
        }
        Ok(a)
    }

    pub(super) fn u8(&mut self) -> Result<u8> {
        Ok(self.array::<1>()?[0])
    }
    pub(super) fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.array()?))
    }
    pub(super) fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.array()?))
    }

    pub(super) fn string(&mut self) -> Result<String> {
        let n = self.u32()?;
        let b = self.bytes(u64::from(n))?;
        Ok(String::from_utf8_lossy(b).into_owned())
    }

    /// A timestamp value: (s since 1904, 2^-64 s fractions). Little-endian files store the
    /// fractions first.
    pub(super) fn timestamp(&mut self) -> Result<(i64, u64)> {
        Ok(if self.big_endian {
            let secs = i64::from_le_bytes(self.array()?);
            (secs, self.u64()?)
        } else {
            let frac = self.u64()?;
            (i64::from_le_bytes(self.array()?), frac)
        })
    }

    /// A property's value as text: integers and floats as Rust prints them (floats round-trip),
    /// booleans `true`/`false`, timestamps RFC 3339.
    pub(super) fn value_text(&mut self, code: u32) -> Result<String> {
        Ok(match DataType::from_code(code) {
            DataType::I8 => (self.u8()? as i8).to_string(),
            DataType::U8 => self.u8()?.to_string(),
            DataType::I16 => i16::from_le_bytes(self.array()?).to_string(),
            DataType::U16 => u16::from_le_bytes(self.array()?).to_string(),
            DataType::I32 => i32::from_le_bytes(self.array()?).to_string(),
            DataType::U32 => self.u32()?.to_string(),
            DataType::I64 => i64::from_le_bytes(self.array()?).to_string(),
            DataType::U64 => self.u64()?.to_string(),
            DataType::F32 => f32::from_le_bytes(self.array()?).to_string(),
            DataType::F64 => f64::from_le_bytes(self.array()?).to_string(),
            DataType::Str => self.string()?,
            DataType::Bool => (self.u8()? != 0).to_string(),
            DataType::Timestamp => {
                let (secs, frac) = self.timestamp()?;
                timestamp_text(secs, frac)
            }
            DataType::ComplexF32 => {
                let re = f32::from_le_bytes(self.array()?);
                let im = f32::from_le_bytes(self.array()?);
                format!("{re}{im:+}i")
            }
            DataType::ComplexF64 => {
                let re = f64::from_le_bytes(self.array()?);
                let im = f64::from_le_bytes(self.array()?);
                format!("{re}{im:+}i")
            }
            _ => return Err(self.error(format!("property of unknown data type 0x{code:X}"))),
        })
    }
}
