//! PLACEHOLDER for the TDMS reader (issue 18, part 3, written in parallel): only what the import
//! dispatch needs to compile. The lead replaces this file with the real reader at merge.

use std::path::Path;

use super::source::{Source, SourceInfo, TimeBase};
use crate::error::{DatasetError, Result};

/// PLACEHOLDER: the TDMS source (no reader yet).
#[derive(Debug)]
pub struct TdmsSource;

/// PLACEHOLDER: always "not built yet".
pub fn open_source(path: &Path) -> Result<TdmsSource> {
    Err(DatasetError::TdmsNotBuilt {
        path: path.to_path_buf(),
    })
}

static EMPTY: SourceInfo = SourceInfo {
    format: "tdms",
    channels: Vec::new(),
    time: TimeBase::Unknown,
    start_time_ns: None,
    properties: std::collections::BTreeMap::new(),
};

impl Source for TdmsSource {
    fn info(&self) -> &SourceInfo {
        &EMPTY
    }

    fn read_rows(
        &mut self,
        _selected: &[usize],
        _max_rows: usize,
        _times: &mut Vec<f64>,
        _values: &mut Vec<f64>,
    ) -> Result<usize> {
        Err(DatasetError::TdmsNotBuilt {
            path: std::path::PathBuf::new(),
        })
    }
}
