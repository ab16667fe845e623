//! Multiple-input transmission: the H1 matrix of q correlated inputs and p outputs, with
//! multiple, partial and ordinary coherences, the conditioning of the inputs' spectral matrix,
//! and confidence bands with the multiple-input degrees of freedom (Bendat & Piersol, Random
//! Data, 4th ed., ch. 7 and 9.3).
//!
//! - [`Welch::spectral_matrix`] makes, in one pass over the segments (each segment's spectra
//!   of all q + p channels transformed once), the inputs' spectral matrix Sxx (q × q,
//!   Hermitian), the cross spectra Sxy (q × p, `Sxy[a][o]` = E[conj(X_a) Y_o], SciPy's
//!   `csd(x_a, y_o)`) and the outputs' auto spectra Syy: on the same segments, windows,
//!   detrend, scaling and block order as [`Welch::cross`], so that with one input and one
//!   output every number is `cross`'s, bit for bit; gated over the clean pieces like
//!   [`Welch::cross_gated`]; the same on any number of threads.
//! - [`Mimo::estimate`] solves, per bin and output, Sxx h = Sxy[·][o] (row o of H = Syx Sxx⁻¹)
//!   by an LDLᴴ factorization (a Cholesky without square roots; no inverse is formed). A bin
//!   whose Sxx is not positive definite to working precision is [`BinFlag::Singular`]; one
//!   whose condition number exceeds [`MimoSettings::max_condition`] is
//!   [`BinFlag::IllConditioned`]. In both, H, its bands and the partial coherences are NaN.
//!   The condition number flagged is the 2-norm κ = λ_max / λ_min of Sxx scaled to unit
//!   diagonal (D^-1/2 Sxx D^-1/2, D = diag Sxx: the inputs' coherence matrix), so that units
//!   do not count: inputs in m and in rad, or a millimetre against a radian, are not
//!   ill-conditioned for that, only inputs that move together are (a diagonal scaling is
//!   also what an LDLᴴ solve's accuracy depends on). κ of Sxx as it is stands beside it.
//! - Multiple coherence γ²_y:x = Syx Sxx⁻¹ Sxy / Syy; the residual (noise) spectrum
//!   Snn = Syy (1 − γ²_y:x). Partial coherence of input i with output y, the other inputs r
//!   removed, from the conditioned spectra: S_ii·r = 1 / [Sxx⁻¹]_ii (the Schur complement)
//!   and S_iy·r = H_yi S_ii·r (the coefficient of a multiple regression is that of the
//!   conditioned one), so γ²_iy·r = |H_yi|² S_ii·r / (|H_yi|² S_ii·r + Snn).
//! - Bands: with n_d averages, ĥ − h ~ CN(0, σ² (n_d Sxx)⁻¹) and, independently,
//!   n_d Snn ~ σ² χ²_{2(n_d − q)} / 2 (complex least squares with q coefficients), so
//!   (n_d − q) / q · (Ĥ − H)ᴴ Sxx (Ĥ − H) / Snn is F(2q, 2(n_d − q)): row y of H lies in that
//!   ellipsoid at `level` (Goodman 1965, AFFDL-TR-65-56, simultaneous bands for the elements of
//!   the matrix frequency response; the F(2q, 2(n_d − q)) form Bendat & Piersol quote in 9.3).
//!   Its projection on element i is a disc of radius r² = q / (n_d − q) F Snn [Sxx⁻¹]_ii about
//!   Ĥ_yi: |H| in [|Ĥ| − r, |Ĥ| + r], the phase within asin(r / |Ĥ|). Beside it, the
//!   per-element normalized random error of |Ĥ_yi|,
//!   ε = √(1 − γ²_iy·r) / (|γ_iy·r| √(2 (n_d − q + 1))): the single-input form with the
//!   partial coherence and Bendat & Piersol's n_d − q + 1 averages. n_d = edof / 2, the Welch
//!   estimate's equivalent averages ([`crate::frf::runs_dof`]); n_d > q is required.

mod linalg;
mod stream;

pub use stream::MatrixStream;

use statrs::distribution::{ContinuousCDF, FisherSnedecor};

use crate::confidence::random_error;
use crate::error::{AnalysisError, Result};
use crate::frf::runs_dof;
use crate::gate::{Gate, GateSummary};
use crate::spectral::{Average, BLOCK, C64, Welch, WelchSettings};

