//! Model C's exact reduction to Model A (MODEL.md 4.10 check 2), shared by the tests of
//! `model_c` and `model_c_pneumatic`: one gimbal axis with the others locked against Model A
//! under the check's parameter map, time series compared sample by sample.

use std::f64::consts::PI;

use super::{deg, sine_fit};
use replay::base_motion::{BaseMotion, PHI0, PSI0};
use replay::integrate::Integrator;
use replay::params::{SpringModel, TandemParams, VerticalSensor};
use replay::platform::PlatformParams;
use replay::platform::model::{self, N, Platform};
use replay::tandem::{DrivenTandem, Tandem, TandemInput};

/// Dopri5 at rtol 1e-12: the reduction's integrator.
pub const TIGHT: Integrator = Integrator::Dopri5 {
    rtol: 1e-12,
    atol: 1e-14,
};

pub fn times(t_end: f64, fs: f64) -> Vec<f64> {
    (0..=(t_end * fs).round() as usize)
        .map(|i| i as f64 / fs)
        .collect()
}

/// Base motion: input k is amp sin(2π f t) for each (k, amp, f).
pub fn sines(parts: &[(usize, f64, f64)]) -> impl Fn(f64) -> BaseMotion + '_ {
    move |t| {
        let mut b = BaseMotion::default();
        for &(k, a, f) in parts {
            let w = 2.0 * PI * f;
            b.u[k] += a * (w * t).sin();
            b.du[k] += a * w * (w * t).cos();
            b.ddu[k] -= a * w * w * (w * t).sin();
        }
        b
    }
}

/// Model A with check 2's parameter map for one axis (pitch: J_p, k_O, b_O and the outer
/// gimbal's spring; roll: J_r, k_I, b_I and the inner's), the air springs' constants copied.
pub fn model_a_of(p: &PlatformParams, pitch: bool) -> Tandem {
    let (j_axis, k, b, spring) = if pitch {
        (p.j_p(), p.k_o_n_m_per_rad, p.b_o_n_m_s_per_rad, p.spring_outer)
    } else {
        (p.j_r(), p.k_i_n_m_per_rad, p.b_i_n_m_s_per_rad, p.spring_inner)
    };
    let a = TandemParams {
        j_f_kg_m2: j_axis - p.j_i_kg_m2,
        h_n_m_s: p.h_n_m_s / 2.0,
        j_i_kg_m2: p.j_i_kg_m2 / 2.0,
        j_s_kg_m2: p.j_s_kg_m2 / 2.0,
        j_o_kg_m2: p.j_o_kg_m2 / 2.0,
        j_gear_kg_m2: 0.0,
        spring,
        k_n_m_per_rad: k,
        b_n_m_s_per_rad: b,
        m_f_e_kg_m: p.m_i_kg * p.e_m + p.m_o_kg * p.e_o_m,
        h_p_m: p.z_s_m,
        k_delta_n_m_per_rad: p.k_delta_n_m_per_rad,
        b_delta_n_m_s_per_rad: p.b_delta_n_m_s_per_rad,
        k_c_n_m_per_rad: p.k_c_n_m_per_rad,
        k_k_n_m_per_rad: p.k_k_n_m_per_rad,
        m_p_kg: p.m_p_kg,
        l_p_m: p.l_p_m,
        j_pp_kg_m2: p.j_pp_kg_m2,
        b_p_n_m_s_per_rad: p.b_p_n_m_s_per_rad,
        g_m_per_s2: p.g_m_per_s2,
        k_cd_n_m_s_per_rad: p.k_cd_n_m_s_per_rad,
        k_kd_n_m_s_per_rad: p.k_kd_n_m_s_per_rad,
        sensor: p.sensor,
        friction: p.friction,
        m_c_n_m: p.m_c_n_m,
        m_s_n_m: p.m_s_n_m,
        v_eps_rad_per_s: p.v_eps_rad_per_s,
        v_s_rad_per_s: p.v_s_rad_per_s,
        b_delta_prime_n_m_s_per_rad: p.b_delta_prime_n_m_s_per_rad,
        r_m: p.r_m,
        s0_m2: p.s0_m2,
        s_prime_m: p.s_prime_m,
        v0_m3: p.v0_m3,
        l0_m: p.l0_m,
        p0_pa: p.p0_pa,
        p_a_pa: p.p_a_pa,
        t_gas_k: p.t_gas_k,
        p_s_pa: p.p_s_pa,
        b_crit: p.b_crit,
        c_max_m3_per_s_pa: p.c_max_m3_per_s_pa,
        k_u: p.k_u,
        rho0_kg_per_m3: p.rho0_kg_per_m3,
        t0_k: p.t0_k,
        beta_lam: p.beta_lam,
        tau_v_s: p.tau_v_s,
        ..TandemParams::default()
    };
    a.validate().unwrap();
    Tandem::new(a)
}

