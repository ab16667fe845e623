//! Model C (the two-axis platform, MODEL.md 4) against the checks of 4.10 and the nonlinear
//! reference runs of 4.9: energy, the exact reduction to Model A, nonlinear versus linear at
//! small amplitude, the combined pitch and vertical run, and Lagrange's statics.
//!
//! Tolerances: a number MODEL.md prints to d digits is met to one unit in its last digit
//! (`assert_digits(.., 0.5)`): the reference is rounded (half a unit) and our integration
//! (Dopri5 at the reference's rtol 1e-10, exact sine inputs) differs from its DOP853 run by
//! far less than the other half unit.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use std::f64::consts::PI;

use common::platform::{reduction, reduction_with, sines, times};
use common::*;
use replay::base_motion::{BaseMotion, BaseSegment, PHI0, PSI0, Z0};
use replay::integrate::Integrator;
use replay::params::{FrictionModel, VerticalSensor};
use replay::platform::PlatformParams;
use replay::platform::model::{self, N, Platform, RATES};

const TIGHT: Integrator = Integrator::Dopri5 {
    rtol: 1e-12,
    atol: 1e-14,
};
const REF: Integrator = Integrator::Dopri5 {
    rtol: 1e-10,
    atol: 1e-12,
};

/// The "general" set of 4.10 check 1 (every term exercised).
fn general() -> PlatformParams {
    PlatformParams {
        e_m: 0.03,
        e_o_m: 0.01,
        gamma0_rad: 0.3,
        h0_m: 0.2,
        c_u_m: 0.05,
        ..PlatformParams::default()
    }
}

fn conservative(p: PlatformParams) -> PlatformParams {
    PlatformParams {
        b_z_n_s_per_m: 0.0,
        b_o_n_m_s_per_rad: 0.0,
        b_i_n_m_s_per_rad: 0.0,
        b_delta_n_m_s_per_rad: 0.0,
        k_c_n_m_per_rad: 0.0,
        k_k_n_m_per_rad: 0.0,
        ..p
    }
}

fn energy_drift(p: PlatformParams, base_u: [f64; 3]) -> f64 {
    let model = Platform::new(&conservative(p)).unwrap();
    let base = BaseMotion {
        u: base_u,
        ..BaseMotion::default()
    };
    let mut x0 = [0.0; N];
    x0[..5].copy_from_slice(&[0.02, 0.05, -0.04, 0.3, -0.2]);
    x0[RATES..RATES + 5].copy_from_slice(&[0.1, 0.3, -0.2, 2.0, 1.5]);
    let run = model::simulate_driven(&model, TIGHT, &times(10.0, 1000.0), |_| base, x0).unwrap();
    let e: Vec<f64> = run.states.iter().map(|x| model.energy(x, &base)).collect();
    let e_rest = model.energy(&[0.0; N], &base);
    let (lo, hi) = e
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
    let drift = (hi - lo) / (e[0] - e_rest).abs();
    eprintln!("energy drift {drift:e}");
    drift
}

#[test]
fn check1_energy_is_conserved_for_both_parameter_sets() {
    assert!(energy_drift(PlatformParams::default(), [0.0; 3]) < 1e-9);
    assert!(energy_drift(general(), [0.01, 0.05, -0.03]) < 1e-9);
}

#[test]
fn equilibrium_with_the_base_level_is_at_rest() {
    for p in [PlatformParams::default(), general()] {
        let model = Platform::new(&p).unwrap();
        let mut dx = [1.0; N];
        model.rhs(0.0, &[0.0; N], &BaseMotion::default(), &mut dx);
        assert!(dx.iter().all(|v| v.abs() < 1e-12), "{dx:?}");
    }
}

