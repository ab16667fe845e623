//! The dashboard on ratatui's TestBackend: every panel at sizes down to 1x1, the keys, the
//! health panel under faults, and the streaming spectra against the batch Welch estimate.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use analysis::spectral::{Average, Welch, WelchSettings};
use analysis::tui::{ChannelInfo, Dashboard, Event, Flow, HealthView, Panel, Settings, Source};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

const FS: f64 = 1000.0;

fn channels() -> Vec<ChannelInfo> {
    vec![
        ChannelInfo::new("base_angle_rad", "rad"),
        ChannelInfo::new("frame_angle_rad", "rad"),
        ChannelInfo::new("precession_angle_rad", "rad"),
        ChannelInfo::new("p1_pa", "Pa"),
        ChannelInfo::new("p2_pa", "Pa"),
    ]
}

/// x: seeded white noise; y[n] = 0.5 x[n] + 0.3 x[n-1]; precession and pressures.
fn signals(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let x: Vec<f64> = (0..n)
        .map(|_| 0.01 * Distribution::<f64>::sample(&StandardNormal, &mut rng))
        .collect();
    let y: Vec<f64> = (0..n)
        .map(|i| 0.5 * x[i] + if i > 0 { 0.3 * x[i - 1] } else { 0.0 })
        .collect();
    let t: Vec<f64> = (0..n).map(|i| i as f64 / FS).collect();
    (t, x, y)
}

fn rows(x: &[f64], y: &[f64], precession: f64) -> Vec<f64> {
    let mut v = Vec::with_capacity(x.len() * 5);
    for (a, b) in x.iter().zip(y) {
        v.extend_from_slice(&[*a, *b, precession, 2.0e5 + a * 1e5, 2.0e5 - a * 1e5]);
    }
    v
}

/// A dashboard fed `secs` of data in 10 ms batches.
fn fed(secs: f64, precession: f64) -> Dashboard {
    fed_with(secs, precession, Average::Mean)
}

fn fed_with(secs: f64, precession: f64, average: Average) -> Dashboard {
    let mut d = Dashboard::new(Settings {
        title: "test".into(),
        average,
        ..Settings::default()
    });
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: channels(),
        fs_hz: FS,
    });
    let n = (secs * FS) as usize;
    let (t, x, y) = signals(n, 7);
    for k in (0..n).step_by(10) {
        let e = (k + 10).min(n);
        d.handle(Event::Samples {
            source: Source::Measured,
            t_s: t[k..e].to_vec(),
            values: rows(&x[k..e], &y[k..e], precession),
        });
    }
    d
}

fn screen(d: &Dashboard, w: u16, h: u16) -> String {
    let mut term = Terminal::new(TestBackend::new(w, h)).unwrap();
    term.draw(|f| f.render_widget(d, f.area())).unwrap();
    let buf = term.backend().buffer();
    let mut s = String::new();
    for y in 0..h {
        for x in 0..w {
            s.push_str(buf[(x, y)].symbol());
        }
        s.push('\n');
    }
    s
}

fn key(d: &mut Dashboard, code: KeyCode) -> Flow {
    d.handle(Event::Key(KeyEvent::new(code, KeyModifiers::NONE)))
}

fn health(elapsed: f64, crc: u64, gaps: u64) -> HealthView {
    HealthView {
        elapsed_s: elapsed,
        frames: 12_345,
        fs_device_hz: 1000.03,
        jitter_rms_s: 12e-6,
        jitter_max_s: 80e-6,
        gaps,
        frames_missing: gaps * 3,
        crc_failures: crc,
        framing_errors: if crc > 0 { 2 } else { 0 },
        resyncs: u64::from(crc > 0),
        drops: 0,
        disconnects: 0,
        connected: true,
        drift_ppm: 29.7,
        file: Some("runs/run-0001.mcap".into()),
        file_bytes: 1_500_000,
        last_fault: (crc > 0).then(|| (elapsed - 1.0, "CRC mismatch".to_string())),
        ..HealthView::default()
    }
}

