//! A long recording analysed chunk by chunk (feature `cli`): when to stream
//! ([`StreamMode`]), and the passes through a recording's column batches that compute what
//! the commands would compute from the whole columns, added in the same order so that the
//! results are the same to the last bit. Memory is a few column batches and the Welch sums,
//! whatever the length of the recording.
//!
//! What does not stream: the median average (every segment's spectrum is needed at once) and
//! the resampling of a non-uniform record; both read the whole record into memory.

use datasets::{ColumnBatches, Columns, Recording, TimeRange};
use rayon::prelude::*;

use crate::error::{AnalysisError, Result};
use crate::gate::{Gate, PieceCursor, feed_piece};
use crate::sampling::SamplingReport;
use crate::spectral::{CrossSpectra, WelchSettings, WelchStream};

/// The memory a channel's columns may take before they are streamed ([`StreamMode::Auto`]):
/// 1 GiB (a 10 M-frame run of two fields, 480 MB, is read whole: one pass instead of the
/// streamed two; a 24 h run at 1 kHz streams).
pub const STREAM_BUDGET_BYTES: u64 = 1 << 30;

/// Whether a channel is read whole into memory or streamed chunk by chunk. The results do
/// not depend on the choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StreamMode {
    /// Streamed when the columns would take more than [`STREAM_BUDGET_BYTES`].
    #[default]
    Auto,
    Always,
    Never,
}

impl StreamMode {
    /// Whether a channel of `frames` frames of `fields` fields is streamed: its columns (the
    /// fields, the two times, the counter and the device time, 8 bytes each) against the
    /// budget.
    pub fn streams(self, frames: u64, fields: usize) -> bool {
        match self {
            StreamMode::Always => true,
            StreamMode::Never => false,
            StreamMode::Auto => {
                frames.saturating_mul(fields as u64 + 4).saturating_mul(8) > STREAM_BUDGET_BYTES
            }
        }
    }
}

/// The neutral element of `Iterator::sum` for `f64`, so that a sum continued piece by piece
/// (`fold` from it) is bit for bit the sum over the whole.
fn zero_sum() -> f64 {
    std::iter::empty::<f64>().sum()
}

/// A sequential sum fed in pieces: over the concatenation, bit for bit `iter().sum()`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sum(pub f64);

impl Sum {
    pub fn new() -> Self {
        Sum(zero_sum())
    }
    pub fn add(&mut self, values: impl Iterator<Item = f64>) {
        self.0 = values.fold(self.0, |a, b| a + b);
    }
}

/// A channel's frames batch after batch, in file order, as slices of any length.
struct Cursor<'a> {
    batches: ColumnBatches<'a>,
    buf: Columns,
    at: usize,
}

impl<'a> Cursor<'a> {
    fn new(rec: &'a Recording, topic: &str) -> Result<Self> {
        Ok(Self {
            batches: rec.column_batches(topic, TimeRange::ALL)?,
            buf: Columns::default(),
            at: 0,
        })
    }

    /// Frames left in the buffer, reading the next batch when it is used up; 0 at the end.
    fn fill(&mut self) -> Result<usize> {
        while self.at == self.buf.len() {
            match self.batches.next() {
                None => return Ok(0),
                Some(c) => {
                    self.buf = c?;
                    self.at = 0;
                }
            }
        }
        Ok(self.buf.len() - self.at)
    }

    fn piece(&self, n: usize) -> Piece<'_> {
        let r = self.at..self.at + n;
        Piece {
            seq: &self.buf.seq[r.clone()],
            t_s: &self.buf.device_time_s[r.clone()],
            fields: self.buf.fields.iter().map(|f| &f.2[r.clone()]).collect(),
        }
    }
}

/// Consecutive frames of a channel: counter, device time, and each field (layout order).
pub(crate) struct Piece<'a> {
    pub seq: &'a [u64],
    pub t_s: &'a [f64],
    pub fields: Vec<&'a [f64]>,
}

/// Goes through channel `topic` of `rec` in file order; with `sim`, through that channel of
/// a second recording in step, frame for frame (`f` gets the simulated frames beside the
/// measured ones while there are any).
pub(crate) fn pass(
    rec: &Recording,
    topic: &str,
    sim: Option<(&Recording, &str)>,
    mut f: impl FnMut(&Piece<'_>, Option<&Piece<'_>>) -> Result<()>,
) -> Result<()> {
    let mut m = Cursor::new(rec, topic)?;
    let mut s = sim.map(|(r, t)| Cursor::new(r, t)).transpose()?;
    loop {
        let left = m.fill()?;
        if left == 0 {
            return Ok(());
        }
        let (n, with_sim) = match s.as_mut() {
            Some(s) => match s.fill()? {
                0 => (left, false),
                k => (left.min(k), true),
            },
            None => (left, false),
        };
        let sp = s.as_ref().filter(|_| with_sim).map(|s| s.piece(n));
        f(&m.piece(n), sp.as_ref())?;
        m.at += n;
        if let Some(s) = s.as_mut().filter(|_| with_sim) {
            s.at += n;
        }
    }
}

