//! The base's motion from its samples: a C² cubic spline through the samples of the three
//! base channels, computed as a stream ([`BaseSplineStream`]), so that
//! a record read in batches gets its [`BaseSegment`]s as it goes, and the whole-record
//! function ([`base_spline`]) is the same stream run over all samples: bit for bit the same
//! segments however the record is split.
//!
//! The spline's second derivatives M solve a tridiagonal system (sample times may be
//! non-uniform). The forward elimination runs left to right as samples arrive, exactly as a
//! whole-record solve does; the back substitution of a block of [`BLOCK`] intervals starts
//! [`LOOKAHEAD`] knots further on, as if the spline ended there. A sample's influence on M
//! decays by about 2 − √3 ≈ 0.27 per knot, so 0.27⁶⁴ ≈ 1e-36 of the truncation reaches the
//! block: the streamed spline is the global one to rounding. Blocks are aligned to sample
//! indices, so the arithmetic does not depend on how the samples arrive. At the end
//! ([`BaseSplineStream::finish`]) the true end condition closes the system.
//!
//! **Ends.** With five samples or more the spline is clamped: its slope at each end is the
//! derivative there of the quartic through the five end samples (a one-sided difference of
//! order h⁴, on the samples' own times). Not-a-knot ends (SciPy's default) leave the second
//! derivative's error at the ends O(h²) with a constant eight times the interior's: 6e-3 of
//! a 15 Hz sine's acceleration at 1 kHz against 7.4e-4 inside. With the quartic's slopes the
//! ends are as accurate as the interior (8.3e-4 at worst over the sine's phases). The price
//! is noise: the end slope weighs the five samples by up to 4/h, so a sensor's white noise
//! reaches the first and last few accelerations a few times more than the interior's. Four
//! samples are one cubic (not-a-knot), three a parabola, two a line.

use crate::base_motion::BaseSegment;
use crate::error::{ReplayError, Result};

/// Samples of the quartic that gives a clamped end its slope.
const END_POINTS: usize = 5;

/// Knots beyond a block that its back substitution starts from.
pub const LOOKAHEAD: usize = 64;
/// Intervals emitted per back substitution.
pub const BLOCK: usize = 64;

/// The channel names of the three inputs, for errors (in `BaseSegment::c`'s order).
const CHANNELS: [&str; 3] = [
    vocab::field::BASE_Z_M,
    vocab::field::BASE_PITCH_RAD,
    vocab::field::BASE_ROLL_RAD,
];

/// One knot and its row of the forward-eliminated system (row j solves M_j; none for j = 0).
#[derive(Debug, Clone, Copy)]
struct Knot {
    t: f64,
    y: [f64; 3],
    /// c'_j and d'_j of the Thomas algorithm: M_j = d'_j − c'_j M_{j+1}.
    cp: f64,
    dp: [f64; 3],
}

/// The spline through samples pushed in batches; see the module's text.
#[derive(Debug, Clone, Default)]
pub struct BaseSplineStream {
    /// Knots from the first interval not yet emitted onwards.
    knots: std::collections::VecDeque<Knot>,
    /// Sample index of `knots[0]` (= the next interval to emit).
    first: usize,
    /// Samples pushed so far.
    pushed: usize,
    finished: bool,
    /// Rows eliminated so far (row j solves M_j); rows wait for [`END_POINTS`] samples.
    rows: usize,
    /// Second derivatives of a block's back substitution (reused).
    m: Vec<[f64; 3]>,
}

impl BaseSplineStream {
    pub fn new() -> Self {
        Self::default()
    }

    /// The method, for a replay's provenance.
    pub fn describe() -> String {
        format!(
            "base motion: C2 cubic spline through the samples, clamped ends with the slopes of the quartic through the {END_POINTS} end samples, streamed in blocks of {BLOCK} intervals with a lookahead of {LOOKAHEAD} samples"
        )
    }

    fn knot(&self, j: usize) -> &Knot {
        &self.knots[j - self.first]
    }

