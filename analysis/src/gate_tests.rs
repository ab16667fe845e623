#![allow(clippy::unwrap_used, clippy::single_range_in_vec_init)]

use super::*;
use crate::frf::{Frf, equivalent_dof};
use crate::spectral::Average;

fn noise(n: usize, seed: u64) -> Vec<f64> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.random::<f64>() - 0.5).collect()
}

fn pair(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let x = noise(n, seed);
    let y = x
        .iter()
        .zip(noise(n, seed + 100))
        .map(|(a, b)| 0.7 * a + 0.2 * b)
        .collect();
    (x, y)
}

fn gap_at(frames: usize, at: usize, missing: u64) -> Gate {
    Gate {
        faults: Faults {
            frames,
            breaks: vec![FaultBreak {
                at,
                kind: FaultKind::Gap,
                missing,
            }],
            overloads: Vec::new(),
        },
        pieces: vec![0..at, at..frames],
    }
}

#[test]
fn a_record_without_faults_gives_the_ungated_bits() {
    let (x, y) = pair(40_000, 1);
    for average in [
        Average::Mean,
        Average::Median,
        Average::Exponential { tau_s: 2.0 },
    ] {
        let mut s = WelchSettings::new(1000.0, 256);
        s.average = average;
        let w = Welch::new(s).unwrap();
        let (g, summary) = w.cross_gated(&x, &y, &Gate::clean(x.len())).unwrap();
        assert_eq!(g, w.cross(&x, &y).unwrap(), "{average}");
        let k = s.segments(x.len());
        assert_eq!(
            summary,
            GateSummary {
                kept: k,
                nominal: k,
                dropped: Dropped::default()
            }
        );
        assert_eq!(summary.to_string(), format!("segments: {k} of {k} kept"));
    }
    let mut s = WelchSettings::new(1000.0, 256);
    s.average = Average::PeakHold;
    let w = Welch::new(s).unwrap();
    assert_eq!(
        w.auto_gated(&x, &Gate::clean(x.len())).unwrap().0,
        w.auto(&x).unwrap()
    );
}

#[test]
fn a_run_with_a_gap_is_its_two_halves_combined_by_segment_count() {
    // Pieces of lengths that leave partial segments at both ends, and more than one block.
    let (n1, n2) = (40_000 + 77, 23_000 + 5);
    let (x1, y1) = pair(n1, 2);
    let (x2, y2) = pair(n2, 3);
    let x: Vec<f64> = x1.iter().chain(&x2).copied().collect();
    let y: Vec<f64> = y1.iter().chain(&y2).copied().collect();
    let s = WelchSettings::new(1000.0, 512);
    let w = Welch::new(s).unwrap();
    let gate = gap_at(x.len(), n1, 1000);
    let (g, summary) = w.cross_gated(&x, &y, &gate).unwrap();
    let (a, b) = (w.cross(&x1, &y1).unwrap(), w.cross(&x2, &y2).unwrap());
    let (ka, kb) = (a.segments as f64, b.segments as f64);
    assert_eq!(g.segments, a.segments + b.segments);
    assert_eq!(g.runs, vec![a.segments, b.segments]);
    let rel = |u: f64, v: f64| (u - v).abs() / v.abs().max(1e-300);
    for j in 0..g.pxx.len() {
        let pxx = (ka * a.pxx[j] + kb * b.pxx[j]) / (ka + kb);
        let pyy = (ka * a.pyy[j] + kb * b.pyy[j]) / (ka + kb);
        let pxy = (a.pxy[j] * ka + b.pxy[j] * kb) / (ka + kb);
        assert!(rel(g.pxx[j], pxx) < 1e-12, "pxx bin {j}");
        assert!(rel(g.pyy[j], pyy) < 1e-12, "pyy bin {j}");
        assert!((g.pxy[j] - pxy).norm() / pxy.norm() < 1e-12, "pxy bin {j}");
    }
    // EDOF: each piece's Welch EDOF, summed.
    let frf = Frf::from_cross(&g, w.window());
    let step = s.nperseg - s.noverlap();
    let edof = equivalent_dof(w.window(), step, a.segments) + equivalent_dof(w.window(), step, b.segments);
    assert!((frf.edof - edof).abs() < 1e-9 * edof, "{} {edof}", frf.edof);
    // No overlap between the pieces' segments: more degrees of freedom than one run of as many.
    assert!(frf.edof > equivalent_dof(w.window(), step, g.segments));
    assert_eq!(summary.kept, g.segments);
    // The span counts the 1000 missing frames.
    assert_eq!(summary.nominal, s.segments(x.len() + 1000));
}

