//! Model B: the single-axis force (power) gyro stabilizer of a camera platform (MODEL.md 3).
//!
//! State `[theta, theta', beta, beta']`: platform angle relative to the body and the gyro's
//! precession angle. The platform's angle in space is alpha = phi_b + theta.

use crate::integrate::Rhs;
use crate::params::{Controller, ForceParams};

pub const N: usize = 4;
/// |beta| above this raises the gyro-lock flag (MODEL.md 4.5).
pub const LOCK_FLAG_RAD: f64 = 80.0 * std::f64::consts::PI / 180.0;

/// Inputs at one instant: body angle, rate and acceleration, disturbance torque.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ForceInput {
    pub phi_b_rad: f64,
    pub omega_b_rad_per_s: f64,
    pub omega_b_dot_rad_per_s2: f64,
    pub m_d_n_m: f64,
}

#[derive(Debug, Clone)]
pub struct Force {
    pub p: ForceParams,
    delta_j: f64,
}

impl Force {
    pub fn new(p: ForceParams) -> Self {
        Self {
            delta_j: p.j_s_kg_m2 - p.j_i_kg_m2,
            p,
        }
    }

    /// Control torques (M_u on the platform axis, M_tau on the precession axis), stops included.
    pub fn control(&self, x: &[f64; N], u: &ForceInput) -> (f64, f64) {
        let p = &self.p;
        let alpha = u.phi_b_rad + x[0];
        let alpha_dot = u.omega_b_rad_per_s + x[1];
        let (kp, kd) = (p.k_p_n_m_per_rad, p.k_d_n_m_s_per_rad);
        let (m_u, mut m_tau) = match p.controller {
            Controller::Unloading => (-(kp * x[2] + kd * x[3]), 0.0),
            Controller::Torquer => (0.0, kp * alpha + kd * alpha_dot),
            Controller::Direct => (-(kp * alpha + kd * alpha_dot), 0.0),
            Controller::Open => (0.0, 0.0),
        };
        if p.beta_max_rad > 0.0 && x[2].abs() > p.beta_max_rad {
            m_tau += -p.k_stop_n_m_per_rad * (x[2].abs() - p.beta_max_rad) * x[2].signum()
                - p.c_stop_n_m_s_per_rad * x[3];
        }
        (m_u, m_tau)
    }

    pub fn derivatives(&self, x: &[f64; N], u: &ForceInput, dx: &mut [f64; N]) {
        let p = &self.p;
        let [_, theta_d, beta, beta_d] = *x;
        let alpha_d = u.omega_b_rad_per_s + theta_d;
        let (sb, cb) = beta.sin_cos();
        let jx = p.j_p_kg_m2 + p.j_i_kg_m2 * cb * cb + p.j_s_kg_m2 * sb * sb;
        let (m_u, m_tau) = self.control(x, u);
        let alpha_dd = (-p.c_theta_n_m_s_per_rad * theta_d + u.m_d_n_m + m_u
            - p.h_n_m_s * cb * beta_d
            - 2.0 * self.delta_j * sb * cb * alpha_d * beta_d)
            / jx;
        let beta_dd = (-p.c_beta_n_m_s_per_rad * beta_d
            + m_tau
            + p.h_n_m_s * cb * alpha_d
            + self.delta_j * sb * cb * alpha_d * alpha_d)
            / p.j_o_kg_m2;
        dx[0] = theta_d;
        dx[1] = alpha_dd - u.omega_b_dot_rad_per_s2;
        dx[2] = beta_d;
        dx[3] = beta_dd;
    }

    /// Kinetic energy in space, 1/2 J_x(beta) alpha'^2 + 1/2 J_o beta'^2 (conserved without
    /// friction, control and inputs).
    pub fn energy(&self, x: &[f64; N], omega_b: f64) -> f64 {
        let p = &self.p;
        let (sb, cb) = x[2].sin_cos();
        let jx = p.j_p_kg_m2 + p.j_i_kg_m2 * cb * cb + p.j_s_kg_m2 * sb * sb;
        let ad = omega_b + x[1];
        0.5 * jx * ad * ad + 0.5 * p.j_o_kg_m2 * x[3] * x[3]
    }
}

pub struct DrivenForce<'a, F: Fn(f64) -> ForceInput> {
    pub model: &'a Force,
    pub input: F,
}

impl<F: Fn(f64) -> ForceInput> Rhs<N> for DrivenForce<'_, F> {
    fn rhs(&self, t: f64, x: &[f64; N], dx: &mut [f64; N]) {
        self.model.derivatives(x, &(self.input)(t), dx);
    }
}
