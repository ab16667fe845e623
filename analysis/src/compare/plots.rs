//! `analyze compare`'s plots: the band means with their intervals, every run's |H1| with its
//! band (and the simulations'), the phase and the coherence.

use crate::compare::CompareData;
use crate::report::{Curve, Plot};

/// The plots' names (their SVG files' stems), in the report's order.
pub(super) const PLOTS: [&str; 4] = ["band_means", "h1_magnitude", "h1_phase", "coherence"];

/// The bins shown in the plots: from half the lowest band edge to twice the highest.
fn shown(d: &CompareData) -> Vec<usize> {
    let lo = d.job.bands.iter().map(|b| b.lo_hz).fold(f64::INFINITY, f64::min) / 2.0;
    let hi = d.job.bands.iter().map(|b| b.hi_hz).fold(0.0, f64::max) * 2.0;
    let f = &d.runs[0].frf.f_hz;
    (0..f.len())
        .filter(|&j| f[j] > 0.0 && f[j] >= lo && f[j] <= hi)
        .collect()
}

pub(super) fn plots(d: &CompareData) -> Vec<Plot> {
    let bins = shown(d);
    let pick = |v: &[f64]| bins.iter().map(|&j| v[j]).collect::<Vec<f64>>();
    let x = pick(&d.runs[0].frf.f_hz);
    let plot = |name: &str, title: &str, y_label: &str, log_y: bool, curves: Vec<Curve>| Plot {
        marks: Vec::new(),
        name: name.into(),
        title: title.into(),
        x_label: "f [Hz]".into(),
        y_label: y_label.into(),
        log_x: true,
        log_y,
        curves,
    };
    let centres: Vec<f64> = d
        .job
        .bands
        .iter()
        .map(|b| (b.lo_hz.max(1e-3) * b.hi_hz).sqrt())
        .collect();
    let means = d.runs.iter().zip(&d.bands.runs).map(|(r, stats)| Curve {
        label: r.label.clone(),
        x: centres.clone(),
        y: stats.iter().map(|s| s.mean_h1).collect(),
        band: Some((
            stats.iter().map(|s| s.lo).collect(),
            stats.iter().map(|s| s.hi).collect(),
        )),
    });
    let mut magnitude: Vec<Curve> = Vec::new();
    for r in &d.runs {
        let abs: Vec<f64> = r.frf.h1.iter().map(|h| h.norm()).collect();
        magnitude.push(Curve {
            label: format!("{} |H1|", r.label),
            x: x.clone(),
            y: pick(&abs),
            band: Some((pick(&r.h1_band.0), pick(&r.h1_band.1))),
        });
    }
    for r in &d.runs {
        if let Some((_, c)) = &r.sim {
            let abs: Vec<f64> = c.simulated.h1.iter().map(|h| h.norm()).collect();
            magnitude.push(Curve {
                label: format!("{} simulated", r.label),
                x: x.clone(),
                y: pick(&abs),
                band: None,
            });
        }
    }
    // The phase at coherent bins only, unwrapped across them, each run set by whole turns
    // beside the reference's (an incoherent bin's phase is noise that unwraps off by turns).
    let min_coh = crate::validation::DEFAULT_MIN_COHERENCE;
    let reference = d
        .runs
        .first()
        .map(|r| crate::frf::phase_where_coherent(&r.frf.h1, &r.frf.coherence, min_coh, None));
    let phase = d.runs.iter().map(|r| Curve {
        label: r.label.clone(),
        x: x.clone(),
        y: pick(
            &crate::frf::phase_where_coherent(&r.frf.h1, &r.frf.coherence, min_coh, reference.as_deref())
                .iter()
                .map(|p| p.to_degrees())
                .collect::<Vec<_>>(),
        ),
        band: None,
    });
    let coherence = d.runs.iter().map(|r| Curve {
        label: r.label.clone(),
        x: x.clone(),
        y: pick(&r.frf.coherence),
        band: None,
    });
    vec![
        plot(
            PLOTS[0],
            &format!("band mean |H1| with its {} % interval", 100.0 * d.level),
            "mean |H1|",
            true,
            means.collect(),
        ),
        plot(
            PLOTS[1],
            &format!(
                "|H1| {} -> {} with {} % bands",
                d.job.input,
                d.job.output,
                100.0 * d.level
            ),
            "|H1|",
            true,
            magnitude,
        ),
        plot(
            PLOTS[2],
            &format!("phase of H1 (bins of coherence >= {min_coh})"),
            "phase [deg]",
            false,
            phase.collect(),
        ),
        plot(PLOTS[3], "coherence", "gamma^2", false, coherence.collect()),
    ]
}