/// The largest condition number of Sxx (scaled to unit diagonal) at which H is still
/// reported: 1000. The relative error
/// of a solve may be κ times that of Sxx, and Sxx's own random error is about 1/√n_d (3 to
/// 10 % for the 100 to 1000 averages of a run), so past κ ≈ 1000 that bound is 30 to 100
/// times |H|: the inputs are then nearly collinear at that bin and the data do not tell their
/// paths apart (the multiple coherence, their combined effect, is still reported).
pub const DEFAULT_MAX_CONDITION: f64 = 1e3;

/// Inputs' and outputs' spectra on the same segments: `sxx[a q + b][bin]` = E[conj(X_a) X_b],
/// `sxy[a p + o][bin]` = E[conj(X_a) Y_o], `syy[o][bin]` = E[|Y_o|²].
#[derive(Debug, Clone, PartialEq)]
pub struct SpectralMatrix {
    pub f_hz: Vec<f64>,
    pub inputs: usize,
    pub outputs: usize,
    pub sxx: Vec<Vec<C64>>,
    pub sxy: Vec<Vec<C64>>,
    pub syy: Vec<Vec<f64>>,
    pub segments: usize,
    /// The segments of each contiguous run (one run unless gated).
    pub runs: Vec<usize>,
    pub settings: WelchSettings,
}

impl SpectralMatrix {
    /// Sxx at bin `j`, q × q row-major.
    pub fn sxx_at(&self, j: usize) -> Vec<C64> {
        self.sxx.iter().map(|v| v[j]).collect()
    }
}

/// Per-block sums: Sxx (upper triangle), Sxy, Syy, each bin-contiguous.
pub(crate) type Sums = (Vec<Vec<C64>>, Vec<Vec<C64>>, Vec<Vec<f64>>);

/// Zero sums for `q` inputs, `p` outputs and `bins` bins.
pub(crate) fn zero_sums(q: usize, p: usize, bins: usize) -> Sums {
    (
        vec![vec![C64::new(0.0, 0.0); bins]; q * q],
        vec![vec![C64::new(0.0, 0.0); bins]; q * p],
        vec![vec![0.0; bins]; p],
    )
}

/// `total += part`, element by element.
pub(crate) fn add_sums(total: &mut Sums, part: &Sums) {
    for (t, v) in total
        .0
        .iter_mut()
        .zip(&part.0)
        .chain(total.1.iter_mut().zip(&part.1))
    {
        t.iter_mut().zip(v).for_each(|(t, v)| *t += v);
    }
    for (t, v) in total.2.iter_mut().zip(&part.2) {
        t.iter_mut().zip(v).for_each(|(t, v)| *t += v);
    }
}

impl Welch {
    /// [`SpectralMatrix`] of `inputs` and `outputs` (all of one length) on SciPy's grid.
    pub fn spectral_matrix(&self, inputs: &[&[f64]], outputs: &[&[f64]]) -> Result<SpectralMatrix> {
        let n = check_channels(inputs, outputs)?;
        let k = self.settings().segments(n);
        if k == 0 {
            return Err(AnalysisError::TooFewSamples {
                got: n,
                nperseg: self.settings().nperseg,
            });
        }
        self.spectral_matrix_at(inputs, outputs, &self.grid(0, k), &[k])
    }

    /// [`Welch::spectral_matrix`] over the clean pieces of `gate` only, and the account.
    pub fn spectral_matrix_gated(
        &self,
        inputs: &[&[f64]],
        outputs: &[&[f64]],
        gate: &Gate,
    ) -> Result<(SpectralMatrix, GateSummary)> {
        let n = check_channels(inputs, outputs)?;
        let l = self.checked_layout(n, gate)?;
        let m = self.spectral_matrix_at(inputs, outputs, &l.starts, &l.runs)?;
        Ok((m, gate.summary(self.settings(), l.starts.len())))
    }

