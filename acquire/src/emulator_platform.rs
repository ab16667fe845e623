//! The emulated whole platform (`--profile platform`): Model C (MODEL.md 4) driven by three
//! band-limited base inputs, vertical z0, pitch φ0 and roll ψ0, correlated or not.
//!
//! The inputs are three independent unit [`Excitation`]s of the same band mixed through the
//! Cholesky factor of the equicorrelation matrix (1 on the diagonal, `base_correlation`
//! elsewhere), then scaled to their standard deviations: every pair has that correlation
//! coefficient at every frequency. The truth is `replay --model platform` of the noiseless
//! inputs: they go through the replay's own stream ([`PlatformBatches`]: the streamed C² spline
//! of [`replay::base_spline`] through the samples, Model C from rest at sample 0 with the
//! replay's integrator, its step size carried and its step budget). The stream emits a frame
//! only once the spline's lookahead is known, so the excitation is generated ahead in a queue:
//! sample k's frame carries sample k's excitation and truth.

use std::collections::VecDeque;

use replay::engine::ReplaySettings;
use replay::platform::PlatformParams;
use replay::platform::model::{self, OUTPUTS};
use replay::platform::stream::PlatformBatches;
use vocab::{Profile, field};

use crate::emulator::{EmulatorConfig, Excitation, Shape};
use crate::error::{AcquireError, Result};
use crate::wire::binary::{ChannelSpec, Encoding};

/// The platform rig's own settings (beside the emulator's band, base std and noise).
#[derive(Debug, Clone, PartialEq)]
pub struct PlatformRig {
    /// Truth parameters (`--truth FILE`'s `[platform]` table; default MODEL.md 4.7's PROPOSED).
    pub params: PlatformParams,
    /// Standard deviation of the base's vertical motion z0 [m] (pitch and roll take the
    /// emulator's `base_std_rad`).
    pub base_z_std_m: f64,
    /// Correlation coefficient of every pair of the three inputs (0: independent).
    pub base_correlation: f64,
    /// Standard deviation of the displacement sensors' noise [m].
    pub z_noise_m: f64,
}

impl Default for PlatformRig {
    fn default() -> Self {
        Self {
            params: PlatformParams::default(),
            base_z_std_m: 0.005,
            base_correlation: 0.0,
            z_noise_m: 1e-6,
        }
    }
}

/// Checks the platform's settings of `cfg` (its profile is the platform's).
pub fn validate(cfg: &EmulatorConfig) -> Result<()> {
    let bad = |name: &'static str, reason: String| Err(AcquireError::Setting { name, reason });
    let r = &cfg.platform;
    for (name, v) in [("base_z_std_m", r.base_z_std_m), ("z_noise_m", r.z_noise_m)] {
        if !(v.is_finite() && v >= 0.0) {
            return bad(name, format!("{v} (a finite value >= 0)"));
        }
    }
    let rho = r.base_correlation;
    if !(rho > -0.5 && rho < 1.0) {
        return bad(
            "base_correlation",
            format!("{rho} (a correlation coefficient of three inputs: -0.5 < r < 1)"),
        );
    }
    if cfg.shape != Shape::Random {
        return bad(
            "excitation",
            format!(
                "{} (the platform rig takes random excitation only)",
                cfg.shape.describe()
            ),
        );
    }
    r.params.validate()?;
    Ok(())
}

/// Refuses truth parameters whose linearized Model C is unstable (the poles of the
/// linearization of [`model::jacobian`], by `replay::linear::stability_margin`), over the
/// states the variant moves (the ideal vertical holds the sensor states; a linear gimbal
/// spring leaves its air slots unused).
pub fn check_stable(cfg: &EmulatorConfig) -> Result<()> {
    let (a, ..) = model::jacobian(&cfg.platform.params)?;
    let keep = model::Platform::new(&cfg.platform.params)?.moving_states();
    let m = nalgebra::DMatrix::from_fn(keep.len(), keep.len(), |i, j| a[keep[i]][keep[j]]);
    let (max_re, stable) = replay::linear::stability_margin(&replay::linear::eigenvalues(&m));
    if stable {
        Ok(())
    } else {
        Err(AcquireError::UnstableTruth {
            profile: Profile::Platform,
            max_re_per_s: max_re,
        })
    }
}

