#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! The emulated whole platform (`--profile platform`, Model C): a real recording through the
//! pty and the binary, and the library's `Rig` directly for the statistics that need long runs
//! (the rig is deterministic from its seed, so the two give the same samples).

mod common;
use common::{acquire, p, run, stderr};

use acquire::emulator::{EmulatorConfig, EmulatorRecord, Rig};
use acquire::emulator_platform::{self, PlatformRig};
use analysis::frf::{Frf, frf_band};
use analysis::spectral::{Welch, WelchSettings};
use datasets::{Health, Recording, TimeRange};
use replay::engine::ReplaySettings;
use replay::platform::PlatformParams;
use vocab::Profile;

const NAMES: [&str; 8] = [
    "base_z_m",
    "base_pitch_rad",
    "base_roll_rad",
    "bed_pitch_rad",
    "bed_roll_rad",
    "bed_z_m",
    "beta_x_rad",
    "beta_y_rad",
];

fn platform(correlation: f64) -> EmulatorConfig {
    EmulatorConfig {
        profile: Profile::Platform,
        platform: PlatformRig {
            base_correlation: correlation,
            ..PlatformRig::default()
        },
        ..EmulatorConfig::default()
    }
}

/// `n` samples of `cfg`'s rig: the measured values (SI, per channel) and the noiseless truth.
fn samples(cfg: &EmulatorConfig, n: usize) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let mut rig = Rig::new(cfg).unwrap();
    let channels = rig.descriptor().channels.clone();
    let (mut measured, mut truth) = (vec![Vec::new(); channels.len()], vec![Vec::new(); channels.len()]);
    for _ in 0..n {
        let s = rig.next_sample().unwrap();
        for (j, c) in channels.iter().enumerate() {
            measured[j].push(c.to_si(s.raw[j]));
            truth[j].push(s.truth[j]);
        }
    }
    (measured, truth)
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

fn std(x: &[f64]) -> f64 {
    let m = mean(x);
    (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
}

fn correlation(x: &[f64], y: &[f64]) -> f64 {
    let (mx, my) = (mean(x), mean(y));
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    sxy / (x.len() as f64 * std(x) * std(y))
}

/// Σ_k ρ(k)² over lags |k| < max_lag: a band-limited series of n samples has about
/// n / that many independent ones (Bartlett's variance of a correlation coefficient).
fn autocorrelation_sum(x: &[f64], max_lag: usize) -> f64 {
    let m = mean(x);
    let d: Vec<f64> = x.iter().map(|v| v - m).collect();
    let c0: f64 = d.iter().map(|v| v * v).sum();
    let mut sum = 1.0;
    for k in 1..max_lag {
        let ck: f64 = d[..d.len() - k].iter().zip(&d[k..]).map(|(a, b)| a * b).sum();
        sum += 2.0 * (ck / c0).powi(2);
    }
    sum
}

/// A 20 s platform emulation at 1 kHz through the pty and the binary records all eight
/// channels with their units and the `emulator` record's platform settings; its responses are
/// the noiseless truth (the library's rig of the same seed) within the sensor noise.
#[test]
fn a_platform_recording_has_its_eight_channels_and_matches_the_truth_within_the_noise() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("platform.mcap");
    let o = run(acquire().args([
        "--emulate",
        "--profile",
        "platform",
        "--duration",
        "20s",
        "--out",
        p(&out),
        "--quiet",
    ]));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let rec = Recording::open(&out).unwrap();
    let cols = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
    let n = 20_000;
    assert_eq!(cols.seq, (0..n as u64).collect::<Vec<_>>());
    let got: Vec<(&str, &str)> = cols.fields.iter().map(|f| (f.0.as_str(), f.1.as_str())).collect();
    let units = ["m", "rad", "rad", "rad", "rad", "m", "rad", "rad"];
    assert_eq!(got, NAMES.iter().copied().zip(units).collect::<Vec<_>>());
    let emu: EmulatorRecord = rec.metadata().unwrap().unwrap();
    assert_eq!(emu.profile, "platform");
    assert_eq!(emu.base_z_std_m, Some(0.005));
    assert_eq!(emu.base_correlation, Some(0.0));
    assert_eq!(emu.z_noise_m, Some(1e-6));
    assert!(
        emu.base_motion.as_deref().is_some_and(|m| m.contains("spline")),
        "{emu:?}"
    );

    // The same rig in the library: its truth, and (a check of determinism) its samples.
    let cfg = platform(0.0);
    let (measured, truth) = samples(&cfg, n);
    let specs = Rig::new(&cfg).unwrap().descriptor().channels.clone();
    for (j, spec) in specs.iter().enumerate() {
        assert_eq!(cols.fields[j].2, measured[j], "{}", NAMES[j]);
        // recorded − truth is the sensor noise and the ADC step q: its standard deviation is
        // sqrt(σ² + q²/12) to 1/sqrt(2 n) = 0.5 % relative (n = 20000): held to 5 %; its mean
        // to 5 standard errors; no sample beyond 6 σ (p ≈ 2e-9 per sample).
        let sd = if spec.unit == "m" { 1e-6 } else { 2e-5 };
        let expected = (sd * sd + spec.scale * spec.scale / 12.0).sqrt();
        let e: Vec<f64> = cols.fields[j]
            .2
            .iter()
            .zip(&truth[j])
            .map(|(a, b)| a - b)
            .collect();
        let s = std(&e);
        assert!(
            (s / expected - 1.0).abs() < 0.05,
            "{}: {s:e} vs {expected:e}",
            NAMES[j]
        );
        assert!(
            mean(&e).abs() < 5.0 * expected / (n as f64).sqrt(),
            "{}",
            NAMES[j]
        );
        let max = e.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(max < 6.0 * expected, "{}: {max:e}", NAMES[j]);
    }
    // The responses are there: bed pitch of order |T| 0.01 rad, far above the noise.
    assert!(std(&truth[3][5000..]) > 5.0 * 2e-5, "{}", std(&truth[3][5000..]));
}

