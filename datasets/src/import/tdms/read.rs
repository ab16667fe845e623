//! Reading values: positioned reads through a few reused windows (never the whole file), bulk
//! conversion of raw values to f64, and NI's linear and polynomial scaling.

use std::collections::BTreeMap;
use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::Path;

use super::types::DataType;
use crate::error::{IoContext, Result};

/// Bytes a window holds; a read larger than half of it goes straight to its own buffer.
const WINDOW: usize = 1 << 20;
const MAX_WINDOWS: usize = 32;

struct Window {
    start: u64,
    data: Vec<u8>,
    used: u64,
}

/// A few windows onto the file, refilled least-recently-used first: interleaved data and
/// small contiguous segments are served from one window for all channels, one large
/// contiguous segment by a window per channel. Memory: at most `MAX_WINDOWS` × 1 MiB.
pub(super) struct Windows {
    windows: Vec<Window>,
    count: usize,
    direct: Vec<u8>,
    tick: u64,
    file_len: u64,
}

impl Windows {
    pub(super) fn new(channels: usize, file_len: u64) -> Windows {
        Windows {
            windows: Vec::new(),
            count: (channels + 1).min(MAX_WINDOWS),
            direct: Vec::new(),
            tick: 0,
            file_len,
        }
    }

    /// The file's bytes `[at, at + len)` (the caller has checked them against the file size).
    pub(super) fn get(&mut self, file: &File, path: &Path, at: u64, len: usize) -> Result<&[u8]> {
        self.tick += 1;
        let end = at.saturating_add(len as u64);
        if end > self.file_len {
            return Err(crate::error::DatasetError::Truncated {
                path: path.to_path_buf(),
                valid_bytes: self.file_len,
            });
        }
        if let Some(i) = self
            .windows
            .iter()
            .position(|w| w.start <= at && end <= w.start + w.data.len() as u64)
        {
            let w = &mut self.windows[i];
            w.used = self.tick;
            let from = (at - w.start) as usize;
            return Ok(&w.data[from..from + len]);
        }
        if len > WINDOW / 2 {
            self.direct.resize(len, 0);
            file.read_exact_at(&mut self.direct, at).at(path)?;
            return Ok(&self.direct);
        }
        let size = (self.file_len - at).min(WINDOW as u64) as usize;
        let i = if self.windows.len() < self.count {
            self.windows.push(Window {
                start: 0,
                data: Vec::new(),
                used: 0,
            });
            self.windows.len() - 1
        } else {
            let mut oldest = 0;
            for (i, w) in self.windows.iter().enumerate() {
                if w.used < self.windows[oldest].used {
                    oldest = i;
                }
            }
            oldest
        };
        let w = &mut self.windows[i];
        w.data.resize(size.max(len), 0);
        w.start = at;
        w.used = self.tick;
        if let Err(e) = file.read_exact_at(&mut w.data, at).at(path) {
            w.data.clear();
            return Err(e);
        }
        Ok(&w.data[..len])
    }
}

macro_rules! decode_with {
    ($convert:expr, $n:literal, $src:expr, $stride:expr, $rows:expr) => {{
        if $stride == $n {
            // Contiguous values: fixed-size chunks, no bounds to check per value.
            for (o, c) in $rows.zip($src.chunks_exact($n)) {
                if let Some(b) = c.first_chunk::<$n>() {
                    *o = $convert(*b) as f64;
                }
            }
        } else {
            for (o, c) in $rows.zip($src.chunks($stride)) {
                if let Some(b) = c.first_chunk::<$n>() {
                    *o = $convert(*b) as f64;
                }
            }
        }
    }};
}

macro_rules! decode_as {
    ($t:ty, $n:literal, $src:expr, $stride:expr, $out:expr, $k:expr, $be:expr) => {{
        let rows = $out.iter_mut().step_by($k);
        if $be {
            decode_with!(<$t>::from_be_bytes, $n, $src, $stride, rows)
        } else {
            decode_with!(<$t>::from_le_bytes, $n, $src, $stride, rows)
        }
    }};
}

