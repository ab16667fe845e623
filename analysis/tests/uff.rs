//! `analyze frf --uff` and `analyze spectra --uff`: the files read back by pyuff (a reader
//! no one here wrote) and their values against SciPy's welch / csd / coherence of the same
//! samples; the record fields modal software reads; the streamed path's bytes; the errors.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::path::Path;

use common::{analyze, assert_fails, p};
use datasets::{Recording, TimeRange};
use serde_json::Value;

/// pyuff's reading of `uff`, and SciPy's estimates (hann, nperseg 1000, half overlap,
/// constant detrend, density) of the base and frame angles of `run`, as JSON.
const ORACLE: &str = r#"
import json, sys
import numpy as np, pyuff, scipy.signal as sg
uff, xp, yp, fs = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
x, y = np.fromfile(xp, '<f8'), np.fromfile(yp, '<f8')
kw = dict(fs=fs, window='hann', nperseg=1000, noverlap=500, detrend='constant')
f, pxx = sg.welch(x, **kw)
_, pyy = sg.welch(y, **kw)
_, pxy = sg.csd(x, y, **kw)
_, cxy = sg.coherence(x, y, **kw)
sets = pyuff.UFF(uff).read_sets()
sets = sets if isinstance(sets, list) else [sets]
keys = ['func_type', 'rsp_node', 'rsp_dir', 'ref_node', 'ref_dir', 'ord_data_type',
        'abscissa_spacing', 'abscissa_spec_data_type', 'abscissa_axis_units_lab',
        'ordinate_spec_data_type', 'ordinate_len_unit_exp', 'ordinate_axis_lab',
        'ordinate_axis_units_lab', 'orddenom_spec_data_type', 'orddenom_axis_units_lab',
        'id1', 'id2', 'id3', 'load_case_id']
out = {'scipy': {'f': f.tolist(), 'pxx': pxx.tolist(), 'pyy': pyy.tolist(),
                 'h1_re': (pxy / pxx).real.tolist(), 'h1_im': (pxy / pxx).imag.tolist(),
                 'cxy': cxy.tolist()},
       'sets': [dict({k: (s[k].item() if hasattr(s[k], 'item') else s[k]) for k in keys},
                     x=np.asarray(s['x']).tolist(), re=np.real(s['data']).tolist(),
                     im=np.imag(s['data']).tolist()) for s in sets]}
print(json.dumps(out))
"#;

/// A 60 s synthetic run (1000 Hz) and its base and frame angles as raw f64 files.
fn run_and_samples(dir: &Path) -> std::path::PathBuf {
    let run = dir.join("run.mcap");
    common::noisy_run(&run);
    let cols = Recording::open(&run)
        .unwrap()
        .read_columns("/rig/samples", TimeRange::ALL)
        .unwrap();
    for (name, file) in [("base_angle_rad", "x.f64"), ("frame_angle_rad", "y.f64")] {
        let bytes: Vec<u8> = cols
            .field(name)
            .unwrap()
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        std::fs::write(dir.join(file), bytes).unwrap();
    }
    run
}

