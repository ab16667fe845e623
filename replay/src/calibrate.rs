//! Model calibration: the tandem parameters with which the linearized model reproduces a
//! recorded run. Pure: sampled base and frame angles in, estimates out.
//!
//! The estimator is output error, the standard of system identification for a model with a
//! known structure: the model is driven by the recorded base angle (sample for sample, the
//! input held linear between samples, discretized exactly) and the parameters minimize the
//! squared difference between the simulated and the measured frame angle, by Levenberg–
//! Marquardt (the `levenberg-marquardt` crate, a port of MINPACK's lmder) on the logarithms of
//! the free parameters. Restricted to a band, the residuals are the residual's DFT lines in the
//! band, and the cost is the sum over the band of |X|^2 |H_measured - T_model|^2: the
//! coherence-weighted FRF error, since gamma^2/(1 - gamma^2) = Sxx |H|^2 / Snn (with white
//! noise). Unlike a fit to a Welch estimate it has no window bias and needs no choice of
//! segment length.
//!
//! The standard errors are the Gauss–Newton covariance s^2 (J^T J)^-1 at the optimum, with the
//! residual variance per residual: what the measurement noise alone allows. Model error is not in them; the fit before and
//! after says how well the structure fits.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Owned};
use serde::Serialize;

use crate::error::{ReplayError, Result};
use crate::linear;
use crate::params::{SpringModel, TandemParams};

/// A parameter calibration may estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Param {
    /// Angular momentum of one gyro H [N m s].
    H,
    /// Suspension stiffness k [N m/rad].
    K,
    /// Suspension damping b [N m s/rad].
    B,
    /// Compensation feedback k_c [N m/rad].
    Kc,
    /// Correction feedback k_k [N m/rad].
    Kk,
    /// Precession damping b_delta [N m s/rad].
    BDelta,
    /// Frame inertia J_f [kg m^2].
    Jf,
    /// Pendulum damping b_p [N m s/rad].
    Bp,
}

impl Param {
    pub const ALL: [Param; 8] = [
        Param::H,
        Param::K,
        Param::B,
        Param::Kc,
        Param::Kk,
        Param::BDelta,
        Param::Jf,
        Param::Bp,
    ];

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name().eq_ignore_ascii_case(s))
    }

    /// A comma-separated list of parameters, e.g. `H,k,b` (case-insensitive).
    pub fn parse_list(list: &str) -> Result<Vec<Self>> {
        list.split(',')
            .map(|s| Self::parse(s.trim()).ok_or_else(|| ReplayError::UnknownParam { name: s.to_owned() }))
            .collect()
    }

    /// The short name (as on the command line).
    pub fn name(self) -> &'static str {
        match self {
            Param::H => "H",
            Param::K => "k",
            Param::B => "b",
            Param::Kc => "kc",
            Param::Kk => "kk",
            Param::BDelta => "b_delta",
            Param::Jf => "j_f",
            Param::Bp => "b_p",
        }
    }

    /// The parameter file's key.
    pub fn key(self) -> &'static str {
        match self {
            Param::H => "h_n_m_s",
            Param::K => "k_n_m_per_rad",
            Param::B => "b_n_m_s_per_rad",
            Param::Kc => "k_c_n_m_per_rad",
            Param::Kk => "k_k_n_m_per_rad",
            Param::BDelta => "b_delta_n_m_s_per_rad",
            Param::Jf => "j_f_kg_m2",
            Param::Bp => "b_p_n_m_s_per_rad",
        }
    }

    pub fn get(self, p: &TandemParams) -> f64 {
        match self {
            Param::H => p.h_n_m_s,
            Param::K => p.k_n_m_per_rad,
            Param::B => p.b_n_m_s_per_rad,
            Param::Kc => p.k_c_n_m_per_rad,
            Param::Kk => p.k_k_n_m_per_rad,
            Param::BDelta => p.b_delta_n_m_s_per_rad,
            Param::Jf => p.j_f_kg_m2,
            Param::Bp => p.b_p_n_m_s_per_rad,
        }
    }

    pub fn set(self, p: &mut TandemParams, v: f64) {
        match self {
            Param::H => p.h_n_m_s = v,
            Param::K => p.k_n_m_per_rad = v,
            Param::B => p.b_n_m_s_per_rad = v,
            Param::Kc => p.k_c_n_m_per_rad = v,
            Param::Kk => p.k_k_n_m_per_rad = v,
            Param::BDelta => p.b_delta_n_m_s_per_rad = v,
            Param::Jf => p.j_f_kg_m2 = v,
            Param::Bp => p.b_p_n_m_s_per_rad = v,
        }
    }
}

