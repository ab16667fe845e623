//! Model C's nonlinear model (MODEL.md 4): the 5×5 mass-matrix solve of the generated
//! Lagrange equations ([`super::generated`]), the generalized forces of 4.5 with Model A's
//! per-axis options (derivative gains, precession friction, ideal vertical, and per gimbal
//! the pneumatic springs of 2.6 or the pressure servo (A4)), then the two apparent-vertical
//! sensors (4.6), which need q''.
//!
//! State (18 slots, fixed so one integrator serves every variant): `[q_a, q_o, q_i, β_x, β_y,
//! ε_p, ε_r]`, their rates, then two slots per gimbal (outer at [`AIR_OUTER`], inner at
//! [`AIR_INNER`]): the pressures p1, p2 [Pa] of pneumatic springs, the air torque M_a [N m] of
//! the servo in the first, unused (and constant) with a linear spring. With the ideal
//! vertical the sensor states are held at 0 and ε_p = −θ_b, ε_r = −ϕ_b. An air-spring gimbal
//! is evaluated with k_O (k_I) = 0 in the generated terms (the ½ k q² of the potential) and
//! the air torque added to its generalized force, which then carries no direct −k_c β.

use crate::base_motion::{BaseMotion, BaseSegment};
use crate::engine::{self, within_bounds};
use crate::error::Result;
use crate::integrate::{Integrator, Stepper};
use crate::params::{FrictionModel, SpringModel, VerticalSensor};
use crate::platform::generated::{self, Dynamics};
use crate::platform::params::PlatformParams;
use crate::pneumatic::AirSprings;
use crate::trig::sin_cos;

pub use crate::platform::shift::{DrivenPlatform, SampledPlatform, Shift};

/// State size.
pub const N: usize = 18;
/// The mechanical part of the state (coordinates, sensors and their rates) comes first.
pub const MECHANICAL: usize = 14;
/// The outer gimbal's air-spring slots (p1, p2, or M_a and an unused one).
pub const AIR_OUTER: usize = 14;
/// The inner gimbal's air-spring slots.
pub const AIR_INNER: usize = 16;
/// Generalized coordinates (q_a, q_o, q_i, β_x, β_y).
pub const NQ: usize = 5;
/// Offset of the rates in the state.
pub const RATES: usize = 7;
/// Indices of the coordinates and sensor states in the state.
pub const Q_A: usize = 0;
pub const Q_O: usize = 1;
pub const Q_I: usize = 2;
pub const BETA_X: usize = 3;
pub const BETA_Y: usize = 4;
pub const EPS_P: usize = 5;
pub const EPS_R: usize = 6;
/// Number of outputs, in `vocab::layout::SIM_PLATFORM`'s order:
/// [θ_b, ϕ_b, z_b, β_x, β_y, q_o, q_i].
pub const OUTPUTS: usize = 7;

/// One gimbal axis's coordinate, the precession angle its compensation reads and its air
/// slots: outer (q_o, β_x), inner (q_i, β_y).
const AXES: [(usize, usize, usize); 2] = [(Q_O, BETA_X, AIR_OUTER), (Q_I, BETA_Y, AIR_INNER)];

/// Model C with its parameters and a mask of locked coordinates.
#[derive(Debug, Clone)]
pub struct Platform {
    p: PlatformParams,
    /// `p` with k_O, k_I = 0 on the air-spring gimbals: what the generated terms see.
    terms: PlatformParams,
    air: AirSprings,
    k_theta: f64,
    locked: [bool; NQ],
}

impl Platform {
    /// The model of a validated parameter set, no coordinate locked.
    pub fn new(p: &PlatformParams) -> Result<Self> {
        p.validate()?;
        let mut terms = p.clone();
        if p.spring_outer != SpringModel::Linear {
            terms.k_o_n_m_per_rad = 0.0;
        }
        if p.spring_inner != SpringModel::Linear {
            terms.k_i_n_m_per_rad = 0.0;
        }
        let air = p.air_springs();
        Ok(Self {
            p: p.clone(),
            terms,
            k_theta: air.k_theta(),
            air,
            locked: [false; NQ],
        })
    }

