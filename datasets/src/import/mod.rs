//! Importing a lab's files (TDMS, CSV/TSV) into the recording layout `acquire` writes.

pub mod source;
pub mod tdms;

pub use source::{Source, SourceChannel, SourceInfo, TimeBase};
pub use tdms::{TdmsSource, open_source as open_tdms};
