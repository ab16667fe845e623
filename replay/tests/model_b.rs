//! Model B (the force stabilizer) against MODEL.md 3.6: modes, P3, k_p,max and Routh on both
//! sides, the open-loop lock times, the closed loop under the 0.3 N m sine and at constant body
//! rate, and energy conservation.
//!
//! Tolerance convention (as in model_a): a number MODEL.md prints is matched to its last digit,
//! plus 3e-4 relative where its own rounded inputs or fit window put it across a rounding
//! boundary; closed forms are matched to 1e-9..1e-12.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use common::*;
use replay::force::{DrivenForce, Force, ForceInput};
use replay::integrate::{Integrator, Stepper};
use replay::linear;
use replay::params::{Controller, ForceParams};

const OMEGA_B: f64 = 11.5 * std::f64::consts::PI / 180.0;

fn tight() -> Integrator {
    Integrator::Dopri5 {
        rtol: 1e-11,
        atol: 1e-13,
    }
}

#[test]
fn modes_polynomial_and_stability_limit() {
    let p = ForceParams::default();
    assert_digits("13.89", linear::force_nutation_hz(&p), 0.0);
    let p3 = linear::force_p3(&p).high_first();
    for (w, v) in ["1.3125e-4", "1.775e-3", "1.2050", "2.0"].iter().zip(&p3) {
        assert_digits(w, *v, 0.0);
    }
    let roots = linear::force_p3(&p).roots();
    for (re, im) in [(-5.930, 95.530), (-1.663, 0.0)] {
        assert!(
            roots
                .iter()
                .any(|l| (l.re - re).abs() <= 5e-4 && (l.im.abs() - im).abs() <= 5e-4),
            "{roots:?}"
        );
    }
    // Eigenvalues of the state space: the same roots plus the neutral one at the origin.
    let eig = linear::eigenvalues(&linear::force_state_space(&p).a);
    assert!(eig.iter().any(|l| l.norm() < 1e-9), "{eig:?}");
    for r in &roots {
        assert!(eig.iter().any(|l| (l - r).norm() < 1e-9 * r.norm().max(1.0)));
    }
    assert_digits(
        "15.20",
        roots.iter().map(|r| r.im.abs()).fold(0.0, f64::max) / (2.0 * std::f64::consts::PI),
        0.0,
    );
    let (kp_max, f_c) = linear::force_kp_max(&p);
    assert_digits("16.30", kp_max, 0.0);
    assert_digits("15.25", f_c, 0.0);
}

#[test]
fn routh_on_both_sides_of_kp_max_and_the_simulation_agrees() {
    let p = ForceParams::default();
    let (kp_max, _) = linear::force_kp_max(&p);
    let with = |kp: f64| ForceParams {
        k_p_n_m_per_rad: kp,
        ..p.clone()
    };
    assert!(linear::routh(&linear::force_p3(&with(0.999 * kp_max))).stable());
    let r = linear::routh(&linear::force_p3(&with(1.001 * kp_max)));
    assert_eq!(r.sign_changes, 2, "{r:?}");
    // Nonlinear: k_p = 1.1 k_p,max, beta(0) = 0.01 rad: beta grows at the rate of the unstable
    // nutation pair. (MODEL.md quotes |beta| = 0.041 rad after 4 s; the linear and the nonlinear
    // model here both give 0.021 rad, the envelope growing at Re(lambda) = +0.660 /s.)
    let sigma = linear::force_p3(&with(1.1 * kp_max))
        .roots()
        .iter()
        .map(|r| r.re)
        .fold(f64::MIN, f64::max);
    assert!((sigma - 0.6603).abs() < 1e-3, "{sigma}");
    let model = Force::new(with(1.1 * kp_max));
    let sys = DrivenForce {
        model: &model,
        input: |_| ForceInput::default(),
    };
    let mut s = Stepper::new(tight()).unwrap();
    let mut x = [0.0, 0.0, 0.01, 0.0];
    let mut envelope = |x: &mut [f64; 4], a: f64, b: f64| {
        let mut m: f64 = 0.0;
        s.advance(&sys, a, b, x, &mut |st| {
            for k in 0..8 {
                m = m.max(st.at(st.t0 + st.h * k as f64 / 8.0)[2].abs());
            }
        })
        .unwrap();
        m
    };
    let _ = envelope(&mut x, 0.0, 3.8);
    let around_4s = envelope(&mut x, 3.8, 4.0);
    let _ = envelope(&mut x, 4.0, 5.8);
    let around_6s = envelope(&mut x, 5.8, 6.0);
    assert!(
        around_4s > 0.01 && around_6s > around_4s,
        "growing: {around_4s} then {around_6s}"
    );
    let growth = (around_6s / around_4s).ln() / 2.0;
    assert_rel(sigma, growth, 0.02);
}

