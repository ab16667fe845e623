#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Feedback tuning and the stability map against independent answers: the nonlinear model's
//! sine response, MODEL.md's stability rule, the Routh table and the closed-form k_p,max.

use replay::integrate::Integrator;
use replay::linear;
use replay::params::{ForceParams, TandemParams, VerticalSensor};
use replay::tune::{self, Constraints, Gain, Objective, Plant};

fn constraints(sigma_min: f64, n: usize) -> Constraints {
    Constraints {
        sigma_min,
        max_static_precession_rad: None,
        tilt_rad: 0.0,
        bounds: vec![(0.1, 1000.0); n],
    }
}

#[test]
fn tuned_gains_are_stable_beat_the_defaults_and_the_nonlinear_model_confirms_them() {
    let plant = Plant::Tandem(TandemParams::default());
    let objective = Objective::BandMean {
        lo_hz: 5.0,
        hi_hz: 9.0,
    };
    let c = constraints(1.0, 2);
    let t = tune::tune(&plant, &[Gain::Kc, Gain::Kk], &objective, &c).unwrap();
    assert!(t.before.feasible() && t.after.feasible(), "{t:?}");
    assert!(t.after.max_re < -1.0, "margin kept: {}", t.after.max_re);
    assert!(
        t.after.objective < 0.99 * t.before.objective,
        "{} vs {}",
        t.after.objective,
        t.before.objective
    );
    let Plant::Tandem(p) = &t.plant else { panic!() };
    // The optimum is where it must be. Nelder-Mead is a local search from the defaults
    // (k_c 62.8, k_k 15.7): it ends on the margin (the slowest pole at -sigma_min), with no
    // point of a fine grid around it (41 x 41, +-10 % in each gain) better by more than
    // 2e-5 relative (measured: 5e-6; the simplex stops at sd 1e-12 of its costs, and the
    // margin is met only to the penalty's resolution).
    let value = |kc: f64, kk: f64| {
        let q = Plant::Tandem(TandemParams {
            k_c_n_m_per_rad: kc,
            k_k_n_m_per_rad: kk,
            ..p.clone()
        });
        let e = tune::evaluate(&q, &objective, &c);
        if e.feasible() { e.objective } else { f64::INFINITY }
    };
    let grid = |lo: f64, hi: f64, n: usize| {
        (0..n)
            .map(move |i| lo * (hi / lo).powf(i as f64 / (n - 1) as f64))
            .collect::<Vec<_>>()
    };
    assert!(
        (t.after.max_re + 1.0).abs() < 1e-6,
        "on the margin: {}",
        t.after.max_re
    );
    let (kc, kk) = (p.k_c_n_m_per_rad, p.k_k_n_m_per_rad);
    let best_near = grid(0.9 * kc, 1.1 * kc, 41)
        .iter()
        .flat_map(|&x| grid(0.9 * kk, 1.1 * kk, 41).into_iter().map(move |y| value(x, y)))
        .fold(f64::INFINITY, f64::min);
    assert!(
        t.after.objective <= best_near * (1.0 + 2e-5),
        "tuned {} vs {best_near} near it",
        t.after.objective
    );
    // The gains moved the way the margin allows: much more compensation (k_c doubles), a
    // little less correction; both inside the bounds.
    assert!(kc > 2.0 * 62.8 && kc < 1000.0, "k_c {kc}");
    assert!(kk < 15.7 && kk > 0.1, "k_k {kk}");
    // Against a brute-force grid over the whole box (80 x 80, log-spaced 0.1..1000): within
    // 1 %. The grid's best lies in another basin (k_c 61, k_k 77, 0.6 % lower) that a local
    // search from the defaults does not reach.
    let coarse = grid(0.1, 1000.0, 80);
    let best_coarse = coarse
        .iter()
        .flat_map(|&kc| coarse.iter().map(move |&kk| value(kc, kk)))
        .fold(f64::INFINITY, f64::min);
    assert!(
        t.after.objective <= 1.01 * best_coarse,
        "tuned {} vs the grid's best {best_coarse}",
        t.after.objective
    );
    // The nonlinear simulation (1 deg sines, fit over the last 3 s of 20 s) confirms |T|.
    for f in [5.0, 7.0, 9.0] {
        let dopri = Integrator::Dopri5 {
            rtol: 1e-9,
            atol: 1e-12,
        };
        let (ratio, _, _, _) = replay::scenario::tandem_sine(p, f, 1.0, dopri, 20.0).unwrap();
        let predicted = plant_t(&t.plant, f);
        assert!(
            (ratio / predicted - 1.0).abs() < 1e-3,
            "{f} Hz: simulated {ratio} vs predicted {predicted}"
        );
    }
}

fn plant_t(p: &Plant, f: f64) -> f64 {
    p.transmissibility(f).unwrap().norm()
}

