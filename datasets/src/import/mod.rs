//! Importing a lab's files (TDMS, CSV/TSV) into the recording layout `acquire` writes.

pub mod source;

pub use source::{Source, SourceChannel, SourceInfo, TimeBase};
