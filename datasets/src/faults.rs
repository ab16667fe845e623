//! Where a recording is not clean, frame by frame: the map that integrity-gated averaging
//! (`analyze`, the dashboard, calibration's band fit) lays its segments around.
//!
//! Two things make a stretch untrustworthy, and the map keeps them apart:
//! - a **break** between two present frames: the device counter jumped (frames lost on the
//!   link or while the cable was out), went back or repeated, or a link fault (a CRC failure,
//!   a resync, a lost port) was recorded there in `/events`. Samples on either side are real,
//!   but no segment may span the break: the signal between them is unknown.
//! - an **overload run**: frames whose value on one channel was at or beyond 98 % of its full
//!   scale, from the recording's overload events (`acquire` writes one where a run begins,
//!   level error, and one where it ends, level info). Those frames are present but clipped.
//!
//! A frame index is a position among the channel's present frames, in file order (the index
//! into [`crate::Columns`]). A break `at` lies between frames `at - 1` and `at`.
//!
//! Events are placed by their device time (`device_time_s`): a link fault is stamped with the
//! last sample before it, so its break follows the first frame later than that; an overload
//! begins at the first frame at or after its time. An event without a device time cannot be
//! placed and is not used (the counter still shows any frame the fault cost).

use crate::{Event, EventKind, Level};
use std::ops::Range;

/// Why two neighbouring frames are not contiguous.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum BreakKind {
    /// The device counter jumped: frames are missing.
    Gap,
    /// The device counter went back or repeated (a device restart, a duplicated frame).
    Counter,
    /// A link fault event (CRC failure, resync, port lost or back) lies between them.
    Link,
    /// The device times leave the sampling grid there (found by the caller's check).
    Clock,
}

impl BreakKind {
    /// The word outputs use: `gap`, `counter`, `link`, `clock`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Gap => "gap",
            Self::Counter => "counter",
            Self::Link => "link",
            Self::Clock => "clock",
        }
    }
}

/// One break: between frames `at - 1` and `at`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Break {
    pub at: usize,
    pub kind: BreakKind,
    /// Frames the counter says are missing there (0 unless a gap).
    pub missing: u64,
}

/// Frames `frames` of the channel `channel` were overloaded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OverloadRun {
    pub channel: String,
    pub frames: Range<usize>,
}

/// The breaks and overload runs of one channel's frames.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FaultMap {
    /// Frames mapped.
    pub frames: usize,
    /// In frame order; at most one per position (the first kind found there: gap or counter
    /// before a link event at the same place).
    pub breaks: Vec<Break>,
    /// In order of their first frame.
    pub overloads: Vec<OverloadRun>,
}

impl FaultMap {
    /// The map of a whole channel: its counter, its device times and the run's events.
    pub fn of(seq: &[u64], device_time_s: &[f64], events: &[Event]) -> Self {
        let mut s = FaultScanner::new(events);
        s.push(seq, device_time_s);
        s.finish()
    }

    /// Nothing to gate.
    pub fn is_clean(&self) -> bool {
        self.breaks.is_empty() && self.overloads.is_empty()
    }

    /// Adds a break the caller found (a clock check), keeping the order; a position that
    /// already has one keeps it.
    pub fn add_break(&mut self, at: usize, kind: BreakKind) {
        if at == 0 || at >= self.frames {
            return;
        }
        match self.breaks.binary_search_by_key(&at, |b| b.at) {
            Ok(_) => {}
            Err(i) => self.breaks.insert(i, Break { at, kind, missing: 0 }),
        }
    }

    /// The overload runs on any of `channels` (all channels when it is empty).
    pub fn overloads_on<'a>(&'a self, channels: &'a [&str]) -> impl Iterator<Item = &'a OverloadRun> + 'a {
        self.overloads
            .iter()
            .filter(move |r| channels.is_empty() || channels.contains(&r.channel.as_str()))
    }

    /// The maximal runs of frames with no break inside and no overload on `channels` (all when
    /// empty): what segments may be laid on. Empty runs are left out.
    pub fn clean_pieces(&self, channels: &[&str]) -> Vec<Range<usize>> {
        // Cut points: each break, and each overload run's ends (its frames taken out).
        let mut bad: Vec<Range<usize>> = self.overloads_on(channels).map(|r| r.frames.clone()).collect();
        bad.sort_by_key(|r| r.start);
        let mut pieces = Vec::new();
        let mut breaks = self.breaks.iter().map(|b| b.at).peekable();
        let mut push = |from: usize, to: usize, pieces: &mut Vec<Range<usize>>| {
            // [from, to) without a bad frame: split at every break inside.
            let mut start = from;
            while let Some(&at) = breaks.peek() {
                if at > start && at < to {
                    pieces.push(start..at);
                    start = at;
                    breaks.next();
                } else if at <= start {
                    breaks.next();
                } else {
                    break;
                }
            }
            if to > start {
                pieces.push(start..to);
            }
        };
        let mut from = 0;
        for r in bad {
            if r.start > from {
                push(from, r.start.min(self.frames), &mut pieces);
            }
            from = from.max(r.end);
        }
        if from < self.frames {
            push(from, self.frames, &mut pieces);
        }
        pieces
    }
}

