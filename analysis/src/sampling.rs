//! The check that comes before any FFT: is the sampling uniform? Judged from the device counter
//! (gaps, repeats) and the device time stamps (jitter against the counter's nominal interval).

use crate::error::{AnalysisError, Result};

/// What the counter and the time stamps say about the sampling.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SamplingReport {
    pub samples: usize,
    /// Rate from the counter over the device time span.
    pub fs_hz: f64,
    /// (index of the sample after the jump, counter before, counter after)
    pub gaps: Vec<(usize, u64, u64)>,
    pub missing: u64,
    /// Samples whose counter did not advance.
    pub repeats: usize,
    /// Largest and RMS deviation of the time stamps from the uniform grid the counter implies [s].
    pub max_deviation_s: f64,
    pub rms_deviation_s: f64,
    /// Tolerated deviation, as a fraction of the sampling interval.
    pub tolerance: f64,
}

impl SamplingReport {
    pub fn uniform(&self) -> bool {
        self.gaps.is_empty()
            && self.repeats == 0
            && self.max_deviation_s <= self.tolerance / self.fs_hz.max(f64::MIN_POSITIVE)
    }

    /// An error unless uniform, naming the first problem.
    pub fn require_uniform(&self) -> Result<()> {
        if let Some((i, from, to)) = self.gaps.first() {
            return Err(AnalysisError::NonUniform {
                reason: format!(
                    "{} gap(s) in the device counter, {} samples missing, the first from {from} to {to} at sample {i}",
                    self.gaps.len(),
                    self.missing
                ),
            });
        }
        if self.repeats > 0 {
            return Err(AnalysisError::NonUniform {
                reason: format!("{} samples repeat the device counter", self.repeats),
            });
        }
        if !self.uniform() {
            return Err(AnalysisError::NonUniform {
                reason: format!(
                    "time stamps deviate up to {:.3e} s from the uniform grid ({:.1} % of the interval; tolerance {:.1} %)",
                    self.max_deviation_s,
                    100.0 * self.max_deviation_s * self.fs_hz,
                    100.0 * self.tolerance
                ),
            });
        }
        Ok(())
    }
}

/// Checks counter `seq` and device times `t_s` (equal lengths, at least 2 samples).
pub fn check(seq: &[u64], t_s: &[f64], tolerance: f64) -> Result<SamplingReport> {
    if seq.len() != t_s.len() {
        return Err(AnalysisError::LengthMismatch {
            x: seq.len(),
            y: t_s.len(),
        });
    }
    if seq.len() < 2 {
        return Err(AnalysisError::TooFewSamples {
            got: seq.len(),
            nperseg: 2,
        });
    }
    let mut gaps = Vec::new();
    let mut missing = 0;
    let mut repeats = 0;
    for (i, w) in seq.windows(2).enumerate() {
        if w[1] <= w[0] {
            repeats += 1;
        } else if w[1] > w[0] + 1 {
            gaps.push((i + 1, w[0], w[1]));
            missing += w[1] - w[0] - 1;
        }
    }
    let (s0, s1) = (seq[0], seq[seq.len() - 1]);
    let span = t_s[t_s.len() - 1] - t_s[0];
    let fs_hz = if s1 > s0 && span > 0.0 {
        (s1 - s0) as f64 / span
    } else {
        0.0
    };
    let dt = if fs_hz > 0.0 { 1.0 / fs_hz } else { 0.0 };
    let (mut max_dev, mut sum2) = (0.0f64, 0.0);
    for (s, t) in seq.iter().zip(t_s) {
        let grid = t_s[0] + (s.wrapping_sub(s0)) as f64 * dt;
        let d = (t - grid).abs();
        max_dev = max_dev.max(d);
        sum2 += d * d;
    }
    Ok(SamplingReport {
        samples: seq.len(),
        fs_hz,
        gaps,
        missing,
        repeats,
        max_deviation_s: max_dev,
        rms_deviation_s: (sum2 / seq.len() as f64).sqrt(),
        tolerance,
    })
}

