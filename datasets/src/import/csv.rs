//! CSV/TSV sources as DAQ software writes them: a preamble (LabVIEW's header block, `#` lines,
//! `key<TAB>value` lines) kept as properties, one header row, then one sample a row.
//!
//! - Delimiter: tab, `;`, `,` or runs of blanks, whichever splits the first data row into
//!   numbers in as many cells as the header row (the most cells wins). With any delimiter
//!   but `,`, a decimal comma (`1,5`) reads as a decimal point, as German DAQ software writes.
//! - Header: the last line before the first data row (a `#` comment line only when there is
//!   no other). `name[unit]` gives the channel's unit; a `Comment` column is ignored.
//! - Time: the column named `time`, `t`, `time_s`, `t_ms`, `timestamp`, `Time [s]`, `zeit`,
//!   `x_value` (LabVIEW), ... (case and unit aside), or the first column holding ISO 8601
//!   times (in `time`). Its unit is `s`, `ms`, `us`/`µs`, `ns` or `min`, from `[unit]`,
//!   `(unit)` or the name's suffix (`t_ms`). ISO times (`2025-06-01T14:30:00.25Z`, a space
//!   for the `T`, an offset or none = UTC) are absolute: they give the start time.
//! - Epoch times: a first time above 1e8 s (1973-03-03) is a Unix epoch time and gives the
//!   start. With a unit stated, that is the value in its unit (`[ms]` 1.7e12 is an epoch
//!   time, `[ms]` 2e8 is 55.6 h from the start); with none, a value above 1e8 has its unit
//!   told by its size: up to 1e11 s, 1e14 ms, 1e17 µs, above that ns. A start past what i64
//!   ns hold (year 2262, e.g. epoch ms under `[s]`) is an error. Plain decimal text is read
//!   exactly, so epoch times keep their ns and their differences.
//! - Rows: the time must increase from row to row (an error names the line); a line is at
//!   most 1 MiB (an error names the line: a crashed logger's NUL tail, a binary file).
//! - Cells: a cell that is no number in an imported column is an error naming its line and
//!   column; blank lines and `#` lines between rows are skipped.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use super::source::{Source, SourceChannel, SourceInfo, TimeBase};
use crate::error::{DatasetError, Result};

mod cells;
mod time;
use cells::{header_names, is_ignored, parse_number, property, split, trimmed, unit_of, unquote};
pub use time::parse_iso;
use time::{Decimal, EPOCH_THRESHOLD_S, epoch_ns, epoch_unit, is_time_name, time_unit};

/// Preamble lines read before giving up finding the first data row.
const MAX_PREAMBLE_LINES: usize = 5000;
/// Properties kept from the preamble.
const MAX_PROPERTIES: usize = 200;
/// The longest line read (a NUL-filled tail of a crashed logger, a binary file named .csv).
const MAX_LINE_BYTES: usize = 1 << 20;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Delim {
    Tab,
    Semicolon,
    Comma,
    Blanks,
}

