//! The statistical uncertainty of a calibration: the Gauss–Newton covariance of white
//! residuals, and the sandwich that allows for their correlation.
//!
//! With J the Jacobian of the weighted residuals r in log-parameters and A = (J^T J)^-1, the
//! estimate's error is A J^T e for the residuals' error e. White e of variance s^2 gives
//! s^2 A (the noise share). Correlated e gives A S A with S the long-run covariance of the
//! scores g_t = sum over the rows of unit t of J_row r_row (a unit is one sample of every
//! fitted output, or one band line's real and imaginary parts): Newey and West's Bartlett
//! estimator S = sum_{|l| <= L} (1 - |l|/(L+1)) Gamma_l, computed exactly as
//! (1/(L+1)) sum_t h_t h_t^T over the moving sums h_t of L+1 scores, within each piece only
//! (the pieces' errors are independent).
//!
//! The lag L comes from the scores' own autocorrelation: Sokal's automatic window (the
//! smallest M with M >= 5 tau(M), tau(M) = 1 + 2 sum_{l <= M} rho_l, per parameter, the
//! pieces' autocorrelations averaged weighted by their lengths), doubled so that the Bartlett kernel's downward bias, about
//! sum |l| Gamma_l / (L+1), stays a few percent; in each piece at most a quarter of that
//! piece (per piece, so that a short piece does not shorten the lag of the long ones).

use nalgebra::{DMatrix, DVector};
use realfft::RealFftPlanner;

use super::model::Problem;

/// Log-parameter covariances.
pub(super) struct Uncertainty {
    /// s^2 (J^T J)^-1: white residuals.
    pub(super) noise: DMatrix<f64>,
    /// A S A: correlated residuals (Bartlett sandwich).
    pub(super) stat: DMatrix<f64>,
    /// The Bartlett lag, in units: the largest used (a piece shorter than four lags gets a
    /// quarter of its length).
    pub(super) lag: usize,
}

/// Sokal's window constant.
const SOKAL_C: f64 = 5.0;

impl Uncertainty {
    pub(super) fn of(problem: &Problem<'_>, j: &DMatrix<f64>, r: &DVector<f64>) -> Self {
        let p = j.ncols();
        let m = r.len() as f64;
        let nan = || DMatrix::from_element(p, p, f64::NAN);
        let Some(a) = normal_inverse(j) else {
            return Self {
                noise: nan(),
                stat: nan(),
                lag: 0,
            };
        };
        let s2 = r.norm_squared() / (m - p as f64).max(1.0);
        let scores = scores(problem, j, r);
        let units: usize = scores.iter().map(DMatrix::nrows).sum();
        let window = 2 * sokal_window(&scores);
        let mut s = DMatrix::<f64>::zeros(p, p);
        let mut lag = 0;
        for g in &scores {
            let l = piece_lag(window, g.nrows());
            lag = lag.max(l);
            s += bartlett(g, l);
        }
        // The small-sample factor of s^2's (m - p).
        s *= units as f64 / (units as f64 - p as f64).max(1.0);
        Self {
            noise: &a * s2,
            stat: &a * s * &a,
            lag,
        }
    }
}

/// The Bartlett lag of one piece of `units`: the window, at most a quarter of the piece. Per
/// piece: a short piece must not cap the lag of the others (a marginal piece would bring the
/// sigmas back to near the noise-only ones).
fn piece_lag(window: usize, units: usize) -> usize {
    window.min(units / 4)
}

/// (J^T J)^-1, with J's columns scaled to unit norm first: the parameters' sensitivities
/// differ by orders of magnitude (H against k_k), and unscaled the product is singular to
/// working precision.
fn normal_inverse(j: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let norms: Vec<f64> = j.column_iter().map(|c| c.norm()).collect();
    if norms.iter().any(|n| !(n.is_finite() && *n > 0.0)) {
        return None;
    }
    let mut js = j.clone();
    for (k, n) in norms.iter().enumerate() {
        js.column_mut(k).unscale_mut(*n);
    }
    let inv = (js.transpose() * &js).cholesky()?.inverse();
    Some(DMatrix::from_fn(inv.nrows(), inv.ncols(), |a, b| {
        inv[(a, b)] / (norms[a] * norms[b])
    }))
}

/// Per piece, the scores (units x parameters).
fn scores(problem: &Problem<'_>, j: &DMatrix<f64>, r: &DVector<f64>) -> Vec<DMatrix<f64>> {
    let p = j.ncols();
    let mut out = Vec::with_capacity(problem.parts.len());
    let mut at = 0;
    for part in &problem.parts {
        let (rows, w) = (part.rows_per_output(), part.unit_width());
        let units = rows / w;
        let mut g = DMatrix::<f64>::zeros(units, p);
        for o in 0..problem.outputs() {
            let base = at + o * rows;
            for t in 0..units {
                for row in base + t * w..base + (t + 1) * w {
                    for k in 0..p {
                        g[(t, k)] += j[(row, k)] * r[row];
                    }
                }
            }
        }
        at += rows * problem.outputs();
        out.push(g);
    }
    out
}

