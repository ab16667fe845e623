//! Importing a lab's files (TDMS, CSV/TSV) into the recording layout `acquire` writes.
//!
//! - [`source`]: the contract a reader fulfils ([`Source`]: channels, time base, rows in
//!   batches);
//! - [`csv`]: CSV/TSV as DAQ software exports it; `tdms`: NI TDMS;
//! - [`run`]: the import itself, against `dyn Source` only: field mapping, `sensors.toml`,
//!   the time base checked as for a live run, and the output written whole or not at all.

pub mod csv;
mod plan;
pub mod run;
pub mod source;
pub mod tdms;

pub use run::{ImportSettings, ImportSummary, import, import_from, open_source};
pub use source::{Source, SourceChannel, SourceInfo, TimeBase};
pub use tdms::{TdmsSource, open_source as open_tdms};
