//! Reference data with a known answer: a seeded white-noise base angle through a second-order
//! transmissibility T(s) = (b s + k) / (J s^2 + b s + k), realized as a digital biquad by the
//! bilinear transform prewarped at f0. The biquad coefficients travel in the `synth` metadata, so
//! spectral estimates can be checked against the exact H(e^{jwT}).

use std::path::Path;

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{DatasetError, Result};
use crate::health::HealthTracker;
use crate::layout::{ChannelLayout, Field};
use crate::meta::{RigInfo, RunInfo, SynthInfo, utc_rfc3339};
use crate::writer::{Frame, WriteSummary, WriterOptions};

/// What to synthesize. Defaults: MODEL.md's passive suspension (J = 3.006 kg m^2,
/// k = 432 N m/rad, b = 3.6 N m s/rad: f0 = 1.908 Hz, zeta = 0.05), base std 0.01 rad.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthSpec {
    pub seconds: f64,
    pub fs_hz: f64,
    pub seed: u64,
    pub inertia_kg_m2: f64,
    pub stiffness_n_m_per_rad: f64,
    pub damping_n_m_s_per_rad: f64,
    pub base_std_rad: f64,
    /// Sensor noise added to the frame angle (independent of the base).
    pub frame_noise_std_rad: f64,
    /// Host time of the first sample, ns since the Unix epoch (fixed, so files are reproducible).
    pub start_time_ns: u64,
    /// Write in real time, as a live rig would: frames paced by the wall clock, stamped with
    /// the host time, and the default 1 s flush (for crash and live-reading tests).
    pub realtime: bool,
}

impl Default for SynthSpec {
    fn default() -> Self {
        Self {
            seconds: 60.0,
            fs_hz: 1000.0,
            seed: 1,
            inertia_kg_m2: 3.006,
            stiffness_n_m_per_rad: 432.0,
            damping_n_m_s_per_rad: 3.6,
            base_std_rad: 0.01,
            frame_noise_std_rad: 0.0,
            // 2026-01-01T00:00:00Z
            start_time_ns: 1_767_225_600_000_000_000,
            realtime: false,
        }
    }
}

/// Digital biquad (b0, b1, b2, a1, a2), a0 = 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    pub b: [f64; 3],
    pub a: [f64; 2],
}

impl Biquad {
    /// H(e^{j 2 pi f / fs}) as (re, im).
    pub fn response(&self, f_hz: f64, fs_hz: f64) -> (f64, f64) {
        let w = 2.0 * std::f64::consts::PI * f_hz / fs_hz;
        let z1 = (w.cos(), -w.sin());
        let z2 = ((2.0 * w).cos(), -(2.0 * w).sin());
        let num = (
            self.b[0] + self.b[1] * z1.0 + self.b[2] * z2.0,
            self.b[1] * z1.1 + self.b[2] * z2.1,
        );
        let den = (
            1.0 + self.a[0] * z1.0 + self.a[1] * z2.0,
            self.a[0] * z1.1 + self.a[1] * z2.1,
        );
        let d = den.0 * den.0 + den.1 * den.1;
        (
            (num.0 * den.0 + num.1 * den.1) / d,
            (num.1 * den.0 - num.0 * den.1) / d,
        )
    }
}