/// What the screen must show: the "too small" notice below 40x10 (as far as it fits), else the
/// title line (the dashboard's title and its state) on top and the keys at the bottom.
#[track_caller]
fn assert_frame(s: &str, title: &str, w: u16, h: u16) {
    let lines: Vec<&str> = s.lines().collect();
    assert_eq!(lines.len(), usize::from(h), "{s}");
    assert!(lines.iter().all(|l| l.chars().count() == usize::from(w)), "{s}");
    let flat: String = lines.concat();
    if w < 40 || h < 10 {
        // The notice, wrapped into the area: its words in order, cut where the area ends.
        let notice = format!("{title}: terminal too small ({w}x{h}, needs 40x10); q quits");
        let shown: String = flat.split_whitespace().collect();
        let want: String = notice.split_whitespace().collect();
        assert!(
            !shown.is_empty() && want.starts_with(&shown),
            "{shown:?} not a start of {want:?}"
        );
        if w >= 18 {
            // wide enough for the title and the word on the first line
            assert!(lines[0].starts_with(&format!("{title}: terminal")), "{s}");
        }
    } else {
        assert!(lines[0].starts_with(&format!(" {title} ")), "{s}");
        assert!(
            lines[0].contains(" LIVE ") || lines[0].contains(" PAUSED "),
            "{s}"
        );
        assert!(lines[lines.len() - 1].starts_with("q quit"), "{s}");
    }
}

#[test]
fn every_panel_renders_at_every_size_and_shows_what_it_must() {
    let mut states = vec![
        Dashboard::new(Settings::default()),
        fed(0.05, 0.0),
        fed(12.0, 1.3),
    ];
    let mut full = fed(12.0, 0.1);
    full.handle(Event::Health(health(12.0, 3, 1)));
    states.push(full);
    for (k, d) in states.iter_mut().enumerate() {
        let title = if k == 0 {
            Settings::default().title
        } else {
            "test".to_string()
        };
        for mode in 0..7 {
            match mode {
                1 => {
                    key(d, KeyCode::Char('?'));
                }
                2 => {
                    key(d, KeyCode::Esc);
                    key(d, KeyCode::Char('c'));
                }
                3..=6 => {
                    key(d, KeyCode::Esc);
                    if mode == 3 {
                        key(d, KeyCode::Char('e'));
                    } else {
                        key(d, KeyCode::Tab);
                    }
                }
                _ => {}
            }
            for (w, h) in [
                (1, 1),
                (20, 5),
                (39, 9),
                (40, 10),
                (80, 24),
                (200, 60),
                (2, 60),
                (200, 2),
            ] {
                assert_frame(&screen(d, w, h), &title, w, h);
            }
            for w in (1..=120).step_by(17) {
                for h in (1..=50).step_by(7) {
                    assert_frame(&screen(d, w, h), &title, w, h);
                }
            }
            // At 80x24: the panels the mode shows, by their titles.
            let s = screen(d, 80, 24);
            // (the FRF panel names its fields once it knows them: "|H1| base_angle→frame_angle")
            let panels = ["traces", "PSD", "|H1|", "acquisition health"];
            match mode {
                0 | 4..=6 => {
                    // all four (4 to 6: back from the expanded panel, the focus moved on)
                    for p in panels {
                        assert!(s.contains(p), "mode {mode}: {p:?} in\n{s}");
                    }
                    let focus = if mode == 0 {
                        Panel::Traces
                    } else {
                        Panel::ALL[mode - 3]
                    };
                    assert_eq!(d.focus(), focus);
                    assert!(!d.expanded());
                }
                1 => assert!(s.contains(" keys ") && s.contains("this help"), "{s}"),
                3 => {
                    // expanded: the traces alone
                    let shown: Vec<&str> = panels.iter().copied().filter(|p| s.contains(p)).collect();
                    assert_eq!(shown, ["traces"], "mode {mode}:\n{s}");
                    assert!(d.expanded());
                }
                _ => {}
            }
        }
    }
}

#[test]
fn tiny_terminal_says_so() {
    let s = screen(&fed(1.0, 0.0), 30, 6);
    assert!(s.contains("terminal too small"), "{s}");
    assert!(s.contains("(30x6, needs 40x10)"), "{s}");
    // 1x1: one cell, the notice's first letter (the title "test"), and no panic.
    assert_eq!(screen(&fed(1.0, 0.0), 1, 1), "t\n");
    assert_eq!(
        screen(&Dashboard::new(Settings::default()), 1, 1).chars().count(),
        2
    );
}

