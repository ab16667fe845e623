//! Overloads and stuck sensors, per channel, as analyzers flag them: a sample at or beyond
//! 98 % of its channel's full scale is an overload; the same value held for longer than a set
//! time is a stuck run. A pure state machine, fed sample by sample in descriptor order.
//!
//! A channel's full scale is, in this order: its `sensors.toml` `full_scale` (an SI value,
//! checked on the calibrated value), else its ADC's rails (an `i16`/`i32` channel's largest
//! count, checked on the raw count); an `f32` or text channel without a sensor has none, and
//! only its stuck runs are counted.

use crate::{Event, EventKind, Level};

/// The share of full scale at and beyond which a sample is an overload.
pub const OVERLOAD_SHARE: f64 = 0.98;

/// How a channel's overloads are found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FullScale {
    /// |SI value| at or beyond 98 % of this is an overload.
    Si(f64),
    /// |raw count| at or beyond 98 % of this count is an overload.
    Counts(f64),
    /// No full scale known.
    None,
}

/// One channel's counters and state.
#[derive(Debug, Clone)]
struct ChannelState {
    full_scale: FullScale,
    overloads: u64,
    in_overload: bool,
    stuck_runs: u64,
    stuck_samples: u64,
    last: Option<f64>,
    /// Samples the current value has been held, counting its first.
    held: u64,
}

/// What one sample was and began, for counts and events.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Step {
    /// The sample is an overload.
    pub overload: bool,
    /// It is the first of an overload run.
    pub overload_began: bool,
    /// It is the first sample within range after an overload run.
    pub overload_ended: bool,
    /// A held value became a stuck run with it.
    pub stuck_began: bool,
}

impl Step {
    /// The events this step begins or ends on `channel` (its value `v` in `unit`), as
    /// `/events` records them: error where an overload run begins, info where it ends (the
    /// first sample within range), warning where a stuck run begins (`stuck_after_s` long).
    /// [`crate::faults`] reads the overload runs back from them.
    pub fn events(
        &self,
        channel: &str,
        unit: &str,
        v: f64,
        stuck_after_s: f64,
        time_ns: u64,
        device_time_s: f64,
    ) -> Vec<Event> {
        let mut found = Vec::new();
        if self.overload_began {
            found.push((
                Level::Error,
                format!("OVERLOAD {channel} = {v} {unit} (at or beyond 98 % of full scale)"),
            ));
        }
        if self.overload_ended {
            found.push((
                Level::Info,
                format!("OVERLOAD {channel} ended: {v} {unit} is within range"),
            ));
        }
        if self.stuck_began {
            found.push((
                Level::Warning,
                format!("STUCK {channel} held at {v} {unit} for {stuck_after_s} s"),
            ));
        }
        found
            .into_iter()
            .map(|(level, text)| {
                let mut e = Event::new(time_ns, EventKind::Overload, level, text);
                e.channel = Some(channel.to_owned());
                e.value = Some(v);
                e.device_time_s = Some(device_time_s);
                e
            })
            .collect()
    }
}

/// The detector of a run's channels.
#[derive(Debug, Clone)]
pub struct OverloadDetector {
    channels: Vec<ChannelState>,
    /// Samples after which a held value is a stuck run (at least 2).
    stuck_after: u64,
}

impl OverloadDetector {
    /// `full_scales` per channel in descriptor order; `stuck_after` samples of one value make
    /// a stuck run (clamped to at least 2).
    pub fn new(full_scales: Vec<FullScale>, stuck_after: u64) -> Self {
        let channels = full_scales
            .into_iter()
            .map(|full_scale| ChannelState {
                full_scale,
                overloads: 0,
                in_overload: false,
                stuck_runs: 0,
                stuck_samples: 0,
                last: None,
                held: 0,
            })
            .collect();
        Self {
            channels,
            stuck_after: stuck_after.max(2),
        }
    }

    /// One sample of channel `i`: its SI value and its raw count (the value for a channel
    /// without one). A channel index beyond the detector's is nothing.
    pub fn observe(&mut self, i: usize, si: f64, raw: f64) -> Step {
        let stuck_after = self.stuck_after;
        let Some(c) = self.channels.get_mut(i) else {
            return Step::default();
        };
        let over = match c.full_scale {
            FullScale::Si(fs) => si.abs() >= OVERLOAD_SHARE * fs,
            FullScale::Counts(max) => raw.abs() >= OVERLOAD_SHARE * max,
            FullScale::None => false,
        };
        let mut step = Step {
            overload: over,
            overload_began: over && !c.in_overload,
            overload_ended: !over && c.in_overload,
            stuck_began: false,
        };
        if over {
            c.overloads += 1;
        }
        c.in_overload = over;
        // Exactly the same raw value: a live converter's noise moves it.
        if c.last.is_some_and(|l| l.to_bits() == raw.to_bits()) {
            c.held += 1;
            if c.held == stuck_after {
                c.stuck_runs += 1;
                c.stuck_samples += stuck_after;
                step.stuck_began = true;
            } else if c.held > stuck_after {
                c.stuck_samples += 1;
            }
        } else {
            c.held = 1;
        }
        c.last = Some(raw);
        step
    }

    /// Per channel: overload samples.
    pub fn overloads(&self) -> impl Iterator<Item = u64> + '_ {
        self.channels.iter().map(|c| c.overloads)
    }

    /// Per channel: stuck runs and the samples in them.
    pub fn stuck(&self) -> impl Iterator<Item = (u64, u64)> + '_ {
        self.channels.iter().map(|c| (c.stuck_runs, c.stuck_samples))
    }

    /// Per channel: whether it has a full scale to check.
    pub fn full_scales(&self) -> impl Iterator<Item = FullScale> + '_ {
        self.channels.iter().map(|c| c.full_scale)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn overloads_are_counted_per_sample_and_begin_once_per_run() {
        let mut d = OverloadDetector::new(vec![FullScale::Counts(32767.0), FullScale::Si(0.5)], 100);
        // 0.98 * 32767 = 32111.66: 32112 is over, 32111 is not.
        let raws = [0.0, 32111.0, 32112.0, -32767.0, 5.0, -32112.0];
        let steps: Vec<_> = raws.iter().map(|&r| d.observe(0, r * 1e-4, r)).collect();
        let over: Vec<_> = steps.iter().map(|s| s.overload).collect();
        let began: Vec<_> = steps.iter().map(|s| s.overload_began).collect();
        assert_eq!(over, [false, false, true, true, false, true]);
        assert_eq!(began, [false, false, true, false, false, true]);
        // The SI full scale: 0.49 is at 98 % of 0.5.
        for v in [0.48, 0.49, 0.6, -0.1] {
            d.observe(1, v, v * 1000.0);
        }
        assert_eq!(d.overloads().collect::<Vec<_>>(), vec![3, 2]);
    }

    #[test]
    fn a_held_value_is_one_stuck_run_once_it_lasts_long_enough() {
        let mut d = OverloadDetector::new(vec![FullScale::None], 4);
        // 3 of one value: not stuck; then 6 of another: one run of 6 samples; then noise.
        let raws = [1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 3.0, 4.0];
        let steps: Vec<_> = raws.iter().map(|&r| d.observe(0, r, r)).collect();
        let began: Vec<_> = steps.iter().map(|s| s.stuck_began).collect();
        assert_eq!(began.iter().filter(|&&b| b).count(), 1);
        assert!(began[6]);
        assert_eq!(d.stuck().next(), Some((1, 6)));
        assert_eq!(d.overloads().next(), Some(0));
    }
}