    fn spectral_matrix_at(
        &self,
        inputs: &[&[f64]],
        outputs: &[&[f64]],
        starts: &[usize],
        runs: &[usize],
    ) -> Result<SpectralMatrix> {
        use rayon::prelude::*;
        if self.settings().average != Average::Mean {
            return Err(AnalysisError::BadSetting {
                name: "average",
                reason: format!(
                    "the H1 matrix is estimated with the linear (mean) average, not {}",
                    self.settings().average
                ),
            });
        }
        let (q, p, bins, k) = (inputs.len(), outputs.len(), self.bins(), starts.len());
        let nperseg = self.settings().nperseg;
        let zero = || zero_sums(q, p, bins);
        // Fixed blocks of segments, summed in order: the same result on any core count, and
        // the order Welch::cross sums in.
        let blocks: Vec<Sums> = (0..k.div_ceil(BLOCK))
            .into_par_iter()
            .map_init(
                || (self.scratch(), vec![vec![C64::new(0.0, 0.0); bins]; q + p]),
                |(sc, spec), b| {
                    let mut acc = zero();
                    for &first in &starts[b * BLOCK..((b + 1) * BLOCK).min(k)] {
                        let r = first..first + nperseg;
                        for (c, data) in inputs.iter().chain(outputs).enumerate() {
                            self.transform(&data[r.clone()], sc, false);
                            spec[c].copy_from_slice(&sc.spec_x);
                        }
                        add_segment(&mut acc, spec, q, p);
                    }
                    acc
                },
            )
            .collect();
        let mut total = zero();
        for b in &blocks {
            add_sums(&mut total, b);
        }
        match self.matrix_of_sums(total, q, p, k, runs) {
            Some(m) => Ok(m),
            None => {
                first_non_finite(inputs, outputs, starts, nperseg)?;
                Err(AnalysisError::BadSetting {
                    name: "input",
                    reason: "the spectra overflowed (values too large to square)".into(),
                })
            }
        }
    }

    /// The spectral matrix of the sums `total` of `k` segments laid as `runs`: scaled, the
    /// lower triangle of Sxx mirrored; `None` if a number is not finite.
    pub(crate) fn matrix_of_sums(
        &self,
        total: Sums,
        q: usize,
        p: usize,
        k: usize,
        runs: &[usize],
    ) -> Option<SpectralMatrix> {
        let bins = self.bins();
        let kf = k as f64;
        let scale: Vec<f64> = (0..bins).map(|j| self.bin_scale(j)).collect();
        let (mut sxx, mut sxy, mut syy) = total;
        for v in sxx.iter_mut().chain(sxy.iter_mut()) {
            for (x, f) in v.iter_mut().zip(&scale) {
                *x /= kf;
                *x *= *f;
            }
        }
        for v in &mut syy {
            for (x, f) in v.iter_mut().zip(&scale) {
                *x /= kf;
                *x *= *f;
            }
        }
        for a in 0..q {
            for b in 0..a {
                sxx[a * q + b] = sxx[b * q + a].iter().map(|v| v.conj()).collect();
            }
        }
        let finite = sxx
            .iter()
            .chain(&sxy)
            .flatten()
            .all(|v| v.re.is_finite() && v.im.is_finite())
            && syy.iter().flatten().all(|v| v.is_finite());
        finite.then(|| SpectralMatrix {
            f_hz: self.frequencies(),
            inputs: q,
            outputs: p,
            sxx,
            sxy,
            syy,
            segments: k,
            runs: runs.to_vec(),
            settings: *self.settings(),
        })
    }
}

/// Adds one segment's products to the sums, with the arithmetic of `spectral::accumulate`.
pub(crate) fn add_segment(acc: &mut Sums, spec: &[Vec<C64>], q: usize, p: usize) {
    let cross = |sum: &mut [C64], x: &[C64], y: &[C64]| {
        let n = sum.len();
        let (x, y) = (&x[..n], &y[..n]);
        for j in 0..n {
            let (a, c) = (x[j], y[j]);
            sum[j].re += a.re * c.re + a.im * c.im;
            sum[j].im += a.re * c.im - a.im * c.re;
        }
    };
    let power = |sum: &mut [f64], x: &[C64]| {
        let x = &x[..sum.len()];
        for (s, a) in sum.iter_mut().zip(x) {
            *s += a.re * a.re + a.im * a.im;
        }
    };
    for a in 0..q {
        for b in a..q {
            if a == b {
                // The real sum as accumulate makes it, kept in the real part.
                for (s, x) in acc.0[a * q + a].iter_mut().zip(&spec[a]) {
                    s.re += x.re * x.re + x.im * x.im;
                }
            } else {
                cross(&mut acc.0[a * q + b], &spec[a], &spec[b]);
            }
        }
        for o in 0..p {
            cross(&mut acc.1[a * p + o], &spec[a], &spec[q + o]);
        }
    }
    for o in 0..p {
        power(&mut acc.2[o], &spec[q + o]);
    }
}

