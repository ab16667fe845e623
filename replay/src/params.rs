//! Parameter sets of both platforms, read from TOML with the unit in every key name.
//! Defaults are MODEL.md's PROPOSED sets (sections 2.8 and 3.5). Unknown keys and
//! non-physical values are errors that name the key.

use serde::{Deserialize, Serialize};

use crate::error::{ReplayError, Result};
use crate::pneumatic::AirSprings;

/// Specific gas constant of air [J/(kg K)].
pub const R_AIR: f64 = 287.05;

/// How the suspension between base and frame is modelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpringModel {
    /// Torsional spring k and damper b; compensation -k_c q2 applied directly.
    Linear,
    /// Two air springs with isothermal pressures, valves and the pressure servo (MODEL.md 2.6).
    Pneumatic,
    /// The linearized pressure servo (A4): one air-torque state with time constant tau_v.
    Servo,
}

/// Precession-axis dry friction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrictionModel {
    None,
    /// Karnopp stick/slip with velocity band v_eps (for fixed-step integration).
    Karnopp,
    /// -M_C tanh(q2'/v_s) - b_delta' q2' (for adaptive integration).
    Smooth,
}

/// Where the correction feedback's vertical reference comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VerticalSensor {
    /// The damped pendulum on the frame (state q3).
    Pendulum,
    /// An ideal vertical: epsilon = -q1.
    Ideal,
}

/// Whether Model A's stabilized frame is one rigid body or two parts on a torsional spring
/// (MODEL.md 2.11).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameModel {
    /// One rigid frame, angle q1 (MODEL.md 2.4).
    #[default]
    Rigid,
    /// Gyro-carrying part (q1, inertia J_f - J_f2) and payload part (q_P, J_f2, carrying the
    /// pendulum) joined by k_e and b_e; the frame-angle output is q_P.
    Elastic,
}

/// Model A: the one-axis vibration-isolation platform with a gyroscopic tandem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TandemParams {
    /// Frame, bed and load inertia about x, without the floating parts.
    pub j_f_kg_m2: f64,
    /// Angular momentum of one rotor, H = C Omega.
    pub h_n_m_s: f64,
    /// Per gyro: floating-part inertias about input, output and spin axes.
    pub j_i_kg_m2: f64,
    pub j_o_kg_m2: f64,
    pub j_s_kg_m2: f64,
    /// Gear train inertia reduced to q2.
    pub j_gear_kg_m2: f64,
    pub spring: SpringModel,
    /// Linear suspension stiffness and damping (relative angle base-frame).
    pub k_n_m_per_rad: f64,
    pub b_n_m_s_per_rad: f64,
    /// Frame mass times centre-of-mass distance below the axis.
    pub m_f_e_kg_m: f64,
    /// Local gravity. MODEL.md's reference numbers were computed with 9.81.
    pub g_m_per_s2: f64,
    pub k_delta_n_m_per_rad: f64,
    pub b_delta_n_m_s_per_rad: f64,
    pub friction: FrictionModel,
    pub m_c_n_m: f64,
    pub m_s_n_m: f64,
    pub v_eps_rad_per_s: f64,
    pub v_s_rad_per_s: f64,
    pub b_delta_prime_n_m_s_per_rad: f64,
    /// Compensation and correction gains, with their derivative gains.
    pub k_c_n_m_per_rad: f64,
    pub k_cd_n_m_s_per_rad: f64,
    pub k_k_n_m_per_rad: f64,
    pub k_kd_n_m_s_per_rad: f64,
    pub sensor: VerticalSensor,
    pub m_p_kg: f64,
    pub l_p_m: f64,
    pub j_pp_kg_m2: f64,
    pub h_p_m: f64,
    pub b_p_n_m_s_per_rad: f64,
    /// Air springs.
    pub r_m: f64,
    pub s0_m2: f64,
    pub s_prime_m: f64,
    pub v0_m3: f64,
    pub l0_m: f64,
    pub p0_pa: f64,
    pub p_a_pa: f64,
    pub t_gas_k: f64,
    /// Valves (ISO 6358) and the pressure servo.
    pub p_s_pa: f64,
    pub b_crit: f64,
    pub c_max_m3_per_s_pa: f64,
    pub k_u: f64,
    pub rho0_kg_per_m3: f64,
    pub t0_k: f64,
    pub beta_lam: f64,
    /// Time constant of the linearized servo (spring = "servo").
    pub tau_v_s: f64,
    /// Rigid or elastic frame (MODEL.md 2.11); the keys below matter only when elastic.
    pub frame: FrameModel,
    /// Payload part's inertia J_f2 (the gyro-carrying part has J_f1 = J_f - J_f2).
    pub j_f2_kg_m2: f64,
    /// Torsional stiffness and damping between the two parts.
    pub k_e_n_m_per_rad: f64,
    pub b_e_n_m_s_per_rad: f64,
    /// Payload part's mass times centre-of-mass distance below the axis (k_g2 = m_f2 e g; the
    /// gyro-carrying part has m_f e - m_f2 e).
    pub m_f2_e_kg_m: f64,
}