/// The emulator's truth is `replay --model platform`'s replay of the noiseless inputs: the
/// replay library's whole-record simulation (`replay::sim::simulate`, the stream that the
/// `replay` binary runs) gives the same outputs bit for bit, but for the last intervals, which
/// the whole record's spline closes with its clamped end.
#[test]
fn the_truth_is_the_replay_of_the_noiseless_inputs_bit_for_bit() {
    let n = 3000;
    let (_, truth) = samples(&platform(0.5), n);
    let t: Vec<f64> = (0..n).map(|k| k as f64 / 1000.0).collect();
    let drive = replay::sim::Drive {
        t_s: &t,
        excitation: &truth[1],
        inner: None,
        disturbance: None,
        base_z: Some(&truth[0]),
        base_roll: Some(&truth[2]),
    };
    let file = replay::params::ParamFile::load_or_default(None).unwrap();
    let sim = replay::sim::simulate(
        vocab::Model::Platform,
        &file,
        &ReplaySettings::default(),
        &drive,
        &mut |_| (),
    )
    .unwrap();
    let keep = n - 300;
    for k in (0..n).take(keep) {
        let want: [f64; 5] = std::array::from_fn(|c| sim.columns[c][k]);
        let got: [f64; 5] = std::array::from_fn(|c| truth[3 + c][k]);
        assert_eq!(
            got.map(f64::to_bits),
            want.map(f64::to_bits),
            "sample {k}: {got:?} vs {want:?}"
        );
    }
    // The tail differs only by the spline's end condition: small, not zero.
    let last = n - 1;
    assert!((truth[3][last] - sim.columns[0][last]).abs() < 1e-6);
}

