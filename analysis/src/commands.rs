//! What `analyze spectra`, `frf` and `metrics` compute (feature `cli`): from loaded channels to
//! the text, the JSON value and the table each prints or writes. The binary parses the
//! arguments, calls one of these and prints. A recording that is not whole is said in each
//! form: a `WARNING:` line in the text, the field `integrity` (its notes) in the JSON.

use std::path::Path;

use rayon::prelude::*;

use crate::error::{AnalysisError, Result};
use crate::frf::{Frf, frf_band, psd_band};
use crate::gate::GateSummary;
use crate::metrics::{self, Band, Tolerances};
use crate::recording::{Integrity, Signals, not_all_zero};
use crate::spectral::{C64, CrossSpectra, SpectralOptions, Welch, WelchSettings};
use crate::stream;
use crate::validation::{Comparison, WholeRecord, compare, compare_whole};
use datasets::Recording;

mod export;

/// A command's result in its two printed forms and as a table.
#[derive(Debug, Clone)]
pub struct Output {
    pub text: String,
    pub json: serde_json::Value,
    /// (column, values) for `--parquet`.
    pub table: Vec<(String, Vec<f64>)>,
    /// The UFF dataset-58 text for `--uff` (`spectra`, `frf`; `None` for the others).
    pub uff: Option<String>,
}

/// The text's `WARNING:` lines and the JSON's `integrity` field of the recordings read.
pub(crate) fn integrity(notes: &[&Signals], text: &mut String, json: &mut serde_json::Value) {
    let notes: Vec<&Integrity> = notes.iter().filter_map(|s| s.integrity.as_ref()).collect();
    if notes.is_empty() {
        return;
    }
    for i in &notes {
        *text += &format!("WARNING: {}\n", i.note);
    }
    if let Some(map) = json.as_object_mut() {
        map.insert(
            "integrity".into(),
            notes.iter().map(|i| i.note.clone()).collect::<Vec<_>>().into(),
        );
    }
}