impl Default for TandemParams {
    fn default() -> Self {
        Self {
            j_f_kg_m2: 3.0,
            h_n_m_s: 7.854,
            j_i_kg_m2: 0.003,
            j_o_kg_m2: 0.003,
            j_s_kg_m2: 0.0055,
            j_gear_kg_m2: 0.0004,
            spring: SpringModel::Linear,
            k_n_m_per_rad: 432.0,
            b_n_m_s_per_rad: 3.6,
            m_f_e_kg_m: 0.0,
            g_m_per_s2: 9.81,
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
            h_p_m: 0.0,
            // zeta_p = 0.5: 2 * 0.5 * sqrt(J_pp m_p g l_p) with g = 9.81 (MODEL.md rounds it to 0.0783)
            b_p_n_m_s_per_rad: 0.078_302_298_8,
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
            frame: FrameModel::Rigid,
            j_f2_kg_m2: 2.0,
            k_e_n_m_per_rad: 6.6e4,
            b_e_n_m_s_per_rad: 8.4,
            m_f2_e_kg_m: 0.0,
        }
    }
}

impl TandemParams {
    /// J_x = J_f + 2 J_i.
    pub fn j_x(&self) -> f64 {
        self.j_f_kg_m2 + 2.0 * self.j_i_kg_m2
    }
    /// J_delta = 2 J_o + J_gear.
    pub fn j_delta(&self) -> f64 {
        2.0 * self.j_o_kg_m2 + self.j_gear_kg_m2
    }
    /// k' = k + m_f g e.
    pub fn k_prime(&self) -> f64 {
        self.k_n_m_per_rad + self.m_f_e_kg_m * self.g_m_per_s2
    }
    /// Whether the frame is elastic (MODEL.md 2.11).
    pub fn elastic(&self) -> bool {
        self.frame == FrameModel::Elastic
    }
    /// The gyro-carrying part's inertia: J_f1 = J_f - J_f2 when elastic, J_f when rigid.
    pub fn j_f1(&self) -> f64 {
        if self.elastic() {
            self.j_f_kg_m2 - self.j_f2_kg_m2
        } else {
            self.j_f_kg_m2
        }
    }
    /// The gyro-carrying part's m e: m_f e - m_f2 e when elastic, m_f e when rigid.
    pub fn m_f1_e(&self) -> f64 {
        if self.elastic() {
            self.m_f_e_kg_m - self.m_f2_e_kg_m
        } else {
            self.m_f_e_kg_m
        }
    }
    /// mu = m_p l_p h_p.
    pub fn mu(&self) -> f64 {
        self.m_p_kg * self.l_p_m * self.h_p_m
    }
    /// Closed-valve isothermal torsional stiffness of the air springs, k_theta.
    pub fn k_theta(&self) -> f64 {
        self.air_springs().k_theta()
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

    /// Checks that every value is physical; the error names the key.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("j_f_kg_m2", self.j_f_kg_m2),
            ("h_n_m_s", self.h_n_m_s),
            ("j_i_kg_m2", self.j_i_kg_m2),
            ("j_o_kg_m2", self.j_o_kg_m2),
            ("j_s_kg_m2", self.j_s_kg_m2),
            ("m_p_kg", self.m_p_kg),
            ("l_p_m", self.l_p_m),
            ("j_pp_kg_m2", self.j_pp_kg_m2),
            ("g_m_per_s2", self.g_m_per_s2),
            ("v_eps_rad_per_s", self.v_eps_rad_per_s),
            ("v_s_rad_per_s", self.v_s_rad_per_s),
        ];
        for (key, v) in positive {
            check(key, v, v > 0.0, "must be > 0")?;
        }
        let non_negative = [
            ("j_gear_kg_m2", self.j_gear_kg_m2),
            ("k_n_m_per_rad", self.k_n_m_per_rad),
            ("b_n_m_s_per_rad", self.b_n_m_s_per_rad),
            ("k_delta_n_m_per_rad", self.k_delta_n_m_per_rad),
            ("b_delta_n_m_s_per_rad", self.b_delta_n_m_s_per_rad),
            ("m_c_n_m", self.m_c_n_m),
            ("m_s_n_m", self.m_s_n_m),
            ("b_delta_prime_n_m_s_per_rad", self.b_delta_prime_n_m_s_per_rad),
            ("b_p_n_m_s_per_rad", self.b_p_n_m_s_per_rad),
        ];
        for (key, v) in non_negative {
            check(key, v, v >= 0.0, "must be >= 0")?;
        }
        for (key, v) in [
            ("m_f_e_kg_m", self.m_f_e_kg_m),
            ("k_c_n_m_per_rad", self.k_c_n_m_per_rad),
            ("k_cd_n_m_s_per_rad", self.k_cd_n_m_s_per_rad),
            ("k_k_n_m_per_rad", self.k_k_n_m_per_rad),
            ("k_kd_n_m_s_per_rad", self.k_kd_n_m_s_per_rad),
            ("h_p_m", self.h_p_m),
        ] {
            check(key, v, true, "")?;
        }
        if self.j_pp_kg_m2 < self.mu() && self.sensor == VerticalSensor::Pendulum {
            return Err(ReplayError::Param {
                key: "h_p_m".into(),
                reason: "J_pp - m_p l_p h_p must stay > 0".into(),
            });
        }
        self.air_springs()
            .validate(self.spring == SpringModel::Pneumatic)?;
        self.validate_frame()?;
        if self.friction == FrictionModel::Karnopp && self.m_s_n_m < self.m_c_n_m {
            return Err(ReplayError::Param {
                key: "m_s_n_m".into(),
                reason: "stiction must be >= Coulomb m_c_n_m".into(),
            });
        }
        if self.k_prime() <= 0.0 && self.spring == SpringModel::Linear {
            // The frame is top-heavy only when its mass sits above the axis (e < 0); otherwise
            // it is the spring that is missing.
            let (key, reason) = if self.m_f_e_kg_m < 0.0 {
                ("m_f_e_kg_m", "k + m_f g e must be > 0 (top-heavy frame)")
            } else {
                (
                    "k_n_m_per_rad",
                    "k + m_f g e must be > 0 (no restoring stiffness)",
                )
            };
            return Err(ReplayError::Param {
                key: key.into(),
                reason: reason.into(),
            });
        }
        Ok(())
    }
}

