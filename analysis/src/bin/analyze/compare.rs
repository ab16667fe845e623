//! `analyze compare RUN_A RUN_B … [--sim …] --out DIR`: runs side by side, band by band.

use std::path::PathBuf;

use analysis::compare::{self, CompareJob, DEFAULT_BANDS};
use analysis::report;

/// Returned to `main`: (every tolerance passed, a band differs, a recording not whole).
pub struct Done {
    pub pass: bool,
    pub differs: bool,
    pub lost: bool,
}

#[derive(clap::Args)]
pub struct CompareArgs {
    /// The runs, the reference first (at least two).
    runs: Vec<PathBuf>,
    /// A simulated recording per run, in the runs' order (none, or one for each run).
    #[arg(long)]
    sim: Vec<PathBuf>,
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
    #[arg(long)]
    force: bool,
    /// Bands of the band table and the difference test, LO-HI in Hz, comma-separated
    /// (default: the octave bands 1-2, 2-4, 4-8 and 8-16 Hz).
    #[arg(long, default_value = DEFAULT_BANDS)]
    bands: String,
    /// Tolerance file for each run's fit metrics (with --sim).
    #[arg(long)]
    tolerances: Option<PathBuf>,
    /// Exit with 4 when any band of any run differs from the reference.
    #[arg(long)]
    fail_on_difference: bool,
    #[command(flatten)]
    io: super::Transmission,
    #[arg(long, default_value = vocab::topic::SIM_TANDEM)]
    sim_topic: String,
    #[command(flatten)]
    spectral: super::SpectralArgs,
}

pub fn run(a: CompareArgs) -> anyhow::Result<Done> {
    let job = CompareJob {
        runs: a.runs,
        sims: a.sim,
        bands: compare::parse_bands(&a.bands)?,
        tolerances: a.tolerances,
        dir: a.out,
        force: a.force,
        topic: a.io.topic,
        sim_topic: a.sim_topic,
        input: a.io.input,
        output: a.io.output,
    };
    let sp = &a.spectral;
    let data = compare::gather(&job, &sp.options(), sp.resample, sp.mode()).map_err(|e| {
        if e.is_non_uniform() {
            // Not gated (its test is of one segmenting for every run): only resampling helps.
            anyhow::anyhow!(
                "{} (analyze compare averages every segment: pass --resample to resample onto a uniform grid)",
                datasets::error_line(&e)
            )
        } else {
            super::hint(e)
        }
    })?;
    let lost = super::warn(data.integrity());
    let out = compare::build(&data)?;
    let rendered = report::render(&out.input)?;
    compare::write(&job.dir, &rendered, &out, job.force).map_err(super::hint)?;
    let text = format!(
        "{}wrote {} (plots inline), {}, {} SVG plots, bands.parquet, bands.csv and compare.json to {}\n",
        out.text,
        job.dir.join("compare.html").display(),
        job.dir.join("compare.md").display(),
        rendered.svgs.len(),
        job.dir.display()
    );
    sp.print(&analysis::commands::Output {
        text,
        json: out.json.clone(),
        table: out.table.clone(),
        uff: None,
    })?;
    Ok(Done {
        pass: out.pass,
        differs: a.fail_on_difference && out.any_differs,
        lost,
    })
}