impl SynthSpec {
    fn check(&self) -> Result<u64> {
        let positive = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(DatasetError::BadSetting {
                    name,
                    reason: format!("{v} is not a positive number"),
                })
            }
        };
        positive("seconds", self.seconds)?;
        positive("fs", self.fs_hz)?;
        positive("inertia", self.inertia_kg_m2)?;
        positive("stiffness", self.stiffness_n_m_per_rad)?;
        if !(self.damping_n_m_s_per_rad.is_finite() && self.damping_n_m_s_per_rad >= 0.0) {
            return Err(DatasetError::BadSetting {
                name: "damping",
                reason: "must be >= 0".into(),
            });
        }
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        if !non_negative(self.base_std_rad) || !non_negative(self.frame_noise_std_rad) {
            return Err(DatasetError::BadSetting {
                name: "noise",
                reason: "std must be >= 0".into(),
            });
        }
        let n = (self.seconds * self.fs_hz).round();
        if !(1.0..=1e11).contains(&n) {
            return Err(DatasetError::BadSetting {
                name: "seconds",
                reason: format!("{} samples at {} Hz is out of range", n, self.fs_hz),
            });
        }
        if self.f0_hz() >= self.fs_hz / 2.0 {
            return Err(DatasetError::BadSetting {
                name: "fs",
                reason: format!("f0 = {:.3} Hz must lie below fs/2", self.f0_hz()),
            });
        }
        Ok(n as u64)
    }

    pub fn f0_hz(&self) -> f64 {
        (self.stiffness_n_m_per_rad / self.inertia_kg_m2).sqrt() / (2.0 * std::f64::consts::PI)
    }

    pub fn zeta(&self) -> f64 {
        self.damping_n_m_s_per_rad / (2.0 * (self.stiffness_n_m_per_rad * self.inertia_kg_m2).sqrt())
    }

    /// The bilinear-transform biquad of T(s), prewarped at f0.
    pub fn biquad(&self) -> Biquad {
        let (j, k, b) = (
            self.inertia_kg_m2,
            self.stiffness_n_m_per_rad,
            self.damping_n_m_s_per_rad,
        );
        let w0 = (k / j).sqrt();
        let c = w0 / (w0 / (2.0 * self.fs_hz)).tan();
        let (n0, n1, n2) = (b * c + k, 2.0 * k, k - b * c);
        let (d0, d1, d2) = (
            j * c * c + b * c + k,
            2.0 * (k - j * c * c),
            j * c * c - b * c + k,
        );
        Biquad {
            b: [n0 / d0, n1 / d0, n2 / d0],
            a: [d1 / d0, d2 / d0],
        }
    }

    /// The continuous T(j 2 pi f) as (re, im).
    pub fn analytic_response(&self, f_hz: f64) -> (f64, f64) {
        let w = 2.0 * std::f64::consts::PI * f_hz;
        let (j, k, b) = (
            self.inertia_kg_m2,
            self.stiffness_n_m_per_rad,
            self.damping_n_m_s_per_rad,
        );
        let num = (k, b * w);
        let den = (k - j * w * w, b * w);
        let d = den.0 * den.0 + den.1 * den.1;
        (
            (num.0 * den.0 + num.1 * den.1) / d,
            (num.1 * den.0 - num.0 * den.1) / d,
        )
    }

    pub fn info(&self) -> SynthInfo {
        let q = self.biquad();
        SynthInfo {
            system: "T(s) = (b s + k)/(J s^2 + b s + k); bilinear transform prewarped at f0".into(),
            inertia_kg_m2: self.inertia_kg_m2,
            stiffness_n_m_per_rad: self.stiffness_n_m_per_rad,
            damping_n_m_s_per_rad: self.damping_n_m_s_per_rad,
            f0_hz: self.f0_hz(),
            zeta: self.zeta(),
            fs_hz: self.fs_hz,
            seed: self.seed,
            base_std_rad: self.base_std_rad,
            frame_noise_std_rad: self.frame_noise_std_rad,
            b0: q.b[0],
            b1: q.b[1],
            b2: q.b[2],
            a1: q.a[0],
            a2: q.a[1],
        }
    }
}

fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// The layout of `/rig/samples` in a synthetic recording.
pub fn synth_layout() -> Result<ChannelLayout> {
    ChannelLayout::new(
        vocab::topic::RIG_SAMPLES,
        vocab::topic::RIG_SAMPLES_SCHEMA,
        vec![
            Field::new("base_angle_rad", "rad", "base frame angle phi0, absolute"),
            Field::new("frame_angle_rad", "rad", "stabilized frame angle q1, absolute"),
        ],
    )
}

