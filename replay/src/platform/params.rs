//! Model C's parameters (MODEL.md 4.7): the `[platform]` table of a parameter file, one key per
//! symbol of 4.7 with its unit in the name. Defaults are the PROPOSED set, whose gimbal axes
//! are each, in the decoupled limit, exactly Model A's PROPOSED set of 2.8.

use serde::{Deserialize, Serialize};

use crate::error::{ReplayError, Result};
use crate::params::{FrictionModel, SpringModel, VerticalSensor, check};
use crate::pneumatic::AirSprings;

/// Model C: the two-axis platform with vertical suspension (5 DOF, 14 mechanical states and
/// the gimbals' air-spring states).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlatformParams {
    // Vertical suspension (parallelogram, lumped into one arm).
    /// Arm length L_a.
    pub l_a_m: f64,
    /// Reference arm angle γ0 (0: arms horizontal at mid-stroke).
    pub gamma0_rad: f64,
    /// Height h_0 of the gimbal centre G above the base's rotation centre O_B at q_a = 0.
    pub h0_m: f64,
    /// Depth d_U of the arms' upper pivot below G.
    pub d_u_m: f64,
    /// Lumped arm: mass m_a and inertias J_a1, J_a2, J_a3 about its centre, in arm axes.
    pub m_a_kg: f64,
    pub j_a1_kg_m2: f64,
    pub j_a2_kg_m2: f64,
    pub j_a3_kg_m2: f64,
    /// Upper base: mass m_U, centre of mass c_U below G.
    pub m_u_kg: f64,
    pub c_u_m: f64,
    /// Vertical air spring k_z and damper b_z (along z of the base).
    pub k_z_n_per_m: f64,
    pub b_z_n_s_per_m: f64,
    // Outer gimbal (about the transverse axle y_U).
    pub m_o_kg: f64,
    /// Centre of mass e_O below G.
    pub e_o_m: f64,
    pub j_ox_kg_m2: f64,
    pub j_oy_kg_m2: f64,
    pub j_oz_kg_m2: f64,
    /// Gimbal spring k_O (used with `spring_outer = "linear"` only) and damper b_O.
    pub k_o_n_m_per_rad: f64,
    pub b_o_n_m_s_per_rad: f64,
    // Inner gimbal: bed, patient and gyro housings (about the longitudinal axle x_O).
    pub m_i_kg: f64,
    /// Centre of mass e below G (e > 0: below, as Model A's e).
    pub e_m: f64,
    pub j_ix_kg_m2: f64,
    pub j_iy_kg_m2: f64,
    pub j_iz_kg_m2: f64,
    /// Gimbal spring k_I (used with `spring_inner = "linear"` only) and damper b_I.
    pub k_i_n_m_per_rad: f64,
    pub b_i_n_m_s_per_rad: f64,
    /// Each gimbal's spring, chosen per axis as Model A's `spring` (MODEL.md 4.5 with 2.6):
    /// "linear" (k_O or k_I, and the direct compensation −k_c β); "pneumatic" (two air springs
    /// across the axle with q_r = q_o or q_i, and the compensation −k_c β_x or −k_c β_y
    /// carried by the pressures: k_O or k_I and the direct compensation are then not used);
    /// "servo" (the linearized pressure servo (A4), one air-torque state replacing the same
    /// two). The derivative gain k_cd stays direct, as in Model A.
    pub spring_outer: SpringModel,
    pub spring_inner: SpringModel,
    // Per gyro (X and Y alike; the rotors spin in opposite senses, 4.2).
    /// Rotor angular momentum H = C Ω of one gyro.
    pub h_n_m_s: f64,
    /// Floating part's inertias about input, output (precession, actuator included) and spin axes.
    pub j_i_kg_m2: f64,
    pub j_o_kg_m2: f64,
    pub j_s_kg_m2: f64,
    /// Precession-axis stiffness k_δ and damping b_δ, per axis.
    pub k_delta_n_m_per_rad: f64,
    pub b_delta_n_m_s_per_rad: f64,
    /// Precession-axis dry friction per axis, as Model A's (2.4.2).
    pub friction: FrictionModel,
    pub m_c_n_m: f64,
    pub m_s_n_m: f64,
    pub v_eps_rad_per_s: f64,
    pub v_s_rad_per_s: f64,
    pub b_delta_prime_n_m_s_per_rad: f64,
    // Feedback (both axes): compensation -k_c β on the gimbal, correction -k_k ε on the
    // precession frame, with derivative gains k_cd, k_kd.
    pub k_c_n_m_per_rad: f64,
    pub k_cd_n_m_s_per_rad: f64,
    pub k_k_n_m_per_rad: f64,
    pub k_kd_n_m_s_per_rad: f64,
    // Apparent-vertical sensors on the inner gimbal (Model A's pendulum per axis).
    pub sensor: VerticalSensor,
    pub m_p_kg: f64,
    pub l_p_m: f64,
    pub j_pp_kg_m2: f64,
    pub b_p_n_m_s_per_rad: f64,
    /// Sensor pivot r_s = [x_s, y_s, z_s] from G, in inner-gimbal axes (z_s is Model A's h_p).
    pub x_s_m: f64,
    pub y_s_m: f64,
    pub z_s_m: f64,
    pub g_m_per_s2: f64,
    // Air springs, valves and pressure servo (MODEL.md 2.6, keys as in `[tandem]`): one set,
    // used by each gimbal whose spring is "pneumatic" or "servo" (the defaults are Model A's
    // 2.8 set, with k_θ = 432 N m/rad = the PROPOSED k_O and k_I).
    pub r_m: f64,
    pub s0_m2: f64,
    pub s_prime_m: f64,
    pub v0_m3: f64,
    pub l0_m: f64,
    pub p0_pa: f64,
    pub p_a_pa: f64,
    pub t_gas_k: f64,
    pub p_s_pa: f64,
    pub b_crit: f64,
    pub c_max_m3_per_s_pa: f64,
    pub k_u: f64,
    pub rho0_kg_per_m3: f64,
    pub t0_k: f64,
    pub beta_lam: f64,
    /// Time constant of the linearized servo (a gimbal with spring = "servo").
    pub tau_v_s: f64,
}

