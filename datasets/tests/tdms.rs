//! The TDMS reader against files no one here wrote: every scenario of nptdms's own test suite,
//! files written by nptdms's `TdmsWriter`, the NI-written sample files nptdms ships; each
//! compared value for value with what nptdms reads (tests/tdms_oracle.py). Then truncated
//! files (every segment boundary, inside lead-ins, metadata and raw data: whole values, as
//! nptdms reads them, or a one-line error) and bit flips: never a panic.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use datasets::DatasetError;
use datasets::import::{Source, TimeBase, open_tdms};
use serde_json::Value;

struct Oracle {
    dir: tempfile::TempDir,
    files: serde_json::Map<String, Value>,
}

/// Writes the files and nptdms's reading of them, once per test binary.
fn oracle() -> &'static Oracle {
    static ORACLE: OnceLock<Oracle> = OnceLock::new();
    ORACLE.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/tdms_oracle.py");
        let out = std::process::Command::new(std::env::var("PYTHON").unwrap_or_else(|_| "python3".into()))
            .arg(&script)
            .arg(dir.path())
            .output()
            .expect("python3 runs");
        assert!(
            out.status.success(),
            "oracle: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = std::fs::read_to_string(dir.path().join("oracle.json")).unwrap();
        let Value::Object(files) = serde_json::from_str(&text).unwrap() else {
            panic!("oracle.json")
        };
        Oracle { dir, files }
    })
}

fn path_of(name: &str) -> PathBuf {
    PathBuf::from(oracle().files[name]["path"].as_str().unwrap())
}

/// The name the contract gives a channel: plain, or `group/channel` where groups share it.
fn expected_names(channels: &[Value]) -> Vec<String> {
    channels
        .iter()
        .map(|c| {
            let name = c["channel"].as_str().unwrap();
            let shared = channels.iter().filter(|d| d["channel"] == c["channel"]).count() > 1;
            if shared {
                format!("{}/{name}", c["group"].as_str().unwrap())
            } else {
                name.to_string()
            }
        })
        .collect()
}

/// Every row of `selected`, read in batches of `batch` rows.
fn read_all(src: &mut dyn Source, selected: &[usize], batch: usize) -> datasets::Result<Vec<f64>> {
    let (mut times, mut values) = (Vec::new(), Vec::new());
    while src.read_rows(selected, batch, &mut times, &mut values)? > 0 {}
    Ok(values)
}

fn one_line(e: &DatasetError) -> String {
    let line = datasets::error_line(e);
    assert!(!line.contains('\n'), "{line}");
    line
}