#[test]
fn health_view_converts_from_the_recorded_health() {
    // The recorded counters of the view `health` shows; the rest is the producer's to set.
    let want = health(12.0, 3, 1);
    let h = datasets::Health {
        frames: want.frames,
        fs_device_hz: want.fs_device_hz,
        jitter_rms_s: want.jitter_rms_s,
        jitter_max_s: want.jitter_max_s,
        gaps: want.gaps,
        frames_missing: want.frames_missing,
        crc_failures: want.crc_failures,
        framing_errors: want.framing_errors,
        resyncs: want.resyncs,
        drops: want.drops,
        disconnects: want.disconnects,
        ..datasets::Health::default()
    };
    let view = HealthView::from(&h);
    assert_eq!(
        (
            view.elapsed_s,
            view.connected,
            view.file.as_deref(),
            view.last_fault.as_ref()
        ),
        (0.0, false, None, None)
    );
    let set = HealthView {
        elapsed_s: want.elapsed_s,
        connected: want.connected,
        drift_ppm: want.drift_ppm,
        file: want.file.clone(),
        file_bytes: want.file_bytes,
        last_fault: want.last_fault.clone(),
        ..view
    };
    assert_eq!(set, want);
}

#[test]
fn full_screen_shows_traces_spectra_health_and_keys() {
    let mut d = fed(12.0, 0.1);
    d.handle(Event::Health(health(12.0, 0, 0)));
    let s = screen(&d, 200, 60);
    for want in [
        "traces",
        "base_angle [deg]",
        "frame_angle [deg]",
        "precession_angle [deg]",
        "p1 [kPa]",
        "averages",
        "|H1| base_angle→frame_angle",
        "acquisition health",
        "1000.030 Hz",
        "drift +29.7 ppm",
        "runs/run-0001.mcap",
        "q quit",
        " LIVE ",
    ] {
        assert!(s.contains(want), "missing {want:?} in\n{s}");
    }
    // 12 s at 2048-sample segments, half overlap: (12000 - 2048) / 1024 + 1 = 10 averages.
    assert_eq!(d.averages(), 10);
    assert!(s.contains(" 10 averages"), "{s}");
}

#[test]
fn streaming_spectra_equal_the_batch_estimate() {
    let d = fed(12.0, 0.0);
    let (_, x, y) = signals(12_000, 7);
    let welch = Welch::new(WelchSettings::new(FS, 2048)).unwrap();
    let c = welch.cross(&x, &y).unwrap();
    assert_eq!(c.segments, d.averages());
    let coh = c.coherence();
    let (mut h, mut g, mut n) = (0.0, 0.0, 0);
    for (j, &f) in c.f_hz.iter().enumerate() {
        if (5.0..=9.0).contains(&f) {
            h += c.pxy[j].norm() / c.pxx[j];
            g += coh[j];
            n += 1;
        }
    }
    let (bh, bg) = d.band_summary().unwrap();
    assert!((bh - h / n as f64).abs() < 1e-12, "{bh} vs {}", h / n as f64);
    assert!((bg - g / n as f64).abs() < 1e-12);
    // The FIR's |H| at 5-9 Hz is 0.8 to 1e-3; its coherence is 1.
    assert!((bh - 0.8).abs() < 1e-3, "{bh}");
    assert!(bg > 0.999, "{bg}");
}

#[test]
fn the_live_exponential_average_is_the_batch_one_and_says_so() {
    let average = Average::Exponential { tau_s: 3.0 };
    let d = fed_with(30.0, 0.0, average);
    let (_, x, y) = signals(30_000, 7);
    let s = WelchSettings {
        average,
        ..WelchSettings::new(FS, 2048)
    };
    let c = Welch::new(s).unwrap().cross(&x, &y).unwrap();
    // 28 segments, each weighing 1 - exp(-1.024/3) = 0.29 once 3 are in: about 5 averages.
    assert_eq!(d.averages(), c.segments);
    assert_eq!(c.segments, 5);
    let (bh, _) = d.band_summary().unwrap();
    let band: Vec<usize> = (0..c.f_hz.len())
        .filter(|&j| (5.0..=9.0).contains(&c.f_hz[j]))
        .collect();
    let h = band.iter().map(|&j| c.pxy[j].norm() / c.pxx[j]).sum::<f64>() / band.len() as f64;
    assert!((bh - h).abs() < 1e-12, "{bh} vs {h}");
    let screen = screen(&d, 120, 40);
    assert!(screen.contains("exp τ 3.00 s, 5 eq. averages"), "{screen}");
}