#[test]
fn a_static_base_tilt_settles_the_sensors_at_the_apparent_vertical() {
    // No feedback, gyros locked: the bed settles at the base's tilt (e = e_O = 0), and the
    // pendulums at the specific force's direction g Z in bed axes (4.6 statics):
    // ε_r = −ϕ_b, tan ε_p = −tan θ_b / cos ϕ_b.
    let p = PlatformParams {
        k_c_n_m_per_rad: 0.0,
        k_k_n_m_per_rad: 0.0,
        ..PlatformParams::default()
    };
    let model = Platform::new(&p)
        .unwrap()
        .with_locked([false, false, false, true, true]);
    let (phi0, psi0) = (0.2, -0.1);
    let base = BaseMotion {
        u: [0.0, phi0, psi0],
        ..BaseMotion::default()
    };
    let run = model::simulate_driven(&model, TIGHT, &[0.0, 40.0], |_| base, [0.0; N]).unwrap();
    let x = run.states[1];
    let [theta, phi, ..] = run.outputs[1];
    assert!(
        (theta - phi0).abs() < 1e-9 && (phi - psi0).abs() < 1e-9,
        "{theta} {phi}"
    );
    assert!((x[model::EPS_R] + phi).abs() < 1e-9, "{x:?}");
    let eps_p = -(theta.tan() / phi.cos()).atan();
    assert!((x[model::EPS_P] - eps_p).abs() < 1e-9, "{x:?}");
}

#[test]
fn the_jacobian_has_the_vertical_entries_of_4_8() {
    let p = PlatformParams::default();
    let (a, b0, _b1, b2) = model::jacobian(&p).unwrap();
    let ra = RATES + model::Q_A;
    assert_rel(-p.k_aa() / p.m_aa(), a[ra][model::Q_A], 1e-8);
    assert_rel(-p.g_aa() / p.m_aa(), a[ra][ra], 1e-8);
    assert_rel(-50.05 / 17.395, b2[ra][Z0], 1e-8);
    assert_rel(-0.1225 / 17.395, b2[ra][PHI0], 1e-8);
    // K_oo = k_O, E0 εp φ0 = m_p g l_p; the sensors' rows.
    assert!(b0[ra][PHI0].abs() < 1e-9);
}

#[test]
fn check2_pitch_and_roll_reduce_exactly_to_model_a() {
    for pitch in [true, false] {
        for (f, t_ref, q2_ref) in [
            (2.0, "0.013235", "2.099"),
            (5.0, "0.012835", "0.962"),
            (9.0, "0.016454", "0.705"),
        ] {
            let (rel, t_amp, b_amp) = reduction(pitch, f);
            eprintln!("pitch={pitch} f={f}: rel dev {rel:?}, |T| {t_amp}, q2 {b_amp} deg");
            assert!(rel.iter().all(|&r| r < 1e-8), "{rel:?}");
            // Started as the reference was, the amplitudes round to MODEL.md's printed digits.
            assert_digits(t_ref, t_amp, 0.0);
            assert_digits(q2_ref, b_amp, 0.0);
        }
    }
}

#[test]
fn check2_holds_with_model_a_s_per_axis_options() {
    // Derivative gains on both laws with the ideal vertical; smooth precession friction
    // (adaptive); Karnopp stick/slip at Model A's recommended fixed step (2.4.2).
    let gains = PlatformParams {
        sensor: VerticalSensor::Ideal,
        k_cd_n_m_s_per_rad: 2.0,
        k_kd_n_m_s_per_rad: 1.0,
        ..PlatformParams::default()
    };
    let smooth = PlatformParams {
        friction: FrictionModel::Smooth,
        b_delta_prime_n_m_s_per_rad: 0.01,
        ..PlatformParams::default()
    };
    let karnopp = PlatformParams {
        friction: FrictionModel::Karnopp,
        ..PlatformParams::default()
    };
    let rk4 = Integrator::Rk4 { dt_s: 1e-4 };
    for pitch in [true, false] {
        for (what, p, integrator, t_end, tol) in [
            ("gains", &gains, TIGHT, 4.0, 1e-8),
            ("smooth", &smooth, TIGHT, 4.0, 1e-8),
            ("karnopp", &karnopp, rk4, 2.0, 1e-8),
        ] {
            let (rel, ..) = reduction_with(pitch, 5.0, p, integrator, t_end);
            eprintln!("{what} pitch={pitch}: rel dev {rel:?}");
            assert!(rel.iter().all(|&r| r < tol), "{what}: {rel:?}");
        }
    }
}

