//! `datasets`: the catalog of recordings, one recording's summary, export, recovery, and
//! reference data.
//!
//! Exit codes (mapped in `main` only): 0 done; 1 error (one line on stderr); 2 bad usage;
//! 3 finished, but data was lost (`recover` could not save every frame).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use datasets::table::{TableFormat, write_table};
use datasets::{Completeness, DatasetError, Recording, RecordingInfo, TimeRange, synth};

#[derive(Parser)]
#[command(
    name = "datasets",
    version,
    about = "gyrorig recordings: list, inspect, export, recover, import, synthesize"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The catalog of the recordings below DIR, as a table.
    List {
        dir: PathBuf,
        /// Also write the catalog as Parquet.
        #[arg(long, value_name = "FILE")]
        parquet: Option<PathBuf>,
        /// Also write the catalog as CSV.
        #[arg(long, value_name = "FILE")]
        csv: Option<PathBuf>,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
        /// Overwrite existing table files.
        #[arg(long)]
        force: bool,
        /// Only the rows and columns of a SQL query over the catalog, the table `runs`:
        /// `SELECT path, duration_s FROM runs WHERE profile = 'tandem' AND gaps = 0`.
        #[arg(long, value_name = "QUERY")]
        sql: Option<String>,
    },
    /// One recording's summary: run, rig, channels with units, health, provenance.
    Info {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// A channel's frames as a table (one row per frame).
    Export {
        file: PathBuf,
        #[arg(
            long,
            value_name = "OUT",
            conflicts_with = "csv",
            required_unless_present = "csv"
        )]
        parquet: Option<PathBuf>,
        #[arg(long, value_name = "OUT")]
        csv: Option<PathBuf>,
        /// Channel to export (default: the only channel, or the first /rig channel).
        #[arg(long)]
        topic: Option<String>,
        #[arg(long)]
        force: bool,
    },
    /// Rebuild a valid, indexed file from a cut-off or damaged one.
    Recover {
        broken: PathBuf,
        out: PathBuf,
        #[arg(long)]
        force: bool,
        #[arg(long)]
        json: bool,
    },
    /// Import a lab's file (CSV/TSV, TDMS) as a recording in acquire's layout.
    Import {
        /// The source: .csv, .tsv, .txt (CSV/TSV with a header row) or .tdms.
        src: PathBuf,
        #[arg(long, value_name = "RUN.mcap")]
        out: PathBuf,
        /// Require this profile's excitation and response fields.
        #[arg(long, value_name = "tandem|force", value_parser = parse_profile)]
        profile: Option<vocab::Profile>,
        /// Record the source channel CHANNEL as the field FIELD (repeatable).
        #[arg(long = "map", value_name = "FIELD=CHANNEL", value_parser = parse_map)]
        map: Vec<(String, String)>,
        /// Calibrate the fields it lists: SI = (source - offset) / sensitivity.
        #[arg(long, value_name = "sensors.toml")]
        sensors: Option<PathBuf>,
        /// Sample rate [Hz] of a source without a time column or sample interval.
        #[arg(long, value_name = "HZ")]
        rate: Option<f64>,
        /// Import only the --map'ped channels (without it every channel is kept, under its
        /// own name made a field name).
        #[arg(long, requires = "map")]
        only_mapped: bool,
        #[arg(long)]
        force: bool,
    },
    /// Write a deterministic reference recording: white-noise base angle through a known
    /// second-order transmissibility (its parameters in the `synth` metadata).
    Synth {
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        #[arg(long, default_value_t = 1000.0)]
        fs: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Standard deviation of the base angle [rad].
        #[arg(long, default_value_t = 0.01)]
        base_std: f64,
        /// Sensor noise on the frame angle, standard deviation [rad].
        #[arg(long, default_value_t = 0.0)]
        noise: f64,
        /// Write in real time like a live rig (host time stamps, 1 s flush).
        #[arg(long)]
        realtime: bool,
        #[arg(long)]
        force: bool,
    },
}

/// How a command ended, when it did not fail.
enum Outcome {
    Done,
    DataLost,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(Outcome::Done) => ExitCode::SUCCESS,
        Ok(Outcome::DataLost) => ExitCode::from(3),
        Err(e) => datasets::exit_on_error_with("datasets", e.as_ref(), hint),
    }
}

