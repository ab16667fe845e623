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