/// Converts the values in `src` (the first at its start, then one each `stride` bytes) to
/// f64 into `out[0]`, `out[k]`, `out[2k]`, ... (one column of row-major rows).
pub(super) fn decode(
    data_type: DataType,
    big_endian: bool,
    src: &[u8],
    stride: usize,
    out: &mut [f64],
    k: usize,
) {
    let s = stride.max(1);
    match data_type {
        DataType::I8 => decode_as!(i8, 1, src, s, out, k, big_endian),
        DataType::U8 => decode_as!(u8, 1, src, s, out, k, big_endian),
        DataType::I16 => decode_as!(i16, 2, src, s, out, k, big_endian),
        DataType::U16 => decode_as!(u16, 2, src, s, out, k, big_endian),
        DataType::I32 => decode_as!(i32, 4, src, s, out, k, big_endian),
        DataType::U32 => decode_as!(u32, 4, src, s, out, k, big_endian),
        DataType::I64 => decode_as!(i64, 8, src, s, out, k, big_endian),
        DataType::U64 => decode_as!(u64, 8, src, s, out, k, big_endian),
        DataType::F32 => decode_as!(f32, 4, src, s, out, k, big_endian),
        DataType::F64 => decode_as!(f64, 8, src, s, out, k, big_endian),
        _ => {}
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Step {
    Linear {
        slope: f64,
        intercept: f64,
    },
    /// Coefficients of x^0, x^1, ...
    Polynomial(Vec<f64>),
}

/// NI scaling of a channel: the steps from the raw value to the scaled one.
#[derive(Debug, Clone, PartialEq, Default)]
pub(super) struct Scaling {
    steps: Vec<Step>,
}

const RAW_INPUT: u64 = 0xFFFF_FFFF;

impl Scaling {
    pub(super) fn is_identity(&self) -> bool {
        self.steps.is_empty()
    }

    /// Scales every `k`-th value of `col` (one column of row-major rows).
    pub(super) fn apply(&self, col: &mut [f64], k: usize) {
        for step in &self.steps {
            match step {
                Step::Linear { slope, intercept } => {
                    for v in col.iter_mut().step_by(k) {
                        *v = *v * slope + intercept;
                    }
                }
                Step::Polynomial(c) => {
                    for v in col.iter_mut().step_by(k) {
                        let x = *v;
                        *v = c.iter().rev().fold(0.0, |acc, a| acc * x + a);
                    }
                }
            }
        }
    }

    /// The scaling NI's properties describe, from the channel's, else its group's, else the
    /// file's properties (as nptdms looks for it); `Err(what)` for a scaling not supported.
    /// A scale without a type is a DAQmx scaler's data (`daqmx`): the raw values read.
    pub(super) fn from_properties(
        levels: [&BTreeMap<String, String>; 3],
        daqmx: bool,
    ) -> Result<Scaling, String> {
        for props in levels {
            if let Some(s) = Self::from_level(props, daqmx)? {
                return Ok(s);
            }
        }
        Ok(Scaling::default())
    }

    fn from_level(p: &BTreeMap<String, String>, daqmx: bool) -> Result<Option<Scaling>, String> {
        let count = match p.get("NI_Number_Of_Scales") {
            Some(n) => n
                .trim()
                .parse::<u64>()
                .map_err(|_| format!("NI_Number_Of_Scales {n:?}"))?,
            None => match p
                .keys()
                .filter_map(|k| {
                    k.strip_prefix("NI_Scale[")?
                        .strip_suffix("]_Scale_Type")?
                        .parse::<u64>()
                        .ok()
                })
                .max()
            {
                Some(m) => m + 1,
                None => return Ok(None),
            },
        };
        if count == 0 || p.get("NI_Scaling_Status").is_some_and(|s| s == "scaled") {
            return Ok(None);
        }
        let num = |key: String| -> Result<f64, String> {
            let v = p.get(&key).ok_or_else(|| format!("scaling without {key}"))?;
            v.trim()
                .parse::<f64>()
                .map_err(|_| format!("scaling {key} = {v:?}"))
        };
        let mut steps = Vec::new();
        let mut index = count - 1;
        loop {
            if steps.len() as u64 >= count {
                return Err("a scaling whose scales form a loop".into());
            }
            let Some(kind) = p.get(&format!("NI_Scale[{index}]_Scale_Type")) else {
                if daqmx {
                    break;
                }
                return Err(format!("a scaling whose NI_Scale[{index}] has no type"));
            };
            let (step, source_key) = match kind.as_str() {
                "Linear" => (
                    Step::Linear {
                        slope: num(format!("NI_Scale[{index}]_Linear_Slope"))?,
                        intercept: num(format!("NI_Scale[{index}]_Linear_Y_Intercept"))?,
                    },
                    format!("NI_Scale[{index}]_Linear_Input_Source"),
                ),
                "Polynomial" => {
                    let n = match p.get(&format!("NI_Scale[{index}]_Polynomial_Coefficients_Size")) {
                        Some(n) => n
                            .trim()
                            .parse::<usize>()
                            .map_err(|_| format!("polynomial size {n:?}"))?,
                        None => 4,
                    };
                    if n > 64 {
                        return Err(format!("a polynomial scaling of {n} coefficients"));
                    }
                    let c = (0..n)
                        .map(|i| num(format!("NI_Scale[{index}]_Polynomial_Coefficients[{i}]")))
                        .collect::<Result<Vec<_>, _>>()?;
                    (
                        Step::Polynomial(c),
                        format!("NI_Scale[{index}]_Polynomial_Input_Source"),
                    )
                }
                other => return Err(format!("NI scale type {other:?}")),
            };
            steps.push(step);
            let source = match p.get(&source_key) {
                Some(s) => s
                    .trim()
                    .parse::<u64>()
                    .map_err(|_| format!("{source_key} = {s:?}"))?,
                None => RAW_INPUT,
            };
            if source == RAW_INPUT {
                break;
            }
            if source >= count {
                return Err(format!("{source_key} = {source}, beyond the {count} scales"));
            }
            index = source;
        }
        steps.reverse();
        Ok(Some(Scaling { steps }))
    }
}
