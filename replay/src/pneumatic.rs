//! The air springs of MODEL.md 2.6, shared by Model A's suspension and Model C's gimbals: two
//! springs at lever arm r across one axis (deflection q_r), effective area S_ef(l) and volume
//! V(l), isothermal pressures, ISO 6358 valves and the PROPOSED pressure controller, and
//! their linear equivalents (the closed-valve stiffness k_θ and the servo's (A4) time
//! constants). Both parameter tables carry the same keys; [`AirSprings`] is their values.

use crate::error::Result;
use crate::params::{R_AIR, SpringModel, check};

/// The air springs' constants, named as the parameter keys of `[tandem]` and `[platform]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AirSprings {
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
    pub tau_v_s: f64,
}

/// What [`AirSprings::rates`] gives: the air torque, both pressure rates and their
/// derivatives with respect to q_r' (the rates are affine in it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AirRates {
    pub m_air_n_m: f64,
    pub dp1: f64,
    pub dp2: f64,
    pub dp1_dqr_dot: f64,
    pub dp2_dqr_dot: f64,
}

/// How an air-spring option enters a linear model (MODEL.md 2.6, "Linearizations").
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LinearAir {
    /// A passive spring of stiffness k, with the direct compensation gain k_c (0 when the
    /// valves are closed: the pressures carry the compensation and cannot change).
    Spring { k: f64, k_c: f64 },
    /// The servo (A4): M_a' = (−k_c β − M_a)/τ_v − k_θ q_r'.
    Servo { k_theta: f64, tau_v_s: f64 },
}

impl AirSprings {
    /// S_ef(l) = S0 + S' (l − l0).
    #[inline]
    pub fn area(&self, l: f64) -> f64 {
        self.s0_m2 + self.s_prime_m * (l - self.l0_m)
    }

    /// V(l) = V0 + S0 (l − l0) + ½ S' (l − l0)², so that dV/dl = S_ef.
    #[inline]
    pub fn volume(&self, l: f64) -> f64 {
        let d = l - self.l0_m;
        self.v0_m3 + self.s0_m2 * d + 0.5 * self.s_prime_m * d * d
    }

    /// The spring lengths (l1, l2) = l0 ± r sin q_r.
    #[inline]
    pub fn lengths(&self, qr: f64) -> (f64, f64) {
        let s = self.r_m * qr.sin();
        (self.l0_m + s, self.l0_m - s)
    }

    /// The pressures p_j = p0 V0 / V(l_j) of springs filled at p0 with q_r = 0, at the
    /// deflection `qr` (MODEL.md 2.6, initial conditions: the air masses set the equilibrium).
    pub fn filled_pressures(&self, qr: f64) -> (f64, f64) {
        let (l1, l2) = self.lengths(qr);
        (
            self.p0_pa * self.v0_m3 / self.volume(l1),
            self.p0_pa * self.v0_m3 / self.volume(l2),
        )
    }

    /// The air torque r cos q_r [(p1 − p_a) S_ef(l1) − (p2 − p_a) S_ef(l2)].
    pub fn torque(&self, qr: f64, p1: f64, p2: f64) -> f64 {
        let (l1, l2) = self.lengths(qr);
        self.r_m * qr.cos() * ((p1 - self.p_a_pa) * self.area(l1) - (p2 - self.p_a_pa) * self.area(l2))
    }

    /// ISO 6358 mass flow through a valve of sonic conductance `c`, from p_up to p_dn (one-way),
    /// with the laminar branch above beta_lam.
    pub fn valve_flow(&self, p_up: f64, p_dn: f64, c: f64) -> f64 {
        if p_up <= p_dn || c <= 0.0 {
            return 0.0;
        }
        let ratio = p_dn / p_up;
        let base = c * self.rho0_kg_per_m3 * (self.t0_k / self.t_gas_k).sqrt();
        let b = self.b_crit;
        let psi = |r: f64| (1.0 - ((r - b) / (1.0 - b)).powi(2)).max(0.0).sqrt();
        if ratio > self.beta_lam {
            let k_lam = base * psi(self.beta_lam) / (1.0 - self.beta_lam);
            k_lam * p_up * (1.0 - ratio)
        } else if ratio > b {
            p_up * base * psi(ratio)
        } else {
            p_up * base
        }
    }