    /// `x` with the air-spring slots at their values for its coordinates: pressures
    /// p0 V0 / V(l_j) of springs filled at p0 with the gimbal at 0 (MODEL.md 2.6), the servo's
    /// torque at its static value −k_c β; zero with a linear spring.
    pub fn with_air_filled(&self, mut x: [f64; N]) -> [f64; N] {
        for (axis, &(q, beta, slot)) in AXES.iter().enumerate() {
            let (qv, bv) = (self.coordinate(&x, q), self.coordinate(&x, beta));
            let (a, b) = match self.p.springs()[axis] {
                SpringModel::Linear => (0.0, 0.0),
                SpringModel::Pneumatic => self.air.filled_pressures(qv),
                SpringModel::Servo => (-self.p.k_c_n_m_per_rad * bv, 0.0),
            };
            x[slot] = a;
            x[slot + 1] = b;
        }
        x
    }

    /// The state slots this variant moves (the mechanical ones less the ideal vertical's
    /// held sensors, then the air-spring slots in use), in order.
    pub fn moving_states(&self) -> Vec<usize> {
        let ideal = self.p.sensor == VerticalSensor::Ideal;
        let mut keep: Vec<usize> = (0..MECHANICAL)
            .filter(|j| !(ideal && [EPS_P, EPS_R, RATES + EPS_P, RATES + EPS_R].contains(j)))
            .collect();
        for (axis, &(_, _, slot)) in AXES.iter().enumerate() {
            match self.p.springs()[axis] {
                SpringModel::Linear => {}
                SpringModel::Pneumatic => keep.extend([slot, slot + 1]),
                SpringModel::Servo => keep.push(slot),
            }
        }
        keep
    }

    fn coordinate(&self, x: &[f64; N], j: usize) -> f64 {
        if self.locked[j] { 0.0 } else { x[j] }
    }

    /// The same model with the coordinates where `locked` is true held at 0 with zero rate
    /// (their rows and columns left out of the solve: they are removed from the Lagrangian;
    /// their state slots keep whatever the initial state gives them and are not read).
    pub fn with_locked(mut self, locked: [bool; NQ]) -> Self {
        self.locked = locked;
        self
    }

    pub fn params(&self) -> &PlatformParams {
        &self.p
    }

    /// The same model with another precession friction (the parameters were validated).
    pub(crate) fn with_friction(&self, friction: FrictionModel) -> Self {
        let mut m = self.clone();
        m.p.friction = friction;
        m.terms.friction = friction;
        m
    }

    /// The integration variables the replays step in ([`Shift`]).
    pub fn shift(&self) -> Shift {
        Shift::new(self)
    }

    /// s = [q, u] and v = [q', u'], with the locked coordinates at 0 whatever the state says.
    fn split(&self, x: &[f64; N], b: &BaseMotion) -> ([f64; 8], [f64; 8]) {
        let mut s = [0.0; 8];
        let mut v = [0.0; 8];
        for j in 0..NQ {
            if !self.locked[j] {
                s[j] = x[j];
                v[j] = x[RATES + j];
            }
        }
        s[NQ..].copy_from_slice(&b.u);
        v[NQ..].copy_from_slice(&b.du);
        (s, v)
    }

    /// The sensor errors (ε_p, ε_r) and their rates: the pendulum states, or with the ideal
    /// vertical −θ_b, −ϕ_b and their rates from ω_I.
    fn sensor_errors(&self, x: &[f64; N], s: &[f64; 8], v: &[f64; 8]) -> ([f64; 2], [f64; 2]) {
        match self.p.sensor {
            VerticalSensor::Pendulum => ([x[EPS_P], x[EPS_R]], [x[RATES + EPS_P], x[RATES + EPS_R]]),
            VerticalSensor::Ideal => {
                let [theta, phi, _] = generated::outputs(&self.p, s);
                let [wx, wy, wz] = generated::omega_i(s, v);
                // Z in I axes, (a, b, c) = (−sin θ, cos θ sin ϕ, cos θ cos ϕ); d/dt = −ω × Z.
                let (st, ct) = sin_cos(theta);
                let (sf, cf) = sin_cos(phi);
                let (a, b, c) = (-st, ct * sf, ct * cf);
                let a_dot = wz * b - wy * c;
                let b_dot = wx * c - wz * a;
                let c_dot = wy * a - wx * b;
                let theta_dot = -a_dot / ct;
                let phi_dot = (c * b_dot - b * c_dot) / (b * b + c * c);
                ([-theta, -phi], [-theta_dot, -phi_dot])
            }
        }
    }