/// How to calibrate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Settings {
    /// Band the fit is restricted to [Hz] (None: the whole record as sampled).
    pub band_hz: Option<(f64, f64)>,
    /// Left out of the cost at each end [s]: the start from rest, and the band filter's edges.
    pub skip_s: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            band_hz: None,
            skip_s: 3.0,
        }
    }
}

/// One estimated parameter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    pub param: Param,
    pub key: &'static str,
    pub start: f64,
    pub value: f64,
    /// One standard error from the measurement noise.
    pub std: f64,
}

/// What calibration found.
#[derive(Debug, Clone, Serialize)]
pub struct Calibration {
    pub estimates: Vec<Estimate>,
    /// Correlation of the estimates (row-major, in `estimates` order).
    pub correlation: Vec<Vec<f64>>,
    #[serde(skip)]
    pub params: TandemParams,
    /// RMS of measured minus model frame angle in the fitted window [rad], before and after.
    pub rms_before_rad: f64,
    pub rms_after_rad: f64,
    /// Normalized fit 100 (1 - |y - y_model| / |y - mean y|) [%], before and after.
    pub fit_before_pct: f64,
    pub fit_after_pct: f64,
    pub evaluations: usize,
    pub termination: String,
    /// Samples in the fitted window, and residuals in the fit (samples, or two per line of
    /// the band).
    pub samples: usize,
    pub residuals: usize,
    pub settings: Settings,
}

/// The linearized tandem model stepped exactly for an input linear between samples:
/// x_{k+1} = Phi x_k + g_u u_k + g_d (u_{k+1} - u_k) / dt, y = C x.
struct Discrete {
    phi: DMatrix<f64>,
    g_u: DVector<f64>,
    g_d: DVector<f64>,
}

impl Discrete {
    fn new(p: &TandemParams, dt: f64) -> Self {
        let ss = linear::tandem_state_space(p);
        let n = ss.a.nrows();
        // z = [x, u_k, w, d] with w' = d (w = tau d), u_k' = d' = 0; x' = A x + b0 (u_k + w) + b1 d.
        let mut m = DMatrix::<f64>::zeros(n + 3, n + 3);
        m.view_mut((0, 0), (n, n)).copy_from(&ss.a);
        for i in 0..n {
            m[(i, n)] = ss.b[(i, 0)];
            m[(i, n + 1)] = ss.b[(i, 0)];
            m[(i, n + 2)] = ss.b[(i, 1)];
        }
        m[(n + 1, n + 2)] = 1.0;
        let e = (m * dt).exp();
        Self {
            phi: e.view((0, 0), (n, n)).into_owned(),
            g_u: e.view((0, n), (n, 1)).column(0).into_owned(),
            g_d: e.view((0, n + 2), (n, 1)).column(0).into_owned(),
        }
    }

    /// The frame angle q1 and the precession angle q2 (states 0 and 2) for the input `u`,
    /// starting at rest with the frame at the first base angle (the replay engine's `Rest`; a
    /// mismatch dies out within the skipped start).
    fn simulate(&self, u: &[f64], dt: f64, frame: &mut Vec<f64>, precession: &mut Vec<f64>) {
        let n = self.phi.nrows();
        frame.clear();
        precession.clear();
        frame.reserve(u.len());
        precession.reserve(u.len());
        let mut x = vec![0.0; n];
        x[0] = u.first().copied().unwrap_or(0.0);
        let mut next = vec![0.0; n];
        let phi: Vec<f64> = (0..n * n).map(|k| self.phi[(k / n, k % n)]).collect();
        let (gu, gd) = (self.g_u.as_slice(), self.g_d.as_slice());
        for k in 0..u.len() {
            frame.push(x[0]);
            precession.push(x[2]);
            if k + 1 == u.len() {
                break;
            }
            let d = (u[k + 1] - u[k]) / dt;
            for (i, nx) in next.iter_mut().enumerate() {
                let row = &phi[i * n..(i + 1) * n];
                *nx = row.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>() + gu[i] * u[k] + gd[i] * d;
            }
            std::mem::swap(&mut x, &mut next);
        }
    }
}

