//! The FRF view shows what can be trusted: |H1| bright only where the coherence reaches its
//! limit, the phase wrapped and only there, the excited band as the default axis.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use super::app::band_view;
use super::{ChannelInfo, Dashboard, Event, Settings, Source};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

const FS: f64 = 1000.0;
/// Taps of the moving average the response is: |H| has zeros at multiples of FS / TAPS.
const TAPS: usize = 20;

/// x white; y the moving average of x plus a little independent noise: coherent where the
/// average passes, incoherent around its zeros (50, 100, ... Hz) and at high frequencies.
fn dashboard() -> Dashboard {
    let mut d = Dashboard::new(Settings {
        title: "frf".into(),
        ..Settings::default()
    });
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: vec![
            ChannelInfo::new("base_angle_rad", "rad"),
            ChannelInfo::new("frame_angle_rad", "rad"),
        ],
        fs_hz: FS,
    });
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let n: usize = 40_000;
    let x: Vec<f64> = (0..n)
        .map(|_| Distribution::<f64>::sample(&StandardNormal, &mut rng))
        .collect();
    let y: Vec<f64> = (0..n)
        .map(|i| {
            let ma: f64 = x[i.saturating_sub(TAPS - 1)..=i].iter().sum::<f64>() / TAPS as f64;
            ma + 0.02 * Distribution::<f64>::sample(&StandardNormal, &mut rng)
        })
        .collect();
    for k in (0..n).step_by(100) {
        let values = (k..k + 100).flat_map(|i| [x[i], y[i]]).collect();
        d.handle(Event::Samples {
            source: Source::Measured,
            t_s: (k..k + 100).map(|i| i as f64 / FS).collect(),
            values,
        });
    }
    d
}

#[test]
fn coherent_and_incoherent_bins_are_apart_and_the_phase_is_the_wrapped_truth() {
    let d = dashboard();
    let s = d.spectra.as_ref().expect("spectra after 40 s");
    let limit = d.settings.min_coherence;
    let coherent: Vec<(f64, f64)> = s.h1_coherent.concat();
    assert!(
        !coherent.is_empty() && !s.h1_incoherent.is_empty(),
        "both kinds of bins"
    );
    // Every bin with |H1| > 0 is in exactly one of the two, by its own coherence.
    let mut runs_checked = 0;
    for &(lf, c) in &s.coherence {
        let bright = coherent.iter().any(|p| p.0 == lf);
        let grey = s.h1_incoherent.iter().any(|p| p.0 == lf);
        assert!(!(bright && grey), "bin at {} Hz in both", 10f64.powf(lf));
        if bright || grey {
            assert_eq!(bright, c >= limit, "bin at {} Hz, γ² {c}", 10f64.powf(lf));
        }
    }
    // A run is neighbouring bins: the step between points is one resolution.
    let df = s.resolution_hz;
    for run in &s.h1_coherent {
        for w in run.windows(2) {
            let step = 10f64.powf(w[1].0) - 10f64.powf(w[0].0);
            assert!(
                (step - df).abs() < 1e-6 * df,
                "a run skips from {:?} to {:?}",
                w[0],
                w[1]
            );
            runs_checked += 1;
        }
    }
    assert!(runs_checked > 10);
    assert!(
        s.h1_coherent.len() > 1,
        "the zeros of the average split the coherent bins"
    );
    // The moving average's phase is -pi f (TAPS - 1) / FS, wrapped: at the coherent bins the
    // view's phase is it, within 3 degrees where the coherence is high.
    assert_eq!(s.phase_deg.len(), coherent.len());
    let mut checked = 0;
    for &(lf, deg) in &s.phase_deg {
        assert!(deg > -180.0 && deg <= 180.0, "wrapped: {deg}");
        let f = 10f64.powf(lf);
        let c = s.coherence.iter().find(|p| p.0 == lf).unwrap().1;
        let truth = (-std::f64::consts::PI * f * (TAPS - 1) as f64 / FS).to_degrees();
        // The sign of the sinc flips the phase by 180 degrees past each zero.
        let lobe = (f * TAPS as f64 / FS).floor();
        let truth = truth + 180.0 * lobe;
        let diff = (deg - truth).rem_euclid(360.0);
        let diff = diff.min(360.0 - diff);
        if c > 0.9 {
            // Bendat & Piersol's standard deviation of the phase estimate [rad]:
            // sqrt(1 - γ²) / (|γ| sqrt(2 n_d)), with n_d half the averages (50 % overlap
            // makes neighbours alike); 5 of them.
            let n_d = s.averages as f64 / 2.0;
            let sd = ((1.0 - c).sqrt() / (c.sqrt() * (2.0 * n_d).sqrt())).to_degrees();
            assert!(
                diff < 5.0 * sd,
                "phase at {f} Hz: {deg} vs {truth} (γ² {c}, sd {sd}°)"
            );
            checked += 1;
        }
    }
    assert!(checked > 20, "{checked} bins checked");
    // The default axis is the excited band widened an octave: 2.5 to 18 Hz.
    let (a, b) = s.band_range;
    assert!(
        (10f64.powf(a) - 2.5).abs() < 1e-9 && (10f64.powf(b) - 18.0).abs() < 1e-9,
        "{a} {b}"
    );
}