impl TandemParams {
    /// The elastic frame's keys (MODEL.md 2.11): finite always, physical when elastic.
    fn validate_frame(&self) -> Result<()> {
        for (key, v) in [
            ("j_f2_kg_m2", self.j_f2_kg_m2),
            ("k_e_n_m_per_rad", self.k_e_n_m_per_rad),
            ("b_e_n_m_s_per_rad", self.b_e_n_m_s_per_rad),
            ("m_f2_e_kg_m", self.m_f2_e_kg_m),
        ] {
            check(key, v, true, "")?;
        }
        if !self.elastic() {
            return Ok(());
        }
        check(
            "j_f2_kg_m2",
            self.j_f2_kg_m2,
            self.j_f2_kg_m2 > 0.0 && self.j_f2_kg_m2 < self.j_f_kg_m2,
            "must lie in (0, j_f_kg_m2): the gyro-carrying part keeps J_f - J_f2 > 0",
        )?;
        check(
            "k_e_n_m_per_rad",
            self.k_e_n_m_per_rad,
            self.k_e_n_m_per_rad > 0.0,
            "must be > 0",
        )?;
        check(
            "b_e_n_m_s_per_rad",
            self.b_e_n_m_s_per_rad,
            self.b_e_n_m_s_per_rad >= 0.0,
            "must be >= 0",
        )?;
        if self.spring != SpringModel::Linear {
            return Err(ReplayError::Param {
                key: "frame".into(),
                reason: "an elastic frame needs spring = \"linear\" (its linear model is MODEL.md 2.11's)"
                    .into(),
            });
        }
        Ok(())
    }
}

