//! Calibration of a platform run (Model C, MODEL.md section 4): the per-axis parameters of
//! the gimbals, k_O and b_O of the pitch gimbal and k_I and b_I of the roll gimbal.
//!
//! The model in the residual is the **decomposed** one, not the full Model C: the nonlinear
//! Model C replays about 100 times faster than real time, and a fit needs some hundred model
//! runs (the iterations, a central-difference Jacobian per iteration, the linearization
//! check's fit), minutes for a minute of record; Model A's exact discretization runs a minute
//! of record in milliseconds. The coupling that the decomposition leaves out is small for the
//! PROPOSED geometry (the direct transmissions differ by at most 4.5e-3 relative in 1-15 Hz,
//! MODEL.md 4.9). So each gimbal axis is fitted as linear Model A by [`super::calibrate`], on
//! the axis's tandem ([`axis_tandem`]: base pitch φ0 → bed pitch θ_b, base roll ψ0 → bed roll
//! ϕ_b), with its noise and Bartlett-sandwich intervals. Model A's linearization check is
//! replaced by a **model check** against the full model: the full nonlinear Model C
//! ([`PlatformBatches`]) replayed once at the fit on the recorded three base inputs,
//! noise-free, and fitted again by the decomposed linear model from the fit; the difference
//! is the decomposed fit's bias (linearization and left-out coupling together), corrected
//! (or counted, with `Linearization::Systematic`) as Model A corrects its own. It matters: on
//! emulated PROPOSED runs the uncorrected k_O came out 1-1.7 % low, 6-10 sigma
//! (`tests/calibrate_platform.rs`). A second full replay at the corrected set gives the fit %
//! of each bed output, reported beside the per-axis (decomposed, linear) ones.
//!
//! A run must start at rest, or `skip_s` must cover the start: Model A's and Model C's rest
//! differ for a base in motion (the frame's rate, the sensors' states), and the transient on
//! the slow poles (-1.18 /s) outlasts the default 3 s.
//!
//! The vertical suspension's k_z and b_z have names but are not fitted yet (refused with a
//! one-line error): its 1-DOF oscillator is not Model A's form.

use serde::Serialize;

use super::{Calibration, Param, Settings, calibrate};
use crate::engine::ReplaySettings;
use crate::error::{ReplayError, Result};
use crate::platform::PlatformParams;
use crate::platform::coupling::{Axis, axis_tandem};
use crate::platform::stream::PlatformBatches;

/// A platform parameter calibration may name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum PlatformParam {
    /// Outer (pitch) gimbal spring k_O [N m/rad].
    Ko,
    /// Outer gimbal damper b_O [N m s/rad].
    Bo,
    /// Inner (roll) gimbal spring k_I [N m/rad].
    Ki,
    /// Inner gimbal damper b_I [N m s/rad].
    Bi,
    /// Vertical air spring k_z [N/m] (not fitted yet).
    Kz,
    /// Vertical damper b_z [N s/m] (not fitted yet).
    Bz,
}

/// What `--model platform` fits, for the errors.
const FITTED: &str = "--model platform fits k_o, b_o, k_i, b_i";