    /// Goes on through the next samples: times [s] (increasing, after the last pushed one)
    /// and the three base inputs [z0 (m), φ0 (rad), ψ0 (rad)] at them. `out` gets every
    /// interval's segment, in order, once the lookahead past its block is known.
    pub fn push(&mut self, t_s: &[f64], u: [&[f64]; 3], out: &mut impl FnMut(&BaseSegment)) -> Result<()> {
        if self.finished {
            return Err(ReplayError::Setting {
                name: "base motion",
                reason: "samples pushed after finish".into(),
            });
        }
        if let Some(k) = u.iter().position(|c| c.len() != t_s.len()) {
            return Err(ReplayError::Setting {
                name: "base motion",
                reason: format!("{} times but {} values of {}", t_s.len(), u[k].len(), CHANNELS[k]),
            });
        }
        for (i, &t) in t_s.iter().enumerate() {
            let index = self.pushed;
            let y = [u[0][i], u[1][i], u[2][i]];
            if !t.is_finite() {
                return Err(ReplayError::NonFinite {
                    index,
                    channel: "time",
                    value: t,
                });
            }
            if let Some(k) = y.iter().position(|v| !v.is_finite()) {
                return Err(ReplayError::NonFinite {
                    index,
                    channel: CHANNELS[k],
                    value: y[k],
                });
            }
            if let Some(last) = self.knots.back()
                && t.partial_cmp(&last.t) != Some(std::cmp::Ordering::Greater)
            {
                return Err(ReplayError::NonMonotonic {
                    index,
                    prev_s: last.t,
                    t_s: t,
                });
            }
            self.knots.push_back(Knot {
                t,
                y,
                cp: 0.0,
                dp: [0.0; 3],
            });
            self.pushed += 1;
            if self.pushed < END_POINTS {
                continue;
            }
            if self.rows == 0 {
                // The clamped first row: 2 h0 M_0 + h0 M_1 = 6 [(y1 − y0)/h0 − y'_0].
                let (k0, k1) = (*self.knot(0), *self.knot(1));
                let h0 = k1.t - k0.t;
                let slope = self.end_slope(0);
                let r = std::array::from_fn(|ch| 6.0 * ((k1.y[ch] - k0.y[ch]) / h0 - slope[ch]));
                self.set_row(0, 0.0, 2.0 * h0, h0, r);
                self.rows = 1;
            }
            // Rows up to index − 1 are known: a block [first, first + BLOCK) goes once the
            // last row reaches its last knot plus the lookahead.
            while self.rows < index {
                let row = self.rows;
                self.eliminate_row(row);
                self.rows += 1;
                if row >= self.first + BLOCK + LOOKAHEAD {
                    self.emit_block(row, None, out);
                }
            }
        }
        Ok(())
    }

    /// The slope at knot `j` (the first or the last) of the quartic through the
    /// [`END_POINTS`] samples at that end: Σ w_k y_k with w_k = L_k'(t_j) of the Lagrange basis.
    fn end_slope(&self, j: usize) -> [f64; 3] {
        let ks: Vec<usize> = if j == 0 {
            (0..END_POINTS).collect()
        } else {
            (j + 1 - END_POINTS..=j).collect()
        };
        let tj = self.knot(j).t;
        let mut slope = [0.0; 3];
        for &k in &ks {
            let tk = self.knot(k).t;
            let w = if k == j {
                ks.iter()
                    .filter(|&&m| m != j)
                    .map(|&m| 1.0 / (tj - self.knot(m).t))
                    .sum()
            } else {
                let num: f64 = ks
                    .iter()
                    .filter(|&&m| m != k && m != j)
                    .map(|&m| tj - self.knot(m).t)
                    .product();
                let den: f64 = ks
                    .iter()
                    .filter(|&&m| m != k)
                    .map(|&m| tk - self.knot(m).t)
                    .product();
                num / den
            };
            let y = self.knot(k).y;
            for ch in 0..3 {
                slope[ch] += w * y[ch];
            }
        }
        slope
    }