/// The gated form of the time-stamp check: [`check`]'s grid, `t0 + (seq - seq0) / fs`, with a
/// clock break before every frame that lies off it by more than the tolerance (a fraction of
/// the interval), the grid then anchored anew at that frame. So a record [`check`] finds
/// uniform has no clock break at all, and a jump, a stall or a time going back is one break
/// where it happens, for the gate ([`crate::gate`]). Fed batch by batch, it finds what it
/// finds over the whole.
#[derive(Debug, Clone)]
pub struct ClockCheck {
    dt_s: f64,
    tolerance_s: f64,
    /// The grid's anchor: the first frame, or the frame after the last break.
    anchor: Option<(u64, f64)>,
    at: usize,
}

impl ClockCheck {
    /// For a rate `fs_hz` (from the counter, as [`check`] finds it) and `tolerance` as a
    /// fraction of the interval.
    pub fn new(fs_hz: f64, tolerance: f64) -> Self {
        let dt_s = if fs_hz > 0.0 { 1.0 / fs_hz } else { 0.0 };
        Self {
            dt_s,
            tolerance_s: tolerance * dt_s,
            anchor: None,
            at: 0,
        }
    }

    /// The next frames; the index of each frame after a clock step is pushed to `steps`.
    pub fn push(&mut self, seq: &[u64], t_s: &[f64], steps: &mut Vec<usize>) {
        for (&s, &t) in seq.iter().zip(t_s) {
            match self.anchor {
                Some((s0, t0)) if self.dt_s > 0.0 => {
                    let grid = t0 + s.wrapping_sub(s0) as f64 * self.dt_s;
                    if !(t - grid).abs().le(&self.tolerance_s) {
                        steps.push(self.at);
                        self.anchor = Some((s, t));
                    }
                }
                Some(_) => {}
                None => self.anchor = Some((s, t)),
            }
            self.at += 1;
        }
    }
}

/// Linear interpolation of (t, x) onto the uniform grid t0 + i / fs covering [t0, t_end].
pub fn resample_uniform(t_s: &[f64], x: &[f64], fs_hz: f64) -> Vec<f64> {
    if t_s.is_empty() || fs_hz <= 0.0 {
        return Vec::new();
    }
    let t0 = t_s[0];
    let n = ((t_s[t_s.len() - 1] - t0) * fs_hz).floor() as usize + 1;
    let mut j = 0;
    (0..n)
        .map(|i| {
            let t = t0 + i as f64 / fs_hz;
            while j + 2 < t_s.len() && t_s[j + 1] < t {
                j += 1;
            }
            let (ta, tb) = (t_s[j], t_s[(j + 1).min(t_s.len() - 1)]);
            if tb <= ta {
                x[j]
            } else {
                x[j] + (x[(j + 1).min(x.len() - 1)] - x[j]) * (t - ta) / (tb - ta)
            }
        })
        .collect()
}

/// A whole record resampled onto one uniform grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Resampled {
    /// The grid t0 + i / fs [s].
    pub t_s: Vec<f64>,
    /// Each column interpolated onto the grid, in the given order.
    pub columns: Vec<Vec<f64>>,
}

