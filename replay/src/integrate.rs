//! Integrators on fixed-size state arrays: classic fixed-step RK4, and two adaptive embedded
//! 5(4) pairs with Hairer's PI step control: Tsitouras 5(4) (the replay default) and
//! Dormand–Prince 5(4) with its 4th-order dense output.
//!
//! All integrate one interval `[t0, t1]` at a time and land on `t1` exactly, so a caller that
//! drives a model with sampled inputs integrates sample to sample and never steps across a kink
//! of the interpolated input. Three things make that cheap for the adaptive pairs: the step
//! size is carried from one interval to the next; an interval a little longer than the proposed
//! step is reached in one step (`STRETCH`) instead of a step and a sliver; and for a system
//! affine in its input's slope ([`Rhs::input_slope`]) the last stage of one interval becomes
//! the first of the next by a correction, not an evaluation. No allocation happens while
//! integrating.
//!
//! Written here rather than taken from a crate, after measuring `ode_solvers` 0.6 (Dopri5 with
//! the same Hairer step control) driven the only way it can respect the kinks, one solver per
//! sample interval: it was as fast as this stepper was then (1383x against 1526x real time on
//! the replay benchmark) and equal to 1e-11 rad, but it cannot carry its step size or its last
//! stage from one interval to the next, has no fixed-step dense output, and reports steps only
//! into its own output vectors; with those three, and the model inlined into the stages, this
//! stepper is now 2.8x faster than it (docs/BENCHMARKS.md).

use serde::{Deserialize, Serialize};

use crate::error::{ReplayError, Result};

/// A right-hand side dx/dt = f(t, x).
///
/// A system on a hot path should mark `rhs` and `rhs_and_slope_gain` `#[inline(always)]`:
/// an adaptive step calls them six or seven times, and out of line every call sends the
/// stage arithmetic's live values through memory (a third of a replay's time, measured).
pub trait Rhs<const N: usize> {
    fn rhs(&self, t: f64, x: &[f64; N], dx: &mut [f64; N]);

    /// For a system driven by a piecewise-linear input: the input's slope r on this interval,
    /// when f depends on the interval only through r, and affinely, f = F(t, x) + G(t, x) r,
    /// and the input's value is continuous where two intervals meet. Then the integrator
    /// carries the last stage of one interval into the next as f + G (r_new - r_old) instead
    /// of evaluating it afresh at the kink, and [`Rhs::rhs_and_slope_gain`] must give G.
    /// A system whose f is continuous where intervals meet (Model C on a C² spline) is the
    /// case G = 0: `Some(0.0)`, and the last stage is carried as it is.
    /// `None` (the default): no such structure, every interval starts with an evaluation.
    fn input_slope(&self) -> Option<f64> {
        None
    }

    /// f(t, x) and G = df/dr at (t, x), in one evaluation (see [`Rhs::input_slope`]). The
    /// default gives G = NaN, so a system that claims a slope without a gain fails loudly.
    fn rhs_and_slope_gain(&self, t: f64, x: &[f64; N], dx: &mut [f64; N], g: &mut [f64; N]) {
        self.rhs(t, x, dx);
        *g = [f64::NAN; N];
    }
}

/// Which integrator, with its settings (recorded in provenance).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "snake_case")]
pub enum Integrator {
    /// Fixed-step classic Runge–Kutta; each interval is cut into equal steps no longer than dt.
    Rk4 { dt_s: f64 },
    /// Adaptive Dormand–Prince 5(4): error per step below atol + rtol |x| (RMS norm), with its
    /// 4th-order dense output.
    Dopri5 { rtol: f64, atol: f64 },
    /// Adaptive Tsitouras 5(4) (Ch. Tsitouras, Comput. Math. Appl. 62 (2011) 770-775): the same
    /// 7-stage FSAL shape, error control and norm as Dopri5, with smaller error coefficients:
    /// on the replay benchmark it needs a second step in a 1 ms sample far less often, at a
    /// smaller global error (docs/BENCHMARKS.md). Dense output: the cubic Hermite interpolant.
    Tsit5 { rtol: f64, atol: f64 },
}

impl Integrator {
    pub fn validate(&self) -> Result<()> {
        match *self {
            Integrator::Rk4 { dt_s } if !(dt_s.is_finite() && dt_s > 0.0) => Err(ReplayError::Setting {
                name: "dt",
                reason: format!("{dt_s} must be > 0"),
            }),
            Integrator::Dopri5 { rtol, atol } | Integrator::Tsit5 { rtol, atol }
                if !(rtol.is_finite() && atol.is_finite() && rtol >= 1e-14 && atol > 0.0 && rtol < 1.0) =>
            {
                Err(ReplayError::Setting {
                    name: "rtol/atol",
                    reason: format!("rtol = {rtol}, atol = {atol}: need 1e-14 <= rtol < 1, atol > 0"),
                })
            }
            _ => Ok(()),
        }
    }