    /// The interior row j into c'_j, d'_j (for j = 1 without a clamped row 0, the not-a-knot
    /// first row of a four-sample record).
    fn eliminate_row(&mut self, j: usize) {
        let (k0, k1, k2) = (*self.knot(j - 1), *self.knot(j), *self.knot(j + 1));
        let (h0, h1) = (k1.t - k0.t, k2.t - k1.t);
        let r = rhs(&k0, &k1, &k2);
        let (a, b, c) = if j == 1 && self.rows == 0 {
            // M_0 = (1 + h0/h1) M_1 − (h0/h1) M_2 substituted into row 1.
            (0.0, 3.0 * h0 + 2.0 * h1 + h0 * h0 / h1, h1 - h0 * h0 / h1)
        } else {
            (h0, 2.0 * (h0 + h1), h1)
        };
        self.set_row(j, a, b, c, r);
    }

    fn set_row(&mut self, j: usize, a: f64, b: f64, c: f64, r: [f64; 3]) {
        let (cp_prev, dp_prev) = if a == 0.0 {
            (0.0, [0.0; 3])
        } else {
            let k = self.knot(j - 1);
            (k.cp, k.dp)
        };
        let denom = b - a * cp_prev;
        let first = self.first;
        let k = &mut self.knots[j - first];
        k.cp = c / denom;
        for ch in 0..3 {
            k.dp[ch] = (r[ch] - a * dp_prev[ch]) / denom;
        }
    }

    /// Back-substitutes from row `top` (M_{top+1} taken as 0, or `end`: the true M_{top+1} of
    /// the record's last knot) and emits the intervals [first, first + BLOCK), or with `end`
    /// every interval left.
    fn emit_block(&mut self, top: usize, end: Option<[f64; 3]>, out: &mut impl FnMut(&BaseSegment)) {
        let last_knot = if end.is_some() {
            top + 1
        } else {
            self.first + BLOCK
        };
        // M for knots first..=top+1 (index − first).
        let n = top + 2 - self.first;
        let mut m = std::mem::take(&mut self.m);
        m.clear();
        m.resize(n, [0.0; 3]);
        m[n - 1] = end.unwrap_or([0.0; 3]);
        // Without a clamped row 0 (a four-sample record), M_0 is not-a-knot's, below.
        let lowest = if self.rows == 0 {
            self.first.max(1)
        } else {
            self.first
        };
        for j in (lowest..=top).rev() {
            let k = self.knot(j);
            let next = m[j + 1 - self.first];
            for ch in 0..3 {
                m[j - self.first][ch] = k.dp[ch] - k.cp * next[ch];
            }
        }
        if self.first == 0 && self.rows == 0 {
            let (t0, t1, t2) = (self.knot(0).t, self.knot(1).t, self.knot(2).t);
            let (h0, h1) = (t1 - t0, t2 - t1);
            let (m1, m2) = (m[1], m[2]);
            m[0] = std::array::from_fn(|ch| (1.0 + h0 / h1) * m1[ch] - h0 / h1 * m2[ch]);
        }
        for j in self.first..last_knot {
            let (a, b) = (self.knot(j), self.knot(j + 1));
            out(&segment(a, b, m[j - self.first], m[j + 1 - self.first]));
        }
        self.knots.drain(..last_knot - self.first);
        self.first = last_knot;
        self.m = m;
    }

