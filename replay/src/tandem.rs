//! Model A: the one-axis vibration-isolation platform with a gyroscopic tandem (MODEL.md 2).
//!
//! State (10 slots, fixed so one integrator instance serves every variant):
//! `[q1, q1', q2, q2', q3, q3', s6, s7, q_P, q_P']` with `s6, s7 = p1, p2` [Pa] for the
//! pneumatic springs, `s6 = M_a` [N m] for the linearized servo, unused (and constant)
//! otherwise. q3 stays constant with an ideal vertical sensor. `q_P, q_P'` are the payload
//! part of an elastic frame (MODEL.md 2.11), zero with a rigid one; the rigid arithmetic is
//! the same expression for expression as without them.

use crate::integrate::Rhs;
use crate::params::{FrictionModel, SpringModel, TandemParams, VerticalSensor};
use crate::pneumatic::AirSprings;

pub const N: usize = 10;

/// Inputs at one instant: base angle and rate, axis accelerations, external torque.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TandemInput {
    pub phi0_rad: f64,
    pub phi0_dot_rad_per_s: f64,
    pub a_y0_m_per_s2: f64,
    pub a_z0_m_per_s2: f64,
    pub m_e_n_m: f64,
}

/// Everything an observer wants at one instant besides the state.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TandemOutputs {
    pub frame_angle_rad: f64,
    pub precession_angle_rad: f64,
    pub pendulum_angle_rad: f64,
    pub spring_deflection_rad: f64,
    pub sensor_angle_rad: f64,
    pub air_torque_n_m: f64,
    pub p1_pa: f64,
    pub p2_pa: f64,
}

/// Model A with its parameters and derived constants.
#[derive(Debug, Clone)]
pub struct Tandem {
    pub p: TandemParams,
    j_delta: f64,
    inv_j_delta: f64,
    inv_j_pp: f64,
    /// J_f1 (= J_f when rigid), 1/J_f2 and m_f1 e, m_f2 e (MODEL.md 2.11).
    j_f1: f64,
    inv_j_f2: f64,
    m_f1_e: f64,
    elastic: bool,
    delta_j: f64,
    mu: f64,
    mpl: f64,
    k_theta: f64,
    air: AirSprings,
}

impl Tandem {
    /// The model (parameters are assumed validated by [`TandemParams::validate`]).
    pub fn new(p: TandemParams) -> Self {
        Self {
            j_delta: p.j_delta(),
            inv_j_delta: 1.0 / p.j_delta(),
            inv_j_pp: 1.0 / p.j_pp_kg_m2,
            j_f1: p.j_f1(),
            inv_j_f2: 1.0 / p.j_f2_kg_m2,
            m_f1_e: p.m_f1_e(),
            elastic: p.elastic(),
            delta_j: p.j_s_kg_m2 - p.j_i_kg_m2,
            mu: p.mu(),
            mpl: p.m_p_kg * p.l_p_m,
            k_theta: p.k_theta(),
            air: p.air_springs(),
            p,
        }
    }

    /// How many of the 10 state slots this variant moves: the air springs' states come next
    /// (6: linear spring, 7: the servo's torque, 8: both pressures), then an elastic frame's
    /// payload (10); the rest stay zero.
    pub fn state_slots(&self) -> usize {
        if self.elastic {
            return N;
        }
        match self.p.spring {
            SpringModel::Linear => 6,
            SpringModel::Servo => 7,
            SpringModel::Pneumatic => N,
        }
    }

    /// A state at rest: angles zero but the frame at the base angle `phi0`, springs filled at p0
    /// with q_r = 0 (so their pressures follow the initial deflection, MODEL.md 2.6).
    pub fn rest_state(&self, phi0_rad: f64) -> [f64; N] {
        let mut x = [0.0; N];
        x[0] = phi0_rad;
        if self.elastic {
            x[8] = phi0_rad;
        }
        if self.p.spring == SpringModel::Pneumatic {
            x[6] = self.p.p0_pa;
            x[7] = self.p.p0_pa;
        }
        x
    }

    /// Pneumatic pressures p_j(0) = p0 V0 / V(l_j(0)) for a frame at q1 over a base at phi0.
    pub fn filled_pressures(&self, q1: f64, phi0: f64) -> (f64, f64) {
        self.air.filled_pressures(q1 - phi0)
    }

