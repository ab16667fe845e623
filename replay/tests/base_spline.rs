//! The base-motion spline (replay::base_spline) against independent answers: a 15 Hz sine's
//! derivatives to its ends, a cubic reproduced, the global clamped spline solved densely,
//! streamed against whole bit for bit, and its errors.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

use nalgebra::{DMatrix, DVector};
use replay::ReplayError;
use replay::base_motion::{PHI0, PSI0, Z0};
use replay::base_spline::{BaseSplineStream, base_spline};

const TAU: f64 = 2.0 * std::f64::consts::PI;

#[test]
fn a_15_hz_sine_at_1_khz() {
    let (fs, f) = (1000.0, 15.0);
    let w = TAU * f;
    let t: Vec<f64> = (0..2001).map(|i| f64::from(i) / fs).collect();
    let a = [0.002, 0.01, 0.007]; // z0 [m], phi0, psi0 [rad]
    let ph = [0.3, 0.0, 1.1];
    let y: Vec<Vec<f64>> = (0..3)
        .map(|k| t.iter().map(|t| a[k] * (w * t + ph[k]).sin()).collect())
        .collect();
    let segs = base_spline(&t, [&y[0], &y[1], &y[2]]).unwrap();
    assert_eq!(segs.len(), t.len() - 1);
    let (mut worst_rate, mut worst_acc, mut end_rate, mut end_acc) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (i, s) in segs.iter().enumerate() {
        for k in 0..3 {
            // Exact at the samples: the left end is the sample, the right end to rounding.
            assert_eq!(s.c[k][0], y[k][i]);
            let right = s.at(s.t1_s).u[k];
            assert!(
                (right - y[k][i + 1]).abs() <= 1e-15 * a[k] * 4.0,
                "sample {}: {right} vs {}",
                i + 1,
                y[k][i + 1]
            );
        }
        // Rates and accelerations at the sample and at 1/4, 1/2, 3/4 of the interval.
        for frac in [0.0, 0.25, 0.5, 0.75] {
            let tt = s.t0_s + frac * (s.t1_s - s.t0_s);
            let m = s.at(tt);
            for k in 0..3 {
                let rate = ((m.du[k] - a[k] * w * (w * tt + ph[k]).cos()) / (a[k] * w)).abs();
                let acc = ((m.ddu[k] + a[k] * w * w * (w * tt + ph[k]).sin()) / (a[k] * w * w)).abs();
                if i >= 20 && i + 20 < segs.len() {
                    worst_rate = worst_rate.max(rate);
                    worst_acc = worst_acc.max(acc);
                } else {
                    end_rate = end_rate.max(rate);
                    end_acc = end_acc.max(acc);
                }
            }
        }
    }
    // Relative to the amplitude of each (A w, A w^2): within 1e-3 everywhere, the ends too.
    // Expected: acceleration (w h)^2/12 = 7.4e-4 at the knots, rate an order below; at the
    // ends SciPy's clamped spline with the same slopes gives 8.3e-4 at worst over the phase
    // (not-a-knot ends: 6.2e-3).
    assert!(worst_rate < 1e-3, "rate {worst_rate:e}");
    assert!(worst_acc < 1e-3, "acceleration {worst_acc:e}");
    assert!(end_rate < 1e-3, "rate at the ends {end_rate:e}");
    assert!(end_acc < 1e-3, "acceleration at the ends {end_acc:e}");
    println!(
        "interior: rate {worst_rate:e}, acceleration {worst_acc:e}; first/last 20 samples: rate {end_rate:e}, acceleration {end_acc:e}"
    );
}

#[test]
fn a_cubic_is_reproduced_on_non_uniform_times() {
    // Times with steps from 0.5 to 1.5 ms.
    let t: Vec<f64> = (0..300)
        .map(|i| f64::from(i) * 1e-3 + 4e-4 * (f64::from(i) * 1.7).sin())
        .collect();
    let cubic = |t: f64| {
        (
            0.3 - 2.0 * t + 5.0 * t * t - 7.0 * t * t * t,
            -2.0 + 10.0 * t - 21.0 * t * t,
            10.0 - 42.0 * t,
        )
    };
    let y: Vec<f64> = t.iter().map(|&t| cubic(t).0).collect();
    let z = vec![0.0; t.len()];
    let segs = base_spline(&t, [&z, &y, &z]).unwrap();
    let mut worst = [0.0f64; 3];
    for s in &segs {
        for frac in [0.0, 0.3, 0.9] {
            let tt = s.t0_s + frac * (s.t1_s - s.t0_s);
            let m = s.at(tt);
            let (v, d, dd) = cubic(tt);
            worst[0] = worst[0].max((m.u[PHI0] - v).abs());
            worst[1] = worst[1].max((m.du[PHI0] - d).abs());
            worst[2] = worst[2].max((m.ddu[PHI0] - dd).abs());
            assert_eq!((m.u[Z0], m.ddu[PSI0]), (0.0, 0.0));
        }
    }
    // Exact up to rounding (values O(1), second derivatives O(10)).
    assert!(
        worst[0] < 1e-13 && worst[1] < 1e-10 && worst[2] < 1e-7,
        "{worst:?}"
    );
}