/// The last frame of `topic` in file order, looked for among the frames at the recording's
/// last log time and later (a guess that [`check_sampling`] verifies); `None` if there are
/// none there.
pub(crate) fn last_frame_guess(rec: &Recording, topic: &str) -> Result<Option<(u64, f64)>> {
    let Some((_, last_ns)) = rec.time_bounds() else {
        return Ok(None);
    };
    let mut last = None;
    for b in rec.column_batches(topic, TimeRange::new(last_ns, u64::MAX))? {
        let b = b?;
        if let (Some(s), Some(t)) = (b.seq.last(), b.device_time_s.last()) {
            last = Some((*s, *t));
        }
    }
    Ok(last)
}

/// What one pass of the sampling check found, and the first frames (`head` of them).
pub(crate) struct SamplingPass {
    pub report: SamplingReport,
    pub head: Columns,
    /// With events (the gate): the fault map of every frame, clock steps included.
    pub faults: Option<datasets::FaultMap>,
}

/// [`crate::sampling::check`] of channel `topic` streamed, with `last` the counter and device
/// time of the last frame assumed (the grid needs them from the start); `Ok(Err(Some(last)))`
/// with the true last frame when the assumption was wrong (then run it again with that),
/// `Ok(Err(None))` when the channel has fewer than two frames. Keeps the first
/// `head(fs_hz)` frames.
pub(crate) fn check_sampling(
    rec: &Recording,
    topic: &str,
    last: (u64, f64),
    tolerance: f64,
    head: impl Fn(f64) -> usize,
    events: Option<&[datasets::Event]>,
) -> Result<std::result::Result<SamplingPass, Option<(u64, f64)>>> {
    let mut scanner = events.map(datasets::FaultScanner::new);
    let mut clock: Option<crate::sampling::ClockCheck> = None;
    let mut steps = Vec::new();
    let layout = &rec.channel(topic)?.layout;
    let mut kept = Columns::with_capacity(layout, 0);
    let mut first = true;
    let (mut s0, mut t0, mut dt, mut fs_hz, mut head_len) = (0, 0.0, 0.0, 0.0, 0);
    let mut prev: Option<u64> = None;
    let mut i = 0usize;
    let mut gaps = Vec::new();
    let (mut missing, mut repeats) = (0u64, 0usize);
    let (mut max_dev, mut sum2) = (0.0f64, 0.0);
    let mut end = None;
    pass(rec, topic, None, |p, _| {
        if first {
            first = false;
            (s0, t0) = (p.seq[0], p.t_s[0]);
            let (s1, span) = (last.0, last.1 - t0);
            fs_hz = if s1 > s0 && span > 0.0 {
                (s1 - s0) as f64 / span
            } else {
                0.0
            };
            dt = if fs_hz > 0.0 { 1.0 / fs_hz } else { 0.0 };
            head_len = head(fs_hz);
            if scanner.is_some() {
                clock = Some(crate::sampling::ClockCheck::new(fs_hz, tolerance));
            }
        }
        if let Some(sc) = scanner.as_mut() {
            sc.push(p.seq, p.t_s);
        }
        if let Some(c) = clock.as_mut() {
            c.push(p.seq, p.t_s, &mut steps);
        }
        for (k, (&s, &t)) in p.seq.iter().zip(p.t_s).enumerate() {
            if let Some(w0) = prev {
                if s <= w0 {
                    repeats += 1;
                } else if s > w0 + 1 {
                    gaps.push((i + k, w0, s));
                    missing += s - w0 - 1;
                }
            }
            prev = Some(s);
            let grid = t0 + (s.wrapping_sub(s0)) as f64 * dt;
            let d = (t - grid).abs();
            max_dev = max_dev.max(d);
            sum2 += d * d;
        }
        let take = head_len.saturating_sub(kept.len()).min(p.seq.len());
        if take > 0 {
            let mut c = Columns::with_capacity(layout, take);
            c.seq.extend_from_slice(&p.seq[..take]);
            c.device_time_s.extend_from_slice(&p.t_s[..take]);
            for (col, v) in c.fields.iter_mut().zip(&p.fields) {
                col.2.extend_from_slice(&v[..take]);
            }
            kept.append(c);
        }
        i += p.seq.len();
        end = Some((p.seq[p.seq.len() - 1], p.t_s[p.t_s.len() - 1]));
        Ok(())
    })?;
    let Some(end) = end.filter(|_| i >= 2) else {
        return Ok(Err(None));
    };
    if end.0 != last.0 || end.1.to_bits() != last.1.to_bits() {
        return Ok(Err(Some(end)));
    }
    Ok(Ok(SamplingPass {
        report: SamplingReport {
            samples: i,
            fs_hz,
            gaps,
            missing,
            repeats,
            max_deviation_s: max_dev,
            rms_deviation_s: (sum2 / i as f64).sqrt(),
            tolerance,
        },
        head: kept,
        faults: scanner.map(|sc| {
            let mut map = sc.finish();
            for at in steps {
                map.add_break(at, datasets::BreakKind::Clock);
            }
            map
        }),
    }))
}