/// Open-loop run from rest in space (theta' = -omega_b): the times at which beta crosses the
/// given angles, found on the dense output by bisection.
fn lock_times(theta_dot0: f64, angles_deg: &[f64], t_end: f64) -> (Vec<f64>, [f64; 4]) {
    let p = ForceParams {
        controller: Controller::Open,
        ..ForceParams::default()
    };
    let model = Force::new(p);
    let sys = DrivenForce {
        model: &model,
        input: |t| ForceInput {
            phi_b_rad: OMEGA_B * t,
            omega_b_rad_per_s: OMEGA_B,
            ..ForceInput::default()
        },
    };
    let mut s = Stepper::new(tight()).unwrap();
    let mut x = [0.0, theta_dot0, 0.0, 0.0];
    let mut times = vec![f64::NAN; angles_deg.len()];
    s.advance(&sys, 0.0, t_end, &mut x, &mut |st| {
        for (k, a) in angles_deg.iter().enumerate() {
            let target = a.to_radians();
            if times[k].is_nan() && st.at(st.t1())[2] >= target {
                let (mut lo, mut hi) = (st.t0, st.t1());
                for _ in 0..80 {
                    let m = 0.5 * (lo + hi);
                    if st.at(m)[2] >= target { hi = m } else { lo = m }
                }
                times[k] = 0.5 * (lo + hi);
            }
        }
    })
    .unwrap();
    (times, x)
}

#[test]
fn open_loop_lock_times_and_the_locked_state() {
    let (times, x) = lock_times(-OMEGA_B, &[30.0, 60.0, 80.0, 85.0, 89.0], 30.0);
    for (w, t) in ["5.012", "8.701", "9.967", "10.144", "10.275"].iter().zip(&times) {
        assert_digits_rel(w, *t, 3e-4);
    }
    assert_digits("90.000", x[2].to_degrees(), 0.0);
    // locked: the platform turns with the body at 11.5 deg/s
    assert_digits("11.5", (OMEGA_B + x[1]).to_degrees(), 0.0);
    // The quasi-static formula H sin b + (c_t c_b / H) ln(sec b + tan b) = c_t w_b t
    let p = ForceParams::default();
    for (b, want) in [
        (30.0f64, "5.010"),
        (60.0, "8.695"),
        (80.0, "9.934"),
        (85.0, "10.083"),
        (89.0, "10.199"),
    ] {
        let b = b.to_radians();
        let (h, ct, cb) = (p.h_n_m_s, p.c_theta_n_m_s_per_rad, p.c_beta_n_m_s_per_rad);
        let t = (h * b.sin() + ct * cb / h * (1.0 / b.cos() + b.tan()).ln()) / (ct * OMEGA_B);
        assert_digits(want, t, 0.0);
    }
    assert_digits("9.96", p.h_n_m_s / (p.c_theta_n_m_s_per_rad * OMEGA_B), 0.0);
    // co-rotating start: 80 deg at 9.86 s
    let (times, _) = lock_times(0.0, &[80.0], 15.0);
    assert_digits("9.86", times[0], 0.0);
}