    pub fn describe(&self) -> String {
        match self {
            Integrator::Rk4 { dt_s } => format!("rk4 dt={dt_s:e}"),
            Integrator::Dopri5 { rtol, atol } => format!("dopri5 rtol={rtol:e} atol={atol:e}"),
            Integrator::Tsit5 { rtol, atol } => format!("tsit5 rtol={rtol:e} atol={atol:e}"),
        }
    }
}

/// Work done, for benchmarks and reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Stats {
    pub rhs_evals: u64,
    pub steps: u64,
    pub rejected: u64,
}

/// One accepted step, for dense output: the solution anywhere in `[t0, t0 + h]`.
#[derive(Debug, Clone)]
pub struct DenseStep<const N: usize> {
    pub t0: f64,
    pub h: f64,
    r: [[f64; N]; 5],
}

impl<const N: usize> DenseStep<N> {
    /// The state at `t` (within the step).
    pub fn at(&self, t: f64) -> [f64; N] {
        let s = (t - self.t0) / self.h;
        let s1 = 1.0 - s;
        let r = &self.r;
        std::array::from_fn(|i| r[0][i] + s * (r[1][i] + s1 * (r[2][i] + s * (r[3][i] + s1 * r[4][i]))))
    }
    pub fn t1(&self) -> f64 {
        self.t0 + self.h
    }
}

/// A 7-stage FSAL embedded pair: nodes c2..c5 (c6 = c7 = 1), the stage rows a2..a7 (a7 = b,
/// the 5th-order weights) and the error weights e = b - b_hat.
struct Pair {
    c: [f64; 4],
    a: [[f64; 6]; 6],
    e: [f64; 7],
}

const DOPRI5: Pair = Pair {
    c: [1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0],
    a: [
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
        [
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
            0.0,
            0.0,
        ],
        [
            9017.0 / 3168.0,
            -355.0 / 33.0,
            46732.0 / 5247.0,
            49.0 / 176.0,
            -5103.0 / 18656.0,
            0.0,
        ],
        [
            35.0 / 384.0,
            0.0,
            500.0 / 1113.0,
            125.0 / 192.0,
            -2187.0 / 6784.0,
            11.0 / 84.0,
        ],
    ],
    e: [
        71.0 / 57600.0,
        0.0,
        -71.0 / 16695.0,
        71.0 / 1920.0,
        -17253.0 / 339200.0,
        22.0 / 525.0,
        -1.0 / 40.0,
    ],
};

// Tsitouras 2011, Table 1 (the coefficients as OrdinaryDiffEq.jl carries them).
const TSIT5: Pair = Pair {
    c: [0.161, 0.327, 0.9, 0.980_025_540_904_509_7],
    a: [
        [0.161, 0.0, 0.0, 0.0, 0.0, 0.0],
        [
            -0.008_480_655_492_356_989,
            0.335_480_655_492_357,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            2.897_153_057_105_493_5,
            -6.359_448_489_975_075,
            4.362_295_432_869_581_5,
            0.0,
            0.0,
            0.0,
        ],
        [
            5.325_864_828_439_257,
            -11.748_883_564_062_828,
            7.495_539_342_889_836_5,
            -0.092_495_066_361_755_25,
            0.0,
            0.0,
        ],
        [
            5.861_455_442_946_42,
            -12.920_969_317_847_11,
            8.159_367_898_576_159,
            -0.071_584_973_281_401,
            -0.028_269_050_394_068_383,
            0.0,
        ],
        [
            0.096_460_766_818_065_23,
            0.01,
            0.479_889_650_414_499_6,
            1.379_008_574_103_742,
            -3.290_069_515_436_081,
            2.324_710_524_099_774,
        ],
    ],
    e: [
        -0.001_780_011_052_225_777,
        -0.000_816_434_459_656_746_9,
        0.007_880_878_010_261_995,
        -0.144_711_007_173_262_9,
        0.582_357_165_452_555_2,
        -0.458_082_105_929_186_97,
        1.0 / 66.0,
    ],
};

// Dense output (Hairer, Norsett, Wanner, contd5).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;
/// ln(1e-4): Hairer's floor on the remembered error.
const LN_ERR_FLOOR: f64 = -9.210_340_371_976_184;

/// How far past its proposed step the adaptive stepper reaches to end an interval in one step.
/// The controller proposes a step with a safety margin (its error aims at about 0.45 of the
/// tolerance), and an interval a little longer than that would otherwise cost a second, tiny
/// step; a reach that fails its error test is rejected and retried shorter, never stretched
/// again. MATLAB's ode45 stretches by 1.1; 1.5 is the cheapest on the replay benchmark (one
/// step per 1 kHz sample for most samples, docs/BENCHMARKS.md).
const STRETCH: f64 = 1.5;

/// The last stage of an interval, kept for the next one (see [`Rhs::input_slope`]).
#[derive(Debug, Clone)]
struct Carry<const N: usize> {
    t: f64,
    x: [f64; N],
    f: [f64; N],
    g: [f64; N],
    slope: f64,
}

