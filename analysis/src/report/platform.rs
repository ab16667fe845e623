//! The report of a platform run (feature `cli`): when the channel holds the three base inputs
//! (`base_z_m`, `base_pitch_rad`, `base_roll_rad`) and the three bed outputs (`bed_pitch_rad`,
//! `bed_roll_rad`, `bed_z_m`), the section "Platform: transmission matrix".
//!
//! - The 3 × 3 H1 matrix ([`crate::mimo`], on the report's segments and window, gated as the
//!   report is) over the excited band (the bins within 20 dB of any input's PSD peak, as
//!   `analyze frf --inputs` takes it): per path |H1|'s mean and largest over the bins whose
//!   solve is meaningful (not flagged), the largest with its band and frequency, beside the
//!   linear Model C's |T| on the same bins (`[platform]` of `--params`, else MODEL.md's
//!   PROPOSED set); per output the multiple coherence; the flagged bins.
//! - The model's coupling numbers (MODEL.md 4.9, [`replay::platform::coupling`]): the largest
//!   relative difference of the full model's direct |T| from the decomposed model's, and the
//!   gimbal cross-transmissions as a fraction of the direct ones, over the excited band and
//!   over 4.9's bands 1–15 Hz and 5–9 Hz.
//!
//! The same numbers go into `report.json` ([`PlatformSummary`] in the headline), and the plot
//! `platform_matrix` draws the nine measured |H1| with the model's three direct |T|.

use replay::platform::coupling::{BandCoupling, Models};
use replay::platform::linear::s_of;
use serde::{Deserialize, Serialize};
use vocab::field as fld;

use super::{Curve, Plot, Section};
use crate::error::Result;
use crate::mimo::{BinFlag, Mimo, MimoSettings};
use crate::mimo_cli::excited_bins;
use crate::recording::Signals;
use crate::spectral::{C64, Welch, WelchSettings};

/// The inputs, in the order of Model C's u = [z0, φ0, ψ0].
pub const INPUTS: [&str; 3] = fld::PLATFORM_INPUTS;
/// The outputs, in the order of Model C's outputs (θ_b, ϕ_b, z_b).
pub const OUTPUTS: [&str; 3] = fld::PLATFORM_OUTPUTS;
/// The direct path of each output: its input's index.
const DIRECT_INPUT: [usize; 3] = fld::PLATFORM_DIRECT_INPUT;
/// The bands of MODEL.md 4.9's coupling numbers [Hz].
pub const MODEL_BANDS: [(f64, f64); 2] = [(1.0, 15.0), (5.0, 9.0)];
/// The plot's file stem.
pub const PLOT: &str = "platform_matrix";

/// One path of the matrix over the excited band. Magnitudes in the output's unit per the
/// input's; `None` where no bin of the band could be solved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathSummary {
    pub input: String,
    pub output: String,
    pub direct: bool,
    pub unit: String,
    pub mean_abs: Option<f64>,
    /// The largest |H1|, its frequency and its band at the report's level.
    pub max_abs: Option<f64>,
    pub max_freq_hz: Option<f64>,
    pub max_lo: Option<f64>,
    pub max_hi: Option<f64>,
    pub partial_coherence_mean: Option<f64>,
    /// The linear model's |T| over the same bins: mean, at the measured largest's bin, and its
    /// own largest with where.
    pub model_mean_abs: Option<f64>,
    pub model_at_max: Option<f64>,
    pub model_max_abs: Option<f64>,
    pub model_max_freq_hz: Option<f64>,
}

/// One output's multiple coherence over the excited band.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutputSummary {
    pub output: String,
    pub multiple_coherence_mean: Option<f64>,
    pub multiple_coherence_min: Option<f64>,
}

/// A largest value over a band and where.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NamedPeak {
    pub path: String,
    pub value: f64,
    pub freq_hz: f64,
}

/// The model's coupling numbers over one band.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CouplingSummary {
    pub lo_hz: f64,
    pub hi_hz: f64,
    /// Per direct path: max ||T_full| − |T_decomposed|| / |T_decomposed|.
    pub direct_relative_difference: Vec<NamedPeak>,
    /// max |φ0 → ϕ_b| / |T_roll| and |ψ0 → θ_b| / |T_pitch|.
    pub gimbal_cross_fraction: Vec<NamedPeak>,
}

/// What `report.json` holds of a platform run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlatformSummary {
    pub excited_band_hz: Option<(f64, f64)>,
    pub bins: usize,
    pub ill_conditioned_bins: usize,
    pub singular_bins: usize,
    pub max_condition: Option<f64>,
    pub averages: f64,
    pub model_params: String,
    pub paths: Vec<PathSummary>,
    pub outputs: Vec<OutputSummary>,
    /// The excited band's first (when there is one), then 4.9's bands.
    pub coupling: Vec<CouplingSummary>,
}

