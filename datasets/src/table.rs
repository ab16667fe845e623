//! polars DataFrames of recordings and the catalog, and their Parquet/CSV files
//! (only with the `polars` feature).

use std::path::Path;

use polars::prelude::*;

use crate::catalog::CatalogEntry;
use crate::error::{DatasetError, Result, create_output};
use crate::reader::Columns;

fn table_err(path: &Path) -> impl Fn(PolarsError) -> DatasetError + '_ {
    move |source| DatasetError::Table {
        path: path.to_path_buf(),
        source,
    }
}

impl Columns {
    /// One row per frame: `log_time_ns`, `publish_time_ns`, `seq`, `device_time_s`, then one
    /// column per field (named as the field, unit in the name's suffix).
    pub fn to_dataframe(&self) -> std::result::Result<DataFrame, PolarsError> {
        let mut columns = vec![
            Column::new("log_time_ns".into(), &self.log_time_ns),
            Column::new("publish_time_ns".into(), &self.publish_time_ns),
            Column::new("seq".into(), &self.seq),
            Column::new("device_time_s".into(), &self.device_time_s),
        ];
        for (name, _, values) in &self.fields {
            columns.push(Column::new(name.as_str().into(), values));
        }
        DataFrame::new(self.len(), columns)
    }
}

/// The catalog as a table.
pub fn catalog_dataframe(entries: &[CatalogEntry]) -> std::result::Result<DataFrame, PolarsError> {
    let s = |f: fn(&CatalogEntry) -> String| entries.iter().map(f).collect::<Vec<_>>();
    let u = |f: fn(&CatalogEntry) -> u64| entries.iter().map(f).collect::<Vec<_>>();
    let x = |f: fn(&CatalogEntry) -> f64| entries.iter().map(f).collect::<Vec<_>>();
    DataFrame::new(
        entries.len(),
        vec![
            Column::new("path".into(), s(|e| e.path.display().to_string())),
            Column::new("state".into(), s(|e| e.state.clone())),
            Column::new("run_id".into(), s(|e| e.run_id.clone())),
            Column::new("start_utc".into(), s(|e| e.start_utc.clone())),
            Column::new("duration_s".into(), x(|e| e.duration_s)),
            Column::new("sample_rate_hz".into(), x(|e| e.sample_rate_hz)),
            Column::new("channels".into(), s(|e| e.channels.join(","))),
            Column::new("frames".into(), u(|e| e.frames)),
            Column::new("gaps".into(), u(|e| e.gaps)),
            Column::new("frames_missing".into(), u(|e| e.frames_missing)),
            Column::new("crc_failures".into(), u(|e| e.crc_failures)),
            Column::new("resyncs".into(), u(|e| e.resyncs)),
            Column::new("drops".into(), u(|e| e.drops)),
            Column::new("size_bytes".into(), u(|e| e.size_bytes)),
            Column::new("note".into(), s(|e| e.note.clone())),
        ],
    )
}

/// Which table file to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TableFormat {
    Parquet,
    Csv,
}

/// Writes a table to `path`, refusing an existing file unless `overwrite`.
pub fn write_table(df: &mut DataFrame, path: &Path, format: TableFormat, overwrite: bool) -> Result<()> {
    let file = create_output(path, overwrite)?;
    match format {
        TableFormat::Parquet => {
            ParquetWriter::new(file)
                .with_compression(ParquetCompression::Zstd(None))
                .finish(df)
                .map_err(table_err(path))?;
        }
        TableFormat::Csv => {
            CsvWriter::new(std::io::BufWriter::new(file))
                .include_header(true)
                .finish(df)
                .map_err(table_err(path))?;
        }
    }
    Ok(())
}

/// Reads a Parquet file back (for checks and for tools that take tables).
pub fn read_parquet(path: &Path) -> Result<DataFrame> {
    let file = crate::open_input(path)?;
    ParquetReader::new(file).finish().map_err(table_err(path))
}

/// The f64 columns of a Parquet table, by name (other columns left out; nulls as NaN): for
/// tools that read results back without knowing polars.
pub fn read_f64_columns(path: &Path) -> Result<Vec<(String, Vec<f64>)>> {
    let df = read_parquet(path)?;
    Ok(df
        .columns()
        .iter()
        .filter_map(|c| {
            let values = c.f64().ok()?;
            Some((
                c.name().to_string(),
                (0..values.len())
                    .map(|i| values.get(i).unwrap_or(f64::NAN))
                    .collect(),
            ))
        })
        .collect())
}

/// Writes named f64 columns (equal lengths) as a table: for tools that compute results and want
/// them as Parquet/CSV without knowing polars.
pub fn write_columns(
    columns: &[(&str, &[f64])],
    path: &Path,
    format: TableFormat,
    overwrite: bool,
) -> Result<()> {
    let height = columns.first().map_or(0, |c| c.1.len());
    let cols: Vec<Column> = columns
        .iter()
        .map(|(name, v)| Column::new((*name).into(), *v))
        .collect();
    let mut df = DataFrame::new(height, cols).map_err(table_err(path))?;
    write_table(&mut df, path, format, overwrite)
}