/// The Welch PSD of each of `fields` (all of them when empty) with its confidence band.
pub fn spectra(s: &Signals, fields: &[String], opts: &SpectralOptions) -> Result<Output> {
    let names: Vec<String> = if fields.is_empty() {
        s.field_names()
    } else {
        fields.to_vec()
    };
    let whole = in_memory(s, opts)?;
    let s = whole.as_ref().unwrap_or(s);
    let ws = opts.settings(s.fs_hz, s.frames)?;
    let welch = Welch::new(ws)?;
    // Each field's gate: its own overloads, every break.
    let gates: Option<Vec<crate::gate::Gate>> = s
        .faults
        .as_ref()
        .map(|_| names.iter().filter_map(|n| s.gate(&[n.as_str()])).collect());
    // Each field's auto spectra and RMS, from the columns or streamed through the recording.
    let spectra: Vec<Result<(CrossSpectra, f64, Option<GateSummary>)>> = if s.streamed {
        let index: Vec<Option<usize>> = names.iter().map(|n| s.field_index(n).ok()).collect();
        // The gates of the fields there are, in the order auto_spectra takes them.
        let present: Option<Vec<crate::gate::Gate>> = gates.as_ref().map(|g| {
            g.iter()
                .zip(&index)
                .filter(|(_, i)| i.is_some())
                .map(|(g, _)| g.clone())
                .collect()
        });
        let rec = Recording::open(&s.path)?;
        let streamed = stream::auto_spectra(&rec, &s.columns.topic, &index, ws, present.as_deref())?;
        names
            .iter()
            .zip(streamed)
            .enumerate()
            .map(|(k, (name, r))| {
                let (c, m) = r.ok_or_else(|| s.no_field(name))?;
                if m.all_zero {
                    return Err(AnalysisError::AllZero {
                        channel: name.clone(),
                    });
                }
                let gate = gates.as_ref().and_then(|g| g.get(k));
                if let Some(g) = gate {
                    g.require_segments(&ws)?;
                }
                let c = c?;
                let summary = gate.map(|g| g.summary(&ws, c.segments));
                Ok((c, metrics::rms_of_sum(m.sum_sq.0, s.frames), summary))
            })
            .collect()
    } else {
        names
            .par_iter()
            .enumerate()
            .map(|(k, name)| {
                let x = s.field(name)?;
                not_all_zero(x, name)?;
                match gates.as_ref().and_then(|g| g.get(k)) {
                    Some(g) => {
                        let (c, summary) = welch.auto_gated(x, g)?;
                        Ok((c, metrics::rms(x), Some(summary)))
                    }
                    None => Ok((welch.auto(x)?, metrics::rms(x), None)),
                }
            })
            .collect()
    };
    let mut text = format!("{}\n{}\n", s.path.display(), s.note);
    let mut header = serde_json::Value::Object(serde_json::Map::new());
    integrity(&[s], &mut text, &mut header);
    text += &format!(
        "welch: {} window, nperseg {}, noverlap {}, nfft {}, resolution {:.4} Hz{}\n",
        ws.window.scipy_name(),
        ws.nperseg,
        ws.noverlap(),
        ws.nfft(),
        ws.resolution_hz(),
        average_note(ws.average)
    );
    text += &format!(
        "  {:<26} {:>9} {:>8} {:>12} {:>12} {:>10}\n",
        "field", "segments", "edof", "rms", "peak [Hz]", "unit"
    );
    struct One {
        line: String,
        json: serde_json::Value,
        f_hz: Vec<f64>,
        psd: Vec<f64>,
        lo: Vec<f64>,
        hi: Vec<f64>,
        segments: usize,
        edof: f64,
        gate: Option<GateSummary>,
    }
    // Channels are independent: estimate them in parallel, report them in order.
    let results: Vec<Result<One>> = names
        .par_iter()
        .zip(spectra)
        .map(|(name, r)| {
            let (c, rms, gate) = r?;
            let mut frf = Frf::from_cross(&c, welch.window());
            // A peak hold is a level, not an estimate of a mean: no degrees of freedom, no band.
            let (lo, hi) = if ws.average == crate::spectral::Average::PeakHold {
                frf.edof = f64::NAN;
                (vec![f64::NAN; c.pxx.len()], vec![f64::NAN; c.pxx.len()])
            } else {
                psd_band(&c.pxx, frf.edof, opts.level)?
            };
            let peak = c
                .pxx
                .iter()
                .enumerate()
                .skip(1)
                .fold((0, 0.0), |m, (i, &v)| if v > m.1 { (i, v) } else { m });
            let unit = s.unit(name);
            let line = format!(
                "  {:<26} {:>9} {:>8.1} {:>12.4e} {:>12.4} {:>10}\n",
                name,
                c.segments,
                frf.edof,
                rms,
                c.f_hz[peak.0],
                format!("{unit}^2/Hz")
            );
            let mut json = serde_json::json!({"f_hz": c.f_hz, "psd": c.pxx, "lo": lo, "hi": hi, "segments": c.segments, "edof": frf.edof, "unit": unit});
            if let (Some(g), Some(map)) = (gate, json.as_object_mut()) {
                map.insert("gate".into(), serde_json::json!(g));
            }
            Ok(One {
                line,
                json,
                gate,
                f_hz: c.f_hz,
                psd: c.pxx,
                lo,
                hi,
                segments: c.segments,
                edof: frf.edof,
            })
        })
        .collect();
    let mut json = match header {
        serde_json::Value::Object(map) => map,
        _ => serde_json::Map::new(),
    };
    let mut table = Vec::new();
    let results: Vec<One> = results.into_iter().collect::<Result<_>>()?;
    let psds: Vec<export::Psd<'_>> = names
        .iter()
        .zip(&results)
        .map(|(name, one)| export::Psd {
            name,
            f_hz: &one.f_hz,
            pxx: &one.psd,
            segments: one.segments,
            edof: one.edof,
        })
        .collect();
    let uff = export::psd_uff(s, &ws, &psds)?;
    text += &gate_lines(
        names
            .iter()
            .map(String::as_str)
            .zip(results.iter().map(|o| o.gate)),
    );
    for (i, (name, one)) in names.iter().zip(results).enumerate() {
        text += &one.line;
        json.insert(name.clone(), one.json);
        if i == 0 {
            table.push(("f_hz".to_owned(), one.f_hz));
        }
        table.push((format!("psd_{name}"), one.psd));
        table.push((format!("psd_{name}_lo"), one.lo));
        table.push((format!("psd_{name}_hi"), one.hi));
    }
    json.insert("settings".into(), serde_json::json!(ws));
    Ok(Output {
        text,
        json: serde_json::Value::Object(json),
        table,
        uff: Some(uff),
    })
}

