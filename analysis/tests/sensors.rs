//! The rig record's sensors where a user sees them: the report's run section lists them and
//! warns of a calibration that had run out before the run started; the dashboard over the
//! recording warns in its title and lists them in its health panel.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use analysis::tui::{Dashboard, Event, Panel, Settings, Source};
use common::{analyze, p};
use datasets::{ChannelLayout, Frame, Recording, RigInfo, RunInfo, Sensor, TimeRange, WriterOptions};
use ratatui::Terminal;
use ratatui::backend::TestBackend;

/// 2026-01-01T00:00:00Z, the synthetic run's start.
const START_NS: u64 = 1_767_225_600_000_000_000;

fn sensor(serial: &str, calibrated: &str) -> Sensor {
    Sensor {
        sensitivity: 10.2,
        source_unit: "mV".into(),
        unit: "rad".into(),
        serial: serial.into(),
        model: "RVDT-2".into(),
        calibrated: calibrated.into(),
        interval_days: Some(365),
        full_scale: Some(0.5),
        ..Sensor::default()
    }
}

/// A synthetic run copied, frame for frame, into a recording whose rig record has two
/// sensors: the base's calibrated 2025-09-01 (due 2026-09-01), the frame's 2024-06-01 (due
/// 2025-06-01: run out before the run's start).
fn run_with_sensors(dir: &Path) -> std::path::PathBuf {
    let synth = dir.join("synth.mcap");
    common::noisy_run(&synth);
    let cols = Recording::open(&synth)
        .unwrap()
        .read_columns("/rig/samples", TimeRange::ALL)
        .unwrap();
    let run = dir.join("run.mcap");
    let layout = ChannelLayout::new(
        "/rig/samples",
        "gyrorig/msg/RigSamples",
        vec![
            datasets::Field::new("base_angle_rad", "rad", ""),
            datasets::Field::new("frame_angle_rad", "rad", ""),
        ],
    )
    .unwrap();
    let mut w = WriterOptions::new().create(&run).unwrap();
    let ch = w.add_channel(&layout).unwrap();
    w.write_metadata(&RunInfo {
        run_id: "calib-test".into(),
        start_time_ns: START_NS,
        start_time_utc: datasets::utc_rfc3339(START_NS),
        ..RunInfo::default()
    })
    .unwrap();
    w.write_metadata(&RigInfo {
        profile: "tandem".into(),
        source: "test".into(),
        sample_rate_hz: 1000.0,
        sensors: BTreeMap::from([
            ("base_angle_rad".to_owned(), sensor("SN-1", "2025-09-01")),
            ("frame_angle_rad".to_owned(), sensor("SN-2", "2024-06-01")),
        ]),
        ..RigInfo::default()
    })
    .unwrap();
    let (x, y) = (
        cols.field("base_angle_rad").unwrap(),
        cols.field("frame_angle_rad").unwrap(),
    );
    for i in 0..cols.len() {
        w.write_frame(
            ch,
            &Frame {
                seq: cols.seq[i],
                device_time_s: cols.device_time_s[i],
                log_time_ns: cols.log_time_ns[i],
                publish_time_ns: cols.publish_time_ns[i],
                values: &[x[i], y[i]],
            },
        )
        .unwrap();
    }
    w.finish().unwrap();
    run
}

const WARNING: &str =
    "calibration expired: frame_angle_rad (serial SN-2) was due 2025-06-01, before the run's start";

#[test]
fn the_report_lists_the_sensors_and_warns_of_an_expired_calibration() {
    let dir = tempfile::tempdir().unwrap();
    let run = run_with_sensors(dir.path());
    let out_dir = dir.path().join("report");
    let out = analyze(&["report", p(&run), "--out", p(&out_dir)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let md = std::fs::read_to_string(out_dir.join("report.md")).unwrap();
    let html = std::fs::read_to_string(out_dir.join("report.html")).unwrap();
    let base = "RVDT-2, serial SN-1: sensitivity 10.2 mV/rad, full scale ±0.5 rad, calibrated 2025-09-01, due 2026-09-01";
    let frame = "RVDT-2, serial SN-2: sensitivity 10.2 mV/rad, full scale ±0.5 rad, calibrated 2024-06-01, due 2025-06-01";
    for (text, what) in [(&md, "markdown"), (&html, "html")] {
        assert!(text.contains("sensor base_angle_rad"), "{what}");
        assert!(text.contains(base), "{what}: {base}");
        assert!(text.contains(frame), "{what}: {frame}");
        // The base's calibration (due after the start) is not warned of; the frame's is, once.
        assert_eq!(text.matches(WARNING).count(), 1, "{what}: {WARNING}");
        assert!(
            text.contains(&format!("WARNING: {WARNING}")),
            "{what}: among the warnings"
        );
        assert!(!text.contains("base_angle_rad (serial SN-1) was due"), "{what}");
    }
}

#[test]
fn the_dashboard_over_the_recording_warns_in_its_title_and_lists_the_sensors() {
    let dir = tempfile::tempdir().unwrap();
    let run = run_with_sensors(dir.path());
    let pb = analysis::recording::load_playback(&run, "/rig/samples").unwrap();
    let view = pb.sensors.clone().expect("the rig record's sensors");
    assert_eq!(view.judged_at_ns, START_NS as i64);
    assert_eq!(view.warnings(), [WARNING]);
    let mut d = Dashboard::new(Settings {
        title: "test".into(),
        ..Settings::default()
    });
    d.handle(Event::Channels {
        source: Source::Measured,
        channels: vec![
            analysis::tui::ChannelInfo::new("base_angle_rad", "rad"),
            analysis::tui::ChannelInfo::new("frame_angle_rad", "rad"),
        ],
        fs_hz: 1000.0,
    });
    d.handle(Event::Sensors(view));
    assert_eq!(d.expired_sensors(), ["frame_angle_rad"]);
    let screen = |d: &Dashboard, w: u16, h: u16| {
        let mut term = Terminal::new(TestBackend::new(w, h)).unwrap();
        term.draw(|f| f.render_widget(d, f.area())).unwrap();
        let buf = term.backend().buffer().clone();
        (0..h)
            .map(|y| (0..w).map(|x| buf[(x, y)].symbol()).collect::<String>())
            .collect::<Vec<_>>()
    };
    let lines = screen(&d, 200, 60);
    assert!(
        lines[0].contains("CALIBRATION EXPIRED: frame_angle_rad"),
        "{}",
        lines[0]
    );
    // The health panel (expanded) lists both sensors and the warning.
    while d.focus() != Panel::Health {
        d.handle(Event::Key(ratatui::crossterm::event::KeyEvent::from(
            ratatui::crossterm::event::KeyCode::Tab,
        )));
    }
    d.handle(Event::Key(ratatui::crossterm::event::KeyEvent::from(
        ratatui::crossterm::event::KeyCode::Enter,
    )));
    let all = screen(&d, 200, 60).join("\n");
    assert!(all.contains(WARNING), "{all}");
    assert!(all.contains("base_angle_rad: RVDT-2, serial SN-1"), "{all}");
    assert!(all.contains("frame_angle_rad: RVDT-2, serial SN-2"), "{all}");
    // Small terminals do not panic.
    for (w, h) in [(1, 1), (20, 5), (80, 24)] {
        screen(&d, w, h);
    }
}
