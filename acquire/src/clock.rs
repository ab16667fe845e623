//! The device clock onto the host clock. Frames are stamped on the host when a read returns,
//! which is always after they were sent; the least-delayed frames lie on a line through the
//! device clock. [`ClockMap`] keeps, for every window of [`WINDOW_S`] device seconds, the
//! frame of least apparent latency (least `host - device`). Latency only ever adds: a burst of
//! frames buffered before the logger opened the port, a stalled host or a gap while the cable
//! was out puts points above the line, never under it. So the line is found in two steps:
//! first the line under all points that lies closest to them in sum (the linear programme of
//! Moon, Skelly and Towsley, "Estimation and removal of clock skew from network delay
//! measurements", 1999; its solution is the edge of the points' lower convex hull above their
//! mean device time), which no high point can bend; then, since that line rests on two
//! points only, the least-squares slope through the points within [`FLOOR_BAND`] median
//! distances of it, lowered to pass under them. Its slope is the drift, and the mapped time of
//! a sample is the host time it would have arrived with the shortest latency seen. (A
//! least-squares line through all the points made -3 000 to -20 000 ppm of a 30 ppm clock
//! when the rig had a 2 s head start.)

/// Device time of one envelope window.
pub const WINDOW_S: f64 = 2.0;

/// Points farther above the hull's line than this many times the points' median distance
/// from it are left out of the least-squares slope.
pub const FLOOR_BAND: f64 = 3.0;

#[derive(Debug, Clone, Default)]
pub struct ClockMap {
    origin: Option<(f64, f64)>,
    /// The window's least-latency point (device, host), relative to the origin.
    window: Option<(f64, f64)>,
    window_start: f64,
    /// The closed windows' points, in device-time order.
    points: Vec<(f64, f64)>,
    /// Those on their lower convex hull (points come in device-time order, so a point taken
    /// off the hull never returns to it).
    hull: Vec<(f64, f64)>,
    /// The line (a point on it, its slope), fitted when a window closes; `None` until two
    /// have.
    line: Option<((f64, f64), f64)>,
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
        // A point at or before the last one (a device counter gone back) is not kept.
        if self.points.last().is_some_and(|&(ld, _)| d <= ld) {
            return;
        }
        while let [.., a, b] = self.hull[..] {
            // b stays only if it lies strictly under the segment from a to the new point.
            let cross = (b.0 - a.0) * (h - a.1) - (b.1 - a.1) * (d - a.0);
            if cross > 0.0 {
                break;
            }
            self.hull.pop();
        }
        self.hull.push((d, h));
        self.points.push((d, h));
        self.line = self.fit();
    }

    /// The hull's edge above the points' mean device time, then the least-squares slope of
    /// the points near it, the line lowered under them.
    fn fit(&self) -> Option<((f64, f64), f64)> {
        if self.hull.len() < 2 {
            return None;
        }
        let n = self.points.len() as f64;
        let mean = self.points.iter().map(|p| p.0).sum::<f64>() / n;
        let i = self
            .hull
            .partition_point(|p| p.0 < mean)
            .clamp(1, self.hull.len() - 1);
        let (a, b) = (self.hull[i - 1], self.hull[i]);
        let slope = (b.1 - a.1) / (b.0 - a.0);
        let above = |p: &(f64, f64)| p.1 - (a.1 + slope * (p.0 - a.0));
        let mut dist: Vec<f64> = self.points.iter().map(above).collect();
        let mid = dist.len() / 2;
        let median = *dist.select_nth_unstable_by(mid, f64::total_cmp).1;
        let near: Vec<_> = self
            .points
            .iter()
            .filter(|p| above(p) <= FLOOR_BAND * median)
            .collect();
        let slope = if near.len() >= 3 && median > 0.0 {
            let k = near.len() as f64;
            let (md, mh) = near
                .iter()
                .fold((0.0, 0.0), |s, p| (s.0 + p.0 / k, s.1 + p.1 / k));
            let (sdd, sdh) = near.iter().fold((0.0, 0.0), |s, p| {
                (s.0 + (p.0 - md) * (p.0 - md), s.1 + (p.0 - md) * (p.1 - mh))
            });
            if sdd > 0.0 { sdh / sdd } else { slope }
        } else {
            slope
        };
        // Through the lowest of the points under that slope.
        let low = self
            .points
            .iter()
            .copied()
            .min_by(|p, q| (p.1 - slope * p.0).total_cmp(&(q.1 - slope * q.0)))?;
        Some((low, slope))
    }

    /// Host seconds per device second (1 until two windows have closed).
    pub fn slope(&self) -> f64 {
        self.line.map_or(1.0, |(_, s)| s)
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
        let through = |(wd, wh): (f64, f64)| wh + (d - wd);
        let line = match (self.line, self.points.first()) {
            (Some(((pd, ph), slope)), _) => ph + slope * (d - pd),
            // One window closed: slope 1 through its point, or through the open window's
            // point where that lies lower.
            (None, Some(&p)) => {
                let line = through(p);
                self.window.map_or(line, |w| line.min(through(w)))
            }
            (None, None) => through(self.window.unwrap_or((0.0, 0.0))),
        };
        h0 + line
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

    /// The rig started `head_start` s before the logger opened the port: the pty holds the
    /// first `buffered` frames, the rest of the head start is lost while the rig's writes
    /// block, and the backlog comes out at `drain` times real time until it is gone.
    fn head_start_drift(ppm: f64, head_start: f64, buffered: u64, drain: f64) -> (f64, f64) {
        let fs = 1000.0;
        let truth = |d: f64| 7.0 + d * (1.0 + ppm * 1e-6);
        let floor = 2e-4;
        let mut map = ClockMap::new();
        // Host time the logger opened the port; the backlog then comes out at `drain`x.
        let open = truth(head_start);
        let mut host_free = open;
        let lost_to = (head_start * fs) as u64;
        for j in (0..buffered).chain(lost_to..60_000) {
            let d = j as f64 / fs;
            let sent = truth(d) + floor + 1e-4 * ((j % 5) as f64 / 5.0);
            host_free = sent.max(host_free + 1.0 / (drain * fs));
            let host = host_free.max(open);
            map.observe(d, host);
        }
        (map.drift_ppm(), map.map(59.0) - truth(59.0) - floor)
    }

    #[test]
    fn a_head_start_of_the_rig_does_not_bend_the_line() {
        for (ppm, head, buffered, drain) in [
            (30.0, 2.0, 1000, 1e9),
            (-30.0, 2.0, 1000, 1e9),
            (30.0, 2.0, 2000, 1.5),
            (80.0, 5.0, 5000, 2.0),
            (-80.0, 0.5, 500, 1.1),
        ] {
            let (drift, off) = head_start_drift(ppm, head, buffered, drain);
            assert!(
                (drift - ppm).abs() < 0.5,
                "{ppm} ppm, head start {head} s, {buffered} buffered, drained at {drain}x: {drift} ppm"
            );
            assert!(
                off.abs() < 1.1e-4,
                "mapped time off the least-latency line by {off} s"
            );
        }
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
