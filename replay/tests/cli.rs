//! The `replay` binary as a user runs it: replay with provenance, reproducibility, batch and
//! sweep, modes, scenarios, and one-line errors for bad input.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

use std::path::Path;
use std::process::{Command, Output};

use datasets::{ChannelLayout, Field, Frame, Provenance, Recording, TimeRange, WriterOptions};
use sha2::Digest;

fn replay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_replay"))
        .args(args)
        .output()
        .expect("replay runs")
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

#[track_caller]
fn assert_fails(out: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert!(stderr.contains(needle), "{needle:?} in {stderr:?}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

fn synth(path: &Path, seconds: f64, seed: u64) {
    let spec = datasets::synth::SynthSpec {
        seconds,
        seed,
        ..Default::default()
    };
    datasets::synth::write_synth(path, &spec, false).unwrap();
}

/// Writes a `/rig/samples` recording of `fields` at 1 kHz from t = 1 s, one frame for each
/// device counter value in `seqs`, the values from `values(t)`.
fn write_rig(
    path: &Path,
    fields: Vec<Field>,
    seqs: impl Iterator<Item = u64>,
    values: impl Fn(f64) -> Vec<f64>,
) {
    let layout = ChannelLayout::new("/rig/samples", "gyrorig/msg/RigSamples", fields).unwrap();
    let mut w = WriterOptions::new().create(path).unwrap();
    let ch = w.add_channel(&layout).unwrap();
    for s in seqs {
        let t = s as f64 * 1e-3;
        let ns = 1_000_000_000 + s * 1_000_000;
        w.write_frame(
            ch,
            &Frame {
                seq: s,
                device_time_s: t,
                log_time_ns: ns,
                publish_time_ns: ns,
                values: &values(t),
            },
        )
        .unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn replay_writes_simulated_channels_with_provenance_and_is_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run.mcap");
    synth(&run, 20.0, 3);
    let a = dir.path().join("a.sim.mcap");
    let b = dir.path().join("b.sim.mcap");
    for out in [&a, &b] {
        let o = replay(&[p(&run), "--out", p(out)]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stdout).contains("wrote 20000 frames of /sim/tandem"));
    }
    assert_eq!(
        std::fs::read(&a).unwrap(),
        std::fs::read(&b).unwrap(),
        "byte-identical replays"
    );

    let rec = Recording::open(&a).unwrap();
    let prov: Provenance = rec.require_metadata().unwrap();
    assert_eq!(prov.input_sha256, datasets::file_sha256(&run).unwrap());
    assert_eq!(prov.model, "tandem");
    assert!(prov.solver.starts_with("tsit5 rtol=1e-8"), "{}", prov.solver);
    assert_eq!(prov.settings["interpolation"], "linear");
    assert!(prov.parameters.contains("h_n_m_s = 7.854"), "{}", prov.parameters);
    // The output hash is over the simulated messages, in order.
    let mut h = sha2::Sha256::new();
    for f in rec.frames("/sim/tandem", TimeRange::ALL).unwrap() {
        h.update(f.unwrap().payload());
    }
    assert_eq!(prov.output_sha256, datasets::hex(&h.finalize()));
    assert_eq!(rec.attachments()[0].name, "params.toml");
    // Aligned with the input frame by frame.
    let input = Recording::open(&run)
        .unwrap()
        .read_columns("/rig/samples", TimeRange::ALL)
        .unwrap();
    let sim = rec.read_columns("/sim/tandem", TimeRange::ALL).unwrap();
    assert_eq!(sim.seq, input.seq);
    assert_eq!(sim.log_time_ns, input.log_time_ns);
    assert!(
        sim.field("frame_angle_rad")
            .unwrap()
            .iter()
            .all(|v| v.is_finite())
    );
    // The gyro isolates: the simulated frame moves far less than the base in 5-9 Hz, and in RMS.
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    assert!(rms(sim.field("frame_angle_rad").unwrap()) < 0.2 * rms(input.field("base_angle_rad").unwrap()));
}

#[test]
fn batch_and_sweep_run_every_pair_in_parallel() {
    let dir = tempfile::tempdir().unwrap();
    let runs = dir.path().join("runs");
    std::fs::create_dir(&runs).unwrap();
    synth(&runs.join("r1.mcap"), 5.0, 1);
    synth(&runs.join("r2.mcap"), 5.0, 2);
    let soft = dir.path().join("soft.toml");
    let stiff = dir.path().join("stiff.toml");
    std::fs::write(&soft, "[tandem]\nk_c_n_m_per_rad = 40.0\n").unwrap();
    std::fs::write(&stiff, "[tandem]\nk_c_n_m_per_rad = 80.0\n").unwrap();
    let out = dir.path().join("sims");
    let o = replay(&[
        "--batch",
        p(&runs),
        "--sweep",
        p(&soft),
        p(&stiff),
        "--out",
        p(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "r1.soft.sim.mcap",
            "r1.stiff.sim.mcap",
            "r2.soft.sim.mcap",
            "r2.stiff.sim.mcap"
        ]
    );
    let prov: Provenance = Recording::open(out.join("r2.stiff.sim.mcap"))
        .unwrap()
        .require_metadata()
        .unwrap();
    assert!(
        prov.parameters.contains("k_c_n_m_per_rad = 80.0"),
        "{}",
        prov.parameters
    );
}

#[test]
fn bad_inputs_are_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    // A recording with a gap in the device counter.
    let gap = dir.path().join("gap.mcap");
    write_rig(
        &gap,
        vec![Field::new("base_angle_rad", "rad", "")],
        (0..500u64).chain(510..1000),
        |t| vec![0.01 * (30.0 * t).sin()],
    );
    // The library says what happened; the binary adds the flag that gets past it.
    let o = replay(&[p(&gap), "--out", p(&dir.path().join("g.sim.mcap"))]);
    assert_fails(&o, "device counter jumps from 499 to 510");
    assert_fails(&o, "(pass --allow-gaps to replay across it)");
    let o = replay(&[
        p(&gap),
        "--allow-gaps",
        "--out",
        p(&dir.path().join("g.sim.mcap")),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The output exists now: refused without --force.
    assert_fails(
        &replay(&[
            p(&gap),
            "--allow-gaps",
            "--out",
            p(&dir.path().join("g.sim.mcap")),
        ]),
        "g.sim.mcap: already exists (use --force to overwrite)",
    );

    assert_fails(
        &replay(&[
            p(&gap),
            "--model",
            "force",
            "--out",
            p(&dir.path().join("f.sim.mcap")),
        ]),
        "no channel has the field \"body_angle_rad\"",
    );
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[tandem]\nh_n_m_s = -2.0\n").unwrap();
    assert_fails(&replay(&[p(&gap), "--params", p(&bad)]), "h_n_m_s");
    std::fs::write(&bad, "[tandem]\nkc = 3\n").unwrap();
    assert_fails(&replay(&[p(&gap), "--params", p(&bad)]), "unknown field `kc`");
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"junk").unwrap();
    assert_fails(&replay(&[p(&junk)]), "not an MCAP file");
    assert_fails(
        &replay(&[p(&gap), "--rtol", "0", "--out", p(&dir.path().join("z.mcap"))]),
        "rtol",
    );
    assert_fails(&replay(&[]), "no recordings given");
}

#[test]
fn modes_report_the_verdict() {
    let o = replay(&["modes", "--json"]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["stable"], true);
    assert!((v["nutation_frequency_hz_approx"].as_f64().unwrap() - 18.12).abs() < 0.01);
    let dir = tempfile::tempdir().unwrap();
    let unstable = dir.path().join("u.toml");
    std::fs::write(
        &unstable,
        "[tandem]\nk_c_n_m_per_rad = 47.1\nb_delta_n_m_s_per_rad = 0.005\n",
    )
    .unwrap();
    let text = String::from_utf8(replay(&["modes", "--params", p(&unstable)]).stdout).unwrap();
    assert!(
        text.contains("verdict: UNSTABLE") && text.contains("2 sign changes"),
        "{text}"
    );
    let text = String::from_utf8(replay(&["modes", "--model", "force"]).stdout).unwrap();
    assert!(text.contains("k_p,max = 16.2962"), "{text}");
}

#[test]
fn platform_modes_and_coupling() {
    let o = replay(&["modes", "--model", "platform"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(
        text.contains("14 states") && text.contains("verdict: STABLE"),
        "{text}"
    );
    assert!(text.contains("f_z = 1.4992 Hz, zeta_z = 0.2000"), "{text}");
    assert!(text.contains("18.1215") && text.contains("18.1434"), "{text}");
    assert!(!text.contains("coupling"), "{text}");
    // The default bands: the excitation band and 5-9 Hz (MODEL.md 4.9: 4.5e-3 and 6.9e-4).
    let o = replay(&["modes", "--model", "platform", "--coupling", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let c = v["coupling"].as_array().unwrap();
    assert_eq!(c.len(), 2);
    assert_eq!(c[0]["band_hz"], serde_json::json!([1.0, 15.0]));
    let d = |i: usize| {
        c[i]["direct_relative_difference"]["T_pitch"]["value"]
            .as_f64()
            .unwrap()
    };
    assert!(
        (d(0) - 4.5e-3).abs() < 0.05e-3 && (d(1) - 6.9e-4).abs() < 0.05e-4,
        "{v}"
    );
    assert_eq!(c[0]["cross"]["z0 -> bed_pitch"]["value"], 0.0);
    let o = replay(&["modes", "--model", "platform", "--coupling", "--band", "2-4"]);
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(
        text.contains("coupling in 2-4 Hz") && !text.contains("coupling in 1-15 Hz"),
        "{text}"
    );
    assert_fails(
        &replay(&["modes", "--coupling"]),
        "--coupling needs --model platform",
    );
    assert_fails(
        &replay(&["modes", "--model", "platform", "--coupling", "--band", "9-5"]),
        "--band \"9-5\"",
    );
    // A recording without the platform's base channels: one line naming the first missing.
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run.mcap");
    synth(&run, 1.0, 3);
    assert_fails(
        &replay(&[
            p(&run),
            "--model",
            "platform",
            "--out",
            p(&dir.path().join("o.mcap")),
        ]),
        "base_pitch_rad",
    );
    // Tuning k_c and k_k of both axes under the full model's stability writes a [platform]
    // table that `modes` reads back stable, with every pole left of -0.5 /s.
    let tuned = dir.path().join("tuned.toml");
    let o = replay(&["tune", "--model", "platform", "--out", p(&tuned), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&tuned).unwrap();
    assert!(
        text.contains("[platform]") && text.contains("--model platform"),
        "{text}"
    );
    let o = replay(&["modes", "--model", "platform", "--params", p(&tuned), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["stable"], true);
    assert!(v["max_real_part_per_s"].as_f64().unwrap() < -0.5, "{v}");
    assert_fails(
        &replay(&["tune", "--model", "platform", "--free", "kp"]),
        "kp is a gain of the force model",
    );
}

#[test]
fn modes_of_the_elastic_frame() {
    let dir = tempfile::tempdir().unwrap();
    let elastic = dir.path().join("e.toml");
    std::fs::write(&elastic, "[tandem]\nframe = \"elastic\"\n").unwrap();
    let o = replay(&["modes", "--params", p(&elastic), "--json"]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["stable"], true);
    // MODEL.md 2.11: the flexible mode at 56.791 Hz, zeta 0.0233; free-free 49.98 Hz.
    let modes = v["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 5, "{modes:?}");
    let flex = &modes[4];
    assert!(
        (flex["freq_hz"].as_f64().unwrap() - 56.791).abs() < 5e-4,
        "{flex}"
    );
    assert!((flex["zeta"].as_f64().unwrap() - 0.0233).abs() < 5e-5, "{flex}");
    let f_e = v["elastic_frame"]["free_free_frequency_hz"].as_f64().unwrap();
    assert!((f_e - 49.98).abs() < 5e-3, "{f_e}");
    let rigid = replay(&["modes", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&rigid.stdout).unwrap();
    assert!(v.get("elastic_frame").is_none());
    // A fixed step too coarse for the flexible mode is refused with the step to use.
    let run = dir.path().join("run.mcap");
    synth(&run, 2.0, 4);
    let out = dir.path().join("e.sim.mcap");
    let o = replay_within(
        60,
        &[
            p(&run),
            "--params",
            p(&elastic),
            "--integrator",
            "rk4",
            "--dt",
            "5e-4",
            "--out",
            p(&out),
        ],
    );
    assert_one_line(&o, "too coarse for the elastic frame's 56.79 Hz mode");
    assert_one_line(&o, "(use --dt 3.5e-4 or smaller");
    assert!(!out.exists(), "a refused replay writes nothing");
}

#[test]
fn a_closed_stdout_ends_quietly_not_with_a_panic() {
    // `replay modes | head -0`: the reader is gone before the first write.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let o = Command::new(env!("CARGO_BIN_EXE_replay"))
        .args(["modes"])
        .stdout(writer)
        .output()
        .unwrap();
    assert!(o.status.success(), "{:?}", o.status);
    assert!(o.stderr.is_empty(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn scenarios_print_results_and_write_series() {
    let o = replay(&["scenario", "force-lock", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let t30 = v[0]["rows"][0]["simulated"].as_f64().unwrap();
    assert!((t30 - 5.012).abs() < 2e-3, "{t30}");
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("tilt.mcap");
    let o = replay(&["scenario", "tandem-tilt", "--out", p(&f)]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(
        text.contains("q2 (precession) at 20 s") && text.contains("13.757"),
        "{text}"
    );
    let cols = Recording::open(&f)
        .unwrap()
        .read_columns("/sim/scenario", TimeRange::ALL)
        .unwrap();
    assert_eq!(cols.len(), 4001);
    assert_fails(&replay(&["scenario", "nope"]), "unknown scenario");
}

#[test]
fn two_axis_replays_each_axis_as_its_own_tandem() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("bed.mcap");
    write_rig(
        &run,
        vec![
            Field::new("base_angle_outer_rad", "rad", "outer"),
            Field::new("base_angle_inner_rad", "rad", "inner"),
        ],
        0..3000u64,
        |t| vec![0.01 * (35.0 * t).sin(), 0.02 * (50.0 * t).cos()],
    );
    let two = dir.path().join("two.mcap");
    let o = replay(&[p(&run), "--model", "two-axis", "--out", p(&two)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let one = dir.path().join("one.mcap");
    let o = replay(&[p(&run), "--field", "base_angle_inner_rad", "--out", p(&one)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = Recording::open(&two)
        .unwrap()
        .read_columns("/sim/two_axis", TimeRange::ALL)
        .unwrap();
    let b = Recording::open(&one)
        .unwrap()
        .read_columns("/sim/tandem", TimeRange::ALL)
        .unwrap();
    assert_eq!(
        a.field("frame_angle_inner_rad").unwrap(),
        b.field("frame_angle_rad").unwrap()
    );
    assert_ne!(
        a.field("frame_angle_outer_rad").unwrap(),
        a.field("frame_angle_inner_rad").unwrap()
    );
}

#[test]
fn tune_writes_a_parameter_file_that_replay_uses_and_a_map() {
    let dir = tempfile::tempdir().unwrap();
    let tuned = dir.path().join("tuned.toml");
    let o = replay(&[
        "tune",
        "--model",
        "tandem",
        "--free",
        "kc,kk",
        "--objective",
        "band-mean:5-9",
        "--sigma-min",
        "1",
        "--json",
        "--out",
        p(&tuned),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["after"]["objective"].as_f64().unwrap() < v["before"]["objective"].as_f64().unwrap());
    assert_eq!(v["hurwitz_determinants"].as_array().unwrap().len(), 6);
    assert!(
        v["hurwitz_determinants"]
            .as_array()
            .unwrap()
            .iter()
            .all(|d| d.as_f64().unwrap() > 0.0)
    );
    let file = replay::params::ParamFile::parse(&std::fs::read_to_string(&tuned).unwrap()).unwrap();
    let kc = file.tandem.unwrap().k_c_n_m_per_rad;
    assert_eq!(kc, v["gains"][0]["after"].as_f64().unwrap());
    // replay takes it.
    let modes = replay(&["modes", "--params", p(&tuned)]);
    assert!(String::from_utf8_lossy(&modes.stdout).contains("STABLE"));

    let map = dir.path().join("map");
    let tune_map = |extra: &[&str]| {
        let base = ["tune", "--map", "kp,kd", "--model", "force", "--steps", "40"];
        replay(&[&base[..], extra].concat())
    };
    let o = tune_map(&["--json", "--out", p(&map)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["cells"], 1600);
    assert_eq!(v["routh_agrees"], 1600);
    let svg = std::fs::read_to_string(map.join("map.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("analytic boundary"));
    let csv = std::fs::read_to_string(map.join("map.csv")).unwrap();
    assert!(
        csv.starts_with("kp,kd,max_re_per_s,stable,routh_sign_changes,objective"),
        "{}",
        &csv[..80]
    );
    assert_eq!(csv.lines().count(), 1601);
    assert!(map.join("map.parquet").exists());
    // Not again without --force.
    let o = tune_map(&["--out", p(&map)]);
    assert_fails(&o, "exists");

    assert_fails(
        &replay(&["tune", "--free", "kp"]),
        "kp is a gain of the force model",
    );
    assert_fails(&replay(&["tune", "--objective", "band-mean:9-5"]), "--objective");
    assert_fails(
        &replay(&["tune", "--free", "kc", "--bounds", "kc=0:10"]),
        "LOW must be > 0",
    );
    assert_fails(&replay(&["tune", "--map", "kc"]), "two gains");
}

#[test]
fn tune_takes_an_excitation_spectrum_from_a_table() {
    let dir = tempfile::tempdir().unwrap();
    let psd = dir.path().join("psd.parquet");
    // A spectrum concentrated in 5-9 Hz, as `analyze spectra --parquet` writes it.
    let f: Vec<f64> = (0..=400).map(|i| i as f64 * 0.05).collect();
    let s: Vec<f64> = f
        .iter()
        .map(|&f| if (5.0..=9.0).contains(&f) { 1e-6 } else { 1e-9 })
        .collect();
    datasets::table::write_columns(
        &[("f_hz", &f), ("psd_base_angle_rad", &s)],
        &psd,
        datasets::table::TableFormat::Parquet,
        false,
    )
    .unwrap();
    let spec = format!("rms:{}", p(&psd));
    let o = replay(&[
        "tune",
        "--free",
        "kc,kk",
        "--objective",
        &spec,
        "--sigma-min",
        "1",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // The objective before tuning, by hand from the closed-form T of the defaults.
    let t = replay::params::TandemParams::default();
    let want = f
        .iter()
        .zip(&s)
        .filter(|(f, _)| **f > 0.0)
        .map(|(&f, &s)| replay::linear::tandem_transmissibility(&t, f).norm_sqr() * s * 0.05)
        .sum::<f64>()
        .sqrt();
    let got = v["before"]["objective"].as_f64().unwrap();
    assert!((got / want - 1.0).abs() < 1e-9, "{got} vs {want}");
    assert!(v["after"]["objective"].as_f64().unwrap() < got);
    assert_fails(
        &replay(&["tune", "--objective", &format!("{spec}#psd_nope")]),
        "no column \"psd_nope\"",
    );
}

/// Runs `replay` and fails the test if it has not ended within `secs` (a hang is a failure,
/// not a stuck test run).
fn replay_within(secs: u64, args: &[&str]) -> Output {
    let child = Command::new(env!("CARGO_BIN_EXE_replay"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let id = child.id();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("replay-wait".into())
        .spawn(move || {
            let _ = tx.send(child.wait_with_output());
        })
        .unwrap();
    match rx.recv_timeout(std::time::Duration::from_secs(secs)) {
        Ok(o) => o.unwrap(),
        Err(_) => {
            let _ = Command::new("kill").arg(id.to_string()).status();
            panic!("replay {args:?} still running after {secs} s");
        }
    }
}

#[track_caller]
fn assert_one_line(out: &Output, needle: &str) {
    assert_fails(out, needle);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
}

#[test]
fn unstable_and_unrepresentable_models_end_at_once_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run.mcap");
    synth(&run, 60.0, 4);
    let out = dir.path().join("u.sim.mcap");
    let unstable = dir.path().join("unstable.toml");
    std::fs::write(&unstable, "[tandem]\nk_c_n_m_per_rad = -500\n").unwrap();
    let o = replay_within(60, &[p(&run), "--params", p(&unstable), "--out", p(&out)]);
    assert_one_line(&o, "simulation diverged at t = ");
    assert_one_line(&o, "(the model is unstable)");
    assert!(!out.exists(), "a failed replay writes nothing");
    let o = replay_within(
        60,
        &[p(&run), "--integrator", "rk4", "--dt", "1e-12", "--out", p(&out)],
    );
    assert_one_line(&o, "a fixed step of 1e-12 s needs 6.000e13 steps");
    assert_one_line(&o, "(use a larger --dt)");
    let huge = dir.path().join("huge.toml");
    std::fs::write(&huge, "[tandem]\nh_n_m_s = 1e308\n").unwrap();
    for args in [
        vec!["modes", "--params", p(&huge)],
        vec!["tune", "--params", p(&huge)],
        vec![
            "tune",
            "--params",
            p(&huge),
            "--map",
            "kc,kk",
            "--steps",
            "4",
            "--out",
            p(&dir.path().join("m")),
        ],
    ] {
        assert_one_line(&replay_within(60, &args), "parameter h_n_m_s: 1e308 is beyond");
    }
    // Each in range, together beyond the arithmetic: the most extreme one is named.
    let combo = dir.path().join("combo.toml");
    std::fs::write(&combo, "[tandem]\nh_n_m_s = 1e90\nj_o_kg_m2 = 1e-100\n").unwrap();
    assert_one_line(
        &replay_within(60, &["modes", "--params", p(&combo)]),
        "parameter j_o_kg_m2 = 1e-100: the model's arithmetic cannot carry it with the others: ",
    );
    // k = 0 is a missing spring, not a top-heavy frame.
    let k0 = dir.path().join("k0.toml");
    std::fs::write(&k0, "[tandem]\nk_n_m_per_rad = 0\n").unwrap();
    assert_one_line(
        &replay(&["modes", "--params", p(&k0)]),
        "parameter k_n_m_per_rad: ",
    );
    // One gain twice is refused before any work.
    let map = dir.path().join("map2");
    assert_one_line(
        &replay(&["tune", "--map", "kc,kc", "--out", p(&map)]),
        "kc is named twice",
    );
    assert!(!map.exists());
}

#[test]
fn fifos_are_refused_at_once_and_a_batch_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let runs = dir.path().join("runs");
    std::fs::create_dir(&runs).unwrap();
    synth(&runs.join("a.mcap"), 2.0, 1);
    let fifo = runs.join("f.mcap");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let o = replay_within(30, &[p(&fifo), "--out", p(&dir.path().join("f.sim.mcap"))]);
    assert_one_line(&o, "f.mcap: is a FIFO");
    let o = replay_within(60, &["--batch", p(&runs)]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert_eq!(
        stderr.lines().collect::<Vec<_>>(),
        [
            format!("replay: {}: is a FIFO, not a recording file", fifo.display()).as_str(),
            "replay: 1 of 2 replays failed"
        ]
    );
    assert!(runs.join("a.sim.mcap").exists(), "the other input is replayed");
}

#[test]
fn a_cut_off_input_is_replayed_with_a_one_line_warning() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("cut.mcap");
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../datasets/examples/emulated-60s.mcap");
    let bytes = std::fs::read(example).unwrap();
    std::fs::write(&run, &bytes[..bytes.len() / 2]).unwrap();
    let out = dir.path().join("cut.sim.mcap");
    let o = replay(&[p(&run), "--out", p(&out)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stderr = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(
        lines[0].starts_with(&format!("replay: warning: {}: TRUNCATED after ", run.display())),
        "{stderr}"
    );
    let prov: Provenance = Recording::open(&out).unwrap().require_metadata().unwrap();
    assert!(prov.settings["input_integrity"].contains("TRUNCATED"));
    // A whole input: no warning.
    let whole = dir.path().join("whole.mcap");
    synth(&whole, 2.0, 9);
    let o = replay(&[p(&whole)]);
    assert!(
        o.status.success() && o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The single-sided DFT amplitude of `y` at `f_hz` over whole periods (MODEL.md 4.9's measure).
fn dft_amplitude(t: &[f64], y: &[f64], f_hz: f64) -> f64 {
    let w = 2.0 * std::f64::consts::PI * f_hz;
    let (re, im) = t.iter().zip(y).fold((0.0, 0.0), |(re, im), (t, y)| {
        (re + y * (w * t).cos(), im - y * (w * t).sin())
    });
    2.0 / y.len() as f64 * re.hypot(im)
}

#[test]
fn a_platform_recording_replays_through_model_c() {
    // MODEL.md 4.10 check 4: phi0 = 1 deg sin(2 pi 5 t) from rest, the DFT amplitude of the
    // bed's pitch over [12, 16) s is 0.0128315 deg (nonlinear, exact input). Here the input is
    // the recording's samples at 1 kHz through the replay's spline: 1e-3 relative allows the
    // spline's error of the base acceleration at 5 Hz (about 3e-5 relative) many times over.
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("platform.mcap");
    let deg = std::f64::consts::PI / 180.0;
    write_rig(
        &run,
        vec![
            Field::new("base_z_m", "m", "vertical"),
            Field::new("base_pitch_rad", "rad", "pitch"),
            Field::new("base_roll_rad", "rad", "roll"),
        ],
        0..16_000,
        |t| vec![0.0, deg * (2.0 * std::f64::consts::PI * 5.0 * t).sin(), 0.0],
    );
    let out = dir.path().join("platform.sim.mcap");
    let o = replay(&[p(&run), "--model", "platform", "--out", p(&out)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec = Recording::open(&out).unwrap();
    let sim = rec.read_columns("/sim/platform", TimeRange::ALL).unwrap();
    assert_eq!(sim.seq, (0..16_000).collect::<Vec<u64>>());
    let pick = |name: &str| {
        let (t, y): (Vec<f64>, Vec<f64>) = sim
            .device_time_s
            .iter()
            .zip(sim.field(name).unwrap())
            .filter(|(t, _)| (12.0..16.0 - 1e-9).contains(*t))
            .map(|(t, y)| (*t, *y))
            .unzip();
        assert_eq!(t.len(), 4000);
        (t, y)
    };
    let (t, pitch) = pick("bed_pitch_rad");
    let a = dft_amplitude(&t, &pitch, 5.0) / deg;
    assert!((a / 0.012_831_5 - 1.0).abs() < 1e-3, "bed pitch {a} deg");
    // The roll is the cross-transmission's (1.6760e-5 deg at 5 Hz): small, not zero.
    let (t, roll) = pick("bed_roll_rad");
    let r = dft_amplitude(&t, &roll, 5.0) / deg;
    assert!((r / 1.676e-5 - 1.0).abs() < 1e-2, "bed roll {r} deg");
    let prov: Provenance = rec.require_metadata().unwrap();
    assert_eq!(prov.model, "platform");
    assert_eq!(
        prov.settings.get("input_field").map(String::as_str),
        Some("base_z_m,base_pitch_rad,base_roll_rad")
    );
    let method = prov.settings.get("base_motion").unwrap();
    assert!(method.contains("spline"), "{method}");
    assert!(!prov.settings.contains_key("interpolation"));
}

#[test]
fn a_platform_recording_replays_with_pneumatic_gimbal_springs() {
    // The same recording as above through `--params` with spring_outer = "pneumatic": the
    // bed's pitch at 5 Hz over [12, 16) s equals the library's run of the same parameters
    // under the exact input (1e-3 relative, the spline's allowance above), and is not the
    // linear spring's 0.0128315 deg (the air springs are not the linear k_O).
    use replay::base_motion::BaseMotion;
    use replay::platform::model::{self, Platform};
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("platform.mcap");
    let (deg, w) = (std::f64::consts::PI / 180.0, 2.0 * std::f64::consts::PI * 5.0);
    write_rig(
        &run,
        vec![
            Field::new("base_z_m", "m", "vertical"),
            Field::new("base_pitch_rad", "rad", "pitch"),
            Field::new("base_roll_rad", "rad", "roll"),
        ],
        0..16_000,
        |t| vec![0.0, deg * (w * t).sin(), 0.0],
    );
    let params = dir.path().join("P.toml");
    std::fs::write(&params, "[platform]\nspring_outer = \"pneumatic\"\n").unwrap();
    let out = dir.path().join("platform.sim.mcap");
    let o = replay(&[
        p(&run),
        "--model",
        "platform",
        "--params",
        p(&params),
        "--out",
        p(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec = Recording::open(&out).unwrap();
    let sim = rec.read_columns("/sim/platform", TimeRange::ALL).unwrap();
    assert_eq!(sim.seq, (0..16_000).collect::<Vec<u64>>());
    let (t, pitch): (Vec<f64>, Vec<f64>) = sim
        .device_time_s
        .iter()
        .zip(sim.field("bed_pitch_rad").unwrap())
        .filter(|(t, _)| (12.0..16.0 - 1e-9).contains(*t))
        .map(|(t, y)| (*t, *y))
        .unzip();
    assert_eq!(t.len(), 4000);
    let a = dft_amplitude(&t, &pitch, 5.0) / deg;
    let file = replay::params::ParamFile::load_or_default(Some(&params)).unwrap();
    let model = Platform::new(&file.platform.unwrap()).unwrap();
    let base = |t: f64| {
        let mut b = BaseMotion::default();
        b.u[1] = deg * (w * t).sin();
        b.du[1] = deg * w * (w * t).cos();
        b.ddu[1] = -deg * w * w * (w * t).sin();
        b
    };
    let times: Vec<f64> = (0..16_000).map(|i| i as f64 * 1e-3).collect();
    let exact = replay::integrate::Integrator::Dopri5 {
        rtol: 1e-10,
        atol: 1e-12,
    };
    let lib = model::simulate_driven(
        &model,
        exact,
        &times,
        base,
        model.with_air_filled([0.0; model::N]),
    )
    .unwrap();
    let (tl, yl): (Vec<f64>, Vec<f64>) = lib
        .t_s
        .iter()
        .zip(&lib.outputs)
        .filter(|(t, _)| (12.0..16.0 - 1e-9).contains(*t))
        .map(|(t, o)| (*t, o[0]))
        .unzip();
    let a_lib = dft_amplitude(&tl, &yl, 5.0) / deg;
    assert!(
        (a / a_lib - 1.0).abs() < 1e-3,
        "bed pitch {a} deg, library {a_lib} deg"
    );
    // The linear spring's 0.0128315 deg lies 0.9 % away: well outside the 1e-3 allowance.
    assert!((a / 0.012_831_5 - 1.0).abs() > 3e-3, "bed pitch {a} deg");
    let prov: Provenance = rec.require_metadata().unwrap();
    assert_eq!(prov.model, "platform");
}

#[test]
fn a_platform_with_air_spring_gimbals_has_modes() {
    // One (A4) torque state per gimbal with the servo or working pneumatic valves: 16 states.
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("P.toml");
    std::fs::write(
        &params,
        "[platform]\nspring_outer = \"servo\"\nspring_inner = \"pneumatic\"\n",
    )
    .unwrap();
    let o = replay(&["modes", "--model", "platform", "--params", p(&params)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(
        text.contains("16 states") && text.contains("gimbal springs outer servo inner pneumatic"),
        "{text}"
    );
    assert!(text.contains("verdict: STABLE"), "{text}");
    std::fs::write(
        &params,
        "[platform]\nspring_outer = \"pneumatic\"\ntau_v_s = -1\n",
    )
    .unwrap();
    assert_fails(
        &replay(&["modes", "--model", "platform", "--params", p(&params)]),
        "platform.tau_v_s",
    );
}
