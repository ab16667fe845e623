//! The live model overlay gives the numbers `replay` + `analyze metrics` give afterwards over
//! the same samples: a run whose frame angle is a slightly different rig's (plus sensor noise),
//! its replay through the nominal model written as a simulated recording as `replay` writes
//! one, `analyze metrics` on the pair; and the same samples pushed live, in uneven batches,
//! through `LiveModel` and through the dashboard.

#![cfg(feature = "live-model")]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use std::path::Path;

use analysis::live_model::{LiveModel, LiveParams};
use analysis::metrics::Band;
use analysis::spectral::WelchSettings;
use analysis::tui::{ChannelInfo, Dashboard, Event, LiveSpec, Settings, Source};
use common::{analyze, p};
use datasets::{ChannelLayout, Field, Frame, Recording, TimeRange, WriterOptions};
use replay::engine::{ReplaySettings, replay_tandem};
use replay::params::TandemParams;

const NPERSEG: usize = 2048;

struct Run {
    t: Vec<f64>,
    base: Vec<f64>,
    frame: Vec<f64>,
}

/// A 40 s run: the synthetic base excitation, and the frame angle of a rig 10 % stiffer in its
/// compensation than the nominal one, with 2e-5 rad of sensor noise; and its nominal replay.
fn write_pair(run: &Path, sim: &Path) -> Run {
    let synth = run.with_extension("synth.mcap");
    datasets::synth::write_synth(
        &synth,
        &datasets::synth::SynthSpec {
            seconds: 40.0,
            ..Default::default()
        },
        false,
    )
    .unwrap();
    let cols = Recording::open(&synth)
        .unwrap()
        .read_columns("/rig/samples", TimeRange::ALL)
        .unwrap();
    let base = cols.field("base_angle_rad").unwrap().to_vec();
    let t = cols.device_time_s.clone();
    let truth = TandemParams {
        k_c_n_m_per_rad: 1.1 * TandemParams::default().k_c_n_m_per_rad,
        ..Default::default()
    };
    let settings = ReplaySettings::default();
    let measured = replay_tandem(&truth, &settings, &t, &base).unwrap();
    // Seeded sensor noise, a fixed linear congruential sequence mapped to +-3.5e-5 rad.
    let mut state = 12_345u64;
    let frame: Vec<f64> = measured
        .frame_angle_rad
        .iter()
        .map(|v| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            v + ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 7e-5
        })
        .collect();
    let nominal = replay_tandem(&TandemParams::default(), &settings, &t, &base).unwrap();
    let write = |path: &Path, topic: &str, schema: &str, fields: &[&str], columns: &[&[f64]]| {
        let layout = ChannelLayout::new(
            topic,
            schema,
            fields.iter().map(|f| Field::new(f, "rad", "")).collect(),
        )
        .unwrap();
        let mut w = WriterOptions::new().create(path).unwrap();
        let ch = w.add_channel(&layout).unwrap();
        for i in 0..t.len() {
            let row: Vec<f64> = columns.iter().map(|c| c[i]).collect();
            w.write_frame(
                ch,
                &Frame {
                    seq: cols.seq[i],
                    device_time_s: t[i],
                    log_time_ns: cols.log_time_ns[i],
                    publish_time_ns: cols.publish_time_ns[i],
                    values: &row,
                },
            )
            .unwrap();
        }
        w.finish().unwrap();
    };
    write(
        run,
        "/rig/samples",
        "gyrorig/msg/RigSamples",
        &["base_angle_rad", "frame_angle_rad"],
        &[&base, &frame],
    );
    write(
        sim,
        "/sim/tandem",
        "gyrorig/msg/SimTandem",
        &["frame_angle_rad"],
        &[&nominal.frame_angle_rad],
    );
    Run { t, base, frame }
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1e-12)
}

