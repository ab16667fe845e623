//! Triggered capture (`acquire --trigger 'CHANNEL > LEVEL'`): a pure state machine over one
//! channel's samples that decides, sample by sample, what is recorded. No I/O and no clock: the
//! logger feeds it every sample it receives, in order, and writes what comes out as captured.
//!
//! The definitions, exact to the sample:
//! - **Arming**: a rising trigger (`>`) arms on a sample at or below `LEVEL - HYSTERESIS`, a
//!   falling one (`<`) on a sample at or above `LEVEL + HYSTERESIS`. The default hysteresis is
//!   [`DEFAULT_HYSTERESIS_SHARE`] of `|LEVEL|` (0 for a level of 0: then give one).
//! - **Firing**: an armed trigger fires on the first sample beyond the level (`> LEVEL`, or
//!   `< LEVEL`): the trigger sample. It fires only with `pre` samples buffered since the run
//!   began or the last capture ended, so that every capture is whole; a crossing before that
//!   disarms it (the signal must come back to arm again).
//! - **A capture** is the `pre = round(pretrigger * fs)` samples before the trigger sample, the
//!   trigger sample and the `post - 1` samples after it, `post = round(posttrigger * fs)`:
//!   `pre + post` samples, the device time `[t - pretrigger, t + posttrigger)` of the trigger
//!   sample's `t`. Samples count as received: a frame the link lost is not made up for.
//! - **Rearm**: after a capture the trigger waits to arm again, until `rearm` captures are
//!   taken; then it is done, and every later sample is not captured.
//!
//! A NaN never arms or fires.

use std::collections::VecDeque;
use std::time::Duration;

use crate::error::{AcquireError, Result};

/// The default hysteresis, as a share of `|LEVEL|`.
pub const DEFAULT_HYSTERESIS_SHARE: f64 = 0.1;

/// Which way the level is crossed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slope {
    /// `CHANNEL > LEVEL`: from below to above.
    Rising,
    /// `CHANNEL < LEVEL`: from above to below.
    Falling,
}

impl Slope {
    pub fn name(self) -> &'static str {
        match self {
            Self::Rising => "rising",
            Self::Falling => "falling",
        }
    }
    fn symbol(self) -> char {
        match self {
            Self::Rising => '>',
            Self::Falling => '<',
        }
    }
}

/// `CHANNEL > LEVEL` or `CHANNEL < LEVEL`.
#[derive(Debug, Clone, PartialEq)]
pub struct Condition {
    pub channel: String,
    pub slope: Slope,
    pub level: f64,
}

impl Condition {
    /// Parses `CHANNEL > LEVEL` (spaces optional); the channel is checked against the rig's
    /// fields later, when its descriptor is known ([`Condition::channel_index`]).
    pub fn parse(text: &str) -> Result<Self> {
        let bad = |reason: String| AcquireError::Setting {
            name: "trigger",
            reason: format!("{text:?}: {reason}"),
        };
        let at = text
            .find(['>', '<'])
            .ok_or_else(|| bad("not CHANNEL > LEVEL or CHANNEL < LEVEL".into()))?;
        let (channel, rest) = (text[..at].trim(), &text[at..]);
        let slope = if rest.starts_with('>') {
            Slope::Rising
        } else {
            Slope::Falling
        };
        let level_text = rest[1..].trim();
        if level_text.starts_with(['=', '>', '<']) {
            return Err(bad("only > (rising) and < (falling) are triggers".into()));
        }
        if channel.is_empty() || !channel.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(bad(format!("{channel:?} is not a channel name")));
        }
        let level: f64 = level_text
            .parse()
            .map_err(|_| bad(format!("{level_text:?} is not a number")))?;
        if !level.is_finite() {
            return Err(bad(format!("{level_text:?} is not a finite level")));
        }
        Ok(Self {
            channel: channel.to_owned(),
            slope,
            level,
        })
    }

    /// `frame_angle_rad > 0.005`
    pub fn text(&self) -> String {
        format!("{} {} {}", self.channel, self.slope.symbol(), self.level)
    }

    /// The channel's index among the rig's `fields`; an unknown channel names them.
    pub fn channel_index<'a>(&self, fields: impl Iterator<Item = &'a str> + Clone) -> Result<usize> {
        fields.clone().position(|f| f == self.channel).ok_or_else(|| {
            let names: Vec<&str> = fields.collect();
            AcquireError::Setting {
                name: "trigger",
                reason: format!(
                    "{} is not a channel of the rig ({})",
                    self.channel,
                    names.join(", ")
                ),
            }
        })
    }
}

/// The longest pre-trigger: its frames wait in memory until the trigger fires.
pub const MAX_PRETRIGGER: Duration = Duration::from_secs(60);

