//! The H1 matrix of correlated inputs ([`analysis::mimo`]): against SciPy's csd matrices
//! solved with numpy, against the known system that made the record, on an ill-conditioned
//! and a singular pair of inputs, gated, and `analyze frf --inputs` on a recording.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use analysis::gate::{Faults, Gate};
use analysis::mimo::{BinFlag, Mimo, MimoSettings};
use analysis::spectral::{C64, Welch, WelchSettings};
use common::{analyze, assert_fails, p};
use datasets::{ChannelLayout, Field, Frame, WriterOptions};
use serde_json::Value;

fn noise(n: usize, seed: u64) -> Vec<f64> {
    // seeded uniform in [-0.5, 0.5)
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.random::<f64>() - 0.5).collect()
}

const FS: f64 = 1000.0;

/// The mixing of three independent noises into three correlated inputs.
const MIX: [[f64; 3]; 3] = [[1.0, 0.6, 0.3], [0.5, 1.0, 0.4], [0.2, 0.7, 1.0]];

/// FIR taps of path output o <- input i: `TAPS[o][i]`.
const TAPS: [[[f64; 3]; 3]; 3] = [
    [[1.0, 0.5, -0.2], [0.3, -0.1, 0.0], [0.0, 0.2, 0.1]],
    [[-0.2, 0.0, 0.1], [0.8, -0.3, 0.2], [0.25, 0.05, 0.0]],
    [[0.1, 0.1, 0.1], [0.0, -0.3, 0.15], [1.2, 0.0, -0.4]],
];

/// The known transmission of a path at `f_hz`: sum_k b_k exp(-i 2 pi f k / fs).
fn truth(o: usize, i: usize, f_hz: f64) -> C64 {
    TAPS[o][i]
        .iter()
        .enumerate()
        .map(|(k, b)| C64::from_polar(*b, -2.0 * std::f64::consts::PI * f_hz * k as f64 / FS))
        .sum()
}

/// Three correlated inputs and three outputs through the FIR paths plus `noise_amp` noise.
fn record(n: usize, noise_amp: f64) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let e: Vec<Vec<f64>> = (0..3).map(|s| noise(n, 100 + s)).collect();
    let x: Vec<Vec<f64>> = (0..3)
        .map(|a| {
            (0..n)
                .map(|t| (0..3).map(|b| MIX[a][b] * e[b][t]).sum())
                .collect()
        })
        .collect();
    let y: Vec<Vec<f64>> = (0..3)
        .map(|o| {
            let w = noise(n, 200 + o as u64);
            (0..n)
                .map(|t| {
                    let mut v = noise_amp * w[t];
                    for i in 0..3 {
                        for (k, b) in TAPS[o][i].iter().enumerate() {
                            if t >= k {
                                v += b * x[i][t - k];
                            }
                        }
                    }
                    v
                })
                .collect()
        })
        .collect();
    (x, y)
}

fn slices(v: &[Vec<f64>]) -> Vec<&[f64]> {
    v.iter().map(|v| v.as_slice()).collect()
}