impl Default for PlatformParams {
    fn default() -> Self {
        Self {
            l_a_m: 0.35,
            gamma0_rad: 0.0,
            h0_m: 0.0,
            d_u_m: 0.10,
            m_a_kg: 6.0,
            j_a1_kg_m2: 0.0,
            j_a2_kg_m2: 0.061_25,
            j_a3_kg_m2: 0.061_25,
            m_u_kg: 25.0,
            c_u_m: 0.10,
            k_z_n_per_m: 12_600.0,
            b_z_n_s_per_m: 535.0,
            m_o_kg: 15.0,
            e_o_m: 0.0,
            j_ox_kg_m2: 0.8,
            j_oy_kg_m2: 0.5,
            j_oz_kg_m2: 1.2,
            k_o_n_m_per_rad: 432.0,
            b_o_n_m_s_per_rad: 3.6,
            m_i_kg: 100.0,
            e_m: 0.0,
            j_ix_kg_m2: 2.9936,
            j_iy_kg_m2: 2.4936,
            j_iz_kg_m2: 5.5,
            k_i_n_m_per_rad: 432.0,
            b_i_n_m_s_per_rad: 3.6,
            h_n_m_s: 15.708,
            j_i_kg_m2: 0.006,
            j_o_kg_m2: 0.0064,
            j_s_kg_m2: 0.011,
            k_delta_n_m_per_rad: 0.0,
            b_delta_n_m_s_per_rad: 0.064,
            friction: FrictionModel::None,
            m_c_n_m: 0.02,
            m_s_n_m: 0.03,
            v_eps_rad_per_s: 1e-4,
            v_s_rad_per_s: 1e-3,
            b_delta_prime_n_m_s_per_rad: 0.0,
            k_c_n_m_per_rad: 62.8,
            k_cd_n_m_s_per_rad: 0.0,
            k_k_n_m_per_rad: 15.7,
            k_kd_n_m_s_per_rad: 0.0,
            sensor: VerticalSensor::Pendulum,
            m_p_kg: 0.2,
            l_p_m: 0.25,
            j_pp_kg_m2: 0.0125,
            // zeta_p = 0.5 with g = 9.81, as Model A's (MODEL.md rounds it to 0.0783).
            b_p_n_m_s_per_rad: 0.078_302_298_8,
            x_s_m: 0.0,
            y_s_m: 0.0,
            z_s_m: 0.0,
            g_m_per_s2: 9.81,
            spring_outer: SpringModel::Linear,
            spring_inner: SpringModel::Linear,
            r_m: 0.20,
            s0_m2: 3.0e-3,
            s_prime_m: 0.0,
            v0_m3: 0.5e-3,
            l0_m: 0.10,
            p0_pa: 3.0e5,
            p_a_pa: 1.0e5,
            t_gas_k: 293.15,
            p_s_pa: 6.0e5,
            b_crit: 0.3,
            c_max_m3_per_s_pa: 1.0e-8,
            k_u: 10.0,
            rho0_kg_per_m3: 1.185,
            t0_k: 293.15,
            beta_lam: 0.999,
            tau_v_s: 0.026,
        }
    }
}

