//! A sample recording shared by the format tests: two channels, every metadata record, two
//! attachments, values that exercise every bit pattern class (signed zero, subnormals, extremes).
#![allow(dead_code)]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

use std::path::Path;

use datasets::{
    Calibration, ChannelLayout, Field, Frame, Health, Provenance, RigInfo, RunInfo, WriterOptions,
    utc_rfc3339,
};

pub const T0: u64 = 1_767_225_600_000_000_000;

pub struct Expected {
    /// (topic, log_time, publish_time, seq, device_time bits, value bits)
    pub frames: Vec<(String, u64, u64, u64, u64, Vec<u64>)>,
    pub run: RunInfo,
    pub rig: RigInfo,
    pub health: Health,
    pub provenance: Provenance,
    pub attachments: Vec<(String, String, Vec<u8>)>,
}

pub fn rig_layout() -> ChannelLayout {
    ChannelLayout::new(
        "/rig/samples",
        "gyrorig/msg/RigSamples",
        (0..10)
            .map(|i| Field::new(&format!("ch{i}_rad"), "rad", &format!("channel {i}")))
            .collect(),
    )
    .unwrap()
}

pub fn sim_layout() -> ChannelLayout {
    ChannelLayout::new(
        "/sim/tandem",
        "gyrorig/msg/SimTandem",
        vec![
            Field::new("frame_angle_rad", "rad", "q1"),
            Field::new("p1_pa", "Pa", "spring 1 pressure"),
        ],
    )
    .unwrap()
}

/// A value generator with awkward bit patterns mixed into smooth data.
pub fn value(i: u64, j: usize) -> f64 {
    match (i + j as u64) % 97 {
        0 => -0.0,
        1 => f64::MIN_POSITIVE / 7.0,
        2 => f64::MAX,
        3 => -f64::MIN_POSITIVE,
        _ => ((i as f64) * 0.001 * (j as f64 + 1.0)).sin() * 1e-2 + j as f64,
    }
}

/// Writes `n` rig frames at 1 kHz and every 4th as a sim frame, with a small chunk size so the
/// file has many chunks.
pub fn write_sample(path: &Path, n: u64, chunk_size: u64) -> Expected {
    let mut w = WriterOptions::new().chunk_size(chunk_size).create(path).unwrap();
    let run = RunInfo {
        run_id: "run-0007".into(),
        start_time_ns: T0,
        start_time_utc: utc_rfc3339(T0),
        operator: "Jana".into(),
        note: "bench day: 5-9 Hz band, new springs".into(),
        tool: "test".into(),
        tool_version: "0".into(),
        ..RunInfo::default()
    };
    let mut rig = RigInfo {
        profile: "tandem".into(),
        source: "/dev/ttyUSB0".into(),
        baud: Some(921_600),
        sample_rate_hz: 1000.0,
        ..RigInfo::default()
    };
    rig.channel_map.insert("ch0_rad".into(), "base encoder".into());
    rig.calibration.insert(
        "ch0_rad".into(),
        Calibration {
            scale: 1.5e-4,
            offset: -0.25,
            unit: "rad".into(),
        },
    );
    w.write_metadata(&run).unwrap();
    w.write_metadata(&rig).unwrap();
    let attachments = vec![
        (
            "rig.toml".to_owned(),
            "application/toml".to_owned(),
            b"[rig]\nprofile = \"tandem\"\n".to_vec(),
        ),
        (
            "params.toml".to_owned(),
            "application/toml".to_owned(),
            (0..=255u8).collect::<Vec<u8>>(),
        ),
    ];
    for (name, media, data) in &attachments {
        w.attach(name, media, data, T0).unwrap();
    }
    let rig_ch = w.add_channel(&rig_layout()).unwrap();
    let sim_ch = w.add_channel(&sim_layout()).unwrap();
    let mut frames = Vec::new();
    let mut tracker = datasets::HealthTracker::new();
    for i in 0..n {
        let t = T0 + i * 1_000_000;
        let dev = i as f64 * 1e-3;
        let values: Vec<f64> = (0..10).map(|j| value(i, j)).collect();
        w.write_frame(
            rig_ch,
            &Frame {
                seq: i,
                device_time_s: dev,
                log_time_ns: t + 1234,
                publish_time_ns: t,
                values: &values,
            },
        )
        .unwrap();
        tracker.observe(i, dev, t + 1234);
        frames.push((
            "/rig/samples".to_owned(),
            t + 1234,
            t,
            i,
            dev.to_bits(),
            values.iter().map(|v| v.to_bits()).collect(),
        ));
        if i % 4 == 0 {
            let sv = [value(i, 3), 3.0e5 + i as f64];
            w.write_frame(
                sim_ch,
                &Frame {
                    seq: i / 4,
                    device_time_s: dev,
                    log_time_ns: t + 1234,
                    publish_time_ns: t,
                    values: &sv,
                },
            )
            .unwrap();
            frames.push((
                "/sim/tandem".to_owned(),
                t + 1234,
                t,
                i / 4,
                dev.to_bits(),
                sv.iter().map(|v| v.to_bits()).collect(),
            ));
        }
    }
    let health = Health {
        crc_failures: 3,
        resyncs: 2,
        bytes: 123_456,
        ..tracker.health()
    };
    let provenance = Provenance {
        input_file: "runs/run-0006.mcap".into(),
        input_sha256: "ab".repeat(32),
        model: "tandem".into(),
        parameters: "[tandem]\nH = 7.854\n".into(),
        solver: "dopri5 rtol=1e-8".into(),
        settings: [("interpolation".to_owned(), "linear".to_owned())].into(),
        output_sha256: "cd".repeat(32),
        tool_version: "0".into(),
    };
    w.write_metadata(&health).unwrap();
    w.write_metadata(&provenance).unwrap();
    w.finish().unwrap();
    Expected {
        frames,
        run,
        rig,
        health,
        provenance,
        attachments,
    }
}