/// Compares one oracle file with our reading: names, lengths, values (exact, or 1e-12 relative
/// for NI-scaled channels). Returns the error for a file we refuse.
fn check_file(name: &str) -> Result<(), String> {
    let entry = &oracle().files[name];
    let mut src = open_tdms(&path_of(name)).map_err(|e| one_line(&e))?;
    let channels = entry["channels"].as_array().unwrap();
    let names: Vec<String> = src.info().channels.iter().map(|c| c.name.clone()).collect();
    assert_eq!(names, expected_names(channels), "{name}: channel names");
    for (i, c) in channels.iter().enumerate() {
        let got = read_all(&mut open_tdms(&path_of(name)).unwrap(), &[i], 7);
        match c["kind"].as_str().unwrap() {
            "numeric" => {
                let want: Vec<f64> = c["values"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                let got = got.map_err(|e| one_line(&e))?;
                assert_eq!(
                    src.info().channels[i].len,
                    Some(want.len() as u64),
                    "{name} {i}: len"
                );
                assert_eq!(got.len(), want.len(), "{name} channel {i}");
                let scaled = c["scaled"].as_bool().unwrap();
                for (k, (g, w)) in got.iter().zip(&want).enumerate() {
                    let ok = if scaled {
                        (g - w).abs() <= 1e-12 * w.abs().max(1e-300)
                    } else {
                        g == w
                    };
                    assert!(ok, "{name} channel {i} value {k}: {g} vs nptdms {w}");
                }
            }
            _ if src.info().channels[i].len == Some(0) && got.is_ok() => {
                assert_eq!(got.unwrap(), [] as [f64; 0])
            }
            kind => {
                let e = got.expect_err("a non-numeric channel refuses a read");
                let line = one_line(&e);
                assert!(
                    matches!(
                        e,
                        DatasetError::NotNumeric { .. } | DatasetError::TdmsUnsupported { .. }
                    ),
                    "{name} {kind}: {line}"
                );
            }
        }
    }
    // All numeric channels of one length together, in batches that straddle chunks.
    let numeric: Vec<usize> = (0..channels.len())
        .filter(|&i| channels[i]["kind"] == "numeric")
        .collect();
    let lens: BTreeSet<u64> = numeric
        .iter()
        .map(|&i| src.info().channels[i].len.unwrap())
        .collect();
    if lens.len() == 1 && numeric.len() > 1 {
        let rows = read_all(&mut src, &numeric, 1000).map_err(|e| one_line(&e))?;
        for (j, &i) in numeric.iter().enumerate() {
            let want = channels[i]["values"].as_array().unwrap();
            for (r, w) in want.iter().enumerate() {
                let g = rows[r * numeric.len() + j];
                let w = w.as_f64().unwrap();
                assert!((g - w).abs() <= 1e-12 * w.abs(), "{name}: row {r} channel {i}");
            }
        }
    }
    Ok(())
}

#[test]
fn nptdms_scenarios_read_as_nptdms_reads_them() {
    let mut refused = BTreeSet::new();
    let names: Vec<&String> = oracle().files.keys().filter(|k| k.starts_with("scn_")).collect();
    assert!(names.len() >= 30, "{} scenarios", names.len());
    for name in names {
        if let Err(line) = check_file(name) {
            refused.insert((name.as_str(), line));
        }
    }
    // A closed contiguous segment with less raw data than its metadata says: nptdms guesses how the
    // shortfall splits among the channels; we refuse, naming the segment.
    let refused: Vec<&str> = refused
        .iter()
        .map(|(n, line)| {
            assert!(line.contains("not a whole number of"), "{n}: {line}");
            *n
        })
        .collect();
    assert_eq!(refused, ["scn_less_data_than_expected"]);
}

#[test]
fn incomplete_last_segment_is_read_as_far_as_it_goes_and_noted() {
    check_file("scn_incomplete_last_segment").unwrap();
    check_file("scn_incomplete_last_row_of_interleaved_data").unwrap();
    let src = open_tdms(&path_of("scn_incomplete_last_segment")).unwrap();
    let note = src.info().properties.get("tdms_import_note_0").expect("a note");
    assert!(note.contains("not closed"), "{note}");
}

#[test]
fn files_written_by_nptdms_read_as_nptdms_reads_them() {
    for name in ["props", "groups", "strings"] {
        check_file(name).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

#[test]
fn properties_units_and_waveform_timing() {
    let src = open_tdms(&path_of("props")).unwrap();
    assert!(src.used_index_file(), "props.tdms_index agrees with the file");
    let info = src.info();
    assert_eq!(info.format, "tdms");
    let p = &info.properties;
    assert_eq!(p["name"], "run 18");
    assert_eq!(p["count"], "-7");
    assert_eq!(p["ratio"], "0.125");
    assert_eq!(p["flag"], "true");
    assert_eq!(p["big"], (2u64.pow(63) + 1).to_string());
    // nptdms writes timestamps to the µs.
    assert_eq!(p["when"], "2026-11-02T10:00:00.123456000Z");
    assert_eq!(p["rig/rig_id"], "T-2");
    assert_eq!(p["rig/gain"], "1.5");
    let angle = &info.channels[0];
    assert_eq!(
        (angle.name.as_str(), angle.unit.as_deref()),
        ("angle", Some("rad"))
    );
    assert_eq!(angle.len, Some(1500));
    assert_eq!(angle.properties["wf_samples"], "500");
    assert_eq!(info.channels[1].unit.as_deref(), Some("rad/s"));
    assert_eq!(info.time, TimeBase::Uniform { dt_s: 0.001 });
    // 2026-11-02T10:00:00.123456789Z: `date -u -d 2026-11-02T10:00:00Z +%s` = 1793613600.
    let start = info.start_time_ns.unwrap();
    assert_eq!(start, 1_793_613_600_123_456_000);
    assert_eq!(src.start_time_for(&[0]), Some(start));
    assert_eq!(src.time_base_for(&[0, 1]), TimeBase::Uniform { dt_s: 0.001 });

    let groups = open_tdms(&path_of("groups")).unwrap();
    let names: Vec<&str> = groups.info().channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["a/x", "y", "b/x"], "group by group, as nptdms lists them");
    assert_eq!(groups.info().time, TimeBase::Unknown, "0.01 s and 0.02 s");
    assert_eq!(groups.time_base_for(&[0, 2]), TimeBase::Uniform { dt_s: 0.01 });
}

#[test]
fn wf_start_offset_is_added_to_the_start_time_as_nptdms_does() {
    check_file("offset").unwrap();
    let src = open_tdms(&path_of("offset")).unwrap();
    let want = oracle().files["offset"]["start_ns"].as_i64().unwrap();
    // wf_start_time ...10:00:00.123456 (nptdms writes µs) + 2.25 s.
    assert_eq!(want, 1_793_613_602_373_456_000);
    assert_eq!(src.info().start_time_ns, Some(want));
    assert_eq!(src.start_time_for(&[0]), Some(want));
}

#[test]
fn segments_without_metadata_that_flip_interleaving_or_endianness_read_as_nptdms_reads_them() {
    // Four segments: contiguous, interleaved, big-endian, contiguous; metadata in the first.
    check_file("flip").unwrap();
    let mut src = open_tdms(&path_of("flip")).unwrap();
    let rows = read_all(&mut src, &[0, 1], 5).unwrap();
    let want: Vec<f64> = (1..=12)
        .flat_map(|i| [3.0 * i as f64, -1000.0 * i as f64])
        .collect();
    assert_eq!(rows, want);
}

#[test]
fn void_channels_with_values_are_refused_not_read_as_zeros() {
    // nptdms refuses the whole file; we refuse the void channel and read the other.
    assert!(oracle().files["void"]["error"].as_str().unwrap().contains("Void"));
    let path = path_of("void");
    let src = open_tdms(&path).unwrap();
    let names: Vec<&str> = src.info().channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["v", "x"]);
    let file_len = std::fs::metadata(&path).unwrap().len();
    assert!(
        src.info().channels[0].len.unwrap() <= file_len,
        "a length bounded by the file"
    );
    let e = read_all(&mut open_tdms(&path).unwrap(), &[0], 10).unwrap_err();
    assert!(matches!(e, DatasetError::NotNumeric { .. }), "{e}");
    assert!(one_line(&e).contains("void"), "{e}");
    let x = read_all(&mut open_tdms(&path).unwrap(), &[1], 3).unwrap();
    assert_eq!(x, [7.0, 8.0, 9.0, 10.0, 7.0, 8.0, 9.0, 10.0]);
}

#[test]
fn a_closed_segment_cut_short_is_read_to_the_end_of_the_file_as_nptdms_does() {
    check_file("props_cut").unwrap();
    let src = open_tdms(&path_of("props_cut")).unwrap();
    let note = src.info().properties.get("tdms_import_note_0").expect("a note");
    assert!(note.contains("the file ends after"), "{note}");
}

#[test]
fn eighty_thousand_channels_open() {
    // Channel c{i} in group g{i % 400} holds the one value i % 100 (tests/tdms_oracle.py).
    let path = oracle().dir.path().join("many.tdms");
    let src = open_tdms(&path).unwrap();
    let channels = &src.info().channels;
    assert_eq!(channels.len(), 80_000);
    // Group by group: g0 holds c0, c400, c800, ...; g399 ends with c79999.
    assert_eq!(
        (channels[1].name.as_str(), channels[79_999].name.as_str()),
        ("c400", "c79999")
    );
    let x = read_all(&mut open_tdms(&path).unwrap(), &[79_999, 1], 10).unwrap();
    assert_eq!(x, [99.0, 0.0]);
}

#[test]
fn ni_written_files() {
    // Big-endian LabVIEW data; digital lines as u8 in three groups of one channel name.
    check_file("ni_big_endian").unwrap();
    check_file("ni_Digital_Input").unwrap();
    // DAQmx raw data (format-changing scalers, i16 in one buffer, NI linear scaling).
    check_file("ni_raw1").unwrap();
    let names = expected_names(oracle().files["ni_Digital_Input"]["channels"].as_array().unwrap());
    assert!(
        names[0].starts_with("07/09/2012 06:58:23 PM - Digital Input - All Data/"),
        "{names:?}"
    );
}

#[test]
fn unequal_lengths_and_bad_selections_are_typed_errors() {
    let mut src = open_tdms(&path_of("scn_add_new_channel")).unwrap();
    let e = read_all(&mut src, &[0, 2], 10).unwrap_err();
    assert!(matches!(e, DatasetError::UnequalLengths { .. }), "{e}");
    assert!(one_line(&e).contains("\"channel1\" 4, \"channel3\" 2"), "{e}");
    let e = read_all(&mut open_tdms(&path_of("props")).unwrap(), &[99], 10).unwrap_err();
    assert!(
        matches!(e, DatasetError::NoSourceChannel { index: 99, .. }),
        "{e}"
    );
    let mut src = open_tdms(&path_of("props")).unwrap();
    let (mut t, mut v) = (Vec::new(), Vec::new());
    assert_eq!(src.read_rows(&[0], 10, &mut t, &mut v).unwrap(), 10);
    assert!(matches!(
        src.read_rows(&[1], 10, &mut t, &mut v),
        Err(DatasetError::SelectionChanged { .. })
    ));
    let e = open_tdms(&oracle().dir.path().join("oracle.json"))
        .map(|_| ())
        .unwrap_err();
    assert!(matches!(e, DatasetError::NotTdms { .. }), "{e}");
}

/// Segment boundaries of a TDMS file, from its lead-ins (independently of the reader).
fn boundaries(bytes: &[u8]) -> Vec<usize> {
    let mut out = vec![0];
    let mut pos = 0;
    while pos < bytes.len() {
        let next = u64::from_le_bytes(bytes[pos + 12..pos + 20].try_into().unwrap()) as usize;
        pos += 28 + next;
        out.push(pos);
    }
    out
}

#[test]
fn truncated_files_give_whole_values_or_one_line_errors() {
    let bytes = std::fs::read(path_of("props")).unwrap();
    let segs = boundaries(&bytes);
    assert_eq!((segs.len(), *segs.last().unwrap()), (4, bytes.len()));
    let cut_path = oracle().dir.path().join("cut.tdms");
    let meta = u64::from_le_bytes(bytes[20..28].try_into().unwrap()) as usize;
    // The full file's values of each channel (compared with nptdms elsewhere).
    let full: Vec<Vec<f64>> = (0..11)
        .map(|i| read_all(&mut open_tdms(&path_of("props")).unwrap(), &[i], 1000).unwrap())
        .collect();
    // Each segment: 500 values of each channel one after the other (f64, f32, i16, i32, i8,
    // u8, u16, u32, i64, u64, f64), the metadata the same length in every segment.
    let sizes = [8usize, 4, 2, 4, 1, 1, 2, 4, 8, 8, 8];
    let mut cuts = vec![];
    for w in segs.windows(2) {
        let (a, b) = (w[0], w[1]);
        cuts.extend([
            a,
            a + 1,
            a + 27,
            a + 28,
            a + 40,
            a + 28 + meta - 1,
            a + 28 + meta,
            a + 28 + meta + 9,
            a + 28 + meta + 4000 + 2001,
            b - 1,
        ]);
    }
    cuts.push(bytes.len());
    for cut in cuts {
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let k = segs.iter().rposition(|&s| s <= cut).unwrap();
        let data = segs[k] + 28 + meta;
        match open_tdms(&cut_path) {
            Err(e) if cut == 0 => assert!(matches!(e, DatasetError::NotTdms { .. }), "empty: {e}"),
            Err(e) => {
                let line = one_line(&e);
                assert!(matches!(e, DatasetError::Truncated { .. }), "cut {cut}: {line}");
                assert!(
                    cut > segs[k] && cut < data,
                    "cut {cut}: refused with its metadata whole: {line}"
                );
            }
            Ok(_) if cut > segs[k] && cut < data => panic!("cut at {cut} (in a lead-in or metadata) opened"),
            Ok(src) => {
                assert_eq!(src.info().channels.len(), 11, "cut {cut}");
                // Whole values of the cut-off segment: each channel's as far as its bytes go.
                let rest = if cut == segs[k] { 0 } else { cut - data };
                let mut offset = 0;
                for (i, &size) in sizes.iter().enumerate() {
                    let n = (rest.saturating_sub(offset) / size).min(500);
                    offset += 500 * size;
                    let want = &full[i][..500 * k + n];
                    assert_eq!(
                        src.info().channels[i].len,
                        Some(want.len() as u64),
                        "cut {cut} {i}"
                    );
                    let got = read_all(&mut open_tdms(&cut_path).unwrap(), &[i], 333).unwrap();
                    assert_eq!(got, want, "cut {cut} channel {i}");
                }
                let noted = src.info().properties.contains_key("tdms_import_note_0");
                assert_eq!(noted, cut != segs[k], "cut {cut}: noted");
            }
        }
    }
}

#[test]
fn an_index_file_that_disagrees_is_not_used() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("x.tdms");
    std::fs::copy(path_of("props"), &data).unwrap();
    std::fs::copy(
        path_of("props").with_extension("tdms_index"),
        dir.path().join("x.tdms_index"),
    )
    .unwrap();
    assert!(open_tdms(&data).unwrap().used_index_file());
    // The index of another file: its segments are not this file's.
    std::fs::copy(path_of("scn_chunked_segment"), dir.path().join("x.tdms_index")).unwrap();
    let mut src = open_tdms(&data).unwrap();
    assert!(!src.used_index_file());
    assert_eq!(read_all(&mut src, &[0], 4096).unwrap().len(), 1500);
}

