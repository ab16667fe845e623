//! The coupling question (MODEL.md 4.9): Model C decomposed into Model A per gimbal axis
//! (4.10 check 2's map) and the vertical as its own one-degree-of-freedom oscillator, and how
//! far the full linear model's transmissions lie from that over a band.

use serde::Serialize;

use super::linear::{
    BED_PITCH, BED_ROLL, BED_Z, FirstOrder, PHI0, PSI0, Proper, SecondOrder, Variant, Z0, s_of,
};
use super::params::PlatformParams;
use crate::error::{ReplayError, Result};
use crate::linear::{C64, StateSpace, ss_transmissibility, tandem_servo_state_space, tandem_state_space};
use crate::params::{SpringModel, TandemParams};
use crate::pneumatic::LinearAir;

/// A gimbal axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Axis {
    /// About the transverse axle (outer gimbal, q_o, gyro X).
    Pitch,
    /// About the longitudinal axle (inner gimbal, q_i, gyro Y).
    Roll,
}

/// One gimbal axis as Model A (4.10 check 2): J_f = J_p − J_i (J_r − J_i), per-gyro
/// J_i/2, J_s/2 and H/2 (Model A's h is per rotor), 2 j_o + j_gear = J_o (j_o = J_o/2,
/// j_gear = 0), k and b of the gimbal, m_f e = m_I e + m_O e_O (m_I e), h_p = z_s. The
/// gimbal's spring option enters as its linear equivalent (`AirSprings::linear`): a linear
/// spring (k_θ with no compensation for closed valves), or Model A's servo (A4) with τ_v.
pub fn axis_tandem(p: &PlatformParams, axis: Axis) -> TandemParams {
    let (j, k, b, mfe, spring) = match axis {
        Axis::Pitch => (
            p.j_p(),
            p.k_o_n_m_per_rad,
            p.b_o_n_m_s_per_rad,
            p.m_i_kg * p.e_m + p.m_o_kg * p.e_o_m,
            p.spring_outer,
        ),
        Axis::Roll => (
            p.j_r(),
            p.k_i_n_m_per_rad,
            p.b_i_n_m_s_per_rad,
            p.m_i_kg * p.e_m,
            p.spring_inner,
        ),
    };
    let air = p.air_springs();
    let (spring, k, k_c, tau_v_s) = match air.linear(spring, k, p.k_c_n_m_per_rad) {
        LinearAir::Spring { k, k_c } => (SpringModel::Linear, k, k_c, p.tau_v_s),
        LinearAir::Servo { tau_v_s, .. } => (SpringModel::Servo, k, p.k_c_n_m_per_rad, tau_v_s),
    };
    TandemParams {
        r_m: air.r_m,
        s0_m2: air.s0_m2,
        s_prime_m: air.s_prime_m,
        v0_m3: air.v0_m3,
        l0_m: air.l0_m,
        p0_pa: air.p0_pa,
        p_a_pa: air.p_a_pa,
        t_gas_k: air.t_gas_k,
        p_s_pa: air.p_s_pa,
        b_crit: air.b_crit,
        c_max_m3_per_s_pa: air.c_max_m3_per_s_pa,
        k_u: air.k_u,
        rho0_kg_per_m3: air.rho0_kg_per_m3,
        t0_k: air.t0_k,
        beta_lam: air.beta_lam,
        tau_v_s,
        j_f_kg_m2: j - p.j_i_kg_m2,
        h_n_m_s: p.h_n_m_s / 2.0,
        j_i_kg_m2: p.j_i_kg_m2 / 2.0,
        j_o_kg_m2: p.j_o_kg_m2 / 2.0,
        j_s_kg_m2: p.j_s_kg_m2 / 2.0,
        j_gear_kg_m2: 0.0,
        spring,
        k_n_m_per_rad: k,
        b_n_m_s_per_rad: b,
        m_f_e_kg_m: mfe,
        g_m_per_s2: p.g_m_per_s2,
        k_delta_n_m_per_rad: p.k_delta_n_m_per_rad,
        b_delta_n_m_s_per_rad: p.b_delta_n_m_s_per_rad,
        friction: p.friction,
        m_c_n_m: p.m_c_n_m,
        m_s_n_m: p.m_s_n_m,
        v_eps_rad_per_s: p.v_eps_rad_per_s,
        v_s_rad_per_s: p.v_s_rad_per_s,
        b_delta_prime_n_m_s_per_rad: p.b_delta_prime_n_m_s_per_rad,
        k_c_n_m_per_rad: k_c,
        k_cd_n_m_s_per_rad: p.k_cd_n_m_s_per_rad,
        k_k_n_m_per_rad: p.k_k_n_m_per_rad,
        k_kd_n_m_s_per_rad: p.k_kd_n_m_s_per_rad,
        sensor: p.sensor,
        m_p_kg: p.m_p_kg,
        l_p_m: p.l_p_m,
        j_pp_kg_m2: p.j_pp_kg_m2,
        h_p_m: p.z_s_m,
        b_p_n_m_s_per_rad: p.b_p_n_m_s_per_rad,
        ..TandemParams::default()
    }
}