    /// ISO 6358 mass flow through a valve of sonic conductance `c`, from p_up to p_dn (one-way),
    /// with the laminar branch above beta_lam.
    pub fn valve_flow(&self, p_up: f64, p_dn: f64, c: f64) -> f64 {
        self.air.valve_flow(p_up, p_dn, c)
    }

    /// Air torque and the pressure derivatives (p1', p2') of the pneumatic variant at precession
    /// angle q2, spring deflection q_r and its rate, and pressures p1, p2.
    pub fn pressure_rates(&self, q2: f64, qr: f64, qr_dot: f64, p1: f64, p2: f64) -> (f64, f64, f64) {
        let r = self.air.rates(-self.p.k_c_n_m_per_rad * q2, qr, qr_dot, p1, p2);
        (r.m_air_n_m, r.dp1, r.dp2)
    }

    /// dx/dt for the state `x` under input `u`.
    #[inline(always)]
    pub fn derivatives(&self, x: &[f64; N], u: &TandemInput, dx: &mut [f64; N]) {
        self.eval::<false>(x, u, dx, &mut [0.0; N]);
    }

    /// dx/dt and its derivative `g` with respect to the base rate `u.phi0_dot_rad_per_s`, which
    /// dx/dt is affine in (for carrying the last stage of an interval over a sample's kink).
    #[inline(always)]
    pub fn derivatives_and_rate_gain(
        &self,
        x: &[f64; N],
        u: &TandemInput,
        dx: &mut [f64; N],
        g: &mut [f64; N],
    ) {
        self.eval::<true>(x, u, dx, g);
    }