#[test]
fn the_live_numbers_are_replay_and_analyze_metrics_over_the_same_samples() {
    let dir = tempfile::tempdir().unwrap();
    let (run_path, sim_path) = (dir.path().join("run.mcap"), dir.path().join("sim.mcap"));
    let run = write_pair(&run_path, &sim_path);
    let n = NPERSEG.to_string();
    let out = analyze(&[
        "metrics",
        p(&run_path),
        "--sim",
        p(&sim_path),
        "--nperseg",
        &n,
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (fit, err, bins) = (
        m["fit_percent"].as_f64().unwrap(),
        m["frf_error"].as_f64().unwrap(),
        m["frf_error_bins"].as_u64().unwrap(),
    );
    // A rig 10 % off: a good fit, not a perfect one, and a visible FRF error.
    eprintln!("analyze metrics: fit {fit} %, FRF error {err} over {bins} bins");
    assert!(fit > 60.0 && fit < 99.9, "fit {fit}");
    assert!(
        err > 1e-3 && err < 0.5 && bins > 5,
        "FRF error {err} over {bins} bins"
    );

    // Live, in batches of 37 samples (as a serial link delivers them, out of step with the
    // segments): the same model from the first sample, the same spectra.
    let welch = WelchSettings::new(1000.0, NPERSEG);
    let band = Band {
        lo_hz: 5.0,
        hi_hz: 9.0,
    };
    let mut live = LiveModel::new(
        LiveParams::Tandem(Box::default()),
        ReplaySettings::default(),
        welch,
        band,
        0.5,
    )
    .unwrap();
    let nominal = Recording::open(&sim_path)
        .unwrap()
        .read_columns("/sim/tandem", TimeRange::ALL)
        .unwrap();
    let mut k = 0;
    while k < run.t.len() {
        let e = (k + 37).min(run.t.len());
        let sims = live
            .push(&run.t[k..e], &run.base[k..e], &run.frame[k..e])
            .unwrap();
        // The simulated response is the replay's, bit for bit.
        assert_eq!(sims, &nominal.field("frame_angle_rad").unwrap()[k..e]);
        k = e;
    }
    let got = live.fit_now().unwrap();
    assert!(
        close(got.fit_percent, fit, 1e-9),
        "{} against {fit}",
        got.fit_percent
    );
    assert!(close(got.frf_error, err, 1e-9), "{} against {err}", got.frf_error);
    assert_eq!(got.frf_error_bins as u64, bins);
    assert_eq!(got.samples as usize, run.t.len());
    assert_eq!(got.averages, (run.t.len() - NPERSEG) / (NPERSEG / 2) + 1);

    // The dashboard steps the same model (its segments are 2 s: 2048 samples at 1 kHz) and its
    // title shows the numbers of the last average.
    let mut d = Dashboard::new(Settings::default()).with_live_model(LiveSpec {
        params: LiveParams::Tandem(Box::default()),
        replay: ReplaySettings::default(),
    });
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: vec![
            ChannelInfo::new("base_angle_rad", "rad"),
            ChannelInfo::new("frame_angle_rad", "rad"),
        ],
        fs_hz: 1000.0,
    });
    let mut again = LiveModel::new(
        LiveParams::Tandem(Box::default()),
        ReplaySettings::default(),
        welch,
        band,
        0.5,
    )
    .unwrap();
    let mut k = 0;
    while k < run.t.len() {
        let e = (k + 250).min(run.t.len());
        let values: Vec<f64> = (k..e).flat_map(|i| [run.base[i], run.frame[i]]).collect();
        d.handle(Event::Samples {
            source: Source::Measured,
            t_s: run.t[k..e].to_vec(),
            values,
        });
        again
            .push(&run.t[k..e], &run.base[k..e], &run.frame[k..e])
            .unwrap();
        k = e;
    }
    let shown = d.live_numbers().expect("numbers after the first average");
    let f = again.fit().unwrap();
    assert_eq!(
        (shown.fit_percent, shown.frf_error, shown.averages),
        (f.fit_percent, f.frf_error, f.averages)
    );
    assert_eq!(shown.averages, got.averages);
    // At the last average the spectra are the whole record's: the FRF error is the same.
    assert!(
        close(shown.frf_error, err, 1e-9),
        "{} against {err}",
        shown.frf_error
    );
    assert!(d.live_stopped().is_none());
}

#[test]
fn a_model_that_cannot_follow_says_so_and_the_dashboard_goes_on() {
    let unstable = TandemParams {
        k_c_n_m_per_rad: -500.0,
        ..Default::default()
    };
    let mut d = Dashboard::new(Settings::default()).with_live_model(LiveSpec {
        params: LiveParams::Tandem(Box::new(unstable)),
        replay: ReplaySettings::default(),
    });
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: vec![
            ChannelInfo::new("base_angle_rad", "rad"),
            ChannelInfo::new("frame_angle_rad", "rad"),
        ],
        fs_hz: 1000.0,
    });
    for k in 0..200 {
        let t: Vec<f64> = (0..100).map(|i| (k * 100 + i) as f64 * 1e-3).collect();
        let values: Vec<f64> = t.iter().flat_map(|&t| [0.01 * (7.0 * t).sin(), 0.0]).collect();
        d.handle(Event::Samples {
            source: Source::Measured,
            t_s: t,
            values,
        });
        if d.live_stopped().is_some() {
            break;
        }
    }
    let why = d.live_stopped().expect("the diverging model stops");
    assert!(why.starts_with("live model stopped:"), "{why}");
}

/// Three base inputs: sums of sines over 1-15 Hz with seeded phases (z0 in m, φ0, ψ0 in rad).
fn platform_base(n: usize) -> (Vec<f64>, [Vec<f64>; 3]) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let t: Vec<f64> = (0..n).map(|i| i as f64 / 1000.0).collect();
    let mut channel = |amp: f64| -> Vec<f64> {
        let phases: Vec<(f64, f64)> = (1..=15)
            .map(|f| (f as f64, rng.random::<f64>() * std::f64::consts::TAU))
            .collect();
        t.iter()
            .map(|&t| {
                amp * phases
                    .iter()
                    .map(|(f, ph)| (std::f64::consts::TAU * f * t + ph).sin())
                    .sum::<f64>()
                    / 15.0
            })
            .collect()
    };
    let base = [channel(1e-3), channel(0.01), channel(0.01)];
    (t, base)
}

