//! Every spectral option against SciPy's own `welch`, `csd` and `coherence` on seeded data:
//! agreement to 1e-10 relative (plus 1e-12 of the largest value, for bins that are zero but
//! for rounding, like the DC bin after detrending).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

use analysis::spectral::{Average, Detrend, Scaling, Welch, WelchSettings};
use analysis::window::WindowKind;
use serde_json::{Value, json};

fn noise(n: usize, seed: u64) -> Vec<f64> {
    // seeded uniform in [-0.5, 0.5): variance 1/12
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.random::<f64>() - 0.5).collect()
}

/// (settings, the same as SciPy keyword arguments)
fn cases(fs: f64) -> Vec<(WelchSettings, Value)> {
    let base = WelchSettings::new(fs, 256);
    let mut out = Vec::new();
    let mut add = |s: WelchSettings| {
        let kw = json!({
            "fs": s.fs_hz,
            "window": s.window.scipy_name(),
            "symmetric": s.symmetric_window,
            "nperseg": s.nperseg,
            "noverlap": s.noverlap(),
            "nfft": s.nfft(),
            "detrend": match s.detrend { Detrend::None => json!(false), Detrend::Constant => json!("constant"), Detrend::Linear => json!("linear") },
            "scaling": match s.scaling { Scaling::Density => "density", Scaling::Spectrum => "spectrum" },
            "return_onesided": s.onesided,
            "average": match s.average { Average::Mean => "mean", Average::Median => "median", a => panic!("no SciPy average for {a}") },
        });
        out.push((s, kw));
    };
    add(base);
    for w in [
        WindowKind::Hamming,
        WindowKind::Blackman,
        WindowKind::Flattop,
        WindowKind::Boxcar,
        WindowKind::Tukey { alpha: 0.25 },
        WindowKind::Tukey { alpha: 0.5 },
    ] {
        add(WelchSettings { window: w, ..base });
    }
    add(WelchSettings {
        symmetric_window: true,
        ..base
    });
    add(WelchSettings {
        window: WindowKind::Blackman,
        symmetric_window: true,
        nperseg: 255,
        ..base
    });
    for nov in [0, 100, 255] {
        add(WelchSettings {
            noverlap: Some(nov),
            ..base
        });
    }
    add(WelchSettings {
        nfft: Some(300),
        ..base
    });
    add(WelchSettings {
        nfft: Some(301),
        ..base
    });
    add(WelchSettings { nperseg: 255, ..base });
    add(WelchSettings {
        detrend: Detrend::None,
        ..base
    });
    add(WelchSettings {
        detrend: Detrend::Linear,
        ..base
    });
    add(WelchSettings {
        scaling: Scaling::Spectrum,
        ..base
    });
    add(WelchSettings {
        onesided: false,
        ..base
    });
    add(WelchSettings {
        onesided: false,
        nfft: Some(301),
        ..base
    });
    add(WelchSettings {
        average: Average::Median,
        ..base
    });
    add(WelchSettings {
        average: Average::Median,
        noverlap: Some(0),
        ..base
    });
    add(WelchSettings {
        average: Average::Median,
        onesided: false,
        scaling: Scaling::Spectrum,
        detrend: Detrend::Linear,
        ..base
    });
    add(WelchSettings {
        nperseg: 4096,
        window: WindowKind::Flattop,
        detrend: Detrend::Linear,
        nfft: Some(8192),
        ..base
    });
    out
}

#[track_caller]
fn assert_close(name: &str, ours: &[f64], scipy: &[f64], case: &Value) {
    assert_eq!(ours.len(), scipy.len(), "{name} length, case {case}");
    let peak = scipy.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (i, (a, b)) in ours.iter().zip(scipy).enumerate() {
        let tol = 1e-10 * b.abs() + 1e-12 * peak;
        assert!(
            (a - b).abs() <= tol,
            "{name}[{i}]: {a} vs SciPy {b} (diff {:e}), case {case}",
            (a - b).abs()
        );
    }
}

#[test]
fn welch_csd_and_coherence_agree_with_scipy_for_every_option() {
    let fs = 512.0;
    let n = 20_011; // odd on purpose: the last partial segment is dropped, as in SciPy
    let x = noise(n, 11);
    // y: x through a short FIR plus independent noise, so Pxy is complex and coherence < 1
    let e = noise(n, 12);
    let y: Vec<f64> = (0..n)
        .map(|i| 0.7 * x[i] - 0.4 * x[i.saturating_sub(3)] + 0.2 * e[i] + 0.05)
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let (xp, yp) = (dir.path().join("x.f64"), dir.path().join("y.f64"));
    std::fs::write(&xp, x.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>()).unwrap();
    std::fs::write(&yp, y.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>()).unwrap();
    let cases = cases(fs);
    let kws: Vec<Value> = cases.iter().map(|(_, k)| k.clone()).collect();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tools/pycheck/spectral.py");
    let out = std::process::Command::new(std::env::var("PYTHON").unwrap_or_else(|_| "python3".into()))
        .arg(script)
        .arg(&xp)
        .arg(&yp)
        .arg(serde_json::to_string(&kws).unwrap())
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "scipy: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let results: Vec<Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(results.len(), cases.len());
    let arr = |v: &Value| {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect::<Vec<f64>>()
    };
    for ((settings, kw), r) in cases.iter().zip(&results) {
        let c = Welch::new(*settings).unwrap().cross(&x, &y).unwrap();
        assert_close("f", &c.f_hz, &arr(&r["f"]), kw);
        assert_close("pxx", &c.pxx, &arr(&r["pxx"]), kw);
        assert_close("pyy", &c.pyy, &arr(&r["pyy"]), kw);
        assert_close(
            "pxy.re",
            &c.pxy.iter().map(|v| v.re).collect::<Vec<_>>(),
            &arr(&r["pxy_re"]),
            kw,
        );
        assert_close(
            "pxy.im",
            &c.pxy.iter().map(|v| v.im).collect::<Vec<_>>(),
            &arr(&r["pxy_im"]),
            kw,
        );
        // scipy.signal.coherence takes neither scaling, sides nor averaging: compare the
        // one-sided mean estimates.
        // Coherence is 0/0 in bins whose power is rounding noise only (DC after detrending
        // with a boxcar window): those bins are left out.
        if settings.onesided && settings.average == Average::Mean {
            let pxx = arr(&r["pxx"]);
            let floor = 1e-12 * pxx.iter().fold(0.0f64, |m, v| m.max(*v));
            let keep: Vec<usize> = (0..pxx.len()).filter(|&j| pxx[j] > floor).collect();
            let (coh, cxy) = (c.coherence(), arr(&r["cxy"]));
            let ours: Vec<f64> = keep.iter().map(|&j| coh[j]).collect();
            let theirs: Vec<f64> = keep.iter().map(|&j| cxy[j]).collect();
            assert_close("cxy", &ours, &theirs, kw);
        }
    }
}