fn run_closed_loop(input: impl Fn(f64) -> ForceInput, t_end: f64, theta_dot0: f64) -> Vec<(f64, [f64; 4])> {
    let model = Force::new(ForceParams::default());
    let sys = DrivenForce { model: &model, input };
    let mut s = Stepper::new(tight()).unwrap();
    let mut x = [0.0, theta_dot0, 0.0, 0.0];
    let mut out = Vec::new();
    let dt = 1e-3;
    for i in 0..(t_end / dt) as usize {
        s.advance(&sys, i as f64 * dt, (i + 1) as f64 * dt, &mut x, &mut |_| {})
            .unwrap();
        out.push(((i + 1) as f64 * dt, x));
    }
    out
}

#[test]
fn closed_loop_sine_disturbance_amplitudes() {
    let w = 2.0 * std::f64::consts::PI;
    let run = run_closed_loop(
        |t| ForceInput {
            m_d_n_m: 0.3 * (w * t).sin(),
            ..ForceInput::default()
        },
        20.0,
        0.0,
    );
    let tail: Vec<_> = run.iter().filter(|(t, _)| *t > 14.0).collect();
    let t: Vec<f64> = tail.iter().map(|(t, _)| *t).collect();
    let alpha: Vec<f64> = tail.iter().map(|(_, x)| x[0]).collect();
    let beta: Vec<f64> = tail.iter().map(|(_, x)| x[2]).collect();
    let (a, _) = sine_fit(&t, &alpha, 1.0);
    let (b, _) = sine_fit(&t, &beta, 1.0);
    assert_digits_rel("0.04115", a.to_degrees(), 3e-4);
    assert_digits_rel("2.2093", b.to_degrees(), 3e-4);
    let (ha, hb) = linear::force_disturbance_response(&ForceParams::default(), 1.0);
    assert_digits("2.39e-3", ha.norm(), 0.0);
    assert_digits("0.1285", hb.norm(), 0.0);
    assert_rel(0.3 * ha.norm(), a, 2e-3);
    assert_rel(0.3 * hb.norm(), b, 2e-3);
}

#[test]
fn closed_loop_at_constant_body_rate_holds_attitude_without_lock() {
    let run = run_closed_loop(
        |t| ForceInput {
            phi_b_rad: OMEGA_B * t,
            omega_b_rad_per_s: OMEGA_B,
            ..ForceInput::default()
        },
        30.0,
        -OMEGA_B,
    );
    let (t, x) = run.last().unwrap();
    let alpha = OMEGA_B * t + x[0];
    assert_digits("2.875", x[2].to_degrees(), 0.0);
    assert_digits("0.02876", alpha.to_degrees(), 0.0);
    let p = ForceParams::default();
    assert_rel(p.c_theta_n_m_s_per_rad * OMEGA_B / p.k_p_n_m_per_rad, x[2], 1e-6);
    assert!(run.iter().all(|(_, x)| x[2].abs() < replay::force::LOCK_FLAG_RAD));
}

#[test]
fn energy_is_conserved_without_friction_control_and_input() {
    let p = ForceParams {
        c_theta_n_m_s_per_rad: 0.0,
        c_beta_n_m_s_per_rad: 0.0,
        controller: Controller::Open,
        ..ForceParams::default()
    };
    let model = Force::new(p);
    let sys = DrivenForce {
        model: &model,
        input: |_| ForceInput::default(),
    };
    let drift = |rtol: f64| {
        let mut s = Stepper::new(Integrator::Dopri5 {
            rtol,
            atol: rtol * 1e-2,
        })
        .unwrap();
        // a violent start: beta swings through +-35 deg, so the cos/sin terms all matter
        let mut x = [0.0, 0.5, 0.3, 1.0];
        let e0 = model.energy(&x, 0.0);
        s.advance(&sys, 0.0, 5.0, &mut x, &mut |_| {}).unwrap();
        ((model.energy(&x, 0.0) - e0) / e0).abs()
    };
    let (d10, d12) = (drift(1e-10), drift(1e-12));
    // MODEL.md: 8e-11 with DOP853 at rtol 1e-11. Dormand-Prince 5(4): the drift follows the
    // tolerance, about 1e-10 at rtol 1e-12.
    assert!(d12 < 2e-10, "relative energy drift {d12:e} at rtol 1e-12");
    assert!(
        d12 < d10 / 30.0,
        "drift shrinks with the tolerance: {d10:e} -> {d12:e}"
    );
}
