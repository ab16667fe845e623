//! A platform run in the dashboard: its H1 matrix is the whole record's estimate (the same
//! numbers as `Welch::spectral_matrix` and `Mimo::estimate` on it), recovers the paths it was
//! made with, the direct large and the cross terms small, and is drawn and reachable by tab.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::needless_range_loop
)]

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::{Terminal, backend::TestBackend};
use vocab::field::{PLATFORM_INPUTS, PLATFORM_OUTPUTS};

use super::{ChannelInfo, Dashboard, Event, Panel, Settings, Source};
use crate::mimo::{BinFlag, Mimo, MimoSettings};
use crate::spectral::{Welch, WelchSettings};

const FS: f64 = 1000.0;
const N: usize = 60_000;
/// gain[o][i]: output o (PLATFORM_OUTPUTS' order) per unit of input i (PLATFORM_INPUTS'),
/// static: |H| is this at every frequency. Direct paths 0.5, 0.3, 0.8; cross 0.01 to 0.05.
const GAIN: [[f64; 3]; 3] = [[0.02, 0.5, 0.0], [0.0, 0.05, 0.3], [0.8, 0.0, 0.01]];

/// Correlated inputs (pitch and roll share a part of z) and the outputs with a little noise.
fn channels() -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20);
    let mut white = || -> Vec<f64> {
        (0..N)
            .map(|_| Distribution::<f64>::sample(&StandardNormal, &mut rng))
            .collect()
    };
    let (a, b, c) = (white(), white(), white());
    let x = vec![
        a.clone(),
        (0..N).map(|i| b[i] + 0.4 * a[i]).collect::<Vec<f64>>(),
        (0..N).map(|i| c[i] - 0.3 * a[i]).collect(),
    ];
    let y = (0..3)
        .map(|o| {
            let e = white();
            (0..N)
                .map(|j| (0..3).map(|i| GAIN[o][i] * x[i][j]).sum::<f64>() + 0.01 * e[j])
                .collect()
        })
        .collect();
    (x, y)
}

fn platform_dashboard(x: &[Vec<f64>], y: &[Vec<f64>]) -> Dashboard {
    let mut d = Dashboard::new(Settings {
        title: "platform".into(),
        ..Settings::default()
    });
    let names: Vec<&str> = PLATFORM_INPUTS.iter().chain(&PLATFORM_OUTPUTS).copied().collect();
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: names
            .iter()
            .map(|n| ChannelInfo::new(*n, if n.ends_with("_m") { "m" } else { "rad" }))
            .collect(),
        fs_hz: FS,
    });
    for k in (0..N).step_by(250) {
        let values = (k..k + 250)
            .flat_map(|j| x.iter().chain(y).map(move |c| c[j]))
            .collect();
        d.handle(Event::Samples {
            source: Source::Measured,
            t_s: (k..k + 250).map(|j| j as f64 / FS).collect(),
            values,
        });
    }
    d
}

#[test]
fn the_matrix_is_the_whole_records_estimate_and_recovers_the_paths() {
    let (x, y) = channels();
    let d = platform_dashboard(&x, &y);
    assert!(d.shows_matrix());
    let v = d
        .matrix
        .as_ref()
        .unwrap()
        .view
        .as_ref()
        .expect("a view after 60 s");
    // The batch estimate on the same record and segment length.
    let n = super::compare::segment_samples(&d.settings, FS);
    let welch = Welch::new(WelchSettings::new(FS, n)).unwrap();
    let xs: Vec<&[f64]> = x.iter().map(Vec::as_slice).collect();
    let ys: Vec<&[f64]> = y.iter().map(Vec::as_slice).collect();
    let m = welch.spectral_matrix(&xs, &ys).unwrap();
    let est = Mimo::estimate(&m, welch.window(), &MimoSettings::default()).unwrap();
    assert_eq!(v.averages, est.averages);
    let (lo, hi) = d.settings.band_hz;
    let band: Vec<usize> = (1..est.f_hz.len())
        .filter(|&j| est.f_hz[j] >= lo && est.f_hz[j] <= hi)
        .collect();
    assert!(band.len() >= 8, "{} bins in the band", band.len());
    assert!(band.iter().all(|&j| est.flag[j] == BinFlag::Ok));
    for o in 0..3 {
        assert_eq!(v.outputs[o], o);
        for i in 0..3 {
            let k = o * 3 + i;
            let want = band.iter().map(|&j| est.h[k][j].norm()).sum::<f64>() / band.len() as f64;
            assert_eq!(
                v.band[o][i].abs, want,
                "path {o}←{i}: the batch estimate's band mean"
            );
            // And the gain it was made with: the noise is 0.01 of unit inputs, n_d ≈ 58, so
            // the per-bin random error is about 2e-4; 5e-3 absolute holds the band mean.
            assert!(
                (v.band[o][i].abs - GAIN[o][i]).abs() < 5e-3,
                "path {o}←{i}: {} against {}",
                v.band[o][i].abs,
                GAIN[o][i]
            );
        }
        assert!(
            v.band_multiple[o] > 0.99,
            "output {o}: γ²y:x {}",
            v.band_multiple[o]
        );
    }
    // The summary: each output's direct path and its cross terms' partial coherence.
    let s = d.matrix_summary();
    assert_eq!(s.len(), 3);
    assert!((s[0].1 - 0.5).abs() < 5e-3 && (s[1].1 - 0.3).abs() < 5e-3 && (s[2].1 - 0.8).abs() < 5e-3);
}