/// The force stabilizer's controller variant (MODEL.md 3.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Controller {
    /// K-A: unloading motor on the platform axis from the precession angle.
    Unloading,
    /// K-B: torquer on the precession axis from the platform angle.
    Torquer,
    /// K-C: direct PD motor on the platform angle; the gyro is passive.
    Direct,
    Open,
}

/// Model B: the single-axis force stabilizer (camera platform).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceParams {
    pub j_p_kg_m2: f64,
    pub j_s_kg_m2: f64,
    pub j_i_kg_m2: f64,
    pub j_o_kg_m2: f64,
    pub h_n_m_s: f64,
    pub c_theta_n_m_s_per_rad: f64,
    pub c_beta_n_m_s_per_rad: f64,
    pub controller: Controller,
    /// Gains of the chosen controller (k_p, k_d for K-A; K_p, K_d for K-B and K-C).
    pub k_p_n_m_per_rad: f64,
    pub k_d_n_m_s_per_rad: f64,
    /// Precession stops: active when beta_max_rad > 0.
    pub beta_max_rad: f64,
    pub k_stop_n_m_per_rad: f64,
    pub c_stop_n_m_s_per_rad: f64,
}

impl Default for ForceParams {
    fn default() -> Self {
        Self {
            j_p_kg_m2: 0.05,
            j_s_kg_m2: 0.004,
            j_i_kg_m2: 0.0025,
            j_o_kg_m2: 0.0025,
            h_n_m_s: 1.0,
            c_theta_n_m_s_per_rad: 0.5,
            c_beta_n_m_s_per_rad: 0.01,
            controller: Controller::Unloading,
            k_p_n_m_per_rad: 2.0,
            k_d_n_m_s_per_rad: 0.2,
            beta_max_rad: 0.0,
            k_stop_n_m_per_rad: 0.0,
            c_stop_n_m_s_per_rad: 0.0,
        }
    }
}

impl ForceParams {
    /// J_x at beta = 0: J_p + J_i.
    pub fn j_x(&self) -> f64 {
        self.j_p_kg_m2 + self.j_i_kg_m2
    }

    pub fn validate(&self) -> Result<()> {
        for (key, v) in [
            ("j_p_kg_m2", self.j_p_kg_m2),
            ("j_s_kg_m2", self.j_s_kg_m2),
            ("j_i_kg_m2", self.j_i_kg_m2),
            ("j_o_kg_m2", self.j_o_kg_m2),
            ("h_n_m_s", self.h_n_m_s),
        ] {
            check(key, v, v > 0.0, "must be > 0")?;
        }
        for (key, v) in [
            ("c_theta_n_m_s_per_rad", self.c_theta_n_m_s_per_rad),
            ("c_beta_n_m_s_per_rad", self.c_beta_n_m_s_per_rad),
            ("beta_max_rad", self.beta_max_rad),
            ("k_stop_n_m_per_rad", self.k_stop_n_m_per_rad),
            ("c_stop_n_m_s_per_rad", self.c_stop_n_m_s_per_rad),
        ] {
            check(key, v, v >= 0.0, "must be >= 0")?;
        }
        check("k_p_n_m_per_rad", self.k_p_n_m_per_rad, true, "")?;
        check("k_d_n_m_s_per_rad", self.k_d_n_m_s_per_rad, true, "")?;
        Ok(())
    }
}

fn prefix_key(e: ReplayError, prefix: &str) -> ReplayError {
    match e {
        ReplayError::Param { key, reason } => ReplayError::Param {
            key: format!("{prefix}{key}"),
            reason,
        },
        other => other,
    }
}

/// The largest magnitude a parameter may have, and (but for zero) the smallest: the models
/// multiply and divide a few parameters and square the results (state-space entries,
/// characteristic polynomials, the eigenvalue solver's norms), and inside 1e-100..1e100 every
/// such product stays finite, where a value like h = 1e308 makes `modes` and `tune` compute
/// infinities (and the eigenvalue iteration never converge). No parameter of a real rig comes
/// near either bound in SI units.
pub const MAX_MAGNITUDE: f64 = 1e100;

