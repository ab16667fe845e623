//! The text wire form (docs/PROTOCOL.md): one sample a line, CSV (with a header naming the
//! channels) or `name:value` pairs as the Arduino serial plotter takes them. Columns named
//! `seq`, `t_s`, `t_ms` or `t_us` carry the device counter and clock; `name[unit]` gives a
//! unit, else the unit suffix of the name does (`_rad`, `_pa`, ...).

use super::{Channel, Descriptor, Event, Sample, SeqTracker, WireCounters, WireDecoder};
use crate::error::{Fault, FramingReason};

/// Longest line kept; a longer one is a framing error.
pub const MAX_LINE_BYTES: usize = 2048;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Column {
    Seq,
    /// Device time, with the factor to seconds.
    Time(f64),
    Value,
}

#[derive(Debug, Default)]
pub struct TextDecoder {
    line: Vec<u8>,
    overlong: bool,
    first_line: bool,
    in_error_run: bool,
    columns: Vec<Column>,
    /// The `name:value` labels in force (plotter form).
    labels: Vec<String>,
    descriptor: Option<Descriptor>,
    values: Vec<f64>,
    lines: u64,
    seq: SeqTracker,
    counters: WireCounters,
}

fn split_fields(line: &str) -> impl Iterator<Item = &str> {
    line.split([',', ';', '\t', ' '])
        .map(str::trim)
        .filter(|f| !f.is_empty())
}

fn unit_of(name: &str) -> (String, String) {
    if let (Some(open), true) = (name.find('['), name.ends_with(']')) {
        return (
            name[..open].trim().to_string(),
            name[open + 1..name.len() - 1].trim().to_string(),
        );
    }
    const SUFFIXES: [(&str, &str); 7] = [
        ("_rad_per_s", "rad/s"),
        ("_rad", "rad"),
        ("_pa", "Pa"),
        ("_n_m", "N m"),
        ("_deg", "deg"),
        ("_m", "m"),
        ("_s", "s"),
    ];
    let unit = SUFFIXES
        .iter()
        .find(|(suffix, _)| name.ends_with(suffix))
        .map_or("1", |(_, unit)| unit);
    (name.to_string(), unit.to_string())
}

fn column_of(name: &str) -> Column {
    match name.to_ascii_lowercase().as_str() {
        "seq" | "counter" | "sample" => Column::Seq,
        "t_s" | "time_s" => Column::Time(1.0),
        "t_ms" | "time_ms" | "millis" => Column::Time(1e-3),
        "t_us" | "time_us" | "micros" => Column::Time(1e-6),
        _ => Column::Value,
    }
}

impl TextDecoder {
    pub fn new() -> Self {
        Self {
            first_line: true,
            ..Self::default()
        }
    }

