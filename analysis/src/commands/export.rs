//! `--uff`: the results of `analyze spectra` and `frf` as UFF dataset-58 records
//! ([`crate::uff`]), named after the run: its file, its start (from the run record) and the
//! Welch settings. Nodes and directions follow [`crate::uff::Dof`]'s mapping.

use datasets::Recording;

use crate::error::Result;
use crate::frf::Frf;
use crate::recording::Signals;
use crate::spectral::{Scaling, WelchSettings};
use crate::uff::{Axis, Dof, FunctionType, Ordinate, Record, direction_of, id_date};

/// ID lines 2-5 of every record of the run of `s`: the file and run id, the run's start
/// ([`run_name`]), the settings, the tool (or, for a recording that is not whole, that it is not). The same
/// whether `s` is streamed or in memory.
fn ids(s: &Signals, run: &RunName, ws: &WelchSettings, segments: usize, edof: f64) -> [String; 4] {
    [
        run.0.clone(),
        run.1.clone(),
        format!(
            "welch {} nperseg {} noverlap {} nfft {}: {segments} segments, edof {edof:.1}",
            ws.window.scipy_name(),
            ws.nperseg,
            ws.noverlap(),
            ws.nfft()
        ),
        // A recording that is not whole is said here too: the values cover part of the run.
        match &s.integrity {
            None => format!(
                "gyrorig analyze {} {}",
                env!("CARGO_PKG_VERSION"),
                s.columns.topic
            ),
            Some(i) => format!("{} recording: part of the run only ({})", i.kind, s.columns.topic),
        },
    ]
}

/// ID lines 2 and 3: the file with its run id, and the run's start.
type RunName = (String, String);

/// The run's name, read once for all records. A run record that cannot be read leaves the
/// run id and date out: it must not fail the spectra it names.
fn run_name(s: &Signals) -> RunName {
    let run = Recording::open(&s.path)
        .ok()
        .and_then(|r| r.metadata::<datasets::RunInfo>().ok().flatten());
    let file = s.path.file_name().map_or_else(
        || s.path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let (run_id, date) = match &run {
        Some(r) => (r.run_id.clone(), id_date(&r.start_time_utc).unwrap_or_default()),
        None => (String::new(), String::new()),
    };
    (
        if run_id.is_empty() {
            file
        } else {
            format!("{file} run {run_id}")
        },
        date,
    )
}

/// The node and direction of field `name` of `s` (see [`Dof`]).
fn dof(s: &Signals, name: &str) -> Result<Dof> {
    Ok(Dof {
        node: u32::try_from(s.field_index(name)? + 1).unwrap_or(u32::MAX),
        direction: direction_of(name, s.unit(name)),
    })
}

fn id5(first: String, rest: [String; 4]) -> [String; 5] {
    let [a, b, c, d] = rest;
    [first, a, b, c, d]
}

/// One field's spectrum for [`psd_uff`].
pub(super) struct Psd<'a> {
    pub name: &'a str,
    pub f_hz: &'a [f64],
    pub pxx: &'a [f64],
    pub segments: usize,
    pub edof: f64,
}

/// One PSD record per field (`spectra` in field order): type 9 for a density, 2 (auto
/// spectrum) for `--spectrum`; response and reference the field itself.
pub(super) fn psd_uff(s: &Signals, ws: &WelchSettings, spectra: &[Psd<'_>]) -> Result<String> {
    let density = ws.scaling == Scaling::Density;
    let run = run_name(s);
    let mut records = Vec::with_capacity(spectra.len());
    for (i, p) in spectra.iter().enumerate() {
        let name = p.name;
        let at = dof(s, name)?;
        let (kind, what) = if density {
            (FunctionType::Psd, "PSD")
        } else {
            (FunctionType::AutoSpectrum, "Auto spectrum")
        };
        records.push(Record {
            id: id5(format!("{what} {name}"), ids(s, &run, ws, p.segments, p.edof)),
            function: kind,
            function_id: u32::try_from(i + 1).unwrap_or(u32::MAX),
            response: at,
            reference: at,
            f0_hz: p.f_hz.first().copied().unwrap_or(0.0),
            df_hz: ws.resolution_hz(),
            ordinate: Axis::quantity(name, s.unit(name), 2, density),
            denominator: Axis::unused(),
            data: Ordinate::Real(p.pxx.to_vec()),
        });
    }
    Ok(crate::uff::write(&records))
}

/// H1 (type 4, complex: response `output`, reference `input`) and the coherence (type 6,
/// real) of `input -> output`.
pub(super) fn frf_uff(
    s: &Signals,
    ws: &WelchSettings,
    input: &str,
    output: &str,
    frf: &Frf,
) -> Result<String> {
    let (reference, response) = (dof(s, input)?, dof(s, output)?);
    let rest = ids(s, &run_name(s), ws, frf.segments, frf.edof);
    let f0_hz = frf.f_hz.first().copied().unwrap_or(0.0);
    let h1 = Record {
        id: id5(format!("H1 {output} / {input}"), rest.clone()),
        function: FunctionType::Frf,
        function_id: 1,
        response,
        reference,
        f0_hz,
        df_hz: ws.resolution_hz(),
        ordinate: Axis::quantity(output, s.unit(output), 1, false),
        denominator: Axis::quantity(input, s.unit(input), 1, false),
        data: Ordinate::Complex(frf.h1.clone()),
    };
    let coherence = Record {
        id: id5(format!("Coherence {output} / {input}"), rest),
        function: FunctionType::Coherence,
        function_id: 2,
        ordinate: Axis::ratio("coherence"),
        denominator: Axis::unused(),
        data: Ordinate::Real(frf.coherence.clone()),
        ..h1.clone()
    };
    Ok(crate::uff::write(&[h1, coherence]))
}