/// Writes the reference recording.
pub fn write_synth(path: &Path, spec: &SynthSpec, overwrite: bool) -> Result<WriteSummary> {
    let n = spec.check()?;
    let layout = synth_layout()?;
    let q = spec.biquad();
    let options = WriterOptions::new().overwrite(overwrite);
    let mut writer = if spec.realtime {
        options
    } else {
        options.flush_interval(None)
    }
    .create(path)?;
    let wall_start = std::time::Instant::now();
    let start_time_ns = if spec.realtime {
        now_ns()
    } else {
        spec.start_time_ns
    };
    writer.write_metadata(&RunInfo {
        run_id: format!("synth-{}", spec.seed),
        start_time_ns,
        start_time_utc: utc_rfc3339(start_time_ns),
        operator: "datasets synth".into(),
        note: format!(
            "white-noise base through T(s), f0 = {:.4} Hz, zeta = {:.4}",
            spec.f0_hz(),
            spec.zeta()
        ),
        tool: "datasets synth".into(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        ..RunInfo::default()
    })?;
    let mut rig = RigInfo {
        profile: "synth".into(),
        source: "synthetic".into(),
        baud: None,
        sample_rate_hz: spec.fs_hz,
        ..RigInfo::default()
    };
    rig.channel_map
        .insert("base_angle_rad".into(), "white Gaussian base angle".into());
    rig.channel_map.insert(
        "frame_angle_rad".into(),
        "base angle through T(s) plus sensor noise".into(),
    );
    writer.write_metadata(&rig)?;
    writer.write_metadata(&spec.info())?;
    let channel = writer.add_channel(&layout)?;

    let mut base_rng = rand_chacha::ChaCha8Rng::seed_from_u64(spec.seed);
    let mut noise_rng = rand_chacha::ChaCha8Rng::seed_from_u64(spec.seed);
    noise_rng.set_stream(1);
    let mut health = HealthTracker::new();
    let (mut s1, mut s2) = (0.0f64, 0.0f64);
    for i in 0..n {
        let x: f64 =
            spec.base_std_rad * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, &mut base_rng);
        // Direct form II transposed.
        let y = q.b[0] * x + s1;
        s1 = q.b[1] * x - q.a[0] * y + s2;
        s2 = q.b[2] * x - q.a[1] * y;
        let noise: f64 = if spec.frame_noise_std_rad > 0.0 {
            spec.frame_noise_std_rad
                * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, &mut noise_rng)
        } else {
            0.0
        };
        let t_s = i as f64 / spec.fs_hz;
        let t_ns = if spec.realtime {
            let due = std::time::Duration::from_secs_f64(t_s);
            if let Some(wait) = due.checked_sub(wall_start.elapsed()) {
                std::thread::sleep(wait);
            }
            now_ns()
        } else {
            start_time_ns + (t_s * 1e9).round() as u64
        };
        health.observe(i, t_s, t_ns);
        writer.write_frame(
            channel,
            &Frame {
                seq: i,
                device_time_s: t_s,
                log_time_ns: t_ns,
                publish_time_ns: t_ns,
                values: &[x, y + noise],
            },
        )?;
    }
    writer.write_metadata(&health.health())?;
    writer.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn biquad_matches_analytic_at_f0_and_low_frequency() {
        let spec = SynthSpec::default();
        let q = spec.biquad();
        for f in [spec.f0_hz(), 0.01] {
            let (dr, di) = q.response(f, spec.fs_hz);
            let (ar, ai) = spec.analytic_response(f);
            let rel = ((dr - ar).powi(2) + (di - ai).powi(2)).sqrt() / (ar * ar + ai * ai).sqrt();
            assert!(
                rel < 1e-9,
                "f = {f}: digital ({dr}, {di}) vs analytic ({ar}, {ai})"
            );
        }
        // MODEL.md 2.9: f0 = 1.908 Hz, peak |T0| about 10.07
        assert!((spec.f0_hz() - 1.908).abs() < 5e-4);
        let (r, i) = spec.analytic_response(spec.f0_hz());
        assert!(((r * r + i * i).sqrt() - 10.05).abs() < 0.05);
    }

    #[test]
    fn bad_specs_are_refused() {
        for spec in [
            SynthSpec {
                seconds: 0.0,
                ..SynthSpec::default()
            },
            SynthSpec {
                fs_hz: f64::NAN,
                ..SynthSpec::default()
            },
            SynthSpec {
                fs_hz: 3.0,
                ..SynthSpec::default()
            },
            SynthSpec {
                inertia_kg_m2: -1.0,
                ..SynthSpec::default()
            },
        ] {
            assert!(spec.check().is_err(), "{spec:?}");
        }
    }
}