    /// dx/dt at time `_t` for the state `x` under the base motion `b`.
    pub fn rhs(&self, _t: f64, x: &[f64; N], b: &BaseMotion, dx: &mut [f64; N]) {
        let p = &self.p;
        let (s, v) = self.split(x, b);
        let mut d = Dynamics::default();
        generated::dynamics(&self.terms, &s, &v, &b.ddu, &mut d);
        let (eps, eps_dot) = self.sensor_errors(x, &s, &v);
        // Generalized forces of 4.5 (without dry friction).
        let qd = &v[..NQ];
        let la_c = p.l_a_m * sin_cos(p.gamma0_rad + s[Q_A]).1;
        let mut rhs = d.f;
        rhs[Q_A] -= p.b_z_n_s_per_m * la_c * la_c * qd[Q_A];
        for ((&(q, beta, slot), b_gimbal), spring) in AXES
            .iter()
            .zip([p.b_o_n_m_s_per_rad, p.b_i_n_m_s_per_rad])
            .zip(p.springs())
        {
            if spring == SpringModel::Linear {
                rhs[q] -= b_gimbal * qd[q] + p.k_c_n_m_per_rad * s[beta] + p.k_cd_n_m_s_per_rad * qd[beta];
                dx[slot] = 0.0;
                dx[slot + 1] = 0.0;
                continue;
            }
            // The air springs across the axle (q_r = the gimbal angle, relative to its carrier)
            // carry the compensation: the pressures' set points, or the servo's target.
            let m_des = -p.k_c_n_m_per_rad * s[beta];
            let m_air = if spring == SpringModel::Pneumatic {
                let r = self.air.rates(m_des, s[q], qd[q], x[slot], x[slot + 1]);
                dx[slot] = r.dp1;
                dx[slot + 1] = r.dp2;
                r.m_air_n_m
            } else {
                dx[slot] = (m_des - x[slot]) / p.tau_v_s - self.k_theta * qd[q];
                dx[slot + 1] = 0.0;
                x[slot]
            };
            rhs[q] += m_air - b_gimbal * qd[q] - p.k_cd_n_m_s_per_rad * qd[beta];
        }
        for (j, e) in [(BETA_X, 0), (BETA_Y, 1)] {
            rhs[j] -= p.b_delta_n_m_s_per_rad * qd[j]
                + p.k_k_n_m_per_rad * eps[e]
                + p.k_kd_n_m_s_per_rad * eps_dot[e];
        }
        let qdd = self.solve_with_friction(&d.m, rhs, qd);
        // Sensors (S_p), (S_r), after the solve.
        let mut sens = d.sensor0;
        for (k, row) in d.sensor_qdd.iter().enumerate() {
            sens[k] += row.iter().zip(&qdd).map(|(c, a)| c * a).sum::<f64>();
        }
        let [f_x, f_y, f_z, wd_x, wd_y] = sens;
        let (e_dd_p, e_dd_r) = match p.sensor {
            VerticalSensor::Pendulum => {
                let mpl = p.m_p_kg * p.l_p_m;
                let ((sin_p, cos_p), (sin_r, cos_r)) = (sin_cos(x[EPS_P]), sin_cos(x[EPS_R]));
                let (epd, erd) = (x[RATES + EPS_P], x[RATES + EPS_R]);
                (
                    -wd_y - (p.b_p_n_m_s_per_rad * epd + mpl * (f_z * sin_p - f_x * cos_p)) / p.j_pp_kg_m2,
                    -wd_x - (p.b_p_n_m_s_per_rad * erd + mpl * (f_z * sin_r + f_y * cos_r)) / p.j_pp_kg_m2,
                )
            }
            VerticalSensor::Ideal => (0.0, 0.0),
        };
        dx[..NQ].copy_from_slice(qd);
        dx[RATES..RATES + NQ].copy_from_slice(&qdd);
        let pendulum = p.sensor == VerticalSensor::Pendulum;
        dx[EPS_P] = if pendulum { x[RATES + EPS_P] } else { 0.0 };
        dx[EPS_R] = if pendulum { x[RATES + EPS_R] } else { 0.0 };
        dx[RATES + EPS_P] = e_dd_p;
        dx[RATES + EPS_R] = e_dd_r;
    }