#[test]
fn a_playback_says_so_with_its_pace_and_place_in_the_file() {
    let mut d = Dashboard::new(Settings {
        title: "analyze tui".into(),
        playback: Some(analysis::tui::Playback {
            rate: 8.0,
            duration_s: 60.0,
        }),
        ..Settings::default()
    });
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: channels(),
        fs_hz: FS,
    });
    let (t, x, y) = signals(3000, 3);
    d.handle(Event::Samples {
        source: Source::Measured,
        t_s: t,
        values: rows(&x, &y, 0.0),
    });
    let s = screen(&d, 200, 60);
    let title = s.lines().next().unwrap();
    assert!(
        title.contains(" PLAYBACK ×8 ") && !title.contains("LIVE"),
        "{title}"
    );
    assert!(title.contains("t = 3.00 s of 60.00 s"), "{title}");
    let live = screen(&fed(1.0, 0.0), 200, 60);
    assert!(live.lines().next().unwrap().contains(" LIVE "), "{live}");
}

#[test]
fn keys_quit_help_pause_zoom_pan_panels_and_channels() {
    let mut d = fed(12.0, 0.0);
    assert_eq!(key(&mut d, KeyCode::Char('x')), Flow::Continue);
    // help
    key(&mut d, KeyCode::Char('?'));
    assert!(d.help_shown());
    assert!(screen(&d, 120, 40).contains("choose the channels"));
    key(&mut d, KeyCode::Esc);
    assert!(!d.help_shown());
    // zoom
    let w = d.window_s();
    key(&mut d, KeyCode::Char('+'));
    assert_eq!(d.window_s(), w / 2.0);
    key(&mut d, KeyCode::Char('-'));
    key(&mut d, KeyCode::Char('-'));
    assert_eq!(d.window_s(), w * 2.0);
    for _ in 0..40 {
        key(&mut d, KeyCode::Char('+'));
    }
    assert!(d.window_s() >= 0.02 && d.window_s() < 0.05, "{}", d.window_s());
    for _ in 0..40 {
        key(&mut d, KeyCode::Char('-'));
    }
    assert!(d.window_s() <= Settings::default().history_s + 1e-9);
    for _ in 0..6 {
        key(&mut d, KeyCode::Char('+'));
    }
    let w = d.window_s();
    assert!((w - 120.0 / 64.0).abs() < 1e-9, "{w}");
    // pan: not while live
    let live_end = d.view_end().unwrap();
    key(&mut d, KeyCode::Left);
    assert_eq!(d.view_end().unwrap(), live_end);
    assert!(screen(&d, 200, 60).contains("pause (space) to pan"));
    // pause freezes the view while data goes on
    key(&mut d, KeyCode::Char(' '));
    assert!(d.paused());
    assert!(screen(&d, 200, 60).contains(" PAUSED "));
    d.handle(Event::Samples {
        source: Source::Measured,
        t_s: vec![20.0],
        values: vec![0.0; 5],
    });
    assert_eq!(d.view_end().unwrap(), live_end);
    key(&mut d, KeyCode::Left);
    assert!((d.view_end().unwrap() - (live_end - w / 4.0)).abs() < 1e-9);
    key(&mut d, KeyCode::Right);
    key(&mut d, KeyCode::Right);
    assert!((d.view_end().unwrap() - (live_end + w / 4.0)).abs() < 1e-9);
    key(&mut d, KeyCode::Home);
    assert!((d.view_end().unwrap() - w).abs() < 1e-9);
    for _ in 0..10 {
        key(&mut d, KeyCode::Left);
    }
    assert!((d.view_end().unwrap() - w).abs() < 1e-9, "clamped at the start");
    key(&mut d, KeyCode::End);
    assert_eq!(d.view_end().unwrap(), 20.0);
    key(&mut d, KeyCode::Char(' '));
    assert!(!d.paused());
    assert_eq!(
        d.view_end().unwrap(),
        20.0,
        "live again: follows the newest sample"
    );
    // panels
    assert_eq!(d.focus(), Panel::Traces);
    key(&mut d, KeyCode::Tab);
    assert_eq!(d.focus(), Panel::Psd);
    key(&mut d, KeyCode::Tab);
    key(&mut d, KeyCode::Tab);
    assert_eq!(d.focus(), Panel::Health);
    key(&mut d, KeyCode::Tab);
    assert_eq!(d.focus(), Panel::Traces);
    key(&mut d, KeyCode::BackTab);
    assert_eq!(d.focus(), Panel::Health);
    key(&mut d, KeyCode::Tab);
    key(&mut d, KeyCode::Tab);
    key(&mut d, KeyCode::Char('e'));
    assert!(d.expanded());
    let s = screen(&d, 120, 40);
    assert!(s.contains("averages") && !s.contains("traces"), "{s}");
    key(&mut d, KeyCode::Esc);
    assert!(!d.expanded());
    // channels
    assert_eq!(d.chosen().len(), 5);
    key(&mut d, KeyCode::Char('c'));
    assert!(screen(&d, 120, 40).contains("[x] p2_pa"));
    key(&mut d, KeyCode::Down);
    key(&mut d, KeyCode::Down);
    key(&mut d, KeyCode::Char(' '));
    assert_eq!(
        d.chosen(),
        ["base_angle_rad", "frame_angle_rad", "p1_pa", "p2_pa"]
    );
    assert!(screen(&d, 120, 40).contains("[ ] precession_angle_rad"));
    key(&mut d, KeyCode::Char(' '));
    assert_eq!(d.chosen().len(), 5);
    key(&mut d, KeyCode::Char(' '));
    key(&mut d, KeyCode::Esc);
    let s = screen(&d, 200, 60);
    assert!(
        !s.contains("precession_angle [deg]") && s.contains("p2 [kPa]"),
        "{s}"
    );
    // quit, also with Ctrl-C
    assert_eq!(key(&mut d, KeyCode::Char('q')), Flow::Quit);
    assert_eq!(
        d.handle(Event::Key(KeyEvent::new(
            KeyCode::Char('c'),
            KeyModifiers::CONTROL
        ))),
        Flow::Quit
    );
}

