//! The numeric core of the limits: one channel's zone (normal, warn, alarm) as a pure state
//! machine over its samples, with hysteresis. No I/O, no clock: values in, crossings out.
//!
//! The rule, for a channel with levels above (`warn_above` < `alarm_above`) and/or below
//! (`alarm_below` < `warn_below`) and a hysteresis `h` >= 0 (all in the channel's SI unit, of
//! `|x|` with `abs`):
//! - a sample *enters* a zone when it is strictly beyond the zone's level: alarm when
//!   `x > alarm_above` or `x < alarm_below`, else warn when `x > warn_above` or `x < warn_below`;
//! - a zone is *held* while the sample has not come back by the hysteresis: alarm while
//!   `x > alarm_above - h` or `x < alarm_below + h`, warn while `x > warn_above - h` or
//!   `x < warn_below + h`;
//! - the new zone is the higher of the one entered and the one held (the held one judged from
//!   the current zone down: from alarm, warn may still be held).
//!
//! Every change of zone is one [`Crossing`]. A non-finite sample changes nothing.

/// How far out of range a channel is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub enum Zone {
    #[default]
    Normal,
    Warn,
    Alarm,
}

impl Zone {
    pub fn name(self) -> &'static str {
        match self {
            Zone::Normal => "normal",
            Zone::Warn => "WARN",
            Zone::Alarm => "ALARM",
        }
    }
}

/// One channel's levels [SI unit of the channel]. Levels that are not set are `None`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Levels {
    pub warn_above: Option<f64>,
    pub alarm_above: Option<f64>,
    pub warn_below: Option<f64>,
    pub alarm_below: Option<f64>,
    /// How far back past a level a sample must come to leave its zone (>= 0).
    pub hysteresis: f64,
    /// Judge `|x|` rather than `x`.
    pub abs: bool,
}

/// A change of zone at one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    pub from: Zone,
    pub to: Zone,
    /// The sample that made it, as given (not its magnitude).
    pub value: f64,
    /// The level it went beyond (entering) or came back from (leaving).
    pub level: f64,
    /// True for a level above (`*_above`), false for one below.
    pub above: bool,
}

/// One channel's state: its levels and its zone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitState {
    pub levels: Levels,
    pub zone: Zone,
}

impl LimitState {
    pub fn new(levels: Levels) -> Self {
        Self {
            levels,
            zone: Zone::Normal,
        }
    }

