//! Integrators on fixed-size state arrays: classic fixed-step RK4, and the adaptive embedded
//! Dormand–Prince 5(4) with Hairer's PI step control and its 4th-order dense output.
//!
//! Both integrate one interval `[t0, t1]` at a time and land on `t1` exactly, so a caller that
//! drives a model with sampled inputs integrates sample to sample and never steps across a kink
//! of the interpolated input. The adaptive stepper carries its step size from one interval to
//! the next. No allocation happens while integrating.
//!
//! Written here rather than taken from a crate, after measuring `ode_solvers` 0.6 (Dopri5 with
//! the same Hairer step control) driven the only way it can respect the kinks, one solver per
//! sample interval: as fast (1339x against 1410x real time on the replay benchmark) and equal to
//! 1e-11 rad, but it needs a second nalgebra (0.34 beside our 0.35), cannot carry its step size
//! from one interval to the next, has no fixed-step dense output, and reports steps only into its
//! own output vectors. See docs/BENCHMARKS.md.

use serde::{Deserialize, Serialize};

use crate::error::{ReplayError, Result};

/// A right-hand side dx/dt = f(t, x).
pub trait Rhs<const N: usize> {
    fn rhs(&self, t: f64, x: &[f64; N], dx: &mut [f64; N]);
}

/// Which integrator, with its settings (recorded in provenance).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "snake_case")]
pub enum Integrator {
    /// Fixed-step classic Runge–Kutta; each interval is cut into equal steps no longer than dt.
    Rk4 { dt_s: f64 },
    /// Adaptive Dormand–Prince 5(4): error per step below atol + rtol |x| (RMS norm).
    Dopri5 { rtol: f64, atol: f64 },
}

