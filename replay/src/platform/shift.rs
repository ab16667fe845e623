//! The variables Model C is integrated in ([`Shift`]) and the model as the integrator sees
//! it over one sample interval ([`SampledPlatform`]) or under an exact input
//! ([`DrivenPlatform`]).

use crate::base_motion::{BaseMotion, BaseSegment};
use crate::integrate::Rhs;
use crate::params::FrictionModel;
use crate::platform::model::{N, Platform, RATES};

/// The integration variables: the state with the base's share added that its accelerations
/// drive directly. Model C's q_a, q_o, q_i are relative to the base (q_o ≈ −φ0 while the bed
/// holds still) and its equations contain the base accelerations, so the state would carry the
/// base's whole spectrum up to the sample rate, and an adaptive step would follow it (3.3 Tsit5
/// steps a 1 ms sample on the benchmark). With y = x + S u for those three coordinates and
/// S u' for their rates, S = M⁻¹E2 of the linearization (MODEL.md 4.8: x'' = −M⁻¹E2 u'' + ...
/// at rest; for the PROPOSED set its rows are q_o + φ0 and q_i + ψ0 exactly, and q_a + about
/// z0/L_a and the arm's share of φ0), y' = f(t, y − S u) + S (u', u'') follows the bed's own motion (θ_b ≈ φ0 + q_o), which
/// the isolation makes smooth (1.9 steps a sample). An exact change of variables for any
/// constant S; S decides only how smooth y is. The floats and the sensors are already angles
/// relative to the bed: shifting them too gained nothing (measured) and would move a float
/// held by stiction off its exact zero. Locked coordinates get no share.
#[derive(Debug, Clone, Copy)]
pub struct Shift {
    /// Rows: q_a, q_o, q_i; columns: z0, φ0, ψ0.
    s: [[f64; 3]; 3],
}

impl Shift {
    pub(crate) fn new(model: &Platform) -> Self {
        // S = −∂q''/∂u'' at rest: the equations are exactly linear in u'' (step 1); the
        // friction is left out (Karnopp's stick decision is not linear).
        let smooth = model.with_friction(FrictionModel::None);
        // At rest, air springs filled (their slots enter f, though not its u'' part).
        let rest = smooth.with_air_filled([0.0; N]);
        let mut s = [[0.0; 3]; 3];
        for k in 0..3 {
            let (mut bp, mut bm) = (BaseMotion::default(), BaseMotion::default());
            bp.ddu[k] = 1.0;
            bm.ddu[k] = -1.0;
            let (mut fp, mut fm) = ([0.0; N], [0.0; N]);
            smooth.rhs(0.0, &rest, &bp, &mut fp);
            smooth.rhs(0.0, &rest, &bm, &mut fm);
            for (j, row) in s.iter_mut().enumerate() {
                row[k] = -(fp[RATES + j] - fm[RATES + j]) / 2.0;
            }
        }
        Self { s }
    }

    /// y = x + S u (coordinates) and S u' (rates).
    #[inline(always)]
    pub fn to_integration(&self, x: &[f64; N], b: &BaseMotion) -> [f64; N] {
        let mut y = *x;
        for (j, row) in self.s.iter().enumerate() {
            y[j] += row[0] * b.u[0] + row[1] * b.u[1] + row[2] * b.u[2];
            y[RATES + j] += row[0] * b.du[0] + row[1] * b.du[1] + row[2] * b.du[2];
        }
        y
    }

    /// x = y − S u: the model's state from the integration variables.
    #[inline(always)]
    pub fn from_integration(&self, y: &[f64; N], b: &BaseMotion) -> [f64; N] {
        let mut x = *y;
        for (j, row) in self.s.iter().enumerate() {
            x[j] -= row[0] * b.u[0] + row[1] * b.u[1] + row[2] * b.u[2];
            x[RATES + j] -= row[0] * b.du[0] + row[1] * b.du[1] + row[2] * b.du[2];
        }
        x
    }