/// The frames of a recording in file order, as (topic, log, publish, seq, device bits, value bits).
pub fn read_all(rec: &datasets::Recording) -> Vec<(String, u64, u64, u64, u64, Vec<u64>)> {
    let mut all = Vec::new();
    for ch in rec.channels() {
        for f in rec.frames(&ch.topic, datasets::TimeRange::ALL).unwrap() {
            let f = f.unwrap();
            all.push((
                ch.topic.clone(),
                f.log_time_ns,
                f.publish_time_ns,
                f.seq(),
                f.device_time_s().to_bits(),
                f.values().iter().map(|v| v.to_bits()).collect(),
            ));
        }
    }
    // file order interleaves channels; compare in (log_time, topic) order
    all.sort_by(|a, b| (a.1, &a.0).cmp(&(b.1, &b.0)));
    all
}

pub fn sorted(
    mut frames: Vec<(String, u64, u64, u64, u64, Vec<u64>)>,
) -> Vec<(String, u64, u64, u64, u64, Vec<u64>)> {
    frames.sort_by(|a, b| (a.1, &a.0).cmp(&(b.1, &b.0)));
    frames
}

/// The independent Python reader's dump of `path` (tools/pycheck/mcap_dump.py) as JSON; a
/// failure of the reader is reported as `what: STDERR`.
pub fn python_dump(path: &Path, what: &str) -> serde_json::Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tools/pycheck/mcap_dump.py");
    let out = std::process::Command::new(std::env::var("PYTHON").unwrap_or_else(|_| "python3".into()))
        .arg(script)
        .arg(path)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `pymcap-cli doctor` (a separate implementation of the MCAP tooling) finds no error.
pub fn assert_doctor_passes(path: &Path) {
    let out = std::process::Command::new("pymcap-cli")
        .arg("doctor")
        .arg(path)
        .output()
        .expect("pymcap-cli runs");
    assert!(
        out.status.success(),
        "pymcap-cli doctor {}: {}{}",
        path.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