/// The map built batch by batch, for a recording read in chunks or a live run: frames pushed
/// in order, events given up front (a run's events are few and read first).
#[derive(Debug, Clone)]
pub struct FaultScanner {
    /// Link faults' device times, ascending.
    links: Vec<f64>,
    next_link: usize,
    /// Overload begins (`true`) and ends by device time, ascending, with their channel.
    overload_marks: Vec<(f64, bool, String)>,
    next_mark: usize,
    /// Open overload runs: channel and first frame.
    open: Vec<(String, usize)>,
    last_seq: Option<u64>,
    map: FaultMap,
}

impl FaultScanner {
    pub fn new(events: &[Event]) -> Self {
        let mut links: Vec<f64> = events
            .iter()
            .filter(|e| e.kind == EventKind::Fault)
            .filter_map(|e| e.device_time_s.filter(|t| t.is_finite()))
            .collect();
        links.sort_by(f64::total_cmp);
        let mut overload_marks: Vec<(f64, bool, String)> = events
            .iter()
            .filter(|e| e.kind == EventKind::Overload && matches!(e.level, Level::Error | Level::Info))
            .filter_map(|e| {
                let t = e.device_time_s.filter(|t| t.is_finite())?;
                Some((t, e.level == Level::Error, e.channel.clone()?))
            })
            .collect();
        // At one time an end before a begin: a run that ends where another begins.
        overload_marks.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        Self {
            links,
            next_link: 0,
            overload_marks,
            next_mark: 0,
            open: Vec::new(),
            last_seq: None,
            map: FaultMap::default(),
        }
    }

    /// The next frames, in file order.
    pub fn push(&mut self, seq: &[u64], device_time_s: &[f64]) {
        for (&s, &t) in seq.iter().zip(device_time_s) {
            let i = self.map.frames;
            // A link fault stamped before this frame's time lies between it and the last.
            let mut link = false;
            while self.links.get(self.next_link).is_some_and(|&tl| tl < t) {
                link = true;
                self.next_link += 1;
            }
            if let Some(last) = self.last_seq {
                let kind = if s == last.wrapping_add(1) {
                    None
                } else if s > last {
                    Some((BreakKind::Gap, s - last - 1))
                } else {
                    Some((BreakKind::Counter, 0))
                };
                if let Some((kind, missing)) = kind.or(link.then_some((BreakKind::Link, 0))) {
                    self.map.breaks.push(Break { at: i, kind, missing });
                }
            }
            while let Some((tm, begin, channel)) = self.overload_marks.get(self.next_mark)
                && *tm <= t
            {
                if *begin {
                    if !self.open.iter().any(|(c, _)| c == channel) {
                        self.open.push((channel.clone(), i));
                    }
                } else if let Some(k) = self.open.iter().position(|(c, _)| c == channel) {
                    let (channel, start) = self.open.swap_remove(k);
                    if i > start {
                        self.map.overloads.push(OverloadRun {
                            channel,
                            frames: start..i,
                        });
                    }
                }
                self.next_mark += 1;
            }
            self.last_seq = Some(s);
            self.map.frames += 1;
        }
    }

    /// Frames pushed so far.
    pub fn frames(&self) -> usize {
        self.map.frames
    }

