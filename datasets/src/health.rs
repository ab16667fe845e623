//! Acquisition health from the frames themselves: a streaming accumulator over the device
//! counter, the device clock and the host receive time. The wire decoder's own counters (CRC
//! failures, resyncs, drops, bytes) are added to the resulting [`Health`] by its owner.

use crate::meta::Health;

/// Running mean and variance (Welford), with the extremes.
#[derive(Debug, Clone, Copy, Default)]
struct Moments {
    n: u64,
    mean: f64,
    m2: f64,
    min: f64,
    max: f64,
}

impl Moments {
    fn push(&mut self, x: f64) {
        if self.n == 0 {
            self.min = x;
            self.max = x;
        } else {
            self.min = self.min.min(x);
            self.max = self.max.max(x);
        }
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (x - self.mean);
    }
    fn rms_dev(&self) -> f64 {
        if self.n < 2 {
            0.0
        } else {
            (self.m2 / self.n as f64).sqrt()
        }
    }
    fn max_dev(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            (self.max - self.mean).max(self.mean - self.min)
        }
    }
}

/// Streaming health of one channel's frames, in arrival order.
#[derive(Debug, Clone, Default)]
pub struct HealthTracker {
    frames: u64,
    first: Option<(u64, f64)>,
    last: Option<(u64, f64, u64)>,
    device_interval: Moments,
    host_interval: Moments,
    gaps: u64,
    frames_missing: u64,
    seq_reversals: u64,
    not_captured: u64,
}

impl HealthTracker {
    pub fn new() -> Self {
        Self::default()
    }

    /// One frame: device counter, device time [s], host receive time [ns].
    pub fn observe(&mut self, seq: u64, device_time_s: f64, log_time_ns: u64) {
        self.frames += 1;
        match self.last {
            None => self.first = Some((seq, device_time_s)),
            Some((prev_seq, prev_t, prev_log)) => {
                if seq <= prev_seq {
                    self.seq_reversals += 1;
                    return;
                }
                let step = seq - prev_seq;
                if step > 1 {
                    self.gaps += 1;
                    self.frames_missing += step - 1;
                }
                let per_sample = step as f64;
                self.device_interval.push((device_time_s - prev_t) / per_sample);
                self.host_interval
                    .push(log_time_ns.wrapping_sub(prev_log) as i64 as f64 * 1e-9 / per_sample);
            }
        }
        self.last = Some((seq, device_time_s, log_time_ns));
    }

    /// A frame that came in good order and was left out on purpose (between the captures of
    /// a triggered run): it moves the counter on, so the next recorded frame is no gap, and
    /// counts as `not_captured`, not as a frame or a loss.
    pub fn not_captured(&mut self, seq: u64, device_time_s: f64, log_time_ns: u64) {
        let frames = self.frames;
        self.observe(seq, device_time_s, log_time_ns);
        self.frames = frames;
        self.not_captured += 1;
    }

    /// Frames seen so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Frames received so far, recorded or left out between captures.
    pub fn received(&self) -> u64 {
        self.frames + self.not_captured
    }

    /// The health so far (decoder counters zero).
    pub fn health(&self) -> Health {
        let (first_seq, first_t) = self.first.unwrap_or((0, 0.0));
        let (last_seq, last_t, _) = self.last.unwrap_or((0, 0.0, 0));
        let duration_s = last_t - first_t;
        let fs_device_hz = if last_seq > first_seq && duration_s > 0.0 {
            (last_seq - first_seq) as f64 / duration_s
        } else {
            0.0
        };
        Health {
            frames: self.frames,
            first_seq,
            last_seq,
            fs_device_hz,
            duration_s,
            jitter_rms_s: self.device_interval.rms_dev(),
            jitter_max_s: self.device_interval.max_dev(),
            host_jitter_rms_s: self.host_interval.rms_dev(),
            gaps: self.gaps,
            frames_missing: self.frames_missing,
            seq_reversals: self.seq_reversals,
            not_captured: self.not_captured,
            ..Health::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_gaps_and_rate_exactly() {
        let mut h = HealthTracker::new();
        let fs = 1000.0;
        let seqs: Vec<u64> = (0..100).chain(103..200).chain(250..300).collect();
        for &s in &seqs {
            h.observe(s, s as f64 / fs, s * 1_000_000);
        }
        h.observe(10, 0.01, 0); // a stale frame
        let r = h.health();
        assert_eq!(r.frames, seqs.len() as u64 + 1);
        assert_eq!((r.gaps, r.frames_missing, r.seq_reversals), (2, 3 + 50, 1));
        assert_eq!((r.first_seq, r.last_seq), (0, 299));
        assert!((r.fs_device_hz - fs).abs() < 1e-9, "{}", r.fs_device_hz);
        assert!(r.jitter_rms_s < 1e-15 && r.host_jitter_rms_s < 1e-15);
    }

    #[test]
    fn frames_not_captured_are_no_gap() {
        let mut h = HealthTracker::new();
        for s in 0..300u64 {
            // Captured: 0-99 and 200-299; a link loss at 250-251; 100-199 left out.
            if (250..252).contains(&s) {
                continue;
            }
            if (100..200).contains(&s) {
                h.not_captured(s, s as f64 * 1e-3, s * 1_000_000);
            } else {
                h.observe(s, s as f64 * 1e-3, s * 1_000_000);
            }
        }
        let r = h.health();
        assert_eq!((r.frames, r.not_captured), (198, 100));
        assert_eq!((r.gaps, r.frames_missing), (1, 2));
        assert_eq!(
            r.frames + r.frames_missing + r.not_captured,
            r.last_seq - r.first_seq + 1
        );
    }

    #[test]
    fn jitter_is_the_interval_deviation() {
        let mut h = HealthTracker::new();
        // intervals alternate 0.9 ms / 1.1 ms: mean 1 ms, deviation 0.1 ms
        let mut t = 0.0;
        for s in 0..1001u64 {
            h.observe(s, t, (t * 1e9) as u64);
            t += if s % 2 == 0 { 0.9e-3 } else { 1.1e-3 };
        }
        let r = h.health();
        assert!((r.jitter_rms_s - 1e-4).abs() < 1e-9, "{}", r.jitter_rms_s);
        assert!((r.jitter_max_s - 1e-4).abs() < 1e-9, "{}", r.jitter_max_s);
    }
}
