//! Integrity-gated averaging across real processes: one emulated run with injected
//! disconnects, bit errors and an overloading base sensor, and the same seed without faults.
//! The gated |H1| of the faulty run stays inside the clean run's 95 % bands over the coherent
//! band; the ungated one (`--no-gate --resample`, today's analysis) does not. And the gate
//! drops exactly the segments that touch a fault, counted here from the recording's counter
//! column and its events, without the analysis' fault map.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use datasets::{EventKind, Level, Recording, TimeRange};
use tests::{ok, p, run};

const NPERSEG: usize = 2048;
const SECS: u32 = 60;
const OVERLOAD_AT: f64 = 0.034;

fn record(dir: &Path, name: &str, faults: &[&str]) -> PathBuf {
    let out = dir.join(format!("{name}.mcap"));
    let duration = format!("{SECS}s");
    let mut args = vec![
        "--emulate",
        "--seed",
        "7",
        "--duration",
        &duration,
        "--quiet",
        "--out",
        p(&out),
    ];
    args.extend(faults);
    let o = run("acquire", &args);
    // 3: finished, but frames were lost (the faults injected).
    let lost = if faults.is_empty() { Some(0) } else { Some(3) };
    assert_eq!(o.status.code(), lost, "{}", String::from_utf8_lossy(&o.stderr));
    out
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

fn frf(file: &Path, extra: &[&str]) -> serde_json::Value {
    let n = NPERSEG.to_string();
    let mut args = vec!["frf", p(file), "--nperseg", &n, "--json"];
    args.extend(extra);
    serde_json::from_str(&ok("analyze", &args)).unwrap()
}

/// Bins of `bins` where |H1| of `h` lies outside the clean run's band, and the largest
/// relative |H1| error against the clean estimate.
fn against_clean(clean: &serde_json::Value, h: &serde_json::Value, bins: &[usize]) -> (usize, f64) {
    let (hc, lo, hi) = (
        floats(&clean["h1_abs"]),
        floats(&clean["h1_abs_lo"]),
        floats(&clean["h1_abs_hi"]),
    );
    let hf = floats(&h["h1_abs"]);
    let outside = bins
        .iter()
        .filter(|&&i| !(hf[i] >= lo[i] && hf[i] <= hi[i]))
        .count();
    let max_rel = bins
        .iter()
        .map(|&i| (hf[i] - hc[i]).abs() / hc[i])
        .fold(0.0, f64::max);
    (outside, max_rel)
}

/// The counts of the gate, found from the counter and the events alone: (kept, nominal,
/// nominal segments touching a gap, a link fault, an overload).
fn expected_counts(file: &Path, channels: &[&str]) -> (usize, usize, usize, usize, usize) {
    let rec = Recording::open(file).unwrap();
    let c = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
    let (seq, t) = (&c.seq, &c.device_time_s);
    let events = rec.events().unwrap();
    let n = seq.len();
    assert!(
        seq.windows(2).all(|w| w[1] > w[0]),
        "the counter only goes up here"
    );
    // Where a frame cannot follow the one before: a counter jump, or a link fault stamped at
    // or after the frame before and before this one.
    let faults: Vec<f64> = events
        .iter()
        .filter(|e| e.kind == EventKind::Fault)
        .filter_map(|e| e.device_time_s)
        .collect();
    let gap_before: Vec<bool> = (0..n).map(|i| i > 0 && seq[i] != seq[i - 1] + 1).collect();
    let link_before: Vec<bool> = (0..n)
        .map(|i| i > 0 && !gap_before[i] && faults.iter().any(|&f| f >= t[i - 1] && f < t[i]))
        .collect();
    // Overloaded frames: from an overload's begin (level error) to its end (level info).
    let mut over = vec![false; n];
    for ch in channels {
        let mut marks: Vec<(f64, bool)> = events
            .iter()
            .filter(|e| e.kind == EventKind::Overload && e.channel.as_deref() == Some(ch))
            .filter(|e| matches!(e.level, Level::Error | Level::Info))
            .map(|e| (e.device_time_s.unwrap(), e.level == Level::Error))
            .collect();
        marks.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut begin = None;
        for (tm, is_begin) in marks {
            match (is_begin, begin) {
                (true, None) => begin = Some(tm),
                (false, Some(b)) => {
                    (0..n)
                        .filter(|&i| t[i] >= b && t[i] < tm)
                        .for_each(|i| over[i] = true);
                    begin = None;
                }
                _ => {}
            }
        }
        if let Some(b) = begin {
            (0..n).filter(|&i| t[i] >= b).for_each(|i| over[i] = true);
        }
    }
    let step = NPERSEG / 2;
    let fits = |len: usize| {
        if len < NPERSEG {
            0
        } else {
            (len - NPERSEG / 2) / step
        }
    };
    // Clean runs of frames, and the segments each holds on its own grid.
    let mut kept = 0;
    let mut run = 0;
    for i in 0..n {
        if over[i] {
            kept += fits(run);
            run = 0;
            continue;
        }
        if gap_before[i] || link_before[i] {
            kept += fits(run);
            run = 0;
        }
        run += 1;
    }
    kept += fits(run);
    // The nominal segments on the counter's span, and what each touches.
    let s0 = seq[0];
    let span = (seq[n - 1] - s0 + 1) as usize;
    let nominal = fits(span);
    let (mut gap, mut link, mut overload) = (0, 0, 0);
    for j in 0..nominal {
        let (a, b) = ((j * step) as u64 + s0, (j * step + NPERSEG) as u64 + s0);
        let inside = |s: u64| s >= a && s < b;
        let crosses = |i: usize| inside(seq[i - 1]) && inside(seq[i]) || (seq[i - 1] + 1..seq[i]).any(inside);
        gap += usize::from((1..n).any(|i| gap_before[i] && crosses(i)));
        link += usize::from((1..n).any(|i| link_before[i] && crosses(i)));
        overload += usize::from((0..n).any(|i| over[i] && inside(seq[i])));
    }
    (kept, nominal, gap, link, overload)
}

#[test]
fn gated_h1_of_a_faulty_run_stays_in_the_clean_run_s_bands_and_the_ungated_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let over = format!("base_angle_rad={OVERLOAD_AT}");
    let (clean, faulty) = std::thread::scope(|s| {
        let clean = s.spawn(|| record(dir.path(), "clean", &[]));
        let faulty = s.spawn(|| {
            record(
                dir.path(),
                "faulty",
                &[
                    "--disconnect-every",
                    "20s",
                    "--disconnect-for",
                    "1s",
                    "--bit-error-rate",
                    "5e-5",
                    "--overload-at",
                    &over,
                ],
            )
        });
        (clean.join().unwrap(), faulty.join().unwrap())
    });
    let c = frf(&clean, &[]);
    let g = frf(&faulty, &[]);
    let u = frf(&faulty, &["--no-gate", "--resample"]);
    // The clean run is not gated away: every nominal segment kept.
    assert_eq!(c["gate"]["kept"], c["gate"]["nominal"], "{}", c["gate"]);

    // The gate's account against the count from the counter and the events.
    let (kept, nominal, gap, link, overload) =
        expected_counts(&faulty, &["base_angle_rad", "frame_angle_rad"]);
    let gate = &g["gate"];
    assert_eq!(gate["kept"].as_u64(), Some(kept as u64), "{gate}");
    assert_eq!(gate["nominal"].as_u64(), Some(nominal as u64), "{gate}");
    assert_eq!(gate["dropped"]["gap"].as_u64(), Some(gap as u64), "{gate}");
    assert_eq!(gate["dropped"]["link"].as_u64(), Some(link as u64), "{gate}");
    assert_eq!(
        gate["dropped"]["overload"].as_u64(),
        Some(overload as u64),
        "{gate}"
    );
    assert_eq!(gate["dropped"]["clock"].as_u64(), Some(0), "{gate}");
    assert_eq!(g["segments"].as_u64(), Some(kept as u64));
    // Each kind of fault was there and cost segments.
    assert!(gap > 0 && overload > 0 && kept < nominal, "{gate}");
    assert!(u.get("gate").is_none(), "ungated: no account");

    // The coherent band of the clean run: 1-15 Hz (the excitation) with coherence >= 0.95.
    let (f, coh) = (floats(&c["f_hz"]), floats(&c["coherence"]));
    let bins: Vec<usize> = (0..f.len())
        .filter(|&i| (1.0..=15.0).contains(&f[i]) && coh[i] >= 0.95)
        .collect();
    assert!(bins.len() > 20, "{} coherent bins", bins.len());
    let (g_out, g_err) = against_clean(&c, &g, &bins);
    let (u_out, u_err) = against_clean(&c, &u, &bins);
    let summary = format!(
        "over {} coherent bins: gated max |H1| error {:.2} %, {g_out} bins outside the clean 95 % band; \
         ungated (resampled) max error {:.2} %, {u_out} bins outside ({})",
        bins.len(),
        100.0 * g_err,
        100.0 * u_err,
        gate
    );
    eprintln!("{summary}");
    // The gated estimate averages a subset of the clean run's segments: unbiased, it leaves
    // a 95 % band at a bin by its random error alone at most about 5 % of the time. Allowed:
    // 10 % of the bins; the ungated one, biased by the interpolated gaps and the clipped
    // input, must leave more, and be off by more than twice the gated error.
    let allowed = bins.len() / 10;
    assert!(g_out <= allowed, "gated: {summary}");
    assert!(u_out > allowed, "ungated: {summary}");
    assert!(u_err > 2.0 * g_err, "{summary}");
}
