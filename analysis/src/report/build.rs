//! The report's content (feature `cli`): [`gather`] reads the recordings and computes,
//! [`build`] makes the sections, plots, verdicts and tables from that, [`write`] writes the
//! rendered report and the tables, each file whole or not at all.

use std::path::{Path, PathBuf};

use datasets::table::TableFormat;
use datasets::{Provenance, Recording, RecordingInfo};

use super::{Curve, Plot, Rendered, ReportInput, Section, Verdict};
use crate::commands::{self, compare_recordings};
use crate::error::{AnalysisError, Result};
use crate::frf::{Frf, frf_band, psd_band};
use crate::metrics::{self, Band};
use crate::recording::{self, Integrity, Signals, not_all_zero};
use crate::spectral::{C64, CrossSpectra, SpectralOptions, Welch, WelchSettings};
use crate::stream::StreamMode;
use crate::validation::{Comparison, compare_whole};

/// What a report is of: the files, the channel and fields, where it goes.
#[derive(Debug, Clone)]
pub struct ReportJob {
    pub file: PathBuf,
    pub sim: Option<PathBuf>,
    pub tolerances: Option<PathBuf>,
    /// Tandem parameter file of the analytic FRF (default: the simulation's, else MODEL.md's).
    pub params: Option<PathBuf>,
    pub dir: PathBuf,
    /// Replace the files of an existing report (without it, any one of them existing is an
    /// error).
    pub force: bool,
    pub topic: String,
    pub sim_topic: String,
    pub input: String,
    pub output: String,
}

/// The simulation's side of a report.
#[derive(Debug, Clone)]
pub struct SimulationData {
    pub path: PathBuf,
    pub signals: Signals,
    pub comparison: Comparison,
    pub provenance: Option<Provenance>,
}

/// Everything the report shows, read and computed.
#[derive(Debug, Clone)]
pub struct ReportData {
    pub job: ReportJob,
    pub level: f64,
    pub band: Band,
    /// Bins of less coherence are left out of the plotted |H1| and phase (the tolerances'
    /// `min_coherence`, else [`crate::validation::DEFAULT_MIN_COHERENCE`]).
    pub min_coherence: f64,
    pub measured: Signals,
    pub info: RecordingInfo,
    pub settings: WelchSettings,
    pub cross: CrossSpectra,
    pub frf: Frf,
    /// PSD bands of input and output, and |H1|'s band (lo, hi).
    pub psd_input_band: (Vec<f64>, Vec<f64>),
    pub psd_output_band: (Vec<f64>, Vec<f64>),
    pub h1_band: (Vec<f64>, Vec<f64>),
    pub sim: Option<SimulationData>,
    /// The linearized model's FRF on the measured bins, and where its parameters came from.
    pub analytic: Vec<C64>,
    pub params_source: String,
    pub recording_sha256: String,
    /// rms(output) / rms(input) measured, means removed (`None`: the input is constant, an
    /// error when the report is built).
    pub rms_attenuation: Option<f64>,
    /// The gate's account of the measured transmission's segments (`None` without the gate).
    pub gate: Option<crate::gate::GateSummary>,
    /// The run's `/events`, in time order, and each one's device time [s] (its own, else that
    /// of the first frame logged at or after it; `None` past the frames).
    pub events: Vec<datasets::Event>,
    pub event_times: Vec<Option<f64>>,
    /// Why the events could not be read (the report goes on without them).
    pub events_note: Option<String>,
    /// Without a simulation: the tolerances' checks of the measurement alone (the random
    /// error of |H1| per band and its coherence, `max_h1_random_error`).
    pub measured_checks: Vec<crate::metrics::Check>,
    /// A platform run's H1 matrix and the linear Model C beside it ([`super::platform`]).
    pub platform: Option<super::platform::PlatformData>,
}

/// A table the report writes as `STEM.parquet` and `STEM.csv`.
#[derive(Debug, Clone)]
pub struct Table {
    pub stem: &'static str,
    pub columns: Vec<(String, Vec<f64>)>,
}

/// The report's content, ready to render.
#[derive(Debug, Clone)]
pub struct Report {
    pub input: ReportInput,
    pub tables: Vec<Table>,
    /// Every tolerance check passed (true without a simulation or tolerances).
    pub pass: bool,
    pub simulated: bool,
}

impl ReportData {
    /// The recordings read that are not whole, measured first.
    pub fn integrity(&self) -> Vec<&Integrity> {
        let sim = self.sim.as_ref().and_then(|s| s.signals.integrity.as_ref());
        self.measured.integrity.iter().chain(sim).collect()
    }
}