/// Check 2 for one axis at `f_hz`: the largest deviations of (gimbal angle, β, ε, and the air
/// states: p1 − p0, p2 − p0 or M_a) from Model A relative to their peaks (0 for a linear
/// spring), and |T| and β's amplitude [deg] over 9-12 s.
pub fn reduction(pitch: bool, f_hz: f64) -> ([f64; 4], f64, f64) {
    reduction_with(pitch, f_hz, &PlatformParams::default(), TIGHT, 12.0)
}

/// [`reduction`] with parameters `p`, an integrator and a span (the fit needs 12 s).
pub fn reduction_with(
    pitch: bool,
    f_hz: f64,
    p: &PlatformParams,
    integrator: Integrator,
    t_end: f64,
) -> ([f64; 4], f64, f64) {
    let (lock, k_in, iq, ib, ie, slot, spring) = if pitch {
        (
            [true, false, true, false, true],
            PHI0,
            model::Q_O,
            model::BETA_X,
            model::EPS_P,
            model::AIR_OUTER,
            p.spring_outer,
        )
    } else {
        (
            [true, true, false, true, false],
            PSI0,
            model::Q_I,
            model::BETA_Y,
            model::EPS_R,
            model::AIR_INNER,
            p.spring_inner,
        )
    };
    let amp = 1f64.to_radians();
    let w = 2.0 * PI * f_hz;
    let c = Platform::new(p).unwrap().with_locked(lock);
    let t = times(t_end, 1000.0);
    let parts = [(k_in, amp, f_hz)];
    // Both at rest relative to the base, as MODEL.md's reference runs start (x0 = 0 here):
    // the frame and the pendulum of Model A (absolute angles) move with the base's φ0'(0).
    let x0 = c.with_air_filled([0.0; N]);
    let run_c = model::simulate_driven(&c, integrator, &t, sines(&parts), x0).unwrap();
    let a = model_a_of(p, pitch);
    let sys = DrivenTandem {
        model: &a,
        input: |t: f64| TandemInput {
            phi0_rad: amp * (w * t).sin(),
            phi0_dot_rad_per_s: amp * w * (w * t).cos(),
            ..TandemInput::default()
        },
    };
    let mut stepper = replay::integrate::Stepper::new(integrator).unwrap();
    let mut xa = a.rest_state(0.0);
    xa[1] = amp * w;
    if p.sensor == VerticalSensor::Pendulum {
        xa[5] = amp * w;
    }
    let mut dev = [0.0f64; 4];
    let mut peak = [0.0f64; 4];
    let (mut tt, mut y, mut beta) = (vec![], vec![], vec![]);
    for (i, &ti) in t.iter().enumerate() {
        if i > 0 {
            stepper.advance_to(&sys, t[i - 1], ti, &mut xa).unwrap();
        }
        let phi0 = amp * (w * ti).sin();
        let xc = run_c.states[i];
        let ideal = p.sensor == VerticalSensor::Ideal;
        let ours = [
            xc[iq],
            xc[ib],
            if ideal { -run_c.outputs[i][iq - 1] } else { xc[ie] },
        ];
        let theirs = [xa[0] - phi0, xa[2], if ideal { -xa[0] } else { xa[4] - xa[0] }];
        for k in 0..3 {
            dev[k] = dev[k].max((ours[k] - theirs[k]).abs());
            peak[k] = peak[k].max(theirs[k].abs());
        }
        // The air states, from their rest values.
        let airs: &[(f64, f64)] = match spring {
            SpringModel::Linear => &[],
            SpringModel::Pneumatic => &[
                (xc[slot] - p.p0_pa, xa[6] - p.p0_pa),
                (xc[slot + 1] - p.p0_pa, xa[7] - p.p0_pa),
            ],
            SpringModel::Servo => &[(xc[slot], xa[6])],
        };
        for &(o, th) in airs {
            dev[3] = dev[3].max((o - th).abs());
            peak[3] = peak[3].max(th.abs());
        }
        if ti >= 9.0 - 1e-9 {
            tt.push(ti);
            y.push(xc[iq] + phi0);
            beta.push(xc[ib]);
        }
    }
    let rel = std::array::from_fn(|k| if peak[k] > 0.0 { dev[k] / peak[k] } else { dev[k] });
    if tt.len() < 100 {
        return (rel, f64::NAN, f64::NAN);
    }
    let (t_amp, _) = sine_fit(&tt, &y, f_hz);
    let (b_amp, _) = sine_fit(&tt, &beta, f_hz);
    (rel, t_amp / amp, deg(b_amp))
}