#[test]
fn health_panel_shows_injected_faults_and_warns_while_recent() {
    let mut d = fed(3.0, 0.0);
    d.handle(Event::Health(health(2.0, 0, 0)));
    let s = screen(&d, 200, 60);
    assert!(!s.contains("LINK GAP") && !s.contains("LINK CRC"), "{s}");
    d.handle(Event::Health(health(3.0, 7, 2)));
    let s = screen(&d, 200, 60);
    for want in [
        "7 failures",
        "framing 2",
        "resyncs 1",
        "gaps       2   missing 6",
        "2.0 s: CRC mismatch",
        "LINK GAP · LINK CRC",
    ] {
        assert!(s.contains(want), "missing {want:?} in\n{s}");
    }
    assert!(d.gap_just_now() && d.crc_just_now());
    // Five seconds later with no new faults the warnings go, the counts stay.
    d.handle(Event::Health(health(8.5, 7, 2)));
    assert!(!d.gap_just_now() && !d.crc_just_now());
    let s = screen(&d, 200, 60);
    assert!(s.contains("7 failures") && !s.contains("LINK GAP"), "{s}");
}

#[test]
fn overloads_are_counted_in_the_health_panel_and_warned_while_recent() {
    let mut d = fed(3.0, 0.0);
    d.handle(Event::Health(health(2.0, 0, 0)));
    let s = screen(&d, 200, 60);
    assert!(s.contains("overload   none") && !s.contains("OVERLOAD"), "{s}");
    let mut h = health(3.0, 0, 0);
    h.overloads.insert("base_angle_rad".into(), 41);
    h.stuck_runs.insert("frame_angle_rad".into(), 1);
    d.handle(Event::Health(h.clone()));
    let s = screen(&d, 200, 60);
    for want in [
        "base_angle_rad 41   stuck frame_angle_rad 1",
        "OVERLOAD base_angle_rad, frame_angle_rad",
    ] {
        assert!(s.contains(want), "missing {want:?} in\n{s}");
    }
    // No new overloads for five seconds: the warning goes, the counts stay; a new one on one
    // channel brings the warning back for that channel only.
    h.elapsed_s = 8.5;
    d.handle(Event::Health(h.clone()));
    let s = screen(&d, 200, 60);
    assert!(s.contains("base_angle_rad 41") && !s.contains("OVERLOAD"), "{s}");
    h.elapsed_s = 9.0;
    h.overloads.insert("base_angle_rad".into(), 42);
    d.handle(Event::Health(h));
    assert_eq!(d.overloaded_just_now(), ["base_angle_rad"]);
}

