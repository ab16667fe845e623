//! Model C's air-spring gimbals (MODEL.md 4.5 with 2.6): pneumatic springs and the pressure
//! servo (A4) per axis, against Model A's (the exact reduction of 4.10 check 2), the energy
//! with the isothermal gas's, the linear model at small amplitude, and bad parameters.
//!
//! Tolerances: the reduction as `model_c`'s check 2 (1e-8 of each series' peak: both sides
//! integrate the same equations at rtol 1e-12); the energy as 4.10 check 1 (< 1e-9);
//! nonlinear against linear as 4.10 check 4 (< 1e-3 at 1°) where the linearization is exact,
//! and the servo's |T| to the digits MODEL.md 2.9 prints.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use std::f64::consts::PI;

use common::platform::{TIGHT, reduction_with, sines, times};
use common::*;
use replay::base_motion::{BaseMotion, PHI0, PSI0};
use replay::integrate::Integrator;
use replay::params::{ParamFile, SpringModel};
use replay::platform::PlatformParams;
use replay::platform::linear::{self, BED_PITCH, BED_ROLL, SecondOrder, Variant};
use replay::platform::model::{self, AIR_INNER, AIR_OUTER, N, Platform, RATES};

/// The reduction's integrator for the air states: the pressures (3e5 Pa) swing by about 2e3
/// Pa, so rtol 1e-12 of the pressure would be 1e-10 of its swing per step and the series
/// agree to 1.2e-8 of the swing; at 1e-13 the deviations shrink tenfold (integration error,
/// not a difference of the models).
const AIR_TIGHT: Integrator = Integrator::Dopri5 {
    rtol: 1e-13,
    atol: 1e-15,
};

const REF: Integrator = Integrator::Dopri5 {
    rtol: 1e-10,
    atol: 1e-12,
};

fn with_springs(outer: SpringModel, inner: SpringModel) -> PlatformParams {
    PlatformParams {
        spring_outer: outer,
        spring_inner: inner,
        ..PlatformParams::default()
    }
}

#[test]
fn pneumatic_and_servo_gimbals_reduce_exactly_to_model_a_s() {
    use SpringModel::{Linear, Pneumatic, Servo};
    for spring in [Pneumatic, Servo] {
        let pitch_only = with_springs(spring, Linear);
        let roll_only = with_springs(Linear, spring);
        for (pitch, p, f) in [
            (true, &pitch_only, 2.0),
            (true, &pitch_only, 5.0),
            (true, &pitch_only, 9.0),
            (false, &roll_only, 5.0),
        ] {
            let (rel, t_amp, _) = reduction_with(pitch, f, p, AIR_TIGHT, 12.0);
            eprintln!("{spring:?} pitch={pitch} f={f}: rel dev {rel:?}, |T| {t_amp}");
            assert!(rel.iter().all(|&r| r < 1e-8), "{spring:?} {f} Hz: {rel:?}");
            assert!(rel[3] > 0.0 || spring == Linear);
            if spring == Servo && pitch && f != 2.0 {
                // MODEL.md 2.9, pneumatic checks: the (A4) model with τ_v = 0.026 s gives
                // |T| = 0.0115 / 0.0181 at 5 / 9 Hz.
                assert_digits(if f == 5.0 { "0.0115" } else { "0.0181" }, t_amp, 0.0);
            }
        }
    }
}

/// 4.10 check 1's initial state with the pressures of springs filled at q = 0.
fn check1_state(model: &Platform) -> [f64; N] {
    let mut x0 = [0.0; N];
    x0[..5].copy_from_slice(&[0.02, 0.05, -0.04, 0.3, -0.2]);
    x0[RATES..RATES + 5].copy_from_slice(&[0.1, 0.3, -0.2, 2.0, 1.5]);
    model.with_air_filled(x0)
}

fn closed_valve_energy_drift(p: PlatformParams, base_u: [f64; 3]) -> f64 {
    let p = PlatformParams {
        spring_outer: SpringModel::Pneumatic,
        spring_inner: SpringModel::Pneumatic,
        c_max_m3_per_s_pa: 0.0,
        b_z_n_s_per_m: 0.0,
        b_o_n_m_s_per_rad: 0.0,
        b_i_n_m_s_per_rad: 0.0,
        b_delta_n_m_s_per_rad: 0.0,
        k_c_n_m_per_rad: 0.0,
        k_k_n_m_per_rad: 0.0,
        ..p
    };
    let model = Platform::new(&p).unwrap();
    let base = BaseMotion {
        u: base_u,
        ..BaseMotion::default()
    };
    let x0 = check1_state(&model);
    let run = model::simulate_driven(&model, TIGHT, &times(10.0, 1000.0), |_| base, x0).unwrap();
    let e: Vec<f64> = run.states.iter().map(|x| model.energy(x, &base)).collect();
    let e_rest = model.energy(&model.with_air_filled([0.0; N]), &base);
    let (lo, hi) = e
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
    // The springs moved the air: the pressures left p0 by more than the integration error.
    let swing = run
        .states
        .iter()
        .fold(0.0f64, |m, x| m.max((x[AIR_OUTER] - p.p0_pa).abs()));
    assert!(swing > 1e3, "{swing}");
    let drift = (hi - lo) / (e[0] - e_rest).abs();
    eprintln!("closed-valve energy drift {drift:e} (pressure swing {swing:.0} Pa)");
    drift
}

