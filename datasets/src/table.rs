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

/// The catalog as a table: the `runs` table of [`query_catalog`].
pub fn catalog_dataframe(entries: &[CatalogEntry]) -> std::result::Result<DataFrame, PolarsError> {
    let s = |f: fn(&CatalogEntry) -> String| entries.iter().map(f).collect::<Vec<_>>();
    let u = |f: fn(&CatalogEntry) -> u64| entries.iter().map(f).collect::<Vec<_>>();
    let x = |f: fn(&CatalogEntry) -> f64| entries.iter().map(f).collect::<Vec<_>>();
    // The start as a polars Datetime (UTC), null where the run record is missing.
    let start_time = Column::new(
        "start_time".into(),
        entries
            .iter()
            .map(|e| {
                (e.start_time_ns > 0)
                    .then(|| i64::try_from(e.start_time_ns).ok())
                    .flatten()
            })
            .collect::<Vec<_>>(),
    )
    .cast(&DataType::Datetime(TimeUnit::Nanoseconds, Some(TimeZone::UTC)))?;
    DataFrame::new(
        entries.len(),
        vec![
            Column::new("path".into(), s(|e| e.path.display().to_string())),
            Column::new("state".into(), s(|e| e.state.clone())),
            Column::new("run_id".into(), s(|e| e.run_id.clone())),
            Column::new("start_utc".into(), s(|e| e.start_utc.clone())),
            start_time,
            Column::new("duration_s".into(), x(|e| e.duration_s)),
            Column::new("sample_rate_hz".into(), x(|e| e.sample_rate_hz)),
            Column::new("profile".into(), s(|e| e.profile.clone())),
            Column::new("kind".into(), s(|e| e.kind.clone())),
            Column::new("model".into(), s(|e| e.model.clone())),
            Column::new("operator".into(), s(|e| e.operator.clone())),
            Column::new("source".into(), s(|e| e.source.clone())),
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

/// Runs a SQL query over the catalog, registered as the table `runs` (polars SQL):
/// `SELECT path, duration_s FROM runs WHERE profile = 'tandem' AND duration_s > 60`. A query
/// polars cannot parse or run (a typo, an unknown column or table) is
/// [`DatasetError::Query`], its message on one line.
pub fn query_catalog(runs: DataFrame, sql: &str) -> Result<DataFrame> {
    let fail = |e: PolarsError| DatasetError::Query {
        reason: one_line(&e.to_string()),
    };
    let mut ctx = polars::sql::SQLContext::new();
    ctx.register("runs", runs.lazy());
    ctx.execute(sql).and_then(|q| q.collect()).map_err(fail)
}

/// polars' messages run over several lines (a hint, the query plan): the first line that says
/// something, its whitespace folded.
fn one_line(message: &str) -> String {
    let line = message
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or("polars gave no reason");
    line.split_whitespace().collect::<Vec<_>>().join(" ")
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

/// A table's cells as text, row by row (null as empty), for a text table of any query.
pub fn dataframe_cells(df: &DataFrame) -> (Vec<String>, Vec<Vec<String>>) {
    let header = df.get_column_names().iter().map(|n| n.to_string()).collect();
    let rows = (0..df.height())
        .map(|i| {
            df.columns()
                .iter()
                .map(|c| match c.get(i) {
                    Ok(AnyValue::Null) | Err(_) => String::new(),
                    Ok(AnyValue::String(s)) => s.to_owned(),
                    Ok(AnyValue::StringOwned(s)) => s.to_string(),
                    Ok(v) => v.to_string(),
                })
                .collect()
        })
        .collect();
    (header, rows)
}

/// A table as JSON: one object per row, keyed by column name (numbers as numbers, text as
/// text, null as null, anything else as its text).
pub fn dataframe_json(df: &DataFrame) -> serde_json::Value {
    use serde_json::Value;
    let names: Vec<String> = df.get_column_names().iter().map(|n| n.to_string()).collect();
    let rows = (0..df.height())
        .map(|i| {
            let row = names
                .iter()
                .zip(df.columns())
                .map(|(name, c)| {
                    let v = match c.get(i) {
                        Ok(AnyValue::Null) | Err(_) => Value::Null,
                        Ok(AnyValue::String(s)) => Value::from(s),
                        Ok(AnyValue::StringOwned(s)) => Value::from(s.as_str()),
                        Ok(AnyValue::Boolean(b)) => Value::from(b),
                        Ok(AnyValue::Float64(x)) => Value::from(x),
                        Ok(AnyValue::Float32(x)) => Value::from(f64::from(x)),
                        Ok(AnyValue::UInt64(x)) => Value::from(x),
                        Ok(AnyValue::UInt32(x)) => Value::from(x),
                        Ok(AnyValue::Int64(x)) => Value::from(x),
                        Ok(AnyValue::Int32(x)) => Value::from(x),
                        Ok(v) => Value::from(v.to_string()),
                    };
                    (name.clone(), v)
                })
                .collect::<serde_json::Map<_, _>>();
            Value::Object(row)
        })
        .collect();
    Value::Array(rows)
}