#[test]
fn the_median_is_over_every_kept_segment_with_its_count_s_bias() {
    // The median of the union of the two halves' segments equals the median of a record
    // built from the same segments laid end to end without overlap (noverlap 0).
    let (n1, n2) = (64 * 20 + 13, 64 * 11 + 40);
    let (x, y) = pair(n1 + n2, 4);
    let mut s = WelchSettings::new(100.0, 64);
    s.noverlap = Some(0);
    s.average = Average::Median;
    let w = Welch::new(s).unwrap();
    let (g, _) = w.cross_gated(&x, &y, &gap_at(x.len(), n1, 3)).unwrap();
    let keep = |v: &[f64]| -> Vec<f64> { v[..64 * 20].iter().chain(&v[n1..n1 + 64 * 11]).copied().collect() };
    let joined = w.cross(&keep(&x), &keep(&y)).unwrap();
    assert_eq!(g.pxx, joined.pxx);
    assert_eq!(g.pxy, joined.pxy);
    assert_eq!(g.segments, 31);
}

/// The reasons counted by brute force: each nominal segment's positions against each fault.
fn brute_force(
    frames: usize,
    breaks: &[FaultBreak],
    overloads: &[Range<usize>],
    s: &WelchSettings,
) -> (usize, Dropped) {
    // Position of each frame: index plus the frames missing before it.
    let mut pos = Vec::with_capacity(frames);
    let mut extra = 0u64;
    for i in 0..frames {
        if let Some(b) = breaks.iter().find(|b| b.at == i) {
            extra += b.missing;
        }
        pos.push(i as u64 + extra);
    }
    let span = (pos[frames - 1] + 1) as usize;
    let nominal = s.segments(span);
    let step = s.nperseg - s.noverlap();
    let mut d = Dropped::default();
    for j in 0..nominal {
        let seg: Vec<u64> = (j * step..j * step + s.nperseg).map(|p| p as u64).collect();
        let mut kinds = std::collections::BTreeSet::new();
        for b in breaks {
            // The segment holds a missing position, or both frames beside the break.
            let (a, c) = (pos[b.at - 1], pos[b.at]);
            if seg.iter().any(|p| *p > a && *p < c) || (seg.contains(&a) && seg.contains(&c)) {
                kinds.insert(b.kind);
            }
        }
        for r in overloads {
            if r.clone().any(|i| seg.contains(&pos[i])) {
                kinds.insert(FaultKind::Overload);
            }
        }
        for k in kinds {
            *d.get_mut(k) += 1;
        }
    }
    (nominal, d)
}