/// At least one input and one output, all of one length: that length.
fn check_channels(inputs: &[&[f64]], outputs: &[&[f64]]) -> Result<usize> {
    if inputs.is_empty() {
        return Err(AnalysisError::NoChannels { what: "input" });
    }
    if outputs.is_empty() {
        return Err(AnalysisError::NoChannels { what: "output" });
    }
    let n = inputs[0].len();
    for c in inputs.iter().chain(outputs) {
        if c.len() != n {
            return Err(AnalysisError::LengthMismatch { x: n, y: c.len() });
        }
    }
    Ok(n)
}

/// The first non-finite sample the segments use, inputs before outputs.
fn first_non_finite(inputs: &[&[f64]], outputs: &[&[f64]], starts: &[usize], nperseg: usize) -> Result<()> {
    for (v, channel) in inputs
        .iter()
        .map(|v| (v, "input"))
        .chain(outputs.iter().map(|v| (v, "output")))
    {
        for &s in starts {
            if let Some(i) = v[s..s + nperseg].iter().position(|t| !t.is_finite()) {
                return Err(AnalysisError::NonFinite {
                    channel,
                    index: s + i,
                    value: v[s + i],
                });
            }
        }
    }
    Ok(())
}

/// What a bin's solve is worth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BinFlag {
    Ok,
    /// κ (scaled) above [`MimoSettings::max_condition`]: H, its bands and partial coherences NaN.
    IllConditioned,
    /// Sxx not positive definite to working precision: nothing that needs its inverse.
    Singular,
}

/// The settings of [`Mimo::estimate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MimoSettings {
    /// Flag bins whose κ(Sxx) exceeds this ([`DEFAULT_MAX_CONDITION`]).
    pub max_condition: f64,
    /// Confidence level of the bands (0.95).
    pub level: f64,
}

impl Default for MimoSettings {
    fn default() -> Self {
        Self {
            max_condition: DEFAULT_MAX_CONDITION,
            level: 0.95,
        }
    }
}

/// The H1 matrix and its coherences, per bin. Paths are indexed `o q + i` (output o from
/// input i), outputs `o`.
#[derive(Debug, Clone, PartialEq)]
pub struct Mimo {
    pub f_hz: Vec<f64>,
    pub inputs: usize,
    pub outputs: usize,
    /// H[o q + i][bin]: output o per unit of input i, the other inputs held.
    pub h: Vec<Vec<C64>>,
    /// The band of |H| at `level` (simultaneous over an output's row).
    pub lo: Vec<Vec<f64>>,
    pub hi: Vec<Vec<f64>>,
    /// The phase's half-width [rad] (π where the disc holds 0).
    pub phase_halfwidth_rad: Vec<Vec<f64>>,
    /// The per-element normalized random error of |H| (one standard deviation).
    pub random_error: Vec<Vec<f64>>,
    /// γ²_y:x [o][bin].
    pub multiple: Vec<Vec<f64>>,
    /// γ²_iy·r [o q + i][bin].
    pub partial: Vec<Vec<f64>>,
    /// γ²_iy, each input alone [o q + i][bin].
    pub ordinary: Vec<Vec<f64>>,
    /// κ of Sxx scaled to unit diagonal per bin: what is flagged.
    pub condition: Vec<f64>,
    /// κ of Sxx as it is (in the inputs' units).
    pub condition_unscaled: Vec<f64>,
    pub flag: Vec<BinFlag>,
    pub segments: usize,
    pub edof: f64,
    /// n_d = edof / 2.
    pub averages: f64,
    pub settings: MimoSettings,
}