/// The slope at `t[at]` of the quartic through the five samples `t[k..k + 5]`, by solving
/// its Vandermonde system in τ = (t − t[at]) / s, s the span of the five (so that the entries
/// are O(1) and the slope, the linear term over s, is not lost to the conditioning).
fn quartic_slope(t: &[f64], y: &[f64], k: usize, at: usize) -> f64 {
    let s = t[k + 4] - t[k];
    let v = DMatrix::<f64>::from_fn(5, 5, |i, j| ((t[k + i] - t[at]) / s).powi(j as i32));
    let c = v.lu().solve(&DVector::from_fn(5, |i, _| y[k + i])).unwrap();
    c[1] / s
}

/// The global clamped spline's second derivatives (end slopes from the end quartics), by a
/// dense solve of the full system.
fn dense_second_derivatives(t: &[f64], y: &[f64]) -> Vec<f64> {
    let n = t.len();
    let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let mut a = DMatrix::<f64>::zeros(n, n);
    let mut r = DVector::<f64>::zeros(n);
    // Clamped: s'(t_0) and s'(t_{n-1}) given.
    let (d0, dn) = (quartic_slope(t, y, 0, 0), quartic_slope(t, y, n - 5, n - 1));
    a[(0, 0)] = 2.0 * h[0];
    a[(0, 1)] = h[0];
    r[0] = 6.0 * ((y[1] - y[0]) / h[0] - d0);
    a[(n - 1, n - 2)] = h[n - 2];
    a[(n - 1, n - 1)] = 2.0 * h[n - 2];
    r[n - 1] = 6.0 * (dn - (y[n - 1] - y[n - 2]) / h[n - 2]);
    for j in 1..n - 1 {
        a[(j, j - 1)] = h[j - 1];
        a[(j, j)] = 2.0 * (h[j - 1] + h[j]);
        a[(j, j + 1)] = h[j];
        r[j] = 6.0 * ((y[j + 1] - y[j]) / h[j] - (y[j] - y[j - 1]) / h[j - 1]);
    }
    a.lu().solve(&r).unwrap().iter().copied().collect()
}

fn record(n: usize) -> (Vec<f64>, [Vec<f64>; 3]) {
    let t: Vec<f64> = (0..n)
        .map(|i| i as f64 * 1e-3 + 3e-4 * ((i as f64) * 0.37).sin())
        .collect();
    let y = |k: f64| -> Vec<f64> {
        t.iter()
            .map(|&t| (TAU * 7.0 * k * t).sin() + 0.3 * (TAU * 31.0 * t + k).cos() + 0.01 * k * t)
            .collect()
    };
    (t.clone(), [y(1.0), y(2.0), y(3.0)])
}

#[test]
fn the_stream_is_the_global_spline() {
    let (t, y) = record(700);
    let segs = base_spline(&t, [&y[0], &y[1], &y[2]]).unwrap();
    let h_min = t.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min);
    for (k, yk) in y.iter().enumerate() {
        let m = dense_second_derivatives(&t, yk);
        let scale = m.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let y_max = yk.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        // M at knot i from the stream's two segments beside it.
        let gap = |i: usize| -> f64 {
            let left = (i > 0).then(|| (segs[i - 1].at(segs[i - 1].t1_s).ddu[k] - m[i]).abs());
            let right = segs.get(i).map(|s| (2.0 * s.c[k][2] - m[i]).abs());
            left.unwrap_or(0.0).max(right.unwrap_or(0.0))
        };
        let n = m.len();
        let interior = (10..n - 10).map(gap).fold(0.0f64, f64::max);
        let ends = (0..10).chain(n - 10..n).map(gap).fold(0.0f64, f64::max);
        println!(
            "channel {k}: streamed vs dense global spline, M within {:.1e} of max |M| inside, {:.1e} at the ends",
            interior / scale,
            ends / scale
        );
        // Inside, rounding only (measured 4e-16 of the largest M; the lookahead truncation is
        // 1e-36). At the ends the clamped slopes are numerical derivatives: weights of at
        // most Σ|w| = 128/(12 h) on samples up to max|y| cancel to the slope, so the two
        // computations' slopes differ by rounding of up to about 4 ε · 128/(12 h) · max|y|,
        // which reaches M_0 through 3/h: 128 ε max|y| / h² (measured: 50 times below it).
        assert!(interior < 1e-14 * scale, "channel {k}: {interior:e} of {scale:e}");
        let bound = 128.0 * f64::EPSILON * y_max / (h_min * h_min);
        assert!(ends < bound, "channel {k}: {ends:e} at the ends, bound {bound:e}");
    }
}