impl PlatformParams {
    /// M_s = m_U + m_O + m_I: the suspended mass.
    pub fn m_s(&self) -> f64 {
        self.m_u_kg + self.m_o_kg + self.m_i_kg
    }
    /// F_0 = g (M_s + m_a / 2): the spring's static preload.
    pub fn f0(&self) -> f64 {
        self.g_m_per_s2 * (self.m_s() + 0.5 * self.m_a_kg)
    }
    /// J_p = J_Oy + m_O e_O² + J_Iy + m_I e² + J_i + J_o: pitch inertia, floats locked.
    pub fn j_p(&self) -> f64 {
        self.j_oy_kg_m2
            + self.m_o_kg * self.e_o_m * self.e_o_m
            + self.j_iy_kg_m2
            + self.m_i_kg * self.e_m * self.e_m
            + self.j_i_kg_m2
            + self.j_o_kg_m2
    }
    /// J_r = J_Ix + m_I e² + J_i + J_o: roll inertia, floats locked.
    pub fn j_r(&self) -> f64 {
        self.j_ix_kg_m2 + self.m_i_kg * self.e_m * self.e_m + self.j_i_kg_m2 + self.j_o_kg_m2
    }
    /// M_aa = M_s L_a² + m_a L_a² / 4 + J_a2: the arm coordinate's inertia.
    pub fn m_aa(&self) -> f64 {
        let l2 = self.l_a_m * self.l_a_m;
        self.m_s() * l2 + self.m_a_kg * l2 / 4.0 + self.j_a2_kg_m2
    }
    /// K_aa = k_z L_a² cos²γ0.
    pub fn k_aa(&self) -> f64 {
        let c = self.l_a_m * self.gamma0_rad.cos();
        self.k_z_n_per_m * c * c
    }
    /// G_aa = b_z L_a² cos²γ0.
    pub fn g_aa(&self) -> f64 {
        let c = self.l_a_m * self.gamma0_rad.cos();
        self.b_z_n_s_per_m * c * c
    }

