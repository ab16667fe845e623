//! The dashboard's side of a run's `/events` on ratatui's TestBackend: the marker prompt
//! (`m`), the warnings sent once as they begin and once as they clear, the limits' state, and
//! a recording's events shown as the playback passes them.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::mpsc::{Receiver, channel};

use analysis::tui::{ChannelInfo, Dashboard, Event, Flow, HealthView, Playback, Settings, Source};
use datasets::{EventKind, Level};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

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

fn typed(d: &mut Dashboard, text: &str) {
    for c in text.chars() {
        key(d, KeyCode::Char(c));
    }
}

/// A live dashboard whose events go to the returned queue, with three channels.
fn live() -> (Dashboard, Receiver<datasets::Event>) {
    let (tx, rx) = channel();
    let mut d = Dashboard::new(Settings {
        title: "acquire".into(),
        events: Some(tx),
        ..Settings::default()
    });
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: vec![
            ChannelInfo::new("base_angle_rad", "rad"),
            ChannelInfo::new("frame_angle_rad", "rad"),
            ChannelInfo::new("precession_angle_rad", "rad"),
        ],
        fs_hz: 100.0,
    });
    (d, rx)
}

fn samples(d: &mut Dashboard, t0: f64, n: usize, precession_rad: f64) {
    let t: Vec<f64> = (0..n).map(|i| t0 + i as f64 * 0.01).collect();
    let values = (0..n)
        .flat_map(|i| [0.01 * (i as f64).sin(), 0.005 * (i as f64).cos(), precession_rad])
        .collect();
    d.handle(Event::Samples {
        source: Source::Measured,
        t_s: t,
        values,
    });
}

fn health(elapsed_s: f64, gaps: u64) -> HealthView {
    HealthView {
        elapsed_s,
        frames: 100,
        gaps,
        connected: true,
        ..HealthView::default()
    }
}

#[test]
fn m_opens_a_note_prompt_enter_records_it_and_esc_cancels() {
    let (mut d, rx) = live();
    samples(&mut d, 0.0, 50, 0.0);
    assert_eq!(key(&mut d, KeyCode::Char('m')), Flow::Continue);
    assert_eq!(d.note(), Some(""));
    // While typing, the dashboard's keys are text: q does not quit, space does not pause.
    typed(&mut d, "valve q open");
    key(&mut d, KeyCode::Backspace);
    assert_eq!(d.note(), Some("valve q ope"));
    assert!(!d.paused());
    let s = screen(&d, 120, 30);
    assert!(s.contains("marker note:") && s.contains("valve q ope"), "{s}");
    key(&mut d, KeyCode::Char('n'));
    key(&mut d, KeyCode::Enter);
    assert_eq!(d.note(), None);
    let e = rx.try_recv().unwrap();
    assert_eq!((e.kind, e.level), (EventKind::Marker, Level::Info));
    assert_eq!(e.text, "marker 1: valve q open");
    assert!(e.time_ns > 0);
    let s = screen(&d, 200, 30);
    assert!(s.contains("marker 1: valve q open recorded at t = 0.49 s"), "{s}");

    // An empty note is a plain marker; Esc records nothing.
    key(&mut d, KeyCode::Char('m'));
    key(&mut d, KeyCode::Enter);
    assert_eq!(rx.try_recv().unwrap().text, "marker 2");
    key(&mut d, KeyCode::Char('m'));
    typed(&mut d, "never mind");
    key(&mut d, KeyCode::Esc);
    assert!(rx.try_recv().is_err());
    assert_eq!(d.note(), None);
    // Ctrl-C still quits from the prompt.
    key(&mut d, KeyCode::Char('m'));
    assert_eq!(
        d.handle(Event::Key(KeyEvent::new(
            KeyCode::Char('c'),
            KeyModifiers::CONTROL
        ))),
        Flow::Quit
    );

    // Without a run to mark (a playback), m says so and opens nothing.
    let mut p = Dashboard::new(Settings::default());
    key(&mut p, KeyCode::Char('m'));
    assert_eq!(p.note(), None);
    assert!(screen(&p, 200, 30).contains("markers are for live runs"));
}

