//! `datasets import`: CSV/TSV as DAQ software exports it (written here by hand, after the
//! tools' own exports), read back value for value; bad input refused in one line with nothing
//! written; `sensors.toml` applied, attached and kept in the rig record.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use datasets::import::{ImportSettings, import};
use datasets::{Health, Recording, RigInfo, RunInfo, TimeRange};

fn datasets(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_datasets"))
        .args(args)
        .output()
        .expect("datasets runs")
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

fn assert_fails(out: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr:?}");
    assert!(stderr.contains(needle), "{needle:?} in {stderr:?}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// The names in a folder, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

fn settings(src: &Path, out: &Path) -> ImportSettings {
    ImportSettings {
        source: src.to_path_buf(),
        out: out.to_path_buf(),
        ..ImportSettings::default()
    }
}

struct Back {
    cols: datasets::Columns,
    run: RunInfo,
    rig: RigInfo,
    health: Health,
    rec: Recording,
}

fn read_back(path: &Path) -> Back {
    let rec = Recording::open(path).unwrap();
    Back {
        cols: rec.read_columns("/rig/samples", TimeRange::ALL).unwrap(),
        run: rec.metadata().unwrap().unwrap(),
        rig: rec.metadata().unwrap().unwrap(),
        health: rec.metadata().unwrap().unwrap(),
        rec,
    }
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

fn num(s: &str) -> f64 {
    s.parse().unwrap()
}

/// LabVIEW's "Write To Measurement File" (.lvm text): a file header block, a segment header
/// block, the X_Value/Comment header row, tab-separated rows.
#[test]
fn labview_measurement_file_with_header_blocks() {
    let dir = tempfile::tempdir().unwrap();
    let mut text = String::from(
        "LabVIEW Measurement\t\nWriter_Version\t2\nReader_Version\t2\nSeparator\tTab\n\
         Decimal_Separator\t.\nMulti_Headings\tNo\nX_Columns\tOne\nTime_Pref\tRelative\n\
         Operator\tJana\nDate\t2025/06/01\nTime\t14:30:00.000000\n***End_of_Header***\t\n\t\n\
         Channels\t2\t\nSamples\t6\t6\t\nDate\t2025/06/01\t2025/06/01\t\n\
         Time\t14:30:00.000000\t14:30:00.000000\t\nX_Dimension\tTime\tTime\t\n\
         X0\t0.0000000000000000E+0\t0.0000000000000000E+0\t\nDelta_X\t0.001000\t0.001000\t\n\
         ***End_of_Header***\t\t\t\nX_Value\tbase_angle_rad\tframe_angle_rad\tComment\n",
    );
    let rows = [
        ("0.000000", "1.250000E-3", "-2.5E-4"),
        ("0.001000", "1.500000E-3", "-2.0E-4"),
        ("0.002000", "-3.125000E-3", "1.0E-4"),
        ("0.003000", "0.000000E+0", "0.0E+0"),
        ("0.004000", "7.5E-3", "3.3E-3"),
        ("0.005000", "-7.5E-3", "-3.3E-3"),
    ];
    for (t, a, b) in rows {
        text += &format!("{t}\t{a}\t{b}\t\n");
    }
    let src = write(dir.path(), "shaker.lvm", text.as_bytes());
    let out = dir.path().join("run.mcap");
    let mut s = settings(&src, &out);
    s.profile = Some(vocab::Profile::Tandem);
    let summary = import(&s).unwrap();
    assert_eq!(summary.frames, 6);
    let b = read_back(&out);
    assert_eq!(b.cols.device_time_s, rows.map(|r| num(r.0)).to_vec());
    assert_eq!(b.cols.field("base_angle_rad").unwrap(), rows.map(|r| num(r.1)));
    assert_eq!(b.cols.field("frame_angle_rad").unwrap(), rows.map(|r| num(r.2)));
    assert_eq!(b.cols.seq, vec![0, 1, 2, 3, 4, 5]);
    assert_eq!(b.cols.fields[0].1, "rad", "unit from the field name's suffix");
    assert_eq!(b.run.source_properties["preamble/Operator"], "Jana");
    assert_eq!(b.run.source_properties["preamble/Date"], "2025/06/01");
    assert!(b.run.note.contains("modification time"), "{}", b.run.note);
    assert_eq!(b.run.source_file, "shaker.lvm");
    assert_eq!(b.run.source_size_bytes, Some(text.len() as u64));
    assert_eq!(b.run.source_sha256, datasets::file_sha256(&src).unwrap());
    assert_eq!(b.rig.profile, "tandem");
    assert!((b.rig.sample_rate_hz - 1000.0).abs() < 1e-9);
    assert_eq!((b.health.frames, b.health.gaps), (6, 0));
    assert!(b.health.jitter_max_s < 1e-15, "{}", b.health.jitter_max_s);
}

/// A Dewesoft / SignalExpress-style export: quoted `name [unit]` headers, `Time [s]`, commas.
/// Channels mapped with --map; the unmapped one kept under a made name.
#[test]
fn dewesoft_like_export_with_map_and_units() {
    let dir = tempfile::tempdir().unwrap();
    let text = "\"Time [s]\",\"Base [rad]\",\"Frame [rad]\",\"AI 1 [V]\"\n\
                0,0.01,0.02,1.5\n0.0005,0.011,0.019,1.25\n0.001,0.012,0.018,-1\n0.0015,0.013,0.017,0\n";
    let src = write(dir.path(), "dewe.csv", text.as_bytes());
    let out = dir.path().join("run.mcap");
    let mut s = settings(&src, &out);
    s.map = vec![
        ("base_angle_rad".into(), "Base".into()),
        ("frame_angle_rad".into(), "Frame".into()),
    ];
    s.profile = Some(vocab::Profile::Tandem);
    let summary = import(&s).unwrap();
    assert_eq!(summary.fields[2], ("ai_1".to_owned(), "AI 1".to_owned()));
    let b = read_back(&out);
    assert_eq!(b.cols.device_time_s, vec![0.0, 0.0005, 0.001, 0.0015]);
    assert_eq!(
        b.cols.field("base_angle_rad").unwrap(),
        [0.01, 0.011, 0.012, 0.013]
    );
    assert_eq!(b.cols.field("ai_1").unwrap(), [1.5, 1.25, -1.0, 0.0]);
    let units: Vec<&str> = b.cols.fields.iter().map(|f| f.1.as_str()).collect();
    assert_eq!(units, ["rad", "rad", "V"]);
    assert!((b.rig.sample_rate_hz - 2000.0).abs() < 1e-6);
    // datasets info reads it as any recording.
    let info = datasets(&["info", p(&out), "--json"]);
    assert!(info.status.success(), "{}", String::from_utf8_lossy(&info.stderr));
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(v["channels"][0]["frames"], 4);
    assert_eq!(v["run"]["tool"], "datasets import");
}

/// German DAQ software: `;` between cells, decimal commas, a time column in ms, a `#` line.
#[test]
fn semicolon_decimal_comma_and_ms_time() {
    let dir = tempfile::tempdir().unwrap();
    let text = "# Messung 17; Prüfstand 2\nZeit [ms];Weg [mm];Kraft [N]\n\
                0;1,5;-0,25\n1;1,75;-0,5\n2;2;12,125\n3;-0,001;1e3\n";
    let src = write(dir.path(), "messung.csv", text.as_bytes());
    let out = dir.path().join("run.mcap");
    import(&settings(&src, &out)).unwrap();
    let b = read_back(&out);
    let t: Vec<f64> = (0..4).map(|k| k as f64 * 1e-3).collect();
    assert_eq!(b.cols.device_time_s, t);
    assert_eq!(b.cols.field("weg").unwrap(), [1.5, 1.75, 2.0, -0.001]);
    assert_eq!(b.cols.field("kraft").unwrap(), [-0.25, -0.5, 12.125, 1000.0]);
    assert_eq!(b.cols.fields[0].1, "mm");
    assert_eq!(b.run.source_properties["delimiter"], "semicolon");
}

/// TSV with a plain `time` column; the format is `tsv`.
#[test]
fn tsv_with_a_time_column() {
    let dir = tempfile::tempdir().unwrap();
    let text = "time\tbody_angle_rad\tplatform_angle_rad\n0.0\t0.1\t0.2\n0.01\t0.3\t0.4\n0.02\t0.5\t0.6\n";
    let src = write(dir.path(), "force.tsv", text.as_bytes());
    let out = dir.path().join("run.mcap");
    let mut s = settings(&src, &out);
    s.profile = Some(vocab::Profile::Force);
    let summary = import(&s).unwrap();
    assert_eq!(summary.format, "tsv");
    let b = read_back(&out);
    assert_eq!(b.cols.device_time_s, vec![0.0, 0.01, 0.02]);
    assert_eq!(b.cols.field("platform_angle_rad").unwrap(), [0.2, 0.4, 0.6]);
    assert_eq!(b.rig.profile, "force");
}

/// A µs column (`µ` in Latin-1, as older Windows software writes it) with one sample missing
/// and one late: the gap and the jitter are in the health record, the times as they were.
#[test]
fn microsecond_column_gap_and_jitter_are_reported_not_resampled() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = b"Time [\xb5s]\tx_rad\n".to_vec();
    let times_us = [0, 500, 1000, 1500, 2500, 3000, 3600, 4000];
    for (i, t) in times_us.iter().enumerate() {
        bytes.extend(format!("{t}\t{i}\n").as_bytes());
    }
    let src = write(dir.path(), "scope.txt", &bytes);
    let out = dir.path().join("run.mcap");
    import(&settings(&src, &out)).unwrap();
    let b = read_back(&out);
    let want: Vec<f64> = times_us.iter().map(|&t| t as f64 * 1e-6).collect();
    assert_eq!(b.cols.device_time_s, want);
    // nominal 500 us: 2500 is two steps after 1500, 3600 rounds to step 7, 4000 is step 8
    assert_eq!(b.cols.seq, vec![0, 1, 2, 3, 5, 6, 7, 8]);
    assert_eq!((b.health.gaps, b.health.frames_missing), (1, 1));
    // Per-step intervals: 500 x5 (the 1000 us gap is two 500 us steps), 600, 400 us: mean
    // 500 us, largest deviation 100 us, rms 100 us * sqrt(2/7).
    assert!(
        (b.health.jitter_max_s - 100e-6).abs() < 1e-12,
        "{}",
        b.health.jitter_max_s
    );
    let rms = 100e-6 * (2.0f64 / 7.0).sqrt();
    assert!(
        (b.health.jitter_rms_s - rms).abs() < 1e-12,
        "{}",
        b.health.jitter_rms_s
    );
}

/// ISO 8601 absolute times: the start time comes from the file.
#[test]
fn iso_absolute_times_give_the_start() {
    let dir = tempfile::tempdir().unwrap();
    let text = "timestamp,base_angle_rad,frame_angle_rad\n\
                2025-06-01T14:30:00.000Z,1,2\n2025-06-01T14:30:00.001Z,3,4\n2025-06-01T14:30:00.002Z,5,6\n";
    let src = write(dir.path(), "abs.csv", text.as_bytes());
    let out = dir.path().join("run.mcap");
    import(&settings(&src, &out)).unwrap();
    let b = read_back(&out);
    // date -u -d 2025-06-01T14:30:00Z +%s -> 1748788200
    assert_eq!(b.run.start_time_ns, 1_748_788_200_000_000_000);
    assert!(b.run.note.contains("from the source"), "{}", b.run.note);
    assert_eq!(b.cols.device_time_s, vec![0.0, 1e-3, 2e-3]);
    assert_eq!(
        b.cols.log_time_ns,
        vec![
            1_748_788_200_000_000_000,
            1_748_788_200_001_000_000,
            1_748_788_200_002_000_000
        ]
    );
}

/// A file without a time column needs a rate; with one, its samples are k / rate apart.
#[test]
fn no_time_column_takes_the_rate() {
    let dir = tempfile::tempdir().unwrap();
    let src = write(
        dir.path(),
        "plain.csv",
        b"base_angle_rad,frame_angle_rad\n1,2\n3,4\n",
    );
    let out = dir.path().join("run.mcap");
    let e = datasets(&["import", p(&src), "--out", p(&out)]);
    assert_fails(&e, "--rate");
    let ok = datasets(&["import", p(&src), "--out", p(&out), "--rate", "250"]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    let b = read_back(&out);
    assert_eq!(b.cols.device_time_s, vec![0.0, 1.0 / 250.0]);
    assert_eq!(b.rig.sample_rate_hz, 250.0);
}

/// The python `mcap` reader with its ROS 2 decoder reads an imported file bit for bit.
#[test]
fn python_reads_an_imported_file() {
    let dir = tempfile::tempdir().unwrap();
    let text = "t,base_angle_rad,frame_angle_rad\n0,0.1,-0.1\n0.001,0.30000000000000004,1e-300\n";
    let src = write(dir.path(), "x.csv", text.as_bytes());
    let out = dir.path().join("run.mcap");
    import(&settings(&src, &out)).unwrap();
    let v = common::python_dump(&out, "python");
    let rig = &v["channels"]["/rig/samples"];
    assert_eq!(
        rig["fields"],
        serde_json::json!(["seq", "device_time_s", "base_angle_rad", "frame_angle_rad"])
    );
    let m = &v["messages"];
    let bits = |x: f64| serde_json::json!(x.to_bits());
    assert_eq!(m[1][5][0], bits(0.30000000000000004));
    assert_eq!(m[1][5][1], bits(1e-300));
    assert_eq!(m[1][4], bits(0.001));
    assert_eq!(v["metadata"]["run"]["tool"], "datasets import");
    assert!(
        v["metadata"]["health"]["frames"] == "2",
        "{}",
        v["metadata"]["health"]
    );
}

/// Bad input: one line, exit 1, and nothing left in the folder but the inputs.
#[test]
fn bad_input_is_one_line_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let good = write(
        dir.path(),
        "good.csv",
        b"time,base_angle_rad,frame_angle_rad\n0,1,2\n0.001,3,4\n",
    );
    // A bad cell and a backwards time far down the file, after many batches were written.
    let mut cell = String::from("time,base_angle_rad,frame_angle_rad\n");
    let mut back = cell.clone();
    for k in 0..20_000 {
        let t = k as f64 * 1e-3;
        cell += &format!("{t},{k},1\n");
        back += &format!("{},{k},1\n", if k == 19_000 { 18.0 } else { t });
    }
    cell += "20,abc,1\n";
    let bad_cell = write(dir.path(), "cell.csv", cell.as_bytes());
    let backwards = write(dir.path(), "back.csv", back.as_bytes());
    let sensors = write(
        dir.path(),
        "sensors.toml",
        b"[sensor.base_angle_rad]\nsensitivity = 2.0\nunit = \"rad\"\nofset = 1.0\n",
    );
    let elsewhere = write(
        dir.path(),
        "other.toml",
        b"[sensor.p1_pa]\nsensitivity = 2.0\nunit = \"Pa\"\n",
    );
    let xlsx = write(dir.path(), "book.xlsx", b"PK");
    let inputs = listing(dir.path());
    let out = dir.path().join("run.mcap");
    let o = p(&out);

    let e = datasets(&["import", p(&good), "--out", o, "--map", "base_angle_rad=Base"]);
    assert_fails(
        &e,
        "no source channel \"Base\" (source channels: base_angle_rad, frame_angle_rad)",
    );
    let e = datasets(&["import", p(&bad_cell), "--out", o]);
    assert_fails(
        &e,
        "line 20002, column 2 (base_angle_rad): \"abc\" is not a number",
    );
    assert_fails(&e, "nothing was written");
    let e = datasets(&["import", p(&backwards), "--out", o]);
    assert_fails(&e, "line 19002: the time goes backwards");
    let e = datasets(&["import", p(&good), "--out", o, "--profile", "force"]);
    assert_fails(&e, "needs the field \"body_angle_rad\"");
    let e = datasets(&["import", p(&good), "--out", o, "--sensors", p(&sensors)]);
    assert_fails(&e, "ofset");
    let e = datasets(&["import", p(&good), "--out", o, "--sensors", p(&elsewhere)]);
    assert_fails(&e, "sensor \"p1_pa\" is for a field that is not recorded");
    let e = datasets(&["import", p(&xlsx), "--out", o]);
    assert_fails(&e, "cannot import a \".xlsx\" file");
    assert_eq!(listing(dir.path()), inputs, "nothing written");

    let ok = datasets(&["import", p(&good), "--out", o]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    let before = std::fs::read(&out).unwrap();
    let e = datasets(&["import", p(&good), "--out", o]);
    assert_fails(&e, "already exists (use --force to overwrite)");
    assert_eq!(std::fs::read(&out).unwrap(), before, "untouched");
    let e = datasets(&["import", p(&bad_cell), "--out", o, "--force"]);
    assert_fails(&e, "nothing was written");
    assert_eq!(
        std::fs::read(&out).unwrap(),
        before,
        "a failed --force keeps the old file"
    );
    let ok = datasets(&["import", p(&good), "--out", o, "--force"]);
    assert!(ok.status.success());
    let mut want = inputs.clone();
    want.push("run.mcap".into());
    want.sort();
    assert_eq!(listing(dir.path()), want);
}

/// sensors.toml: values exactly (x - offset) / sensitivity, the file attached and in the rig
/// record, the linear calibration beside it; a source unit that differs is refused.
#[test]
fn sensors_toml_calibrates_and_travels_with_the_recording() {
    let dir = tempfile::tempdir().unwrap();
    let text = "time [s];enc [counts];p1 [V]\n0;1012;0,5\n0,001;988;1,25\n0,002;1500;-0,75\n";
    let src = write(dir.path(), "raw.csv", text.as_bytes());
    let toml = "[sensor.frame_angle_rad]\nsensitivity = 1000.0\nsource_unit = \"counts\"\n\
                unit = \"rad\"\noffset = 12\nserial = \"ENC-0042\"\ncalibrated = 2025-06-01\n\
                interval_days = 365\nfull_scale = 0.6\n\n\
                [sensor.p1_pa]\nsensitivity = 2.5e-5\nsource_unit = \"V\"\nunit = \"Pa\"\n\
                offset = 0.125\ncalibrated = \"2024-01-15\"\n";
    let sensors = write(dir.path(), "sensors.toml", toml.as_bytes());
    let out = dir.path().join("run.mcap");
    let mut s = settings(&src, &out);
    s.map = vec![
        ("frame_angle_rad".into(), "enc".into()),
        ("p1_pa".into(), "p1".into()),
    ];
    s.sensors = Some(sensors.clone());
    let summary = import(&s).unwrap();
    assert_eq!(summary.calibrated, ["frame_angle_rad", "p1_pa"]);
    let b = read_back(&out);
    let enc: Vec<f64> = [1012.0, 988.0, 1500.0]
        .iter()
        .map(|x| (x - 12.0) / 1000.0)
        .collect();
    let p1: Vec<f64> = [0.5, 1.25, -0.75].iter().map(|x| (x - 0.125) / 2.5e-5).collect();
    assert_eq!(b.cols.field("frame_angle_rad").unwrap(), enc);
    assert_eq!(b.cols.field("p1_pa").unwrap(), p1);
    let units: Vec<&str> = b.cols.fields.iter().map(|f| f.1.as_str()).collect();
    assert_eq!(units, ["rad", "Pa"]);
    assert_eq!(b.rig.sensors_toml, toml);
    assert_eq!(b.rig.sensors["frame_angle_rad"].serial, "ENC-0042");
    assert_eq!(b.rig.sensors["frame_angle_rad"].calibrated, "2025-06-01");
    assert_eq!(
        b.rig.sensors["frame_angle_rad"].due_date().as_deref(),
        Some("2026-06-01")
    );
    assert_eq!(b.rig.calibration["frame_angle_rad"].scale, 1.0 / 1000.0);
    assert_eq!(b.rig.calibration["frame_angle_rad"].offset, -12.0 / 1000.0);
    let att: Vec<_> = b
        .rec
        .attachments()
        .iter()
        .filter(|a| a.name == "sensors.toml")
        .collect();
    assert_eq!(att.len(), 1);
    assert_eq!(att[0].data, toml.as_bytes());

    let wrong = text.replace("p1 [V]", "p1 [mV]");
    let src2 = write(dir.path(), "raw2.csv", wrong.as_bytes());
    let e = datasets(&[
        "import",
        p(&src2),
        "--out",
        p(&dir.path().join("x.mcap")),
        "--map",
        "frame_angle_rad=enc",
        "--map",
        "p1_pa=p1",
        "--sensors",
        p(&sensors),
    ]);
    assert_fails(&e, "sensor \"p1_pa\" takes \"V\", the source states \"mV\"");
}

/// Unix epoch times with no unit stated, in s, ms, µs or ns: the unit is told by the size, the
/// start comes from the file (2025-06-01T14:30:00Z, `date -u -d ... +%s` -> 1748788200) and
/// 1 kHz rows are 1 ms apart. (ms were taken as s: the start saturated to 2262 and the rate
/// was 1 Hz; µs were taken as relative seconds.)
#[test]
fn epoch_times_without_a_unit_in_s_ms_us_ns() {
    let dir = tempfile::tempdir().unwrap();
    let start_s: i64 = 1_748_788_200;
    for (unit, per_s) in [
        ("s", 1i64),
        ("ms", 1_000),
        ("us", 1_000_000),
        ("ns", 1_000_000_000),
    ] {
        let mut text = String::from("timestamp,base_angle_rad,frame_angle_rad\n");
        for k in 0..5i64 {
            let t = if unit == "s" {
                format!("{start_s}.{k:03}")
            } else {
                (start_s * per_s + k * per_s / 1000).to_string()
            };
            text.push_str(&format!("{t},{k},{}\n", 2 * k));
        }
        let src = write(dir.path(), &format!("epoch_{unit}.csv"), text.as_bytes());
        let out = dir.path().join(format!("epoch_{unit}.mcap"));
        let summary = import(&settings(&src, &out)).unwrap();
        assert_eq!(summary.start_time_utc, "2025-06-01T14:30:00.000000000Z", "{unit}");
        assert_eq!(summary.start_from, "the source", "{unit}");
        let b = read_back(&out);
        assert_eq!(b.run.start_time_ns, 1_748_788_200_000_000_000, "{unit}");
        assert_eq!(b.run.start_time_utc, summary.start_time_utc, "{unit}");
        assert!(
            (b.rig.sample_rate_hz - 1000.0).abs() < 1e-3,
            "{unit}: {}",
            b.rig.sample_rate_hz
        );
        for (k, t) in b.cols.device_time_s.iter().enumerate() {
            // Exact from the text (f64 seconds near 1.7e9 would be 0.24 µs apart).
            assert!((t - k as f64 * 1e-3).abs() < 1e-15, "{unit}: row {k}: {t}");
        }
        assert_eq!(
            b.cols.field("frame_angle_rad").unwrap(),
            [0.0, 2.0, 4.0, 6.0, 8.0]
        );
    }
}

/// A stated unit is used: `[ms]` epoch times are absolute; small `[ms]` times are relative
/// even above 1e8 ms (27.8 h); epoch ms under `[s]` are past the year 2262, an error.
#[test]
fn epoch_times_with_a_stated_unit() {
    let dir = tempfile::tempdir().unwrap();
    let ms = write(
        dir.path(),
        "ms.csv",
        b"Time [ms],x_rad\n1748788200000,1\n1748788200001,2\n1748788200002,3\n",
    );
    let out = dir.path().join("ms.mcap");
    let summary = import(&settings(&ms, &out)).unwrap();
    assert_eq!(summary.start_time_utc, "2025-06-01T14:30:00.000000000Z");
    assert!(
        (summary.sample_rate_hz - 1000.0).abs() < 1e-6,
        "{}",
        summary.sample_rate_hz
    );

    let rel = write(
        dir.path(),
        "rel.csv",
        b"t_ms,x_rad\n200000000,1\n200000001,2\n200000002,3\n",
    );
    let out = dir.path().join("rel.mcap");
    let summary = import(&settings(&rel, &out)).unwrap();
    assert_eq!(summary.start_from, "the file's modification time");
    assert_eq!(read_back(&out).cols.device_time_s, vec![0.0, 1e-3, 2e-3]);

    let wrong = write(
        dir.path(),
        "wrong.csv",
        b"Time [s],x_rad\n1748788200000,1\n1748788200001,2\n",
    );
    let out = dir.path().join("wrong.mcap");
    let e = datasets(&["import", p(&wrong), "--out", p(&out)]);
    assert_fails(
        &e,
        "line 2: the time 1748788200000 is 1.7487882e12 s after 1970, past the year 2262",
    );
    assert!(!out.exists());
}

/// A line of 2 MiB (a crashed logger's NUL-filled tail) is refused in one line naming it.
#[test]
fn an_overlong_line_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = b"time,x_rad\n0,1\n0.001,2\n".to_vec();
    bytes.extend(std::iter::repeat_n(0u8, 2 << 20));
    bytes.push(b'\n');
    let src = write(dir.path(), "crashed.csv", &bytes);
    let out = dir.path().join("run.mcap");
    let e = datasets(&["import", p(&src), "--out", p(&out)]);
    assert_fails(&e, "line 4 is longer than 1048576 bytes");
    assert!(!out.exists());
    // In the preamble too (a binary file named .csv).
    let src = write(dir.path(), "binary.csv", &bytes[23..]);
    let e = datasets(&["import", p(&src), "--out", p(&out)]);
    assert_fails(&e, "line 1 is longer than 1048576 bytes");
}

/// A preamble line that is a time with non-ASCII text after it (`+€a`) is text, not a panic.
#[test]
fn non_ascii_after_a_time_in_the_preamble() {
    let dir = tempfile::tempdir().unwrap();
    let text = "Rig 2\n2025-06-01T14:30+€a\nStarted\t2025-06-01T14:30+€\ntime\tx_rad\n0\t1\n0.001\t2\n";
    let src = write(dir.path(), "notes.tsv", text.as_bytes());
    let out = dir.path().join("run.mcap");
    let summary = import(&settings(&src, &out)).unwrap();
    assert_eq!(summary.frames, 2);
    assert_eq!(summary.fields[0].0, "x_rad");
    let b = read_back(&out);
    assert_eq!(b.run.source_properties["preamble/Started"], "2025-06-01T14:30+€");
}

/// A lab's file with a sensor's full scale in sensors.toml: overloads counted per channel
/// exactly as the column shows them, and each run's begin and end in `/events`, so the
/// gated analysis can take them out; a channel without a full scale is not checked.
#[test]
fn an_import_counts_overloads_against_the_sensors_full_scale() {
    let dir = tempfile::tempdir().unwrap();
    // 1 kHz; the encoder (1000 counts per rad, full scale 0.5 rad: overload at 490 counts)
    // swings a sine of 600 counts, noise-free but never the same value twice in a row.
    let n = 2000;
    let mut text = String::from("time [s],enc [counts],p1 [V]\n");
    let enc: Vec<f64> = (0..n)
        .map(|i| {
            (600.0 * (2.0 * std::f64::consts::PI * 3.0 * i as f64 / 1000.0).sin()).round()
                + 0.25 * (i % 2) as f64
        })
        .collect();
    for (i, e) in enc.iter().enumerate() {
        text.push_str(&format!("{},{e},{}\n", i as f64 / 1000.0, 1.0 + i as f64 * 1e-4));
    }
    let src = write(dir.path(), "clip.csv", text.as_bytes());
    let toml = "[sensor.frame_angle_rad]\nsensitivity = 1000.0\nsource_unit = \"counts\"\n\
                unit = \"rad\"\nfull_scale = 0.5\n";
    let sensors = write(dir.path(), "sensors.toml", toml.as_bytes());
    let out = dir.path().join("run.mcap");
    let mut s = settings(&src, &out);
    s.map = vec![
        ("frame_angle_rad".into(), "enc".into()),
        ("p1_pa".into(), "p1".into()),
    ];
    s.sensors = Some(sensors);
    let summary = import(&s).unwrap();
    let b = read_back(&out);
    let col = b.cols.field("frame_angle_rad").unwrap();
    let over: Vec<bool> = col.iter().map(|v| v.abs() >= 0.98 * 0.5).collect();
    let count = over.iter().filter(|&&o| o).count() as u64;
    let begins = (0..n).filter(|&i| over[i] && (i == 0 || !over[i - 1])).count();
    let ends = (1..n).filter(|&i| !over[i] && over[i - 1]).count();
    assert!(
        count > 100 && begins >= 10,
        "a clipped sine: {count} samples, {begins} runs"
    );
    assert_eq!(
        b.health.overloads.get("frame_angle_rad"),
        Some(&count),
        "{:?}",
        b.health
    );
    assert_eq!(b.health.overloads.len(), 1);
    assert_eq!(b.health.overload_checked, ["frame_angle_rad"]);
    assert_eq!(summary.health, b.health);
    let events = b.rec.events().unwrap();
    let of = |level| {
        events
            .iter()
            .filter(|e| e.kind == datasets::EventKind::Overload && e.level == level)
            .count()
    };
    assert_eq!(of(datasets::Level::Error), begins);
    assert_eq!(of(datasets::Level::Info), ends);
    // Read back as the gate reads them: the runs are the column's, frame for frame.
    let map = datasets::FaultMap::of(&b.cols.seq, &b.cols.device_time_s, &events);
    let from_map: Vec<usize> = map.overloads.iter().flat_map(|r| r.frames.clone()).collect();
    let from_column: Vec<usize> = (0..n).filter(|&i| over[i]).collect();
    assert_eq!(from_map, from_column);
}