    /// The air torque and the isothermal pressure rates at deflection `qr` with rate
    /// `qr_dot` and pressures p1, p2, the controller asking for the torque `m_des_n_m`
    /// (Δp_des = m_des / (r S0); Model A's −k_c q2, Model C's −k_c β).
    #[inline]
    pub fn rates(&self, m_des_n_m: f64, qr: f64, qr_dot: f64, p1: f64, p2: f64) -> AirRates {
        let (sq, cq) = qr.sin_cos();
        let (l1, l2) = (self.l0_m + self.r_m * sq, self.l0_m - self.r_m * sq);
        let dl_dqr = self.r_m * cq;
        let l1_dot = dl_dqr * qr_dot;
        let (a1, a2) = (self.area(l1), self.area(l2));
        let m_air = dl_dqr * ((p1 - self.p_a_pa) * a1 - (p2 - self.p_a_pa) * a2);
        // Pressure servo: set points from the compensation law, valves from the errors.
        let dp_des = m_des_n_m / (self.r_m * self.s0_m2);
        let flows = |pj: f64, pdes: f64| {
            let u = self.k_u * (pdes - pj) / self.p0_pa;
            let c_in = self.c_max_m3_per_s_pa * u.clamp(0.0, 1.0);
            let c_out = self.c_max_m3_per_s_pa * (-u).clamp(0.0, 1.0);
            self.valve_flow(self.p_s_pa, pj, c_in) - self.valve_flow(pj, self.p_a_pa, c_out)
        };
        let g1 = flows(p1, self.p0_pa + 0.5 * dp_des);
        let g2 = flows(p2, self.p0_pa - 0.5 * dp_des);
        let rt = R_AIR * self.t_gas_k;
        let (v1, v2) = (self.volume(l1), self.volume(l2));
        AirRates {
            m_air_n_m: m_air,
            dp1: (rt * g1 - p1 * a1 * l1_dot) / v1,
            dp2: (rt * g2 + p2 * a2 * l1_dot) / v2,
            dp1_dqr_dot: -p1 * a1 * dl_dqr / v1,
            dp2_dqr_dot: p2 * a2 * dl_dqr / v2,
        }
    }

    /// The isothermal gas's potential at deflection `qr`: Σ_j p_a V_j − p_j V_j ln(V_j / V0).
    /// With the valves closed p_j V_j is each spring's constant m_j R T, and −d/dq_r of this is
    /// the air torque, so it completes a mechanical energy.
    pub fn gas_energy(&self, qr: f64, p1: f64, p2: f64) -> f64 {
        let (l1, l2) = self.lengths(qr);
        [(l1, p1), (l2, p2)]
            .iter()
            .map(|&(l, p)| {
                let v = self.volume(l);
                self.p_a_pa * v - p * v * (v / self.v0_m3).ln()
            })
            .sum()
    }

    /// The closed-valve isothermal torsional stiffness k_θ = 2 r² [p0 S0²/V0 − (p0 − p_a) S'].
    pub fn k_theta(&self) -> f64 {
        2.0 * self.r_m
            * self.r_m
            * (self.p0_pa * self.s0_m2 * self.s0_m2 / self.v0_m3
                - (self.p0_pa - self.p_a_pa) * self.s_prime_m)
    }

    /// The servo's small-signal time constants (τ_in, τ_out) of MODEL.md 2.6 (infinite with
    /// the valves closed).
    pub fn servo_time_constants(&self) -> (f64, f64) {
        let b = self.b_crit;
        let psi = |r: f64| {
            if r <= b {
                1.0
            } else {
                (1.0 - ((r - b) / (1.0 - b)).powi(2)).max(0.0).sqrt()
            }
        };
        let gain = R_AIR * self.t_gas_k * self.k_u * self.c_max_m3_per_s_pa * self.rho0_kg_per_m3;
        let tau = |p_up: f64, ratio: f64| self.v0_m3 * self.p0_pa / (gain * p_up * psi(ratio));
        (
            tau(self.p_s_pa, self.p0_pa / self.p_s_pa),
            tau(self.p0_pa, self.p_a_pa / self.p0_pa),
        )
    }

    /// Whether the valves can pass air (C_max > 0 and K_u > 0).
    pub fn valves_open(&self) -> bool {
        self.c_max_m3_per_s_pa > 0.0 && self.k_u > 0.0
    }