impl Delim {
    const ALL: [Delim; 4] = [Delim::Tab, Delim::Semicolon, Delim::Comma, Delim::Blanks];
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Column {
    Time,
    /// Value channel `i` of the source.
    Value(usize),
    Ignored,
}

/// The time of the first row: a number (in its unit; also as a [`Decimal`], if it is one, for
/// exact differences of epoch times) or ns since the epoch (ISO text).
#[derive(Debug, Clone, Copy, PartialEq)]
enum FirstTime {
    Number(f64, Option<Decimal>),
    Iso(i128),
}

/// A CSV/TSV file read row by row.
#[derive(Debug)]
pub struct CsvSource {
    path: PathBuf,
    reader: BufReader<std::fs::File>,
    info: SourceInfo,
    delim: Delim,
    columns: Vec<Column>,
    /// Per value channel, its column.
    channel_column: Vec<usize>,
    /// The time column and its factor to seconds.
    time_column: Option<(usize, f64)>,
    /// The first data row, read while finding the header, with its line number.
    pending: Option<(u64, String)>,
    line_no: u64,
    first_time: Option<FirstTime>,
    last_time: Option<f64>,
    raw: Vec<u8>,
}

/// Opens a CSV/TSV file and reads its preamble and header.
pub fn open_source(path: &Path) -> Result<CsvSource> {
    let file = crate::open_input(path)?;
    let mut reader = BufReader::with_capacity(1 << 16, file);
    let mut raw = Vec::new();
    let mut line_no = 0u64;
    let mut preamble: Vec<(u64, String)> = Vec::new();
    let header_error = |reason: String| DatasetError::SourceHeader {
        path: path.to_path_buf(),
        reason,
    };
    loop {
        let Some(line) = read_line(&mut reader, &mut raw, path, line_no + 1)? else {
            return Err(header_error(if preamble.is_empty() {
                "the file is empty".into()
            } else {
                "no data rows (no line of numbers under a header row)".into()
            }));
        };
        line_no += 1;
        let line = if line_no == 1 {
            line.trim_start_matches('\u{feff}').to_owned()
        } else {
            line
        };
        if line.trim().is_empty() {
            continue;
        }
        if !line.trim_start().starts_with('#') {
            if let Some((delim, header)) = data_row(&line, &preamble) {
                return build(path, reader, raw, line_no, line, delim, header, &preamble);
            }
        }
        preamble.push((line_no, line));
        if preamble.len() > MAX_PREAMBLE_LINES {
            return Err(header_error(format!(
                "no data rows in the first {MAX_PREAMBLE_LINES} lines"
            )));
        }
    }
}

/// Whether `line` is the first data row: it splits into numbers (or ISO times) under some
/// delimiter, as many as the header row above it has names. Returns the delimiter and the
/// header row's index in `preamble`.
fn data_row(line: &str, preamble: &[(u64, String)]) -> Option<(Delim, usize)> {
    let header_at = preamble
        .iter()
        .rposition(|(_, l)| !l.trim_start().starts_with('#'))
        .or_else(|| preamble.len().checked_sub(1))?;
    let header = header_text(&preamble[header_at].1);
    let mut best: Option<(Delim, usize)> = None;
    for delim in Delim::ALL {
        let cells = trimmed(split(line, delim));
        if cells.is_empty()
            || !cells
                .iter()
                .all(|c| parse_number(c, delim).is_some() || parse_iso(c).is_some())
        {
            continue;
        }
        let names = header_names(header, delim);
        let extra_ok = names.len() >= cells.len() && names[cells.len()..].iter().all(|n| is_ignored(n));
        if extra_ok && best.is_none_or(|(_, n)| names.len() > n) {
            best = Some((delim, names.len()));
        }
    }
    best.map(|(d, _)| (d, header_at))
}

fn header_text(line: &str) -> &str {
    let t = line.trim_start();
    t.strip_prefix('#').unwrap_or(line).trim()
}

#[allow(clippy::too_many_arguments)]
fn build(
    path: &Path,
    reader: BufReader<std::fs::File>,
    raw: Vec<u8>,
    line_no: u64,
    first_row: String,
    delim: Delim,
    header_at: usize,
    preamble: &[(u64, String)],
) -> Result<CsvSource> {
    let header_error = |reason: String| DatasetError::SourceHeader {
        path: path.to_path_buf(),
        reason,
    };
    let names = header_names(header_text(&preamble[header_at].1), delim);
    let first_cells = trimmed(split(&first_row, delim));
    let mut columns = Vec::with_capacity(names.len());
    let mut channels = Vec::new();
    let mut channel_column = Vec::new();
    let mut time_column = None;
    for (i, raw_name) in names.iter().enumerate() {
        let (name, unit) = unit_of(raw_name);
        let cell = first_cells.get(i).copied().unwrap_or("");
        let iso = parse_number(cell, delim).is_none() && parse_iso(cell).is_some();
        if is_ignored(raw_name) {
            columns.push(Column::Ignored);
        } else if time_column.is_none() && (iso || is_time_name(&name)) {
            let factor = if iso {
                1.0
            } else {
                let unit = time_unit(&name, unit.as_deref()).ok_or_else(|| {
                    header_error(format!(
                        "time column {raw_name:?}: unit {:?} is not s, ms, us, ns or min",
                        unit.as_deref().unwrap_or("")
                    ))
                })?;
                // No unit given: an epoch time's unit is told by its size.
                match parse_number(cell, delim).and_then(epoch_unit) {
                    Some(to_s) if !unit.stated => to_s,
                    _ => unit.to_s,
                }
            };
            time_column = Some((i, factor));
            columns.push(Column::Time);
        } else {
            let name = if name.is_empty() {
                format!("column_{}", i + 1)
            } else {
                name
            };
            columns.push(Column::Value(channels.len()));
            channel_column.push(i);
            channels.push(SourceChannel {
                name,
                unit,
                ..SourceChannel::default()
            });
        }
    }
    let mut properties = BTreeMap::new();
    for (_, line) in preamble[..header_at].iter() {
        if properties.len() >= MAX_PROPERTIES {
            break;
        }
        if let Some((k, v)) = property(line, delim) {
            properties.entry(format!("preamble/{k}")).or_insert(v);
        }
    }
    let format = if delim == Delim::Tab { "tsv" } else { "csv" };
    properties.insert("delimiter".into(), format!("{delim:?}").to_lowercase());
    let mut source = CsvSource {
        path: path.to_path_buf(),
        reader,
        info: SourceInfo {
            format,
            channels,
            time: if time_column.is_some() {
                TimeBase::Column
            } else {
                TimeBase::Unknown
            },
            start_time_ns: None,
            properties,
        },
        delim,
        columns,
        channel_column,
        time_column,
        pending: Some((line_no, first_row.clone())),
        line_no,
        first_time: None,
        last_time: None,
        raw,
    };
    // The start time is known from the first row; the row itself is read again by read_rows.
    if let Some((col, factor)) = source.time_column {
        let cell = first_cells.get(col).copied().unwrap_or("");
        source.info.start_time_ns = source.absolute_start(cell, factor, line_no)?;
    }
    Ok(source)
}

impl CsvSource {
    fn absolute_start(&self, cell: &str, factor: f64, line: u64) -> Result<Option<i64>> {
        if let Some(v) = parse_number(cell, self.delim) {
            let s = v * factor;
            if s.is_nan() || s <= EPOCH_THRESHOLD_S {
                return Ok(None);
            }
            // Exact from the text where it can be; f64 would round epoch ns.
            let ns_per_unit = (factor * 1e9).round() as i128;
            let exact = Decimal::parse(cell)
                .and_then(|d| d.ns(ns_per_unit))
                .map(|ns| i64::try_from(ns).ok());
            return exact
                .unwrap_or_else(|| epoch_ns(s))
                .map(Some)
                .ok_or_else(|| DatasetError::SourceTime {
                    path: self.path.clone(),
                    line,
                    reason: format!("{cell} is {s:e} s after 1970, past the year 2262 (is its unit right?)"),
                });
        }
        match parse_iso(cell) {
            Some(ns) => Ok(i64::try_from(ns).ok()),
            None => Err(self.cell_error(line, self.time_column.map_or(0, |t| t.0), cell)),
        }
    }

