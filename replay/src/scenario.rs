//! The papers' scenarios, run without a recording (MODEL.md 2.9 and 3.6): each returns its
//! results beside the analytic answer, and its time series for plotting or MCAP.

use serde::Serialize;

use crate::engine::{self, InitialCondition, Interpolation, ReplaySettings};
use crate::error::Result;
use crate::force::{DrivenForce, Force, ForceInput};
use crate::integrate::{Integrator, Stepper};
use crate::linear;
use crate::params::{Controller, ForceParams, FrictionModel, TandemParams};

/// The papers' body rate, 11.5 deg/s.
pub const OMEGA_B_RAD_PER_S: f64 = 11.5 * std::f64::consts::PI / 180.0;

/// Every scenario by name.
pub const NAMES: [&str; 6] = [
    "force-lock",
    "force-sine",
    "force-rate",
    "tandem-sweep",
    "tandem-tilt",
    "tandem-stiction",
];

/// One result line: what, simulated, the analytic or quasi-static answer where there is one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    pub quantity: String,
    pub unit: String,
    pub simulated: f64,
    pub analytic: Option<f64>,
}

/// A time series of named channels at common times.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Series {
    pub t_s: Vec<f64>,
    /// (field name, unit, values)
    pub channels: Vec<(String, String, Vec<f64>)>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Outcome {
    pub name: String,
    pub description: String,
    pub rows: Vec<Row>,
    #[serde(skip)]
    pub series: Series,
}

/// The base angle and the simulated frame and precession angles of a tandem scenario.
fn tandem_series(t: Vec<f64>, phi: Vec<f64>, sim: engine::TandemReplay) -> Series {
    Series {
        t_s: t,
        channels: vec![
            ("base_angle_rad".into(), "rad".into(), phi),
            ("frame_angle_rad".into(), "rad".into(), sim.frame_angle_rad),
            (
                "precession_angle_rad".into(),
                "rad".into(),
                sim.precession_angle_rad,
            ),
        ],
    }
}

fn row(quantity: &str, unit: &str, simulated: f64, analytic: Option<f64>) -> Row {
    Row {
        quantity: quantity.into(),
        unit: unit.into(),
        simulated,
        analytic,
    }
}

/// Least-squares fit of a sin(wt) + b cos(wt) + c; returns (amplitude, phase [rad]).
pub fn sine_fit(t: &[f64], y: &[f64], f_hz: f64) -> (f64, f64) {
    let w = 2.0 * std::f64::consts::PI * f_hz;
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut v = nalgebra::Vector3::<f64>::zeros();
    for (&t, &y) in t.iter().zip(y) {
        let r = nalgebra::Vector3::new((w * t).sin(), (w * t).cos(), 1.0);
        m += r * r.transpose();
        v += r * y;
    }
    match m.lu().solve(&v) {
        Some(x) => (x[0].hypot(x[1]), x[1].atan2(x[0])),
        None => (f64::NAN, f64::NAN),
    }
}

/// Runs a scenario by name (see [`NAMES`]).
pub fn run(name: &str, tandem: &TandemParams, force: &ForceParams) -> Option<Result<Outcome>> {
    Some(match name {
        "force-lock" => force_lock(force),
        "force-sine" => force_sine(force),
        "force-rate" => force_rate(force),
        "tandem-sweep" => tandem_sweep(tandem),
        "tandem-tilt" => tandem_tilt(tandem),
        "tandem-stiction" => tandem_stiction(tandem),
        _ => return None,
    })
}

fn tight() -> Integrator {
    Integrator::Dopri5 {
        rtol: 1e-11,
        atol: 1e-13,
    }
}