fn oracle(uff: &Path, dir: &Path) -> Value {
    let out = std::process::Command::new(std::env::var("PYTHON").unwrap_or_else(|_| "python3".into()))
        .args([
            "-c",
            ORACLE,
            p(uff),
            p(&dir.join("x.f64")),
            p(&dir.join("y.f64")),
            "1000",
        ])
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "pyuff/scipy: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn arr(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// `ours` against `theirs` within `rel` of each value, from bin 1 on (bin 0 is rounding
/// noise over rounding noise after the constant detrend).
#[track_caller]
fn assert_rel(name: &str, ours: &[f64], theirs: &[f64], rel: f64) {
    assert_eq!(ours.len(), theirs.len(), "{name} length");
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate().skip(1) {
        assert!((a - b).abs() <= rel * b.abs(), "{name}[{i}]: {a} vs SciPy {b}");
    }
}

#[test]
fn frf_uff_is_h1_and_coherence_as_pyuff_reads_them_and_as_scipy_computes_them() {
    let dir = tempfile::tempdir().unwrap();
    let run = run_and_samples(dir.path());
    let uff = dir.path().join("frf.uff");
    let out = analyze(&["frf", p(&run), "--nperseg", "1000", "--uff", p(&uff)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let o = oracle(&uff, dir.path());
    let (sets, sc) = (o["sets"].as_array().unwrap(), &o["scipy"]);
    assert_eq!(sets.len(), 2, "H1 and coherence");
    let (h1, coh) = (&sets[0], &sets[1]);
    // Record 6: FRF, response frame angle (node 2, +RX), reference base angle (node 1, +RX).
    for (s, func, ord) in [(h1, 4, 6), (coh, 6, 4)] {
        assert_eq!(s["func_type"], func);
        assert_eq!(s["ord_data_type"], ord);
        assert_eq!(
            (s["rsp_node"].as_i64(), s["rsp_dir"].as_i64()),
            (Some(2), Some(4))
        );
        assert_eq!(
            (s["ref_node"].as_i64(), s["ref_dir"].as_i64()),
            (Some(1), Some(4))
        );
        assert_eq!(s["load_case_id"], 0);
        assert_eq!(s["abscissa_spacing"], 1);
        assert_eq!(s["abscissa_spec_data_type"], 18);
        assert_eq!(s["abscissa_axis_units_lab"], "Hz");
        assert_eq!(s["id2"], "run.mcap run synth-1", "{s}");
        assert_eq!(s["id3"], "01-Jan-26 00:00:00");
        // Frequencies exact: Δf = 1 Hz has six significant digits.
        assert_eq!(arr(&s["x"]), arr(&sc["f"]));
    }
    assert_eq!(h1["id1"], "H1 frame_angle_rad / base_angle_rad");
    // An angle over an angle: displacement (8) over displacement, rad with no length exponent.
    assert_eq!(h1["ordinate_spec_data_type"], 8);
    assert_eq!(h1["ordinate_len_unit_exp"], 0);
    assert_eq!(h1["ordinate_axis_units_lab"], "rad");
    assert_eq!(h1["orddenom_spec_data_type"], 8);
    assert_eq!(h1["orddenom_axis_units_lab"], "rad");
    assert_rel("H1.re", &arr(&h1["re"]), &arr(&sc["h1_re"]), 1e-9);
    assert_rel("H1.im", &arr(&h1["im"]), &arr(&sc["h1_im"]), 1e-9);
    assert_eq!(coh["ordinate_axis_lab"], "coherence");
    assert!(arr(&coh["im"]).iter().all(|v| *v == 0.0), "real");
    assert_rel("coherence", &arr(&coh["re"]), &arr(&sc["cxy"]), 1e-9);
    // The streamed path writes the same bytes.
    let streamed = dir.path().join("streamed.uff");
    let out = analyze(&[
        "frf",
        p(&run),
        "--nperseg",
        "1000",
        "--stream",
        "always",
        "--uff",
        p(&streamed),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(std::fs::read(&streamed).unwrap(), std::fs::read(&uff).unwrap());
}

#[test]
fn spectra_uff_is_one_real_psd_record_per_field() {
    let dir = tempfile::tempdir().unwrap();
    let run = run_and_samples(dir.path());
    let uff = dir.path().join("psd.uff");
    let fields = "base_angle_rad,frame_angle_rad";
    let out = analyze(&[
        "spectra",
        p(&run),
        "--fields",
        fields,
        "--nperseg",
        "1000",
        "--uff",
        p(&uff),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let o = oracle(&uff, dir.path());
    let (sets, sc) = (o["sets"].as_array().unwrap(), &o["scipy"]);
    assert_eq!(sets.len(), 2);
    for (node, (s, key)) in [(&sets[0], "pxx"), (&sets[1], "pyy")].into_iter().enumerate() {
        let node = node as i64 + 1;
        assert_eq!(s["func_type"], 9, "PSD");
        assert_eq!(s["ord_data_type"], 4, "real double");
        assert_eq!(
            (s["rsp_node"].as_i64(), s["ref_node"].as_i64()),
            (Some(node), Some(node))
        );
        assert_eq!(s["rsp_dir"], 4);
        assert_eq!(s["ordinate_spec_data_type"], 8);
        assert_eq!(s["ordinate_axis_units_lab"], "rad^2/Hz");
        assert_eq!(s["orddenom_spec_data_type"], 0, "unused");
        assert_eq!(arr(&s["x"]), arr(&sc["f"]));
        assert_rel(key, &arr(&s["re"]), &arr(&sc[key]), 1e-9);
    }
    // The streamed path: the same bytes. A power spectrum is an auto spectrum (type 2).
    let streamed = dir.path().join("streamed.uff");
    let out = analyze(&[
        "spectra",
        p(&run),
        "--fields",
        fields,
        "--nperseg",
        "1000",
        "--stream",
        "always",
        "--uff",
        p(&streamed),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(std::fs::read(&streamed).unwrap(), std::fs::read(&uff).unwrap());
    let spectrum = dir.path().join("spectrum.uff");
    let out = analyze(&[
        "spectra",
        p(&run),
        "--fields",
        "frame_angle_rad",
        "--spectrum",
        "--uff",
        p(&spectrum),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&spectrum).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[2], "Auto spectrum frame_angle_rad");
    assert_eq!(
        lines[7],
        "    2         1    1         0 NONE               2   4 NONE               2   4"
    );
    assert_eq!(
        lines[10].trim_end(),
        "         8    0    0    0 frame_angle_rad      rad^2"
    );
}

#[test]
fn an_existing_uff_is_refused_without_force_and_a_bad_path_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run.mcap");
    common::noisy_run(&run);
    let uff = dir.path().join("frf.uff");
    std::fs::write(&uff, "keep").unwrap();
    let out = analyze(&["frf", p(&run), "--uff", p(&uff)]);
    assert_fails(&out, "frf.uff: already exists (use --force to overwrite)");
    assert_eq!(std::fs::read_to_string(&uff).unwrap(), "keep");
    let out = analyze(&["frf", p(&run), "--uff", p(&uff), "--force"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        std::fs::read_to_string(&uff)
            .unwrap()
            .starts_with("    -1\n    58\n")
    );
    let nowhere = dir.path().join("no/such/dir/psd.uff");
    let out = analyze(&["spectra", p(&run), "--uff", p(&nowhere)]);
    assert_fails(&out, "no/such/dir/psd.uff");
    assert!(!nowhere.exists());
    // Nothing half-written is left behind.
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 2, "{left:?}");
}