/// One signal's whole-record values as the commands use them.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Moments {
    pub all_zero: bool,
    pub sum: Sum,
    pub sum_sq: Sum,
    pub peak: f64,
}

impl Moments {
    pub fn new() -> Self {
        Moments {
            all_zero: true,
            sum: Sum::new(),
            sum_sq: Sum::new(),
            peak: 0.0,
        }
    }
    pub fn add(&mut self, v: &[f64]) {
        self.all_zero = self.all_zero && v.iter().all(|a| *a == 0.0);
        self.sum.add(v.iter().copied());
        self.sum_sq.add(v.iter().map(|a| a * a));
        self.peak = v.iter().fold(self.peak, |m, x| m.max(x.abs()));
    }
}

/// One field's auto spectra (`Welch::cross(x, x)`, with its error) and moments.
pub(crate) type AutoSpectrum = (Result<CrossSpectra>, Moments);

/// The auto spectra (and moments) of the fields at `fields` (layout indices; `None` for one
/// that is not there) of channel `topic`, streamed: each field's `Welch::cross(x, x)` and
/// [`Moments`], in the order given.
pub(crate) fn auto_spectra(
    rec: &Recording,
    topic: &str,
    fields: &[Option<usize>],
    ws: WelchSettings,
    gates: Option<&[Gate]>,
) -> Result<Vec<Option<AutoSpectrum>>> {
    let present: Vec<usize> = fields.iter().flatten().copied().collect();
    let mut accs: Vec<(WelchStream, Moments, Option<PieceCursor>)> = present
        .iter()
        .enumerate()
        .map(|(k, _)| {
            let cursor = gates.and_then(|g| g.get(k)).map(PieceCursor::new);
            Ok((WelchStream::new(ws)?, Moments::new(), cursor))
        })
        .collect::<Result<_>>()?;
    pass(rec, topic, None, |p, _| {
        accs.par_iter_mut()
            .zip(&present)
            .try_for_each(|((w, m, cursor), &f)| {
                let v = p.fields[f];
                m.add(v);
                match cursor {
                    Some(c) => c
                        .cut(v.len())
                        .iter()
                        .try_for_each(|piece| feed_piece(w, piece, v, v)),
                    None => w.feed(v, v),
                }
            })
    })?;
    let mut done = accs.into_iter().map(|(w, m, _)| (w.finish(), m));
    Ok(fields.iter().map(|f| f.and_then(|_| done.next())).collect())
}

/// What the transmission commands (`frf`, `metrics`, `report`) need from the whole record:
/// input x and output y of the measured channel, and the simulated output ys.
pub(crate) struct Transmission {
    pub x: Moments,
    pub y: Moments,
    /// `Welch::cross(x, y)` (an error without settings: [`no_settings`]); gated, over the
    /// gate's pieces.
    pub cross: Result<CrossSpectra>,
    pub sim: Option<SimulatedPass>,
}

/// The simulated side of [`Transmission`]: only meaningful when the frames are the measured
/// ones (`same_frames`).
pub(crate) struct SimulatedPass {
    pub same_frames: bool,
    pub ys: Moments,
    /// `Welch::cross(x, ys)` (an error without settings: [`no_settings`]).
    pub cross: Result<CrossSpectra>,
    /// Sum of (y - ys)^2.
    pub fit_num: Sum,
    /// Centred sums, the second pass: (y - mean y)^2 as `powi(2)` (the fit), and ys's.
    pub fit_den: Sum,
    pub centred_ys: Sum,
    /// The first frames of the simulated channel's fields.
    pub head: Vec<Vec<f64>>,
}

/// The error in place of a cross spectrum when the pass had no settings: the caller meets the
/// settings' own error first.
pub(crate) fn no_settings() -> AnalysisError {
    AnalysisError::BadSetting {
        name: "nperseg",
        reason: "no valid Welch settings".into(),
    }
}

/// The measured channel's centred sums, the second pass.
pub(crate) struct Centred {
    pub x: Sum,
    pub y: Sum,
}