    /// The air springs' constants (MODEL.md 2.6).
    pub fn air_springs(&self) -> AirSprings {
        AirSprings {
            r_m: self.r_m,
            s0_m2: self.s0_m2,
            s_prime_m: self.s_prime_m,
            v0_m3: self.v0_m3,
            l0_m: self.l0_m,
            p0_pa: self.p0_pa,
            p_a_pa: self.p_a_pa,
            t_gas_k: self.t_gas_k,
            p_s_pa: self.p_s_pa,
            b_crit: self.b_crit,
            c_max_m3_per_s_pa: self.c_max_m3_per_s_pa,
            k_u: self.k_u,
            rho0_kg_per_m3: self.rho0_kg_per_m3,
            t0_k: self.t0_k,
            beta_lam: self.beta_lam,
            tau_v_s: self.tau_v_s,
        }
    }

    /// The gimbals' springs, [outer, inner].
    pub fn springs(&self) -> [SpringModel; 2] {
        [self.spring_outer, self.spring_inner]
    }

    /// Checks that every value is physical; the error names the key.
    pub fn validate(&self) -> Result<()> {
        for (key, v) in [
            ("l_a_m", self.l_a_m),
            ("m_u_kg", self.m_u_kg),
            ("m_o_kg", self.m_o_kg),
            ("m_i_kg", self.m_i_kg),
            ("j_ix_kg_m2", self.j_ix_kg_m2),
            ("j_iy_kg_m2", self.j_iy_kg_m2),
            ("j_iz_kg_m2", self.j_iz_kg_m2),
            ("h_n_m_s", self.h_n_m_s),
            ("j_i_kg_m2", self.j_i_kg_m2),
            ("j_o_kg_m2", self.j_o_kg_m2),
            ("j_s_kg_m2", self.j_s_kg_m2),
            ("k_z_n_per_m", self.k_z_n_per_m),
            ("m_p_kg", self.m_p_kg),
            ("l_p_m", self.l_p_m),
            ("j_pp_kg_m2", self.j_pp_kg_m2),
            ("g_m_per_s2", self.g_m_per_s2),
            ("v_eps_rad_per_s", self.v_eps_rad_per_s),
            ("v_s_rad_per_s", self.v_s_rad_per_s),
        ] {
            check(key, v, v > 0.0, "must be > 0")?;
        }
        for (key, v) in [
            ("m_a_kg", self.m_a_kg),
            ("j_a1_kg_m2", self.j_a1_kg_m2),
            ("j_a2_kg_m2", self.j_a2_kg_m2),
            ("j_a3_kg_m2", self.j_a3_kg_m2),
            ("j_ox_kg_m2", self.j_ox_kg_m2),
            ("j_oy_kg_m2", self.j_oy_kg_m2),
            ("j_oz_kg_m2", self.j_oz_kg_m2),
            ("b_z_n_s_per_m", self.b_z_n_s_per_m),
            ("k_o_n_m_per_rad", self.k_o_n_m_per_rad),
            ("b_o_n_m_s_per_rad", self.b_o_n_m_s_per_rad),
            ("k_i_n_m_per_rad", self.k_i_n_m_per_rad),
            ("b_i_n_m_s_per_rad", self.b_i_n_m_s_per_rad),
            ("k_delta_n_m_per_rad", self.k_delta_n_m_per_rad),
            ("b_delta_n_m_s_per_rad", self.b_delta_n_m_s_per_rad),
            ("m_c_n_m", self.m_c_n_m),
            ("m_s_n_m", self.m_s_n_m),
            ("b_delta_prime_n_m_s_per_rad", self.b_delta_prime_n_m_s_per_rad),
            ("b_p_n_m_s_per_rad", self.b_p_n_m_s_per_rad),
        ] {
            check(key, v, v >= 0.0, "must be >= 0")?;
        }
        for (key, v) in [
            ("gamma0_rad", self.gamma0_rad),
            ("h0_m", self.h0_m),
            ("d_u_m", self.d_u_m),
            ("c_u_m", self.c_u_m),
            ("e_o_m", self.e_o_m),
            ("e_m", self.e_m),
            ("k_c_n_m_per_rad", self.k_c_n_m_per_rad),
            ("k_cd_n_m_s_per_rad", self.k_cd_n_m_s_per_rad),
            ("k_k_n_m_per_rad", self.k_k_n_m_per_rad),
            ("k_kd_n_m_s_per_rad", self.k_kd_n_m_s_per_rad),
            ("x_s_m", self.x_s_m),
            ("y_s_m", self.y_s_m),
            ("z_s_m", self.z_s_m),
        ] {
            check(key, v, true, "")?;
        }
        check(
            "gamma0_rad",
            self.gamma0_rad,
            self.gamma0_rad.abs() < 1.2,
            "must lie within ±1.2 rad (the arms must not stand up)",
        )?;
        // Unlike Model A's pendulum, Model C's sensors are solved after the mechanism (4.6): their
        // own inertia J_pp is all they need, so a pivot far above G (z_s) is allowed.
        if self.friction == FrictionModel::Karnopp && self.m_s_n_m < self.m_c_n_m {
            return Err(ReplayError::Param {
                key: "m_s_n_m".into(),
                reason: "stiction must be >= Coulomb m_c_n_m".into(),
            });
        }
        self.air_springs()
            .validate(self.springs().contains(&SpringModel::Pneumatic))?;
        let g = self.g_m_per_s2;
        // The gimbal springs' stiffness is checked where it is used (Model A's rule: the air
        // springs' restoring torque depends on the pressures).
        if self.spring_outer == SpringModel::Linear
            && self.k_o_n_m_per_rad + g * (self.m_i_kg * self.e_m + self.m_o_kg * self.e_o_m) <= 0.0
        {
            return Err(ReplayError::Param {
                key: "k_o_n_m_per_rad".into(),
                reason: "k_O + g (m_I e + m_O e_O) must be > 0 (no restoring stiffness in pitch)".into(),
            });
        }
        if self.spring_inner == SpringModel::Linear
            && self.k_i_n_m_per_rad + g * self.m_i_kg * self.e_m <= 0.0
        {
            return Err(ReplayError::Param {
                key: "k_i_n_m_per_rad".into(),
                reason: "k_I + g m_I e must be > 0 (no restoring stiffness in roll)".into(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proposed_set_gives_the_derived_values_of_model_md_4_7() {
        let p = PlatformParams::default();
        p.validate().unwrap();
        assert!((p.m_s() - 140.0).abs() < 1e-12);
        assert!((p.f0() - 1402.83).abs() < 1e-9, "{}", p.f0());
        assert!((p.j_p() - 3.006).abs() < 1e-12, "{}", p.j_p());
        assert!((p.j_r() - 3.006).abs() < 1e-12, "{}", p.j_r());
        assert!((p.m_aa() - 17.395).abs() < 1e-9, "{}", p.m_aa());
        assert!((p.k_aa() - 1543.5).abs() < 1e-9, "{}", p.k_aa());
        assert!((p.g_aa() - 65.5375).abs() < 1e-9, "{}", p.g_aa());
        let f_z = (p.k_aa() / p.m_aa()).sqrt() / (2.0 * std::f64::consts::PI);
        assert!((f_z - 1.4992).abs() < 5e-5, "{f_z}");
        let zeta = p.g_aa() / (2.0 * (p.k_aa() * p.m_aa()).sqrt());
        assert!((zeta - 0.2000).abs() < 5e-5, "{zeta}");
    }

    #[test]
    fn bad_values_name_their_key() {
        let mut p = PlatformParams {
            m_i_kg: -1.0,
            ..PlatformParams::default()
        };
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .starts_with("parameter m_i_kg: ")
        );
        p.m_i_kg = 100.0;
        p.e_m = -1.0;
        let e = p.validate().unwrap_err().to_string();
        assert!(e.starts_with("parameter k_o_n_m_per_rad: "), "{e}");
    }
}