impl PlatformParam {
    pub const ALL: [PlatformParam; 6] = [
        PlatformParam::Ko,
        PlatformParam::Bo,
        PlatformParam::Ki,
        PlatformParam::Bi,
        PlatformParam::Kz,
        PlatformParam::Bz,
    ];

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name().eq_ignore_ascii_case(s))
    }

    /// A comma-separated list, e.g. `k_o,b_o,k_i,b_i` (case-insensitive); a name of Model A
    /// gets its own one-line error.
    pub fn parse_list(list: &str) -> Result<Vec<Self>> {
        list.split(',')
            .map(|s| {
                let s = s.trim();
                Self::parse(s).ok_or_else(|| match Param::parse(s) {
                    Some(_) => ReplayError::WrongModelParam {
                        name: s.to_owned(),
                        model: "tandem",
                        hint: FITTED,
                    },
                    None => ReplayError::Setting {
                        name: "free",
                        reason: format!("unknown platform parameter {s:?} (k_o, b_o, k_i, b_i)"),
                    },
                })
            })
            .collect()
    }

    pub fn name(self) -> &'static str {
        match self {
            PlatformParam::Ko => "k_o",
            PlatformParam::Bo => "b_o",
            PlatformParam::Ki => "k_i",
            PlatformParam::Bi => "b_i",
            PlatformParam::Kz => "k_z",
            PlatformParam::Bz => "b_z",
        }
    }

    /// The `[platform]` table's key.
    pub fn key(self) -> &'static str {
        match self {
            PlatformParam::Ko => "k_o_n_m_per_rad",
            PlatformParam::Bo => "b_o_n_m_s_per_rad",
            PlatformParam::Ki => "k_i_n_m_per_rad",
            PlatformParam::Bi => "b_i_n_m_s_per_rad",
            PlatformParam::Kz => "k_z_n_per_m",
            PlatformParam::Bz => "b_z_n_s_per_m",
        }
    }

    pub fn get(self, p: &PlatformParams) -> f64 {
        match self {
            PlatformParam::Ko => p.k_o_n_m_per_rad,
            PlatformParam::Bo => p.b_o_n_m_s_per_rad,
            PlatformParam::Ki => p.k_i_n_m_per_rad,
            PlatformParam::Bi => p.b_i_n_m_s_per_rad,
            PlatformParam::Kz => p.k_z_n_per_m,
            PlatformParam::Bz => p.b_z_n_s_per_m,
        }
    }

    pub fn set(self, p: &mut PlatformParams, v: f64) {
        match self {
            PlatformParam::Ko => p.k_o_n_m_per_rad = v,
            PlatformParam::Bo => p.b_o_n_m_s_per_rad = v,
            PlatformParam::Ki => p.k_i_n_m_per_rad = v,
            PlatformParam::Bi => p.b_i_n_m_s_per_rad = v,
            PlatformParam::Kz => p.k_z_n_per_m = v,
            PlatformParam::Bz => p.b_z_n_s_per_m = v,
        }
    }

    /// The gimbal axis and the parameter of its Model A tandem (None: the vertical).
    pub fn on_axis(self) -> Option<(Axis, Param)> {
        match self {
            PlatformParam::Ko => Some((Axis::Pitch, Param::K)),
            PlatformParam::Bo => Some((Axis::Pitch, Param::B)),
            PlatformParam::Ki => Some((Axis::Roll, Param::K)),
            PlatformParam::Bi => Some((Axis::Roll, Param::B)),
            PlatformParam::Kz | PlatformParam::Bz => None,
        }
    }
}

/// The axis's name, as the report prints it.
pub fn axis_name(axis: Axis) -> &'static str {
    match axis {
        Axis::Pitch => "pitch",
        Axis::Roll => "roll",
    }
}

/// A gap-free platform record: the three base inputs and the measured bed outputs, sampled
/// together.
#[derive(Debug, Clone, Copy)]
pub struct PlatformRun<'a> {
    pub z0: &'a [f64],
    pub phi0: &'a [f64],
    pub psi0: &'a [f64],
    pub bed_pitch: &'a [f64],
    pub bed_roll: &'a [f64],
    /// The bed's vertical displacement, when recorded (then in the full check).
    pub bed_z: Option<&'a [f64]>,
}

/// One gimbal axis fitted as Model A.
#[derive(Debug, Clone, Serialize)]
pub struct AxisFit {
    pub axis: Axis,
    /// The platform's names of the axis's estimates, in `calibration.estimates`' order.
    pub free: Vec<PlatformParam>,
    pub calibration: Calibration,
}

/// The full nonlinear Model C replayed at the fitted set on the recorded base inputs: the fit
/// 100 (1 - |y - y_model| / |y - mean y|) of each bed output over the fitted window [%].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FullCheck {
    pub fit_pct: Vec<(&'static str, f64)>,
}

/// What the platform's calibration found.
#[derive(Debug, Clone, Serialize)]
pub struct PlatformCalibration {
    /// The model in the residual, in words (for the report).
    pub method: &'static str,
    pub axes: Vec<AxisFit>,
    /// The start with the estimates in.
    #[serde(skip)]
    pub params: PlatformParams,
    /// None when the full check was not asked for.
    pub full_check: Option<FullCheck>,
    /// Replays of the full Model C (the model check's and the full check's).
    pub check_replays: usize,
    pub settings: Settings,
}