/// The names of the files a report writes into its directory: `report.html`, `report.md`, the
/// manifest `report.json` ([`super::Manifest`]), the SVG plots, and each table as `.parquet`
/// and `.csv` (the metrics table with a simulation only); of a run that is not a platform run
/// ([`outputs_of`]).
pub fn outputs(simulated: bool) -> Vec<String> {
    outputs_of(simulated, false)
}

/// [`outputs`], with the platform's plot when `platform`.
pub fn outputs_of(simulated: bool, platform: bool) -> Vec<String> {
    let mut names = vec![
        "report.html".to_owned(),
        "report.md".to_owned(),
        super::MANIFEST.to_owned(),
    ];
    names.extend(PLOTS.iter().map(|p| format!("{p}.svg")));
    if platform {
        names.push(format!("{}.svg", super::platform::PLOT));
    }
    let tables: &[&str] = if simulated {
        &["frf", "spectra", "metrics"]
    } else {
        &["frf", "spectra"]
    };
    for t in tables {
        names.extend(["parquet", "csv"].iter().map(|ext| format!("{t}.{ext}")));
    }
    names
}

/// The plots' names (their SVG files' stems), in the report's order.
const PLOTS: [&str; 6] = ["base", "traces", "psd", "frf_magnitude", "frf_phase", "coherence"];

/// Reads the recordings (and the simulation's provenance) and computes what the report shows.
/// Unless `force`, any file the report would write that exists already is an error first
/// (the first of [`outputs`] found).
pub fn gather(job: &ReportJob, opts: &SpectralOptions, resample: bool) -> Result<ReportData> {
    gather_with(job, opts, resample, StreamMode::Auto)
}

/// [`gather`], each recording read whole or streamed as `mode` decides
/// ([`recording::load_with`]); the report is the same either way. Streamed, only the traces'
/// first 10 s are kept in memory.
pub fn gather_with(
    job: &ReportJob,
    opts: &SpectralOptions,
    resample: bool,
    mode: StreamMode,
) -> Result<ReportData> {
    gather_in(job, opts, resample, mode, None)
}