#[test]
fn streamed_and_whole_are_bit_for_bit_equal() {
    for n in [2, 3, 4, 5, 100, 129, 130, 131, 700] {
        let (t, y) = record(n);
        let whole = base_spline(&t, [&y[0], &y[1], &y[2]]).unwrap();
        assert_eq!(whole.len(), n - 1);
        for batch in [1, 2, 7, 64, 65, 129, 1000] {
            let mut s = BaseSplineStream::new();
            let mut got = Vec::new();
            let mut i = 0;
            while i < n {
                let j = (i + batch).min(n);
                s.push(&t[i..j], [&y[0][i..j], &y[1][i..j], &y[2][i..j]], &mut |seg| {
                    got.push(*seg)
                })
                .unwrap();
                i = j;
            }
            s.finish(&mut |seg| got.push(*seg)).unwrap();
            assert_eq!(got, whole, "{n} samples in batches of {batch}");
        }
    }
}

#[test]
fn segments_come_with_a_bounded_lookahead() {
    let (t, y) = record(1000);
    let mut s = BaseSplineStream::new();
    let mut got = 0;
    s.push(&t, [&y[0], &y[1], &y[2]], &mut |_| got += 1).unwrap();
    // At most a block plus the lookahead (and the last interval) still held back.
    let held = 999 - got;
    assert!(
        held <= replay::base_spline::BLOCK + replay::base_spline::LOOKAHEAD + 1,
        "{held} held"
    );
    assert!(BaseSplineStream::describe().contains("clamped ends"));
}

#[test]
fn short_records_line_and_parabola() {
    let t = [0.0, 0.5, 2.0];
    let y = [1.0, 2.0, 7.0];
    let z = [0.0; 3];
    let segs = base_spline(&t, [&z, &y, &z]).unwrap();
    // The parabola through the three points: y = 1 + b t + c t^2.
    let c = ((7.0 - 2.0) / 1.5 - (2.0 - 1.0) / 0.5) / 2.0;
    for s in &segs {
        assert!((s.at(1.0).ddu[PHI0] - 2.0 * c).abs() < 1e-12);
        assert!((s.at(s.t1_s).u[PHI0] - if s.t1_s == 0.5 { 2.0 } else { 7.0 }).abs() < 1e-12);
    }
    let segs = base_spline(&t[..2], [&z[..2], &y[..2], &z[..2]]).unwrap();
    assert_eq!(segs[0].c[PHI0], [1.0, 2.0, 0.0, 0.0]);
    // Four samples: the cubic through them (not-a-knot at both ends), and five the clamped
    // spline, whose quartic slopes are exact for a cubic: the cubic again.
    let cubic = |t: f64| 0.5 - t + 3.0 * t * t - 2.0 * t * t * t;
    for n in [4, 5] {
        let t: Vec<f64> = (0..n)
            .map(|i| 0.3 * f64::from(i) + 0.05 * f64::from(i * i))
            .collect();
        let y: Vec<f64> = t.iter().map(|&t| cubic(t)).collect();
        let z = vec![0.0; n as usize];
        for s in base_spline(&t, [&z, &y, &z]).unwrap() {
            let tt = 0.5 * (s.t0_s + s.t1_s);
            let m = s.at(tt);
            assert!((m.u[PHI0] - cubic(tt)).abs() < 1e-12, "{n} samples at {tt}");
            assert!(
                (m.ddu[PHI0] - (6.0 - 12.0 * tt)).abs() < 1e-9,
                "{n} samples at {tt}"
            );
        }
    }
}

#[test]
fn bad_samples_are_typed_errors_naming_the_sample() {
    let t = [0.0, 0.001, 0.002, 0.002, 0.004];
    let y = [0.0; 5];
    match base_spline(&t, [&y, &y, &y]) {
        Err(e @ ReplayError::NonMonotonic { index: 3, .. }) => assert!(e.to_string().contains("sample 3")),
        other => panic!("{other:?}"),
    }
    let t = [0.0, 0.001, 0.002, 0.003, 0.004];
    let mut roll = [0.0; 5];
    roll[2] = f64::NAN;
    match base_spline(&t, [&y, &y, &roll]) {
        Err(e @ ReplayError::NonFinite { index: 2, .. }) => {
            assert!(e.to_string().contains("base_roll_rad"), "{e}");
        }
        other => panic!("{other:?}"),
    }
    // The index counts across batches.
    let mut s = BaseSplineStream::new();
    s.push(&t[..3], [&y[..3], &y[..3], &y[..3]], &mut |_| {}).unwrap();
    let bad_t = [0.0025, 0.001];
    match s.push(&bad_t, [&y[..2], &y[..2], &y[..2]], &mut |_| {}) {
        Err(ReplayError::NonMonotonic { index: 4, .. }) => {}
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        base_spline(&t[..1], [&y[..1], &y[..1], &y[..1]]),
        Err(ReplayError::TooFewSamples { got: 1, need: 2 })
    ));
    assert!(matches!(
        base_spline(&t, [&y, &y[..4], &y]),
        Err(ReplayError::Setting { .. })
    ));
}
