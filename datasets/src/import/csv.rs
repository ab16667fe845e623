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
//!   times. Its unit is `s`, `ms`, `us`/`µs`, `ns` or `min` (from `[unit]` or the name's
//!   suffix, default s). ISO times (`2025-06-01T14:30:00.25Z`, a space for the `T`, an
//!   offset or none = UTC) and numbers above 1e8 s (Unix epoch times) are absolute: they give
//!   the start time. The time must increase from row to row (an error names the line).
//! - Cells: a cell that is no number in an imported column is an error naming its line and
//!   column; blank lines and `#` lines between rows are skipped.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use super::source::{Source, SourceChannel, SourceInfo, TimeBase};
use crate::error::{DatasetError, Result};

/// Preamble lines read before giving up finding the first data row.
const MAX_PREAMBLE_LINES: usize = 5000;
/// Properties kept from the preamble.
const MAX_PROPERTIES: usize = 200;
/// A numeric time column above this many seconds is a Unix epoch time (1973-03-03).
const EPOCH_THRESHOLD_S: f64 = 1e8;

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

/// The time of the first row: a number (in its unit) or ns since the epoch (ISO text).
#[derive(Debug, Clone, Copy, PartialEq)]
enum FirstTime {
    Number(f64),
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
        let Some(line) = read_line(&mut reader, &mut raw, path)? else {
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
                time_factor(&name, unit.as_deref()).ok_or_else(|| {
                    header_error(format!(
                        "time column {raw_name:?}: unit {:?} is not s, ms, us, ns or min",
                        unit.as_deref().unwrap_or("")
                    ))
                })?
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
            return Ok((s > EPOCH_THRESHOLD_S && s < 1e13).then(|| (s * 1e9).round() as i64));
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
            let Some(line) = read_line(&mut self.reader, &mut self.raw, &self.path)? else {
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
            None | Some(FirstTime::Number(_)) if parse_number(cell, self.delim).is_some() => {
                let v = parse_number(cell, self.delim).unwrap_or(0.0);
                match self.first_time {
                    Some(FirstTime::Number(v0)) => (v - v0) * factor,
                    _ => {
                        self.first_time = Some(FirstTime::Number(v));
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

/// One line without its end, or `None` at the end of the file. Text that is no UTF-8 is read
/// as Latin-1 (as older Windows DAQ software writes `µs`).
fn read_line(reader: &mut impl BufRead, raw: &mut Vec<u8>, path: &Path) -> Result<Option<String>> {
    raw.clear();
    let n = reader.read_until(b'\n', raw).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if n == 0 {
        return Ok(None);
    }
    while matches!(raw.last(), Some(b'\n' | b'\r')) {
        raw.pop();
    }
    Ok(Some(match std::str::from_utf8(raw) {
        Ok(s) => s.to_owned(),
        Err(_) => raw.iter().map(|&b| char::from(b)).collect(),
    }))
}

/// Splits a line at a delimiter (`"` quotes a cell holding the delimiter).
fn split(line: &str, delim: Delim) -> Vec<&str> {
    let sep = match delim {
        Delim::Tab => '\t',
        Delim::Semicolon => ';',
        Delim::Comma => ',',
        Delim::Blanks => return line.split_whitespace().collect(),
    };
    let mut cells = Vec::new();
    let mut start = 0;
    let mut quoted = false;
    for (i, c) in line.char_indices() {
        if c == '"' {
            quoted = !quoted;
        } else if c == sep && !quoted {
            cells.push(&line[start..i]);
            start = i + 1;
        }
    }
    cells.push(&line[start..]);
    cells
}

/// A header row's names: with blanks as the delimiter, a `[unit]` stays with its name.
fn split_header(line: &str, delim: Delim) -> Vec<String> {
    let cells = split(line, delim);
    if delim != Delim::Blanks {
        return cells.into_iter().map(|c| unquote(c).to_owned()).collect();
    }
    let mut names: Vec<String> = Vec::new();
    for c in cells {
        match names.last_mut() {
            Some(last) if c.starts_with('[') => {
                last.push(' ');
                last.push_str(c);
            }
            _ => names.push(c.to_owned()),
        }
    }
    names
}

/// Cells trimmed and unquoted, without the empty cells at the end of the row.
fn trimmed(cells: Vec<&str>) -> Vec<&str> {
    let mut cells: Vec<&str> = cells.into_iter().map(unquote).collect();
    while cells.last().is_some_and(|c| c.is_empty()) {
        cells.pop();
    }
    cells
}

/// A header row's names, without the empty names at its end.
fn header_names(line: &str, delim: Delim) -> Vec<String> {
    let mut names = split_header(line, delim);
    while names.last().is_some_and(|c| c.trim().is_empty()) {
        names.pop();
    }
    names
}

fn unquote(cell: &str) -> &str {
    let c = cell.trim();
    c.strip_prefix('"')
        .and_then(|c| c.strip_suffix('"'))
        .unwrap_or(c)
        .trim()
}

fn is_ignored(name: &str) -> bool {
    matches!(
        unquote(name).to_ascii_lowercase().as_str(),
        "comment" | "comments" | ""
    )
}

/// A number, with a decimal comma where the delimiter is not the comma.
fn parse_number(cell: &str, delim: Delim) -> Option<f64> {
    let c = unquote(cell);
    if c.is_empty() {
        return None;
    }
    if delim != Delim::Comma && c.contains(',') {
        if c.matches(',').count() != 1 || c.contains('.') {
            return None;
        }
        return c.replace(',', ".").parse().ok();
    }
    c.parse().ok()
}

/// `name[unit]` -> (name, unit).
fn unit_of(raw: &str) -> (String, Option<String>) {
    let raw = unquote(raw);
    if let (Some(open), true) = (raw.find('['), raw.ends_with(']')) {
        let unit = raw[open + 1..raw.len() - 1].trim();
        return (
            raw[..open].trim().to_owned(),
            (!unit.is_empty()).then(|| unit.to_owned()),
        );
    }
    (raw.to_owned(), None)
}

/// The name without a `(unit)` at its end, lower case.
fn bare_name(name: &str) -> String {
    let n = name.trim();
    let n = match (n.rfind('('), n.ends_with(')')) {
        (Some(open), true) => n[..open].trim(),
        _ => n,
    };
    n.to_lowercase()
}

fn is_time_name(name: &str) -> bool {
    matches!(
        bare_name(name).as_str(),
        "time"
            | "t"
            | "time_s"
            | "t_s"
            | "time_ms"
            | "t_ms"
            | "time_us"
            | "t_us"
            | "time_ns"
            | "t_ns"
            | "timestamp"
            | "time stamp"
            | "datetime"
            | "date/time"
            | "date_time"
            | "zeit"
            | "x_value"
            | "elapsed"
            | "elapsed time"
            | "relative time"
    )
}

/// Factor from the time column's unit to seconds.
fn time_factor(name: &str, unit: Option<&str>) -> Option<f64> {
    let lower = name.trim().to_lowercase();
    let from_parens = lower
        .strip_suffix(')')
        .and_then(|n| n.rsplit_once('('))
        .map(|(_, u)| u.trim().to_owned());
    let name = bare_name(name);
    let unit = unit.map(str::to_owned).or(from_parens).unwrap_or_else(|| {
        if name.ends_with("_ms") {
            "ms".into()
        } else if name.ends_with("_us") {
            "us".into()
        } else if name.ends_with("_ns") {
            "ns".into()
        } else {
            "s".into()
        }
    });
    match unit.trim() {
        "s" | "sec" | "secs" | "seconds" => Some(1.0),
        "ms" => Some(1e-3),
        "us" | "µs" | "μs" => Some(1e-6),
        "ns" => Some(1e-9),
        "min" => Some(60.0),
        _ => None,
    }
}

/// A preamble line as a property: `key<delim>value`, `# key: value`, `key = value`.
fn property(line: &str, delim: Delim) -> Option<(String, String)> {
    let t = line.trim().trim_start_matches('#').trim();
    let (k, v) = split_once_any(t, delim)?;
    let (k, v) = (unquote(k), unquote(v));
    (!k.is_empty() && !v.is_empty() && k.len() <= 64).then(|| (k.to_owned(), v.to_owned()))
}

fn split_once_any(t: &str, delim: Delim) -> Option<(&str, &str)> {
    let sep = match delim {
        Delim::Tab => "\t",
        Delim::Semicolon => ";",
        Delim::Comma => ",",
        Delim::Blanks => " ",
    };
    t.split_once('\t')
        .or_else(|| t.split_once(sep))
        .or_else(|| t.split_once(':'))
        .or_else(|| t.split_once('='))
}

/// ISO 8601 date and time: `YYYY-MM-DD[T ]hh:mm[:ss[.frac]][Z|±hh[:mm]]`, no zone = UTC; ns
/// since the Unix epoch.
pub fn parse_iso(cell: &str) -> Option<i128> {
    let c = unquote(cell);
    if c.len() < 16 || c.as_bytes().get(10).is_none_or(|b| *b != b'T' && *b != b' ') {
        return None;
    }
    let day = crate::meta::civil_day(&c[..10])?;
    let rest = &c[11..];
    let (clock, zone_s) = match rest.find(['Z', 'z', '+', '-']) {
        Some(i) => {
            let zone = &rest[i..];
            let off = if zone.eq_ignore_ascii_case("z") {
                0
            } else {
                let sign = if zone.starts_with('-') { -1 } else { 1 };
                let z = zone[1..].replace(':', "");
                if z.len() != 4 && z.len() != 2 {
                    return None;
                }
                let h: i64 = z[..2].parse().ok()?;
                let m: i64 = if z.len() == 4 { z[2..].parse().ok()? } else { 0 };
                sign * (h * 3600 + m * 60)
            };
            (&rest[..i], off)
        }
        None => (rest, 0),
    };
    let mut parts = clock.splitn(3, ':');
    let h: i64 = parts.next()?.parse().ok()?;
    let m: i64 = parts.next()?.parse().ok()?;
    let (s, frac_ns) = match parts.next() {
        None => (0, 0),
        Some(sec) => {
            let (whole, frac) = sec.split_once(['.', ',']).unwrap_or((sec, ""));
            if whole.len() != 2 || frac.len() > 9 || !frac.bytes().all(|b| b.is_ascii_digit()) {
                return None;
            }
            let s: i64 = whole.parse().ok()?;
            let ns: i64 = if frac.is_empty() {
                0
            } else {
                format!("{frac:0<9}").parse().ok()?
            };
            (s, ns)
        }
    };
    if h > 23 || m > 59 || s > 60 {
        return None;
    }
    let secs = day * 86_400 + h * 3600 + m * 60 + s - zone_s;
    Some(i128::from(secs) * 1_000_000_000 + i128::from(frac_ns))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_times_and_decimal_commas() {
        // date -u -d 2025-06-01T14:30:00Z +%s -> 1748788200
        let base = 1_748_788_200i128 * 1_000_000_000;
        assert_eq!(parse_iso("2025-06-01T14:30:00Z"), Some(base));
        assert_eq!(parse_iso("2025-06-01 14:30:00.25"), Some(base + 250_000_000));
        assert_eq!(parse_iso("2025-06-01T16:30:00.000000001+02:00"), Some(base + 1));
        assert_eq!(parse_iso("2025-06-01T14:30"), Some(base));
        assert_eq!(parse_iso("2025-06-31T14:30:00"), None);
        assert_eq!(parse_iso("1.5"), None);
        assert_eq!(parse_number("1,5", Delim::Semicolon), Some(1.5));
        assert_eq!(parse_number("1,5", Delim::Comma), None);
        assert_eq!(parse_number("1,000.5", Delim::Tab), None);
        assert_eq!(parse_number("\"-2e-3\"", Delim::Comma), Some(-2e-3));
    }

    #[test]
    fn header_units_and_time_names() {
        assert_eq!(unit_of("Time [s]"), ("Time".into(), Some("s".into())));
        assert_eq!(unit_of("\"AI 1 [V]\""), ("AI 1".into(), Some("V".into())));
        assert!(is_time_name("Time") && is_time_name("X_Value") && is_time_name("Zeit"));
        assert!(!is_time_name("base_angle_rad"));
        assert_eq!(time_factor("t_ms", None), Some(1e-3));
        assert_eq!(time_factor("Time (ms)", None), Some(1e-3));
        assert_eq!(time_factor("Time", Some("µs")), Some(1e-6));
        assert_eq!(time_factor("Time", Some("h")), None);
        assert_eq!(
            split_header("Time [s]   Voltage [V]  x", Delim::Blanks),
            ["Time [s]", "Voltage [V]", "x"]
        );
        assert_eq!(split("\"a,b\",c", Delim::Comma), ["\"a,b\"", "c"]);
    }
}