fn force_lock(p: &ForceParams) -> Result<Outcome> {
    let p = ForceParams {
        controller: Controller::Open,
        ..p.clone()
    };
    p.validate()?;
    let model = Force::new(p.clone());
    let input = |t: f64| ForceInput {
        phi_b_rad: OMEGA_B_RAD_PER_S * t,
        omega_b_rad_per_s: OMEGA_B_RAD_PER_S,
        ..ForceInput::default()
    };
    let sys = DrivenForce { model: &model, input };
    let mut s = Stepper::new(tight())?;
    let mut x = [0.0, -OMEGA_B_RAD_PER_S, 0.0, 0.0];
    let angles = [30.0f64, 60.0, 80.0, 85.0, 89.0];
    let mut times = [f64::NAN; 5];
    let mut series = Series::default();
    let mut beta = Vec::new();
    let mut alpha_rate = Vec::new();
    let dt = 0.01;
    for i in 0..3000 {
        let (a, b) = (i as f64 * dt, (i + 1) as f64 * dt);
        s.advance(&sys, a, b, &mut x, &mut |st| {
            for (k, ang) in angles.iter().enumerate() {
                let target = ang.to_radians();
                if times[k].is_nan() && st.at(st.t1())[2] >= target {
                    let (mut lo, mut hi) = (st.t0, st.t1());
                    for _ in 0..80 {
                        let m = 0.5 * (lo + hi);
                        if st.at(m)[2] >= target { hi = m } else { lo = m }
                    }
                    times[k] = 0.5 * (lo + hi);
                }
            }
        })?;
        series.t_s.push(b);
        beta.push(x[2]);
        alpha_rate.push(OMEGA_B_RAD_PER_S + x[1]);
    }
    let (h, ct, cb) = (p.h_n_m_s, p.c_theta_n_m_s_per_rad, p.c_beta_n_m_s_per_rad);
    let quasi =
        |b: f64| (h * b.sin() + ct * cb / h * (1.0 / b.cos() + b.tan()).ln()) / (ct * OMEGA_B_RAD_PER_S);
    let mut rows: Vec<Row> = angles
        .iter()
        .zip(times)
        .map(|(a, t)| {
            row(
                &format!("time to beta = {a} deg"),
                "s",
                t,
                Some(quasi(a.to_radians())),
            )
        })
        .collect();
    rows.push(row(
        "crude lock time H/(c_theta omega_b)",
        "s",
        f64::NAN,
        Some(h / (ct * OMEGA_B_RAD_PER_S)),
    ));
    rows.push(row("beta at 30 s", "deg", x[2].to_degrees(), Some(90.0)));
    rows.push(row(
        "platform rate in space at 30 s",
        "deg/s",
        (OMEGA_B_RAD_PER_S + x[1]).to_degrees(),
        Some(11.5),
    ));
    series
        .channels
        .push(("precession_angle_rad".into(), "rad".into(), beta));
    series
        .channels
        .push(("platform_rate_rad_per_s".into(), "rad/s".into(), alpha_rate));
    Ok(Outcome {
        name: "force-lock".into(),
        description: "force stabilizer, open loop, body at 11.5 deg/s, platform at rest in space at t = 0 \
                      (analytic column: quasi-static formula)"
            .into(),
        rows,
        series,
    })
}

fn closed_loop(
    p: &ForceParams,
    input: impl Fn(f64) -> ForceInput,
    theta_dot0: f64,
    t_end: f64,
) -> Result<(Vec<f64>, Vec<[f64; 4]>)> {
    p.validate()?;
    let model = Force::new(p.clone());
    let sys = DrivenForce { model: &model, input };
    let mut s = Stepper::new(tight())?;
    let mut x = [0.0, theta_dot0, 0.0, 0.0];
    let dt = 1e-3;
    let n = (t_end / dt).round() as usize;
    let (mut t, mut xs) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        s.advance(&sys, i as f64 * dt, (i + 1) as f64 * dt, &mut x, &mut |_| {})?;
        t.push((i + 1) as f64 * dt);
        xs.push(x);
    }
    Ok((t, xs))
}

fn force_sine(p: &ForceParams) -> Result<Outcome> {
    let p = ForceParams {
        controller: Controller::Unloading,
        ..p.clone()
    };
    let w = 2.0 * std::f64::consts::PI;
    let (t, xs) = closed_loop(
        &p,
        |t| ForceInput {
            m_d_n_m: 0.3 * (w * t).sin(),
            ..ForceInput::default()
        },
        0.0,
        20.0,
    )?;
    let from = t.iter().position(|&t| t > 14.0).unwrap_or(0);
    let alpha: Vec<f64> = xs.iter().map(|x| x[0]).collect();
    let beta: Vec<f64> = xs.iter().map(|x| x[2]).collect();
    let (a, _) = sine_fit(&t[from..], &alpha[from..], 1.0);
    let (b, _) = sine_fit(&t[from..], &beta[from..], 1.0);
    let (ha, hb) = linear::force_disturbance_response(&p, 1.0);
    Ok(Outcome {
        name: "force-sine".into(),
        description:
            "force stabilizer, K-A closed loop, disturbance 0.3 N m sin(2 pi 1 Hz t), fit over 14-20 s".into(),
        rows: vec![
            row(
                "|alpha|",
                "deg",
                a.to_degrees(),
                Some((0.3 * ha.norm()).to_degrees()),
            ),
            row(
                "|beta|",
                "deg",
                b.to_degrees(),
                Some((0.3 * hb.norm()).to_degrees()),
            ),
        ],
        series: Series {
            t_s: t,
            channels: vec![
                ("platform_angle_rad".into(), "rad".into(), alpha),
                ("precession_angle_rad".into(), "rad".into(), beta),
            ],
        },
    })
}

