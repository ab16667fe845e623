//! What an importer reads from a source file: its channels, its time base and its rows, batch
//! by batch, so that a file of any size is imported in bounded memory.

use std::collections::BTreeMap;

use crate::error::Result;

/// One value channel of a source file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SourceChannel {
    /// The name `--map FIELD=CHANNEL` matches: a CSV header's name without its `[unit]`; a
    /// TDMS channel's name, or `group/channel` where two groups hold a channel of that name.
    pub name: String,
    /// The unit the source states (`[unit]` of a CSV header, TDMS `unit_string`), if any.
    pub unit: Option<String>,
    /// The number of values, where the source knows it before reading (TDMS).
    pub len: Option<u64>,
    /// The channel's other properties as text (TDMS channel properties), kept in the run record.
    pub properties: BTreeMap<String, String>,
}

/// How a source places its samples in time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeBase {
    /// Sample k is `k * dt_s` after the first (TDMS `wf_increment`).
    Uniform { dt_s: f64 },
    /// Each row carries its time (a CSV time column): `read_rows` fills `times`.
    Column,
    /// The source does not say: the importer needs a rate from the user.
    Unknown,
}

/// What a source says about itself before any row is read.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceInfo {
    /// `tdms`, `csv` or `tsv`.
    pub format: &'static str,
    /// The value channels (a CSV time column is not one of them).
    pub channels: Vec<SourceChannel>,
    pub time: TimeBase,
    /// The absolute time of the first sample, ns since the Unix epoch (TDMS `wf_start_time`,
    /// an absolute CSV time column), where the source gives one.
    pub start_time_ns: Option<i64>,
    /// File- and group-level properties as text (`name`, `author`, `group/NI_...`), kept in the
    /// run record.
    pub properties: BTreeMap<String, String>,
}

/// A source file read row by row.
pub trait Source {
    fn info(&self) -> &SourceInfo;

    /// The time base and absolute start of the channels `selected`: `info()`'s, unless the
    /// source knows them per channel (TDMS: each channel's own `wf_increment` and
    /// `wf_start_time`, so a channel of another rate elsewhere in the file does not matter).
    /// Why the channel `index` cannot be read as numbers (a TDMS string, timestamp or empty
    /// channel), if it cannot: the importer leaves such a channel out unless it is asked for.
    fn unreadable(&self, index: usize) -> Option<String> {
        let _ = index;
        None
    }

    fn time_for(&self, selected: &[usize]) -> (TimeBase, Option<i64>) {
        let _ = selected;
        (self.info().time, self.info().start_time_ns)
    }

    /// Reads on from where the last call ended, for the channels `selected` (indices into
    /// `info().channels`; the same slice on every call): appends up to `max_rows` rows to
    /// `values`, row-major with `selected.len()` values a row, and with `TimeBase::Column` each
    /// row's time [s after the first row] to `times`. Returns the number of rows appended, 0 at
    /// the end. Values are as the file states them (TDMS: with its NI scaling applied); the
    /// importer applies `sensors.toml`.
    fn read_rows(
        &mut self,
        selected: &[usize],
        max_rows: usize,
        times: &mut Vec<f64>,
        values: &mut Vec<f64>,
    ) -> Result<usize>;
}