/// The section's data: the summary, and the estimate and model for the plot.
#[derive(Debug, Clone)]
pub struct PlatformData {
    pub summary: PlatformSummary,
    pub mimo: Mimo,
    /// The model's T[o q + i] on the bins `model_bins`.
    pub model: Vec<Vec<C64>>,
    pub model_bins: Vec<usize>,
}

/// Whether the channel of `m` holds the three base inputs and the three bed outputs.
pub fn is_platform(m: &Signals) -> bool {
    INPUTS.iter().chain(&OUTPUTS).all(|n| m.field_index(n).is_ok())
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn named(v: &[(&'static str, replay::platform::coupling::Peak)]) -> Vec<NamedPeak> {
    v.iter()
        .map(|(n, p)| NamedPeak {
            path: (*n).to_owned(),
            value: p.value,
            freq_hz: p.freq_hz,
        })
        .collect()
}

fn coupling(b: &BandCoupling) -> CouplingSummary {
    CouplingSummary {
        lo_hz: b.lo_hz,
        hi_hz: b.hi_hz,
        direct_relative_difference: named(&b.direct_relative_difference),
        gimbal_cross_fraction: named(&b.gimbal_cross_fraction),
    }
}

/// The platform's parameters: `[platform]` of the file, else PROPOSED; and where they came
/// from.
fn params(
    file: Option<(&std::path::Path, &std::path::Path)>,
) -> Result<(replay::platform::PlatformParams, String)> {
    let proposed = "MODEL.md PROPOSED (4.7)".to_owned();
    match file {
        None => Ok((Default::default(), proposed)),
        Some((opened, shown)) => match replay::params::ParamFile::load(opened)?.platform {
            Some(p) => Ok((p, format!("[platform] of {}", shown.display()))),
            None => Ok((
                Default::default(),
                format!("{proposed} ({} has no [platform])", shown.display()),
            )),
        },
    }
}

/// The H1 matrix of the platform run `m` on the report's settings `ws`, and the linear
/// model's beside it: `[platform]` of the parameter file (the path opened, the path shown),
/// else PROPOSED.
pub fn gather(
    m: &Signals,
    ws: WelchSettings,
    level: f64,
    params_file: Option<(&std::path::Path, &std::path::Path)>,
) -> Result<PlatformData> {
    let whole = if m.streamed {
        Some(crate::recording::load(&m.path, &m.columns.topic, m.sampling())?)
    } else {
        None
    };
    let s = whole.as_ref().unwrap_or(m);
    let field = |n: &&str| -> Result<&[f64]> {
        let v = s.field(n)?;
        crate::recording::not_all_zero(v, n)?;
        Ok(v)
    };
    let xs = INPUTS.iter().map(field).collect::<Result<Vec<_>>>()?;
    let ys = OUTPUTS.iter().map(field).collect::<Result<Vec<_>>>()?;
    let welch = Welch::new(ws)?;
    let names: Vec<&str> = INPUTS.iter().chain(&OUTPUTS).copied().collect();
    let sm = match s.gate(&names) {
        Some(g) => welch.spectral_matrix_gated(&xs, &ys, &g)?.0,
        None => welch.spectral_matrix(&xs, &ys)?,
    };
    let est = Mimo::estimate(
        &sm,
        welch.window(),
        &MimoSettings {
            level,
            ..MimoSettings::default()
        },
    )?;
    let (pp, source) = params(params_file)?;
    pp.validate()?;
    let models = Models::new(&pp)?;
    let f = &est.f_hz;
    let band = excited_bins(f, &sm);
    let range = match (band.first(), band.last()) {
        (Some(&a), Some(&b)) => Some((f[a], f[b])),
        _ => None,
    };
    // The model on the plotted bins: the excited band, an octave either side.
    let (p_lo, p_hi) = range.map_or((0.0, f64::INFINITY), |(a, b)| (a / 2.0, b * 2.0));
    let model_bins: Vec<usize> = (1..f.len()).filter(|&j| (p_lo..=p_hi).contains(&f[j])).collect();
    let mut model: Vec<Vec<C64>> = (0..9).map(|_| Vec::with_capacity(model_bins.len())).collect();
    for &j in &model_bins {
        let t = models.full.transfer(s_of(f[j]))?;
        for o in 0..3 {
            for i in 0..3 {
                model[o * 3 + i].push(t[(o, i)]);
            }
        }
    }
    let model_at = |k: usize, j: usize| {
        model_bins
            .binary_search(&j)
            .ok()
            .map_or(f64::NAN, |pos| model[k][pos].norm())
    };
    let ok: Vec<usize> = band
        .iter()
        .copied()
        .filter(|&j| est.flag[j] == BinFlag::Ok)
        .collect();
    let mean = |v: &mut dyn Iterator<Item = f64>| {
        let (sum, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
        finite(sum / n as f64)
    };
    let mut paths = Vec::new();
    for (o, out) in OUTPUTS.iter().enumerate() {
        for (i, inp) in INPUTS.iter().enumerate() {
            let k = o * 3 + i;
            let max =
                ok.iter()
                    .map(|&j| (j, est.h[k][j].norm()))
                    .fold(None, |b: Option<(usize, f64)>, (j, v)| match b {
                        Some((_, bv)) if bv >= v => b,
                        _ => Some((j, v)),
                    });
            let model_max = ok.iter().map(|&j| (f[j], model_at(k, j))).fold(
                None,
                |b: Option<(f64, f64)>, (fj, v)| match b {
                    Some((_, bv)) if bv >= v => b,
                    _ => Some((fj, v)),
                },
            );
            let unit = |n: &str| if n.ends_with("_m") { "m" } else { "rad" };
            paths.push(PathSummary {
                input: (*inp).to_owned(),
                output: (*out).to_owned(),
                direct: DIRECT_INPUT[o] == i,
                unit: format!("{}/{}", unit(out), unit(inp)),
                mean_abs: mean(&mut ok.iter().map(|&j| est.h[k][j].norm())),
                max_abs: max.map(|m| m.1),
                max_freq_hz: max.map(|m| f[m.0]),
                max_lo: max.and_then(|m| finite(est.lo[k][m.0])),
                max_hi: max.and_then(|m| finite(est.hi[k][m.0])),
                partial_coherence_mean: mean(&mut ok.iter().map(|&j| est.partial[k][j])),
                model_mean_abs: mean(&mut ok.iter().map(|&j| model_at(k, j))),
                model_at_max: max.and_then(|m| finite(model_at(k, m.0))),
                model_max_abs: model_max.and_then(|m| finite(m.1)),
                model_max_freq_hz: model_max.map(|m| m.0),
            });
        }
    }
    let outputs = OUTPUTS
        .iter()
        .enumerate()
        .map(|(o, out)| OutputSummary {
            output: (*out).to_owned(),
            multiple_coherence_mean: mean(&mut band.iter().map(|&j| est.multiple[o][j])),
            multiple_coherence_min: band
                .iter()
                .map(|&j| est.multiple[o][j])
                .fold(None, |a: Option<f64>, v| Some(a.map_or(v, |a| a.min(v)))),
        })
        .collect();
    let mut coupling_bands = Vec::new();
    for (lo, hi) in range.into_iter().chain(MODEL_BANDS) {
        coupling_bands.push(coupling(&models.band(lo, hi)?));
    }
    let count = |flag: BinFlag| band.iter().filter(|&&j| est.flag[j] == flag).count();
    Ok(PlatformData {
        summary: PlatformSummary {
            excited_band_hz: range,
            bins: band.len(),
            ill_conditioned_bins: count(BinFlag::IllConditioned),
            singular_bins: count(BinFlag::Singular),
            max_condition: band.iter().map(|&j| est.condition[j]).reduce(f64::max),
            averages: est.averages,
            model_params: source,
            paths,
            outputs,
            coupling: coupling_bands,
        },
        mimo: est,
        model,
        model_bins,
    })
}

fn kv(k: impl Into<String>, v: impl Into<String>) -> (String, String) {
    (k.into(), v.into())
}

fn num(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.4e}"))
}

fn hz(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.3} Hz"))
}

/// The section "Platform: transmission matrix".
pub fn section(d: &PlatformData, level: f64) -> Section {
    let s = &d.summary;
    let mut rows = vec![
        kv(
            "excited band",
            match s.excited_band_hz {
                Some((a, b)) => format!(
                    "{a:.4}-{b:.4} Hz ({} bins within 20 dB of an input's PSD peak; {:.1} averages)",
                    s.bins, s.averages
                ),
                None => "none (no input has power)".to_owned(),
            },
        ),
        kv(
            "conditioning of Sxx in the band",
            format!(
                "condition number (unit diagonal) at most {}; {} bins ill-conditioned (above {:e}), {} singular: their H left out",
                num(s.max_condition),
                s.ill_conditioned_bins,
                d.mimo.settings.max_condition,
                s.singular_bins
            ),
        ),
        kv("linear model's parameters", &s.model_params),
    ];
    for o in &s.outputs {
        rows.push(kv(
            format!("{}: multiple coherence", o.output),
            format!(
                "mean {}, least {}",
                o.multiple_coherence_mean
                    .map_or("-".into(), |v| format!("{v:.4}")),
                o.multiple_coherence_min.map_or("-".into(), |v| format!("{v:.4}"))
            ),
        ));
    }
    for p in &s.paths {
        rows.push(kv(
            format!(
                "{} <- {} ({}) [{}]",
                p.output,
                p.input,
                if p.direct { "direct" } else { "cross" },
                p.unit
            ),
            format!(
                "|H1| mean {}, largest {} at {} [{}, {}] ({:.0} %); model mean {}, at that bin {}, largest {} at {}; partial coherence mean {}",
                num(p.mean_abs),
                num(p.max_abs),
                hz(p.max_freq_hz),
                num(p.max_lo),
                num(p.max_hi),
                100.0 * level,
                num(p.model_mean_abs),
                num(p.model_at_max),
                num(p.model_max_abs),
                hz(p.model_max_freq_hz),
                p.partial_coherence_mean.map_or("-".into(), |v| format!("{v:.4}"))
            ),
        ));
    }
    // The largest measured gimbal cross-transmission (rad/rad), the coupling's measure.
    let gimbal = s
        .paths
        .iter()
        .filter(|p| !p.direct && p.unit == "rad/rad")
        .filter_map(|p| p.max_abs.map(|v| (p, v)))
        .max_by(|a, b| a.1.total_cmp(&b.1));
    if let Some((p, _)) = gimbal {
        rows.push(kv(
            "largest measured gimbal cross-transmission",
            format!(
                "{} <- {}: {} at {} [{}, {}]; the model's there {}",
                p.output,
                p.input,
                num(p.max_abs),
                hz(p.max_freq_hz),
                num(p.max_lo),
                num(p.max_hi),
                num(p.model_at_max)
            ),
        ));
    }
    let peaks = |v: &[NamedPeak]| {
        v.iter()
            .map(|p| format!("{} {:.2e} at {:.3} Hz", p.path, p.value, p.freq_hz))
            .collect::<Vec<_>>()
            .join("; ")
    };
    for c in &s.coupling {
        rows.push(kv(
            format!(
                "model: full vs decomposed, max relative difference of |T| in {:.4}-{:.4} Hz",
                c.lo_hz, c.hi_hz
            ),
            peaks(&c.direct_relative_difference),
        ));
        rows.push(kv(
            format!("model: gimbal cross / direct in {:.4}-{:.4} Hz", c.lo_hz, c.hi_hz),
            peaks(&c.gimbal_cross_fraction),
        ));
    }
    Section {
        title: "Platform: transmission matrix".into(),
        rows,
    }
}

/// The plot of the nine measured |H1| (bins not flagged) and the model's three direct |T|.
pub fn plot(d: &PlatformData) -> Plot {
    let (est, bins) = (&d.mimo, &d.model_bins);
    let x: Vec<f64> = bins.iter().map(|&j| est.f_hz[j]).collect();
    let mut curves = Vec::new();
    for direct in [true, false] {
        for (o, out) in OUTPUTS.iter().enumerate() {
            for (i, inp) in INPUTS.iter().enumerate() {
                if (DIRECT_INPUT[o] == i) != direct {
                    continue;
                }
                let k = o * 3 + i;
                curves.push(Curve {
                    label: format!("{inp} -> {out}"),
                    x: x.clone(),
                    y: bins
                        .iter()
                        .map(|&j| {
                            if est.flag[j] == BinFlag::Ok {
                                est.h[k][j].norm()
                            } else {
                                f64::NAN
                            }
                        })
                        .collect(),
                    band: None,
                });
            }
        }
    }
    for (o, out) in OUTPUTS.iter().enumerate() {
        let k = o * 3 + DIRECT_INPUT[o];
        curves.push(Curve {
            label: format!("model {out}"),
            x: x.clone(),
            y: d.model[k].iter().map(|t| t.norm()).collect(),
            band: None,
        });
    }
    Plot {
        name: PLOT.into(),
        title: "Platform: |H1| of the 3 x 3 matrix (direct first, then cross) and the model's direct |T|"
            .into(),
        x_label: "f [Hz]".into(),
        y_label: "|H| [output unit / input unit]".into(),
        log_x: true,
        log_y: true,
        curves,
        marks: Vec::new(),
    }
}