    /// y' = f(t, y − S u) + S (u', u'').
    #[inline(always)]
    pub(crate) fn rhs(&self, model: &Platform, t: f64, y: &[f64; N], b: &BaseMotion, dy: &mut [f64; N]) {
        model.rhs(t, &self.from_integration(y, b), b, dy);
        for (j, row) in self.s.iter().enumerate() {
            dy[j] += row[0] * b.du[0] + row[1] * b.du[1] + row[2] * b.du[2];
            dy[RATES + j] += row[0] * b.ddu[0] + row[1] * b.ddu[1] + row[2] * b.ddu[2];
        }
    }
}

/// Model C over one sample interval, in the integration variables of [`Shift`]: the base's
/// motion is the segment's cubic.
#[derive(Debug, Clone, Copy)]
pub struct SampledPlatform<'a> {
    pub model: &'a Platform,
    pub shift: Shift,
    pub segment: BaseSegment,
}

impl Rhs<N> for SampledPlatform<'_> {
    #[inline(always)]
    fn rhs(&self, t: f64, y: &[f64; N], dy: &mut [f64; N]) {
        self.shift.rhs(self.model, t, y, &self.segment.at(t), dy);
    }

    /// The C² spline's u, u', u'' are continuous where two segments meet, so f is too: the
    /// last stage of one interval is the first of the next as it is (no slope, gain 0).
    #[inline(always)]
    fn input_slope(&self) -> Option<f64> {
        Some(0.0)
    }

    #[inline(always)]
    fn rhs_and_slope_gain(&self, t: f64, y: &[f64; N], dy: &mut [f64; N], g: &mut [f64; N]) {
        self.rhs(t, y, dy);
        *g = [0.0; N];
    }
}

/// Model C driven by a base motion given as a function of time (exact inputs in tests), in the
/// integration variables of [`Shift`].
pub struct DrivenPlatform<'a, F: Fn(f64) -> BaseMotion> {
    pub model: &'a Platform,
    pub shift: Shift,
    pub base: F,
}

impl<F: Fn(f64) -> BaseMotion> Rhs<N> for DrivenPlatform<'_, F> {
    #[inline(always)]
    fn rhs(&self, t: f64, y: &[f64; N], dy: &mut [f64; N]) {
        self.shift.rhs(self.model, t, y, &(self.base)(t), dy);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::platform::PlatformParams;

    #[test]
    fn the_shift_is_the_linear_bed_angles_and_converts_back_exactly() {
        let model = Platform::new(&PlatformParams::default()).unwrap();
        let shift = model.shift();
        // M⁻¹E2 at rest: the outer gimbal's column of M is E2's φ0 column (the Y float's J_o
        // included), the inner's ψ0's, so q_o + φ0 and q_i + ψ0 are the bed's pitch and roll.
        for (row, unit) in [(1, [0.0, 1.0, 0.0]), (2, [0.0, 0.0, 1.0])] {
            for (got, want) in shift.s[row].iter().zip(unit) {
                assert!((got - want).abs() < 1e-12, "{:?}", shift.s);
            }
        }
        // q_a: the suspended mass's share of z0 over the arm inertia M_aa, z0/L_a to 1 %.
        let p = PlatformParams::default();
        assert!((shift.s[0][0] * p.l_a_m - 1.0).abs() < 0.01, "{:?}", shift.s);
        let b = BaseMotion {
            u: [0.002, -0.01, 0.015],
            du: [0.03, 0.2, -0.1],
            ddu: [1.0, -3.0, 2.0],
        };
        let x: [f64; N] = std::array::from_fn(|j| 1e-3 * (j as f64 + 1.0).sin());
        let back = shift.from_integration(&shift.to_integration(&x, &b), &b);
        for j in 0..N {
            assert!((back[j] - x[j]).abs() <= 1e-17, "{j}: {} vs {}", back[j], x[j]);
        }
        // A locked coordinate gets no share.
        let locked = model.with_locked([false, true, false, false, false]).shift();
        assert_eq!(locked.s[1], [0.0; 3]);
    }
}