/// Model A's linear state space of one axis: with the servo state (A4) where it has one.
fn axis_state_space(t: &TandemParams) -> StateSpace {
    if t.spring == SpringModel::Servo {
        tandem_servo_state_space(t)
    } else {
        tandem_state_space(t)
    }
}

/// The decomposed model: Model A per gimbal axis and the vertical 1-DOF oscillator
/// M_aa q̈_a + G_aa q̇_a + K_aa q_a = −E2_a,z0 z̈0, z_b = z0 + L_a cos γ0 q_a.
#[derive(Debug, Clone)]
pub struct Decomposed {
    pitch: StateSpace,
    roll: StateSpace,
    /// (M_aa, G_aa, K_aa, L_a cos γ0 · E2_a,z0).
    vertical: [f64; 4],
}

impl Decomposed {
    pub fn new(p: &PlatformParams) -> Self {
        let e2 = p.l_a_m * p.gamma0_rad.cos() * (p.m_s() + p.m_a_kg / 2.0);
        Decomposed {
            pitch: axis_state_space(&axis_tandem(p, Axis::Pitch)),
            roll: axis_state_space(&axis_tandem(p, Axis::Roll)),
            vertical: [p.m_aa(), p.g_aa(), p.k_aa(), p.l_a_m * p.gamma0_rad.cos() * e2],
        }
    }

    /// The direct transmissions (T_pitch, T_roll, T_z) at f.
    pub fn direct(&self, f_hz: f64) -> Result<[C64; 3]> {
        let none = || ReplayError::SingularMatrix {
            what: "sI − A of Model A (s is a pole)",
        };
        let s = s_of(f_hz);
        let [m, g, k, n] = self.vertical;
        Ok([
            ss_transmissibility(&self.pitch, f_hz).ok_or_else(none)?,
            ss_transmissibility(&self.roll, f_hz).ok_or_else(none)?,
            C64::new(1.0, 0.0) - s * s * n / (s * s * m + s * g + k),
        ])
    }
}

/// The largest value of a quantity over a band and where it occurs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Peak {
    pub value: f64,
    pub freq_hz: f64,
}

/// Grid points per band before the refinement around the largest.
const GRID: usize = 2000;

/// The maximum of `q` over [lo, hi]: a uniform grid, then a golden-section search between
/// the largest grid point's neighbours (the band edges included as they are).
pub fn band_max(lo: f64, hi: f64, q: &mut dyn FnMut(f64) -> Result<f64>) -> Result<Peak> {
    let step = (hi - lo) / GRID as f64;
    let mut best = Peak {
        value: f64::NEG_INFINITY,
        freq_hz: lo,
    };
    let mut best_i = 0;
    for i in 0..=GRID {
        let f = if i == GRID { hi } else { lo + step * i as f64 };
        let v = q(f)?;
        if v > best.value {
            best = Peak { value: v, freq_hz: f };
            best_i = i;
        }
    }
    if best_i == 0 || best_i == GRID {
        return Ok(best);
    }
    let (mut a, mut b) = (best.freq_hz - step, best.freq_hz + step);
    let r = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..60 {
        let (c, d) = (b - r * (b - a), a + r * (b - a));
        if q(c)? > q(d)? {
            b = d;
        } else {
            a = c;
        }
    }
    let f = 0.5 * (a + b);
    let v = q(f)?;
    Ok(if v > best.value {
        Peak { value: v, freq_hz: f }
    } else {
        best
    })
}

/// A cross-transmission path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Path {
    pub name: &'static str,
    pub input: usize,
    pub output: usize,
}