#[test]
fn the_band_view_stays_within_the_bins() {
    let all = (0.5f64.log10(), 500f64.log10());
    let near = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12;
    assert!(near(band_view(all, (5.0, 9.0)), (2.5f64.log10(), 18f64.log10())));
    // Clipped to the bins at either end.
    assert!(near(band_view(all, (0.6, 400.0)), all));
    // A band outside the bins, or no band: every bin.
    assert!(near(band_view(all, (1200.0, 1500.0)), all));
    assert!(near(band_view(all, (600.0, 900.0)), (300f64.log10(), all.1)));
    assert!(near(band_view(all, (0.0, 0.0)), all));
    assert!(near(band_view(all, (9.0, 5.0)), all));
}

fn screen(d: &Dashboard, w: u16, h: u16) -> String {
    use ratatui::{Terminal, backend::TestBackend};
    let mut term = Terminal::new(TestBackend::new(w, h)).unwrap();
    term.draw(|f| f.render_widget(d, f.area())).unwrap();
    let buf = term.backend().buffer();
    (0..h)
        .map(|y| (0..w).map(|x| buf[(x, y)].symbol()).collect::<String>() + "\n")
        .collect()
}

#[test]
fn f_switches_the_frf_axis_between_the_excited_band_and_every_bin() {
    use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
    let mut d = dashboard();
    // The PSD panel always shows every bin (its last label 500 Hz); the FRF's follows `f`.
    let s = screen(&d, 200, 60);
    assert!(
        s.contains("18.0 Hz") && s.matches("500 Hz").count() == 1,
        "the band by default:\n{s}"
    );
    assert!(s.contains("-180°"), "the phase panel:\n{s}");
    d.handle(Event::Key(KeyEvent::new(KeyCode::Char('f'), KeyModifiers::NONE)));
    let s = screen(&d, 200, 60);
    assert!(
        !s.contains("18.0 Hz") && s.matches("500 Hz").count() == 2,
        "every bin after f:\n{s}"
    );
}

/// A gap restarts the model's estimate with the measured one: both leave the fault out and
/// average the same number of segments (3 + 5 of 2048 in 5000 and 6700 frames).
#[test]
fn a_gap_restarts_the_simulated_estimate_with_the_measured_one() {
    let mut d = Dashboard::new(Settings {
        title: "gap".into(),
        ..Settings::default()
    });
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: vec![
            ChannelInfo::new("base_angle_rad", "rad"),
            ChannelInfo::new("frame_angle_rad", "rad"),
        ],
        fs_hz: FS,
    });
    d.handle(Event::Channels {
        source: Source::Simulated,
        channels: vec![ChannelInfo::new("frame_angle_rad", "rad")],
        fs_hz: FS,
    });
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let keep: Vec<usize> = (0..12_000).filter(|i| !(5000..5300).contains(i)).collect();
    let x: Vec<f64> = keep
        .iter()
        .map(|_| Distribution::<f64>::sample(&StandardNormal, &mut rng))
        .collect();
    for k in (0..keep.len()).step_by(100) {
        let e = (k + 100).min(keep.len());
        let t: Vec<f64> = keep[k..e].iter().map(|&i| i as f64 / FS).collect();
        d.handle(Event::Samples {
            source: Source::Measured,
            t_s: t.clone(),
            values: (k..e).flat_map(|i| [x[i], 0.5 * x[i]]).collect(),
        });
        d.handle(Event::Samples {
            source: Source::Simulated,
            t_s: t,
            values: (k..e).map(|i| 0.4 * x[i]).collect(),
        });
    }
    let (m, s) = (d.spectra.as_ref().unwrap(), d.sim_spectra.as_ref().unwrap());
    assert_eq!((m.averages, s.averages), (8, 8));
}
