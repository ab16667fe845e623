//! `analyze frf --segments triggered`: the captures of a recording from its `trigger` events
//! and `trigger` record, and the text, JSON and table of their transmission function.

use std::path::Path;

use datasets::{EventKind, Recording, TimeRange, TriggerRecord};

use super::{shifted_s, triggered_frf};
use crate::commands::Output;
use crate::error::{AnalysisError, Result};
use crate::metrics::Band;
use crate::spectral::C64;

/// The default time constant: a quarter of the capture.
pub const DEFAULT_TAU_SHARE: f64 = 0.25;

/// The FRF `input -> output` of `path`'s captures on `topic`; `tau_s` (default a quarter of
/// the capture) is the exponential window's time constant; the model column is the linearized
/// tandem model of `params` at `s = j omega + 1/tau`.
pub fn frf(
    path: &Path,
    topic: &str,
    io: (&str, &str),
    band: Band,
    params: Option<&Path>,
    tau_s: Option<f64>,
) -> Result<Output> {
    let (input, output) = io;
    let bad = |reason: String| AnalysisError::Captures {
        path: path.to_path_buf(),
        reason,
    };
    let rec = Recording::open(path)?;
    let Some(t) = rec.metadata::<TriggerRecord>()? else {
        return Err(bad(
            "no trigger record: not a triggered recording (acquire --trigger)".into(),
        ));
    };
    let events = rec.events()?;
    let triggers: Vec<f64> = events
        .iter()
        .filter(|e| e.kind == EventKind::Trigger)
        .filter_map(|e| e.device_time_s)
        .collect();
    if triggers.is_empty() {
        return Err(bad("no trigger events: the run took no capture".into()));
    }
    let cols = rec.read_columns(topic, TimeRange::ALL)?;
    let field = |name: &str| {
        cols.field(name).ok_or_else(|| AnalysisError::NoField {
            path: path.to_path_buf(),
            topic: topic.to_owned(),
            field: name.to_owned(),
            fields: cols.fields.iter().map(|f| f.0.clone()).collect(),
        })
    };
    let (x, y) = (field(input)?, field(output)?);
    let (pre, post) = (t.pre_samples as usize, t.post_samples as usize);
    let n = pre + post;
    // A capture is whole when its frames are there, one counter step apart; one that an
    // overload of the input or output touches is dropped, as the gated Welch drops a segment.
    let faults = datasets::FaultMap::of(&cols.seq, &cols.device_time_s, &events);
    let overloaded: Vec<std::ops::Range<usize>> = faults
        .overloads_on(&[input, output])
        .map(|r| r.frames.clone())
        .collect();
    let mut spans = Vec::new();
    let (mut skipped, mut clipped) = (Vec::new(), Vec::new());
    for (i, &at) in triggers.iter().enumerate() {
        let whole = cols
            .device_time_s
            .iter()
            .position(|&d| d == at)
            .and_then(|k| k.checked_sub(pre))
            .filter(|&a| a + n <= cols.seq.len())
            .filter(|&a| cols.seq[a + n - 1].checked_sub(cols.seq[a]) == Some(n as u64 - 1));
        match whole {
            Some(a) if overloaded.iter().any(|r| r.start < a + n && a < r.end) => clipped.push(i + 1),
            Some(a) => spans.push(a..a + n),
            None => skipped.push(i + 1),
        }
    }
    if spans.is_empty() {
        return Err(bad(format!(
            "none of the {} captures is whole and free of overloads (cut: {skipped:?}, overloaded: {clipped:?})",
            triggers.len()
        )));
    }
    let fs_hz = rec
        .metadata::<datasets::RigInfo>()?
        .map(|r| r.sample_rate_hz)
        .filter(|&f| f > 0.0)
        .ok_or_else(|| bad("no sample rate in the rig record".into()))?;
    let tau = tau_s.unwrap_or(DEFAULT_TAU_SHARE * n as f64 / fs_hz);
    let pairs: Vec<(&[f64], &[f64])> = spans.iter().map(|r| (&x[r.clone()], &y[r.clone()])).collect();
    let r = triggered_frf(&pairs, pre, fs_hz, tau)?;
    let p = crate::recording::tandem_params(params)?;
    let polys = replay::linear::tandem_polys(&p);
    let model: Vec<C64> = r
        .f_hz
        .iter()
        .map(|&f| {
            let s = shifted_s(f, r.sigma_per_s);
            let v = polys.t_num.eval(replay::linear::C64::new(s.re, s.im))
                / polys.delta.eval(replay::linear::C64::new(s.re, s.im));
            C64::new(v.re, v.im)
        })
        .collect();
    let abs = |h: &[C64]| h.iter().map(|h| h.norm()).collect::<Vec<f64>>();
    let phase: Vec<f64> = r.h1.iter().map(|h| h.arg()).collect();
    let table = vec![
        ("f_hz".to_owned(), r.f_hz.clone()),
        ("h1_abs".to_owned(), abs(&r.h1)),
        ("h1_phase_rad".to_owned(), phase.clone()),
        ("h2_abs".to_owned(), abs(&r.h2)),
        ("coherence".to_owned(), r.coherence.clone()),
        ("model_shifted_abs".to_owned(), abs(&model)),
    ];
    let correction = format!(
        "the exponential window (tau {tau:.4} s) adds damping sigma = 1/tau = {:.4} 1/s: H1 is H(j omega + sigma); \
         a mode fitted to it decays sigma faster than the rig's (subtract sigma from its decay rate, zeta omega_n)",
        r.sigma_per_s
    );
    let json = serde_json::json!({
        "segments": "triggered",
        "f_hz": r.f_hz,
        "h1_re": r.h1.iter().map(|h| h.re).collect::<Vec<_>>(),
        "h1_im": r.h1.iter().map(|h| h.im).collect::<Vec<_>>(),
        "h1_abs": abs(&r.h1),
        "h1_phase_rad": phase,
        "h2_abs": abs(&r.h2),
        "coherence": r.coherence,
        "model_shifted_re": model.iter().map(|h| h.re).collect::<Vec<_>>(),
        "model_shifted_im": model.iter().map(|h| h.im).collect::<Vec<_>>(),
        "captures": r.captures, "captures_skipped": skipped, "captures_overloaded": clipped,
        "trigger_events": triggers.len(),
        "pre_samples": pre, "post_samples": post, "fs_hz": fs_hz,
        "exp_window_tau_s": tau, "added_damping_sigma_per_s": r.sigma_per_s,
        "correction": correction, "condition": t.condition, "band": band,
    });
    let mut text = format!(
        "{}\n{input} -> {output}: {} captures of {n} samples ({pre} before the trigger sample) averaged, of {} trigger events{}\n{correction}\n",
        path.display(),
        r.captures,
        triggers.len(),
        if skipped.is_empty() {
            String::new()
        } else {
            format!(" (not whole, skipped: capture {skipped:?})")
        },
    );
    if !clipped.is_empty() {
        text += &format!("overloaded, dropped: capture {clipped:?}\n");
    }
    if r.captures == 1 {
        text +=
            "one capture: its coherence is 1 by construction and says nothing; average several (--rearm N)\n";
    }
    if let Some(note) = rec.integrity_note() {
        text += &format!("{note}\n");
    }
    text += &format!(
        "  {:>9} {:>10} {:>10} {:>10} {:>9} {:>12}\n",
        "f [Hz]", "|H1|", "|H2|", "phase[deg]", "coh", "model |T(s)|"
    );
    for (j, &f) in r.f_hz.iter().enumerate() {
        if band.contains(f) {
            text += &format!(
                "  {f:>9.4} {:>10.5} {:>10.5} {:>10.2} {:>9.4} {:>12.5}\n",
                r.h1[j].norm(),
                r.h2[j].norm(),
                r.h1[j].arg().to_degrees(),
                r.coherence[j],
                model[j].norm()
            );
        }
    }
    Ok(Output {
        text,
        json,
        table,
        uff: None,
    })
}