/// [`gather_with`], the job's relative paths opened from `base` (the directory a report was
/// made in, for `analyze verify`) instead of the process's working directory. What the report
/// shows is the paths as the job gives them, wherever they are opened from.
pub fn gather_in(
    job: &ReportJob,
    opts: &SpectralOptions,
    resample: bool,
    mode: StreamMode,
    base: Option<&Path>,
) -> Result<ReportData> {
    let open = |p: &Path| base.map_or_else(|| p.to_path_buf(), |b| b.join(p));
    // A note that names the file opened names it as the job gives it.
    let shown = |s: &mut recording::Signals, given: &Path| {
        let opened = open(given);
        if let Some(i) = s.integrity.as_mut()
            && opened != given
        {
            let from = opened.display().to_string();
            i.note = i.note.replacen(&from, &given.display().to_string(), 1);
        }
    };
    if !job.force {
        let existing = outputs_of(job.sim.is_some(), true)
            .into_iter()
            .map(|name| job.dir.join(name))
            .find(|path| path.symlink_metadata().is_ok());
        if let Some(path) = existing {
            return Err(AnalysisError::OutputExists { path });
        }
    }
    let tol = recording::read_tolerances(job.tolerances.as_deref().map(open).as_deref())?;
    let band = tol.band()?;
    // Only the linear average streams.
    let mode = match opts.average {
        crate::spectral::Average::Mean => mode,
        _ => StreamMode::Never,
    };
    let mut m = recording::load_with(
        &open(&job.file),
        &job.topic,
        recording::Sampling::of(resample, opts.gate),
        mode,
    )?;
    // Gated with faults, the time-domain metrics are computed in memory.
    if let Some(whole) = commands::in_memory_gated(&m, opts)? {
        m = whole;
    }
    shown(&mut m, &job.file);
    // The simulation is loaded here, its error kept for where the in-memory path meets it.
    let mut sim_loaded = job.sim.as_ref().map(|path| {
        let mut s = recording::load_with(
            &open(path),
            &job.sim_topic,
            recording::Sampling::of(resample, opts.gate),
            mode,
        )?;
        if let Some(whole) = commands::whole_beside(&m, &s)? {
            s = whole;
        }
        shown(&mut s, path);
        Ok::<_, AnalysisError>(s)
    });
    if let Some(Ok(s)) = sim_loaded.as_mut()
        && let Some((m2, s2)) = recording::in_step(&m, s)?
    {
        (m, *s) = (m2, s2);
    }
    let streamed = m.streamed || matches!(&sim_loaded, Some(Ok(s)) if s.streamed);
    let gate_summary;
    let (ws, welch, cross, mut pass, rms_attenuation) = if streamed {
        let (xi, yi) = (m.field_index(&job.input)?, m.field_index(&job.output)?);
        let n_show = ((10.0 * m.fs_hz) as usize).min(m.frames);
        let sim = match &sim_loaded {
            Some(Ok(s)) => s.field_index(&job.output).ok().map(|i| (s, i)),
            _ => None,
        };
        let commands::Pass {
            ws,
            mut t,
            centred,
            gate,
        } = commands::run_pass(&m, (xi, yi), sim, opts, true, n_show)?;
        commands::zero(t.x.all_zero, &job.input)?;
        commands::zero(t.y.all_zero, &job.output)?;
        let ws = ws?;
        let welch = Welch::new(ws)?;
        let cross = std::mem::replace(&mut t.cross, Err(crate::stream::no_settings()));
        let (cross, summary) = commands::gated_pass(gate.as_ref(), cross, &ws)?;
        gate_summary = summary;
        let rms = centred.as_ref().and_then(|c| {
            let n = m.frames;
            let rx = metrics::rms_of_sum(c.x.0, n);
            metrics::attenuation_of(rx, metrics::rms_of_sum(c.y.0, n)).ok()
        });
        (ws, welch, cross, Some((t, centred)), rms)
    } else {
        let (x, y) = (m.field(&job.input)?, m.field(&job.output)?);
        not_all_zero(x, &job.input)?;
        not_all_zero(y, &job.output)?;
        let ws = opts.settings(m.fs_hz, m.frames)?;
        let welch = Welch::new(ws)?;
        let (cross, summary) = commands::gated_cross(&welch, &m, x, y, &[&job.input, &job.output])?;
        gate_summary = summary;
        // The RMS attenuation over the clean pieces only, gated.
        let rms = match m.gate(&[&job.input, &job.output]) {
            Some(g) if !g.is_clean() => {
                let clean = |v: &[f64]| -> Vec<f64> {
                    g.pieces
                        .iter()
                        .flat_map(|p| v[p.clone()].iter().copied())
                        .collect()
                };
                metrics::rms_attenuation(&clean(x), &clean(y)).ok()
            }
            _ => metrics::rms_attenuation(x, y).ok(),
        };
        (ws, welch, cross, None, rms)
    };
    let meas = Frf::from_cross(&cross, welch.window());
    let psd_input_band = psd_band(&cross.pxx, meas.edof, opts.level)?;
    let psd_output_band = psd_band(&cross.pyy, meas.edof, opts.level)?;
    let (h_lo, h_hi, _) = frf_band(&meas.h1, &meas.coherence, meas.edof, opts.level)?;
    let rec = Recording::open(open(&job.file))?;
    let info = RecordingInfo::of(&rec)?;
    // Events that cannot be read do not cost the report: it says so and goes on.
    let (events, events_note) = match rec.events() {
        Ok(e) => (e, None),
        Err(e) => (
            Vec::new(),
            Some(format!("the run's events could not be read: {e}")),
        ),
    };
    let event_times = recording::event_times(&events, &m.columns);

    // The simulation, its provenance, and the parameters of the analytic FRF.
    let mut sim = None;
    let mut params_source = "MODEL.md defaults".to_owned();
    let mut p = replay::params::TandemParams::default();
    let mut pp = replay::platform::PlatformParams::default();
    if let (Some(path), Some(loaded)) = (&job.sim, sim_loaded) {
        let mut s = loaded?;
        let comparison = match pass.as_mut() {
            Some((t, centred)) => {
                m.field(&job.input)?;
                m.field(&job.output)?;
                s.field(&job.output)?;
                // The traces' first frames, as the columns in memory would give them.
                if let Some(head) = t.sim.as_mut().map(|p| std::mem::take(&mut p.head)) {
                    for (col, h) in s.columns.fields.iter_mut().zip(head) {
                        col.2 = h;
                    }
                }
                let whole = commands::whole_record(t, centred.as_ref(), &m, &s)?;
                compare_whole(whole, welch.window(), &meas, &tol)?
            }
            None => compare_recordings(&m, &s, &job.input, &job.output, &welch, &meas, &tol)?,
        };
        let provenance = Recording::open(open(path))?.metadata::<Provenance>()?;
        if let Some(f) = provenance
            .as_ref()
            .and_then(|pr| replay::params::ParamFile::parse(&pr.parameters).ok())
            && (f.tandem.is_some() || f.platform.is_some())
        {
            p = f.tandem.unwrap_or(p);
            pp = f.platform.unwrap_or(pp);
            params_source = format!("the simulation's ({})", path.display());
        }
        sim = Some(SimulationData {
            path: path.clone(),
            signals: s,
            comparison,
            provenance,
        });
    }
    if let Some(path) = &job.params {
        let file = replay::params::ParamFile::load(&open(path))?;
        p = file.tandem.unwrap_or_default();
        pp = file.platform.unwrap_or_default();
        params_source = path.display().to_string();
    }
    let analytic = commands::model_frf(&job.input, &job.output, &p, &pp, &meas.f_hz, &params_source)?;
    let platform = if super::platform::is_platform(&m) {
        let file = job.params.as_ref().map(|p| (open(p), p.clone()));
        Some(super::platform::gather(
            &m,
            ws,
            opts.level,
            file.as_ref().map(|(o, s)| (o.as_path(), s.as_path())),
        )?)
    } else {
        None
    };
    let measured_checks = if sim.is_none() {
        crate::validation::random_error_checks(&meas, &tol)?
    } else {
        Vec::new()
    };
    Ok(ReportData {
        job: job.clone(),
        level: opts.level,
        band,
        min_coherence: tol
            .min_coherence
            .unwrap_or(crate::validation::DEFAULT_MIN_COHERENCE),
        measured: m,
        info,
        settings: ws,
        cross,
        frf: meas,
        psd_input_band,
        psd_output_band,
        h1_band: (h_lo, h_hi),
        sim,
        analytic,
        params_source,
        recording_sha256: datasets::file_sha256(&open(&job.file))?,
        rms_attenuation,
        gate: gate_summary,
        events,
        event_times,
        events_note,
        measured_checks,
        platform,
    })
}