/// The cross-transmissions of 4.3.
pub const CROSS: [Path; 5] = [
    Path {
        name: "phi0 -> bed_roll",
        input: PHI0,
        output: BED_ROLL,
    },
    Path {
        name: "psi0 -> bed_pitch",
        input: PSI0,
        output: BED_PITCH,
    },
    Path {
        name: "z0 -> bed_pitch",
        input: Z0,
        output: BED_PITCH,
    },
    Path {
        name: "z0 -> bed_roll",
        input: Z0,
        output: BED_ROLL,
    },
    Path {
        name: "phi0 -> bed_z",
        input: PHI0,
        output: BED_Z,
    },
];

/// The direct transmissions, in [`Decomposed::direct`]'s order.
pub const DIRECT: [Path; 3] = [
    Path {
        name: "T_pitch",
        input: PHI0,
        output: BED_PITCH,
    },
    Path {
        name: "T_roll",
        input: PSI0,
        output: BED_ROLL,
    },
    Path {
        name: "T_z",
        input: Z0,
        output: BED_Z,
    },
];

/// The coupling numbers over one band.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BandCoupling {
    pub lo_hz: f64,
    pub hi_hz: f64,
    /// Per direct path: max ||T_full| − |T_decomposed|| / |T_decomposed| (the magnitudes, as
    /// MODEL.md 4.9 compares them).
    pub direct_relative_difference: Vec<(&'static str, Peak)>,
    /// Per direct path: max |T_full − T_decomposed| / |T_decomposed| (phase included).
    pub direct_complex_difference: Vec<(&'static str, Peak)>,
    /// Per cross path: max |T|.
    pub cross: Vec<(&'static str, Peak)>,
    /// Gimbal cross terms as a fraction of the direct one at the same frequency:
    /// max |φ0 → ϕ_b| / |T_roll| and |ψ0 → θ_b| / |T_pitch|.
    pub gimbal_cross_fraction: Vec<(&'static str, Peak)>,
}

/// The full linear model (proper form) and the decomposed one of a parameter set.
pub struct Models {
    pub full: Proper,
    pub decomposed: Decomposed,
}

impl Models {
    pub fn new(p: &PlatformParams) -> Result<Self> {
        let first: FirstOrder = SecondOrder::new(p, Variant::Full)?.first_order()?;
        Ok(Models {
            full: first.proper(),
            decomposed: Decomposed::new(p),
        })
    }

    /// |T| of one path of the full model at f.
    pub fn magnitude(&self, path: Path, f_hz: f64) -> Result<f64> {
        Ok(self.full.transfer(s_of(f_hz))?[(path.output, path.input)].norm())
    }

    /// The coupling numbers over [lo, hi].
    pub fn band(&self, lo_hz: f64, hi_hz: f64) -> Result<BandCoupling> {
        let (mut direct, mut complex) = (Vec::new(), Vec::new());
        for (i, path) in DIRECT.iter().enumerate() {
            for (phase, out) in [(false, &mut direct), (true, &mut complex)] {
                let peak = band_max(lo_hz, hi_hz, &mut |f| {
                    let full = self.full.transfer(s_of(f))?[(path.output, path.input)];
                    let dec = self.decomposed.direct(f)?[i];
                    let diff = if phase {
                        (full - dec).norm()
                    } else {
                        (full.norm() - dec.norm()).abs()
                    };
                    Ok(diff / dec.norm())
                })?;
                out.push((path.name, peak));
            }
        }
        let mut cross = Vec::new();
        for path in CROSS {
            cross.push((
                path.name,
                band_max(lo_hz, hi_hz, &mut |f| self.magnitude(path, f))?,
            ));
        }
        let mut fraction = Vec::new();
        for (c, d) in [(CROSS[0], DIRECT[1]), (CROSS[1], DIRECT[0])] {
            let peak = band_max(lo_hz, hi_hz, &mut |f| {
                let t = self.full.transfer(s_of(f))?;
                Ok(t[(c.output, c.input)].norm() / t[(d.output, d.input)].norm())
            })?;
            fraction.push((c.name, peak));
        }
        Ok(BandCoupling {
            lo_hz,
            hi_hz,
            direct_relative_difference: direct,
            direct_complex_difference: complex,
            cross,
            gimbal_cross_fraction: fraction,
        })
    }
}
