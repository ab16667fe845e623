//! The device clock onto the host clock. Frames are stamped on the host when a read returns,
//! which is always after they were sent; the least-delayed frames lie on a line through the
//! device clock. [`ClockMap`] keeps, for every window of [`WINDOW_S`] device seconds, the
//! frame of least apparent latency (least `host - device`), and fits the line through those
//! points by least squares: its slope is the drift, and the mapped time of a sample is the
//! host time it would have arrived with the shortest latency seen. A burst of buffered
//! frames at the start, or a gap while the cable was out, moves no envelope point.

/// Device time of one envelope window.
pub const WINDOW_S: f64 = 2.0;

#[derive(Debug, Clone, Default)]
pub struct ClockMap {
    origin: Option<(f64, f64)>,
    /// The window's least-latency point (device, host), relative to the origin.
    window: Option<(f64, f64)>,
    window_start: f64,
    /// Least squares over the closed windows' points (Welford).
    n: f64,
    mean_d: f64,
    mean_h: f64,
    c_dd: f64,
    c_dh: f64,
}

impl ClockMap {
    pub fn new() -> Self {
        Self::default()
    }

    /// One frame: its device time and host receive time [s] (any epochs).
    pub fn observe(&mut self, device_s: f64, host_s: f64) {
        let (d0, h0) = *self.origin.get_or_insert((device_s, host_s));
        let (d, h) = (device_s - d0, host_s - h0);
        if d - self.window_start >= WINDOW_S {
            if let Some((wd, wh)) = self.window.take() {
                self.add_point(wd, wh);
            }
            self.window_start = d;
        }
        match self.window {
            Some((wd, wh)) if wh - wd <= h - d => {}
            _ => self.window = Some((d, h)),
        }
    }

    fn add_point(&mut self, d: f64, h: f64) {
        self.n += 1.0;
        let dd = d - self.mean_d;
        self.mean_d += dd / self.n;
        self.mean_h += (h - self.mean_h) / self.n;
        self.c_dd += dd * (d - self.mean_d);
        self.c_dh += dd * (h - self.mean_h);
    }

    /// Host seconds per device second (1 until two windows have closed).
    pub fn slope(&self) -> f64 {
        if self.n >= 2.0 && self.c_dd > 0.0 {
            self.c_dh / self.c_dd
        } else {
            1.0
        }
    }

    /// Drift of the device clock against the host's, in parts per million (positive when the
    /// device clock runs slow).
    pub fn drift_ppm(&self) -> f64 {
        (self.slope() - 1.0) * 1e6
    }

    /// The host time [s] of a device time, on the epoch of the observed host times.
    pub fn map(&self, device_s: f64) -> f64 {
        let Some((d0, h0)) = self.origin else {
            return device_s;
        };
        let d = device_s - d0;
        if self.n >= 1.0 {
            // Until a second window closes, the slope is 1 through the first point; the open
            // window's point is used only if it lies lower.
            let mut line = self.mean_h + self.slope() * (d - self.mean_d);
            if self.n < 2.0
                && let Some((wd, wh)) = self.window
            {
                line = line.min(wh + (d - wd));
            }
            h0 + line
        } else {
            let (wd, wh) = self.window.unwrap_or((0.0, 0.0));
            h0 + wh + (d - wd)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Exp};

    #[test]
    fn recovers_drift_and_the_least_latency_line() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let latency = Exp::new(1.0 / 0.5e-3).unwrap();
        let (ppm, offset, floor) = (80.0, 1234.5, 0.3e-3);
        let truth = |d: f64| offset + d * (1.0 + ppm * 1e-6);
        let mut map = ClockMap::new();
        // 1 kHz, read in chunks of 1 to 20 frames, each chunk stamped when its last frame came.
        let mut k = 0u64;
        let mut worst: f64 = 0.0;
        while k < 120_000 {
            let chunk = 1 + (k % 20);
            let last = k + chunk - 1;
            let host = truth(last as f64 * 1e-3) + floor + latency.sample(&mut rng);
            for j in k..=last {
                map.observe(j as f64 * 1e-3, host);
            }
            k = last + 1;
            if k > 60_000 {
                let d = k as f64 * 1e-3;
                worst = worst.max((map.map(d) - truth(d) - floor).abs());
            }
        }
        assert!(
            (map.drift_ppm() - ppm).abs() < 1.0,
            "drift {} ppm",
            map.drift_ppm()
        );
        assert!(
            worst < 0.2e-3,
            "mapped time off by {worst} s from the least-latency line"
        );
    }

    #[test]
    fn a_startup_burst_and_a_pulled_cable_do_not_bend_the_line() {
        let ppm = -30.0;
        let truth = |d: f64| 50.0 + d * (1.0 + ppm * 1e-6);
        let mut map = ClockMap::new();
        // 300 frames buffered before the host opened the port arrive at once.
        for j in 0..300u64 {
            map.observe(j as f64 * 1e-3, truth(0.3) + 1e-4);
        }
        for j in 300..60_000u64 {
            if (20_000..21_000).contains(&j) {
                continue; // the cable is out for a second
            }
            let d = j as f64 * 1e-3;
            map.observe(d, truth(d) + 1e-4 + 2e-4 * ((j % 7) as f64 / 7.0));
        }
        assert!(
            (map.drift_ppm() - ppm).abs() < 0.5,
            "drift {} ppm",
            map.drift_ppm()
        );
        let d = 59.0;
        assert!(
            (map.map(d) - truth(d) - 1e-4).abs() < 5e-5,
            "{}",
            map.map(d) - truth(d)
        );
    }
}