fn kv(k: &str, v: impl std::fmt::Display) -> (String, String) {
    (k.to_owned(), v.to_string())
}

fn curve(label: impl Into<String>, x: &[f64], y: Vec<f64>, band: Option<(Vec<f64>, Vec<f64>)>) -> Curve {
    Curve {
        label: label.into(),
        x: x.to_vec(),
        y,
        band,
    }
}

/// The report's sections (run, health, settings, fit metrics, provenance, this report), its
/// verdicts, plots and tables.
pub fn build(d: &ReportData) -> Result<Report> {
    let job = &d.job;
    let (m, info, ws, meas) = (&d.measured, &d.info, &d.settings, &d.frf);
    let (x, y) = (m.field(&job.input)?, m.field(&job.output)?);
    let band = d.band;

    // Sections.
    let mut sections = Vec::new();
    let mut run = Section {
        title: "Run".into(),
        rows: vec![kv("file", job.file.display())],
    };
    if let Some(r) = &info.run {
        run.rows.extend([
            kv("run id", &r.run_id),
            kv("start (UTC)", &r.start_time_utc),
            kv("operator", &r.operator),
            kv("note", &r.note),
            kv("recorded with", format!("{} {}", r.tool, r.tool_version)),
        ]);
    }
    if let Some(rig) = &info.rig {
        run.rows.extend([
            kv("rig profile", &rig.profile),
            kv("source", &rig.source),
            kv("nominal rate [Hz]", rig.sample_rate_hz),
        ]);
        run.rows.extend(
            rig.sensors
                .iter()
                .map(|(field, s)| kv(&format!("sensor {field}"), crate::sensors::describe(s))),
        );
    }
    sections.push(run);
    // Calibrations that had run out when the run started (the rig record's sensors).
    let expired = match (&info.rig, &info.run) {
        (Some(rig), Some(r)) => crate::sensors::SensorsView {
            sensors: rig.sensors.clone(),
            judged_at_ns: i64::try_from(r.start_time_ns).unwrap_or(i64::MAX),
            judged_at: "the run's start".into(),
        }
        .warnings(),
        _ => Vec::new(),
    };
    let mut health = Section {
        title: "Acquisition health".into(),
        rows: vec![
            kv("sampling check", &m.note),
            kv(
                "integrity-gated averaging",
                d.gate
                    .map_or_else(|| "off: every segment averaged".to_owned(), |g| g.to_string()),
            ),
        ],
    };
    match &info.health {
        Some(h) => health.rows.extend([
            kv("frames", h.frames),
            kv(
                "rate from the device counter [Hz]",
                format!("{:.4}", h.fs_device_hz),
            ),
            kv(
                "jitter rms / max [s]",
                format!("{:.3e} / {:.3e}", h.jitter_rms_s, h.jitter_max_s),
            ),
            kv(
                "gaps (frames missing)",
                format!("{} ({})", h.gaps, h.frames_missing),
            ),
            kv("CRC failures", h.crc_failures),
            kv("resyncs", h.resyncs),
            kv("drops", h.drops),
            kv("disconnects", h.disconnects),
            kv(
                "overloads (samples at or beyond 98 % of full scale)",
                counts(&h.overloads, &h.overload_checked),
            ),
            kv(
                "stuck runs (one value held)",
                if h.stuck_runs.is_empty() {
                    "none".to_string()
                } else {
                    counts(&h.stuck_runs, &[])
                },
            ),
            kv("rebuilt by recover", h.recovered),
        ]),
        None => health.rows.push(kv("health record", "none in the recording")),
    }
    let integrity = d.integrity();
    health
        .rows
        .splice(0..0, integrity.iter().map(|i| kv("integrity", &i.note)));
    sections.push(health);
    sections.push(Section {
        title: "Analysis settings".into(),
        rows: vec![
            kv("input -> output", format!("{} -> {}", job.input, job.output)),
            kv("window", ws.window.scipy_name()),
            kv(
                "nperseg / noverlap / nfft",
                format!("{} / {} / {}", ws.nperseg, ws.noverlap(), ws.nfft()),
            ),
            kv("resolution [Hz]", format!("{:.4}", ws.resolution_hz())),
            kv("averages (segments)", meas.segments),
            kv("equivalent degrees of freedom", format!("{:.1}", meas.edof)),
            kv("confidence level", d.level),
            kv("band [Hz]", format!("{}-{}", band.lo_hz, band.hi_hz)),
            kv("analytic FRF parameters", &d.params_source),
            kv("plotted [Hz]", {
                let (lo, hi) = plotted_range(d);
                format!(
                    "{lo:.3}-{hi:.3} (the input's PSD within 20 dB of its peak, an octave either side; |H1| and phase at bins of coherence >= {}; the tables hold every bin)",
                    d.min_coherence
                )
            }),
        ],
    });
    let (bmean, bmax, _) = metrics::band_transmissibility(&meas.f_hz, &meas.h1, band)?;
    let (amean, amax, _) = metrics::band_transmissibility(&meas.f_hz, &d.analytic, band)?;
    let mut fit = Section {
        title: "Fit metrics".into(),
        rows: vec![
            kv(
                "|H1| measured in band, mean / max",
                format!("{bmean:.5} / {bmax:.5}"),
            ),
            kv(
                "|T| linearized model in band, mean / max",
                format!("{amean:.5} / {amax:.5}"),
            ),
            kv(
                "RMS attenuation measured",
                format!(
                    "{:.5}",
                    d.rms_attenuation.ok_or_else(|| AnalysisError::AllZero {
                        channel: "input".into(),
                    })?
                ),
            ),
        ],
    };
    let mut verdicts = Vec::new();
    if let Some(sim) = &d.sim {
        let c = &sim.comparison;
        fit.rows.extend([
            kv("fit (NRMSE, whole record) [%]", format!("{:.2}", c.fit_percent)),
            kv(
                "RMS attenuation simulated",
                format!("{:.5}", c.rms_attenuation_simulated),
            ),
            kv(
                "peak output, measured / simulated",
                format!("{:.4e} / {:.4e}", c.peak_measured, c.peak_simulated),
            ),
            kv(
                "|H1| simulated in band, mean / max",
                format!("{:.5} / {:.5}", c.band_mean_h1_simulated, c.band_max_h1_simulated),
            ),
            kv(
                &format!(
                    "FRF error weighted by coherence ({} bins, coherence >= {})",
                    c.frf_error_bins, c.min_coherence
                ),
                format!("{:.4}", c.frf_error),
            ),
        ]);
        verdicts.extend(c.checks.iter().map(|ch| Verdict {
            name: ch.name.clone(),
            value: format!("{:.5}", ch.value),
            limit: format!("{} {}", ch.relation, ch.limit),
            pass: ch.pass,
        }));
        if let Some(pr) = &sim.provenance {
            let mut rows = vec![
                kv("simulation file", sim.path.display()),
                kv("input file", &pr.input_file),
                kv("input sha256", &pr.input_sha256),
                kv("model", &pr.model),
                kv("solver", &pr.solver),
                kv("parameters", pr.parameters.replace('\n', "; ")),
                kv("output sha256", &pr.output_sha256),
                kv("replay version", &pr.tool_version),
            ];
            rows.extend(pr.settings.iter().map(|(k, v)| kv(k, v)));
            sections.push(Section {
                title: "Provenance of the simulation".into(),
                rows,
            });
        }
    }
    verdicts.extend(d.measured_checks.iter().map(|ch| Verdict {
        name: ch.name.clone(),
        value: format!("{:.5}", ch.value),
        limit: format!("{} {}", ch.relation, ch.limit),
        pass: ch.pass,
    }));
    let pass = d.sim.as_ref().is_none_or(|s| s.comparison.pass()) && d.measured_checks.iter().all(|c| c.pass);
    sections.insert(2, fit);
    if let Some(pd) = &d.platform {
        sections.push(super::platform::section(pd, d.level));
    }
    sections.push(Section {
        title: "This report".into(),
        rows: vec![
            kv("analyze version", env!("CARGO_PKG_VERSION")),
            kv("recording sha256", &d.recording_sha256),
        ],
    });

    let mut plots = plots(d, x, y)?;
    if let Some(pd) = &d.platform {
        plots.push(super::platform::plot(pd));
    }
    let title = format!(
        "Validation report: {}",
        info.run
            .as_ref()
            .map_or_else(|| job.file.display().to_string(), |r| r.run_id.clone())
    );
    // A verdict on part of a run is not a plain one.
    let sim_kind = d
        .sim
        .as_ref()
        .and_then(|s| s.signals.integrity.as_ref())
        .map(|i| i.kind);
    let verdict_note = match (m.integrity.as_ref().map(|i| i.kind), sim_kind) {
        (None, None) => None,
        (Some(k), None) => Some(format!("on a {k} recording")),
        (None, Some(k)) => Some(format!("on a {k} simulation")),
        (Some(k), Some(s)) => Some(format!("on a {k} recording and a {s} simulation")),
    };
    Ok(Report {
        input: ReportInput {
            title,
            warnings: integrity
                .iter()
                .map(|i| i.note.clone())
                .chain(expired)
                .chain(d.events_note.clone())
                .collect(),
            sections,
            verdicts,
            verdict_note,
            plots,
            after_plots: if d.events.is_empty() {
                Vec::new()
            } else {
                vec![super::events::section(
                    &d.events,
                    &d.event_times,
                    m.columns.device_time_s.first().copied(),
                )]
            },
        },
        tables: tables(d),
        pass,
        simulated: d.sim.is_some(),
    })
}