impl Integrator {
    pub fn validate(&self) -> Result<()> {
        match *self {
            Integrator::Rk4 { dt_s } if !(dt_s.is_finite() && dt_s > 0.0) => Err(ReplayError::Setting {
                name: "dt",
                reason: format!("{dt_s} must be > 0"),
            }),
            Integrator::Dopri5 { rtol, atol }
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

// Dormand–Prince 5(4) tableau.
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
// Dense output (Hairer, Norsett, Wanner, contd5).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// An integrator with its carried state (step size, counters).
#[derive(Debug, Clone)]
pub struct Stepper {
    method: Integrator,
    h: Option<f64>,
    facold: f64,
    pub stats: Stats,
}

impl Stepper {
    pub fn new(method: Integrator) -> Result<Self> {
        method.validate()?;
        Ok(Self {
            method,
            h: None,
            facold: 1e-4,
            stats: Stats::default(),
        })
    }

    pub fn method(&self) -> Integrator {
        self.method
    }

    /// Integrates `x` from `t0` to `t1` (> t0), calling `observe` with every accepted step.
    pub fn advance<const N: usize, S: Rhs<N>>(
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
            Integrator::Rk4 { dt_s } => self.rk4(sys, t0, t1, dt_s, x, observe),
            Integrator::Dopri5 { rtol, atol } => self.dopri5(sys, t0, t1, rtol, atol, x, observe),
        }
    }

    fn rk4<const N: usize, S: Rhs<N>>(
        &mut self,
        sys: &S,
        t0: f64,
        t1: f64,
        dt: f64,
        x: &mut [f64; N],
        observe: &mut impl FnMut(&DenseStep<N>),
    ) -> Result<()> {
        let n = ((t1 - t0) / dt * (1.0 - 1e-12)).ceil().max(1.0) as u64;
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
            // Next step's first stage doubles as this step's end slope (cubic Hermite output).
            let f0 = k1;
            sys.rhs(t_next, x, &mut k1);
            self.stats.rhs_evals += 4;
            self.stats.steps += 1;
            observe(&hermite(t, h, &x0, x, &f0, &k1));
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn dopri5<const N: usize, S: Rhs<N>>(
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
        let mut y1 = [0.0; N];
        let mut tmp = [0.0; N];
        sys.rhs(t0, x, &mut k1);
        self.stats.rhs_evals += 1;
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
            let clipped = h >= remaining * (1.0 - 1e-12);
            let hs = if clipped { remaining } else { h };
            if hs < 1e-14 * t.abs().max(1.0) {
                return Err(ReplayError::StepUnderflow { t_s: t, h_s: hs });
            }
            for j in 0..N {
                tmp[j] = x[j] + hs * A21 * k1[j];
            }
            sys.rhs(t + C2 * hs, &tmp, &mut k2);
            for j in 0..N {
                tmp[j] = x[j] + hs * (A31 * k1[j] + A32 * k2[j]);
            }
            sys.rhs(t + C3 * hs, &tmp, &mut k3);
            for j in 0..N {
                tmp[j] = x[j] + hs * (A41 * k1[j] + A42 * k2[j] + A43 * k3[j]);
            }
            sys.rhs(t + C4 * hs, &tmp, &mut k4);
            for j in 0..N {
                tmp[j] = x[j] + hs * (A51 * k1[j] + A52 * k2[j] + A53 * k3[j] + A54 * k4[j]);
            }
            sys.rhs(t + C5 * hs, &tmp, &mut k5);
            for j in 0..N {
                tmp[j] = x[j] + hs * (A61 * k1[j] + A62 * k2[j] + A63 * k3[j] + A64 * k4[j] + A65 * k5[j]);
            }
            sys.rhs(t + hs, &tmp, &mut k6);
            for j in 0..N {
                y1[j] = x[j] + hs * (A71 * k1[j] + A73 * k3[j] + A74 * k4[j] + A75 * k5[j] + A76 * k6[j]);
            }
            let t_new = if clipped { t1 } else { t + hs };
            sys.rhs(t_new, &y1, &mut k7);
            self.stats.rhs_evals += 6;
            let mut err = 0.0;
            for j in 0..N {
                let e = hs * (E1 * k1[j] + E3 * k3[j] + E4 * k4[j] + E5 * k5[j] + E6 * k6[j] + E7 * k7[j]);
                let sc = atol + rtol * x[j].abs().max(y1[j].abs());
                err += (e / sc) * (e / sc);
            }
            let err = (err / N as f64).sqrt();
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
            // Hairer's PI controller (beta = 0.04).
            let fac11 = err.powf(0.2 - 0.04 * 0.75);
            let mut fac = (fac11 / self.facold.powf(0.04) / 0.9).clamp(0.1, 5.0);
            if err <= 1.0 {
                self.facold = err.max(1e-4);
                let mut r = [[0.0; N]; 5];
                for j in 0..N {
                    let dy = y1[j] - x[j];
                    let bspl = hs * k1[j] - dy;
                    r[0][j] = x[j];
                    r[1][j] = dy;
                    r[2][j] = bspl;
                    r[3][j] = dy - hs * k7[j] - bspl;
                    r[4][j] =
                        hs * (D1 * k1[j] + D3 * k3[j] + D4 * k4[j] + D5 * k5[j] + D6 * k6[j] + D7 * k7[j]);
                }
                *x = y1;
                check_finite(t_new, x)?;
                k1 = k7;
                self.stats.steps += 1;
                steps_here += 1;
                observe(&DenseStep { t0: t, h: hs, r });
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
                    return Ok(());
                }
                if steps_here > 50_000_000 {
                    return Err(ReplayError::StepUnderflow { t_s: t, h_s: hs });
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

fn check_finite<const N: usize>(t: f64, x: &[f64; N]) -> Result<()> {
    if x.iter().all(|v| v.is_finite() && v.abs() < 1e100) {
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
    let norm = |v: &[f64; N]| {
        (v.iter()
            .zip(x)
            .map(|(a, b)| (a / (atol + rtol * b.abs())).powi(2))
            .sum::<f64>()
            / N as f64)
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

    #[test]
    fn dopri5_meets_its_tolerance_and_dense_output_is_accurate() {
        let w = 2.0 * std::f64::consts::PI * 3.0;
        for rtol in [1e-6, 1e-9, 1e-12] {
            let (x, stats, dense) = run(Integrator::Dopri5 { rtol, atol: rtol }, 2.0, 1);
            let err = (x[0] - (w * 2.0).cos())
                .abs()
                .max((x[1] / w + (w * 2.0).sin()).abs());
            // 6 periods; the global error stays within a modest multiple of rtol.
            assert!(err < 200.0 * rtol, "rtol {rtol}: err {err:e} ({stats:?})");
            assert!(dense < 500.0 * rtol, "rtol {rtol}: dense err {dense:e}");
        }
    }

    #[test]
    fn dopri5_converges_at_fifth_order() {
        // Fixed small tolerance ratio: error ratio between rtol 1e-7 and 1e-9 about 100.
        let (_, s7, _) = run(
            Integrator::Dopri5 {
                rtol: 1e-7,
                atol: 1e-7,
            },
            2.0,
            1,
        );
        let (_, s9, _) = run(
            Integrator::Dopri5 {
                rtol: 1e-9,
                atol: 1e-9,
            },
            2.0,
            1,
        );
        let ratio = s9.steps as f64 / s7.steps as f64;
        // steps grow as tol^(-1/5): 100^(1/5) = 2.51
        assert!((2.0..3.2).contains(&ratio), "step ratio {ratio}");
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
        assert!(Stepper::new(Integrator::Rk4 { dt_s: 0.0 }).is_err());
        assert!(
            Stepper::new(Integrator::Dopri5 {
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