/// `--base-correlation 0.5`: every pair of measured inputs has a correlation coefficient of
/// 0.5, and 0 without it. Tolerance: Bartlett's standard error of r for band-limited series,
/// (1 − ρ²) / sqrt(n_eff) with n_eff = n / Σρ(k)² measured from the pitch input (about
/// 2 B T ≈ 1700 for 60 s of 1-15 Hz), held to 4 of them.
#[test]
fn correlated_inputs_have_the_asked_correlation_coefficient() {
    let n = 60_000;
    for rho in [0.5, 0.0] {
        let (measured, _) = samples(&platform(rho), n);
        let n_eff = n as f64 / autocorrelation_sum(&measured[1], 3000);
        assert!((1000.0..3000.0).contains(&n_eff), "{n_eff}");
        let tol = 4.0 * (1.0 - rho * rho) / n_eff.sqrt();
        for (a, b) in [(0, 1), (0, 2), (1, 2)] {
            let r = correlation(&measured[a], &measured[b]);
            assert!(
                (r - rho).abs() < tol,
                "{} vs {}: r = {r:.4}, want {rho} ± {tol:.4}",
                NAMES[a],
                NAMES[b]
            );
        }
        // The scales: z0 in metres, pitch and roll in radians, to 4 standard errors of a
        // standard deviation (1 / sqrt(2 n_eff) relative).
        let rel = 4.0 / (2.0 * n_eff).sqrt();
        for (j, want) in [(0, 0.005), (1, 0.01), (2, 0.01)] {
            let s = std(&measured[j]);
            assert!((s / want - 1.0).abs() < rel, "{}: {s}", NAMES[j]);
        }
    }
}

/// The direct transmission |bed_pitch / base_pitch| of uncorrelated inputs, a Welch H1 in
/// 2-12 Hz, agrees with Model C's linear T_pitch (MODEL.md 4.9's table) within its 99.9 %
/// random-error band (Bendat & Piersol, from the coherence and the averages).
///
/// The inputs are small (1 mrad, 0.5 mm), where the nonlinear model is linear: at the default
/// 10 mrad and 5 mm its |H1| lies 0.4-1 % below the linear T at 5-9 Hz, and the vertical's
/// intermodulation (MODEL.md 4.9's 2 f_z and f_φ ± f_z lines) lowers the coherence to 0.96.
/// The angle sensors are 2 µrad ones, so that the bed's 13 µrad response stands well above them.
#[test]
fn the_pitch_transmission_is_model_cs_within_the_frfs_bands() {
    let fs = 1000.0;
    let n = 200_000;
    let mut cfg = platform(0.0);
    cfg.base_std_rad = 1e-3;
    cfg.platform.base_z_std_m = 5e-4;
    cfg.angle_noise_rad = 2e-6;
    let (measured, _) = samples(&cfg, n);
    // The start from rest has settled after 5 s (slowest pole -1.18 1/s).
    let skip = 5000;
    // 0.25 Hz lines: Hann's main lobe (±2 lines) then averages T over ±0.5 Hz only, where
    // T's curvature near its 3 Hz minimum biases |H1| by well under 0.5 %.
    let welch = Welch::new(WelchSettings::new(fs, 4000)).unwrap();
    let c = welch.cross(&measured[1][skip..], &measured[3][skip..]).unwrap();
    let frf = Frf::from_cross(&c, welch.window());
    let (lo, hi, _) = frf_band(&frf.h1, &frf.coherence, frf.edof, 0.999).unwrap();
    // MODEL.md 4.9, |T_pitch| of the linear Model C.
    for (f_hz, want) in [
        (2.0, 0.013228),
        (3.0, 0.012546),
        (5.0, 0.012830),
        (7.0, 0.014127),
        (9.0, 0.016440),
        (12.0, 0.023410),
    ] {
        let j = frf.f_hz.iter().position(|&f| (f - f_hz).abs() < 1e-9).unwrap();
        let got = frf.h1[j].norm();
        assert!(
            (lo[j]..=hi[j]).contains(&want),
            "{f_hz} Hz: |H1| {got:.6} in [{:.6}, {:.6}] (coherence {:.5}), MODEL.md {want}",
            lo[j],
            hi[j],
            frf.coherence[j]
        );
        eprintln!(
            "{f_hz} Hz: |H1| {got:.6} ({:+.2e} relative), band ±{:.2e}, coherence {:.4}, MODEL.md {want}",
            got / want - 1.0,
            (hi[j] - got) / got,
            frf.coherence[j]
        );
    }
}