/// The plots: input and output traces (the first 10 s), PSDs with bands, FRF magnitude and
/// phase, coherence.
fn plots(d: &ReportData, x: &[f64], y: &[f64]) -> Result<Vec<Plot>> {
    let (job, m, meas, cross) = (&d.job, &d.measured, &d.frf, &d.cross);
    let deg = |v: &[f64]| v.iter().map(|r| r.to_degrees()).collect::<Vec<_>>();
    let t0 = m.columns.device_time_s[0];
    let n_show = ((10.0 * m.fs_hz) as usize).min(m.columns.len());
    let stride = (n_show / 3000).max(1);
    let idx: Vec<usize> = (0..n_show).step_by(stride).collect();
    let t: Vec<f64> = idx.iter().map(|&i| m.columns.device_time_s[i] - t0).collect();
    let pick = |v: &[f64]| idx.iter().map(|&i| v[i].to_degrees()).collect::<Vec<_>>();
    let mut trace = vec![curve(format!("{} measured", job.output), &t, pick(y), None)];
    if let Some(sim) = &d.sim {
        let ys = sim.signals.field(&job.output)?;
        trace.push(curve(format!("{} simulated", job.output), &t, pick(ys), None));
    }
    let f = &meas.f_hz;
    // The frequency axis spans the excited band, an octave either side.
    let (f_lo, f_hi) = plotted_range(d);
    let pos: Vec<usize> = (1..f.len()).filter(|&i| (f_lo..=f_hi).contains(&f[i])).collect();
    let sel = |v: &[f64]| pos.iter().map(|&i| v[i]).collect::<Vec<_>>();
    // |H1| where the coherence clears the limit; NaN (a break in the curve) elsewhere.
    let min_coh = d.min_coherence;
    let coherent = |v: &[f64], coh: &[f64]| {
        sel(&v
            .iter()
            .zip(coh)
            .map(|(v, c)| if *c >= min_coh { *v } else { f64::NAN })
            .collect::<Vec<_>>())
    };
    let abs = |h: &[C64]| h.iter().map(|h| h.norm()).collect::<Vec<_>>();
    let fx = sel(f);
    let (h_lo, h_hi) = &d.h1_band;
    let g2 = &meas.coherence;
    let mut mag = vec![
        curve(
            "H1 measured",
            &fx,
            coherent(&abs(&meas.h1), g2),
            Some((coherent(h_lo, g2), coherent(h_hi, g2))),
        ),
        curve("linearized model", &fx, sel(&abs(&d.analytic)), None),
    ];
    let analytic_phase = crate::frf::unwrap(&d.analytic.iter().map(|h| h.arg()).collect::<Vec<_>>());
    let phase_of = |h: &[C64], coh: &[f64]| {
        sel(&deg(&crate::frf::phase_where_coherent(
            h,
            coh,
            min_coh,
            Some(&analytic_phase),
        )))
    };
    let mut phase = vec![
        curve("H1 measured", &fx, phase_of(&meas.h1, g2), None),
        curve("linearized model", &fx, sel(&deg(&analytic_phase)), None),
    ];
    let mut coh = vec![
        curve("measured", &fx, sel(g2), None),
        curve(format!("limit {min_coh}"), &fx, vec![min_coh; fx.len()], None),
    ];
    if let Some(sim) = &d.sim {
        let simf = &sim.comparison.simulated;
        mag.insert(
            1,
            curve(
                "H1 simulated",
                &fx,
                coherent(&abs(&simf.h1), &simf.coherence),
                None,
            ),
        );
        phase.insert(
            1,
            curve("H1 simulated", &fx, phase_of(&simf.h1, &simf.coherence), None),
        );
        coh.insert(1, curve("simulated", &fx, sel(&simf.coherence), None));
    }
    let (px, py) = (&d.psd_input_band, &d.psd_output_band);
    let marks = super::events::marks(&d.events, &d.event_times, t0, t.last().copied().unwrap_or(0.0));
    let plot = |name: &str, title: String, x_label: &str, y_label: String, log: (bool, bool), curves| Plot {
        marks: if log.0 { Vec::new() } else { marks.clone() },
        name: name.into(),
        title,
        x_label: x_label.into(),
        y_label,
        log_x: log.0,
        log_y: log.1,
        curves,
    };
    Ok(vec![
        plot(
            "base",
            format!("{} (first {:.0} s)", job.input, t.last().copied().unwrap_or(0.0)),
            "t [s]",
            "[deg]".into(),
            (false, false),
            vec![curve(format!("{} measured", job.input), &t, pick(x), None)],
        ),
        plot(
            "traces",
            format!("{} measured and simulated", job.output),
            "t [s]",
            "[deg]".into(),
            (false, false),
            trace,
        ),
        plot(
            "psd",
            format!("PSD with {:.0} % confidence bands", 100.0 * d.level),
            "f [Hz]",
            format!("[{}^2/Hz]", m.unit(&job.input)),
            (true, true),
            vec![
                curve(
                    job.input.clone(),
                    &fx,
                    sel(&cross.pxx),
                    Some((sel(&px.0), sel(&px.1))),
                ),
                curve(
                    job.output.clone(),
                    &fx,
                    sel(&cross.pyy),
                    Some((sel(&py.0), sel(&py.1))),
                ),
            ],
        ),
        plot(
            "frf_magnitude",
            format!(
                "|H| {} -> {} (bins of coherence >= {min_coh})",
                job.input, job.output
            ),
            "f [Hz]",
            "|H| [1]".into(),
            (true, true),
            mag,
        ),
        plot(
            "frf_phase",
            format!("phase (bins of coherence >= {min_coh}, unwrapped across them)"),
            "f [Hz]",
            "[deg]".into(),
            (true, false),
            phase,
        ),
        plot(
            "coherence",
            "coherence".into(),
            "f [Hz]",
            "gamma^2".into(),
            (true, false),
            coh,
        ),
    ])
}