/// What the user asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct TriggerSettings {
    pub condition: Condition,
    /// `None`: [`DEFAULT_HYSTERESIS_SHARE`] of `|LEVEL|`.
    pub hysteresis: Option<f64>,
    pub pretrigger: Duration,
    pub posttrigger: Duration,
    /// Captures in the file; the run ends after the last one's post-trigger.
    pub rearm: u32,
}

impl TriggerSettings {
    /// Refuses a negative or non-finite hysteresis, an empty post-trigger and no captures.
    pub fn check(&self) -> Result<()> {
        let bad = |name: &'static str, reason: String| Err(AcquireError::Setting { name, reason });
        if let Some(h) = self.hysteresis
            && !(h.is_finite() && h >= 0.0)
        {
            return bad("hysteresis", format!("{h} (a finite value >= 0)"));
        }
        if self.pretrigger > MAX_PRETRIGGER {
            return bad(
                "pretrigger",
                format!(
                    "{} s (at most {} s: the pre-trigger is held in memory)",
                    self.pretrigger.as_secs_f64(),
                    MAX_PRETRIGGER.as_secs()
                ),
            );
        }
        if self.hysteresis() == 0.0 && self.hysteresis.is_none() {
            return bad(
                "hysteresis",
                "needed with a level of 0 (10 % of |LEVEL| is none: noise about the level would \
                 fire capture after capture)"
                    .into(),
            );
        }
        if self.posttrigger.is_zero() {
            return bad(
                "posttrigger",
                "0 s (the capture would hold no trigger sample)".into(),
            );
        }
        if self.rearm == 0 {
            return bad("rearm", "0 (at least one capture)".into());
        }
        Ok(())
    }

    pub fn hysteresis(&self) -> f64 {
        self.hysteresis
            .unwrap_or(DEFAULT_HYSTERESIS_SHARE * self.condition.level.abs())
    }

    /// `(pre, post)` samples at `fs_hz`; post at least 1 (the trigger sample).
    pub fn samples(&self, fs_hz: f64) -> (usize, usize) {
        let n = |d: Duration| (d.as_secs_f64() * fs_hz).round() as usize;
        (n(self.pretrigger), n(self.posttrigger).max(1))
    }

    /// The `trigger` metadata record at `fs_hz`, with the captures taken.
    pub fn record(&self, fs_hz: f64, captures: u32) -> datasets::TriggerRecord {
        let (pre, post) = self.samples(fs_hz);
        datasets::TriggerRecord {
            condition: self.condition.text(),
            channel: self.condition.channel.clone(),
            slope: self.condition.slope.name().into(),
            level: self.condition.level,
            hysteresis: self.hysteresis(),
            pretrigger_s: self.pretrigger.as_secs_f64(),
            posttrigger_s: self.posttrigger.as_secs_f64(),
            pre_samples: pre as u64,
            post_samples: post as u64,
            rearm: self.rearm,
            captures,
            cut: 0,
        }
    }
}

/// What becomes of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fate {
    Captured,
    NotCaptured,
}

/// The trigger state machine over items `T` (the logger's frames), see the module doc. Every
/// item fed comes out once, in the order fed, with its fate (pre-trigger items when the trigger
/// fires, or when they fall out of the ring).
#[derive(Debug, Clone)]
pub struct Trigger<T> {
    slope: Slope,
    level: f64,
    hysteresis: f64,
    pre: usize,
    post: usize,
    rearm: u32,
    ring: VecDeque<T>,
    armed: bool,
    /// Samples still to capture after the trigger sample.
    remaining: usize,
    captures: u32,
    /// Captures cut short by [`Trigger::interrupt`].
    cut: u32,
}

impl<T> Trigger<T> {
    /// The trigger of (checked) `settings` at `fs_hz`.
    pub fn new(settings: &TriggerSettings, fs_hz: f64) -> Self {
        let (pre, post) = settings.samples(fs_hz);
        Self {
            slope: settings.condition.slope,
            level: settings.condition.level,
            hysteresis: settings.hysteresis(),
            pre,
            post,
            rearm: settings.rearm,
            ring: VecDeque::with_capacity(pre.min(4096)),
            armed: false,
            remaining: 0,
            captures: 0,
            cut: 0,
        }
    }

    /// The link was lost: the samples around the loss are not contiguous, so the pre-trigger
    /// held is let go (none captured), the trigger must arm again, and a capture being taken
    /// is cut short: it stays in the count of captures taken but not of whole ones, so
    /// `rearm` still gets its whole captures.
    pub fn interrupt(&mut self, out: &mut impl FnMut(T, Fate)) {
        for held in self.ring.drain(..) {
            out(held, Fate::NotCaptured);
        }
        self.armed = false;
        if self.remaining > 0 {
            self.remaining = 0;
            self.cut += 1;
        }
    }

    /// Captures cut short by a lost link.
    pub fn cut(&self) -> u32 {
        self.cut
    }

    /// Captures taken (the one being taken included).
    pub fn captures(&self) -> u32 {
        self.captures
    }