/// The gate's account as text lines: one `segments: ...` line when every estimate kept the
/// same, else one per estimate (`segments (NAME): ...`); nothing without the gate.
pub(crate) fn gate_lines<'a>(summaries: impl Iterator<Item = (&'a str, Option<GateSummary>)>) -> String {
    let all: Vec<(&str, GateSummary)> = summaries.filter_map(|(n, g)| Some((n, g?))).collect();
    match all.first() {
        None => String::new(),
        Some((_, first)) if all.iter().all(|(_, g)| g == first) => format!("{first}\n"),
        Some(_) => all
            .iter()
            .map(|(n, g)| {
                format!(
                    "{}\n",
                    g.to_string()
                        .replacen("segments:", &format!("segments ({n}):"), 1)
                )
            })
            .collect(),
    }
}

/// What the welch line adds for an average other than the linear one (whose line is as it
/// always was); with exponential averaging the segment count shown is the equivalent one.
pub(crate) fn average_note(a: crate::spectral::Average) -> String {
    match a {
        crate::spectral::Average::Mean => String::new(),
        crate::spectral::Average::Exponential { .. } => {
            format!(", {a} average (segments: the equivalent number of averages)")
        }
        _ => format!(", {a} average"),
    }
}

/// The linearized tandem model's transmissibility at each frequency; `source` says where the
/// parameters came from (a file, say). A value that is not finite (parameters beyond the
/// model's arithmetic) is [`AnalysisError::ModelNotFinite`], naming the parameter to blame
/// where one is.
pub fn analytic_frf(p: &replay::params::TandemParams, f_hz: &[f64], source: &str) -> Result<Vec<C64>> {
    let t: Vec<C64> = f_hz.iter().map(|f| transmissibility(p, *f)).collect();
    match t.iter().position(|h| !finite(*h)) {
        None => Ok(t),
        Some(j) => Err(AnalysisError::ModelNotFinite {
            params: source.to_owned(),
            f_hz: f_hz[j],
            value: t[j].norm(),
            culprits: culprits(p, f_hz[j]),
        }),
    }
}

/// Model C's (output row, input column) of `input -> output` when both are the platform's:
/// one of its base inputs, one of its simulated outputs (MODEL.md 4.3).
fn platform_path(input: &str, output: &str) -> Option<(usize, usize)> {
    let i = vocab::field::PLATFORM_INPUTS.iter().position(|n| *n == input)?;
    let o = vocab::layout::SIM_PLATFORM
        .field_names()
        .position(|n| n == output)?;
    Some((o, i))
}

/// The linearized model of `input -> output` at `f_hz`: for a path of the platform's (one of
/// its base inputs to one of its outputs) the full linear Model C with `platform`, else
/// Model A's transmissibility with `tandem`.
pub fn model_frf(
    input: &str,
    output: &str,
    tandem: &replay::params::TandemParams,
    platform: &replay::platform::PlatformParams,
    f_hz: &[f64],
    source: &str,
) -> Result<Vec<C64>> {
    use replay::platform::linear::{SecondOrder, Variant, s_of};
    let Some((o, i)) = platform_path(input, output) else {
        return analytic_frf(tandem, f_hz, source);
    };
    platform.validate()?;
    let model = SecondOrder::new(platform, Variant::Full)?.first_order()?.proper();
    f_hz.iter()
        .map(|&f| {
            let h = model.transfer(s_of(f))?[(o, i)];
            let h = C64::new(h.re, h.im);
            if finite(h) {
                Ok(h)
            } else {
                Err(AnalysisError::ModelNotFinite {
                    params: source.to_owned(),
                    f_hz: f,
                    value: h.norm(),
                    culprits: Vec::new(),
                })
            }
        })
        .collect()
}