/// The largest over the parameters of Sokal's automatic window on the scores'
/// autocorrelation, pooled over the pieces (each piece's autocorrelation weighted by its
/// length).
fn sokal_window(scores: &[DMatrix<f64>]) -> usize {
    let p = scores.first().map_or(0, DMatrix::ncols);
    let longest = scores.iter().map(DMatrix::nrows).max().unwrap_or(0);
    let mut planner = RealFftPlanner::<f64>::new();
    let mut window = 0;
    for k in 0..p {
        let mut acov = vec![0.0; longest];
        for g in scores {
            let n = g.nrows();
            let len = (2 * n).next_power_of_two().max(2);
            let (fwd, inv) = (planner.plan_fft_forward(len), planner.plan_fft_inverse(len));
            let mut x = vec![0.0; len];
            for t in 0..n {
                x[t] = g[(t, k)];
            }
            let mut spec = fwd.make_output_vec();
            if fwd.process(&mut x, &mut spec).is_err() {
                continue;
            }
            for c in &mut spec {
                *c = realfft::num_complex::Complex::new(c.norm_sqr(), 0.0);
            }
            if inv.process(&mut spec, &mut x).is_err() {
                continue;
            }
            // Each piece's autocorrelation, weighted by its length: a short piece with large
            // scores must not set the window of the long ones.
            if x[0].partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
                continue;
            }
            let norm = n as f64 / x[0];
            for (a, v) in acov.iter_mut().zip(&x[..n]) {
                *a += v * norm;
            }
        }
        if !(acov.first().is_some_and(|&c| c > 0.0)) {
            continue;
        }
        let mut tau = 1.0;
        let mut m = longest.saturating_sub(1);
        for (l, c) in acov.iter().enumerate().skip(1) {
            tau += 2.0 * c / acov[0];
            if l as f64 >= SOKAL_C * tau {
                m = l;
                break;
            }
        }
        window = window.max(m);
    }
    window
}

/// The Bartlett long-run covariance of one piece's scores with lag `lag`:
/// (1/(L+1)) sum over t of h_t h_t^T, h_t the sum of the scores t..t+L that exist, for t
/// from -L to n-1 (which weighs Gamma_l by exactly 1 - |l|/(L+1)).
fn bartlett(g: &DMatrix<f64>, lag: usize) -> DMatrix<f64> {
    let (n, p) = (g.nrows(), g.ncols());
    let mut s = DMatrix::<f64>::zeros(p, p);
    let mut h = DVector::<f64>::zeros(p);
    // h over the window [t, t + lag], slid from t = -lag: add t + lag, drop t - 1.
    for end in 0..n + lag {
        if end < n {
            h += g.row(end).transpose();
        }
        if let Some(gone) = end.checked_sub(lag + 1) {
            h -= g.row(gone).transpose();
        }
        s.ger(1.0, &h, &h, 1.0);
    }
    s / (lag + 1) as f64
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_moving_sums_weigh_the_autocovariances_as_bartlett_does() {
        // Scores with correlation: a moving average of a fixed sequence.
        let n = 200;
        let x: Vec<f64> = (0..n + 3)
            .map(|i| ((i * 7919) % 101) as f64 / 50.0 - 1.0)
            .collect();
        let g = DMatrix::from_fn(n, 2, |t, k| {
            x[t] + x[t + 1] + if k == 1 { x[t + 3] } else { -x[t + 2] }
        });
        for lag in [0, 1, 4, 17] {
            let fast = bartlett(&g, lag);
            let mut slow = DMatrix::<f64>::zeros(2, 2);
            for l in -(lag as i64)..=lag as i64 {
                let w = 1.0 - l.unsigned_abs() as f64 / (lag + 1) as f64;
                for t in 0..n as i64 {
                    let s = t + l;
                    if (0..n as i64).contains(&s) {
                        for a in 0..2 {
                            for b in 0..2 {
                                slow[(a, b)] += w * g[(t as usize, a)] * g[(s as usize, b)];
                            }
                        }
                    }
                }
            }
            assert!((fast - &slow).norm() < 1e-9 * slow.norm(), "lag {lag}");
        }
    }

    #[test]
    fn white_scores_get_a_short_window_and_smooth_ones_a_long_one() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let white = DMatrix::from_fn(5000, 1, |_, _| rng.random::<f64>() - 0.5);
        assert!(sokal_window(std::slice::from_ref(&white)) < 10);
        // An AR(1) of coefficient 0.95: tau = (1 + 0.95) / (1 - 0.95) = 39.
        let mut v = 0.0;
        let ar = DMatrix::from_fn(20_000, 1, |_, _| {
            v = 0.95 * v + rng.random::<f64>() - 0.5;
            v
        });
        let w = sokal_window(&[ar]);
        assert!((150..300).contains(&w), "{w}");
    }
}
