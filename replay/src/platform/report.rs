//! What `replay modes --model platform` prints (feature `cli`): Model C's 14 modes with the
//! axis each belongs to, the stability verdict ([`linear::stability_margin`]), the per-axis
//! stability rule of MODEL.md 4.8, the vertical suspension's f_z and ζ_z, and with
//! `--coupling` the coupling numbers of 4.9 per band ([`coupling::Models::band`]).

use std::fmt::Write as _;

use serde_json::{Value, json};
use vocab::Band;

use super::coupling::{BandCoupling, Models, Peak};
use super::linear::{BX, EP, FirstOrder, QA, QI, QO, SecondOrder, Variant};
use super::params::PlatformParams;
use crate::error::Result;
use crate::linear::{self, C64};
use crate::params::SpringModel;
use crate::report::Report;

/// Which part of the platform a mode moves: the kinetic-energy-like shares |x_j|² M_jj of the
/// vertical (q_a), pitch (q_o, β_x, ε_p) and roll (q_i, β_y, ε_r) coordinates of its shape.
fn axis_of(so: &SecondOrder, fo: &FirstOrder, lambda: C64) -> String {
    let Some(x) = fo.mode_shape(lambda) else {
        return "-".into();
    };
    let (mut v, mut pitch, mut roll) = (0.0, 0.0, 0.0);
    for (i, &c) in so.coordinates.iter().enumerate() {
        let w = x[i].norm_sqr() * so.m[(i, i)].abs();
        match c {
            QA => v += w,
            QO | BX | EP => pitch += w,
            _ => roll += w,
        }
    }
    let total = v + pitch + roll;
    if total.is_nan() || total <= 0.0 {
        return "-".into();
    }
    if v > 0.5 * total {
        return "vertical".into();
    }
    if pitch.min(roll) > 0.2 * total {
        let phase = match (so.index(QO), so.index(QI)) {
            (Some(o), Some(i)) if x[o].norm() > 0.0 => {
                if (x[i] / x[o]).re >= 0.0 {
                    "in phase"
                } else {
                    "anti-phase"
                }
            }
            _ => "",
        };
        return format!("pitch+roll {phase}").trim_end().to_owned();
    }
    if pitch >= roll { "pitch" } else { "roll" }.into()
}