/// An integrator with its carried state (step size, controller memory, last stage, counters).
#[derive(Debug, Clone)]
pub struct Stepper<const N: usize> {
    method: Integrator,
    h: Option<f64>,
    /// ln of the last accepted error (Hairer's facold), for the PI controller.
    ln_errold: f64,
    carry: Option<Carry<N>>,
    /// Steps (accepted and rejected) the stepper may have taken in all (see
    /// [`Stepper::set_step_budget`]); `u64::MAX` until set.
    max_steps: u64,
    pub stats: Stats,
}

impl<const N: usize> Stepper<N> {
    pub fn new(method: Integrator) -> Result<Self> {
        method.validate()?;
        Ok(Self {
            method,
            h: None,
            ln_errold: 1e-4f64.ln(),
            carry: None,
            max_steps: u64::MAX,
            stats: Stats::default(),
        })
    }

    pub fn method(&self) -> Integrator {
        self.method
    }

    /// Caps the steps (accepted and rejected, counted in [`Stepper::stats`] from the start)
    /// at `max_steps`: past it an interval ends in [`ReplayError::StepBudget`]. The adaptive
    /// pairs check it only on a step that does not end an interval, and RK4 once per interval
    /// before it steps, so the common case (one step per interval) pays nothing for it. The
    /// one unchecked step per interval cannot outrun a budget that grows by more than one step
    /// per interval, as `engine::step_budget` does.
    pub fn set_step_budget(&mut self, max_steps: u64) {
        self.max_steps = max_steps;
    }

    /// Integrates `x` from `t0` to `t1` (> t0), calling `observe` with every accepted step.
    pub fn advance<S: Rhs<N>>(
        &mut self,
        sys: &S,
        t0: f64,
        t1: f64,
        x: &mut [f64; N],
        observe: &mut impl FnMut(&DenseStep<N>),
    ) -> Result<()> {
        if t1.partial_cmp(&t0) != Some(std::cmp::Ordering::Greater) {
            return Ok(());
        }
        match self.method {
            Integrator::Rk4 { dt_s } => self.rk4(sys, t0, t1, dt_s, true, x, observe),
            Integrator::Dopri5 { rtol, atol } => {
                self.embedded::<true, false, S>(sys, t0, t1, rtol, atol, x, observe)
            }
            Integrator::Tsit5 { rtol, atol } => {
                self.embedded::<true, true, S>(sys, t0, t1, rtol, atol, x, observe)
            }
        }
    }

    /// [`Stepper::advance`] without dense output: the same steps and the same end state, with
    /// none of the interpolation coefficients made.
    pub fn advance_to<S: Rhs<N>>(&mut self, sys: &S, t0: f64, t1: f64, x: &mut [f64; N]) -> Result<()> {
        if t1.partial_cmp(&t0) != Some(std::cmp::Ordering::Greater) {
            return Ok(());
        }
        match self.method {
            Integrator::Rk4 { dt_s } => self.rk4(sys, t0, t1, dt_s, false, x, &mut |_| {}),
            Integrator::Dopri5 { rtol, atol } => {
                self.embedded::<false, false, S>(sys, t0, t1, rtol, atol, x, &mut |_| {})
            }
            Integrator::Tsit5 { rtol, atol } => {
                self.embedded::<false, true, S>(sys, t0, t1, rtol, atol, x, &mut |_| {})
            }
        }
    }