    #[inline(always)]
    fn eval<const GAIN: bool>(&self, x: &[f64; N], u: &TandemInput, dx: &mut [f64; N], g: &mut [f64; N]) {
        let p = &self.p;
        let [q1, q1d, q2, q2d, q3, q3d, s6, s7, qp, qpd] = *x;
        let (s2, c2) = q2.sin_cos();
        let h2 = 2.0 * p.h_n_m_s;
        let m11 = self.j_f1 + 2.0 * (p.j_i_kg_m2 * c2 * c2 + p.j_s_kg_m2 * s2 * s2);
        let qr = q1 - u.phi0_rad;
        let qr_dot = q1d - u.phi0_dot_rad_per_s;
        dx[6] = 0.0;
        dx[7] = 0.0;
        // d(dx)/d(phi0'), for GAIN: phi0' enters only through q_r' = q1' - phi0'.
        let (mut g6, mut g7) = (0.0, 0.0);
        let (m_spr, m_comp) = match p.spring {
            SpringModel::Linear => (
                -p.k_n_m_per_rad * qr,
                -p.k_c_n_m_per_rad * q2 - p.k_cd_n_m_s_per_rad * q2d,
            ),
            SpringModel::Pneumatic => {
                let r = self.air.rates(-p.k_c_n_m_per_rad * q2, qr, qr_dot, s6, s7);
                dx[6] = r.dp1;
                dx[7] = r.dp2;
                (g6, g7) = (-r.dp1_dqr_dot, -r.dp2_dqr_dot);
                (r.m_air_n_m, -p.k_cd_n_m_s_per_rad * q2d)
            }
            SpringModel::Servo => {
                dx[6] = (-p.k_c_n_m_per_rad * q2 - s6) / p.tau_v_s - self.k_theta * qr_dot;
                g6 = self.k_theta;
                (s6, -p.k_cd_n_m_s_per_rad * q2d)
            }
        };
        let m_damp = -p.b_n_m_s_per_rad * qr_dot;
        // Trigonometry only where its coefficient is not zero: this is the replay hot path.
        let m_grav = if self.m_f1_e == 0.0 {
            0.0
        } else {
            -self.m_f1_e * gravity_term(q1, u, p.g_m_per_s2)
        };
        let inv_m11 = 1.0 / m11;
        // The elastic frame (MODEL.md 2.11): the payload carries the external torque and the
        // pendulum; the joint's torque acts on both parts. The frame the sensor sits on is
        // (qf, qfd, qfdd): the payload when elastic, part 1 when rigid.
        let (q1dd, qf, qfd, qpdd) = if self.elastic {
            let m_joint = p.k_e_n_m_per_rad * (q1 - qp) + p.b_e_n_m_s_per_rad * (q1d - qpd);
            let m_grav2 = if p.m_f2_e_kg_m == 0.0 {
                0.0
            } else {
                -p.m_f2_e_kg_m * gravity_term(qp, u, p.g_m_per_s2)
            };
            (
                (m_spr + m_damp + m_grav + m_comp
                    - m_joint
                    - h2 * c2 * q2d
                    - 4.0 * self.delta_j * s2 * c2 * q1d * q2d)
                    * inv_m11,
                qp,
                qpd,
                (m_joint + m_grav2 + u.m_e_n_m) * self.inv_j_f2,
            )
        } else {
            (
                (m_spr + m_damp + m_grav + m_comp + u.m_e_n_m
                    - h2 * c2 * q2d
                    - 4.0 * self.delta_j * s2 * c2 * q1d * q2d)
                    * inv_m11,
                q1,
                q1d,
                0.0,
            )
        };
        let qfdd = if self.elastic { qpdd } else { q1dd };
        let g1 = p.b_n_m_s_per_rad * inv_m11;
        // q_P'' does not depend on the base rate; q1'' does through the damper.
        let gf = if self.elastic { 0.0 } else { g1 };
        let (eps, eps_dot) = match p.sensor {
            VerticalSensor::Pendulum => (q3 - qf, q3d - qfd),
            VerticalSensor::Ideal => (-qf, -qfd),
        };
        let m_corr = -p.k_k_n_m_per_rad * eps - p.k_kd_n_m_s_per_rad * eps_dot;
        let q = h2 * c2 * q1d + 2.0 * self.delta_j * s2 * c2 * q1d * q1d
            - p.k_delta_n_m_per_rad * q2
            - p.b_delta_n_m_s_per_rad * q2d
            + m_corr;
        let q2dd = match p.friction {
            FrictionModel::None => q * self.inv_j_delta,
            FrictionModel::Karnopp => {
                if q2d.abs() > p.v_eps_rad_per_s {
                    (q - p.m_c_n_m * q2d.signum()) * self.inv_j_delta
                } else {
                    (q - q.clamp(-p.m_s_n_m, p.m_s_n_m)) * self.inv_j_delta
                }
            }
            FrictionModel::Smooth => {
                (q - p.m_c_n_m * (q2d / p.v_s_rad_per_s).tanh() - p.b_delta_prime_n_m_s_per_rad * q2d)
                    * self.inv_j_delta
            }
        };
        let (q3dd, g5) = match p.sensor {
            VerticalSensor::Pendulum => {
                let (coupling, dcoupling_dq1dd) = if self.mu == 0.0 {
                    (0.0, 0.0)
                } else {
                    let (sd, cd) = (q3 - qf).sin_cos();
                    (self.mu * (cd * qfdd + sd * qfd * qfd), self.mu * cd)
                };
                (
                    (coupling
                        - self.mpl * gravity_term(q3, u, p.g_m_per_s2)
                        - p.b_p_n_m_s_per_rad * (q3d - qfd))
                        * self.inv_j_pp,
                    dcoupling_dq1dd * gf * self.inv_j_pp,
                )
            }
            VerticalSensor::Ideal => (0.0, 0.0),
        };
        if GAIN {
            *g = [0.0, g1, 0.0, 0.0, 0.0, g5, g6, g7, 0.0, 0.0];
        }
        dx[0] = q1d;
        dx[1] = q1dd;
        dx[2] = q2d;
        dx[3] = q2dd;
        dx[4] = if p.sensor == VerticalSensor::Pendulum {
            q3d
        } else {
            0.0
        };
        dx[5] = q3dd;
        dx[8] = qpd;
        dx[9] = qpdd;
    }

    /// Outputs at a state and input.
    pub fn outputs(&self, x: &[f64; N], u: &TandemInput) -> TandemOutputs {
        let qr = x[0] - u.phi0_rad;
        let (air, p1, p2) = match self.p.spring {
            SpringModel::Linear => (-self.p.k_n_m_per_rad * qr, self.p.p0_pa, self.p.p0_pa),
            SpringModel::Pneumatic => {
                let (m_air, _, _) = self.pressure_rates(x[2], qr, 0.0, x[6], x[7]);
                (m_air, x[6], x[7])
            }
            SpringModel::Servo => {
                let half = x[6] / (2.0 * self.p.r_m * self.p.s0_m2);
                (x[6], self.p.p0_pa + half, self.p.p0_pa - half)
            }
        };
        // The frame the payload and the sensor sit on: q_P when elastic.
        let frame = if self.elastic { x[8] } else { x[0] };
        TandemOutputs {
            frame_angle_rad: frame,
            precession_angle_rad: x[2],
            pendulum_angle_rad: x[4],
            spring_deflection_rad: qr,
            sensor_angle_rad: match self.p.sensor {
                VerticalSensor::Pendulum => x[4] - frame,
                VerticalSensor::Ideal => -frame,
            },
            air_torque_n_m: air,
            p1_pa: p1,
            p2_pa: p2,
        }
    }