/// The residual's spectrum over a band, as real residuals: by Parseval its energy is the
/// band's share of the residual's.
struct BandResidual {
    fft: std::sync::Arc<dyn realfft::RealToComplex<f64>>,
    bins: std::ops::Range<usize>,
    scale: f64,
}

impl BandResidual {
    fn new(n: usize, fs: f64, (lo, hi): (f64, f64)) -> Self {
        let fft = realfft::RealFftPlanner::<f64>::new().plan_fft_forward(n);
        let df = fs / n as f64;
        let a = (lo / df).ceil() as usize;
        let b = ((hi / df).floor() as usize + 1).min(n / 2 + 1);
        Self {
            fft,
            bins: a..b.max(a),
            // |R_k|^2 counted twice (k and n - k) over n: the mean square in the band.
            scale: (2.0 / n as f64).sqrt(),
        }
    }

    fn apply(&self, r: &mut [f64]) -> Option<Vec<f64>> {
        let mut spec = self.fft.make_output_vec();
        self.fft.process(r, &mut spec).ok()?;
        let mut out = Vec::with_capacity(2 * self.bins.len());
        for c in &spec[self.bins.clone()] {
            out.push(c.re * self.scale);
            out.push(c.im * self.scale);
        }
        Some(out)
    }
}

struct Problem<'a> {
    base: TandemParams,
    band: Option<BandResidual>,
    free: &'a [Param],
    /// log of the free parameters.
    theta: DVector<f64>,
    u: &'a [f64],
    y: &'a [f64],
    /// The measured precession angle, fitted too when given, and the weights (1/noise).
    yp: Option<&'a [f64]>,
    weights: (f64, f64),
    dt: f64,
    residual_len: usize,
    window: std::ops::Range<usize>,
}

/// The residual of a trial step onto an unstable model, far above any stable one's (the
/// outputs are weighted to unit RMS).
const PENALTY: f64 = 1e6;

impl Problem<'_> {
    fn params_at(&self, theta: &DVector<f64>) -> TandemParams {
        let mut p = self.base.clone();
        for (k, &f) in self.free.iter().enumerate() {
            f.set(&mut p, theta[k].exp());
        }
        p
    }

    fn residuals_at(&self, theta: &DVector<f64>) -> Option<DVector<f64>> {
        let p = self.params_at(theta);
        let d = Discrete::new(&p, self.dt);
        if d.phi.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let (mut sim, mut sim_p) = (Vec::new(), Vec::new());
        d.simulate(self.u, self.dt, &mut sim, &mut sim_p);
        let mut all = self.part(&sim, self.y, self.weights.0)?;
        if let Some(yp) = self.yp {
            all.extend(self.part(&sim_p, yp, self.weights.1)?);
        }
        Some(DVector::from_vec(all))
    }

    /// The frame angle's residuals, unweighted (what the fit % is reported on).
    fn frame_residuals(&self, theta: &DVector<f64>) -> Option<DVector<f64>> {
        let p = self.params_at(theta);
        let d = Discrete::new(&p, self.dt);
        let (mut sim, mut sim_p) = (Vec::new(), Vec::new());
        d.simulate(self.u, self.dt, &mut sim, &mut sim_p);
        self.part(&sim, self.y, 1.0).map(DVector::from_vec)
    }

    /// One output's weighted residuals (samples, or the band's lines).
    fn part(&self, sim: &[f64], y: &[f64], w: f64) -> Option<Vec<f64>> {
        let mut r: Vec<f64> = self.window.clone().map(|i| w * (sim[i] - y[i])).collect();
        // An unstable trial diverges: say so instead of handing LM infinities.
        if r.iter().any(|v| !v.is_finite()) || sim.iter().any(|v| v.abs() > 1e3) {
            return None;
        }
        match &self.band {
            Some(b) => b.apply(&mut r),
            None => Some(r),
        }
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.theta.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.theta.clone()
    }

    /// A trial step onto an unstable model gets a residual far above any stable one, so that
    /// the step is refused and the trust region shrinks (instead of ending the fit).
    fn residuals(&self) -> Option<DVector<f64>> {
        self.residuals_at(&self.theta)
            .or_else(|| Some(DVector::from_element(self.residual_len, PENALTY)))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        jacobian(self, &self.theta)
    }
}