    /// Equal RK4 steps no longer than `dt` over [t0, t1]. Each step's end slope is the next
    /// step's first stage; the last one is evaluated only for the dense output (`dense`).
    #[allow(clippy::too_many_arguments)]
    fn rk4<S: Rhs<N>>(
        &mut self,
        sys: &S,
        t0: f64,
        t1: f64,
        dt: f64,
        dense: bool,
        x: &mut [f64; N],
        observe: &mut impl FnMut(&DenseStep<N>),
    ) -> Result<()> {
        // The step count of an interval that is a whole number of dt up to the rounding of
        // its end times (sample times i / fs hours into a record: a few ulp of t, not of the
        // interval), so that 1 ms samples at dt = 1e-3 are one step each, not two.
        let slack = 1e-12 + 8.0 * f64::EPSILON * t0.abs().max(t1.abs()) / dt;
        let n = ((t1 - t0) / dt - slack).ceil().max(1.0) as u64;
        if self.stats.steps.saturating_add(n) > self.max_steps {
            return Err(ReplayError::StepBudget {
                t_s: t0,
                budget: self.max_steps,
            });
        }
        let h = (t1 - t0) / n as f64;
        let mut k1 = [0.0; N];
        let mut k2 = [0.0; N];
        let mut k3 = [0.0; N];
        let mut k4 = [0.0; N];
        let mut tmp = [0.0; N];
        sys.rhs(t0, x, &mut k1);
        self.stats.rhs_evals += 1;
        for i in 0..n {
            let t = t0 + i as f64 * h;
            for j in 0..N {
                tmp[j] = x[j] + 0.5 * h * k1[j];
            }
            sys.rhs(t + 0.5 * h, &tmp, &mut k2);
            for j in 0..N {
                tmp[j] = x[j] + 0.5 * h * k2[j];
            }
            sys.rhs(t + 0.5 * h, &tmp, &mut k3);
            for j in 0..N {
                tmp[j] = x[j] + h * k3[j];
            }
            sys.rhs(t + h, &tmp, &mut k4);
            let x0 = *x;
            for j in 0..N {
                x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
            let t_next = if i + 1 == n { t1 } else { t + h };
            check_finite(t_next, x)?;
            self.stats.rhs_evals += 3;
            self.stats.steps += 1;
            if i + 1 == n && !dense {
                break;
            }
            // Next step's first stage doubles as this step's end slope (cubic Hermite output).
            let f0 = k1;
            sys.rhs(t_next, x, &mut k1);
            self.stats.rhs_evals += 1;
            observe(&hermite(t, h, &x0, x, &f0, &k1));
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    /// One interval of an embedded pair (Dormand–Prince, or Tsitouras with `TSIT`).
    fn embedded<const DENSE: bool, const TSIT: bool, S: Rhs<N>>(
        &mut self,
        sys: &S,
        t0: f64,
        t1: f64,
        rtol: f64,
        atol: f64,
        x: &mut [f64; N],
        observe: &mut impl FnMut(&DenseStep<N>),
    ) -> Result<()> {
        let mut k1 = [0.0; N];
        let mut k2 = [0.0; N];
        let mut k3 = [0.0; N];
        let mut k4 = [0.0; N];
        let mut k5 = [0.0; N];
        let mut k6 = [0.0; N];
        let mut k7 = [0.0; N];
        let pair = if TSIT { &TSIT5 } else { &DOPRI5 };
        let ew = &pair.e;
        let mut g7 = [0.0; N];
        let mut y1 = [0.0; N];
        let mut tmp = [0.0; N];
        let slope = sys.input_slope();
        match (slope, self.carry.take()) {
            // The same instant and state as the last interval's end: only the slope changed.
            (Some(r), Some(c)) if c.t == t0 && c.x == *x => {
                let dr = r - c.slope;
                k1 = std::array::from_fn(|j| c.f[j] + c.g[j] * dr);
            }
            _ => {
                sys.rhs(t0, x, &mut k1);
                self.stats.rhs_evals += 1;
            }
        }
        let span = t1 - t0;
        let mut h = match self.h {
            Some(h) => h,
            None => initial_step(sys, t0, x, &k1, rtol, atol, span, &mut self.stats),
        };
        let mut t = t0;
        let mut last_rejected = false;
        let mut steps_here = 0u64;
        loop {
            let remaining = t1 - t;
            let reach = if last_rejected { 1.0 } else { STRETCH };
            let clipped = h * reach >= remaining * (1.0 - 1e-12);
            let hs = if clipped { remaining } else { h };
            if hs < 1e-14 * t.abs().max(1.0) {
                return Err(ReplayError::StepUnderflow { t_s: t, h_s: hs });
            }
            let [c2, c3, c4, c5] = pair.c;
            // The rows scaled by the step, and each stage's sum ordered oldest slope first: the
            // part from the older slopes is ready while the newest is being evaluated, so only
            // one multiply-add stands between one evaluation and the next.
            let mut rows = [[0.0; 6]; 6];
            for (row, src) in rows.iter_mut().zip(&pair.a) {
                for (v, a) in row.iter_mut().zip(src) {
                    *v = a * hs;
                }
            }
            let [a2, a3, a4, a5, a6, b] = rows;
            for j in 0..N {
                tmp[j] = x[j] + a2[0] * k1[j];
            }
            sys.rhs(t + c2 * hs, &tmp, &mut k2);
            for j in 0..N {
                tmp[j] = x[j] + a3[0] * k1[j] + a3[1] * k2[j];
            }
            sys.rhs(t + c3 * hs, &tmp, &mut k3);
            for j in 0..N {
                tmp[j] = x[j] + a4[0] * k1[j] + a4[1] * k2[j] + a4[2] * k3[j];
            }
            sys.rhs(t + c4 * hs, &tmp, &mut k4);
            for j in 0..N {
                tmp[j] = x[j] + a5[0] * k1[j] + a5[1] * k2[j] + a5[2] * k3[j] + a5[3] * k4[j];
            }
            sys.rhs(t + c5 * hs, &tmp, &mut k5);
            for j in 0..N {
                tmp[j] = x[j] + a6[0] * k1[j] + a6[1] * k2[j] + a6[2] * k3[j] + a6[3] * k4[j] + a6[4] * k5[j];
            }
            sys.rhs(t + hs, &tmp, &mut k6);
            for j in 0..N {
                // Dormand–Prince has b2 = 0 (and e2 = 0): its term is left out, not added as 0.
                let older = if TSIT {
                    x[j] + b[0] * k1[j] + b[1] * k2[j]
                } else {
                    x[j] + b[0] * k1[j]
                };
                y1[j] = older + b[2] * k3[j] + b[3] * k4[j] + b[4] * k5[j] + b[5] * k6[j];
            }
            let t_new = if clipped { t1 } else { t + hs };
            if clipped && slope.is_some() {
                sys.rhs_and_slope_gain(t_new, &y1, &mut k7, &mut g7);
            } else {
                sys.rhs(t_new, &y1, &mut k7);
            }
            self.stats.rhs_evals += 6;
            // Hairer's RMS norm over the components that take part: a slot that stays zero with
            // a zero error estimate (a state the variant does not use) would only dilute the
            // mean, so it is not counted: the norm SciPy applies to the same equations without
            // the padding. (Leaving out a component whose term is zero can only raise the norm.)
            let mut err = 0.0;
            let mut live = 0u32;
            for j in 0..N {
                let e_k = ew[0] * k1[j]
                    + ew[2] * k3[j]
                    + ew[3] * k4[j]
                    + ew[4] * k5[j]
                    + ew[5] * k6[j]
                    + ew[6] * k7[j];
                let e = hs * if TSIT { e_k + ew[1] * k2[j] } else { e_k };
                let sc = atol + rtol * x[j].abs().max(y1[j].abs());
                err += (e / sc) * (e / sc);
                live += u32::from(!((x[j] == 0.0) & (y1[j] == 0.0) & (e == 0.0)));
            }
            let err = (err / f64::from(live.max(1))).sqrt();
            if !err.is_finite() {
                if hs < 1e-12 {
                    return Err(ReplayError::Diverged {
                        t_s: t,
                        state: format!("{x:?}"),
                    });
                }
                h = hs * 0.1;
                self.stats.rejected += 1;
                last_rejected = true;
                continue;
            }
            // Hairer's PI controller (beta = 0.04): fac = err^0.17 / errold^0.04 / 0.9, from
            // logarithms (one ln and one exp a step instead of two powers).
            let ln_err = err.ln();
            let fac11 = (0.17 * ln_err).exp();
            let mut fac = ((0.17 * ln_err - 0.04 * self.ln_errold).exp() / 0.9).clamp(0.1, 5.0);
            if err <= 1.0 {
                self.ln_errold = ln_err.max(LN_ERR_FLOOR);
                // Both pairs share the cubic Hermite part; Dormand–Prince adds contd5's 4th row.
                let dense = DENSE.then(|| {
                    let mut step = hermite(t, hs, x, &y1, &k1, &k7);
                    if !TSIT {
                        step.r[4] = std::array::from_fn(|j| {
                            hs * (D1 * k1[j] + D3 * k3[j] + D4 * k4[j] + D5 * k5[j] + D6 * k6[j] + D7 * k7[j])
                        });
                    }
                    step
                });
                *x = y1;
                check_finite(t_new, x)?;
                if let Some(step) = &dense {
                    observe(step);
                }
                k1 = k7;
                self.stats.steps += 1;
                steps_here += 1;
                t = t_new;
                if last_rejected {
                    fac = fac.max(1.0);
                }
                let h_new = hs / fac;
                // A step cut short by the interval end says little about the natural step.
                h = if clipped { h_new.max(h) } else { h_new };
                last_rejected = false;
                if clipped {
                    self.h = Some(h);
                    if let Some(r) = slope {
                        self.carry = Some(Carry {
                            t: t1,
                            x: *x,
                            f: k7,
                            g: g7,
                            slope: r,
                        });
                    }
                    return Ok(());
                }
                if steps_here > 50_000_000 {
                    return Err(ReplayError::StepUnderflow { t_s: t, h_s: hs });
                }
                if self.stats.steps + self.stats.rejected > self.max_steps {
                    return Err(ReplayError::StepBudget {
                        t_s: t,
                        budget: self.max_steps,
                    });
                }
            } else {
                fac = (fac11 / 0.9).min(10.0);
                h = hs / fac;
                self.stats.rejected += 1;
                last_rejected = true;
            }
        }
    }
}

fn hermite<const N: usize>(
    t0: f64,
    h: f64,
    x0: &[f64; N],
    x1: &[f64; N],
    f0: &[f64; N],
    f1: &[f64; N],
) -> DenseStep<N> {
    // The contd5 form with r4 = 0 is the cubic Hermite interpolant.
    let mut r = [[0.0; N]; 5];
    for j in 0..N {
        let dy = x1[j] - x0[j];
        let bspl = h * f0[j] - dy;
        r[0][j] = x0[j];
        r[1][j] = dy;
        r[2][j] = bspl;
        r[3][j] = dy - h * f1[j] - bspl;
    }
    DenseStep { t0, h, r }
}

#[inline]
fn check_finite<const N: usize>(t: f64, x: &[f64; N]) -> Result<()> {
    // NaN fails the comparison too; no early exit, so it vectorizes.
    if x.iter().fold(true, |ok, v| ok & (v.abs() < 1e100)) {
        Ok(())
    } else {
        Err(ReplayError::Diverged {
            t_s: t,
            state: format!("{x:?}"),
        })
    }
}

/// Hairer's starting step (Solving ODEs I, II.4).
#[allow(clippy::too_many_arguments)]
fn initial_step<const N: usize, S: Rhs<N>>(
    sys: &S,
    t0: f64,
    x: &[f64; N],
    f0: &[f64; N],
    rtol: f64,
    atol: f64,
    span: f64,
    stats: &mut Stats,
) -> f64 {
    // The steps' RMS norm, over the same components: a slot that is zero with a zero slope is
    // one the system does not use (so padding a state with such slots changes nothing).
    let live = x
        .iter()
        .zip(f0)
        .filter(|&(&v, &f)| v != 0.0 || f != 0.0)
        .count()
        .max(1);
    let norm = |v: &[f64; N]| {
        (v.iter()
            .zip(x)
            .map(|(a, b)| (a / (atol + rtol * b.abs())).powi(2))
            .sum::<f64>()
            / live as f64)
            .sqrt()
    };
    let d0 = norm(x);
    let d1 = norm(f0);
    let h0 = if d0 < 1e-5 || d1 < 1e-5 {
        1e-6
    } else {
        0.01 * d0 / d1
    };
    let h0 = h0.min(span.max(1e-6));
    let x1: [f64; N] = std::array::from_fn(|i| x[i] + h0 * f0[i]);
    let mut f1 = [0.0; N];
    sys.rhs(t0 + h0, &x1, &mut f1);
    stats.rhs_evals += 1;
    let df: [f64; N] = std::array::from_fn(|i| f1[i] - f0[i]);
    let d2 = norm(&df) / h0;
    let h1 = if d1.max(d2) <= 1e-15 {
        (h0 * 1e-3).max(1e-6)
    } else {
        (0.01 / d1.max(d2)).powf(0.2)
    };
    (100.0 * h0).min(h1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Harmonic oscillator x'' = -w^2 x.
    struct Osc(f64);
    impl Rhs<2> for Osc {
        fn rhs(&self, _t: f64, x: &[f64; 2], dx: &mut [f64; 2]) {
            dx[0] = x[1];
            dx[1] = -self.0 * self.0 * x[0];
        }
    }

    fn run(method: Integrator, t_end: f64, intervals: usize) -> ([f64; 2], Stats, f64) {
        let w = 2.0 * std::f64::consts::PI * 3.0;
        let mut s = Stepper::new(method).unwrap();
        let mut x = [1.0, 0.0];
        let mut dense_err: f64 = 0.0;
        for i in 0..intervals {
            let (a, b) = (
                t_end * i as f64 / intervals as f64,
                t_end * (i + 1) as f64 / intervals as f64,
            );
            s.advance(&Osc(w), a, b, &mut x, &mut |step| {
                let tm = step.t0 + 0.37 * step.h;
                dense_err = dense_err.max((step.at(tm)[0] - (w * tm).cos()).abs());
            })
            .unwrap();
        }
        (x, s.stats, dense_err)
    }

    /// The larger error of position and velocity/w of [`run`]'s oscillator at t = 2 s.
    fn error_at_2s(x: [f64; 2]) -> f64 {
        let w = 2.0 * std::f64::consts::PI * 3.0;
        (x[0] - (w * 2.0).cos())
            .abs()
            .max((x[1] / w + (w * 2.0).sin()).abs())
    }

    #[test]
    fn dopri5_meets_its_tolerance_and_dense_output_is_accurate() {
        for rtol in [1e-6, 1e-9, 1e-12] {
            let (x, stats, dense) = run(Integrator::Dopri5 { rtol, atol: rtol }, 2.0, 1);
            let err = error_at_2s(x);
            // 6 periods; the global error stays within a modest multiple of rtol.
            assert!(err < 200.0 * rtol, "rtol {rtol}: err {err:e} ({stats:?})");
            assert!(dense < 500.0 * rtol, "rtol {rtol}: dense err {dense:e}");
        }
    }

    #[test]
    fn tsit5_meets_its_tolerance_and_its_hermite_output_is_third_order() {
        let w = 2.0 * std::f64::consts::PI * 3.0;
        for rtol in [1e-6, 1e-9, 1e-12] {
            let (x, stats, dense) = run(Integrator::Tsit5 { rtol, atol: rtol }, 2.0, 1);
            let err = error_at_2s(x);
            assert!(err < 200.0 * rtol, "rtol {rtol}: err {err:e} ({stats:?})");
            // The cubic Hermite between steps of a 5th-order method: error ~ (w h)^4 / 384.
            let h = 2.0 / stats.steps as f64;
            assert!(dense < 0.01 * (w * h).powi(4), "rtol {rtol}: dense err {dense:e}");
        }
    }

    /// The error of one step of length h from x = (1, 0) (loose tolerance, and a first
    /// interval to let the step size grow past h: the measured interval is one step).
    fn one_step_error(method: Integrator, h: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI * 3.0;
        let mut s = Stepper::new(method).unwrap();
        let mut x = [1.0, 0.0];
        s.advance(&Osc(w), 0.0, h, &mut x, &mut |_| {}).unwrap();
        let before = s.stats;
        let mut x = [1.0, 0.0];
        s.advance(&Osc(w), h, 2.0 * h, &mut x, &mut |_| {}).unwrap();
        assert_eq!(
            (s.stats.steps - before.steps, s.stats.rejected - before.rejected),
            (1, 0),
            "{method:?} h {h}"
        );
        (x[0] - (w * h).cos()).abs().max((x[1] / w + (w * h).sin()).abs())
    }

    #[test]
    fn both_pairs_have_a_local_error_of_sixth_order() {
        for method in [
            Integrator::Dopri5 { rtol: 0.5, atol: 0.5 },
            Integrator::Tsit5 { rtol: 0.5, atol: 0.5 },
        ] {
            let (e1, e2) = (one_step_error(method, 0.004), one_step_error(method, 0.002));
            // A 5th-order method's local error is O(h^6): halving h divides it by 64.
            let ratio = e1 / e2;
            assert!(
                (50.0..80.0).contains(&ratio),
                "{method:?}: {e1:e} / {e2:e} = {ratio}"
            );
        }
    }

    /// x' = -a x + r t-affine input: x' = -a x + b (v0 + r (t - t0)) + c r, piecewise linear.
    struct Ramp {
        t0: f64,
        v0: f64,
        r: f64,
        carry: bool,
    }
    impl Rhs<2> for Ramp {
        fn rhs(&self, t: f64, x: &[f64; 2], dx: &mut [f64; 2]) {
            let u = self.v0 + self.r * (t - self.t0);
            dx[0] = x[1];
            dx[1] = -40.0 * x[0] - 0.3 * x[1] + 5.0 * u + 0.7 * self.r * (1.0 + x[0] * x[0]);
        }
        fn input_slope(&self) -> Option<f64> {
            self.carry.then_some(self.r)
        }
        fn rhs_and_slope_gain(&self, t: f64, x: &[f64; 2], dx: &mut [f64; 2], g: &mut [f64; 2]) {
            self.rhs(t, x, dx);
            *g = [0.0, 0.7 * (1.0 + x[0] * x[0])];
        }
    }

    fn ramp_run(carry: bool) -> ([f64; 2], Stats) {
        let v: Vec<f64> = (0..=400)
            .map(|i| (i as f64 * 0.37).sin() + 0.1 * (i % 7) as f64)
            .collect();
        let mut s = Stepper::new(Integrator::Tsit5 {
            rtol: 1e-9,
            atol: 1e-12,
        })
        .unwrap();
        let mut x = [0.0, 0.0];
        for i in 0..400 {
            let (t0, t1) = (i as f64 * 1e-2, (i + 1) as f64 * 1e-2);
            let sys = Ramp {
                t0,
                v0: v[i],
                r: (v[i + 1] - v[i]) / 1e-2,
                carry,
            };
            s.advance_to(&sys, t0, t1, &mut x).unwrap();
        }
        (x, s.stats)
    }

    #[test]
    fn the_carried_first_stage_is_the_evaluated_one() {
        let (fresh, fresh_stats) = ramp_run(false);
        let (carried, carried_stats) = ramp_run(true);
        // One evaluation fewer per interval after the first, the same solution to rounding.
        assert_eq!(fresh_stats.rhs_evals - carried_stats.rhs_evals, 399);
        for j in 0..2 {
            assert!(
                (fresh[j] - carried[j]).abs() <= 1e-12 * fresh[j].abs().max(1.0),
                "{fresh:?} vs {carried:?}"
            );
        }
    }

    /// x' = -x: with a relative tolerance only, every step's error depends on h alone.
    struct Decay;
    impl Rhs<1> for Decay {
        fn rhs(&self, _t: f64, x: &[f64; 1], dx: &mut [f64; 1]) {
            dx[0] = -x[0];
        }
    }

    fn decay_steps(intervals: usize, t_end: f64) -> (Stats, f64) {
        let mut s = Stepper::new(Integrator::Tsit5 {
            rtol: 1e-9,
            atol: 1e-300,
        })
        .unwrap();
        let mut x = [1.0];
        for i in 0..intervals {
            let (a, b) = (
                t_end * i as f64 / intervals as f64,
                t_end * (i + 1) as f64 / intervals as f64,
            );
            s.advance_to(&Decay, a, b, &mut x).unwrap();
        }
        (s.stats, x[0])
    }

    #[test]
    fn an_interval_a_little_longer_than_the_proposed_step_is_one_step() {
        // The step the controller settles on when free (its error about 0.45 of the
        // tolerance), then intervals 10 % longer: each is taken whole (error about 0.45 x
        // 1.1^5 = 0.72 of the tolerance), not as a step and a sliver, two steps per interval.
        let (free, _) = decay_steps(1, 20.0);
        let h_free = 20.0 / free.steps as f64;
        let intervals = (20.0 / (1.1 * h_free)).round() as usize;
        let (stats, x) = decay_steps(intervals, 20.0);
        assert!(
            stats.steps <= intervals as u64 + 5 && stats.rejected <= 5,
            "{stats:?} for {intervals} intervals (free: {free:?})"
        );
        assert!((x - (-20.0f64).exp()).abs() < 1e-6 * (-20.0f64).exp());
    }

    #[test]
    fn steps_grow_as_the_fifth_root_of_the_tolerance() {
        for method in [
            |tol| Integrator::Dopri5 { rtol: tol, atol: tol },
            |tol| Integrator::Tsit5 { rtol: tol, atol: tol },
        ] {
            let (_, s7, _) = run(method(1e-7), 2.0, 1);
            let (_, s9, _) = run(method(1e-9), 2.0, 1);
            // 100^(1/5) = 2.51
            let ratio = s9.steps as f64 / s7.steps as f64;
            assert!(
                (2.0..3.2).contains(&ratio),
                "{:?}: step ratio {ratio}",
                method(1.0)
            );
        }
    }

    #[test]
    fn rk4_is_fourth_order_and_lands_on_interval_ends() {
        let w = 2.0 * std::f64::consts::PI * 3.0;
        // The rate at t = 1 s (a zero crossing) shows the phase error, which is 4th order.
        let exact = -w * (w * 1.0).sin();
        let e1 = (run(Integrator::Rk4 { dt_s: 1e-3 }, 1.0, 10).0[1] - exact).abs();
        let e2 = (run(Integrator::Rk4 { dt_s: 5e-4 }, 1.0, 10).0[1] - exact).abs();
        let order = (e1 / e2).log2();
        assert!((3.8..4.2).contains(&order), "order {order}");
    }

    #[test]
    fn rk4_takes_one_step_per_sample_at_dt_equal_to_the_sample_interval_an_hour_in() {
        // Sample times i / fs an hour into a record: t1 - t0 is 1e-3 only to an ulp of t
        // (4.5e-13 at 3600 s), far more than 1e-12 of the interval.
        let mut s = Stepper::new(Integrator::Rk4 { dt_s: 1e-3 }).unwrap();
        let mut x = [1.0];
        let first = 3_600_000u64;
        for i in first..first + 1000 {
            let (t0, t1) = (i as f64 / 1000.0, (i + 1) as f64 / 1000.0);
            s.advance_to(&Decay, t0, t1, &mut x).unwrap();
        }
        assert_eq!(s.stats.steps, 1000, "{:?}", s.stats);
        // Four evaluations a step: no end slope without dense output.
        assert_eq!(s.stats.rhs_evals, 4000, "{:?}", s.stats);
        assert!(
            (x[0] - (-1.0f64).exp()).abs() < 1e-12 * (-1.0f64).exp(),
            "{}",
            x[0]
        );
    }

    #[test]
    fn many_short_intervals_give_the_same_answer_as_one() {
        let a = run(
            Integrator::Dopri5 {
                rtol: 1e-10,
                atol: 1e-12,
            },
            1.0,
            1,
        )
        .0;
        let b = run(
            Integrator::Dopri5 {
                rtol: 1e-10,
                atol: 1e-12,
            },
            1.0,
            1000,
        )
        .0;
        assert!((a[0] - b[0]).abs() < 1e-8, "{a:?} vs {b:?}");
    }

    #[test]
    fn bad_settings_and_divergence_are_errors() {
        assert!(Stepper::<1>::new(Integrator::Rk4 { dt_s: 0.0 }).is_err());
        assert!(
            Stepper::<1>::new(Integrator::Tsit5 {
                rtol: 1e-8,
                atol: -1.0
            })
            .is_err()
        );
        assert!(
            Stepper::<1>::new(Integrator::Dopri5 {
                rtol: f64::NAN,
                atol: 1e-9
            })
            .is_err()
        );
        struct Blow;
        impl Rhs<1> for Blow {
            fn rhs(&self, _t: f64, x: &[f64; 1], dx: &mut [f64; 1]) {
                dx[0] = x[0] * x[0];
            }
        }
        let mut s = Stepper::new(Integrator::Rk4 { dt_s: 1e-2 }).unwrap();
        let mut x = [1.0];
        let err = s.advance(&Blow, 0.0, 2.0, &mut x, &mut |_| {}).unwrap_err();
        assert!(matches!(err, ReplayError::Diverged { .. }), "{err}");
    }
}