fn transmissibility(p: &replay::params::TandemParams, f_hz: f64) -> C64 {
    let t = replay::linear::tandem_transmissibility(p, f_hz);
    C64::new(t.re, t.im)
}

fn finite(h: C64) -> bool {
    h.re.is_finite() && h.im.is_finite()
}

/// `key = value` of the parameters of `p` to blame: the fewest, taken farthest from MODEL.md's
/// value first (by orders of magnitude), that set back to MODEL.md's values make the model
/// finite at `f_hz` (empty if none do).
fn culprits(p: &replay::params::TandemParams, f_hz: f64) -> Vec<String> {
    let (Ok(defaults), Ok(given)) = (
        serde_json::to_value(replay::params::TandemParams::default()),
        serde_json::to_value(p),
    ) else {
        return Vec::new();
    };
    let (Some(defaults), Some(given)) = (defaults.as_object(), given.as_object()) else {
        return Vec::new();
    };
    let distance = |v: f64, d: f64| (v.abs().max(1e-300) / d.abs().max(1e-300)).log10().abs();
    let mut differ: Vec<(f64, &String, &serde_json::Value)> = given
        .iter()
        .filter_map(|(key, value)| {
            let (v, d) = (value.as_f64()?, defaults.get(key)?.as_f64()?);
            (v != d).then(|| (distance(v, d), key, value))
        })
        .collect();
    differ.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut trial = given.clone();
    for (n, (_, key, _)) in differ.iter().enumerate() {
        if let Some(d) = defaults.get(*key) {
            trial.insert((*key).clone(), d.clone());
        }
        let fixed = serde_json::from_value::<replay::params::TandemParams>(trial.clone().into())
            .is_ok_and(|t| finite(transmissibility(&t, f_hz)));
        if fixed {
            return differ[..=n]
                .iter()
                .map(|(_, key, value)| format!("{key} = {value}"))
                .collect();
        }
    }
    Vec::new()
}

/// The Welch cross spectra of `input -> output` of one loaded channel: from its columns, or
/// in one pass over the file when it is streamed; gated (over the clean pieces of both
/// fields) when the channel was loaded with the gate, with the gate's account.
pub(crate) fn cross_spectra(
    s: &Signals,
    input: &str,
    output: &str,
    opts: &SpectralOptions,
) -> Result<(WelchSettings, Welch, CrossSpectra, Option<GateSummary>)> {
    Ok(if s.streamed {
        let (xi, yi) = (s.field_index(input)?, s.field_index(output)?);
        let p = run_pass(s, (xi, yi), None, opts, false, 0)?;
        zero(p.t.x.all_zero, input)?;
        zero(p.t.y.all_zero, output)?;
        let ws = p.ws?;
        let welch = Welch::new(ws)?;
        let (cross, summary) = gated_pass(p.gate.as_ref(), p.t.cross, &ws)?;
        (ws, welch, cross, summary)
    } else {
        let (x, y) = (s.field(input)?, s.field(output)?);
        not_all_zero(x, input)?;
        not_all_zero(y, output)?;
        let ws = opts.settings(s.fs_hz, s.frames)?;
        let welch = Welch::new(ws)?;
        let (cross, summary) = gated_cross(&welch, s, x, y, &[input, output])?;
        (ws, welch, cross, summary)
    })
}

/// `welch.cross(x, y)`, gated over the clean pieces of `channels` when `s` was loaded with
/// the gate.
pub(crate) fn gated_cross(
    welch: &Welch,
    s: &Signals,
    x: &[f64],
    y: &[f64],
    channels: &[&str],
) -> Result<(CrossSpectra, Option<GateSummary>)> {
    match s.gate(channels) {
        Some(g) => welch.cross_gated(x, y, &g).map(|(c, g)| (c, Some(g))),
        None => Ok((welch.cross(x, y)?, None)),
    }
}