    /// How `spring` enters a linear model with the compensation gain `k_c` and the linear
    /// spring `k` (MODEL.md 2.6): linear as it is; the servo (A4) with τ_v; the pneumatic
    /// springs with closed valves as k_θ without compensation, with working valves as (A4)
    /// with τ_v = (τ_in + τ_out)/2 (2.6's single time constant).
    pub fn linear(&self, spring: SpringModel, k: f64, k_c: f64) -> LinearAir {
        match spring {
            SpringModel::Linear => LinearAir::Spring { k, k_c },
            SpringModel::Servo => LinearAir::Servo {
                k_theta: self.k_theta(),
                tau_v_s: self.tau_v_s,
            },
            SpringModel::Pneumatic if !self.valves_open() => LinearAir::Spring {
                k: self.k_theta(),
                k_c: 0.0,
            },
            SpringModel::Pneumatic => {
                let (tau_in, tau_out) = self.servo_time_constants();
                LinearAir::Servo {
                    k_theta: self.k_theta(),
                    tau_v_s: 0.5 * (tau_in + tau_out),
                }
            }
        }
    }

    /// Checks that every value is physical; the error names the key. With `pneumatic`
    /// (some axis uses the springs) the lever arm must also be plausible (r < 10 l0).
    pub fn validate(&self, pneumatic: bool) -> Result<()> {
        for (key, v) in [
            ("r_m", self.r_m),
            ("s0_m2", self.s0_m2),
            ("v0_m3", self.v0_m3),
            ("l0_m", self.l0_m),
            ("p0_pa", self.p0_pa),
            ("p_a_pa", self.p_a_pa),
            ("t_gas_k", self.t_gas_k),
            ("p_s_pa", self.p_s_pa),
            ("rho0_kg_per_m3", self.rho0_kg_per_m3),
            ("t0_k", self.t0_k),
            ("tau_v_s", self.tau_v_s),
        ] {
            check(key, v, v > 0.0, "must be > 0")?;
        }
        for (key, v) in [("c_max_m3_per_s_pa", self.c_max_m3_per_s_pa), ("k_u", self.k_u)] {
            check(key, v, v >= 0.0, "must be >= 0")?;
        }
        check("s_prime_m", self.s_prime_m, true, "")?;
        check(
            "b_crit",
            self.b_crit,
            (0.0..1.0).contains(&self.b_crit),
            "must lie in [0, 1)",
        )?;
        check(
            "beta_lam",
            self.beta_lam,
            self.beta_lam > self.b_crit && self.beta_lam < 1.0,
            "must lie in (b_crit, 1)",
        )?;
        check(
            "p_s_pa",
            self.p_s_pa,
            self.p_s_pa > self.p0_pa,
            "supply must exceed p0_pa",
        )?;
        check(
            "p0_pa",
            self.p0_pa,
            self.p0_pa > self.p_a_pa,
            "must exceed p_a_pa",
        )?;
        if pneumatic {
            check(
                "r_m",
                self.r_m,
                self.r_m < self.l0_m * 10.0,
                "lever arm implausibly long (must be < 10 l0_m)",
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::TandemParams;

    #[test]
    fn the_servo_time_constants_and_k_theta_are_model_md_2_8_s() {
        let air = TandemParams::default().air_springs();
        assert!((air.k_theta() - 432.0).abs() < 1e-9);
        let (tau_in, tau_out) = air.servo_time_constants();
        assert!((tau_in - 0.0262).abs() < 5e-5, "{tau_in}");
        assert!((tau_out - 0.0502).abs() < 5e-5, "{tau_out}");
    }

    #[test]
    fn the_gas_energy_s_slope_is_minus_the_air_torque() {
        let air = AirSprings {
            s_prime_m: 0.004,
            ..TandemParams::default().air_springs()
        };
        let (p1, p2) = (3.3e5, 2.8e5);
        for qr in [-0.3, 0.0, 0.1, 0.4] {
            // Hold each spring's p V (its air mass) while q_r moves.
            let (l1, l2) = air.lengths(qr);
            let (c1, c2) = (p1 * air.volume(l1), p2 * air.volume(l2));
            let e = |q: f64| {
                let (a, b) = air.lengths(q);
                air.gas_energy(q, c1 / air.volume(a), c2 / air.volume(b))
            };
            let h = 1e-6;
            let slope = (e(qr + h) - e(qr - h)) / (2.0 * h);
            let m = air.torque(qr, p1, p2);
            assert!((slope + m).abs() < 1e-6 * m.abs().max(1.0), "{qr}: {slope} {m}");
        }
    }
}