    /// The map; an overload run still open runs to the last frame.
    pub fn finish(mut self) -> FaultMap {
        let n = self.map.frames;
        for (channel, start) in self.open.drain(..) {
            if n > start {
                self.map.overloads.push(OverloadRun {
                    channel,
                    frames: start..n,
                });
            }
        }
        self.map
            .overloads
            .sort_by_key(|r| (r.frames.start, r.channel.clone()));
        self.map
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn ev(kind: EventKind, level: Level, t: f64, channel: Option<&str>) -> Event {
        let mut e = Event::new(1, kind, level, "x");
        e.device_time_s = Some(t);
        e.channel = channel.map(str::to_owned);
        e
    }

    #[test]
    fn a_clean_record_is_one_piece() {
        let seq: Vec<u64> = (10..20).collect();
        let t: Vec<f64> = (0..10).map(f64::from).collect();
        let m = FaultMap::of(&seq, &t, &[]);
        assert!(m.is_clean());
        assert_eq!(m.clean_pieces(&[]), vec![0..10]);
    }

    #[test]
    fn counter_jumps_and_reversals_are_breaks_with_what_is_missing() {
        let seq = [0, 1, 2, 5, 6, 6, 7, 3, 4];
        let t: Vec<f64> = (0..9).map(f64::from).collect();
        let m = FaultMap::of(&seq, &t, &[]);
        assert_eq!(
            m.breaks,
            vec![
                Break {
                    at: 3,
                    kind: BreakKind::Gap,
                    missing: 2
                },
                Break {
                    at: 5,
                    kind: BreakKind::Counter,
                    missing: 0
                },
                Break {
                    at: 7,
                    kind: BreakKind::Counter,
                    missing: 0
                },
            ]
        );
        assert_eq!(m.clean_pieces(&[]), vec![0..3, 3..5, 5..7, 7..9]);
    }

    #[test]
    fn a_link_fault_breaks_after_the_sample_it_was_stamped_with() {
        let seq: Vec<u64> = (0..10).collect();
        let t: Vec<f64> = (0..10).map(f64::from).collect();
        // Stamped with sample 3's time: the fault lies between frames 3 and 4.
        let e = [ev(EventKind::Fault, Level::Warning, 3.0, None)];
        let m = FaultMap::of(&seq, &t, &e);
        assert_eq!(
            m.breaks,
            vec![Break {
                at: 4,
                kind: BreakKind::Link,
                missing: 0
            }]
        );
        assert_eq!(m.clean_pieces(&[]), vec![0..4, 4..10]);
        // A gap at the same place is named as the gap.
        let seq2 = [0, 1, 2, 3, 9, 10, 11, 12, 13, 14];
        let m = FaultMap::of(&seq2, &t, &e);
        assert_eq!(
            m.breaks,
            vec![Break {
                at: 4,
                kind: BreakKind::Gap,
                missing: 5
            }]
        );
    }

    #[test]
    fn overload_runs_take_their_frames_out_of_the_pieces_of_their_channel() {
        let seq: Vec<u64> = (0..20).collect();
        let t: Vec<f64> = (0..20).map(f64::from).collect();
        let e = [
            ev(EventKind::Overload, Level::Error, 5.0, Some("a")),
            ev(EventKind::Overload, Level::Info, 8.0, Some("a")),
            // A stuck run is not an overload.
            ev(EventKind::Overload, Level::Warning, 2.0, Some("a")),
            // Never ends: to the last frame.
            ev(EventKind::Overload, Level::Error, 17.0, Some("b")),
        ];
        let m = FaultMap::of(&seq, &t, &e);
        assert_eq!(
            m.overloads,
            vec![
                OverloadRun {
                    channel: "a".into(),
                    frames: 5..8
                },
                OverloadRun {
                    channel: "b".into(),
                    frames: 17..20
                },
            ]
        );
        assert_eq!(m.clean_pieces(&["a"]), vec![0..5, 8..20]);
        assert_eq!(m.clean_pieces(&["b"]), vec![0..17]);
        assert_eq!(m.clean_pieces(&[]), vec![0..5, 8..17]);
        assert_eq!(m.clean_pieces(&["c"]), vec![0..20]);
    }

    #[test]
    fn batches_give_the_map_of_the_whole() {
        let seq: Vec<u64> = (0..50).filter(|s| s % 13 != 0 || *s == 0).collect();
        let t: Vec<f64> = seq.iter().map(|&s| s as f64 * 0.1).collect();
        let e = [
            ev(EventKind::Fault, Level::Error, 2.05, None),
            ev(EventKind::Overload, Level::Error, 3.0, Some("a")),
            ev(EventKind::Overload, Level::Info, 3.3, Some("a")),
        ];
        let whole = FaultMap::of(&seq, &t, &e);
        for cut in [1, 7, 20, seq.len() - 1] {
            let mut s = FaultScanner::new(&e);
            s.push(&seq[..cut], &t[..cut]);
            s.push(&seq[cut..], &t[cut..]);
            assert_eq!(s.finish(), whole, "cut at {cut}");
        }
    }

    #[test]
    fn breaks_inside_overloads_and_added_breaks_keep_the_pieces_right() {
        let seq: Vec<u64> = (0..12).collect();
        let t: Vec<f64> = (0..12).map(f64::from).collect();
        let e = [
            ev(EventKind::Overload, Level::Error, 3.0, Some("a")),
            ev(EventKind::Overload, Level::Info, 6.0, Some("a")),
            ev(EventKind::Fault, Level::Warning, 4.0, None),
        ];
        let mut m = FaultMap::of(&seq, &t, &e);
        m.add_break(9, BreakKind::Clock);
        m.add_break(9, BreakKind::Gap);
        m.add_break(0, BreakKind::Clock);
        assert_eq!(
            m.breaks.iter().map(|b| (b.at, b.kind)).collect::<Vec<_>>(),
            [(5, BreakKind::Link), (9, BreakKind::Clock)]
        );
        assert_eq!(m.clean_pieces(&[]), vec![0..3, 6..9, 9..12]);
    }
}