fn arr(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

#[test]
fn the_h1_matrix_and_coherences_agree_with_scipy_csd_matrices_solved_with_numpy() {
    let n = 60_000;
    let (x, y) = record(n, 0.05);
    let settings = WelchSettings::new(FS, 512);
    let welch = Welch::new(settings).unwrap();
    let m = welch.spectral_matrix(&slices(&x), &slices(&y)).unwrap();
    let est = Mimo::estimate(&m, welch.window(), &MimoSettings::default()).unwrap();

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("channels.f64");
    let bytes: Vec<u8> = x
        .iter()
        .chain(&y)
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    std::fs::write(&path, bytes).unwrap();
    let kw = serde_json::json!({"fs": FS, "window": "hann", "nperseg": 512, "noverlap": 256, "detrend": "constant"});
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tools/pycheck/mimo.py");
    let out = std::process::Command::new(std::env::var("PYTHON").unwrap_or_else(|_| "python3".into()))
        .args([script, path.to_str().unwrap(), "3", "3", &kw.to_string()])
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "scipy: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = |key: &str| -> Vec<Vec<f64>> { r[key].as_array().unwrap().iter().map(arr).collect() };
    assert_eq!(arr(&r["f"]), est.f_hz);
    // Tolerance: 1e-9 relative (the spectra agree to 1e-10 in scipy_agreement; a solve may
    // add κ times rounding, κ < 100 here), on the coherent bins: multiple coherence >= 0.5
    // (bin 0, the mean removed by the detrend, is rounding noise and left out).
    let coherent: Vec<usize> = (1..est.f_hz.len())
        .filter(|&j| (0..3).all(|o| est.multiple[o][j] >= 0.5))
        .collect();
    assert!(coherent.len() > 250, "{} coherent bins", coherent.len());
    let close = |name: &str, ours: f64, theirs: f64| {
        assert!(
            (ours - theirs).abs() <= 1e-9 * theirs.abs().max(1e-12),
            "{name}: {ours} vs numpy {theirs}"
        );
    };
    let (sre, sim) = (rows("sxy_re"), rows("sxy_im"));
    let (hre, him) = (rows("h_re"), rows("h_im"));
    let (mult, part, ord) = (rows("multiple"), rows("partial"), rows("ordinary"));
    let (cond, scaled) = (arr(&r["cond"]), arr(&r["cond_scaled"]));
    for &j in &coherent {
        close(&format!("cond[{j}]"), est.condition_unscaled[j], cond[j]);
        close(&format!("cond_scaled[{j}]"), est.condition[j], scaled[j]);
        assert_eq!(est.flag[j], BinFlag::Ok);
        for o in 0..3 {
            close(&format!("multiple[{o}][{j}]"), est.multiple[o][j], mult[o][j]);
            for i in 0..3 {
                let k = o * 3 + i;
                let (h, s) = (est.h[k][j], m.sxy[i * 3 + o][j]);
                close(&format!("sxy[{i}{o}][{j}].re"), s.re, sre[i * 3 + o][j]);
                close(&format!("sxy[{i}{o}][{j}].im"), s.im, sim[i * 3 + o][j]);
                let scale = h.norm();
                assert!(
                    (h - C64::new(hre[k][j], him[k][j])).norm() <= 1e-9 * scale,
                    "H[{o}{i}][{j}]: {h} vs numpy {} {}",
                    hre[k][j],
                    him[k][j]
                );
                close(&format!("partial[{k}][{j}]"), est.partial[k][j], part[k][j]);
                close(&format!("ordinary[{k}][{j}]"), est.ordinary[k][j], ord[k][j]);
            }
        }
    }
}

#[test]
fn the_known_paths_lie_in_the_bands_while_one_input_alone_is_biased() {
    let n = 200_000;
    let (x, y) = record(n, 0.05);
    let welch = Welch::new(WelchSettings::new(FS, 512)).unwrap();
    let m = welch.spectral_matrix(&slices(&x), &slices(&y)).unwrap();
    let est = Mimo::estimate(&m, welch.window(), &MimoSettings::default()).unwrap();
    // Every bin but DC and Nyquist: the inputs are white.
    let bins: Vec<usize> = (1..est.f_hz.len() - 1).collect();
    let mut report = Vec::new();
    for o in 0..3 {
        for i in 0..3 {
            let k = o * 3 + i;
            let inside = bins
                .iter()
                .filter(|&&j| {
                    let t = truth(o, i, est.f_hz[j]).norm();
                    est.lo[k][j] <= t && t <= est.hi[k][j]
                })
                .count();
            report.push(format!("H{o}{i}: {inside}/{}", bins.len()));
            assert!(
                inside as f64 >= 0.9 * bins.len() as f64,
                "path {o} <- {i}: {inside} of {} bins in the 95 % band",
                bins.len()
            );
        }
    }
    eprintln!("known |H| inside the 95 % bands: {}", report.join(", "));
    // The bands are simultaneous over a row (F with 2q, 2(n_d - q) degrees of freedom), so
    // wider than one element's: with complex Gaussian errors |dH|^2 / r^2 has the median
    // ln 2 / (q F_{2q}(0.95)) ~ 0.69 / 6.3, |dH| / r ~ 0.33. A band too wide or too narrow
    // by a factor 1.5 falls outside [0.22, 0.5].
    let mut ratios = Vec::new();
    for o in 0..3 {
        for i in 0..3 {
            let k = o * 3 + i;
            for &j in &bins {
                let r = (est.hi[k][j] - est.lo[k][j]) / 2.0;
                if est.lo[k][j] > 0.0 {
                    ratios.push((est.h[k][j] - truth(o, i, est.f_hz[j])).norm() / r);
                }
            }
        }
    }
    ratios.sort_by(f64::total_cmp);
    let med = ratios[ratios.len() / 2];
    eprintln!(
        "median |dH| / band radius {med:.3} over {} path bins",
        ratios.len()
    );
    assert!((0.22..=0.5).contains(&med), "{med}");
    // The single-input H1 of input 0 to output 0 takes in what the correlated inputs 1 and 2
    // send: far from the path, and outside the bands on most bins.
    let c = welch.cross(&x[0], &y[0]).unwrap();
    let single: Vec<C64> = c.pxy.iter().zip(&c.pxx).map(|(a, b)| a / b).collect();
    let rel = |h: C64, j: usize| (h - truth(0, 0, est.f_hz[j])).norm() / truth(0, 0, est.f_hz[j]).norm();
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let single_err = median(bins.iter().map(|&j| rel(single[j], j)).collect());
    let mimo_err = median(bins.iter().map(|&j| rel(est.h[0][j], j)).collect());
    let outside = bins
        .iter()
        .filter(|&&j| {
            let s = single[j].norm();
            s < est.lo[0][j] || s > est.hi[0][j]
        })
        .count();
    eprintln!(
        "H00: median relative error single-input {single_err:.4}, H1 matrix {mimo_err:.5}; single-input |H1| outside the band on {outside}/{} bins",
        bins.len()
    );
    assert!(
        single_err > 0.1 && single_err > 20.0 * mimo_err,
        "{single_err} {mimo_err}"
    );
    assert!(outside as f64 >= 0.9 * bins.len() as f64, "{outside}");
}

#[test]
fn nearly_equal_inputs_are_flagged_and_their_bins_hold_no_numbers() {
    let n = 100_000;
    let (e1, e2, e3, w) = (noise(n, 1), noise(n, 2), noise(n, 3), noise(n, 4));
    // x2 = x1 plus a low-passed difference (an 8-sample mean, zero at 125 Hz and small above):
    // distinguishable below ~100 Hz, nearly equal above.
    let x1 = e1.clone();
    let x2: Vec<f64> = (0..n)
        .map(|t| e1[t] + 0.3 * (t.saturating_sub(7)..=t).map(|s| e2[s]).sum::<f64>() / 8.0)
        .collect();
    let x3 = e3;
    let y: Vec<f64> = (0..n)
        .map(|t| x1[t] + 0.5 * x2[t] + 0.3 * x3[t] + 0.01 * w[t])
        .collect();
    let welch = Welch::new(WelchSettings::new(FS, 256)).unwrap();
    let m = welch.spectral_matrix(&[&x1, &x2, &x3], &[&y]).unwrap();
    let est = Mimo::estimate(&m, welch.window(), &MimoSettings::default()).unwrap();
    let bins = 1..est.f_hz.len();
    let flagged = est.flagged(bins.clone());
    eprintln!("flagged {flagged} of {} bins", est.f_hz.len() - 1);
    assert!(flagged > 10 && flagged < est.f_hz.len() - 11, "{flagged}");
    for j in bins {
        let ok = est.flag[j] == BinFlag::Ok;
        assert_eq!(ok, est.condition[j] <= 1e3, "bin {j}: kappa {}", est.condition[j]);
        for i in 0..3 {
            let h = est.h[i][j];
            let numbers = [h.re, h.im, est.lo[i][j], est.hi[i][j], est.partial[i][j]];
            assert!(
                numbers.iter().all(|v| v.is_finite() == ok),
                "bin {j} ({:?}): {numbers:?}",
                est.flag[j]
            );
        }
        // The combined effect is still determined: y is the inputs' sum but for 1 % noise.
        assert!(est.multiple[0][j] > 0.99, "bin {j}: {}", est.multiple[0][j]);
    }
    // Where the inputs are told apart (kappa < 100), the paths are found.
    for j in (1..est.f_hz.len()).filter(|&j| est.condition[j] < 100.0) {
        for (i, want) in [1.0, 0.5, 0.3].iter().enumerate() {
            let h = est.h[i][j];
            assert!(
                est.lo[i][j] <= *want && *want <= est.hi[i][j],
                "bin {j} H{i} = {h}"
            );
        }
    }
    // Equal inputs: no bin is solved.
    let m = welch.spectral_matrix(&[&x1, &x1, &x3], &[&y]).unwrap();
    let est = Mimo::estimate(&m, welch.window(), &MimoSettings::default()).unwrap();
    assert!(est.flag.iter().all(|f| *f != BinFlag::Ok));
    assert!(est.h.iter().flatten().all(|h| h.re.is_nan()));
}

#[test]
fn gated_it_averages_the_clean_pieces_as_the_single_input_estimate_does() {
    let n = 30_000;
    let (x, y) = record(n, 0.05);
    let welch = Welch::new(WelchSettings::new(FS, 256)).unwrap();
    let (xs, ys) = (slices(&x), slices(&y));
    let (clean, _) = welch.spectral_matrix_gated(&xs, &ys, &Gate::clean(n)).unwrap();
    assert_eq!(clean, welch.spectral_matrix(&xs, &ys).unwrap());
    let gate = Gate {
        faults: Faults {
            frames: n,
            ..Faults::default()
        },
        pieces: vec![0..9_000, 9_500..20_100, 21_000..n],
    };
    let (m, summary) = welch.spectral_matrix_gated(&xs[..1], &ys[..1], &gate).unwrap();
    let (c, csum) = welch.cross_gated(&x[0], &y[0], &gate).unwrap();
    assert_eq!(summary, csum);
    assert_eq!((m.segments, &m.runs), (c.segments, &c.runs));
    assert_eq!(m.sxy[0], c.pxy);
    assert_eq!(m.syy[0], c.pyy);
}

/// A recording of the platform's base and bed fields on the rig's channel, from [`record`]
/// (its inputs as base_z_m, base_pitch_rad, base_roll_rad, its outputs as the bed's), the
/// frames `skip` left out (a gap in the device counter).
fn platform_recording(path: &std::path::Path, n: usize, skip: std::ops::Range<usize>) {
    use vocab::field as f;
    let (x, y) = record(n, 0.05);
    let names = [
        f::BASE_Z_M,
        f::BASE_PITCH_RAD,
        f::BASE_ROLL_RAD,
        f::BED_Z_M,
        f::BED_PITCH_RAD,
        f::BED_ROLL_RAD,
    ];
    let layout = ChannelLayout::new(
        vocab::topic::RIG_SAMPLES,
        vocab::topic::RIG_SAMPLES_SCHEMA,
        names
            .iter()
            .map(|n| Field::new(n, if n.ends_with("_m") { "m" } else { "rad" }, ""))
            .collect(),
    )
    .unwrap();
    let mut w = WriterOptions::new().create(path).unwrap();
    let ch = w.add_channel(&layout).unwrap();
    for s in (0..n).filter(|s| !skip.contains(s)) {
        let ns = 1_000_000_000 + s as u64 * 1_000_000;
        let values = [x[0][s], x[1][s], x[2][s], y[0][s], y[1][s], y[2][s]];
        w.write_frame(
            ch,
            &Frame {
                seq: s as u64,
                device_time_s: s as f64 / FS,
                log_time_ns: ns,
                publish_time_ns: ns,
                values: &values,
            },
        )
        .unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn analyze_frf_with_inputs_prints_the_matrix_and_refuses_bad_names_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("platform.mcap");
    platform_recording(&run, 40_000, 0..0);
    let base = ["frf", p(&run), "--nperseg", "512"];
    let with = |extra: &[&str]| {
        let mut a = base.to_vec();
        a.extend_from_slice(extra);
        analyze(&a)
    };
    let io = [
        "--inputs",
        "base_z_m,base_pitch_rad,base_roll_rad",
        "--outputs",
        "bed_z_m,bed_pitch_rad,bed_roll_rad",
    ];
    let out = with(&io);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        text.contains("3 inputs (base_z_m, base_pitch_rad, base_roll_rad) -> 3 outputs"),
        "{text}"
    );
    assert!(text.contains("0 bins ill-conditioned"), "{text}");
    assert!(
        text.contains("bed_pitch_rad: multiple coherence mean 0.99"),
        "{text}"
    );
    let mut json_args = io.to_vec();
    json_args.push("--json");
    let v: Value = serde_json::from_slice(&with(&json_args).stdout).unwrap();
    let f = arr(&v["f_hz"]);
    let paths = v["paths"].as_array().unwrap();
    assert_eq!(paths.len(), 9);
    // bed_pitch_rad <- base_pitch_rad is record()'s path 1 <- 1, direct
    let pp = &paths[4];
    assert_eq!(
        (pp["output"].as_str(), pp["input"].as_str()),
        (Some("bed_pitch_rad"), Some("base_pitch_rad"))
    );
    assert_eq!(pp["direct"], Value::Bool(true));
    let abs = arr(&pp["abs"]);
    let (lo, hi) = (arr(&pp["abs_lo"]), arr(&pp["abs_hi"]));
    let inside = (1..f.len() - 1)
        .filter(|&j| (lo[j]..=hi[j]).contains(&truth(1, 1, f[j]).norm()))
        .count();
    assert!(inside as f64 >= 0.9 * (f.len() - 2) as f64, "{inside}");
    assert!((abs[10] - truth(1, 1, f[10]).norm()).abs() < 0.05);
    assert_eq!(v["flag"][10], Value::String("ok".into()));
    // The errors, each one line.
    let run_s = p(&run);
    let cases: [(&[&str], &str); 5] = [
        (
            &["--inputs", "base_z_m,nope", "--outputs", "bed_z_m"],
            "no field \"nope\"",
        ),
        (
            &["--inputs", "base_z_m,base_z_m", "--outputs", "bed_z_m"],
            "\"base_z_m\" is named twice as an input",
        ),
        (
            &["--inputs", "base_z_m,bed_z_m", "--outputs", "bed_z_m"],
            "\"bed_z_m\" is named as an input and as an output",
        ),
        (
            &[
                "--inputs",
                "base_z_m,base_pitch_rad,base_roll_rad",
                "--outputs",
                "bed_z_m",
                "--nperseg",
                "16384",
            ],
            "3 inputs need more than 3 averages",
        ),
        (
            &[
                "--inputs",
                "base_z_m",
                "--outputs",
                "bed_z_m",
                "--max-condition",
                "0.5",
            ],
            "invalid setting max condition: 0.5 must be at least 1",
        ),
    ];
    for (extra, needle) in cases {
        let mut a = vec!["frf", run_s];
        a.extend_from_slice(extra);
        assert_fails(&analyze(&a), needle);
    }
}

#[test]
fn one_input_on_the_command_line_is_analyze_frf_and_a_gap_is_gated_around() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("gap.mcap");
    platform_recording(&run, 40_000, 20_000..20_100);
    let json = |args: &[&str]| -> Value {
        let out = analyze(args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let r = p(&run);
    let single = json(&[
        "frf",
        r,
        "--input",
        "base_z_m",
        "--output",
        "bed_z_m",
        "--nperseg",
        "512",
        "--json",
    ]);
    let matrix = json(&[
        "frf",
        r,
        "--inputs",
        "base_z_m",
        "--outputs",
        "bed_z_m",
        "--nperseg",
        "512",
        "--json",
    ]);
    assert_eq!(matrix["gate"], single["gate"]);
    let g = &matrix["gate"];
    assert!(g["kept"].as_u64() < g["nominal"].as_u64(), "{g}");
    assert_eq!(matrix["paths"][0]["abs"], single["h1_abs"]);
    assert_eq!(matrix["paths"][0]["ordinary_coherence"], single["coherence"]);
    assert_eq!(matrix["edof"], single["edof"]);
    // With three inputs the gap is gated around as well: the same segments.
    let three = json(&[
        "frf",
        r,
        "--inputs",
        "base_z_m,base_pitch_rad,base_roll_rad",
        "--outputs",
        "bed_z_m",
        "--nperseg",
        "512",
        "--json",
    ]);
    assert_eq!(three["gate"], single["gate"]);
}

#[test]
fn units_do_not_make_a_bin_ill_conditioned() {
    // The same record with input 1 in units 1e4 times smaller (mm for m, say) and input 2 in
    // units 1e3 times larger: Sxx's own condition number grows by about 1e14, the scaled one
    // (what is flagged) does not move, and H's columns scale by the inverse.
    let n = 40_000;
    let (mut x, y) = record(n, 0.05);
    let welch = Welch::new(WelchSettings::new(FS, 256)).unwrap();
    let m = welch.spectral_matrix(&slices(&x), &slices(&y)).unwrap();
    let a = Mimo::estimate(&m, welch.window(), &MimoSettings::default()).unwrap();
    let scale = [1.0, 1e4, 1e-3];
    for (v, s) in x.iter_mut().zip(scale) {
        v.iter_mut().for_each(|v| *v *= s);
    }
    let m = welch.spectral_matrix(&slices(&x), &slices(&y)).unwrap();
    let b = Mimo::estimate(&m, welch.window(), &MimoSettings::default()).unwrap();
    assert_eq!(a.flag, b.flag);
    assert!(a.flag[1..].iter().all(|f| *f == BinFlag::Ok));
    for j in 1..a.f_hz.len() {
        assert!(
            (a.condition[j] - b.condition[j]).abs() <= 1e-9 * a.condition[j],
            "bin {j}"
        );
        assert!(
            b.condition_unscaled[j] > 1e12 * a.condition_unscaled[j].min(1e3),
            "bin {j}"
        );
        for o in 0..3 {
            // tolerance 1e-9 relative: the solve of a badly scaled but well-conditioned matrix
            assert!((a.multiple[o][j] - b.multiple[o][j]).abs() <= 1e-9, "bin {j}");
            for (i, s) in scale.iter().enumerate() {
                let (ha, hb) = (a.h[o * 3 + i][j], b.h[o * 3 + i][j] * s);
                assert!(
                    (ha - hb).norm() <= 1e-9 * ha.norm().max(1e-3),
                    "bin {j}: {ha} vs {hb}"
                );
            }
        }
    }
}

#[test]
fn a_platform_path_is_compared_with_the_linear_model_c_of_the_platform_table() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("platform.mcap");
    platform_recording(&run, 20_000, 0..0);
    let model = |params: Option<&std::path::Path>| -> (Vec<f64>, Vec<f64>) {
        let mut args = vec![
            "frf",
            p(&run),
            "--input",
            "base_pitch_rad",
            "--output",
            "bed_pitch_rad",
            "--json",
        ];
        if let Some(f) = params {
            args.extend(["--params", p(f)]);
        }
        let out = analyze(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        (arr(&v["f_hz"]), arr(&v["analytic_abs"]))
    };
    // PROPOSED: the full Model C's pitch path, which MODEL.md 4.9 puts within 6.902e-4
    // (relative) of the decomposed one, Model A's, over 5-9 Hz; but not equal to it.
    let (f, t) = model(None);
    let a = replay::params::TandemParams::default();
    let (mut worst, mut any) = (0.0f64, 0.0f64);
    for (f, t) in f.iter().zip(&t).filter(|(f, _)| (5.0..=9.0).contains(*f)) {
        let ta = replay::linear::tandem_transmissibility(&a, *f).norm();
        worst = worst.max((t - ta).abs() / ta);
        any = any.max((t - ta).abs());
    }
    assert!(worst <= 6.91e-4, "full vs decomposed {worst:e}");
    assert!(any > 1e-9, "Model A's numbers, not Model C's");
    // The file's [platform] table is the model: a stiffer outer gimbal spring.
    let params = dir.path().join("p.toml");
    std::fs::write(&params, "[platform]\nk_o_n_m_per_rad = 2000.0\n").unwrap();
    let (_, stiff) = model(Some(&params));
    let band = |v: &[f64]| -> f64 {
        let s: Vec<f64> = f
            .iter()
            .zip(v)
            .filter(|(f, _)| (5.0..=9.0).contains(*f))
            .map(|(_, v)| *v)
            .collect();
        s.iter().sum::<f64>() / s.len() as f64
    };
    assert!(
        band(&stiff) > 2.0 * band(&t),
        "{} against {}",
        band(&stiff),
        band(&t)
    );
}