#[test]
fn with_closed_valves_the_energy_with_the_gas_s_is_conserved() {
    assert!(closed_valve_energy_drift(PlatformParams::default(), [0.0; 3]) < 1e-9);
    // 4.10 check 1's general set, with springs whose area grows with the stroke (S' > 0).
    let general = PlatformParams {
        e_m: 0.03,
        e_o_m: 0.01,
        gamma0_rad: 0.3,
        h0_m: 0.2,
        c_u_m: 0.05,
        s_prime_m: 0.004,
        ..PlatformParams::default()
    };
    assert!(closed_valve_energy_drift(general, [0.01, 0.05, -0.03]) < 1e-9);
}

/// The DFT amplitude of output `k` over the last 4 s of a run at 1 kHz.
fn amplitude(run: &model::PlatformRun, k: usize, f: f64) -> f64 {
    let (mut re, mut im, mut n) = (0.0, 0.0, 0);
    let t_end = run.t_s[run.t_s.len() - 1];
    for (t, o) in run.t_s.iter().zip(&run.outputs) {
        if *t >= t_end - 4.0 - 1e-9 && *t < t_end - 1e-9 {
            re += o[k] * (2.0 * PI * f * t).cos();
            im -= o[k] * (2.0 * PI * f * t).sin();
            n += 1;
        }
    }
    assert_eq!(n, 4000);
    2.0 / n as f64 * re.hypot(im)
}

/// (nonlinear, linear) |T| of the direct path of the axis excited by 1° at 5 Hz, the
/// nonlinear one over 32-36 s (the closed valves' slowest pair, −0.48 ± 3.1j, has decayed to
/// 2e-7 by then).
fn small_amplitude(p: &PlatformParams, pitch: bool) -> (f64, f64) {
    let (input, output) = if pitch {
        (PHI0, BED_PITCH)
    } else {
        (PSI0, BED_ROLL)
    };
    let amp = 1f64.to_radians();
    let model = Platform::new(p).unwrap();
    let x0 = model.with_air_filled([0.0; N]);
    let parts = [(input, amp, 5.0)];
    let run = model::simulate_driven(&model, REF, &times(36.0, 1000.0), sines(&parts), x0).unwrap();
    let nonlinear = amplitude(&run, output, 5.0) / amp;
    let t = SecondOrder::new(p, Variant::Full)
        .unwrap()
        .transfer(linear::s_of(5.0))
        .unwrap();
    (nonlinear, t[(output, input)].norm())
}

#[test]
fn nonlinear_matches_the_linear_model_at_small_amplitude() {
    use SpringModel::{Linear, Pneumatic, Servo};
    // Closed valves hold the air masses, so no compensation reaches the gimbals and the
    // precession has no restoring torque (a pole at 0); a centring stiffness k_δ gives it one.
    let closed = PlatformParams {
        c_max_m3_per_s_pa: 0.0,
        k_delta_n_m_per_rad: 5.0,
        ..with_springs(Pneumatic, Pneumatic)
    };
    for (what, p, pitch, tol) in [
        ("closed valves, pitch", &closed, true, 1e-3),
        ("closed valves, roll", &closed, false, 1e-3),
        ("servo, pitch", &with_springs(Servo, Linear), true, 1e-3),
        ("servo, roll", &with_springs(Linear, Servo), false, 1e-3),
    ] {
        let (nl, lin) = small_amplitude(p, pitch);
        eprintln!("{what}: nonlinear {nl:.7} linear {lin:.7} ({:e})", nl / lin - 1.0);
        assert!((nl / lin - 1.0).abs() < tol, "{what}: {nl} vs {lin}");
    }
    // Working valves: the (A4) model with τ_v = (τ_in + τ_out)/2 is MODEL.md 2.6's
    // approximation (the valves fill and vent at different rates), reported, not exact.
    let (nl, lin) = small_amplitude(&with_springs(Pneumatic, Linear), true);
    eprintln!(
        "pneumatic, pitch: nonlinear {nl:.7} linear {lin:.7} ({:e})",
        nl / lin - 1.0
    );
    assert!((nl / lin - 1.0).abs() < 0.1, "{nl} vs {lin}");
}