    /// True after the last capture's last sample.
    pub fn done(&self) -> bool {
        self.captures - self.cut >= self.rearm && self.remaining == 0
    }

    /// One sample: `value` is the trigger channel's, `item` the frame. Returns the capture
    /// number (1-based) when this is a trigger sample.
    pub fn feed(&mut self, value: f64, item: T, out: &mut impl FnMut(T, Fate)) -> Option<u32> {
        if self.remaining > 0 {
            self.remaining -= 1;
            out(item, Fate::Captured);
            return None;
        }
        if self.done() {
            out(item, Fate::NotCaptured);
            return None;
        }
        let (beyond, other_side) = match self.slope {
            Slope::Rising => (value > self.level, value <= self.level - self.hysteresis),
            Slope::Falling => (value < self.level, value >= self.level + self.hysteresis),
        };
        let full = self.ring.len() == self.pre;
        if beyond {
            if self.armed && full {
                for held in self.ring.drain(..) {
                    out(held, Fate::Captured);
                }
                out(item, Fate::Captured);
                self.armed = false;
                self.remaining = self.post - 1;
                self.captures += 1;
                return Some(self.captures);
            }
            self.armed = false;
        } else if other_side {
            self.armed = true;
        }
        if self.pre == 0 {
            out(item, Fate::NotCaptured);
        } else {
            if full && let Some(old) = self.ring.pop_front() {
                out(old, Fate::NotCaptured);
            }
            self.ring.push_back(item);
        }
        None
    }

    /// The items still held (the run ended before another trigger): none was captured.
    pub fn finish(&mut self, out: &mut impl FnMut(T, Fate)) {
        for held in self.ring.drain(..) {
            out(held, Fate::NotCaptured);
        }
    }
}

/// A received frame, held until its fate is known.
#[derive(Debug, Clone)]
pub struct Held {
    pub seq: u64,
    pub device_time_s: f64,
    pub log_time_ns: u64,
    pub values: Vec<f64>,
}

/// The logger's trigger: the state machine over its frames, the channel it watches, and the
/// `trigger` event of each capture.
#[derive(Debug, Clone)]
pub struct Armed {
    settings: TriggerSettings,
    /// The watched channel's index in the frames' values.
    pub channel: usize,
    fs_hz: f64,
    machine: Trigger<Held>,
}

impl Armed {
    pub fn new(settings: &TriggerSettings, channel: usize, fs_hz: f64) -> Self {
        Self {
            settings: settings.clone(),
            channel,
            fs_hz,
            machine: Trigger::new(settings, fs_hz),
        }
    }

    /// Feeds one frame; `out` gets every frame whose fate is known (true: captured), in order,
    /// and its first error ends the feed. Returns the `trigger` event of a trigger sample.
    pub fn feed(
        &mut self,
        frame: Held,
        out: &mut impl FnMut(Held, bool) -> datasets::Result<()>,
    ) -> datasets::Result<Option<datasets::Event>> {
        let value = frame.values.get(self.channel).copied().unwrap_or(f64::NAN);
        let (at_ns, at_s) = (frame.log_time_ns, frame.device_time_s);
        let mut result = Ok(());
        let fired = self.machine.feed(value, frame, &mut |h, fate| {
            if result.is_ok() {
                result = out(h, fate == Fate::Captured);
            }
        });
        result?;
        Ok(fired.map(|n| {
            let (pre, post) = self.settings.samples(self.fs_hz);
            let c = &self.settings.condition;
            let mut e = datasets::Event::new(
                at_ns,
                datasets::EventKind::Trigger,
                datasets::Level::Info,
                format!(
                    "TRIGGER capture {n} of {}: {} ({}, {pre} samples before, {post} from the trigger sample)",
                    self.settings.rearm,
                    c.text(),
                    c.slope.name()
                ),
            );
            e.channel = Some(c.channel.clone());
            e.value = Some(c.level);
            e.device_time_s = Some(at_s);
            e
        }))
    }

    /// The frames still held in the pre-trigger ring, none captured.
    pub fn finish(&mut self, out: &mut impl FnMut(Held)) {
        self.machine.finish(&mut |h, _| out(h));
    }

    /// (whole captures taken, asked for)
    pub fn captures(&self) -> (u32, u32) {
        (self.machine.captures() - self.machine.cut(), self.settings.rearm)
    }

    /// The link was lost ([`Trigger::interrupt`]); `out` gets the frames let go.
    pub fn interrupt(&mut self, out: &mut impl FnMut(Held)) {
        self.machine.interrupt(&mut |h, _| out(h));
    }

    pub fn done(&self) -> bool {
        self.machine.done()
    }

    pub fn record(&self) -> datasets::TriggerRecord {
        let mut r = self.settings.record(self.fs_hz, self.machine.captures());
        r.cut = self.machine.cut();
        r
    }
}

#[cfg(test)]
#[path = "trigger_tests.rs"]
mod tests;