    /// The conserved energy of MODEL.md 2.5 (valid with dissipation, feedback and inputs off),
    /// with an elastic frame's two terms ½ J_f2 q_P'² + ½ k_e (q1 − q_P)² (2.11) and each part's
    /// gravity.
    pub fn energy(&self, x: &[f64; N], phi0: f64) -> f64 {
        let p = &self.p;
        let (s2, c2) = x[2].sin_cos();
        let m11 = self.j_f1 + 2.0 * (p.j_i_kg_m2 * c2 * c2 + p.j_s_kg_m2 * s2 * s2);
        let rigid = 0.5 * m11 * x[1] * x[1]
            + 0.5 * self.j_delta * x[3] * x[3]
            + 0.5 * p.k_n_m_per_rad * (x[0] - phi0).powi(2)
            + 0.5 * p.k_delta_n_m_per_rad * x[2] * x[2]
            - self.m_f1_e * p.g_m_per_s2 * x[0].cos();
        if !self.elastic {
            return rigid;
        }
        rigid + 0.5 * p.j_f2_kg_m2 * x[9] * x[9] + 0.5 * p.k_e_n_m_per_rad * (x[0] - x[8]).powi(2)
            - p.m_f2_e_kg_m * p.g_m_per_s2 * x[8].cos()
    }
}

/// cos(angle) a_y0 + sin(angle) (g + a_z0), with the cosine only under lateral acceleration.
#[inline]
fn gravity_term(angle: f64, u: &TandemInput, g: f64) -> f64 {
    if u.a_y0_m_per_s2 == 0.0 {
        angle.sin() * (g + u.a_z0_m_per_s2)
    } else {
        let (s, c) = angle.sin_cos();
        c * u.a_y0_m_per_s2 + s * (g + u.a_z0_m_per_s2)
    }
}

/// Model A driven by an input function of time.
pub struct DrivenTandem<'a, F: Fn(f64) -> TandemInput> {
    pub model: &'a Tandem,
    pub input: F,
}

impl<F: Fn(f64) -> TandemInput> Rhs<N> for DrivenTandem<'_, F> {
    fn rhs(&self, t: f64, x: &[f64; N], dx: &mut [f64; N]) {
        self.model.derivatives(x, &(self.input)(t), dx);
    }
}

/// Model A driven by a base angle linear in time over one interval between two input samples:
/// the replay engine's system. With `continuous` (linear interpolation) the base angle is
/// continuous where intervals meet, so the integrator carries its last stage over the kink
/// ([`Rhs::input_slope`]); under zero-order hold the angle jumps and every interval starts
/// afresh.
#[derive(Debug, Clone, Copy)]
pub struct SampledTandem<'a> {
    pub model: &'a Tandem,
    pub t0_s: f64,
    pub phi0_rad: f64,
    pub slope_rad_per_s: f64,
    pub continuous: bool,
}

impl SampledTandem<'_> {
    /// The input at time `t`.
    #[inline]
    pub fn input(&self, t: f64) -> TandemInput {
        TandemInput {
            phi0_rad: self.phi0_rad + self.slope_rad_per_s * (t - self.t0_s),
            phi0_dot_rad_per_s: self.slope_rad_per_s,
            ..TandemInput::default()
        }
    }
}

impl Rhs<N> for SampledTandem<'_> {
    #[inline(always)]
    fn rhs(&self, t: f64, x: &[f64; N], dx: &mut [f64; N]) {
        self.model.derivatives(x, &self.input(t), dx);
    }

    fn input_slope(&self) -> Option<f64> {
        self.continuous.then_some(self.slope_rad_per_s)
    }

    #[inline(always)]
    fn rhs_and_slope_gain(&self, t: f64, x: &[f64; N], dx: &mut [f64; N], g: &mut [f64; N]) {
        self.model.derivatives_and_rate_gain(x, &self.input(t), dx, g);
    }
}