/// The passes of the transmission commands: the Welch sums and the moments; with `centred`
/// a second pass for the sums about the means (the fit and the RMS attenuation). `x`, `y` are
/// layout indices of the measured channel; `sim` the simulated recording, its channel, the
/// layout index of its output and its frame count; `head` frames of the simulated fields are
/// kept.
#[allow(clippy::too_many_arguments)]
pub(crate) fn transmission(
    rec: &Recording,
    topic: &str,
    (x, y): (usize, usize),
    frames: usize,
    sim: Option<(&Recording, &str, usize, usize)>,
    ws: Option<WelchSettings>,
    centred: bool,
    head: usize,
    gate: Option<&Gate>,
) -> Result<(Transmission, Option<Centred>)> {
    let mut cursor = gate.map(PieceCursor::new);
    let mut t = Transmission {
        x: Moments::new(),
        y: Moments::new(),
        cross: Err(no_settings()),
        sim: None,
    };
    let mut w = ws.map(WelchStream::new).transpose()?;
    // The simulated frames are read beside the measured ones only if there are as many.
    let sim = sim.filter(|s| s.3 == frames);
    let mut sp = sim.map(|_| SimulatedPass {
        same_frames: true,
        ys: Moments::new(),
        cross: Err(no_settings()),
        fit_num: Sum::new(),
        fit_den: Sum::new(),
        centred_ys: Sum::new(),
        head: Vec::new(),
    });
    let mut ws_sim = match (&sp, ws) {
        (Some(_), Some(ws)) => Some(WelchStream::new(ws)?),
        _ => None,
    };
    let sim_rec = sim.map(|s| (s.0, s.1));
    let ys_index = sim.map_or(0, |s| s.2);
    pass(rec, topic, sim_rec, |m, s| {
        let (xv, yv) = (m.fields[x], m.fields[y]);
        let sims = match (sp.as_mut(), s) {
            (Some(sp), Some(s)) if sp.same_frames && s.seq == m.seq => Some((sp, s)),
            (Some(sp), _) => {
                sp.same_frames = false;
                None
            }
            _ => None,
        };
        let ys = sims.as_ref().map(|(_, s)| s.fields[ys_index]);
        let cuts = cursor.as_mut().map(|c| c.cut(xv.len()));
        let feed = |w: &mut WelchStream, y: &[f64]| match &cuts {
            Some(cuts) => cuts.iter().try_for_each(|piece| feed_piece(w, piece, xv, y)),
            None => w.feed(xv, y),
        };
        let (a, b) = rayon::join(
            || -> Result<()> {
                t.x.add(xv);
                t.y.add(yv);
                w.as_mut().map_or(Ok(()), |w| feed(w, yv))
            },
            || -> Result<()> {
                if let (Some(ys), Some(w)) = (ys, ws_sim.as_mut()) {
                    feed(w, ys)?;
                }
                Ok(())
            },
        );
        a?;
        b?;
        if let (Some((sp, s)), Some(ys)) = (sims, ys) {
            sp.ys.add(ys);
            sp.fit_num.add(yv.iter().zip(ys).map(|(y, m)| (y - m).powi(2)));
            if sp.head.is_empty() {
                sp.head = vec![Vec::new(); s.fields.len()];
            }
            let take = head.saturating_sub(sp.head[0].len()).min(ys.len());
            for (h, v) in sp.head.iter_mut().zip(&s.fields) {
                h.extend_from_slice(&v[..take]);
            }
        }
        Ok(())
    })?;
    if let Some(w) = w {
        t.cross = w.finish();
    }
    if let (Some(sp), Some(w)) = (sp.as_mut(), ws_sim) {
        sp.cross = w.finish();
    }
    let mut c = None;
    if centred {
        let n = frames.max(1) as f64;
        let (mx, my) = (t.x.sum.0 / n, t.y.sum.0 / n);
        let mys = sp.as_ref().map_or(0.0, |s| s.ys.sum.0 / n);
        let mut cx = Sum::new();
        let mut cy = Sum::new();
        let with_sim = sp.as_ref().is_some_and(|s| s.same_frames);
        pass(rec, topic, sim_rec.filter(|_| with_sim), |m, s| {
            let (xv, yv) = (m.fields[x], m.fields[y]);
            cx.add(xv.iter().map(|v| v - mx).map(|v| v * v));
            cy.add(yv.iter().map(|v| v - my).map(|v| v * v));
            if let (Some(sp), Some(s)) = (sp.as_mut(), s) {
                let ys = s.fields[ys_index];
                sp.fit_den.add(yv.iter().map(|y| (y - my).powi(2)));
                sp.centred_ys.add(ys.iter().map(|v| v - mys).map(|v| v * v));
            }
            Ok(())
        })?;
        c = Some(Centred { x: cx, y: cy });
    }
    t.sim = sp;
    Ok((t, c))
}