/// The method, as the report states it.
pub const METHOD: &str = "decomposed: each gimbal axis fitted as linear Model A; its bias against the full \
                          nonlinear Model C found by one full replay at the fit, fitted again; the result \
                          checked by one more full replay";

/// Estimates `free` (gimbal parameters) from `run`, sampled uniformly at `fs_hz`, starting
/// from `start` (which also holds every fixed parameter); with `full_check`, the fitted set
/// is replayed once through the full Model C (see the module's text).
pub fn calibrate_platform(
    start: &PlatformParams,
    free: &[PlatformParam],
    run: &PlatformRun<'_>,
    fs_hz: f64,
    settings: Settings,
    full_check: bool,
) -> Result<PlatformCalibration> {
    start.validate()?;
    // The fit is Model A's on the linear gimbal springs k_O, k_I (as Model A's calibration).
    for (name, spring) in [
        ("spring_outer", start.spring_outer),
        ("spring_inner", start.spring_inner),
    ] {
        if spring != crate::params::SpringModel::Linear {
            return Err(ReplayError::Setting {
                name,
                reason: "calibration fits the linear gimbal springs: use \"linear\" (k_o, k_i are their stiffness)"
                    .into(),
            });
        }
    }
    if free.is_empty() {
        return Err(ReplayError::Setting {
            name: "free",
            reason: "no parameter to estimate".into(),
        });
    }
    for (i, f) in free.iter().enumerate() {
        if free[..i].contains(f) {
            return Err(ReplayError::Setting {
                name: "free",
                reason: format!("{} is named twice", f.name()),
            });
        }
        if f.on_axis().is_none() {
            return Err(ReplayError::Setting {
                name: "free",
                reason: format!(
                    "{}: the vertical suspension is not fitted yet ({FITTED})",
                    f.name()
                ),
            });
        }
    }
    let n = run.phi0.len();
    let lengths = [
        run.z0.len(),
        run.psi0.len(),
        run.bed_pitch.len(),
        run.bed_roll.len(),
        run.bed_z.map_or(n, <[f64]>::len),
    ];
    if lengths.iter().any(|&l| l != n) {
        return Err(ReplayError::Setting {
            name: "input",
            reason: format!(
                "the platform's channels differ in length ({n} base pitch samples, others {lengths:?})"
            ),
        });
    }
    // The linear decomposed fit of each axis (the model check below replaces Model A's
    // linearization check).
    let linear_settings = Settings {
        linearization: super::Linearization::Off,
        ..settings
    };
    let mut axes = fit_axes(start, free, run, fs_hz, linear_settings, None)?;
    let mut params = start.clone();
    for axis in &axes {
        for (f, e) in axis.free.iter().zip(&axis.calibration.estimates) {
            f.set(&mut params, e.value);
        }
    }
    let mut check_replays = 0;
    if settings.linearization != super::Linearization::Off {
        // The model check: the full nonlinear Model C at the fit, noise-free, on the recorded
        // base inputs, fitted again from the fit by the decomposed linear model.
        let sim = replay_full(&params, run, fs_hz)?;
        check_replays += 1;
        let sim_run = PlatformRun {
            bed_pitch: &sim[0],
            bed_roll: &sim[1],
            ..*run
        };
        let again = fit_axes(&params, free, &sim_run, fs_hz, linear_settings, Some(&params))?;
        for (axis, check) in axes.iter_mut().zip(&again) {
            correct(&mut axis.calibration, &check.calibration, settings.linearization);
        }
        for axis in &axes {
            for (f, e) in axis.free.iter().zip(&axis.calibration.estimates) {
                f.set(&mut params, e.value);
            }
        }
    }
    let full_check = if full_check {
        check_replays += 1;
        Some(full_model_check(&params, run, fs_hz, settings.skip_s)?)
    } else {
        None
    };
    Ok(PlatformCalibration {
        method: METHOD,
        axes,
        params,
        full_check,
        check_replays,
        settings,
    })
}