#[test]
fn a_gyro_lock_margin_is_kept() {
    let plant = Plant::Tandem(TandemParams::default());
    let free = plant.static_precession(5f64.to_radians()).unwrap().abs();
    let mut c = constraints(0.5, 2);
    c.tilt_rad = 5f64.to_radians();
    c.max_static_precession_rad = Some(0.8 * free);
    let objective = Objective::BandMean {
        lo_hz: 5.0,
        hi_hz: 9.0,
    };
    let t = tune::tune(&plant, &[Gain::Kc, Gain::Kk], &objective, &c).unwrap();
    let q = t.after.static_precession_rad.unwrap().abs();
    assert!(!t.before.feasible(), "the defaults break the tighter limit");
    assert!(
        t.after.feasible() && q <= 0.8 * free * (1.0 + 1e-9),
        "{q} vs {}",
        0.8 * free
    );
}

#[test]
fn the_map_boundary_agrees_with_routh_and_the_stability_rule_on_both_sides() {
    let p = TandemParams {
        sensor: VerticalSensor::Ideal,
        ..TandemParams::default()
    };
    let plant = Plant::Tandem(p.clone());
    let (_, rhs) = linear::tandem_stability_rule(&p);
    let xs: Vec<f64> = (1..=60).map(|i| i as f64 * 5.0).collect();
    let ys: Vec<f64> = (1..=60).map(|i| i as f64 * 2.0).collect();
    let cells = tune::map(&plant, Gain::Kc, &xs, Gain::Kk, &ys, &Objective::Settling).unwrap();
    let (mut stable, mut unstable) = (0, 0);
    for c in &cells {
        assert_eq!(
            c.stable,
            c.routh_sign_changes == 0,
            "Routh disagrees at kc {} kk {}",
            c.x,
            c.y
        );
        let lhs = (c.x + c.y) / (2.0 * p.h_n_m_s);
        let margin = (rhs - lhs) / rhs;
        if margin > 0.01 {
            assert!(
                c.stable,
                "rule holds by {margin} but unstable at kc {} kk {}",
                c.x, c.y
            );
            stable += 1;
        } else if margin < -0.01 {
            assert!(
                !c.stable,
                "rule broken by {margin} but stable at kc {} kk {}",
                c.x, c.y
            );
            unstable += 1;
        }
    }
    assert!(
        stable > 500 && unstable > 500,
        "both sides tested: {stable} stable, {unstable} unstable"
    );
}

#[test]
fn the_force_boundary_is_at_kp_max() {
    let p = ForceParams::default();
    assert_eq!(p.k_d_n_m_s_per_rad, 0.2);
    let (kp_max, _) = linear::force_kp_max(&p);
    let plant = Plant::Force(p);
    let found = tune::boundary(&plant, Gain::Kp, 1.0, 40.0, 1e-6).unwrap();
    assert!(
        (found - kp_max).abs() < 1e-3,
        "bisection {found} vs closed form {kp_max}"
    );
    assert!(
        (found - 16.30).abs() < 5e-3,
        "MODEL.md's 16.30 to its last digit: {found}"
    );
    // The map's boundary brackets it: stable cells below, unstable above, on the k_d = 0.2 row.
    let xs: Vec<f64> = (0..200).map(|i| 10.0 + i as f64 * 0.05).collect();
    let cells = tune::map(&plant, Gain::Kp, &xs, Gain::Kd, &[0.2], &Objective::Settling).unwrap();
    for c in &cells {
        assert_eq!(c.stable, c.x < kp_max, "kp {}", c.x);
        assert_eq!(c.stable, c.routh_sign_changes == 0);
    }
}

#[test]
fn the_objective_uses_the_same_transmissibility_as_the_state_space() {
    // The closed form the objective evaluates equals the state-space response it stands for.
    let plant = Plant::Tandem(TandemParams::default());
    let Plant::Tandem(p) = &plant else { panic!() };
    for f in [0.5, 2.0, 5.0, 9.0, 18.0, 40.0] {
        let ss = plant.transmissibility(f).unwrap();
        let cf = linear::tandem_transmissibility(p, f);
        assert!((ss - cf).norm() < 1e-9 * cf.norm(), "{f} Hz: {ss} vs {cf}");
    }
}

#[test]
fn gains_of_the_other_model_are_refused_by_name() {
    let plant = Plant::Tandem(TandemParams::default());
    let err = tune::tune(&plant, &[Gain::Kp], &Objective::Settling, &constraints(0.5, 1)).unwrap_err();
    assert!(
        err.to_string().contains("kp is a gain of the force model"),
        "{err}"
    );
}

#[test]
fn hurwitz_determinants_are_positive_exactly_when_stable() {
    // (s + 1)(s + 2)(s + 3) = s^3 + 6 s^2 + 11 s + 6: H = 6, 6*11 - 6 = 60, 60 * 6 = 360.
    let p = linear::Poly::from_high(&[1.0, 6.0, 11.0, 6.0]);
    let h = linear::hurwitz_determinants(&p);
    assert_eq!(h.len(), 3);
    for (got, want) in h.iter().zip([6.0, 60.0, 360.0]) {
        assert!((got - want).abs() < 1e-9 * want, "{got} vs {want}");
    }
    // (s - 1)(s^2 + s + 1) = s^3 - 1: not all positive.
    let h = linear::hurwitz_determinants(&linear::Poly::from_high(&[1.0, 0.0, 0.0, -1.0]));
    assert!(h.iter().any(|&d| d <= 0.0));
}