#[test]
fn the_platform_live_model_is_model_cs_replay_over_the_same_samples() {
    use replay::platform::stream::PlatformBatches;
    let n = 20_000;
    let (t, base) = platform_base(n);
    // The replay's Model C over the whole record: bed pitch is output 0 of SIM_PLATFORM.
    let mut whole = PlatformBatches::new(&Default::default(), &ReplaySettings::default()).unwrap();
    let mut reference = Vec::new();
    whole
        .push(&t, [&base[0], &base[1], &base[2]], &mut |f| reference.push(f[0]))
        .unwrap();
    whole.finish(&mut |f| reference.push(f[0])).unwrap();
    assert_eq!(reference.len(), n);
    // Measured: that response plus a little seeded sensor noise.
    let measured: Vec<f64> = reference
        .iter()
        .enumerate()
        .map(|(i, r)| r + 2e-6 * ((i as f64 * 0.7).sin() + (i as f64 * 1.3).cos()))
        .collect();
    let params = || LiveParams::Platform {
        params: Box::default(),
        output: 0,
    };
    let band = Band {
        lo_hz: 5.0,
        hi_hz: 9.0,
    };
    let welch = WelchSettings::new(1000.0, NPERSEG);
    let mut live = LiveModel::new(params(), ReplaySettings::default(), welch, band, 0.5).unwrap();
    assert!(
        live.push(&t[..10], &base[1][..10], &measured[..10]).is_err(),
        "push needs three inputs"
    );
    let (mut times, mut sims) = (Vec::new(), Vec::new());
    let mut k = 0;
    while k < n {
        let e = (k + 37).min(n);
        let (ts, s) = live
            .push_platform(
                &t[k..e],
                [&base[0][k..e], &base[1][k..e], &base[2][k..e]],
                &base[1][k..e],
                &measured[k..e],
            )
            .unwrap();
        times.extend_from_slice(ts);
        sims.extend_from_slice(s);
        k = e;
    }
    // The frames lag by the spline's lookahead; those that came are the replay's, bit for bit,
    // at their own samples' times.
    let m = sims.len();
    let held = replay::base_spline::BLOCK + replay::base_spline::LOOKAHEAD + 1;
    assert!(m + held >= n && m < n, "{m} of {n}");
    assert_eq!(times, t[..m]);
    assert_eq!(sims, reference[..m]);
    // The fit over those samples, computed here: 100 (1 - |y - sim| / |y - mean y|).
    let mean = measured[..m].iter().sum::<f64>() / m as f64;
    let num: f64 = measured[..m]
        .iter()
        .zip(&sims)
        .map(|(y, s)| (y - s) * (y - s))
        .sum();
    let den: f64 = measured[..m].iter().map(|y| (y - mean) * (y - mean)).sum();
    let fit = 100.0 * (1.0 - (num / den).sqrt());
    let got = live.fit_now().unwrap();
    assert!(
        close(got.fit_percent, fit, 1e-9),
        "{} against {fit}",
        got.fit_percent
    );
    assert!(fit > 90.0 && fit < 100.0, "{fit}");
    assert_eq!(got.samples as usize, m);

    // The dashboard steps the same model from the platform's channels; its title's numbers
    // are the model's at the last average.
    let mut d = Dashboard::new(Settings {
        excitation: "base_pitch_rad".into(),
        response: "bed_pitch_rad".into(),
        ..Settings::default()
    })
    .with_live_model(LiveSpec {
        params: params(),
        replay: ReplaySettings::default(),
    });
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: ["base_z_m", "base_pitch_rad", "base_roll_rad", "bed_pitch_rad"]
            .iter()
            .map(|n| ChannelInfo::new(*n, "rad"))
            .collect(),
        fs_hz: 1000.0,
    });
    let mut k = 0;
    while k < n {
        let e = (k + 250).min(n);
        d.handle(Event::Samples {
            source: Source::Measured,
            t_s: t[k..e].to_vec(),
            values: (k..e)
                .flat_map(|i| [base[0][i], base[1][i], base[2][i], measured[i]])
                .collect(),
        });
        k = e;
    }
    assert!(d.live_stopped().is_none(), "{:?}", d.live_stopped());
    let shown = d.live_numbers().expect("numbers after the first average");
    let f = live.fit().unwrap();
    assert_eq!(shown.averages, f.averages);
    assert!(
        close(shown.frf_error, f.frf_error, 1e-9),
        "{} against {}",
        shown.frf_error,
        f.frf_error
    );

    // Without the base channels the dashboard's model stops with a reason, the view goes on.
    let mut d = Dashboard::new(Settings::default()).with_live_model(LiveSpec {
        params: params(),
        replay: ReplaySettings::default(),
    });
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: vec![
            ChannelInfo::new("base_angle_rad", "rad"),
            ChannelInfo::new("frame_angle_rad", "rad"),
        ],
        fs_hz: 1000.0,
    });
    d.handle(Event::Samples {
        source: Source::Measured,
        t_s: vec![0.0, 0.001],
        values: vec![0.0; 4],
    });
    assert!(
        d.live_stopped().is_some_and(|s| s.contains("base_z_m")),
        "{:?}",
        d.live_stopped()
    );
}
