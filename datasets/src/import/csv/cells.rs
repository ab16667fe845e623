//! Cells of a CSV/TSV line: splitting at the delimiter, quotes, numbers with a decimal comma,
//! `name[unit]` headers and `key: value` preamble lines.

use super::Delim;

/// Splits a line at a delimiter (`"` quotes a cell holding the delimiter).
pub(super) fn split(line: &str, delim: Delim) -> Vec<&str> {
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
pub(super) fn split_header(line: &str, delim: Delim) -> Vec<String> {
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
pub(super) fn trimmed(cells: Vec<&str>) -> Vec<&str> {
    let mut cells: Vec<&str> = cells.into_iter().map(unquote).collect();
    while cells.last().is_some_and(|c| c.is_empty()) {
        cells.pop();
    }
    cells
}

/// A header row's names, without the empty names at its end.
pub(super) fn header_names(line: &str, delim: Delim) -> Vec<String> {
    let mut names = split_header(line, delim);
    while names.last().is_some_and(|c| c.trim().is_empty()) {
        names.pop();
    }
    names
}

pub(super) fn unquote(cell: &str) -> &str {
    let c = cell.trim();
    c.strip_prefix('"')
        .and_then(|c| c.strip_suffix('"'))
        .unwrap_or(c)
        .trim()
}

pub(super) fn is_ignored(name: &str) -> bool {
    matches!(
        unquote(name).to_ascii_lowercase().as_str(),
        "comment" | "comments" | ""
    )
}

/// A number, with a decimal comma where the delimiter is not the comma.
pub(super) fn parse_number(cell: &str, delim: Delim) -> Option<f64> {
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
pub(super) fn unit_of(raw: &str) -> (String, Option<String>) {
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

/// A preamble line as a property: `key<delim>value`, `# key: value`, `key = value`.
pub(super) fn property(line: &str, delim: Delim) -> Option<(String, String)> {
    let t = line.trim().trim_start_matches('#').trim();
    let (k, v) = split_once_any(t, delim)?;
    let (k, v) = (unquote(k), unquote(v));
    (!k.is_empty() && !v.is_empty() && k.len() <= 64).then(|| (k.to_owned(), v.to_owned()))
}

pub(super) fn split_once_any(t: &str, delim: Delim) -> Option<(&str, &str)> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimal_commas() {
        assert_eq!(parse_number("1,5", Delim::Semicolon), Some(1.5));
        assert_eq!(parse_number("1,5", Delim::Comma), None);
        assert_eq!(parse_number("1,000.5", Delim::Tab), None);
        assert_eq!(parse_number("\"-2e-3\"", Delim::Comma), Some(-2e-3));
    }

    #[test]
    fn header_units() {
        assert_eq!(unit_of("Time [s]"), ("Time".into(), Some("s".into())));
        assert_eq!(unit_of("\"AI 1 [V]\""), ("AI 1".into(), Some("V".into())));
        assert_eq!(
            split_header("Time [s]   Voltage [V]  x", Delim::Blanks),
            ["Time [s]", "Voltage [V]", "x"]
        );
        assert_eq!(split("\"a,b\",c", Delim::Comma), ["\"a,b\"", "c"]);
    }
}