#[test]
fn karnopp_stiction_that_never_breaks_away_holds_the_floats() {
    // Stiction far above any precession torque: from β = β' = 0 the floats stay held in the
    // stick band (β'' = 0 by the holding torque), so the platform is the one with both floats
    // locked (no friction), output for output.
    let sticky = PlatformParams {
        friction: FrictionModel::Karnopp,
        m_c_n_m: 50.0,
        m_s_n_m: 100.0,
        ..PlatformParams::default()
    };
    let caged = Platform::new(&PlatformParams::default())
        .unwrap()
        .with_locked([false, false, false, true, true]);
    let parts = [(PHI0, 0.02, 3.0), (PSI0, -0.015, 4.0), (Z0, 0.004, 2.0)];
    let t = times(3.0, 1000.0);
    let held = model::simulate_driven(
        &Platform::new(&sticky).unwrap(),
        TIGHT,
        &t,
        sines(&parts),
        [0.0; N],
    )
    .unwrap();
    let locked = model::simulate_driven(&caged, TIGHT, &t, sines(&parts), [0.0; N]).unwrap();
    for k in 0..model::OUTPUTS {
        let peak = locked.outputs.iter().fold(0.0f64, |m, o| m.max(o[k].abs()));
        let dev = held
            .outputs
            .iter()
            .zip(&locked.outputs)
            .fold(0.0f64, |m, (x, y)| m.max((x[k] - y[k]).abs()));
        assert!(dev <= 1e-10 * peak.max(1e-300), "output {k}: {dev:e} of {peak:e}");
    }
}

#[test]
fn sampled_segments_reproduce_the_exact_input() {
    // A base motion that is one cubic per input over the whole run: every segment carries it
    // exactly (its Taylor coefficients about the segment's start), so the segment path of
    // `simulate` must agree with the exact input to the integrator's tolerance.
    let a = [
        [0.0, 0.002, -0.001, 0.0004],
        [0.0, 0.01, -0.004, 0.001],
        [0.0, -0.008, 0.005, -0.0012],
    ];
    let cubic = |t: f64| {
        let mut b = BaseMotion::default();
        for (k, &[_, a1, a2, a3]) in a.iter().enumerate() {
            b.u[k] = t * (a1 + t * (a2 + t * a3));
            b.du[k] = a1 + t * (2.0 * a2 + 3.0 * t * a3);
            b.ddu[k] = 2.0 * a2 + 6.0 * t * a3;
        }
        b
    };
    let t = times(3.0, 1000.0);
    let segments: Vec<BaseSegment> = t
        .windows(2)
        .map(|s| {
            let mut seg = BaseSegment::at_rest(s[0], s[1], [0.0; 3]);
            let b = cubic(s[0]);
            for (k, ak) in a.iter().enumerate() {
                seg.c[k] = [b.u[k], b.du[k], b.ddu[k] / 2.0, ak[3]];
            }
            seg
        })
        .collect();
    let p = PlatformParams::default();
    let seg_run = model::simulate(&p, REF, &segments, [0.0; N]).unwrap();
    let exact = model::simulate_driven(&Platform::new(&p).unwrap(), REF, &t, cubic, [0.0; N]).unwrap();
    assert_eq!(seg_run.outputs.len(), t.len());
    for k in 0..3 {
        let peak = exact.outputs.iter().fold(0.0f64, |m, o| m.max(o[k].abs()));
        let dev = seg_run
            .outputs
            .iter()
            .zip(&exact.outputs)
            .fold(0.0f64, |m, (x, y)| m.max((x[k] - y[k]).abs()));
        eprintln!("output {k}: segments vs exact {:e} relative", dev / peak);
        assert!(dev / peak < 1e-9, "output {k}: {}", dev / peak);
    }
}

/// Single-sided DFT amplitude 2/N |Σ y e^(−2πift)|, the mean and the peak |y − mean| over
/// the samples with t in [12, 16).
struct Window {
    t: Vec<f64>,
    y: Vec<f64>,
}

impl Window {
    fn of(run: &model::PlatformRun, k: usize, scale: f64) -> Self {
        let (mut t, mut y) = (vec![], vec![]);
        for (ti, o) in run.t_s.iter().zip(&run.outputs) {
            if *ti >= 12.0 - 1e-9 && *ti < 16.0 - 1e-9 {
                t.push(*ti);
                y.push(o[k] * scale);
            }
        }
        assert_eq!(t.len(), 4000);
        Self { t, y }
    }
    fn amp(&self, f: f64) -> f64 {
        let (mut re, mut im) = (0.0, 0.0);
        for (t, y) in self.t.iter().zip(&self.y) {
            re += y * (2.0 * PI * f * t).cos();
            im -= y * (2.0 * PI * f * t).sin();
        }
        2.0 / self.y.len() as f64 * re.hypot(im)
    }
    fn mean(&self) -> f64 {
        self.y.iter().sum::<f64>() / self.y.len() as f64
    }
    fn peak(&self) -> f64 {
        let m = self.mean();
        self.y.iter().fold(0.0, |a, v| a.max((v - m).abs()))
    }
}