/// The rig's channels, in frame order: the three inputs, then the responses in
/// `vocab::layout::SIM_PLATFORM`'s order (without the gimbals' relative angles).
pub fn channels() -> Vec<ChannelSpec> {
    let spec = |name: &str, unit: &str, encoding: Encoding, scale: f64| ChannelSpec {
        name: name.into(),
        unit: unit.into(),
        encoding,
        scale,
        offset: 0.0,
    };
    vec![
        // 0.1 µm steps over ±214 m; the angles as the other rigs' base and precession angles.
        spec(field::BASE_Z_M, "m", Encoding::I32, 1e-7),
        spec(field::BASE_PITCH_RAD, "rad", Encoding::I16, 2e-5),
        spec(field::BASE_ROLL_RAD, "rad", Encoding::I16, 2e-5),
        spec(field::BED_PITCH_RAD, "rad", Encoding::I32, 1e-6),
        spec(field::BED_ROLL_RAD, "rad", Encoding::I32, 1e-6),
        spec(field::BED_Z_M, "m", Encoding::I32, 1e-7),
        spec(field::BETA_X_RAD, "rad", Encoding::I32, 1e-6),
        spec(field::BETA_Y_RAD, "rad", Encoding::I32, 1e-6),
    ]
}

/// Values per frame: [`channels`]'s.
pub const CHANNELS: usize = 8;

/// The lower-triangular L with L Lᵀ = the 3×3 matrix of 1 on the diagonal and `rho` off it
/// (-0.5 < rho < 1: positive definite).
pub fn mixing(rho: f64) -> [[f64; 3]; 3] {
    let r = |i: usize, j: usize| if i == j { 1.0 } else { rho };
    let mut l = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..=i {
            let s = r(i, j) - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            l[i][j] = if i == j { s.sqrt() } else { s / l[j][j] };
        }
    }
    l
}

/// The truth of the platform rig: inputs generated ahead and driven through `replay`'s own
/// platform stream ([`PlatformBatches`]: the same spline, initial state, integrator and
/// steps as `replay --model platform`), whose frames lag the inputs by the spline's lookahead.
pub struct PlatformTruth {
    /// Independent unit noises for z0, φ0, ψ0 before mixing.
    noises: [Excitation; 3],
    mix: [[f64; 3]; 3],
    std: [f64; 3],
    fs_hz: f64,
    batches: PlatformBatches,
    /// Inputs generated (and pushed into the stream) but not yet sent, from sample `sent` on.
    ahead: VecDeque<[f64; 3]>,
    /// The stream's frames not yet sent (SIM_PLATFORM's order), from sample `sent` on.
    frames: VecDeque<[f64; OUTPUTS]>,
    sent: u64,
}

impl PlatformTruth {
    pub fn new(cfg: &EmulatorConfig) -> Result<Self> {
        let r = &cfg.platform;
        let unit = |seed: u64| Excitation::new(cfg.band_hz, cfg.fs_hz, 1.0, seed);
        Ok(Self {
            // Pitch keeps the other rigs' seed; z0 and roll get their own streams.
            noises: [
                unit(cfg.seed ^ 0x2a0_0000_0001),
                unit(cfg.seed),
                unit(cfg.seed ^ 0x2a0_0000_0002),
            ],
            mix: mixing(r.base_correlation),
            std: [r.base_z_std_m, cfg.base_std_rad, cfg.base_std_rad],
            fs_hz: cfg.fs_hz,
            batches: PlatformBatches::new(&r.params, &ReplaySettings::default())?,
            ahead: VecDeque::new(),
            frames: VecDeque::new(),
            sent: 0,
        })
    }

    /// How the truth's base motion is made (the spline's method), for the `emulator` record.
    pub fn describe() -> String {
        PlatformBatches::describe_base_motion()
    }

    /// Generates the next input sample and pushes it into the stream.
    fn generate(&mut self) -> Result<()> {
        let k = self.sent + self.ahead.len() as u64;
        let n: [f64; 3] = std::array::from_fn(|i| self.noises[i].sample());
        let u: [f64; 3] =
            std::array::from_fn(|i| self.std[i] * (0..=i).map(|j| self.mix[i][j] * n[j]).sum::<f64>());
        self.ahead.push_back(u);
        let t = k as f64 / self.fs_hz;
        let frames = &mut self.frames;
        self.batches
            .push(&[t], [&[u[0]], &[u[1]], &[u[2]]], &mut |y| frames.push_back(*y))?;
        Ok(())
    }

    /// Sample `sent`'s values in [`channels`]' order: the inputs and the noiseless responses.
    pub fn next_sample(&mut self) -> Result<[f64; CHANNELS]> {
        while self.frames.is_empty() {
            self.generate()?;
        }
        let (Some(y), Some(u)) = (self.frames.pop_front(), self.ahead.pop_front()) else {
            return Err(AcquireError::Emulator {
                reason: "platform truth: no input generated".into(),
            });
        };
        self.sent += 1;
        // [θ_b, ϕ_b, z_b, β_x, β_y] of SIM_PLATFORM's order (q_o, q_i are not measured).
        Ok([u[0], u[1], u[2], y[0], y[1], y[2], y[3], y[4]])
    }
}