/// What to do about an error, in this binary's flags.
fn hint(e: &(dyn std::error::Error + 'static)) -> Option<String> {
    match datasets::find_cause::<DatasetError>(e)? {
        DatasetError::OutputExists { .. } => Some("use --force to overwrite".into()),
        DatasetError::NoTimeBase { .. } => Some("give the sample rate with --rate HZ".into()),
        DatasetError::TimeBaseGiven { .. } => Some("leave out --rate".into()),
        DatasetError::MixedTimeBase { .. } | DatasetError::UnequalLengths { .. } => {
            Some("import the channels of one rate: --map them and add --only-mapped".into())
        }
        DatasetError::MissingField { .. } => Some("map a channel to it with --map FIELD=CHANNEL".into()),
        DatasetError::Truncated { .. } | DatasetError::CountMismatch { .. } => {
            Some("run `datasets recover`".into())
        }
        _ => None,
    }
}

fn out(text: &str) -> anyhow::Result<()> {
    Ok(datasets::write_stdout(text)?)
}

fn run(cli: Cli) -> anyhow::Result<Outcome> {
    match cli.command {
        Command::List {
            dir,
            parquet,
            csv,
            json,
            force,
            sql,
        } => {
            if !dir.is_dir() {
                bail!("{}: not a directory", dir.display());
            }
            for path in parquet.iter().chain(csv.iter()) {
                datasets::check_output(path, force)?;
            }
            let entries = datasets::catalog::scan(&dir)?;
            let mut df = datasets::table::catalog_dataframe(&entries)?;
            if let Some(query) = &sql {
                df = datasets::table::query_catalog(df, query)?;
            }
            if let Some(path) = &parquet {
                write_table(&mut df, path, TableFormat::Parquet, force)?;
            }
            if let Some(path) = &csv {
                write_table(&mut df, path, TableFormat::Csv, force)?;
            }
            match (json, &sql) {
                (true, None) => out(&format!("{}\n", serde_json::to_string_pretty(&entries)?))?,
                (true, Some(_)) => out(&format!(
                    "{}\n",
                    serde_json::to_string_pretty(&datasets::table::dataframe_json(&df))?
                ))?,
                (false, None) => {
                    out(&render_catalog(&entries))?;
                    let bad = entries.iter().filter(|e| e.state != "complete").count();
                    out(&format!(
                        "{} recordings below {}{}\n",
                        entries.len(),
                        dir.display(),
                        if bad > 0 {
                            format!(", {bad} not complete (see `state`)")
                        } else {
                            String::new()
                        }
                    ))?;
                }
                (false, Some(_)) => {
                    let (header, rows) = datasets::table::dataframe_cells(&df);
                    out(&render_table(&header, &rows))?;
                    out(&format!(
                        "{} rows from {} recordings below {}\n",
                        rows.len(),
                        entries.len(),
                        dir.display()
                    ))?;
                }
            }
            for path in parquet.iter().chain(csv.iter()) {
                out(&format!("wrote {}\n", path.display()))?;
            }
            Ok(Outcome::Done)
        }
        Command::Info { file, json } => {
            let rec = Recording::open(&file)?;
            let info = RecordingInfo::of(&rec)?;
            if json {
                out(&format!("{}\n", serde_json::to_string_pretty(&info)?))?;
            } else {
                out(&render_info(&info))?;
            }
            Ok(Outcome::Done)
        }
        Command::Export {
            file,
            parquet,
            csv,
            topic,
            force,
        } => {
            let rec = Recording::open(&file)?;
            let topic = match topic {
                Some(t) => t,
                None => default_topic(&rec)?,
            };
            let cols = rec.read_columns(&topic, TimeRange::ALL)?;
            // An export of part of a run must say so (datasets info shows the state too).
            if let Some(note) = rec.integrity_note() {
                eprintln!("datasets: warning: {note}");
            }
            let mut df = cols
                .to_dataframe()
                .with_context(|| format!("{}: building the table", file.display()))?;
            let (path, format) = match (parquet, csv) {
                (Some(p), _) => (p, TableFormat::Parquet),
                (None, Some(c)) => (c, TableFormat::Csv),
                (None, None) => bail!("say --parquet OUT or --csv OUT"),
            };
            write_table(&mut df, &path, format, force)?;
            out(&format!(
                "wrote {} frames of {topic} ({} columns) to {}\n",
                cols.len(),
                df.width(),
                path.display()
            ))?;
            if !matches!(rec.completeness(), Completeness::Complete) {
                out(&format!(
                    "note: {} is not complete; exported what it holds\n",
                    file.display()
                ))?;
            }
            Ok(Outcome::Done)
        }
        Command::Recover {
            broken,
            out: output,
            force,
            json,
        } => {
            let report = datasets::recover(&broken, &output, force)?;
            if json {
                out(&format!("{}\n", serde_json::to_string_pretty(&report)?))?;
            } else {
                out(&format!(
                    "recovered {} frames ({} chunks) into {}\nlost: {} frames known missing, {} chunks damaged, {} records damaged, {} bytes cut off at the end\nkept: {} metadata records, {} attachments\n",
                    report.frames_saved,
                    report.chunks_saved,
                    output.display(),
                    report.frames_lost,
                    report.chunks_damaged,
                    report.records_damaged,
                    report.tail_bytes_lost,
                    report.metadata_saved,
                    report.attachments_saved,
                ))?;
            }
            Ok(if report.lost_anything() {
                Outcome::DataLost
            } else {
                Outcome::Done
            })
        }
        Command::Import {
            src,
            out: path,
            profile,
            map,
            sensors,
            rate,
            only_mapped,
            force,
        } => {
            let settings = datasets::import::ImportSettings {
                source: src,
                out: path,
                profile,
                map,
                sensors,
                rate_hz: rate,
                only_mapped,
                overwrite: force,
            };
            let s = datasets::import::import(&settings)?;
            out(&render_import(&s))?;
            Ok(Outcome::Done)
        }
        Command::Synth {
            out: path,
            seconds,
            fs,
            seed,
            base_std,
            noise,
            realtime,
            force,
        } => {
            let spec = synth::SynthSpec {
                seconds,
                fs_hz: fs,
                seed,
                base_std_rad: base_std,
                frame_noise_std_rad: noise,
                realtime,
                ..synth::SynthSpec::default()
            };
            let summary = synth::write_synth(&path, &spec, force)?;
            out(&format!(
                "wrote {} frames ({seconds} s at {fs} Hz, seed {seed}) to {}\nsystem: f0 = {:.4} Hz, zeta = {:.4} (see `datasets info {}`)\n",
                summary.frames,
                path.display(),
                spec.f0_hz(),
                spec.zeta(),
                path.display()
            ))?;
            Ok(Outcome::Done)
        }
    }
}

fn parse_profile(arg: &str) -> Result<vocab::Profile, String> {
    arg.parse().map_err(|e: vocab::VocabError| e.to_string())
}

/// `FIELD=CHANNEL`.
fn parse_map(arg: &str) -> Result<(String, String), String> {
    match arg.split_once('=') {
        Some((f, c)) if !f.trim().is_empty() && !c.trim().is_empty() => {
            Ok((f.trim().to_owned(), c.trim().to_owned()))
        }
        _ => Err(format!("{arg:?} is not FIELD=CHANNEL")),
    }
}

fn render_import(s: &datasets::import::ImportSummary) -> String {
    let h = &s.health;
    let mut text = format!(
        "imported {} frames ({}) into {}\nprofile {}, nominal {:.6} Hz; start {} (from {})\n",
        s.frames,
        s.format,
        s.out.display(),
        s.profile,
        s.sample_rate_hz,
        s.start_time_utc,
        s.start_from
    );
    for (field, channel) in &s.fields {
        let cal = if s.calibrated.contains(field) {
            "  (sensors.toml)"
        } else {
            ""
        };
        text += &format!("  {field:<24} <- {channel:?}{cal}\n");
    }
    for skipped in &s.skipped {
        text += &format!("  skipped {skipped}\n");
    }
    text += &format!(
        "time base: fs {:.6} Hz, jitter rms {:.3e} s max {:.3e} s, gaps {} ({} samples missing)\n",
        h.fs_device_hz, h.jitter_rms_s, h.jitter_max_s, h.gaps, h.frames_missing
    );
    let list = |m: &std::collections::BTreeMap<String, u64>| {
        m.iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if !h.overloads.is_empty() {
        text += &format!(
            "OVERLOADS (samples at or beyond 98 % of full scale): {}
",
            list(&h.overloads)
        );
    }
    if !h.stuck_runs.is_empty() {
        text += &format!(
            "stuck runs (one value held 0.5 s or more): {}
",
            list(&h.stuck_runs)
        );
    }
    text
}

/// The catalog's main columns, every row (the Parquet/CSV/JSON outputs carry all columns).
fn render_catalog(entries: &[datasets::CatalogEntry]) -> String {
    let header = [
        "path",
        "state",
        "profile",
        "kind",
        "run",
        "start (UTC)",
        "dur [s]",
        "fs [Hz]",
        "frames",
        "gaps",
        "crc",
        "note",
    ]
    .map(str::to_owned);
    let rows: Vec<Vec<String>> = entries
        .iter()
        .map(|e| {
            vec![
                e.path.display().to_string(),
                e.state.clone(),
                e.profile.clone(),
                e.kind.clone(),
                e.run_id.clone(),
                e.start_utc.get(..19).unwrap_or(&e.start_utc).to_owned(),
                format!("{:.1}", e.duration_s),
                format!("{:.2}", e.sample_rate_hz),
                e.frames.to_string(),
                e.gaps.to_string(),
                e.crc_failures.to_string(),
                e.note.chars().take(40).collect(),
            ]
        })
        .collect();
    render_table(&header, &rows)
}

/// Columns aligned to their widest cell, two spaces apart, no trailing blanks.
fn render_table(header: &[String], rows: &[Vec<String>]) -> String {
    let mut widths: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for row in rows {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let line = |cells: &[String]| {
        let mut l = cells
            .iter()
            .zip(&widths)
            .map(|(c, &w)| format!("{c:<w$}"))
            .collect::<Vec<_>>()
            .join("  ");
        l.truncate(l.trim_end().len());
        l + "\n"
    };
    let mut s = line(header);
    for row in rows {
        s += &line(row);
    }
    s
}

fn default_topic(rec: &Recording) -> anyhow::Result<String> {
    let channels = rec.channels();
    match channels {
        [] => bail!("{}: has no channels", rec.path().display()),
        [only] => Ok(only.topic.clone()),
        many => match many.iter().find(|c| c.topic.starts_with("/rig/")) {
            Some(c) => Ok(c.topic.clone()),
            None => bail!(
                "{}: several channels ({}); choose one with --topic",
                rec.path().display(),
                many.iter()
                    .map(|c| c.topic.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        },
    }
}

fn human_bytes(n: u64) -> String {
    match n {
        n if n >= 1 << 30 => format!("{:.2} GiB", n as f64 / (1u64 << 30) as f64),
        n if n >= 1 << 20 => format!("{:.2} MiB", n as f64 / (1u64 << 20) as f64),
        n if n >= 1 << 10 => format!("{:.1} KiB", n as f64 / 1024.0),
        n => format!("{n} B"),
    }
}

fn render_info(info: &RecordingInfo) -> String {
    let mut s = String::new();
    let state = match &info.completeness {
        Completeness::Complete => "complete".to_owned(),
        Completeness::Truncated { valid_bytes } => {
            format!("TRUNCATED after {valid_bytes} bytes: run `datasets recover`")
        }
        Completeness::Damaged { offset, reason } => format!("DAMAGED at byte {offset}: {reason}"),
    };
    s += &format!(
        "{}  ({}, {state})\n",
        info.path.display(),
        human_bytes(info.size_bytes)
    );
    if let Some(run) = &info.run {
        s += &format!(
            "run          {}  started {}  operator {:?}  tool {} {}\n",
            run.run_id, run.start_time_utc, run.operator, run.tool, run.tool_version
        );
        if !run.note.is_empty() {
            s += &format!("note         {}\n", run.note);
        }
    }
    if let Some(rig) = &info.rig {
        s += &format!(
            "rig          profile {}, source {}{}, nominal {} Hz\n",
            rig.profile,
            rig.source,
            rig.baud.map(|b| format!(" at {b} baud")).unwrap_or_default(),
            rig.sample_rate_hz
        );
    }
    if let (Some(a), Some(b)) = (info.start_ns, info.end_ns) {
        s += &format!(
            "span         {:.3} s, {} .. {}\n",
            info.duration_s(),
            datasets::utc_rfc3339(a),
            datasets::utc_rfc3339(b)
        );
    }
    s += "channels\n";
    for c in &info.channels {
        s += &format!("  {}  {}  {} frames\n", c.topic, c.schema_name, c.frames);
        for f in &c.fields {
            s += &format!("      {:<24} [{}]  {}\n", f.name, f.unit, f.description);
        }
    }
    match &info.health {
        Some(h) => {
            s += &format!(
                "health       {} frames, fs {:.4} Hz (device counter), jitter rms {:.3e} s max {:.3e} s, host jitter rms {:.3e} s{}\n",
                h.frames,
                h.fs_device_hz,
                h.jitter_rms_s,
                h.jitter_max_s,
                h.host_jitter_rms_s,
                if h.recovered { " (rebuilt by recover)" } else { "" }
            );
            s += &format!(
                "             gaps {} ({} frames missing), reversals {}, CRC failures {}, resyncs {}, drops {}, {} link bytes\n",
                h.gaps, h.frames_missing, h.seq_reversals, h.crc_failures, h.resyncs, h.drops, h.bytes
            );
        }
        None => s += "health       none recorded\n",
    }
    if let Some(p) = &info.provenance {
        s += &format!(
            "provenance   model {}, solver {}, input {} (sha256 {}), output sha256 {}\n",
            p.model, p.solver, p.input_file, p.input_sha256, p.output_sha256
        );
    }
    s += &format!("metadata     {}\n", info.metadata_names.join(", "));
    if info.attachments.is_empty() {
        s += "attachments  none\n";
    } else {
        for (name, media, len) in &info.attachments {
            s += &format!("attachment   {name} ({media}, {len} bytes)\n");
        }
    }
    s
}