fn force_rate(p: &ForceParams) -> Result<Outcome> {
    let p = ForceParams {
        controller: Controller::Unloading,
        ..p.clone()
    };
    let input = |t: f64| ForceInput {
        phi_b_rad: OMEGA_B_RAD_PER_S * t,
        omega_b_rad_per_s: OMEGA_B_RAD_PER_S,
        ..ForceInput::default()
    };
    let (t, xs) = closed_loop(&p, input, -OMEGA_B_RAD_PER_S, 30.0)?;
    let alpha: Vec<f64> = t
        .iter()
        .zip(&xs)
        .map(|(t, x)| OMEGA_B_RAD_PER_S * t + x[0])
        .collect();
    let beta: Vec<f64> = xs.iter().map(|x| x[2]).collect();
    let (ct, cb, kp, h) = (
        p.c_theta_n_m_s_per_rad,
        p.c_beta_n_m_s_per_rad,
        p.k_p_n_m_per_rad,
        p.h_n_m_s,
    );
    let max_beta = beta.iter().fold(0.0f64, |m, b| m.max(b.abs()));
    Ok(Outcome {
        name: "force-rate".into(),
        description: "force stabilizer, K-A closed loop, body at a constant 11.5 deg/s, 30 s".into(),
        rows: vec![
            row(
                "beta at 30 s",
                "deg",
                beta.last().copied().unwrap_or(f64::NAN).to_degrees(),
                Some((ct * OMEGA_B_RAD_PER_S / kp).to_degrees()),
            ),
            row(
                "alpha at 30 s",
                "deg",
                alpha.last().copied().unwrap_or(f64::NAN).to_degrees(),
                Some((ct * cb * OMEGA_B_RAD_PER_S / (h * kp)).to_degrees()),
            ),
            row(
                "largest |beta| (lock flag at 80)",
                "deg",
                max_beta.to_degrees(),
                None,
            ),
        ],
        series: Series {
            t_s: t,
            channels: vec![
                ("platform_angle_rad".into(), "rad".into(), alpha),
                ("precession_angle_rad".into(), "rad".into(), beta),
            ],
        },
    })
}

/// A 1 deg (or `amp_deg`) base sine at `f` through the tandem, sampled at 2 kHz; returns
/// (|q1|/|phi0|, |q2| [deg], stuck fraction of the last 3 s, series).
pub fn tandem_sine(
    p: &TandemParams,
    f: f64,
    amp_deg: f64,
    integrator: Integrator,
    t_end: f64,
) -> Result<(f64, f64, f64, Series)> {
    let fs = 2000.0;
    let n = (t_end * fs).round() as usize + 1;
    let t: Vec<f64> = (0..n).map(|i| i as f64 / fs).collect();
    let w = 2.0 * std::f64::consts::PI * f;
    let phi: Vec<f64> = t.iter().map(|t| amp_deg.to_radians() * (w * t).sin()).collect();
    let settings = ReplaySettings {
        integrator,
        interpolation: Interpolation::Linear,
        initial: InitialCondition::Rest,
    };
    let sim = engine::replay_tandem(p, &settings, &t, &phi)?;
    let from = ((t_end - 3.0) * fs) as usize;
    let (a1, _) = sine_fit(&t[from..], &sim.frame_angle_rad[from..], f);
    let (a2, _) = sine_fit(&t[from..], &sim.precession_angle_rad[from..], f);
    let q2 = &sim.precession_angle_rad[from..];
    let stuck = q2
        .windows(2)
        .filter(|w| ((w[1] - w[0]) * fs).abs() <= p.v_eps_rad_per_s)
        .count() as f64
        / (q2.len() - 1).max(1) as f64;
    let series = tandem_series(t, phi, sim);
    Ok((a1 / amp_deg.to_radians(), a2.to_degrees(), stuck, series))
}