/// The plots' frequency range [Hz]: the band where the input's PSD is within 20 dB of its
/// peak, an octave either side, within the bins of the estimate (all of them when the input
/// has no power).
fn plotted_range(d: &ReportData) -> (f64, f64) {
    let f = &d.frf.f_hz;
    let all = (f.get(1).copied().unwrap_or(0.0), f.last().copied().unwrap_or(0.0));
    match crate::frf::excited_range(f, &d.cross.pxx, 20.0) {
        Some((lo, hi)) => ((lo / 2.0).max(all.0), (hi * 2.0).min(all.1)),
        None => all,
    }
}

/// The frf and spectra tables, and with a simulation the one-row metrics table.
fn tables(d: &ReportData) -> Vec<Table> {
    let (meas, cross) = (&d.frf, &d.cross);
    let col = |n: &str, v: &[f64]| (n.to_owned(), v.to_vec());
    let mut tables = vec![
        Table {
            stem: "frf",
            columns: vec![
                col("f_hz", &meas.f_hz),
                col("h1_abs", &meas.h1.iter().map(|h| h.norm()).collect::<Vec<_>>()),
                col("h1_abs_lo", &d.h1_band.0),
                col("h1_abs_hi", &d.h1_band.1),
                col("h1_phase_rad", &meas.h1_phase_unwrapped()),
                col("coherence", &meas.coherence),
                col(
                    "model_abs",
                    &d.analytic.iter().map(|h| h.norm()).collect::<Vec<_>>(),
                ),
            ],
        },
        Table {
            stem: "spectra",
            columns: vec![
                col("f_hz", &meas.f_hz),
                col("psd_input", &cross.pxx),
                col("psd_input_lo", &d.psd_input_band.0),
                col("psd_input_hi", &d.psd_input_band.1),
                col("psd_output", &cross.pyy),
                col("psd_output_lo", &d.psd_output_band.0),
                col("psd_output_hi", &d.psd_output_band.1),
            ],
        },
    ];
    if let Some(sim) = &d.sim {
        tables.push(Table {
            stem: "metrics",
            columns: sim
                .comparison
                .table()
                .into_iter()
                .map(|(n, v)| (n.to_owned(), vec![v]))
                .collect(),
        });
    }
    tables
}