/// `source` (a computation on `params` that overflowed or did not converge) as the fault of
/// the parameter farthest from 1 in magnitude, which is the one to look at first: each lies
/// inside [`MAX_MAGNITUDE`], so it is their combination that the arithmetic cannot carry.
pub(crate) fn blame_extreme<T: Serialize>(params: &T, source: ReplayError) -> ReplayError {
    let table = toml::Table::try_from(params).unwrap_or_default();
    let extreme = table
        .iter()
        .filter_map(|(k, v)| Some((k, v.as_float()?)))
        .filter(|(_, v)| *v != 0.0)
        .max_by(|a, b| a.1.abs().log10().abs().total_cmp(&b.1.abs().log10().abs()));
    match extreme {
        Some((key, value)) => ReplayError::Unrepresentable {
            key: key.clone(),
            value,
            source: Box::new(source),
        },
        None => source,
    }
}

pub(crate) fn check(key: &str, v: f64, ok: bool, reason: &str) -> Result<()> {
    if !v.is_finite() {
        return Err(ReplayError::Param {
            key: key.into(),
            reason: format!("{v} is not a finite number"),
        });
    }
    if v != 0.0 && !(v.abs() <= MAX_MAGNITUDE && v.abs() >= 1.0 / MAX_MAGNITUDE) {
        return Err(ReplayError::Param {
            key: key.into(),
            reason: format!(
                "{v:e} is beyond what the model's arithmetic carries (|value| from 1e-100 to 1e100, or 0)"
            ),
        });
    }
    if !ok {
        return Err(ReplayError::Param {
            key: key.into(),
            reason: format!("{v} {reason}"),
        });
    }
    Ok(())
}

/// The two-axis bed in a double Cardan suspension (MODEL.md 2.10): linearized, the axes
/// decouple into two tandem platforms, each with its own parameters (the outer axis carries the
/// inner gimbal and the bed; the inner axis the bed alone).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TwoAxisParams {
    pub outer: TandemParams,
    pub inner: TandemParams,
}

pub use crate::platform::PlatformParams;

/// A parameter file: `[tandem]`, `[force]`, `[two_axis.outer]` + `[two_axis.inner]` and/or
/// `[platform]` (Model C).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamFile {
    #[serde(default)]
    pub tandem: Option<TandemParams>,
    #[serde(default)]
    pub force: Option<ForceParams>,
    #[serde(default)]
    pub two_axis: Option<TwoAxisParams>,
    #[serde(default)]
    pub platform: Option<PlatformParams>,
}