    fn cell_error(&self, line: u64, column: usize, text: &str) -> DatasetError {
        let name = match self.columns.get(column) {
            Some(Column::Value(i)) => self.info.channels[*i].name.clone(),
            _ => "time".into(),
        };
        DatasetError::SourceCell {
            path: self.path.clone(),
            line,
            column: column + 1,
            name,
            text: text.to_owned(),
        }
    }

    /// The next data line (not blank, not `#`), with its number.
    fn next_row(&mut self) -> Result<Option<(u64, String)>> {
        if let Some(p) = self.pending.take() {
            return Ok(Some(p));
        }
        loop {
            let next = self.line_no + 1;
            let Some(line) = read_line(&mut self.reader, &mut self.raw, &self.path, next)? else {
                return Ok(None);
            };
            self.line_no += 1;
            let t = line.trim_start();
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            return Ok(Some((self.line_no, line)));
        }
    }

    fn row_time(&mut self, line: u64, cell: &str, factor: f64) -> Result<f64> {
        let col = self.time_column.map_or(0, |t| t.0);
        let t = match self.first_time {
            None | Some(FirstTime::Number(..)) if parse_number(cell, self.delim).is_some() => {
                let v = parse_number(cell, self.delim).unwrap_or(0.0);
                let dec = Decimal::parse(cell);
                match self.first_time {
                    Some(FirstTime::Number(v0, d0)) => {
                        let exact = dec.zip(d0).and_then(|(d, d0)| d.minus(d0));
                        exact.unwrap_or(v - v0) * factor
                    }
                    _ => {
                        self.first_time = Some(FirstTime::Number(v, dec));
                        0.0
                    }
                }
            }
            None | Some(FirstTime::Iso(_)) if parse_iso(cell).is_some() => {
                let ns = parse_iso(cell).unwrap_or(0);
                match self.first_time {
                    Some(FirstTime::Iso(ns0)) => (ns - ns0) as f64 * 1e-9,
                    _ => {
                        self.first_time = Some(FirstTime::Iso(ns));
                        0.0
                    }
                }
            }
            _ => return Err(self.cell_error(line, col, cell)),
        };
        if !t.is_finite() {
            return Err(self.cell_error(line, col, cell));
        }
        if let Some(last) = self.last_time {
            if t < last {
                return Err(DatasetError::SourceTime {
                    path: self.path.clone(),
                    line,
                    reason: format!(
                        "goes backwards ({cell}, {:.9} s after the first row, after {last:.9} s)",
                        t
                    ),
                });
            }
            if t == last {
                return Err(DatasetError::SourceTime {
                    path: self.path.clone(),
                    line,
                    reason: format!("does not increase ({cell} twice)"),
                });
            }
        }
        self.last_time = Some(t);
        Ok(t)
    }
}

impl Source for CsvSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn read_rows(
        &mut self,
        selected: &[usize],
        max_rows: usize,
        times: &mut Vec<f64>,
        values: &mut Vec<f64>,
    ) -> Result<usize> {
        let mut rows = 0;
        while rows < max_rows {
            let Some((line, text)) = self.next_row()? else {
                break;
            };
            let cells = trimmed(split(&text, self.delim));
            if cells.len() > self.columns.len() {
                return Err(DatasetError::SourceRow {
                    path: self.path.clone(),
                    line,
                    expected: self.columns.len(),
                    got: cells.len(),
                });
            }
            let cell = |i: usize| cells.get(i).copied().unwrap_or("");
            if let Some((col, factor)) = self.time_column {
                let t = self.row_time(line, cell(col), factor)?;
                times.push(t);
            }
            for &ch in selected {
                let col = self.channel_column[ch];
                let text = cell(col);
                match parse_number(text, self.delim) {
                    Some(v) => values.push(v),
                    None => return Err(self.cell_error(line, col, text)),
                }
            }
            rows += 1;
        }
        Ok(rows)
    }
}