/// Writes the rendered report (`report.html`, `report.md`, the SVG plots), each table as
/// Parquet and CSV, and the manifest `report.json` into `dir` (made if missing): the files of
/// [`outputs`]. `manifest` gets every other file's name, size and SHA-256 as it is written.
/// Each is written to a temporary file and renamed into place when complete
/// ([`recording::publish`]), so a failure leaves no truncated file; an existing one is
/// replaced with `overwrite`, an error without.
pub fn write(
    dir: &Path,
    rendered: &Rendered,
    tables: &[Table],
    manifest: &mut super::Manifest,
    overwrite: bool,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| AnalysisError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    manifest.outputs.clear();
    // Replacing a report with a simulation by one without: its metrics tables would be
    // left behind as if they were this report's.
    if overwrite {
        let written: Vec<&str> = tables.iter().map(|t| t.stem).collect();
        let platform_plot = format!("{}.svg", super::platform::PLOT);
        let drawn = rendered.svgs.iter().any(|(n, _)| *n == platform_plot);
        for stale in outputs_of(true, true).iter().filter(|n| {
            (**n == platform_plot && !drawn)
                || n.split('.')
                    .next()
                    .is_some_and(|stem| stem == "metrics" && !written.contains(&stem))
        }) {
            let path = dir.join(stale);
            match std::fs::remove_file(&path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(AnalysisError::Io { path, source: e });
                }
                _ => {}
            }
        }
    }
    let text = |name: &str, text: &str| recording::write_text(&dir.join(name), text, overwrite);
    for (name, svg) in &rendered.svgs {
        text(name, svg)?;
        manifest.output(name, svg.as_bytes());
    }
    for t in tables {
        for (ext, format) in [("parquet", TableFormat::Parquet), ("csv", TableFormat::Csv)] {
            let name = format!("{}.{ext}", t.stem);
            let path = dir.join(&name);
            recording::write_table(&t.columns, &path, format, overwrite)?;
            let bytes = std::fs::read(&path).map_err(|source| AnalysisError::Io { path, source })?;
            manifest.output(&name, &bytes);
        }
    }
    text("report.md", &rendered.markdown)?;
    manifest.output("report.md", rendered.markdown.as_bytes());
    manifest.output("report.html", rendered.html.as_bytes());
    text(super::MANIFEST, &manifest.to_json()?)?;
    // The report last: a report.html in the directory means the files it refers to are there.
    text("report.html", &rendered.html)
}

/// Per-channel counts for the health table: `name n, ...`, `none` (saying which channels had a
/// full scale to check), or `not checked` for a recording made before overloads were counted.
fn counts(m: &std::collections::BTreeMap<String, u64>, checked: &[String]) -> String {
    if !m.is_empty() {
        m.iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    } else if checked.is_empty() {
        "none found (no channel with a known full scale)".into()
    } else {
        format!("none (full scale known for {})", checked.join(", "))
    }
}