/// Central differences in log-parameters (the residuals are smooth in them).
fn jacobian(p: &Problem<'_>, theta: &DVector<f64>) -> Option<DMatrix<f64>> {
    let h = 1e-5;
    let mut cols = Vec::with_capacity(theta.len());
    for k in 0..theta.len() {
        let mut a = theta.clone();
        let mut b = theta.clone();
        a[k] += h;
        b[k] -= h;
        let (ra, rb) = (p.residuals_at(&a)?, p.residuals_at(&b)?);
        cols.push((ra - rb) / (2.0 * h));
    }
    Some(DMatrix::from_columns(&cols))
}

fn describe(free: &[Param], theta: &DVector<f64>) -> String {
    free.iter()
        .zip(theta.iter())
        .map(|(f, t)| format!("{} = {:.4}", f.name(), t.exp()))
        .collect::<Vec<_>>()
        .join(", ")
}

fn fit_pct(r: &DVector<f64>, y: &[f64]) -> f64 {
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let dev: f64 = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>().sqrt();
    100.0 * (1.0 - r.norm() / dev)
}

/// Estimates `free` from the base angle `input` and the frame angle `output`, sampled
/// uniformly at `fs_hz`, starting from `start` (which also holds every fixed parameter).
pub fn calibrate(
    start: &TandemParams,
    free: &[Param],
    input: &[f64],
    output: &[f64],
    precession: Option<&[f64]>,
    fs_hz: f64,
    settings: Settings,
) -> Result<Calibration> {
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
        if f.get(start).is_nan() || f.get(start) <= 0.0 {
            return Err(ReplayError::Setting {
                name: "free",
                reason: format!(
                    "{} starts at {} ({}); calibration needs a positive start",
                    f.name(),
                    f.get(start),
                    f.key()
                ),
            });
        }
    }
    if start.spring != SpringModel::Linear {
        return Err(ReplayError::Setting {
            name: "spring",
            reason:
                "calibration fits the linearized model: use spring = \"linear\" (k is the spring's stiffness)"
                    .into(),
        });
    }
    if input.len() != output.len() || precession.is_some_and(|p| p.len() != input.len()) {
        return Err(ReplayError::Setting {
            name: "input",
            reason: format!(
                "{} base samples but {} frame samples{}",
                input.len(),
                output.len(),
                precession
                    .map(|p| format!(" and {} precession samples", p.len()))
                    .unwrap_or_default()
            ),
        });
    }
    if !(fs_hz.is_finite() && fs_hz > 0.0) {
        return Err(ReplayError::Setting {
            name: "fs",
            reason: format!("{fs_hz} Hz"),
        });
    }
    for (channel, x) in [
        ("the base angle", input),
        ("the frame angle", output),
        ("the precession angle", precession.unwrap_or(&[])),
    ] {
        if let Some((index, &value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ReplayError::NonFinite {
                index,
                channel,
                value,
            });
        }
    }
    let n = input.len();
    let skip = (settings.skip_s * fs_hz).round() as usize;
    if n < 2 * skip + 10 * free.len() + 100 {
        return Err(ReplayError::TooFewSamples {
            got: n,
            need: 2 * skip + 10 * free.len() + 100,
        });
    }
    let window = skip..n - skip;
    let band = match settings.band_hz {
        Some((lo, hi)) => {
            if !(lo >= 0.0 && hi > lo && hi <= fs_hz / 2.0) {
                return Err(ReplayError::Setting {
                    name: "band",
                    reason: format!("{lo}-{hi} Hz is not inside 0-{} Hz", fs_hz / 2.0),
                });
            }
            let b = BandResidual::new(window.len(), fs_hz, (lo, hi));
            if b.bins.len() < free.len() {
                return Err(ReplayError::Setting {
                    name: "band",
                    reason: format!("{lo}-{hi} Hz holds {} frequency lines; widen it", b.bins.len()),
                });
            }
            Some(b)
        }
        None => None,
    };
    let theta0 = DVector::from_iterator(free.len(), free.iter().map(|f| f.get(start).ln()));
    let mut problem = Problem {
        base: start.clone(),
        band,
        free,
        theta: theta0.clone(),
        u: input,
        y: output,
        yp: precession,
        weights: (1.0, 1.0),
        dt: 1.0 / fs_hz,
        window: window.clone(),
        residual_len: 0,
    };
    let y_win = &output[window.clone()];
    let r0 = problem
        .frame_residuals(&theta0)
        .ok_or_else(|| ReplayError::Setting {
            name: "start",
            reason: "the model at the starting parameters diverges (unstable); start from a stable set"
                .into(),
        })?;
    problem.residual_len = r0.len() * if precession.is_some() { 2 } else { 1 };
    // Each output weighted by 1/its residual RMS (a noise estimate): first at the start, then
    // at the first optimum, and fitted again from there.
    let mut report = None;
    let mut evaluations = 0;
    for _pass in 0..2 {
        let (wf, wp) = problem.weights;
        let theta = problem.theta.clone();
        let split = problem.residuals_at(&theta).ok_or_else(|| ReplayError::Setting {
            name: "fit",
            reason: format!("the model is unstable at {}", describe(free, &theta)),
        })?;
        let nf = split.len() / if problem.yp.is_some() { 2 } else { 1 };
        let rms = |v: &[f64]| {
            (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64)
                .sqrt()
                .max(1e-30)
        };
        problem.weights = (
            wf / rms(&split.as_slice()[..nf]),
            if problem.yp.is_some() {
                wp / rms(&split.as_slice()[nf..])
            } else {
                1.0
            },
        );
        // A small first trust region: far trial points are often unstable models.
        let (p, r) = LevenbergMarquardt::new()
            .with_patience(200)
            .with_stepbound(0.05)
            .minimize(problem);
        problem = p;
        evaluations += r.number_of_evaluations;
        report = Some(r);
    }
    let report = report.ok_or_else(|| ReplayError::Setting {
        name: "fit",
        reason: "no fit ran".into(),
    })?;
    let theta = problem.theta.clone();
    let r_all = problem.residuals_at(&theta).ok_or_else(|| ReplayError::Setting {
        name: "fit",
        reason: format!(
            "the fit ended on an unstable model ({:?} after {} evaluations, at {})",
            report.termination,
            report.number_of_evaluations,
            describe(free, &theta)
        ),
    })?;
    if !report.termination.was_successful() {
        return Err(ReplayError::Setting {
            name: "fit",
            reason: format!("Levenberg-Marquardt stopped: {:?}", report.termination),
        });
    }
    // Covariance in log-parameters, then in the parameters (sigma_p = p sigma_log): over the
    // whole window every sample is a residual; over a band, every frequency line two.
    let r = problem
        .frame_residuals(&theta)
        .ok_or_else(|| ReplayError::Setting {
            name: "fit",
            reason: "the fit ended on an unstable model".into(),
        })?;
    let m_all = r_all.len() as f64;
    let j = jacobian(&problem, &theta).ok_or_else(|| ReplayError::Setting {
        name: "fit",
        reason: "no Jacobian at the optimum".into(),
    })?;
    let jtj = j.transpose() * &j;
    let s2 = r_all.norm_squared() / (m_all - free.len() as f64).max(1.0);
    let m = r.len() as f64;
    let cov = jtj.try_inverse().map(|inv| inv * s2);
    let cov = cov.unwrap_or_else(|| DMatrix::from_element(free.len(), free.len(), f64::NAN));
    let params = problem.params_at(&theta);
    let estimates = free
        .iter()
        .enumerate()
        .map(|(k, &f)| Estimate {
            param: f,
            key: f.key(),
            start: f.get(start),
            value: f.get(&params),
            std: f.get(&params) * cov[(k, k)].max(0.0).sqrt(),
        })
        .collect();
    let correlation = (0..free.len())
        .map(|a| {
            (0..free.len())
                .map(|b| cov[(a, b)] / (cov[(a, a)] * cov[(b, b)]).sqrt())
                .collect()
        })
        .collect();
    Ok(Calibration {
        estimates,
        correlation,
        params,
        rms_before_rad: r0.norm() / m.sqrt(),
        rms_after_rad: r.norm() / m.sqrt(),
        // (over a band: the RMS of the residual's part in the band)
        fit_before_pct: fit_pct(&r0, y_win),
        fit_after_pct: fit_pct(&r, y_win),
        evaluations,
        termination: format!("{:?}", report.termination),
        samples: window.len(),
        residuals: r_all.len(),
        settings,
    })
}
