//! Shared by the analysis tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use datasets::{ChannelLayout, Field, Frame, Recording, TimeRange, WriterOptions};

/// A 60 s synthetic run with 1e-4 rad of frame-angle noise.
pub fn noisy_run(path: &Path) {
    datasets::synth::write_synth(
        path,
        &datasets::synth::SynthSpec {
            seconds: 60.0,
            frame_noise_std_rad: 1e-4,
            ..Default::default()
        },
        false,
    )
    .unwrap();
}

/// A "simulation" that is the measured frame angle slightly scaled: known fit and FRF error.
pub fn fake_sim(run: &Path, sim: &Path, gain: f64) {
    let cols = Recording::open(run)
        .unwrap()
        .read_columns("/rig/samples", TimeRange::ALL)
        .unwrap();
    let layout = ChannelLayout::new(
        "/sim/tandem",
        "gyrorig/msg/SimTandem",
        vec![Field::new("frame_angle_rad", "rad", "")],
    )
    .unwrap();
    let mut w = WriterOptions::new().create(sim).unwrap();
    let ch = w.add_channel(&layout).unwrap();
    for i in 0..cols.len() {
        let v = [gain * cols.field("frame_angle_rad").unwrap()[i]];
        w.write_frame(
            ch,
            &Frame {
                seq: cols.seq[i],
                device_time_s: cols.device_time_s[i],
                log_time_ns: cols.log_time_ns[i],
                publish_time_ns: cols.publish_time_ns[i],
                values: &v,
            },
        )
        .unwrap();
    }
    w.write_metadata(&datasets::Provenance {
        input_file: run.display().to_string(),
        input_sha256: datasets::file_sha256(run).unwrap(),
        model: "gain".into(),
        parameters: "[tandem]\nk_c_n_m_per_rad = 50.0\n".into(),
        solver: "none".into(),
        output_sha256: "00".into(),
        ..Default::default()
    })
    .unwrap();
    w.finish().unwrap();
}

/// A copy of `run`'s frames with `events` on its `/events`.
pub fn with_events(run: &Path, out: &Path, events: &[datasets::Event]) {
    copy_frames(run, out, events, |_| true);
}

/// A copy of `run`'s frames whose index `keep` takes, with `events` on its `/events`.
pub fn copy_frames(run: &Path, out: &Path, events: &[datasets::Event], keep: impl Fn(usize) -> bool) {
    let rec = Recording::open(run).unwrap();
    let cols = rec.read_columns("/rig/samples", TimeRange::ALL).unwrap();
    let fields: Vec<Field> = cols.fields.iter().map(|f| Field::new(&f.0, &f.1, "")).collect();
    let layout = ChannelLayout::new("/rig/samples", "gyrorig/msg/RigSamples", fields).unwrap();
    let mut w = WriterOptions::new().create(out).unwrap();
    let ch = w.add_channel(&layout).unwrap();
    let mut row = vec![0.0; cols.fields.len()];
    for i in (0..cols.len()).filter(|&i| keep(i)) {
        for (v, f) in row.iter_mut().zip(&cols.fields) {
            *v = f.2[i];
        }
        w.write_frame(
            ch,
            &Frame {
                seq: cols.seq[i],
                device_time_s: cols.device_time_s[i],
                log_time_ns: cols.log_time_ns[i],
                publish_time_ns: cols.publish_time_ns[i],
                values: &row,
            },
        )
        .unwrap();
    }
    for e in events {
        w.write_event(e).unwrap();
    }
    w.finish().unwrap();
}

/// What a headless chromium screenshot of a page shows: pixels of the first plot colour
/// (blue), of the second (red), dark ones (text and axes), and all of them.
pub struct Screenshot {
    pub blue: usize,
    pub red: usize,
    pub dark: usize,
    /// Pixels of the report's marker lines (156, 39, 176).
    pub purple: usize,
    pub total: usize,
}

/// `html` opened in Debian's chromium (or `$CHROMIUM`), headless, in a window 1000 px wide
/// and `height` high; the screenshot and the browser's profile go into `dir`.
pub fn screenshot(html: &Path, dir: &Path, height: u32) -> Screenshot {
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    assert!(
        Path::new(&chromium).exists(),
        "chromium not found at {chromium} (.ci/run installs Debian's chromium)"
    );
    let shot = dir.join("shot.png");
    let profile = dir.join("chromium-profile");
    let url = format!("file://{}", html.display());
    let o = std::process::Command::new(&chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            &format!("--user-data-dir={}", profile.display()),
            &format!("--window-size=1000,{height}"),
            &format!("--screenshot={}", shot.display()),
            &url,
        ])
        .output()
        .unwrap();
    assert!(
        shot.exists(),
        "no screenshot: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let px = &buf[..info.buffer_size()];
    let mut s = Screenshot {
        blue: 0,
        red: 0,
        dark: 0,
        purple: 0,
        total: px.len() / channels,
    };
    for c in px.chunks(channels) {
        let (r, g, b) = (c[0] as i32, c[1] as i32, c[2] as i32);
        if (r - 31).abs() < 40 && (g - 119).abs() < 40 && (b - 180).abs() < 40 {
            s.blue += 1;
        }
        if (r - 214).abs() < 40 && (g - 39).abs() < 40 && (b - 40).abs() < 40 {
            s.red += 1;
        }
        if (r - 156).abs() < 30 && (g - 39).abs() < 30 && (b - 176).abs() < 30 {
            s.purple += 1;
        }
        if r + g + b < 200 {
            s.dark += 1;
        }
    }
    s
}

/// The `analyze` binary of this build with `args`.
pub fn analyze(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_analyze"))
        .args(args)
        .output()
        .expect("analyze runs")
}

/// A path as the `&str` an argument wants.
pub fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// A failure of exit 1 with one line on stderr that holds `needle`.
#[track_caller]
pub fn assert_fails(out: &std::process::Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr:?}");
    assert!(stderr.contains(needle), "{needle:?} in {stderr:?}");
}