    /// q'' from M q'' = rhs + M_fr with the precession friction of 4.5 (Model A's, per axis):
    /// none; smooth (−M_C tanh(β'/v_s) − b_δ' β'); or Karnopp: slipping axes (|β'| > v_ε) get
    /// −M_C sign(β'), an axis in the stick band is held (β'' = 0) by the torque R that holding
    /// needs while |R| ≤ M_S, and gets R clamped to ±M_S past it (Model A's −clamp(Q, ±M_S):
    /// R = −Q when the mass matrix is diagonal). The clamp is decided on a solve with every
    /// stick-band axis held, then the axes that broke away are released in a second solve.
    fn solve_with_friction(&self, m: &[[f64; NQ]; NQ], mut rhs: [f64; NQ], qd: &[f64]) -> [f64; NQ] {
        let p = &self.p;
        let mut held = self.locked;
        match p.friction {
            FrictionModel::None => {}
            FrictionModel::Smooth => {
                for j in [BETA_X, BETA_Y] {
                    rhs[j] -=
                        p.m_c_n_m * (qd[j] / p.v_s_rad_per_s).tanh() + p.b_delta_prime_n_m_s_per_rad * qd[j];
                }
            }
            FrictionModel::Karnopp => {
                let mut stick = [false; NQ];
                for j in [BETA_X, BETA_Y] {
                    if self.locked[j] {
                        continue;
                    }
                    if qd[j].abs() > p.v_eps_rad_per_s {
                        rhs[j] -= p.m_c_n_m * qd[j].signum();
                    } else {
                        stick[j] = true;
                        held[j] = true;
                    }
                }
                if stick.iter().any(|&b| b) {
                    let a = solve_masked(m, &rhs, &held);
                    for j in [BETA_X, BETA_Y] {
                        if !stick[j] {
                            continue;
                        }
                        let r: f64 = m[j].iter().zip(&a).map(|(c, x)| c * x).sum::<f64>() - rhs[j];
                        if r.abs() > p.m_s_n_m {
                            rhs[j] += r.clamp(-p.m_s_n_m, p.m_s_n_m);
                            held[j] = false;
                        }
                    }
                }
            }
        }
        solve_masked(m, &rhs, &held)
    }

    /// Outputs in `SIM_PLATFORM`'s order: [θ_b, ϕ_b, z_b, β_x, β_y, q_o, q_i].
    pub fn outputs(&self, x: &[f64; N], b: &BaseMotion) -> [f64; OUTPUTS] {
        let (s, _) = self.split(x, b);
        let [theta, phi, z] = generated::outputs(&self.p, &s);
        [theta, phi, z, s[BETA_X], s[BETA_Y], s[Q_O], s[Q_I]]
    }

    /// E = T₂ + V (MODEL.md 4.10 check 1; conserved with dissipation, feedback and base
    /// motion off), with a pneumatic gimbal's isothermal gas energy in place of ½ k q²
    /// ([`AirSprings::gas_energy`]; conserved with its valves closed). A servo gimbal's
    /// torque state has no energy: E leaves it out.
    pub fn energy(&self, x: &[f64; N], b: &BaseMotion) -> f64 {
        let (s, v) = self.split(x, b);
        let mut e = generated::energy(&self.terms, &s, &v);
        for (axis, &(q, _, slot)) in AXES.iter().enumerate() {
            if self.p.springs()[axis] == SpringModel::Pneumatic {
                e += self.air.gas_energy(s[q], x[slot], x[slot + 1]);
            }
        }
        e
    }
}

/// Solves M a = r over the coordinates not `held` (a = 0 on the held ones) by Cholesky, on
/// the stack. M is symmetric positive definite (a kinetic energy's Hessian).
#[allow(clippy::needless_range_loop)] // the triangular loops read clearer indexed
fn solve_masked(m: &[[f64; NQ]; NQ], r: &[f64; NQ], held: &[bool; NQ]) -> [f64; NQ] {
    if !held.iter().any(|&h| h) {
        return solve_all(m, r);
    }
    let mut idx = [0usize; NQ];
    let mut n = 0;
    for j in 0..NQ {
        if !held[j] {
            idx[n] = j;
            n += 1;
        }
    }
    let mut l = [[0.0; NQ]; NQ];
    for a in 0..n {
        for b in 0..=a {
            let mut sum = m[idx[a]][idx[b]];
            for k in 0..b {
                sum -= l[a][k] * l[b][k];
            }
            l[a][b] = if a == b { sum.sqrt() } else { sum / l[b][b] };
        }
    }
    let mut y = [0.0; NQ];
    for a in 0..n {
        let mut sum = r[idx[a]];
        for k in 0..a {
            sum -= l[a][k] * y[k];
        }
        y[a] = sum / l[a][a];
    }
    let mut out = [0.0; NQ];
    for a in (0..n).rev() {
        let mut sum = y[a];
        for k in a + 1..n {
            sum -= l[k][a] * out[idx[k]];
        }
        out[idx[a]] = sum / l[a][a];
    }
    out
}