    fn set_header<'a>(&mut self, names: impl Iterator<Item = &'a str>) -> Option<Descriptor> {
        let mut columns = Vec::new();
        let mut channels = Vec::new();
        for raw in names {
            let (name, unit) = unit_of(raw);
            let col = column_of(&name);
            if col == Column::Value {
                channels.push(Channel {
                    name,
                    unit,
                    encoding: "text",
                    scale: 1.0,
                    offset: 0.0,
                });
            }
            columns.push(col);
        }
        if channels.is_empty() {
            return None;
        }
        self.columns = columns;
        let d = Descriptor {
            profile: String::new(),
            tick_hz: 0,
            sample_rate_hz: 0.0,
            channels,
        };
        self.descriptor = Some(d.clone());
        self.counters.descriptors += 1;
        Some(d)
    }

    fn bad_line(&mut self, len: usize, sink: &mut dyn FnMut(Event<'_>)) {
        if std::mem::take(&mut self.first_line) {
            // Joined mid-line.
            self.counters.startup_discarded_bytes += len as u64;
            return;
        }
        self.counters.framing_errors += 1;
        self.counters.discarded_bytes += len as u64;
        if !self.in_error_run {
            self.in_error_run = true;
            self.counters.resyncs += 1;
        }
        sink(Event::Fault(Fault::Framing {
            reason: FramingReason::BadLine,
            len,
        }));
    }

    fn line_done(&mut self, sink: &mut dyn FnMut(Event<'_>)) {
        let bytes = std::mem::take(&mut self.line);
        let len = bytes.len();
        let ok = match std::str::from_utf8(&bytes) {
            Ok(text) => self.parse_line(text.trim_end_matches('\r').trim(), sink),
            Err(_) => false,
        };
        if !ok {
            self.bad_line(len, sink);
        } else {
            self.first_line = false;
            self.in_error_run = false;
        }
        self.line = bytes;
        self.line.clear();
    }

    /// False when the line is no header, comment or sample.
    fn parse_line(&mut self, text: &str, sink: &mut dyn FnMut(Event<'_>)) -> bool {
        if text.is_empty() {
            return true;
        }
        if let Some(rest) = text.strip_prefix('#') {
            let rest = rest.trim();
            let rest = rest.strip_prefix("channels:").unwrap_or(rest);
            let names: Vec<&str> = split_fields(rest).collect();
            if !names.is_empty() && names.iter().all(|n| n.parse::<f64>().is_err()) && text.contains(',') {
                if let Some(d) = self.set_header(names.into_iter()) {
                    self.labels.clear();
                    sink(Event::Descriptor(&d));
                }
            }
            return true; // a comment
        }
        if text.contains(':') {
            return self.plotter_line(text, sink);
        }
        let fields: Vec<&str> = split_fields(text).collect();
        let numbers: Vec<Option<f64>> = fields.iter().map(|f| f.parse::<f64>().ok()).collect();
        if numbers.iter().all(Option::is_none) {
            // A bare header only as the first line; later ones must be `# ...` lines.
            if self.descriptor.is_some() {
                return false;
            }
            return match self.set_header(fields.into_iter()) {
                Some(d) => {
                    self.labels.clear();
                    sink(Event::Descriptor(&d));
                    true
                }
                None => false,
            };
        }
        if numbers.iter().any(Option::is_none) {
            return false;
        }
        if self.descriptor.is_none() || !self.labels.is_empty() {
            let names: Vec<String> = (1..=fields.len()).map(|i| format!("ch{i}")).collect();
            if let Some(d) = self.set_header(names.iter().map(String::as_str)) {
                self.labels.clear();
                sink(Event::Descriptor(&d));
            }
        }
        if numbers.len() != self.columns.len() {
            return false;
        }
        let numbers: Vec<f64> = numbers.into_iter().flatten().collect();
        self.emit(&numbers, sink)
    }

    fn plotter_line(&mut self, text: &str, sink: &mut dyn FnMut(Event<'_>)) -> bool {
        let mut labels = Vec::new();
        let mut numbers = Vec::new();
        for field in split_fields(text) {
            let Some((label, value)) = field.split_once(':') else {
                return false;
            };
            let Ok(v) = value.trim().parse::<f64>() else {
                return false;
            };
            labels.push(label.trim().to_string());
            numbers.push(v);
        }
        if labels.is_empty() || labels.iter().any(String::is_empty) {
            return false;
        }
        if labels != self.labels {
            match self.set_header(labels.iter().map(String::as_str)) {
                Some(d) => sink(Event::Descriptor(&d)),
                None => return false,
            }
            self.labels = labels;
        }
        self.emit(&numbers, sink)
    }

    fn emit(&mut self, numbers: &[f64], sink: &mut dyn FnMut(Event<'_>)) -> bool {
        let mut seq = None;
        let mut time = None;
        self.values.clear();
        for (col, &v) in self.columns.iter().zip(numbers) {
            match col {
                Column::Seq => {
                    if !(v >= 0.0 && v.fract() == 0.0 && v < 2f64.powi(53)) {
                        return false;
                    }
                    seq = Some(v as u64);
                }
                Column::Time(factor) => time = Some(v * factor),
                Column::Value => self.values.push(v),
            }
        }
        let seq = match seq {
            Some(s) => self.seq.track(s, 64, &mut self.counters, sink),
            None => self.lines,
        };
        self.lines += 1;
        self.counters.frames += 1;
        sink(Event::Sample(Sample {
            seq,
            device_time_s: time,
            values: &self.values,
        }));
        true
    }
}

impl WireDecoder for TextDecoder {
    fn push(&mut self, mut bytes: &[u8], sink: &mut dyn FnMut(Event<'_>)) {
        self.counters.bytes += bytes.len() as u64;
        while !bytes.is_empty() {
            let (part, rest, done) = match bytes.iter().position(|&b| b == b'\n') {
                Some(i) => (&bytes[..i], &bytes[i + 1..], true),
                None => (bytes, &bytes[bytes.len()..], false),
            };
            bytes = rest;
            if self.overlong || self.line.len() + part.len() > MAX_LINE_BYTES {
                if !self.overlong {
                    self.overlong = true;
                    self.counters.discarded_bytes += self.line.len() as u64;
                    self.line.clear();
                }
                self.counters.discarded_bytes += part.len() as u64;
                if done {
                    self.overlong = false;
                    self.first_line = false;
                    self.counters.framing_errors += 1;
                    if !self.in_error_run {
                        self.in_error_run = true;
                        self.counters.resyncs += 1;
                    }
                    sink(Event::Fault(Fault::Framing {
                        reason: FramingReason::Oversize,
                        len: MAX_LINE_BYTES,
                    }));
                }
                continue;
            }
            self.line.extend_from_slice(part);
            if done {
                self.line_done(sink);
            }
        }
    }

    fn counters(&self) -> &WireCounters {
        &self.counters
    }

    fn reset_link(&mut self) {
        self.line.clear();
        self.overlong = false;
        self.first_line = true;
        self.in_error_run = false;
    }

    fn descriptor(&self) -> Option<&Descriptor> {
        self.descriptor.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type Run = (Vec<(u64, Option<f64>, Vec<f64>)>, Vec<Vec<String>>, WireCounters);

    fn run(input: &str) -> Run {
        let mut d = TextDecoder::new();
        let (mut samples, mut headers) = (Vec::new(), Vec::new());
        for chunk in input.as_bytes().chunks(3) {
            d.push(chunk, &mut |e| match e {
                Event::Sample(s) => samples.push((s.seq, s.device_time_s, s.values.to_vec())),
                Event::Descriptor(d) => headers.push(
                    d.channels
                        .iter()
                        .map(|c| format!("{}[{}]", c.name, c.unit))
                        .collect(),
                ),
                Event::Fault(_) => {}
            });
        }
        (samples, headers, *d.counters())
    }

    #[test]
    fn csv_with_header_counter_and_clock() {
        let (s, h, c) =
            run("seq,t_us,base_angle_rad,force[N]\r\n7,1000,0.5,2\n8,2000,0.25,-1\n10,4000,0,0\n");
        assert_eq!(
            h,
            vec![vec!["base_angle_rad[rad]".to_string(), "force[N]".to_string()]]
        );
        assert_eq!(s[1], (8, Some(0.002), vec![0.25, -1.0]));
        assert_eq!(
            (c.frames, c.gaps, c.frames_missing, c.framing_errors),
            (3, 1, 1, 0)
        );
    }

    #[test]
    fn plotter_pairs_and_a_changed_label_set() {
        let (s, h, c) = run("a:1 b:2\na:3 b:4\na:5 b:6 c:7\n");
        assert_eq!(h.len(), 2);
        assert_eq!(s[2], (2, None, vec![5.0, 6.0, 7.0]));
        assert_eq!(c.framing_errors, 0);
    }

    #[test]
    fn bad_lines_count_once_per_run_and_a_cut_first_line_is_not_an_error() {
        let (s, _, c) = run("3,4\nx,y\n1,2\n1,2\nnope\n1,2,3\n1,2\n");
        // The first line parses, so it is kept (channels ch1, ch2); a bare header after data
        // is a bad line, and so is a wrong field count.
        assert_eq!(s.len(), 4);
        assert_eq!((c.framing_errors, c.resyncs), (3, 2));
        let (s, _, c) = run(".5,\"x\n1,2\n");
        assert_eq!((s.len(), c.framing_errors, c.startup_discarded_bytes), (1, 0, 5));
    }
}