fn tandem_sweep(p: &TandemParams) -> Result<Outcome> {
    let mut rows = Vec::new();
    let mut series = Series::default();
    let no_gyro = TandemParams {
        h_n_m_s: 1e-9,
        k_c_n_m_per_rad: 0.0,
        k_k_n_m_per_rad: 0.0,
        ..p.clone()
    };
    for f in [2.0, 5.0, 7.0, 9.0] {
        let (r, q2, _, s) = tandem_sine(
            p,
            f,
            1.0,
            Integrator::Dopri5 {
                rtol: 1e-9,
                atol: 1e-12,
            },
            12.0,
        )?;
        rows.push(row(
            &format!("|T| at {f} Hz, gyro"),
            "1",
            r,
            Some(linear::tandem_transmissibility(p, f).norm()),
        ));
        rows.push(row(
            &format!("|q2| at {f} Hz, 1 deg base"),
            "deg",
            q2,
            Some(linear::tandem_precession_response(p, f).norm()),
        ));
        // Without the gyro the 1.9 Hz resonance (zeta 0.05) needs 40 s to settle.
        let (r0, _, _, _) = tandem_sine(
            &no_gyro,
            f,
            1.0,
            Integrator::Dopri5 {
                rtol: 1e-9,
                atol: 1e-12,
            },
            45.0,
        )?;
        rows.push(row(
            &format!("|T0| at {f} Hz, no gyro"),
            "1",
            r0,
            Some(linear::tandem_passive_transmissibility(p, f).norm()),
        ));
        if f == 5.0 {
            series = s;
        }
    }
    Ok(Outcome {
        name: "tandem-sweep".into(),
        description: "tandem platform, 1 deg base sine, steady state fitted over the last 3 s".into(),
        rows,
        series,
    })
}

fn tandem_tilt(p: &TandemParams) -> Result<Outcome> {
    let fs = 200.0;
    let t: Vec<f64> = (0..=(20.0 * fs) as usize).map(|i| i as f64 / fs).collect();
    let tilt = 2f64.to_radians();
    let phi: Vec<f64> = t.iter().map(|&t| tilt * (t / 2.0).min(1.0)).collect();
    let settings = ReplaySettings {
        integrator: Integrator::Dopri5 {
            rtol: 1e-10,
            atol: 1e-13,
        },
        ..ReplaySettings::default()
    };
    let sim = engine::replay_tandem(p, &settings, &t, &phi)?;
    let q1 = sim.frame_angle_rad.last().copied().unwrap_or(f64::NAN);
    let q2 = sim.precession_angle_rad.last().copied().unwrap_or(f64::NAN);
    Ok(Outcome {
        name: "tandem-tilt".into(),
        description: "tandem platform, base ramps to 2 deg in 2 s and holds; values at 20 s".into(),
        rows: vec![
            row("q1 (frame) at 20 s", "deg", q1.to_degrees(), Some(0.0)),
            row(
                "q2 (precession) at 20 s",
                "deg",
                q2.to_degrees(),
                Some((p.k_n_m_per_rad * tilt / p.k_c_n_m_per_rad).to_degrees()),
            ),
        ],
        series: tandem_series(t, phi, sim),
    })
}

fn tandem_stiction(p: &TandemParams) -> Result<Outcome> {
    let mut rows = Vec::new();
    let t0 = linear::tandem_passive_transmissibility(p, 5.0).norm();
    for m_s in [0.0, 0.1, 0.5] {
        for amp in [0.02, 0.1, 0.5, 1.0] {
            let q = TandemParams {
                friction: FrictionModel::Karnopp,
                m_s_n_m: m_s,
                m_c_n_m: 0.8 * m_s,
                ..p.clone()
            };
            let (r, _, stuck, _) = tandem_sine(&q, 5.0, amp, Integrator::Rk4 { dt_s: 1e-4 }, 12.0)?;
            rows.push(row(
                &format!("|q1|/|phi0|, M_S = {m_s} N m, {amp} deg"),
                "1",
                r,
                None,
            ));
            rows.push(row(
                &format!("stuck fraction, M_S = {m_s} N m, {amp} deg"),
                "1",
                stuck,
                None,
            ));
        }
    }
    rows.push(row("|T0(5 Hz)| (fully stuck limit)", "1", f64::NAN, Some(t0)));
    Ok(Outcome {
        name: "tandem-stiction".into(),
        description: "tandem platform, 5 Hz base sine, Karnopp friction M_C = 0.8 M_S, RK4 dt = 1e-4 s, last 3 s of 12 s".into(),
        rows,
        series: Series::default(),
    })
}