/// Solves M a = r over all five coordinates: [`solve_masked`] with none held, by LDLᵀ (no
/// square roots, one division per pivot) in loops of a fixed size, which the compiler unrolls
/// (the masked form's index list kept them rolled: a quarter of a replay's time, measured).
#[allow(clippy::needless_range_loop)] // the triangular loops read clearer indexed
#[inline(always)]
fn solve_all(m: &[[f64; NQ]; NQ], r: &[f64; NQ]) -> [f64; NQ] {
    // L unit lower triangular (l[a][b], b < a), D = diag(d), w[a][b] = l[a][b] d[b].
    let mut l = [[0.0; NQ]; NQ];
    let mut w = [[0.0; NQ]; NQ];
    let mut d_inv = [0.0; NQ];
    for a in 0..NQ {
        for b in 0..a {
            let mut sum = m[a][b];
            for k in 0..b {
                sum -= w[a][k] * l[b][k];
            }
            w[a][b] = sum;
            l[a][b] = sum * d_inv[b];
        }
        let mut d = m[a][a];
        for k in 0..a {
            d -= w[a][k] * l[a][k];
        }
        d_inv[a] = 1.0 / d;
    }
    let mut z = [0.0; NQ];
    for a in 0..NQ {
        let mut sum = r[a];
        for k in 0..a {
            sum -= l[a][k] * z[k];
        }
        z[a] = sum;
    }
    let mut out = [0.0; NQ];
    for a in (0..NQ).rev() {
        let mut sum = z[a] * d_inv[a];
        for k in a + 1..NQ {
            sum -= l[k][a] * out[k];
        }
        out[a] = sum;
    }
    out
}

/// A simulation's states and outputs at the sample times.
#[derive(Debug, Clone, Default)]
pub struct PlatformRun {
    pub t_s: Vec<f64>,
    pub states: Vec<[f64; N]>,
    /// In `SIM_PLATFORM`'s order (see [`OUTPUTS`]).
    pub outputs: Vec<[f64; OUTPUTS]>,
}

impl PlatformRun {
    fn push(&mut self, model: &Platform, t: f64, x: &[f64; N], b: &BaseMotion) {
        self.t_s.push(t);
        self.states.push(*x);
        self.outputs.push(model.outputs(x, b));
    }
}

/// Refuses a state beyond the engine's bounds (a model that diverged), naming the coordinate.
pub fn check_state(t: f64, x: &[f64; N]) -> Result<()> {
    within_bounds(
        t,
        [
            ("outer gimbal angle", x[Q_O]),
            ("inner gimbal angle", x[Q_I]),
            ("arm angle", x[Q_A]),
            ("precession angle of gyro X", x[BETA_X]),
            ("precession angle of gyro Y", x[BETA_Y]),
            ("pitch sensor angle", x[EPS_P]),
            ("roll sensor angle", x[EPS_R]),
        ],
    )
}

/// Simulates Model C through `segments` (segment i covers sample i to sample i + 1) from the
/// state `x0` at the first segment's start: the states and outputs at every sample
/// (`segments.len() + 1` of them), integrating sample to sample with the step size carried.
pub fn simulate(
    params: &PlatformParams,
    integrator: Integrator,
    segments: &[BaseSegment],
    x0: [f64; N],
) -> Result<PlatformRun> {
    let model = Platform::new(params)?;
    simulate_model(&model, integrator, segments, x0)
}

/// [`simulate`] with a given model (for instance one with locked coordinates).
pub fn simulate_model(
    model: &Platform,
    integrator: Integrator,
    segments: &[BaseSegment],
    x0: [f64; N],
) -> Result<PlatformRun> {
    let mut stepper = Stepper::<N>::new(integrator)?;
    let mut run = PlatformRun::default();
    let Some(first) = segments.first() else {
        return Ok(run);
    };
    let shift = model.shift();
    let b0 = first.at(first.t0_s);
    run.push(model, first.t0_s, &x0, &b0);
    let mut y = shift.to_integration(&x0, &b0);
    for (i, seg) in segments.iter().enumerate() {
        stepper.set_step_budget(engine::step_budget(i as u64 + 1, seg.t1_s - first.t0_s));
        let sys = SampledPlatform {
            model,
            shift,
            segment: *seg,
        };
        stepper.advance_to(&sys, seg.t0_s, seg.t1_s, &mut y)?;
        let b = seg.at(seg.t1_s);
        let x = shift.from_integration(&y, &b);
        check_state(seg.t1_s, &x)?;
        run.push(model, seg.t1_s, &x, &b);
    }
    Ok(run)
}