impl ParamFile {
    /// Parses TOML text; the error names the key (and line) that is wrong.
    pub fn parse(text: &str) -> Result<Self> {
        let file: ParamFile = toml::from_str(text).map_err(|e| ReplayError::ParamFile {
            reason: e.message().to_owned(),
            line: e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1),
        })?;
        if let Some(t) = &file.tandem {
            t.validate()?;
        }
        if let Some(f) = &file.force {
            f.validate()?;
        }
        if let Some(t) = &file.two_axis {
            t.outer.validate().map_err(|e| prefix_key(e, "two_axis.outer."))?;
            t.inner.validate().map_err(|e| prefix_key(e, "two_axis.inner."))?;
        }
        if let Some(p) = &file.platform {
            p.validate().map_err(|e| prefix_key(e, "platform."))?;
        }
        Ok(file)
    }

    /// Reads and parses a parameter file; the error names the file once.
    ///
    /// The library's one file access: every binary loads parameters through here.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let in_file = |source: ReplayError| ReplayError::InParamFile {
            path: path.to_path_buf(),
            source: Box::new(source),
        };
        let text = std::fs::read_to_string(path).map_err(|source| ReplayError::ReadParamFile {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text).map_err(in_file)
    }

    /// The file at `path` (or none: MODEL.md's PROPOSED sets) with every missing table filled
    /// with MODEL.md's PROPOSED values.
    pub fn load_or_default(path: Option<&std::path::Path>) -> Result<Self> {
        let mut file = match path {
            Some(p) => Self::load(p)?,
            None => Self::default(),
        };
        file.tandem.get_or_insert_with(TandemParams::default);
        file.force.get_or_insert_with(ForceParams::default);
        file.two_axis.get_or_insert_with(TwoAxisParams::default);
        file.platform.get_or_insert_with(PlatformParams::default);
        Ok(file)
    }

    /// TOML text of the file, for provenance and attachments.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_match_model_md_derived_values() {
        let p = TandemParams::default();
        assert!((p.j_x() - 3.006).abs() < 1e-12);
        assert!((p.j_delta() - 0.0064).abs() < 1e-12);
        assert!((p.k_theta() - 432.0).abs() < 1e-9, "{}", p.k_theta());
        p.validate().unwrap();
        ForceParams::default().validate().unwrap();
    }

    #[test]
    fn a_missing_spring_and_an_unrepresentable_value_blame_their_own_key() {
        // k = 0 with the mass on the axis: the spring is missing, not the frame top-heavy.
        let err = ParamFile::parse("[tandem]\nk_n_m_per_rad = 0\n").unwrap_err();
        let line = format!("{err}");
        assert!(line.starts_with("parameter k_n_m_per_rad: "), "{line}");
        let err = ParamFile::parse("[tandem]\nk_n_m_per_rad = 1.0\nm_f_e_kg_m = -1.0\n").unwrap_err();
        assert!(format!("{err}").starts_with("parameter m_f_e_kg_m: "), "{err}");
        // Magnitudes whose products overflow are refused, naming the key.
        for (text, key) in [
            ("[tandem]\nh_n_m_s = 1e308\n", "h_n_m_s"),
            ("[tandem]\nj_f_kg_m2 = 1e-200\n", "j_f_kg_m2"),
            ("[force]\nk_p_n_m_per_rad = -1e101\n", "k_p_n_m_per_rad"),
        ] {
            let line = ParamFile::parse(text).unwrap_err().to_string();
            assert!(line.starts_with(&format!("parameter {key}: ")), "{line}");
            assert!(line.contains("arithmetic"), "{line}");
        }
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let err = ParamFile::parse("[tandem]\nh_n_m_s = 7.0\nbogus_key = 1\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("bogus_key") && err.contains("line 3"), "{err}");
        let err = ParamFile::parse("[tandem]\nj_f_kg_m2 = -3.0\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("j_f_kg_m2"), "{err}");
        let err = ParamFile::parse("[force]\nh_n_m_s = 0.0\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("h_n_m_s"), "{err}");
        let err = ParamFile::parse("[tandem]\nspring = \"rubber\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("rubber") || err.contains("variant"), "{err}");
    }

    #[test]
    fn two_axis_tables_are_checked_per_axis() {
        let f = ParamFile::parse("[two_axis.outer]\nj_f_kg_m2 = 4.5\n[two_axis.inner]\nj_f_kg_m2 = 2.0\n")
            .unwrap();
        let t = f.two_axis.unwrap();
        assert_eq!((t.outer.j_f_kg_m2, t.inner.j_f_kg_m2), (4.5, 2.0));
        let err = ParamFile::parse("[two_axis.inner]\nh_n_m_s = 0.0\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("two_axis.inner.h_n_m_s"), "{err}");
    }

    #[test]
    fn a_partial_file_keeps_the_other_defaults_and_round_trips() {
        let f = ParamFile::parse("[tandem]\nk_c_n_m_per_rad = 47.1\n").unwrap();
        let dir = std::env::temp_dir().join(format!("gyrorig-params-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.toml");
        std::fs::write(&path, f.to_toml()).unwrap();
        assert_eq!(ParamFile::load(&path).unwrap(), f);
        let full = ParamFile::load_or_default(Some(&path)).unwrap();
        assert_eq!(full.tandem, f.tandem);
        assert_eq!(full.force, Some(ForceParams::default()));
        std::fs::write(&path, "[tandem]\nbogus = 1\n").unwrap();
        // The file is named once, by the outer error; the cause is its source.
        let e = ParamFile::load(&path).unwrap_err();
        assert!(matches!(e, ReplayError::InParamFile { .. }), "{e:?}");
        assert_eq!(e.to_string(), path.display().to_string());
        let line = datasets::error_line(&e);
        assert!(
            line.starts_with(&format!("{}: parameter file line 2", path.display())),
            "{line}"
        );
        assert_eq!(line.matches(&path.display().to_string()).count(), 1, "{line}");
        let missing = dir.join("missing.toml");
        let e = ParamFile::load(&missing).unwrap_err();
        assert!(matches!(e, ReplayError::ReadParamFile { .. }), "{e:?}");
        let line = datasets::error_line(&e);
        assert!(line.starts_with(&format!("{}: ", missing.display())), "{line}");
        assert_eq!(line.matches(&missing.display().to_string()).count(), 1, "{line}");
        std::fs::remove_dir_all(&dir).unwrap();
        let t = f.tandem.clone().unwrap();
        assert_eq!(t.k_c_n_m_per_rad, 47.1);
        assert_eq!(t.h_n_m_s, 7.854);
        assert_eq!(ParamFile::parse(&f.to_toml()).unwrap(), f);
    }
}