#[test]
fn servo_states_in_the_first_order_form_match_the_derivative_form() {
    // The appended (A4) states: the proper realization and the derivative form agree (4.10
    // check 5's identity, which needs the servo's dynamic stiffness in the latter).
    for p in [
        with_springs(SpringModel::Servo, SpringModel::Pneumatic),
        PlatformParams {
            sensor: replay::params::VerticalSensor::Ideal,
            ..with_springs(SpringModel::Pneumatic, SpringModel::Servo)
        },
    ] {
        let so = SecondOrder::new(&p, Variant::Full).unwrap();
        assert_eq!(so.servos.len(), 2);
        let fo = so.first_order().unwrap();
        assert_eq!(fo.a.nrows(), so.states());
        let proper = fo.proper();
        for f in [0.5, 2.0, 5.0, 9.0, 18.0] {
            let s = linear::s_of(f);
            let (a, b, c) = (
                so.transfer(s).unwrap(),
                fo.transfer(s).unwrap(),
                proper.transfer(s).unwrap(),
            );
            let scale = a.iter().fold(0.0f64, |m, v| m.max(v.norm()));
            let d = a
                .iter()
                .zip(b.iter())
                .zip(c.iter())
                .fold(0.0f64, |m, ((x, y), z)| m.max((x - y).norm()).max((x - z).norm()));
            assert!(d < 1e-11 * scale, "{f} Hz: {d:e} of {scale:e}");
        }
        assert!(linear::poles(&p).unwrap().iter().all(|l| l.re < 0.0));
    }
}

#[test]
fn the_rest_state_is_an_equilibrium_with_every_spring() {
    use SpringModel::{Linear, Pneumatic, Servo};
    for (o, i) in [(Pneumatic, Servo), (Servo, Pneumatic), (Pneumatic, Linear)] {
        let model = Platform::new(&with_springs(o, i)).unwrap();
        let x = model.with_air_filled([0.0; N]);
        assert_eq!(x[AIR_OUTER], if o == Pneumatic { 3.0e5 } else { 0.0 });
        assert_eq!(x[AIR_INNER], if i == Pneumatic { 3.0e5 } else { 0.0 });
        let mut dx = [1.0; N];
        model.rhs(0.0, &x, &BaseMotion::default(), &mut dx);
        assert!(dx.iter().all(|v| v.abs() < 1e-12), "{dx:?}");
    }
    // Filled at q = 0, a deflected spring is compressed on one side (MODEL.md 2.6's easy bug).
    let model = Platform::new(&with_springs(Pneumatic, Pneumatic)).unwrap();
    let mut x = [0.0; N];
    x[model::Q_O] = 0.1;
    let x = model.with_air_filled(x);
    let v = |l: f64| 0.5e-3 + 3.0e-3 * (l - 0.1);
    let l1 = 0.1 + 0.2 * 0.1f64.sin();
    assert_rel(3.0e5 * 0.5e-3 / v(l1), x[AIR_OUTER], 1e-14);
    assert!(x[AIR_OUTER] < 3.0e5 && x[AIR_OUTER + 1] > 3.0e5);
}

#[test]
fn bad_air_spring_values_give_a_one_line_error_naming_the_key() {
    for (text, key) in [
        ("spring_outer = \"pneumatic\"\nv0_m3 = -1e-3\n", "platform.v0_m3"),
        ("spring_inner = \"servo\"\ntau_v_s = 0\n", "platform.tau_v_s"),
        ("spring_outer = \"pneumatic\"\np0_pa = 7e5\n", "platform.p_s_pa"),
        ("spring_outer = \"pneumatic\"\nr_m = 2.0\n", "platform.r_m"),
        ("b_crit = 1.5\n", "platform.b_crit"),
    ] {
        let e = ParamFile::parse(&format!("[platform]\n{text}"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with(&format!("parameter {key}: ")), "{e}");
        assert!(!e.contains('\n'), "{e}");
    }
    let e = ParamFile::parse("[platform]\nspring_outer = \"rubber\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("rubber") && e.contains("line 2"), "{e}");
    // The gimbal stiffness is not required where the air springs replace it.
    let f = ParamFile::parse("[platform]\nspring_outer = \"pneumatic\"\nk_o_n_m_per_rad = 0\n").unwrap();
    assert_eq!(f.platform.unwrap().spring_outer, SpringModel::Pneumatic);
    assert!(ParamFile::parse("[platform]\nk_o_n_m_per_rad = 0\n").is_err());
}

#[test]
fn tune_takes_a_platform_with_air_spring_gimbals() {
    use replay::tune::{Constraints, Gain, Objective, Plant, tune};
    // The servo's torque states are in the poles and the transmission tune minimizes.
    let p = with_springs(SpringModel::Servo, SpringModel::Pneumatic);
    let plant = Plant::Platform(p.clone());
    assert_eq!(plant.poles().len(), 16);
    let objective = Objective::BandMean {
        lo_hz: 5.0,
        hi_hz: 9.0,
    };
    let constraints = Constraints {
        sigma_min: 0.5,
        max_static_precession_rad: None,
        tilt_rad: 0.0,
        bounds: vec![(1.0, 500.0), (1.0, 500.0)],
    };
    let t = tune(&plant, &[Gain::Kc, Gain::Kk], &objective, &constraints).unwrap();
    assert!(t.after.feasible(), "{:?}", t.after);
    assert!(
        t.after.objective <= t.before.objective,
        "{:?} {:?}",
        t.before,
        t.after
    );
    // The tuned gains' poles, from the tuned plant's own linear model.
    let Plant::Platform(tuned) = &t.plant else {
        panic!("not a platform")
    };
    assert!(linear::poles(tuned).unwrap().iter().all(|l| l.re < -0.5));
}