/// The transmission `input -> output` of one channel: H1, H2, coherence and their bands, the
/// band summary, and the linearized model's FRF with the tandem parameters of the file
/// `params` (MODEL.md's without one); for a path of the platform's (a base input to one of
/// its outputs) Model C's with the file's `[platform]` table.
pub fn frf(
    s: &Signals,
    input: &str,
    output: &str,
    band: Band,
    params: Option<&Path>,
    opts: &SpectralOptions,
) -> Result<Output> {
    let whole = in_memory(s, opts)?;
    let s = whole.as_ref().unwrap_or(s);
    let (ws, welch, cross, gate) = cross_spectra(s, input, output, opts)?;
    let frf = Frf::from_cross(&cross, welch.window());
    let (lo, hi, phase_hw) = frf_band(&frf.h1, &frf.coherence, frf.edof, opts.level)?;
    let source = params.map_or_else(|| "MODEL.md defaults".to_owned(), |p| p.display().to_string());
    let (tandem, platform) = match params {
        None => Default::default(),
        Some(path) => {
            let f = replay::params::ParamFile::load(path)?;
            (f.tandem.unwrap_or_default(), f.platform.unwrap_or_default())
        }
    };
    let analytic = model_frf(input, output, &tandem, &platform, &frf.f_hz, &source)?;
    let (mean, max, bins) = metrics::band_transmissibility(&frf.f_hz, &frf.h1, band)?;
    let (amean, amax, _) = metrics::band_transmissibility(&frf.f_hz, &analytic, band)?;
    let abs = |h: &[C64]| h.iter().map(|h| h.norm()).collect::<Vec<f64>>();
    let (db, phase) = (frf.h1_db(), frf.h1_phase_unwrapped());
    let table = vec![
        ("f_hz".to_owned(), frf.f_hz.clone()),
        ("h1_abs".to_owned(), abs(&frf.h1)),
        ("h1_db".to_owned(), db.clone()),
        ("h1_phase_rad".to_owned(), phase.clone()),
        ("h2_abs".to_owned(), abs(&frf.h2)),
        ("coherence".to_owned(), frf.coherence.clone()),
        ("h1_abs_lo".to_owned(), lo.clone()),
        ("h1_abs_hi".to_owned(), hi.clone()),
        ("model_abs".to_owned(), abs(&analytic)),
    ];
    let mut json = serde_json::json!({
        "f_hz": frf.f_hz,
        "h1_re": frf.h1.iter().map(|h| h.re).collect::<Vec<_>>(),
        "h1_im": frf.h1.iter().map(|h| h.im).collect::<Vec<_>>(),
        "h1_abs": abs(&frf.h1),
        "h1_db": db,
        "h1_phase_rad": phase,
        "h2_abs": abs(&frf.h2),
        "coherence": frf.coherence,
        "h1_abs_lo": lo, "h1_abs_hi": hi, "phase_halfwidth_rad": phase_hw,
        "analytic_abs": abs(&analytic),
        "segments": frf.segments, "edof": frf.edof, "level": opts.level,
        "band": band, "band_mean_h1": mean, "band_max_h1": max,
        "settings": ws,
    });
    if let (Some(g), Some(map)) = (gate, json.as_object_mut()) {
        map.insert("gate".into(), serde_json::json!(g));
    }
    let mut t = format!("{}\n{}\n", s.path.display(), s.note);
    integrity(&[s], &mut t, &mut json);
    t += &gate_lines(std::iter::once(("", gate)));
    t += &format!(
        "{input} -> {output}: {} segments, edof {:.1}, resolution {:.4} Hz, {} window\n",
        frf.segments,
        frf.edof,
        ws.resolution_hz(),
        ws.window.scipy_name()
    );
    t += &format!(
        "band {}-{} Hz ({bins} bins): |H1| mean {mean:.5} max {max:.5}; linearized model mean {amean:.5} max {amax:.5}\n",
        band.lo_hz, band.hi_hz
    );
    t += &format!(
        "  {:>9} {:>10} {:>10} {:>10} {:>9} {:>10} {:>10}\n",
        "f [Hz]", "|H1|", "|H2|", "phase[deg]", "coh", "band lo", "model |T|"
    );
    for j in 0..frf.f_hz.len() {
        if band.contains(frf.f_hz[j]) {
            t += &format!(
                "  {:>9.4} {:>10.5} {:>10.5} {:>10.2} {:>9.4} {:>10.5} {:>10.5}\n",
                frf.f_hz[j],
                frf.h1[j].norm(),
                frf.h2[j].norm(),
                phase[j].to_degrees(),
                frf.coherence[j],
                lo[j],
                analytic[j].norm()
            );
        }
    }
    let uff = export::frf_uff(s, &ws, input, output, &frf)?;
    Ok(Output {
        text: t,
        json,
        table,
        uff: Some(uff),
    })
}