#[test]
fn warnings_for_low_coherence_and_the_lock_angle() {
    // Response unrelated to the excitation: coherence near 0.
    let mut d = Dashboard::new(Settings::default());
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: channels(),
        fs_hz: FS,
    });
    let (t, x, _) = signals(12_000, 1);
    let (_, y, _) = signals(12_000, 2);
    d.handle(Event::Samples {
        source: Source::Measured,
        t_s: t,
        values: rows(&x, &y, 0.0),
    });
    assert!(d.coherence_low());
    assert!(screen(&d, 200, 60).contains("LOW COHERENCE base_angle_rad→frame_angle_rad in 5-9 Hz"));
    assert!(!fed(12.0, 0.0).coherence_low());
    // Precession at 70 deg: near the lock.
    let d = fed(1.0, 70f64.to_radians());
    assert!(screen(&d, 200, 60).contains("precession_angle_rad 70 deg NEAR LOCK"));
    assert!(fed(1.0, 50f64.to_radians()).near_lock().is_none());
}

#[test]
fn simulated_channels_are_overlaid_and_their_transmission_shown() {
    let mut d = fed(0.0, 0.0);
    d.handle(Event::Channels {
        source: Source::Simulated,
        channels: vec![ChannelInfo::new("frame_angle_rad", "rad")],
        fs_hz: FS,
    });
    let (t, x, y) = signals(12_000, 7);
    for k in (0..12_000).step_by(100) {
        d.handle(Event::Samples {
            source: Source::Measured,
            t_s: t[k..k + 100].to_vec(),
            values: rows(&x[k..k + 100], &y[k..k + 100], 0.0),
        });
        // The model sees the same excitation; say it transmits 0.4 x.
        d.handle(Event::Samples {
            source: Source::Simulated,
            t_s: t[k..k + 100].to_vec(),
            values: x[k..k + 100].iter().map(|v| 0.4 * v).collect(),
        });
    }
    let s = screen(&d, 200, 60);
    assert!(s.contains("measured vs simulated"), "{s}");
    assert!(
        s.contains("sim 0.400"),
        "band |H1| of the simulation in the FRF title:\n{s}"
    );
}

#[test]
fn history_is_bounded_and_the_end_quits_only_when_asked() {
    let mut d = Dashboard::new(Settings {
        history_s: 2.0,
        ..Settings::default()
    });
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: channels(),
        fs_hz: FS,
    });
    for k in 0..100 {
        let t: Vec<f64> = (0..100).map(|i| (k * 100 + i) as f64 / FS).collect();
        d.handle(Event::Samples {
            source: Source::Measured,
            t_s: t,
            values: vec![0.0; 500],
        });
    }
    assert_eq!(d.kept_frames(), 2000);
    assert_eq!(d.handle(Event::End("done".into())), Flow::Quit);
    let mut d = Dashboard::new(Settings {
        quit_on_end: false,
        ..Settings::default()
    });
    assert_eq!(d.handle(Event::End("end of recording".into())), Flow::Continue);
    assert!(screen(&d, 120, 30).contains("ENDED: end of recording"));
}

#[test]
fn a_compared_run_is_drawn_beside_in_the_transmission_view() {
    let mut d = fed(12.0, 0.0);
    // Run B transmits 0.4 x: |H1| 0.4 and coherence 1 on every bin.
    let (_, x, _) = signals(12_000, 8);
    let y: Vec<f64> = x.iter().map(|v| 0.4 * v).collect();
    let n = analysis::tui::segment_samples(&Settings::default(), FS);
    let welch = Welch::new(WelchSettings::new(FS, n)).unwrap();
    let frf = analysis::frf::Frf::from_cross(&welch.cross(&x, &y).unwrap(), welch.window());
    let abs: Vec<f64> = frf.h1.iter().map(|h| h.norm()).collect();
    d.set_comparison("run-a", "run-b", &frf.f_hz, &abs, &frf.coherence);
    assert_eq!(d.compared_label(), Some("run-b"));
    let s = screen(&d, 200, 60);
    assert!(
        s.contains("|H1| run-a vs run-b "),
        "both run ids in the FRF title:\n{s}"
    );
    assert!(
        s.contains("run-b 0.400  γ² 1.00"),
        "B's band |H1| and coherence:\n{s}"
    );
    // Every size still renders (B's curves clipped, never a panic).
    for (w, h) in [(1, 1), (20, 5), (80, 24)] {
        screen(&d, w, h);
    }
}