/// Line `line_no` without its end, or `None` at the end of the file; a line longer than
/// [`MAX_LINE_BYTES`] is an error. Text that is no UTF-8 is read as Latin-1 (as older Windows
/// DAQ software writes `µs`).
fn read_line(
    reader: &mut impl BufRead,
    raw: &mut Vec<u8>,
    path: &Path,
    line_no: u64,
) -> Result<Option<String>> {
    raw.clear();
    // The line, its `\r\n` and one byte more tell a line that is too long.
    let limit = MAX_LINE_BYTES as u64 + 3;
    let n = reader
        .by_ref()
        .take(limit)
        .read_until(b'\n', raw)
        .map_err(|source| DatasetError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    if n == 0 {
        return Ok(None);
    }
    let ends = raw.ends_with(b"\n");
    if ends {
        raw.pop();
    }
    if raw.ends_with(b"\r") {
        raw.pop();
    }
    if raw.len() > MAX_LINE_BYTES || (!ends && n as u64 == limit) {
        return Err(DatasetError::SourceLineTooLong {
            path: path.to_path_buf(),
            line: line_no,
            max_bytes: MAX_LINE_BYTES,
        });
    }
    while matches!(raw.last(), Some(b'\n' | b'\r')) {
        raw.pop();
    }
    Ok(Some(match std::str::from_utf8(raw) {
        Ok(s) => s.to_owned(),
        Err(_) => raw.iter().map(|&b| char::from(b)).collect(),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A line is read at most `MAX_LINE_BYTES` (and a few) at a time: 64 MiB with no line end
    /// is an error naming the line, with the buffer still small.
    #[test]
    fn a_line_is_read_bounded() {
        let mut reader = BufReader::new(std::io::repeat(0).take(64 << 20));
        let mut raw = Vec::new();
        let e = read_line(&mut reader, &mut raw, Path::new("x.csv"), 7).unwrap_err();
        assert!(matches!(
            e,
            DatasetError::SourceLineTooLong {
                line: 7,
                max_bytes: MAX_LINE_BYTES,
                ..
            }
        ));
        assert!(raw.len() <= MAX_LINE_BYTES + 3, "{}", raw.len());
        let text = vec![b'1'; MAX_LINE_BYTES];
        let bytes = [&text[..], b"\r\n2\n"].concat();
        let mut reader = BufReader::new(bytes.as_slice());
        let line = read_line(&mut reader, &mut raw, Path::new("x.csv"), 1).unwrap();
        assert_eq!(line.map(|l| l.len()), Some(MAX_LINE_BYTES));
        let line = read_line(&mut reader, &mut raw, Path::new("x.csv"), 2).unwrap();
        assert_eq!(line.as_deref(), Some("2"));
    }

    /// A preamble cell that is almost a time with non-ASCII text (it panicked in `parse_iso`).
    #[test]
    fn a_preamble_cell_with_non_ascii_is_no_data_row() {
        let preamble = [(1, "time\tx".to_owned())];
        assert_eq!(data_row("2025-06-01T14:30+€a\t1", &preamble), None);
        assert_eq!(data_row("2025-06-01T14:30+€a", &preamble), None);
        assert_eq!(data_row("0,5\t1", &preamble), Some((Delim::Tab, 0)));
    }
}