/// The measured transmission `input -> output` of `m` and the Welch estimator it was
/// estimated with.
pub fn measured_frf(
    m: &Signals,
    input: &str,
    output: &str,
    opts: &SpectralOptions,
) -> Result<(WelchSettings, Welch, Frf)> {
    let (x, y) = (m.field(input)?, m.field(output)?);
    not_all_zero(x, input)?;
    let ws = opts.settings(m.fs_hz, m.frames)?;
    let welch = Welch::new(ws)?;
    let (cross, _) = gated_cross(&welch, m, x, y, &[input, output])?;
    let meas = Frf::from_cross(&cross, welch.window());
    Ok((ws, welch, meas))
}

/// The measured recording `m` against the simulated `s` (same frames), field `output` of
/// both, against the tolerances.
pub fn compare_recordings(
    m: &Signals,
    s: &Signals,
    input: &str,
    output: &str,
    welch: &Welch,
    meas: &Frf,
    tol: &Tolerances,
) -> Result<Comparison> {
    let (x, y) = (m.field(input)?, m.field(output)?);
    let ys = s.field(output)?;
    m.same_frames(s)?;
    match m.gate(&[input, output]) {
        Some(g) => crate::validation::compare_gated(x, y, ys, welch, meas, tol, &g),
        None => compare(x, y, ys, welch, meas, tol),
    }
}

/// `analyze metrics`: the comparison, with the header lines of its text.
pub fn metrics(
    m: &Signals,
    s: &Signals,
    input: &str,
    output: &str,
    tol: &Tolerances,
    opts: &SpectralOptions,
) -> Result<(Comparison, Output)> {
    let (m_whole, s_whole) = (in_memory_gated(m, opts)?, in_memory(s, opts)?);
    let (m, s) = (m_whole.as_ref().unwrap_or(m), s_whole.as_ref().unwrap_or(s));
    let s_beside = whole_beside(m, s)?;
    let s = s_beside.as_ref().unwrap_or(s);
    let moved = crate::recording::in_step(m, s)?;
    let (m, s) = moved.as_ref().map_or((m, s), |(m, s)| (m, s));
    let c = if m.streamed || s.streamed {
        let (xi, yi) = (m.field_index(input)?, m.field_index(output)?);
        let ysi = s.field_index(output).ok();
        let Pass {
            ws, mut t, centred, ..
        } = run_pass(m, (xi, yi), ysi.map(|i| (s, i)), opts, true, 0)?;
        zero(t.x.all_zero, input)?;
        let welch = Welch::new(ws?)?;
        let cross = std::mem::replace(&mut t.cross, Err(stream::no_settings()));
        let meas = Frf::from_cross(&cross?, welch.window());
        s.field(output)?;
        let whole = whole_record(&mut t, centred.as_ref(), m, s)?;
        compare_whole(whole, welch.window(), &meas, tol)?
    } else {
        let (_, welch, meas) = measured_frf(m, input, output, opts)?;
        compare_recordings(m, s, input, output, &welch, &meas, tol)?
    };
    let mut text = format!("{} against {}\n{}\n", m.path.display(), s.path.display(), m.note);
    let mut json = c.json();
    integrity(&[m, s], &mut text, &mut json);
    // The gate's account: the simulated transmission is laid on the measured one's segments.
    let gate = match m.gate(&[input, output]) {
        Some(g) => Some(g.summary(&opts.settings(m.fs_hz, m.frames)?, c.simulated.segments)),
        None => None,
    };
    if let (Some(g), Some(map)) = (gate, json.as_object_mut()) {
        map.insert("gate".into(), serde_json::json!(g));
    }
    text += &gate_lines(std::iter::once(("", gate)));
    text += &c.text(input, output);
    let out = Output {
        text,
        json,
        table: c
            .table()
            .into_iter()
            .map(|(n, v)| (n.to_owned(), vec![v]))
            .collect(),
        uff: None,
    };
    Ok((c, out))
}