fn peaks_json(v: &[(&'static str, Peak)]) -> Value {
    Value::Object(
        v.iter()
            .map(|(n, p)| ((*n).to_owned(), json!({"value": p.value, "freq_hz": p.freq_hz})))
            .collect(),
    )
}

fn coupling_json(b: &BandCoupling) -> Value {
    json!({
        "band_hz": [b.lo_hz, b.hi_hz],
        "direct_relative_difference": peaks_json(&b.direct_relative_difference),
        "direct_complex_difference": peaks_json(&b.direct_complex_difference),
        "cross": peaks_json(&b.cross),
        "gimbal_cross_fraction": peaks_json(&b.gimbal_cross_fraction),
    })
}

fn coupling_text(t: &mut String, b: &BandCoupling) {
    let _ = writeln!(
        t,
        "coupling in {}-{} Hz (full model against Model A per gimbal axis and the vertical oscillator):",
        b.lo_hz, b.hi_hz
    );
    for ((name, p), (_, c)) in b
        .direct_relative_difference
        .iter()
        .zip(&b.direct_complex_difference)
    {
        let _ = writeln!(
            t,
            "  {name:<18} | |T| - |T_dec| | / |T_dec| <= {:.3e} (at {:.3} Hz); with phase {:.3e} (at {:.3} Hz)",
            p.value, p.freq_hz, c.value, c.freq_hz
        );
    }
    for (name, p) in &b.cross {
        let unit = match *name {
            "z0 -> bed_pitch" | "z0 -> bed_roll" => "rad/m",
            "phi0 -> bed_z" => "m/rad",
            _ => "rad/rad",
        };
        let _ = writeln!(
            t,
            "  {name:<18} max |T| {:.4e} {unit} at {:.3} Hz",
            p.value, p.freq_hz
        );
    }
    for (name, p) in &b.gimbal_cross_fraction {
        let _ = writeln!(
            t,
            "  {name:<18} / direct: max {:.3} % at {:.3} Hz",
            100.0 * p.value,
            p.freq_hz
        );
    }
}

/// A spring option as the parameter file spells it.
fn spring_name(s: SpringModel) -> &'static str {
    match s {
        SpringModel::Linear => "linear",
        SpringModel::Pneumatic => "pneumatic",
        SpringModel::Servo => "servo",
    }
}

/// The report of `p` (from `source`), with the coupling numbers over `bands` (none: without).
pub fn modes(p: &PlatformParams, source: &str, bands: &[Band]) -> Result<Report> {
    let so = SecondOrder::new(p, Variant::Full)?;
    let fo = so.first_order()?;
    let poles = fo.poles()?;
    let m = linear::modes(&poles);
    let axes: Vec<String> = m
        .iter()
        .map(|m| axis_of(&so, &fo, C64::new(m.re, m.im)))
        .collect();
    let (max_re, stable) = linear::stability_margin(&poles);
    let rules = super::linear::stability_rule(p);
    let (f_z, zeta_z) = super::linear::vertical_mode(p);
    let models = Models::new(p)?;
    let coupling = bands
        .iter()
        .map(|b| models.band(b.lo_hz, b.hi_hz))
        .collect::<Result<Vec<_>>>()?;
    let modes_json: Vec<Value> = m
        .iter()
        .zip(&axes)
        .map(|(m, a)| {
            let mut v = serde_json::to_value(m).unwrap_or(Value::Null);
            if let Value::Object(o) = &mut v {
                o.insert("axis".into(), Value::String(a.clone()));
            }
            v
        })
        .collect();
    let rule_json = |(lhs, rhs): (f64, f64)| json!({"feedback_rate_per_s": lhs, "damping_rate_per_s": rhs, "holds": lhs < rhs});
    let mut json = json!({
        "model": "platform", "parameters": source,
        "states": so.states(),
        "springs": {"outer": spring_name(p.spring_outer), "inner": spring_name(p.spring_inner)},
        "modes": modes_json,
        "max_real_part_per_s": max_re,
        "stability_rule": {"pitch": rule_json(rules[0]), "roll": rule_json(rules[1])},
        "vertical": {"f_z_hz": f_z, "zeta_z": zeta_z},
        "stable": stable,
    });
    if !bands.is_empty()
        && let Value::Object(o) = &mut json
    {
        o.insert(
            "coupling".into(),
            Value::Array(coupling.iter().map(coupling_json).collect()),
        );
    }
    let springs = if p.springs() == [SpringModel::Linear; 2] {
        String::new()
    } else {
        format!(
            ", gimbal springs outer {} inner {}",
            spring_name(p.spring_outer),
            spring_name(p.spring_inner)
        )
    };
    let mut t = format!(
        "model platform ({source}), {} states, sensor {}{springs}\n",
        so.states(),
        format!("{:?}", p.sensor).to_lowercase()
    );
    t += "modes (one line per real pole or complex pair):\n      Re [1/s]     Im [1/s]    f_n [Hz]   f_d [Hz]    zeta  axis\n";
    for (m, a) in m.iter().zip(&axes) {
        let _ = writeln!(
            t,
            "  {:>12.4} {:>12.4} {:>10.4} {:>10.4} {:>8.4}  {a}",
            m.re, m.im, m.freq_hz, m.damped_freq_hz, m.zeta
        );
    }
    let _ = writeln!(
        t,
        "vertical suspension        f_z = {f_z:.4} Hz, zeta_z = {zeta_z:.4}"
    );
    for (axis, (lhs, rhs)) in ["pitch", "roll"].iter().zip(rules) {
        let _ = writeln!(
            t,
            "stability rule, {axis:<5} (k_c + k_k)/H = {lhs:.4} /s {} b/J + b_d/J_o = {rhs:.4} /s",
            if lhs < rhs { "<" } else { ">=" }
        );
    }
    let _ = writeln!(t, "largest real part {max_re:.6} /s");
    for b in &coupling {
        coupling_text(&mut t, b);
    }
    let _ = writeln!(t, "verdict: {}", if stable { "STABLE" } else { "UNSTABLE" });
    Ok(Report { json, text: t })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_proposed_platform_is_stable_with_its_nutation_pair_labelled() {
        let r = modes(&PlatformParams::default(), "x", &[]).unwrap();
        assert_eq!(r.json["stable"], true);
        assert_eq!(r.json["modes"].as_array().unwrap().len(), 9);
        assert!(r.json.get("coupling").is_none());
        assert!(r.text.contains("f_z = 1.4992 Hz, zeta_z = 0.2000"), "{}", r.text);
        assert!(r.text.ends_with("verdict: STABLE\n"));
        let axes: Vec<&str> = r.json["modes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["axis"].as_str().unwrap())
            .collect();
        assert!(axes.contains(&"vertical"), "{axes:?}");
        assert_eq!(
            axes.iter().filter(|a| a.starts_with("pitch+roll")).count(),
            8,
            "{axes:?}"
        );
    }

    #[test]
    fn coupling_is_reported_per_band() {
        let bands = [Band {
            lo_hz: 5.0,
            hi_hz: 9.0,
        }];
        let r = modes(&PlatformParams::default(), "x", &bands).unwrap();
        let c = &r.json["coupling"][0];
        assert_eq!(c["band_hz"], json!([5.0, 9.0]));
        let d = c["direct_relative_difference"]["T_pitch"]["value"]
            .as_f64()
            .unwrap();
        assert!((d - 6.9e-4).abs() < 0.05e-4, "{d}");
        assert!(r.text.contains("coupling in 5-9 Hz"), "{}", r.text);
    }
}