/// Every column of a record sampled at `t_s`, linearly interpolated onto the uniform grid
/// t0 + i / fs ([`resample_uniform`]); the grid as long as the columns (empty without columns).
pub fn resample_record(t_s: &[f64], columns: &[&[f64]], fs_hz: f64) -> Resampled {
    let columns: Vec<Vec<f64>> = columns.iter().map(|x| resample_uniform(t_s, x, fs_hz)).collect();
    let n = columns.first().map_or(0, Vec::len);
    let t_s = (0..n).map(|i| t_s[0] + i as f64 / fs_hz).collect();
    Resampled { t_s, columns }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_repeats_and_jitter_are_reported() {
        let seq: Vec<u64> = (0..100).chain(105..200).collect();
        let t: Vec<f64> = seq.iter().map(|&s| s as f64 * 1e-3).collect();
        let r = check(&seq, &t, 0.05).unwrap();
        assert_eq!((r.gaps.clone(), r.missing), (vec![(100, 99, 105)], 5));
        assert!(
            r.require_uniform()
                .unwrap_err()
                .to_string()
                .contains("5 samples missing")
        );
        let seq: Vec<u64> = (0..1000).collect();
        let mut t: Vec<f64> = seq.iter().map(|&s| s as f64 * 1e-3).collect();
        assert!(check(&seq, &t, 0.05).unwrap().require_uniform().is_ok());
        t[500] += 0.2e-3; // 20 % of an interval late
        let err = check(&seq, &t, 0.05)
            .unwrap()
            .require_uniform()
            .unwrap_err()
            .to_string();
        assert!(err.contains("deviate"), "{err}");
    }

    #[test]
    fn a_record_check_finds_uniform_has_no_clock_break() {
        // Stamps alternately 4 % late and early (the first and last on the grid): consecutive
        // steps differ by 8 % of an interval, every stamp is within 5 % of the grid.
        let seq: Vec<u64> = (0..1000).collect();
        let off = |s: u64| match s {
            0 | 999 => 0.0,
            s if s % 2 == 1 => 0.04e-3,
            _ => -0.04e-3,
        };
        let t: Vec<f64> = seq.iter().map(|&s| s as f64 * 1e-3 + off(s)).collect();
        let r = check(&seq, &t, 0.05).unwrap();
        assert!(r.uniform(), "{r:?}");
        let mut steps = Vec::new();
        ClockCheck::new(r.fs_hz, 0.05).push(&seq, &t, &mut steps);
        assert!(steps.is_empty(), "{steps:?}");
    }

    #[test]
    fn a_clock_step_is_found_batch_by_batch_and_a_gap_is_not_one() {
        let seq: Vec<u64> = (0..100).chain(110..200).collect();
        let mut t: Vec<f64> = seq.iter().map(|&s| s as f64 * 1e-3 * (1.0 + 30e-6)).collect();
        for v in &mut t[150..] {
            *v += 0.4e-3; // a step of 40 % of an interval before frame 150
        }
        t[60] += 0.1e-3; // one stamp 10 % late: steps into and out of frame 60
        for cut in [1, 61, 150, 189] {
            let mut c = ClockCheck::new(1000.0, 0.05);
            let mut steps = Vec::new();
            c.push(&seq[..cut], &t[..cut], &mut steps);
            c.push(&seq[cut..], &t[cut..], &mut steps);
            assert_eq!(steps, [60, 61, 150], "cut at {cut}");
        }
    }

    #[test]
    fn resampling_is_linear_interpolation() {
        let t = [0.0, 0.1, 0.25, 0.3];
        let x = [0.0, 1.0, 2.5, 3.0];
        let r = resample_uniform(&t, &x, 20.0);
        assert_eq!(r.len(), 7);
        for (i, v) in r.iter().enumerate() {
            assert!((v - i as f64 * 0.5).abs() < 1e-12, "{r:?}");
        }
    }

    #[test]
    fn a_record_is_resampled_column_by_column_onto_one_grid() {
        let t = [1.0, 1.1, 1.25, 1.3];
        let x = [0.0, 1.0, 2.5, 3.0];
        let y = [3.0, 2.0, 0.5, 0.0];
        let r = resample_record(&t, &[&x, &y], 20.0);
        assert_eq!(r.t_s.len(), 7);
        assert_eq!(r.columns.len(), 2);
        for i in 0..7 {
            assert!((r.t_s[i] - (1.0 + i as f64 / 20.0)).abs() < 1e-12, "{:?}", r.t_s);
            assert!((r.columns[0][i] - i as f64 * 0.5).abs() < 1e-9, "{:?}", r.columns);
            assert!(
                (r.columns[0][i] + r.columns[1][i] - 3.0).abs() < 1e-9,
                "{:?}",
                r.columns
            );
        }
        let none = resample_record(&t, &[], 20.0);
        assert!(none.t_s.is_empty() && none.columns.is_empty());
    }

    #[test]
    fn the_sampling_error_names_no_flag() {
        let seq: Vec<u64> = (0..10).chain(12..20).collect();
        let t: Vec<f64> = seq.iter().map(|&s| s as f64 * 1e-3).collect();
        let e = check(&seq, &t, 0.05).unwrap().require_uniform().unwrap_err();
        assert!(e.is_non_uniform());
        assert!(!e.to_string().contains("--"), "{e}");
    }
}