/// A streamed channel read whole into memory when the options cannot stream (only the
/// linear average does); `None` when it is fine as it is.
pub(crate) fn in_memory(s: &Signals, opts: &SpectralOptions) -> Result<Option<Signals>> {
    if s.streamed && opts.average != crate::spectral::Average::Mean {
        return Ok(Some(crate::recording::load(
            &s.path,
            &s.columns.topic,
            s.sampling(),
        )?));
    }
    Ok(None)
}

/// [`in_memory`], and a streamed channel with faults under the gate read whole too: the
/// time-domain metrics over the clean pieces (fit %, RMS) are computed in memory only.
pub(crate) fn in_memory_gated(s: &Signals, opts: &SpectralOptions) -> Result<Option<Signals>> {
    if s.streamed && s.faults.as_ref().is_some_and(|f| !f.is_clean()) {
        return Ok(Some(crate::recording::load(
            &s.path,
            &s.columns.topic,
            s.sampling(),
        )?));
    }
    in_memory(s, opts)
}

/// The simulated channel `s` read whole when the measured `m` has faults under the gate (its
/// time-domain metrics are computed in memory, over the clean pieces); `None` otherwise.
pub(crate) fn whole_beside(m: &Signals, s: &Signals) -> Result<Option<Signals>> {
    if s.streamed && m.faults.as_ref().is_some_and(|f| !f.is_clean()) {
        return Ok(Some(crate::recording::load(
            &s.path,
            &s.columns.topic,
            s.sampling(),
        )?));
    }
    Ok(None)
}

/// The error of [`not_all_zero`] when `all_zero`.
pub(crate) fn zero(all_zero: bool, name: &str) -> Result<()> {
    if all_zero {
        return Err(AnalysisError::AllZero {
            channel: name.to_owned(),
        });
    }
    Ok(())
}

/// A streamed pass of a transmission command: the settings (with their error, due after
/// the checks that come before them) and what the pass computed.
pub(crate) struct Pass {
    pub ws: Result<WelchSettings>,
    pub t: stream::Transmission,
    pub centred: Option<stream::Centred>,
    /// The gate the pass laid its segments by (`None` without the gate).
    pub gate: Option<crate::gate::Gate>,
}

/// A streamed cross spectrum with the account of `gate`, the gate's own error first when no
/// piece held a segment (what the in-memory path meets).
pub(crate) fn gated_pass(
    gate: Option<&crate::gate::Gate>,
    cross: Result<CrossSpectra>,
    ws: &WelchSettings,
) -> Result<(CrossSpectra, Option<GateSummary>)> {
    if let Some(g) = gate {
        g.require_segments(ws)?;
    }
    let c = cross?;
    let summary = gate.map(|g| g.summary(ws, c.segments));
    Ok((c, summary))
}

