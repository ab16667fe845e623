//! Model C over a recording that arrives in batches: the three base channels through the
//! spline stream ([`crate::base_spline::BaseSplineStream`]) into one segment per sample
//! interval, each integrated with the stepper carried from the interval before.
//!
//! The spline emits a block of intervals once [`crate::base_spline::LOOKAHEAD`] later samples
//! are known, so the simulated frames lag the input by up to `LOOKAHEAD + BLOCK` samples and
//! the last ones come from [`PlatformBatches::finish`]. The whole-record replay
//! ([`crate::sim::simulate`]) is this stream fed one batch: the same segments and the same
//! steps, so streamed and whole outputs are equal bit for bit however the record is split.

use crate::base_motion::{BaseMotion, BaseSegment, PHI0, PSI0};
use crate::base_spline::BaseSplineStream;
use crate::engine::{self, InitialCondition, ReplaySettings};
use crate::error::{ReplayError, Result};
use crate::force::LOCK_FLAG_RAD;
use crate::integrate::{Stats, Stepper};
use crate::params::VerticalSensor;
use crate::platform::PlatformParams;
use crate::platform::model::{
    self, BETA_X, BETA_Y, EPS_P, EPS_R, N, OUTPUTS, Platform, Q_A, SampledPlatform, Shift,
};

/// Model C's replay a batch at a time; see the module's text.
#[derive(Debug, Clone)]
pub struct PlatformBatches {
    model: Platform,
    spline: BaseSplineStream,
    stepper: Stepper<N>,
    shift: Shift,
    /// The state in the integration variables ([`Shift`]).
    y: [f64; N],
    /// The first sample's time, once its frame is out.
    t_first: Option<f64>,
    /// Intervals integrated so far.
    intervals: u64,
    lock_flag_samples: u64,
    /// Segments the spline gave during the current push, integrated after it.
    segments: Vec<BaseSegment>,
}

impl PlatformBatches {
    /// Model C with `params` (checked before any sample). It starts at rest: every
    /// coordinate and rate zero, the sensors settled at the first base tilt (ε = −tilt, the
    /// statics of MODEL.md 4.6), pneumatic gimbal springs at p0 (filled at q = 0, MODEL.md
    /// 2.6) and a servo's torque at its static value 0. `initial = static` is Model A's only and
    /// refused.
    pub fn new(params: &PlatformParams, settings: &ReplaySettings) -> Result<Self> {
        if settings.initial == InitialCondition::Static {
            return Err(ReplayError::Setting {
                name: "initial",
                reason: "static is Model A's linear equilibrium; the platform model starts at rest".into(),
            });
        }
        let model = Platform::new(params)?;
        Ok(Self {
            shift: model.shift(),
            model,
            spline: BaseSplineStream::new(),
            stepper: Stepper::new(settings.integrator)?,
            y: [0.0; N],
            t_first: None,
            intervals: 0,
            lock_flag_samples: 0,
            segments: Vec::new(),
        })
    }

    /// The base motion's method, for the replay's provenance.
    pub fn describe_base_motion() -> String {
        BaseSplineStream::describe()
    }

    /// The next batch of samples: times (from the record's first, as the engine takes
    /// them) and the base's z0 (m), φ0 and ψ0 (rad). Each simulated frame (`SIM_PLATFORM`'s
    /// order) goes to `out` as soon as its interval is integrated.
    pub fn push(&mut self, t_s: &[f64], u: [&[f64]; 3], out: &mut impl FnMut(&[f64; OUTPUTS])) -> Result<()> {
        let mut segments = std::mem::take(&mut self.segments);
        segments.clear();
        self.spline.push(t_s, u, &mut |s| segments.push(*s))?;
        let done = segments.iter().try_for_each(|s| self.step(s, out));
        self.segments = segments;
        done
    }

    /// The end of the record: the last intervals (the spline closes with its end condition),
    /// then the samples with a precession beyond the gyro-lock flag angle. A record of fewer
    /// than two samples is refused.
    pub fn finish(&mut self, out: &mut impl FnMut(&[f64; OUTPUTS])) -> Result<u64> {
        let mut segments = std::mem::take(&mut self.segments);
        segments.clear();
        self.spline.finish(&mut |s| segments.push(*s))?;
        let done = segments.iter().try_for_each(|s| self.step(s, out));
        self.segments = segments;
        done?;
        if self.t_first.is_none() {
            return Err(ReplayError::TooFewSamples { got: 0, need: 2 });
        }
        Ok(self.lock_flag_samples)
    }

    /// The integrator's counts so far.
    pub fn stats(&self) -> Stats {
        self.stepper.stats
    }

    /// The frame of the model's state `x` under the base motion `b`.
    fn emit(&mut self, x: &[f64; N], b: &BaseMotion, out: &mut impl FnMut(&[f64; OUTPUTS])) {
        if x[BETA_X].abs() > LOCK_FLAG_RAD || x[BETA_Y].abs() > LOCK_FLAG_RAD {
            self.lock_flag_samples += 1;
        }
        out(&self.model.outputs(x, b));
    }

    fn step(&mut self, seg: &BaseSegment, out: &mut impl FnMut(&[f64; OUTPUTS])) -> Result<()> {
        let t_first = match self.t_first {
            Some(t) => t,
            None => {
                let b = seg.at(seg.t0_s);
                let mut x = [0.0; N];
                if self.model.params().sensor == VerticalSensor::Pendulum {
                    x[EPS_P] = -b.u[PHI0];
                    x[EPS_R] = -b.u[PSI0];
                }
                let x = self.model.with_air_filled(x);
                self.y = self.shift.to_integration(&x, &b);
                self.t_first = Some(seg.t0_s);
                self.emit(&x, &b, out);
                seg.t0_s
            }
        };
        self.intervals += 1;
        self.stepper
            .set_step_budget(engine::step_budget(self.intervals, seg.t1_s - t_first));
        let sys = SampledPlatform {
            model: &self.model,
            shift: self.shift,
            segment: *seg,
        };
        self.stepper.advance_to(&sys, seg.t0_s, seg.t1_s, &mut self.y)?;
        let b = seg.at(seg.t1_s);
        let x = self.shift.from_integration(&self.y, &b);
        model::check_state(seg.t1_s, &x)?;
        // The parallelogram folds where the arms stand vertical: no model beyond.
        let arm = self.model.params().gamma0_rad + x[Q_A];
        if arm.abs() >= std::f64::consts::FRAC_PI_2 {
            return Err(ReplayError::OutOfBounds {
                t_s: seg.t1_s,
                what: "arm angle gamma0 + q_a (the parallelogram folds)",
                value: arm,
                limit: std::f64::consts::FRAC_PI_2,
            });
        }
        self.emit(&x, &b, out);
        Ok(())
    }
}