/// Faults go onto the platform rig's frames as onto the others': the health counters equal
/// what was injected.
#[test]
fn faults_inject_on_the_platform_rig_as_on_the_others() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("faults.mcap");
    let o = run(acquire().args([
        "--emulate",
        "--profile",
        "platform",
        "--duration",
        "3s",
        "--seed",
        "11",
        "--bit-error-rate",
        "0.01",
        "--garbage-per-s",
        "5",
        "--quiet",
        "--out",
        p(&out),
    ]));
    assert_eq!(o.status.code(), Some(3), "faults are data loss: {}", stderr(&o));
    let rec = Recording::open(&out).unwrap();
    let emu: EmulatorRecord = rec.metadata().unwrap().unwrap();
    let h: Health = rec.metadata().unwrap().unwrap();
    let (bit_errors, garbage) = (emu.injected.bit_errors, emu.injected.garbage_bursts);
    assert!(bit_errors > 10 && garbage > 3, "{emu:?}");
    assert_eq!(h.crc_failures, bit_errors);
    assert_eq!(h.frames_missing, bit_errors);
    assert_eq!((h.framing_errors, h.resyncs), (garbage, garbage));
    assert_eq!(h.frames + h.frames_missing, 3000);
}

/// Bad platform settings are one line naming the flag; an overload on any channel is counted.
#[test]
fn bad_platform_settings_are_refused_and_overloads_apply_to_its_channels() {
    for (flag, value, says) in [
        ("--base-correlation", "1", "--base-correlation"),
        ("--base-z-std", "inf", "--base-z-std"),
        ("--excitation", "step", "--excitation"),
    ] {
        let o = run(acquire().args([
            "emulate",
            "--profile",
            "platform",
            "--duration",
            "1s",
            flag,
            value,
        ]));
        assert_eq!(o.status.code(), Some(1), "{flag}");
        let e = stderr(&o);
        assert!(e.contains(says) && e.trim().lines().count() == 1, "{e}");
    }
    // An unstable truth is refused before a sample (Model C's linearized poles); the ideal
    // vertical's held sensor states are no marginal poles.
    let mut cfg = platform(0.0);
    cfg.platform.params.k_c_n_m_per_rad = -500.0;
    let e = Rig::new(&cfg).err().expect("unstable");
    assert!(
        matches!(e, acquire::AcquireError::UnstableTruth { max_re_per_s, .. } if max_re_per_s > 0.0),
        "{e}"
    );
    cfg.platform.params = PlatformParams {
        sensor: replay::params::VerticalSensor::Ideal,
        ..PlatformParams::default()
    };
    cfg.validate().unwrap();
    let mut cfg = platform(0.0);
    cfg.overload_at = vec![("bed_z_m".into(), 0.002)];
    let mut rig = Rig::new(&cfg).unwrap();
    for _ in 0..5000 {
        rig.next_sample().unwrap();
    }
    assert!(rig.overloads()["bed_z_m"] > 0, "{:?}", rig.overloads());
    // The mixing matrix's rows are unit vectors with pairwise products r.
    let l = emulator_platform::mixing(0.3);
    for i in 0..3 {
        for j in 0..3 {
            let dot: f64 = (0..3).map(|k| l[i][k] * l[j][k]).sum();
            let want = if i == j { 1.0 } else { 0.3 };
            assert!((dot - want).abs() < 1e-15, "{i}{j}: {dot}");
        }
    }
}