/// The linear decomposed fit of each axis with free parameters, from `start` (or, for the
/// model check, from `from`, the fit).
fn fit_axes(
    start: &PlatformParams,
    free: &[PlatformParam],
    run: &PlatformRun<'_>,
    fs_hz: f64,
    settings: Settings,
    from: Option<&PlatformParams>,
) -> Result<Vec<AxisFit>> {
    let mut axes = Vec::new();
    for axis in [Axis::Pitch, Axis::Roll] {
        let on: Vec<(PlatformParam, Param)> = free
            .iter()
            .filter_map(|&f| f.on_axis().filter(|(a, _)| *a == axis).map(|(_, p)| (f, p)))
            .collect();
        if on.is_empty() {
            continue;
        }
        let tandem_free: Vec<Param> = on.iter().map(|(_, p)| *p).collect();
        let (input, output) = match axis {
            Axis::Pitch => (run.phi0, run.bed_pitch),
            Axis::Roll => (run.psi0, run.bed_roll),
        };
        let calibration = calibrate(
            &axis_tandem(from.unwrap_or(start), axis),
            &tandem_free,
            input,
            output,
            None,
            fs_hz,
            settings,
        )
        .map_err(|e| ReplayError::PlatformAxis {
            axis: axis_name(axis),
            source: Box::new(e),
        })?;
        axes.push(AxisFit {
            axis,
            free: on.iter().map(|(f, _)| *f).collect(),
            calibration,
        });
    }
    Ok(axes)
}

/// The model check's bias into the estimates, as Model A's linearization check does it: in
/// log-parameters, bias = ln(check / fit); corrected (the default) value = fit exp(-bias),
/// or counted as a systematic error |check - fit|.
fn correct(c: &mut Calibration, check: &Calibration, how: super::Linearization) {
    for (e, k) in c.estimates.iter_mut().zip(&check.estimates) {
        let fitted = e.linear_fit;
        let bias = (k.value / fitted).ln();
        e.linearization_bias = k.value - fitted;
        if how == super::Linearization::Correct {
            e.value = fitted * (-bias).exp();
            e.std_lin = 0.0;
        } else {
            e.std_lin = e.linearization_bias.abs();
        }
        e.std = e.std_stat.hypot(e.std_lin);
        e.ci95 = (e.value - super::Z95 * e.std, e.value + super::Z95 * e.std);
        e.param.set(&mut c.params, e.value);
    }
    c.check_evaluations = check.evaluations;
    c.settings.linearization = how;
}

/// One replay of the full nonlinear Model C at `params` on the run's base inputs, from rest;
/// the fit % of each bed output over the samples without `skip_s` at each end.
pub fn full_model_check(
    params: &PlatformParams,
    run: &PlatformRun<'_>,
    fs_hz: f64,
    skip_s: f64,
) -> Result<FullCheck> {
    let n = run.phi0.len();
    let skip = super::skip_samples(skip_s, fs_hz, n)?;
    let sim = replay_full(params, run, fs_hz)?;
    let window = skip..n.saturating_sub(skip);
    let fit = |sim: &[f64], y: &[f64]| {
        let (y, sim) = (&y[window.clone()], &sim[window.clone()]);
        let mean = y.iter().sum::<f64>() / y.len().max(1) as f64;
        let dev = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>().sqrt();
        let res = y
            .iter()
            .zip(sim)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        100.0 * (1.0 - res / dev)
    };
    let mut fit_pct = vec![
        ("bed_pitch_rad", fit(&sim[0], run.bed_pitch)),
        ("bed_roll_rad", fit(&sim[1], run.bed_roll)),
    ];
    if let Some(z) = run.bed_z {
        fit_pct.push(("bed_z_m", fit(&sim[2], z)));
    }
    Ok(FullCheck { fit_pct })
}

/// The full nonlinear Model C at `params` on the run's base inputs, from rest: θ_b, ϕ_b, z_b.
fn replay_full(params: &PlatformParams, run: &PlatformRun<'_>, fs_hz: f64) -> Result<[Vec<f64>; 3]> {
    let n = run.phi0.len();
    let t: Vec<f64> = (0..n).map(|i| i as f64 / fs_hz).collect();
    let mut sim: [Vec<f64>; 3] = std::array::from_fn(|_| Vec::with_capacity(n));
    let mut model = PlatformBatches::new(params, &ReplaySettings::default())?;
    let mut keep = |frame: &[f64; crate::platform::model::OUTPUTS]| {
        for (s, v) in sim.iter_mut().zip(frame) {
            s.push(*v);
        }
    };
    model.push(&t, [run.z0, run.phi0, run.psi0], &mut keep)?;
    model.finish(&mut keep)?;
    Ok(sim)
}
