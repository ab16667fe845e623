//! Dashboard benchmark: time to draw one frame of 8 traces plus the PSD and |H1| panels and
//! the health panel at 200x60 (ratatui's TestBackend: the whole render and the diff, without
//! the terminal's own write), and the cost of taking the samples (ring buffers and the
//! streaming Welch update) per second of a 1 kHz, 8-channel run.
//!
//! Run: `cargo bench -p acquire --bench dashboard` (here, beside the live logger it serves:
//! no polars in the build). Results: docs/BENCHMARKS.md.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a bench binary: fail loudly

use std::time::Instant;

use analysis::tui::{ChannelInfo, Dashboard, Event, HealthView, Settings, Source};
use ratatui::Terminal;
use ratatui::backend::TestBackend;

const FS: f64 = 1000.0;
const CH: usize = 8;

fn batch(k: usize, rows: usize, s: &mut u64) -> (Vec<f64>, Vec<f64>) {
    let t = (0..rows).map(|i| (k * rows + i) as f64 / FS).collect();
    let mut v = Vec::with_capacity(rows * CH);
    for _ in 0..rows {
        for c in 0..CH {
            *s ^= *s << 13;
            *s ^= *s >> 7;
            *s ^= *s << 17;
            let noise = (*s >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            v.push(0.01 * noise * (c + 1) as f64);
        }
    }
    (t, v)
}

fn main() {
    let names = [
        ("base_angle_rad", "rad"),
        ("frame_angle_rad", "rad"),
        ("precession_angle_rad", "rad"),
        ("pendulum_angle_rad", "rad"),
        ("p1_pa", "Pa"),
        ("p2_pa", "Pa"),
        ("aux1", "V"),
        ("aux2", "V"),
    ];
    let mut d = Dashboard::new(Settings {
        history_s: 120.0,
        ..Settings::default()
    });
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: names.iter().map(|(n, u)| ChannelInfo::new(*n, *u)).collect(),
        fs_hz: FS,
    });
    // 60 s of data in 10 ms batches, as the logger hands them over; timed.
    let mut seed = 0x1234_5678_9abc_def1u64;
    let batches: Vec<_> = (0..6000).map(|k| batch(k, 10, &mut seed)).collect();
    let t0 = Instant::now();
    for (t, v) in batches {
        d.handle(Event::Samples {
            source: Source::Measured,
            t_s: t,
            values: v,
        });
    }
    let ingest = t0.elapsed().as_secs_f64();
    d.handle(Event::Health(HealthView {
        elapsed_s: 60.0,
        frames: 60_000,
        fs_device_hz: 1000.0,
        connected: true,
        file: Some("runs/run-0001.mcap".into()),
        ..HealthView::default()
    }));
    assert_eq!(d.chosen().len(), 8);
    assert!(d.averages() > 50);
    for (label, window) in [("10 s window (10 000 samples a trace)", 0), ("40 s window", 2)] {
        for _ in 0..window {
            d.handle(Event::Key(ratatui::crossterm::event::KeyEvent::from(
                ratatui::crossterm::event::KeyCode::Char('-'),
            )));
        }
        let mut term = Terminal::new(TestBackend::new(200, 60)).unwrap();
        // Alternate between two states so that every frame has cells to diff.
        let frames = 300;
        let mut best = f64::INFINITY;
        let mut total = 0.0;
        for i in 0..frames {
            if i % 2 == 1 {
                d.handle(Event::Key(ratatui::crossterm::event::KeyEvent::from(
                    ratatui::crossterm::event::KeyCode::Tab,
                )));
            }
            let t = Instant::now();
            term.draw(|f| f.render_widget(&d, f.area())).unwrap();
            let e = t.elapsed().as_secs_f64();
            best = best.min(e);
            total += e;
        }
        println!(
            "draw 200x60, 8 traces + PSD + |H1|/coherence + health, {label}: mean {:.3} ms, best {:.3} ms a frame ({frames} frames)",
            total / frames as f64 * 1e3,
            best * 1e3
        );
    }
    println!(
        "samples in: 60 s of 1 kHz x {CH} channels in 10 ms batches: {:.1} ms ({:.3} % of one core at real time)",
        ingest * 1e3,
        ingest / 60.0 * 100.0
    );
    live_model(&names);
}

/// The live model overlay's share: the same 60 s (a band-limited base angle, 1-15 Hz, as the
/// rig's excitation is) taken with and without the nominal model stepped beside it.
fn live_model(names: &[(&str, &str)]) {
    let base = |t: f64| {
        [1.3, 3.7, 5.9, 8.1, 12.7]
            .iter()
            .enumerate()
            .map(|(i, f)| 0.004 * (2.0 * std::f64::consts::PI * f * t + i as f64).sin())
            .sum::<f64>()
    };
    let batches: Vec<(Vec<f64>, Vec<f64>)> = (0..6000)
        .map(|k| {
            let t: Vec<f64> = (0..10).map(|i| (k * 10 + i) as f64 / FS).collect();
            let v = t
                .iter()
                .flat_map(|&t| {
                    let b = base(t);
                    let mut row = vec![0.001 * b; CH];
                    row[0] = b;
                    row[1] = 0.5 * b;
                    row
                })
                .collect();
            (t, v)
        })
        .collect();
    let mut took = [0.0; 2];
    for (i, with_model) in [false, true].into_iter().enumerate() {
        let mut d = Dashboard::new(Settings::default());
        if with_model {
            d = d.with_live_model(analysis::tui::LiveSpec {
                params: analysis::live_model::LiveParams::Tandem(Box::default()),
                replay: replay::engine::ReplaySettings::default(),
            });
        }
        d.handle(Event::Channels {
            source: Source::Measured,
            channels: names.iter().map(|(n, u)| ChannelInfo::new(*n, *u)).collect(),
            fs_hz: FS,
        });
        let t0 = Instant::now();
        for (t, v) in &batches {
            d.handle(Event::Samples {
                source: Source::Measured,
                t_s: t.clone(),
                values: v.clone(),
            });
        }
        took[i] = t0.elapsed().as_secs_f64();
        if with_model {
            assert!(d.live_numbers().is_some() && d.live_stopped().is_none());
        }
    }
    println!(
        "live model (nominal tandem, Tsit5) beside 60 s of 1 kHz x {CH}: {:.1} ms with, {:.1} ms without: the model costs {:.3} % of one core at real time",
        took[1] * 1e3,
        took[0] * 1e3,
        (took[1] - took[0]) / 60.0 * 100.0
    );
}