/// Goes through the recording of `m` (fields `x`, `y` by layout index) and, with `sim`, the
/// simulated recording's field at its index in step; `centred`: a second pass for the sums
/// about the means; `head` frames of the simulated fields kept.
pub(crate) fn run_pass(
    m: &Signals,
    (x, y): (usize, usize),
    sim: Option<(&Signals, usize)>,
    opts: &SpectralOptions,
    centred: bool,
    head: usize,
) -> Result<Pass> {
    let ws = opts.settings(m.fs_hz, m.frames);
    // Only settings an estimator can be made of go into the pass; any other error is met
    // where the in-memory path meets it.
    let usable = ws.as_ref().ok().filter(|w| Welch::new(**w).is_ok()).copied();
    let rec = Recording::open(&m.path)?;
    let name = |i: usize| m.columns.fields.get(i).map_or("", |f| f.0.as_str());
    let gate = m.gate(&[name(x), name(y)]);
    let sim_rec = sim.map(|(s, _)| Recording::open(&s.path)).transpose()?;
    let sim_arg = sim
        .zip(sim_rec.as_ref())
        .map(|((s, i), r)| (r, s.columns.topic.as_str(), i, s.frames));
    let (t, centred) = stream::transmission(
        &rec,
        &m.columns.topic,
        (x, y),
        m.frames,
        sim_arg,
        usable,
        centred,
        head,
        gate.as_ref(),
    )?;
    Ok(Pass { ws, t, centred, gate })
}

/// The comparison's whole-record values of a pass through `m` and `s`, once the simulated
/// frames are known to be the measured ones (else the error of [`Signals::same_frames`]).
pub(crate) fn whole_record(
    t: &mut stream::Transmission,
    centred: Option<&stream::Centred>,
    m: &Signals,
    s: &Signals,
) -> Result<WholeRecord> {
    {
        let sim = t.sim.take().filter(|p| p.same_frames && s.frames == m.frames);
        let (Some(sim), Some(c)) = (sim, centred) else {
            return Err(m.frames_differ(s));
        };
        let n = m.frames;
        let rms_x = metrics::rms_of_sum(c.x.0, n);
        Ok(WholeRecord {
            simulated_cross: sim.cross,
            fit_percent: metrics::fit_percent_of_sums(sim.fit_num.0, sim.fit_den.0),
            rms_attenuation_measured: metrics::attenuation_of(rms_x, metrics::rms_of_sum(c.y.0, n)),
            rms_attenuation_simulated: metrics::attenuation_of(
                rms_x,
                metrics::rms_of_sum(sim.centred_ys.0, n),
            ),
            peak_measured: t.y.peak,
            peak_simulated: sim.ys.peak,
        })
    }
}

/// Writes `table` as Parquet to `path` if given (an existing file is an error unless
/// `overwrite`).
pub fn write_parquet(table: &[(String, Vec<f64>)], path: Option<&Path>, overwrite: bool) -> Result<()> {
    match path {
        Some(p) => crate::recording::write_table(table, p, datasets::table::TableFormat::Parquet, overwrite),
        None => Ok(()),
    }
}

/// Writes the UFF text of `out` to `path` if given, whole or not at all (an existing file is
/// an error unless `overwrite`); a command without one ([`Output::uff`] `None`) writes none.
pub fn write_uff(out: &Output, path: Option<&Path>, overwrite: bool) -> Result<()> {
    match (path, &out.uff) {
        (Some(p), Some(text)) => crate::recording::write_text(p, text, overwrite),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use replay::params::TandemParams;

    #[test]
    fn a_model_beyond_its_arithmetic_is_an_error_naming_the_parameter() {
        // A parameter file's checks may let through what the model cannot carry (a simulation's
        // recorded parameters, say): the model's values are checked themselves.
        let p = TandemParams {
            h_n_m_s: 1e308,
            ..TandemParams::default()
        };
        let e = analytic_frf(&p, &[0.5, 1.0, 5.0], "p.toml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("p.toml: the linearized model's |T| at "), "{e}");
        assert!(
            e.ends_with(" (not a finite number): h_n_m_s = 1e+308 overflows its arithmetic"),
            "{e}"
        );
        let t = analytic_frf(&TandemParams::default(), &[0.0, 0.5, 5.0], "MODEL.md defaults").unwrap();
        assert!(t.iter().all(|h| finite(*h)));
    }
}