    /// The zone after `value`, and the crossing if it changed.
    pub fn step(&mut self, value: f64) -> Option<Crossing> {
        if !value.is_finite() {
            return None;
        }
        let l = &self.levels;
        let x = if l.abs { value.abs() } else { value };
        let h = l.hysteresis;
        let over = |level: Option<f64>, margin: f64| level.is_some_and(|a| x > a - margin);
        let under = |level: Option<f64>, margin: f64| level.is_some_and(|b| x < b + margin);
        let entered = if over(l.alarm_above, 0.0) || under(l.alarm_below, 0.0) {
            Zone::Alarm
        } else if over(l.warn_above, 0.0) || under(l.warn_below, 0.0) {
            Zone::Warn
        } else {
            Zone::Normal
        };
        let held = match self.zone {
            Zone::Alarm if over(l.alarm_above, h) || under(l.alarm_below, h) => Zone::Alarm,
            Zone::Alarm | Zone::Warn if over(l.warn_above, h) || under(l.warn_below, h) => Zone::Warn,
            _ => Zone::Normal,
        };
        let to = entered.max(held);
        if to == self.zone {
            return None;
        }
        let from = std::mem::replace(&mut self.zone, to);
        // The level the crossing concerns: that of the higher of the two zones (the one
        // entered, or the one come back from), on the side the sample is.
        let (lvl_above, lvl_below) = match to.max(from) {
            Zone::Alarm => (l.alarm_above, l.alarm_below),
            _ => (l.warn_above, l.warn_below),
        };
        let (level, above) = match (lvl_above, lvl_below) {
            (Some(a), Some(b)) if x > 0.5 * (a + b) => (a, true),
            (Some(_), Some(b)) => (b, false),
            (Some(a), None) => (a, true),
            (None, Some(b)) => (b, false),
            (None, None) => (f64::NAN, true),
        };
        Some(Crossing {
            from,
            to,
            value,
            level,
            above,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn above(warn: f64, alarm: f64, h: f64) -> LimitState {
        LimitState::new(Levels {
            warn_above: Some(warn),
            alarm_above: Some(alarm),
            hysteresis: h,
            ..Levels::default()
        })
    }

    /// The zones after each value, and the indices where they changed.
    fn run(s: &mut LimitState, xs: &[f64]) -> Vec<(usize, Zone, Zone)> {
        xs.iter()
            .enumerate()
            .filter_map(|(i, &x)| s.step(x).map(|c| (i, c.from, c.to)))
            .collect()
    }

    #[test]
    fn chatter_inside_the_hysteresis_is_one_crossing_each_way() {
        use Zone::*;
        // warn above 1.0, alarm above 2.0, hysteresis 0.1: by hand, sample by sample.
        let mut s = above(1.0, 2.0, 0.1);
        let xs = [
            0.5,  // 0 normal
            1.0,  // 1 at the level: not beyond it
            1.01, // 2 -> warn
            0.95, // 3 held (> 0.9)
            1.05, // 4 still warn
            0.91, // 5 held
            0.9,  // 6 not > 0.9: -> normal
            1.2,  // 7 -> warn
            2.5,  // 8 -> alarm
            1.95, // 9 held (> 1.9)
            2.01, // 10 alarm
            1.9,  // 11 -> warn (alarm not held, warn held)
            0.85, // 12 -> normal
            3.0,  // 13 -> alarm straight from normal
            0.0,  // 14 -> normal straight from alarm
        ];
        assert_eq!(
            run(&mut s, &xs),
            vec![
                (2, Normal, Warn),
                (6, Warn, Normal),
                (7, Normal, Warn),
                (8, Warn, Alarm),
                (11, Alarm, Warn),
                (12, Warn, Normal),
                (13, Normal, Alarm),
                (14, Alarm, Normal),
            ]
        );
    }

    #[test]
    fn levels_below_and_magnitudes_mirror_the_rule() {
        use Zone::*;
        let mut s = LimitState::new(Levels {
            warn_below: Some(-1.0),
            alarm_below: Some(-2.0),
            hysteresis: 0.25,
            ..Levels::default()
        });
        let xs = [0.0, -1.1, -0.8, -0.74, -2.1, -1.8, -1.7, 5.0];
        // -1.1 warn; -0.8 held (< -0.75); -0.74 normal; -2.1 alarm; -1.8 held (< -1.75);
        // -1.7 warn (held: < -0.75); 5.0 normal.
        assert_eq!(
            run(&mut s, &xs),
            vec![
                (1, Normal, Warn),
                (3, Warn, Normal),
                (4, Normal, Alarm),
                (6, Alarm, Warn),
                (7, Warn, Normal)
            ]
        );
        let mut s = LimitState::new(Levels {
            warn_above: Some(1.0),
            hysteresis: 0.0,
            abs: true,
            ..Levels::default()
        });
        let c: Vec<_> = [0.5, -1.5, -0.5, 1.5].iter().filter_map(|&x| s.step(x)).collect();
        assert_eq!(c.len(), 3);
        assert_eq!(
            (c[0].value, c[0].to, c[0].level, c[0].above),
            (-1.5, Warn, 1.0, true)
        );
        assert_eq!(c[1].to, Normal);
        assert_eq!(c[2].to, Warn);
    }

    #[test]
    fn a_non_finite_sample_changes_nothing() {
        let mut s = above(1.0, 2.0, 0.1);
        assert!(s.step(1.5).is_some());
        assert_eq!(s.step(f64::NAN), None);
        assert_eq!(s.step(f64::INFINITY), None);
        assert_eq!(s.zone, Zone::Warn);
    }
}