#[test]
fn bit_flips_never_panic() {
    // Seeded xorshift: which bit of which byte flips; an nptdms-written file and NI's DAQmx.
    for (name, flips) in [("groups", 1000), ("ni_raw1", 500)] {
        flip_bits(name, flips);
    }
}

fn flip_bits(name: &str, flips: usize) {
    let bytes = std::fs::read(path_of(name)).unwrap();
    let path = oracle().dir.path().join(format!("flipped_{name}.tdms"));
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    let (mut opened, mut refused) = (0, 0);
    for _ in 0..flips {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        let mut b = bytes.clone();
        let at = (rng >> 8) as usize % b.len();
        b[at] ^= 1 << (rng % 8);
        std::fs::write(&path, &b).unwrap();
        match open_tdms(&path) {
            Ok(mut src) => {
                opened += 1;
                for i in 0..src.info().channels.len() {
                    let mut one = open_tdms(&path).unwrap();
                    if let Err(e) = read_all(&mut one, &[i], 64) {
                        one_line(&e);
                    }
                }
                let n = src.info().channels.len();
                if let Err(e) = read_all(&mut src, &(0..n).collect::<Vec<_>>(), 50) {
                    one_line(&e);
                }
            }
            Err(e) => {
                refused += 1;
                one_line(&e);
            }
        }
    }
    assert!(
        opened > 0 && refused > 0,
        "{name}: {opened} opened, {refused} refused"
    );
}

#[test]
fn nptdms_daqmx_builders_read_as_nptdms_reads_them() {
    // The files nptdms's DAQmx tests build (tests/tdms_oracle.py saves each as it loads).
    let names: Vec<&String> = oracle().files.keys().filter(|k| k.starts_with("dmx_")).collect();
    assert!(names.len() >= 15, "{} DAQmx files", names.len());
    let mut read = 0;
    for name in names {
        let entry = &oracle().files[name.as_str()];
        if entry["error"].is_null() {
            check_file(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            read += 1;
        } else if let Err(e) = open_tdms(&path_of(name)).and_then(|mut s| {
            let n = s.info().channels.len();
            read_all(&mut s, &(0..n).collect::<Vec<_>>(), 3)
        }) {
            // nptdms refuses these too; a refusal is one line (reading them is no error).
            one_line(&e);
        }
    }
    assert!(read >= 15, "{read}");
}