    /// Ends the record: the clamped right end closes the system and `out` gets the remaining
    /// segments. Fewer than two samples: [`ReplayError::TooFewSamples`]. Two samples give a
    /// line, three a parabola, four the cubic through them (not-a-knot at both ends).
    pub fn finish(&mut self, out: &mut impl FnMut(&BaseSegment)) -> Result<()> {
        if self.finished {
            return Ok(());
        }
        self.finished = true;
        let n = self.pushed;
        if n < 2 {
            return Err(ReplayError::TooFewSamples { got: n, need: 2 });
        }
        if n <= 3 {
            // Line or parabola: one second derivative for every knot.
            let m = if n == 2 {
                [0.0; 3]
            } else {
                let r = rhs(self.knot(0), self.knot(1), self.knot(2));
                let span = self.knot(2).t - self.knot(0).t;
                r.map(|v| v / (3.0 * span))
            };
            for j in 0..n - 1 {
                out(&segment(self.knot(j), self.knot(j + 1), m, m));
            }
            self.knots.clear();
            self.first = n - 1;
            return Ok(());
        }
        if n < END_POINTS {
            // Four samples: the not-a-knot rows 1 and 2, then M_3 = (1 + h1/h0) M_2 − (h1/h0) M_1.
            self.eliminate_row(1);
            let j = n - 2;
            let (k0, k1, k2) = (*self.knot(j - 1), *self.knot(j), *self.knot(j + 1));
            let (h0, h1) = (k1.t - k0.t, k2.t - k1.t);
            let r = rhs(&k0, &k1, &k2);
            let a = h0 - h1 * h1 / h0;
            let b = 2.0 * h0 + 3.0 * h1 + h1 * h1 / h0;
            self.set_row(j, a, b, 0.0, r);
            let (mj, mprev) = {
                let kj = self.knot(j);
                let kp = self.knot(j - 1);
                let mj = kj.dp;
                let mprev: [f64; 3] = std::array::from_fn(|ch| kp.dp[ch] - kp.cp * mj[ch]);
                (mj, mprev)
            };
            let end: [f64; 3] = std::array::from_fn(|ch| (1.0 + h1 / h0) * mj[ch] - h1 / h0 * mprev[ch]);
            self.emit_block(j, Some(end), out);
            return Ok(());
        }
        // The clamped last row: h M_{n−2} + 2 h M_{n−1} = 6 [y'_{n−1} − (y_{n−1} − y_{n−2})/h].
        let j = n - 1;
        let (k0, k1) = (*self.knot(j - 1), *self.knot(j));
        let h = k1.t - k0.t;
        let slope = self.end_slope(j);
        let r = std::array::from_fn(|ch| 6.0 * (slope[ch] - (k1.y[ch] - k0.y[ch]) / h));
        self.set_row(j, h, 2.0 * h, 0.0, r);
        let end = self.knot(j).dp;
        // A block goes as soon as its lookahead is known, so at most BLOCK + LOOKAHEAD
        // intervals are left: all of them from the true end.
        self.emit_block(j - 1, Some(end), out);
        Ok(())
    }
}

/// 6 [(y2 − y1)/h1 − (y1 − y0)/h0], the right-hand side of row 1 of three knots.
fn rhs(k0: &Knot, k1: &Knot, k2: &Knot) -> [f64; 3] {
    let (h0, h1) = (k1.t - k0.t, k2.t - k1.t);
    std::array::from_fn(|ch| 6.0 * ((k2.y[ch] - k1.y[ch]) / h1 - (k1.y[ch] - k0.y[ch]) / h0))
}

/// The cubic on [a.t, b.t] with second derivatives ma, mb at its ends.
fn segment(a: &Knot, b: &Knot, ma: [f64; 3], mb: [f64; 3]) -> BaseSegment {
    let h = b.t - a.t;
    let mut c = [[0.0; 4]; 3];
    for ch in 0..3 {
        c[ch] = [
            a.y[ch],
            (b.y[ch] - a.y[ch]) / h - h * (2.0 * ma[ch] + mb[ch]) / 6.0,
            0.5 * ma[ch],
            (mb[ch] - ma[ch]) / (6.0 * h),
        ];
    }
    BaseSegment {
        t0_s: a.t,
        t1_s: b.t,
        c,
    }
}

/// The segments of a whole record: [`BaseSplineStream`] over all its samples.
pub fn base_spline(t_s: &[f64], u: [&[f64]; 3]) -> Result<Vec<BaseSegment>> {
    let mut out = Vec::with_capacity(t_s.len().saturating_sub(1));
    let mut s = BaseSplineStream::new();
    s.push(t_s, u, &mut |seg| out.push(*seg))?;
    s.finish(&mut |seg| out.push(*seg))?;
    Ok(out)
}