impl Mimo {
    /// The estimate from the spectra `m`, made with `window` (for the degrees of freedom).
    pub fn estimate(m: &SpectralMatrix, window: &[f64], s: &MimoSettings) -> Result<Self> {
        if !(s.level > 0.0 && s.level < 1.0) {
            return Err(AnalysisError::BadSetting {
                name: "confidence level",
                reason: format!("{} must lie in (0, 1)", s.level),
            });
        }
        if s.max_condition.is_nan() || s.max_condition < 1.0 {
            return Err(AnalysisError::BadSetting {
                name: "max condition",
                reason: format!("{} must be at least 1 (a condition number is)", s.max_condition),
            });
        }
        let (q, p, bins) = (m.inputs, m.outputs, m.f_hz.len());
        let step = m.settings.nperseg - m.settings.noverlap();
        let edof = runs_dof(window, step, &m.runs, m.segments);
        let nd = edof / 2.0;
        if nd.is_nan() || nd <= q as f64 {
            return Err(AnalysisError::TooFewAverages {
                inputs: q,
                averages: nd,
                segments: m.segments,
            });
        }
        let f = FisherSnedecor::new(2.0 * q as f64, 2.0 * (nd - q as f64))
            .map_err(|e| AnalysisError::BadSetting {
                name: "degrees of freedom",
                reason: e.to_string(),
            })?
            .inverse_cdf(s.level);
        let radius_factor = q as f64 / (nd - q as f64) * f;
        let nan = f64::NAN;
        let mut out = Mimo {
            f_hz: m.f_hz.clone(),
            inputs: q,
            outputs: p,
            h: vec![vec![C64::new(nan, nan); bins]; p * q],
            lo: vec![vec![nan; bins]; p * q],
            hi: vec![vec![nan; bins]; p * q],
            phase_halfwidth_rad: vec![vec![nan; bins]; p * q],
            random_error: vec![vec![nan; bins]; p * q],
            multiple: vec![vec![nan; bins]; p],
            partial: vec![vec![nan; bins]; p * q],
            ordinary: vec![vec![0.0; bins]; p * q],
            condition: vec![f64::INFINITY; bins],
            condition_unscaled: vec![f64::INFINITY; bins],
            flag: vec![BinFlag::Singular; bins],
            segments: m.segments,
            edof,
            averages: nd,
            settings: *s,
        };
        for j in 0..bins {
            for o in 0..p {
                for i in 0..q {
                    let (sxy, sxx, syy) = (m.sxy[i * p + o][j], m.sxx[i * q + i][j].re, m.syy[o][j]);
                    let d = sxx * syy;
                    out.ordinary[o * q + i][j] = if d > 0.0 { sxy.norm_sqr() / d } else { 0.0 };
                }
            }
            let a = m.sxx_at(j);
            out.condition_unscaled[j] = linalg::condition(&linalg::hermitian_eigenvalues(&a, q));
            out.condition[j] =
                linalg::condition(&linalg::hermitian_eigenvalues(&linalg::unit_diagonal(&a, q), q));
            let Some(ldl) = linalg::Ldl::new(&a, q) else {
                continue;
            };
            let ill = out.condition[j].is_nan() || out.condition[j] > s.max_condition;
            out.flag[j] = if ill { BinFlag::IllConditioned } else { BinFlag::Ok };
            // [Sxx⁻¹]_ii, each from a solve against a unit vector.
            let inv_diag: Vec<f64> = (0..q)
                .map(|i| {
                    let mut e = vec![C64::new(0.0, 0.0); q];
                    e[i] = C64::new(1.0, 0.0);
                    ldl.solve(&e)[i].re
                })
                .collect();
            for o in 0..p {
                let b: Vec<C64> = (0..q).map(|i| m.sxy[i * p + o][j]).collect();
                let h = ldl.solve(&b);
                let explained: f64 = b.iter().zip(&h).map(|(b, h)| (b.conj() * h).re).sum();
                let syy = m.syy[o][j];
                out.multiple[o][j] = if syy > 0.0 { explained / syy } else { 0.0 };
                if ill {
                    continue;
                }
                let snn = (syy - explained).max(0.0);
                for i in 0..q {
                    let k = o * q + i;
                    let (hk, mag) = (h[i], h[i].norm());
                    out.h[k][j] = hk;
                    let coherent = mag * mag / inv_diag[i];
                    let total = coherent + snn;
                    let g2 = if total > 0.0 { coherent / total } else { 0.0 };
                    out.partial[k][j] = g2;
                    out.random_error[k][j] = random_error(g2, nd - q as f64 + 1.0);
                    let r = (radius_factor * snn * inv_diag[i]).max(0.0).sqrt();
                    out.lo[k][j] = (mag - r).max(0.0);
                    out.hi[k][j] = mag + r;
                    out.phase_halfwidth_rad[k][j] = if r < mag {
                        (r / mag).asin()
                    } else {
                        std::f64::consts::PI
                    };
                }
            }
        }
        Ok(out)
    }

    /// Bins flagged ill-conditioned or singular among `bins`.
    pub fn flagged(&self, bins: impl Iterator<Item = usize>) -> usize {
        bins.filter(|&j| self.flag[j] != BinFlag::Ok).count()
    }
}

#[cfg(test)]
mod tests;