#[test]
fn a_warning_is_sent_once_as_it_begins_and_once_as_it_clears() {
    let (mut d, rx) = live();
    d.handle(Event::Health(health(1.0, 0)));
    samples(&mut d, 0.0, 10, 0.0);
    assert!(rx.try_iter().next().is_none(), "no warning yet");
    // A gap: LINK GAP for five seconds, however many snapshots come.
    for k in 0..8 {
        d.handle(Event::Health(health(2.0 + 0.5 * k as f64, 1)));
    }
    let got: Vec<_> = rx.try_iter().collect();
    assert_eq!(got.len(), 1, "{got:?}");
    assert_eq!(
        (got[0].kind, got[0].level, got[0].text.as_str()),
        (EventKind::Warning, Level::Warning, "LINK GAP")
    );
    d.handle(Event::Health(health(7.5, 1)));
    let got: Vec<_> = rx.try_iter().collect();
    assert_eq!(got.len(), 1, "{got:?}");
    assert_eq!(
        (got[0].level, got[0].text.as_str()),
        (Level::Info, "cleared: LINK GAP")
    );

    // Near the lock: one warning while the angle changes, naming the channel and its value.
    for (k, deg) in [65.0f64, 70.0, 75.0].into_iter().enumerate() {
        samples(&mut d, 1.0 + k as f64, 5, deg.to_radians());
    }
    let got: Vec<_> = rx.try_iter().collect();
    assert_eq!(got.len(), 1, "{got:?}");
    assert_eq!(got[0].channel.as_deref(), Some("precession_angle_rad"));
    assert_eq!(got[0].value, Some(65f64.to_radians()));
    assert!(got[0].text.contains("NEAR LOCK"), "{}", got[0].text);
    samples(&mut d, 5.0, 5, 0.1);
    let got: Vec<_> = rx.try_iter().collect();
    assert_eq!(got.len(), 1);
    assert!(
        got[0].text.starts_with("cleared: precession_angle_rad"),
        "{}",
        got[0].text
    );
}

#[test]
fn the_limits_state_is_in_the_title_and_the_health_panel() {
    let (mut d, _rx) = live();
    d.handle(Event::Health(HealthView {
        limits: vec!["ALARM precession_angle_rad".into(), "WARN base_angle_rad".into()],
        ..health(3.0, 0)
    }));
    let s = screen(&d, 200, 60);
    let title = s.lines().next().unwrap();
    assert!(
        title.contains("ALARM precession_angle_rad · WARN base_angle_rad"),
        "{title}"
    );
    assert!(
        s.contains("limits") && s.contains("ALARM precession_angle_rad   WARN base_angle_rad"),
        "{s}"
    );
    for (w, h) in [(1, 1), (20, 5), (80, 24)] {
        screen(&d, w, h);
    }
}

#[test]
fn a_playback_shows_each_recorded_event_as_it_passes() {
    let mut d = Dashboard::new(Settings {
        playback: Some(Playback {
            rate: 1.0,
            duration_s: 20.0,
        }),
        ..Settings::default()
    });
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: vec![ChannelInfo::new("base_angle_rad", "rad")],
        fs_hz: 100.0,
    });
    let ev = |t: f64, kind, text: &str| datasets::Event {
        device_time_s: Some(t),
        ..datasets::Event::new(1, kind, Level::Info, text)
    };
    d.handle(Event::Recorded(vec![
        ev(8.0, EventKind::Limit, "base_angle_rad WARN: 0.021 above 0.02"),
        ev(2.0, EventKind::Marker, "marker 1: valve open"),
        // Later than the marker, but the marker is what the title keeps while both are recent.
        ev(2.5, EventKind::Limit, "frame_angle_rad WARN: 0.0041 above 0.004"),
    ]));
    let feed = |d: &mut Dashboard, t0: f64, t1: f64| {
        let t: Vec<f64> = (0..((t1 - t0) * 100.0) as usize)
            .map(|i| t0 + i as f64 * 0.01)
            .collect();
        let v = vec![0.0; t.len()];
        d.handle(Event::Samples {
            source: Source::Measured,
            t_s: t,
            values: v,
        });
    };
    feed(&mut d, 0.0, 1.5);
    let title = |d: &Dashboard| screen(d, 160, 30).lines().next().unwrap().to_owned();
    assert!(!title(&d).contains("valve"), "{}", title(&d));
    feed(&mut d, 1.5, 3.0);
    assert!(
        title(&d).contains("2.00 s marker: marker 1: valve open"),
        "{}",
        title(&d)
    );
    // Three seconds on it has passed; then the limit crossing shows.
    feed(&mut d, 3.0, 6.0);
    assert!(!title(&d).contains("valve"), "{}", title(&d));
    feed(&mut d, 6.0, 9.0);
    assert!(
        title(&d).contains("8.00 s limit: base_angle_rad WARN"),
        "{}",
        title(&d)
    );
}