fn run_4_9(p: &PlatformParams, parts: &[(usize, f64, f64)]) -> model::PlatformRun {
    let model = Platform::new(p).unwrap();
    model::simulate_driven(&model, REF, &times(16.0, 1000.0), sines(parts), [0.0; N]).unwrap()
}

const DEG: f64 = 180.0 / PI;

#[test]
fn check4_pitch_alone_at_small_amplitude() {
    let run = run_4_9(&PlatformParams::default(), &[(PHI0, 1f64.to_radians(), 5.0)]);
    let theta = Window::of(&run, 0, DEG);
    let phi = Window::of(&run, 1, DEG);
    eprintln!("theta_b {} deg, phi_b {:e} deg", theta.amp(5.0), phi.amp(5.0));
    assert_digits("0.0128315", theta.amp(5.0), 0.5);
    assert_digits("1.6760e-5", phi.amp(5.0), 0.5);
}

#[test]
fn combined_pitch_and_vertical_run_of_4_9() {
    let parts = [(PHI0, 1f64.to_radians(), 5.0), (Z0, 0.005, 2.0)];
    let run = run_4_9(&PlatformParams::default(), &parts);
    let theta = Window::of(&run, 0, DEG);
    let phi = Window::of(&run, 1, DEG);
    let z = Window::of(&run, 2, 1e3);
    let beta = Window::of(&run, 3, DEG);
    let got = [
        ("θ_b 5 Hz", "0.012831", theta.amp(5.0)),
        ("θ_b 2 Hz", "2.853e-5", theta.amp(2.0)),
        ("θ_b 3 Hz", "1.0656e-3", theta.amp(3.0)),
        ("θ_b 4 Hz", "6.196e-4", theta.amp(4.0)),
        ("θ_b 7 Hz", "5.073e-4", theta.amp(7.0)),
        ("θ_b 1 Hz", "1.494e-4", theta.amp(1.0)),
        ("θ_b peak", "0.014083", theta.peak()),
        ("θ_b mean", "1.17e-5", theta.mean()),
        ("ϕ_b 5 Hz", "1.6746e-5", phi.amp(5.0)),
        ("ϕ_b peak", "3.835e-5", phi.peak()),
        ("z_b 2 Hz", "6.0323", z.amp(2.0)),
        ("z_b 5 Hz", "0.04432", z.amp(5.0)),
        ("z_b peak", "6.0783", z.peak()),
        ("z_b mean", "-0.0251", z.mean()),
        ("β_x 5 Hz", "0.96167", beta.amp(5.0)),
    ];
    for (what, r, v) in got {
        eprintln!("{what}: {v:e} (MODEL.md {r})");
    }
    for (_, r, v) in got {
        assert_digits(r, v, 0.5);
    }
}

#[test]
fn combined_run_with_inclined_arms() {
    let p = PlatformParams {
        gamma0_rad: 15f64.to_radians(),
        ..PlatformParams::default()
    };
    let parts = [(PHI0, 1f64.to_radians(), 5.0), (Z0, 0.005, 2.0)];
    let run = run_4_9(&p, &parts);
    let theta = Window::of(&run, 0, DEG);
    let phi = Window::of(&run, 1, DEG);
    let beta = Window::of(&run, 3, DEG);
    let got = [
        ("θ_b 2 Hz", "0.044334", theta.amp(2.0)),
        ("β_x mean", "0.151", beta.mean()),
        ("θ_b 5 Hz", "0.012880", theta.amp(5.0)),
        ("θ_b mean", "-0.02196", theta.mean()),
        ("θ_b peak", "0.05655", theta.peak()),
        ("ϕ_b 2 Hz", "2.186e-4", phi.amp(2.0)),
    ];
    for (what, r, v) in got {
        eprintln!("{what}: {v:e} (MODEL.md {r})");
    }
    for (_, r, v) in got {
        assert_digits(r, v, 0.5);
    }
}