/// Simulates Model C under a base motion given as a function of time, with outputs at the
/// times `t_s` (increasing), from `x0` at `t_s[0]`.
pub fn simulate_driven<F: Fn(f64) -> BaseMotion>(
    model: &Platform,
    integrator: Integrator,
    t_s: &[f64],
    base: F,
    x0: [f64; N],
) -> Result<PlatformRun> {
    let mut stepper = Stepper::<N>::new(integrator)?;
    let mut run = PlatformRun::default();
    let Some(&t_first) = t_s.first() else {
        return Ok(run);
    };
    let shift = model.shift();
    let b0 = base(t_first);
    run.push(model, t_first, &x0, &b0);
    let mut y = shift.to_integration(&x0, &b0);
    let sys = DrivenPlatform { model, shift, base };
    for (i, w) in t_s.windows(2).enumerate() {
        stepper.set_step_budget(engine::step_budget(i as u64 + 1, w[1] - t_first));
        stepper.advance_to(&sys, w[0], w[1], &mut y)?;
        let b = (sys.base)(w[1]);
        let x = shift.from_integration(&y, &b);
        check_state(w[1], &x)?;
        run.push(model, w[1], &x, &b);
    }
    Ok(run)
}

/// The linearization about the rest state (x = 0 with the air springs filled,
/// [`Platform::with_air_filled`]), u = u' = u'' = 0 by central differences of [`Platform::rhs`]
/// (4.8's first-order form x' = A x + B0 u + B1 u' + B2 u''; the columns of the inputs in the
/// order [z0, φ0, ψ0]). Slots a variant does not move ([`Platform::moving_states`]) have zero
/// rows and columns.
#[allow(clippy::type_complexity)]
pub fn jacobian(
    params: &PlatformParams,
) -> Result<([[f64; N]; N], [[f64; 3]; N], [[f64; 3]; N], [[f64; 3]; N])> {
    let model = Platform::new(params)?;
    // Steps: 1e-4 balances the truncation (~h²/6 relative) against the rounding of the
    // static preload's cancellation (~1e-13 absolute / h); the equations are exactly linear
    // in u'', so its step is 1.
    let h = 1e-4;
    let f = |x: &[f64; N], b: &BaseMotion| {
        let mut dx = [0.0; N];
        model.rhs(0.0, x, b, &mut dx);
        dx
    };
    let rest = BaseMotion::default();
    let x_rest = model.with_air_filled([0.0; N]);
    let mut a = [[0.0; N]; N];
    for j in 0..N {
        // A pressure's step is relative to its value.
        let hj = h * x_rest[j].abs().max(1.0);
        let (mut xp, mut xm) = (x_rest, x_rest);
        xp[j] += hj;
        xm[j] -= hj;
        let (fp, fm) = (f(&xp, &rest), f(&xm, &rest));
        for i in 0..N {
            a[i][j] = (fp[i] - fm[i]) / (2.0 * hj);
        }
    }
    let mut bs = [[[0.0; 3]; N]; 3];
    for (order, bk) in bs.iter_mut().enumerate() {
        for k in 0..3 {
            let (mut bp, mut bm) = (rest, rest);
            let (slot_p, slot_m) = match order {
                0 => (&mut bp.u, &mut bm.u),
                1 => (&mut bp.du, &mut bm.du),
                _ => (&mut bp.ddu, &mut bm.ddu),
            };
            let hk = if order == 2 { 1.0 } else { h };
            slot_p[k] = hk;
            slot_m[k] = -hk;
            let (fp, fm) = (f(&x_rest, &bp), f(&x_rest, &bm));
            for i in 0..N {
                bk[i][k] = (fp[i] - fm[i]) / (2.0 * hk);
            }
        }
    }
    let [b0, b1, b2] = bs;
    Ok((a, b0, b1, b2))
}