fn key(d: &mut Dashboard, code: KeyCode) {
    d.handle(Event::Key(KeyEvent::new(code, KeyModifiers::NONE)));
}

fn screen(d: &Dashboard, w: u16, h: u16) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| f.render_widget(d, f.area())).unwrap();
    let buf = t.backend().buffer().clone();
    (0..h)
        .map(|r| {
            (0..w)
                .map(|c| buf[(c, r)].symbol().to_owned())
                .collect::<String>()
                + "\n"
        })
        .collect()
}

#[test]
fn the_matrix_is_drawn_and_tab_reaches_it_only_on_a_platform_run() {
    let (x, y) = channels();
    let mut d = platform_dashboard(&x, &y);
    let s = screen(&d, 200, 60);
    assert!(s.contains("H1 matrix") && s.contains("averages"), "{s}");
    assert!(
        s.contains("γ²y:x") && s.contains("pitch") && s.contains("roll"),
        "{s}"
    );
    assert!(
        !s.contains("transmission |H1|") && !s.contains("|H1| base_angle"),
        "{s}"
    );
    let mut order = vec![d.focus()];
    for _ in 0..5 {
        key(&mut d, KeyCode::Tab);
        order.push(d.focus());
    }
    use Panel::*;
    assert_eq!(order, [Traces, Psd, Matrix, Frf, Health, Traces]);
    key(&mut d, KeyCode::BackTab);
    assert_eq!(d.focus(), Health);
    // Tab to the matrix and expand it: a chart per path, titled with its band mean.
    key(&mut d, KeyCode::Tab);
    key(&mut d, KeyCode::Tab);
    key(&mut d, KeyCode::Tab);
    assert_eq!(d.focus(), Matrix);
    key(&mut d, KeyCode::Char('e'));
    let s = screen(&d, 200, 60);
    assert!(
        s.contains("pitch←pitch") && s.contains("z←roll") && s.contains("rad/m"),
        "{s}"
    );
    // The one path in detail while it is focused.
    key(&mut d, KeyCode::Esc);
    key(&mut d, KeyCode::Tab);
    assert_eq!(d.focus(), Frf);
    let s = screen(&d, 200, 60);
    assert!(s.contains("|H1|") && !s.contains("γ²y:x"), "{s}");

    // A one-axis run: no matrix, the tab order it always had.
    let mut a = Dashboard::new(Settings::default());
    a.handle(Event::Channels {
        source: Source::Measured,
        channels: vec![
            ChannelInfo::new("base_angle_rad", "rad"),
            ChannelInfo::new("frame_angle_rad", "rad"),
        ],
        fs_hz: FS,
    });
    assert!(!a.shows_matrix());
    let mut order = vec![a.focus()];
    for _ in 0..4 {
        key(&mut a, KeyCode::Tab);
        order.push(a.focus());
    }
    assert_eq!(order, [Traces, Psd, Frf, Health, Traces]);
}

#[test]
fn a_gap_restarts_the_grid_and_too_few_averages_say_so() {
    let (x, y) = channels();
    let mut d = Dashboard::new(Settings::default());
    let names: Vec<&str> = PLATFORM_INPUTS
        .iter()
        .chain(&PLATFORM_OUTPUTS[..1])
        .copied()
        .collect();
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: names.iter().map(|n| ChannelInfo::new(*n, "rad")).collect(),
        fs_hz: FS,
    });
    let feed = |d: &mut Dashboard, a: usize, b: usize, t0: f64| {
        d.handle(Event::Samples {
            source: Source::Measured,
            t_s: (a..b).map(|j| t0 + j as f64 / FS).collect(),
            values: (a..b)
                .flat_map(|j| [x[0][j], x[1][j], x[2][j], y[0][j]])
                .collect(),
        });
    };
    // 3 s: one segment of 2 s, too few averages for three inputs.
    feed(&mut d, 0, 3000, 0.0);
    let m = d.matrix.as_ref().unwrap();
    assert!(
        m.view.is_none() && m.note.contains("more than 3 averages"),
        "{}",
        m.note
    );
    let s = screen(&d, 200, 60);
    assert!(s.contains("more than 3 averages"), "{s}");
    // A 10 s gap, then 20 s: the segments after it start at its end (none spans it).
    feed(&mut d, 3000, 23_000, 10.0);
    let m = d.matrix.as_ref().unwrap();
    let ws = WelchSettings::new(FS, 2048);
    assert_eq!(m.stream_runs(), vec![ws.segments(3000), ws.segments(20_000)]);
    let v = m.view.as_ref().expect("a view");
    assert_eq!(v.outputs, vec![0]);
    assert!((v.band[0][1].abs - 0.5).abs() < 5e-3, "{}", v.band[0][1].abs);
}