#[test]
fn health_panel_shows_the_confidence_meter_per_band_at_every_size() {
    use analysis::confidence::{Meter, Target};
    let mut d = fed(3.0, 0.0);
    d.handle(Event::Health(health(20.0, 0, 0)));
    assert!(!screen(&d, 200, 60).contains("confidence"));
    // A real meter's status over the dashboard's own samples.
    let (_, x, y) = signals(12_000, 4);
    let (_, noise, _) = signals(12_000, 5);
    let y: Vec<f64> = y.iter().zip(&noise).map(|(a, b)| a + 0.3 * b).collect();
    let target = Target {
        max_error: 0.001,
        min_coherence: 0.5,
        bands: vec![analysis::metrics::Band::parse("5-9").unwrap()],
    };
    let mut m = Meter::new(WelchSettings::new(FS, 2048), target.clone()).unwrap();
    m.feed(&x, &y).unwrap();
    let status = m.status().unwrap().clone();
    let b = &status.bands[0];
    d.handle(Event::Confidence(Box::new((status.clone(), target))));
    let s = screen(&d, 200, 60);
    let eps = analysis::confidence::percent(b.error.error);
    for want in [
        format!("5-9 Hz  ε {eps} (limit 0.1%)"),
        format!("±{} at 95 %", analysis::confidence::percent(b.half_width_95)),
        format!("γ² {:.3}", b.error.mean_coherence),
        format!("({:.1} s, {} averages so far)", status.data_s, status.segments),
    ] {
        assert!(s.contains(&want), "missing {want:?} in\n{s}");
    }
    assert!(!b.met && s.contains("s to go"), "{s}");
    for (w, h) in [(1, 1), (20, 5), (80, 24)] {
        screen(&d, w, h);
    }
}

#[test]
fn a_gap_in_the_samples_restarts_the_estimate_s_grid_and_the_title_says_what_was_kept() {
    // 12 s with frames 5000..5300 lost on the way: the estimate is the gated batch one over
    // the two stretches, each on its own grid.
    let (t, x, y) = signals(12_000, 7);
    let keep: Vec<usize> = (0..12_000).filter(|i| !(5000..5300).contains(i)).collect();
    let pick = |v: &[f64]| keep.iter().map(|&i| v[i]).collect::<Vec<f64>>();
    let (t, x, y) = (pick(&t), pick(&x), pick(&y));
    let mut d = Dashboard::new(Settings {
        title: "test".into(),
        ..Settings::default()
    });
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: channels(),
        fs_hz: FS,
    });
    for k in (0..x.len()).step_by(10) {
        let e = (k + 10).min(x.len());
        d.handle(Event::Samples {
            source: Source::Measured,
            t_s: t[k..e].to_vec(),
            values: rows(&x[k..e], &y[k..e], 0.0),
        });
    }
    let s = WelchSettings::new(FS, 2048);
    let welch = Welch::new(s).unwrap();
    let gate = analysis::gate::Gate {
        faults: analysis::gate::Faults {
            frames: x.len(),
            breaks: vec![analysis::gate::FaultBreak {
                at: 5000,
                kind: analysis::gate::FaultKind::Gap,
                missing: 300,
            }],
            overloads: Vec::new(),
        },
        pieces: vec![0..5000, 5000..x.len()],
    };
    let (c, summary) = welch.cross_gated(&x, &y, &gate).unwrap();
    // 3 + 5 segments of 2048 every 1024 in 5000 and 6700 frames; 10 in the 12 s span.
    assert_eq!((c.segments, summary.nominal), (3 + 5, 10));
    assert_eq!(d.averages(), c.segments);
    let (mut h, mut n) = (0.0, 0);
    for (j, &f) in c.f_hz.iter().enumerate() {
        if (5.0..=9.0).contains(&f) {
            h += c.pxy[j].norm() / c.pxx[j];
            n += 1;
        }
    }
    let (bh, _) = d.band_summary().unwrap();
    assert!((bh - h / n as f64).abs() < 1e-12, "{bh} vs {}", h / n as f64);
    let shown = screen(&d, 200, 60);
    assert!(shown.contains("kept 8 of 10"), "{shown}");
    // A clean run says nothing of the kind.
    assert!(!screen(&fed(12.0, 0.0), 200, 60).contains("kept "));
}