/// Issue 20 item 4 on the whole rig: with correlated inputs (0.5 between every pair), the H1
/// matrix of the three base inputs to the bed's pitch, roll and height is the linear Model C's
/// T(s) (`replay::platform::linear`, MODEL.md 4.8) inside its simultaneous 95 % bands on at
/// least 90 % of the 0.5 Hz lines in 2-12 Hz for every path, while a single-input H1 of the
/// vertical input to the bed's pitch, whose true transmission is 0 (MODEL.md 4.9), shows the
/// pitch path leaking in through the correlation: the matrix estimate removes it. Small inputs
/// (1 mrad, 0.5 mm) keep the rig linear to ~0.1 % (see the pitch test above).
#[test]
fn the_h1_matrix_of_correlated_inputs_is_model_cs_linear_matrix() {
    use analysis::mimo::{BinFlag, Mimo, MimoSettings};
    use replay::platform::linear::{SecondOrder, Variant, s_of};
    let fs = 1000.0;
    let n = 200_000;
    let mut cfg = platform(0.5);
    cfg.base_std_rad = 1e-3;
    cfg.platform.base_z_std_m = 5e-4;
    cfg.angle_noise_rad = 2e-6;
    let (measured, _) = samples(&cfg, n);
    let skip = 5000;
    let welch = Welch::new(WelchSettings::new(fs, 2000)).unwrap();
    let cut = |j: usize| &measured[j][skip..];
    // Inputs in the model's order [z0, φ0, ψ0]; outputs [θ_b, ϕ_b, z_b].
    let m = welch
        .spectral_matrix(&[cut(0), cut(1), cut(2)], &[cut(3), cut(4), cut(5)])
        .unwrap();
    let est = Mimo::estimate(&m, welch.window(), &MimoSettings::default()).unwrap();
    let model = SecondOrder::new(&PlatformParams::default(), Variant::Full)
        .unwrap()
        .first_order()
        .unwrap();
    let band: Vec<usize> = (0..est.f_hz.len())
        .filter(|&j| (2.0..=12.0).contains(&est.f_hz[j]))
        .collect();
    assert!(
        band.iter().all(|&j| est.flag[j] == BinFlag::Ok),
        "correlation 0.5 is well conditioned"
    );
    let (mut inside, mut total) = ([[0usize; 3]; 3], band.len());
    for &j in &band {
        let t = model.transfer(s_of(est.f_hz[j])).unwrap();
        for o in 0..3 {
            for i in 0..3 {
                let want = t[(o, i)].norm();
                if (est.lo[o * 3 + i][j]..=est.hi[o * 3 + i][j]).contains(&want) {
                    inside[o][i] += 1;
                }
            }
        }
    }
    eprintln!("bins inside the 95 % bands, of {total}: {inside:?}");
    for (o, row) in inside.iter().enumerate() {
        for (i, &k) in row.iter().enumerate() {
            assert!(
                10 * k >= 9 * total,
                "path input {i} -> output {o}: {k} of {total} inside"
            );
        }
    }
    // The direct paths are the model's to a few percent, not just inside wide bands. The
    // vertical's from 5 Hz only: its resonance at 1.5 Hz (zeta 0.2) lies inside the Hann main
    // lobe (±1 Hz at these 0.5 Hz lines) of the lines below, whose |H1| it biases.
    for (o, i, from_hz) in [(0, 1, 2.0), (1, 2, 2.0), (2, 0, 5.0)] {
        let worst = band
            .iter()
            .filter(|&&j| est.f_hz[j] >= from_hz)
            .map(|&j| {
                let want = model.transfer(s_of(est.f_hz[j])).unwrap()[(o, i)].norm();
                (est.h[o * 3 + i][j].norm() / want - 1.0).abs()
            })
            .fold(0.0, f64::max);
        eprintln!("direct path {i} -> {o}: worst relative error {worst:.2e}");
        assert!(worst < 0.03, "direct path {i} -> {o}: {worst:e}");
    }
    // z0 -> θ_b: exactly 0 in the model. One input alone sees the correlated pitch path.
    total = band.len();
    let single = welch.cross(cut(0), cut(3)).unwrap();
    let single = analysis::frf::Frf::from_cross(&single, welch.window());
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let alone = median(band.iter().map(|&j| single.h1[j].norm()).collect());
    // Path o q + i = 0: output θ_b (o = 0) from input z0 (i = 0).
    let matrix = median(band.iter().map(|&j| est.h[0][j].norm()).collect());
    eprintln!(
        "z0 -> bed pitch over {total} lines: single-input median {alone:.3e} rad/m, matrix {matrix:.3e}"
    );
    assert!(
        matrix * 20.0 < alone,
        "single {alone:e} against matrix {matrix:e}"
    );
}
