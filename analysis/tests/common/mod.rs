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
