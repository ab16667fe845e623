//! The averages a vibration analyzer offers beside the linear (mean) one: exponential, for a
//! live view that follows a changing rig, and peak hold, for the largest level each line
//! reached. Both fold the segments' spectra in time order.
//!
//! **Exponential** with time constant τ: the estimate after segment k is
//! `S_k = S_{k-1} + w_k (P_k - S_{k-1})`, `w_k = max(1/k, α)`, `α = 1 - exp(-Δt/τ)`, where Δt
//! is the time between segment starts (`step / fs`). Until 1/α segments are in, this is the
//! linear mean (an analyzer's "stable" start, so the first segment does not weigh for ever);
//! after that each new segment weighs α. Applied alike to the auto and the cross spectra, so
//! coherence stays in [0, 1]. The weight each segment ends up with is known in closed form,
//! so the estimate's equivalent number of averages is `1 / Σ c_i²` (`Σ c_i = 1`), updated as
//! `Σc² ← (1-w)² Σc² + w²`; the confidence bands use it, rounded down.
//!
//! **Peak hold**: per line, the largest auto spectrum of any segment. It is a level, not an
//! average of a random variable: it has no confidence band, and a cross spectrum (hence a
//! transmission function or a coherence) has no peak hold.

use crate::spectral::C64;

/// The exponential average's state: the spectra so far and the sum of the squared weights.
#[derive(Debug, Clone)]
pub(crate) struct Exponential {
    alpha: f64,
    k: usize,
    sum_c2: f64,
    pub(crate) pxx: Vec<f64>,
    pub(crate) pyy: Vec<f64>,
    pub(crate) pxy: Vec<C64>,
}

impl Exponential {
    /// `step_s`: the time between segment starts; `tau_s`: the time constant (both > 0).
    pub(crate) fn new(bins: usize, step_s: f64, tau_s: f64) -> Self {
        Self {
            alpha: -(-step_s / tau_s).exp_m1(),
            k: 0,
            sum_c2: 0.0,
            pxx: vec![0.0; bins],
            pyy: vec![0.0; bins],
            pxy: vec![C64::new(0.0, 0.0); bins],
        }
    }

    /// Folds in one segment's spectra `x` and `y` (unscaled, as `Welch` transforms them).
    pub(crate) fn add(&mut self, x: &[C64], y: &[C64]) {
        self.k += 1;
        let w = (1.0 / self.k as f64).max(self.alpha);
        self.sum_c2 = (1.0 - w) * (1.0 - w) * self.sum_c2 + w * w;
        let n = self.pxx.len();
        let (x, y, pyy, pxy) = (&x[..n], &y[..n], &mut self.pyy[..n], &mut self.pxy[..n]);
        for j in 0..n {
            let (a, c) = (x[j], y[j]);
            let sxx = a.re * a.re + a.im * a.im;
            let syy = c.re * c.re + c.im * c.im;
            let sxy = a.conj() * c;
            self.pxx[j] += w * (sxx - self.pxx[j]);
            pyy[j] += w * (syy - pyy[j]);
            pxy[j] += (sxy - pxy[j]) * w;
        }
    }

    /// The equivalent number of averages, `1 / Σ c_i²` (the segments' own count until the
    /// exponential weight takes over).
    pub(crate) fn equivalent_averages(&self) -> f64 {
        if self.sum_c2 > 0.0 { 1.0 / self.sum_c2 } else { 0.0 }
    }
}

/// The peak hold's state: the largest auto spectra so far.
#[derive(Debug, Clone)]
pub(crate) struct PeakHold {
    k: usize,
    pub(crate) pxx: Vec<f64>,
    pub(crate) pyy: Vec<f64>,
}

impl PeakHold {
    pub(crate) fn new(bins: usize) -> Self {
        Self {
            k: 0,
            pxx: vec![0.0; bins],
            pyy: vec![0.0; bins],
        }
    }

    pub(crate) fn add(&mut self, x: &[C64], y: &[C64]) {
        self.k += 1;
        for (p, a) in self.pxx.iter_mut().zip(x) {
            *p = p.max(a.norm_sqr());
        }
        for (p, a) in self.pyy.iter_mut().zip(y) {
            *p = p.max(a.norm_sqr());
        }
    }

    pub(crate) fn segments(&self) -> usize {
        self.k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_weights_start_linear_and_their_squares_sum_to_the_closed_form() {
        // alpha = 0.25: the first four segments are the plain mean.
        let tau = -1.0 / (0.75f64).ln();
        let mut e = Exponential::new(1, 1.0, tau);
        let vals: [f64; 6] = [1.0, 3.0, 5.0, 7.0, 9.0, 11.0];
        for (i, v) in vals.iter().enumerate() {
            e.add(&[C64::new(v.sqrt(), 0.0)], &[C64::new(0.0, v.sqrt())]);
            if i < 4 {
                let mean = vals[..=i].iter().sum::<f64>() / (i + 1) as f64;
                assert!((e.pxx[0] - mean).abs() < 1e-12, "{i}: {} vs {mean}", e.pxx[0]);
                assert!((e.equivalent_averages() - (i + 1) as f64).abs() < 1e-9);
            }
        }
        // Then each new one weighs a quarter: the weights are (0.75^2/4 x4, 0.75/4, 1/4).
        let c = [0.75 * 0.75 / 4.0; 4]
            .into_iter()
            .chain([0.75 / 4.0, 0.25])
            .collect::<Vec<_>>();
        let want: f64 = c.iter().zip(vals).map(|(c, v)| c * v).sum();
        assert!((e.pxx[0] - want).abs() < 1e-12);
        let n_eff = 1.0 / c.iter().map(|c| c * c).sum::<f64>();
        assert!((e.equivalent_averages() - n_eff).abs() < 1e-9);
        // The cross spectrum of x = sqrt(v) and y = i sqrt(v) is i v: the same weights.
        assert!((e.pxy[0] - C64::new(0.0, want)).norm() < 1e-12);
    }
}