#[test]
fn the_reasons_count_the_nominal_segments_touching_each_fault() {
    let breaks = vec![
        FaultBreak {
            at: 50,
            kind: FaultKind::Gap,
            missing: 17,
        },
        FaultBreak {
            at: 90,
            kind: FaultKind::Link,
            missing: 0,
        },
        FaultBreak {
            at: 93,
            kind: FaultKind::Counter,
            missing: 0,
        },
        FaultBreak {
            at: 160,
            kind: FaultKind::Clock,
            missing: 0,
        },
        FaultBreak {
            at: 200,
            kind: FaultKind::Gap,
            missing: 1,
        },
    ];
    let overloads = vec![120..131, 240..241];
    let frames = 300;
    let gate = Gate {
        faults: Faults {
            frames,
            breaks: breaks.clone(),
            overloads: overloads.clone(),
        },
        pieces: vec![
            0..50,
            50..90,
            90..93,
            93..120,
            131..160,
            160..200,
            200..240,
            241..300,
        ],
    };
    for (nperseg, noverlap) in [(16, 8), (10, 3), (7, 0), (32, 31)] {
        let mut s = WelchSettings::new(10.0, nperseg);
        s.noverlap = Some(noverlap);
        let l = gate.layout(&s);
        let kept: usize = gate.pieces.iter().map(|p| s.segments(p.len())).sum();
        assert_eq!(l.starts.len(), kept);
        let summary = gate.summary(&s, kept);
        let (nominal, dropped) = brute_force(frames, &breaks, &overloads, &s);
        assert_eq!(
            (summary.nominal, summary.dropped),
            (nominal, dropped),
            "{nperseg}/{noverlap}"
        );
        // Every kept segment lies in one piece, on the piece's grid.
        let step = nperseg - noverlap;
        for st in &l.starts {
            let p = gate.pieces.iter().find(|p| p.contains(st)).unwrap();
            assert!(st + nperseg <= p.end && (st - p.start) % step == 0);
        }
    }
    let mut s = WelchSettings::new(10.0, 16);
    s.noverlap = Some(8);
    let (nominal, d) = brute_force(frames, &breaks, &overloads, &s);
    assert_eq!(
        gate.summary(&s, 20).to_string(),
        format!(
            "segments: 20 of {nominal} kept; of the {nominal}, touching a fault: {} gap, {} counter, {} link, {} clock, {} overload",
            d.gap, d.counter, d.link, d.clock, d.overload
        )
    );
    assert!(
        d.gap > 0 && d.counter > 0 && d.link > 0 && d.clock > 0 && d.overload > 0,
        "{d:?}"
    );
}

#[test]
fn streamed_with_restarts_at_the_pieces_equals_the_gated_estimate_bit_for_bit() {
    let (x, y) = pair(70_000, 5);
    let s = WelchSettings::new(1000.0, 256);
    let w = Welch::new(s).unwrap();
    let gate = Gate {
        faults: Faults {
            frames: x.len(),
            breaks: vec![FaultBreak {
                at: 10_001,
                kind: FaultKind::Link,
                missing: 0,
            }],
            overloads: vec![30_000..30_500],
        },
        pieces: vec![0..10_001, 10_001..30_000, 30_500..70_000],
    };
    let (g, _) = w.cross_gated(&x, &y, &gate).unwrap();
    for batch in [1_000, 4_567, 33_333, 70_000] {
        let mut st = WelchStream::new(s).unwrap();
        let mut cur = PieceCursor::new(&gate);
        for (xs, ys) in x.chunks(batch).zip(y.chunks(batch)) {
            for piece in cur.cut(xs.len()) {
                feed_piece(&mut st, &piece, xs, ys).unwrap();
            }
        }
        assert_eq!(st.finish().unwrap(), g, "batches of {batch}");
    }
}

#[test]
fn no_piece_long_enough_is_a_clear_error() {
    let (x, y) = pair(1000, 6);
    let w = Welch::new(WelchSettings::new(100.0, 400)).unwrap();
    let gate = Gate {
        faults: Faults {
            frames: 1000,
            breaks: vec![FaultBreak {
                at: 300,
                kind: FaultKind::Gap,
                missing: 4,
            }],
            overloads: vec![600..700],
        },
        pieces: vec![0..300, 300..600, 700..1000],
    };
    let e = w.cross_gated(&x, &y, &gate).unwrap_err().to_string();
    assert!(e.starts_with("no clean stretch holds a segment of 400 samples (the longest has 300 frames; segments: 0 of 4 kept; of the 4, touching a fault: "), "{e}");
}
