//! Analytic answers: white noise of known variance has the right PSD level and its chi-square
//! band covers the truth at the stated rate; noise through a known filter gives that filter's
//! response with coherence 1; added output noise lowers the coherence by the predicted amount.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

use analysis::frf::{Frf, frf_band, psd_band};
use analysis::spectral::{C64, Welch, WelchSettings};

fn gauss(n: usize, seed: u64) -> Vec<f64> {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| StandardNormal.sample(&mut rng)).collect()
}

/// A resonant biquad (f0 = 20 Hz at fs = 500 Hz, zeta 0.1) and its exact response.
fn biquad() -> ([f64; 3], [f64; 2]) {
    let (fs, f0, zeta) = (500.0f64, 20.0f64, 0.1f64);
    let w0 = 2.0 * std::f64::consts::PI * f0;
    let c = w0 / (w0 / (2.0 * fs)).tan();
    let (n0, n1, n2) = (w0 * w0, 2.0 * w0 * w0, w0 * w0);
    let (d0, d1, d2) = (
        c * c + 2.0 * zeta * w0 * c + w0 * w0,
        2.0 * (w0 * w0 - c * c),
        c * c - 2.0 * zeta * w0 * c + w0 * w0,
    );
    ([n0 / d0, n1 / d0, n2 / d0], [d1 / d0, d2 / d0])
}

fn filter(b: &[f64; 3], a: &[f64; 2], x: &[f64]) -> Vec<f64> {
    let (mut s1, mut s2) = (0.0, 0.0);
    x.iter()
        .map(|&v| {
            let y = b[0] * v + s1;
            s1 = b[1] * v - a[0] * y + s2;
            s2 = b[2] * v - a[1] * y;
            y
        })
        .collect()
}

fn response(b: &[f64; 3], a: &[f64; 2], f: f64, fs: f64) -> C64 {
    let z1 = C64::from_polar(1.0, -2.0 * std::f64::consts::PI * f / fs);
    let z2 = z1 * z1;
    (b[0] + b[1] * z1 + b[2] * z2) / (1.0 + a[0] * z1 + a[1] * z2)
}

#[test]
fn white_noise_level_and_chi_square_coverage() {
    let fs = 500.0;
    let sigma = 0.3;
    let x: Vec<f64> = gauss(400_000, 5).iter().map(|v| sigma * v).collect();
    let w = Welch::new(WelchSettings::new(fs, 512)).unwrap();
    let c = w.cross(&x, &x).unwrap();
    let truth = sigma * sigma / (fs / 2.0);
    let mean = c.pxx[1..256].iter().sum::<f64>() / 255.0;
    assert!((mean / truth - 1.0).abs() < 0.01, "level {mean} vs {truth}");
    let frf = Frf::from_cross(&c, w.window());
    let (lo, hi) = psd_band(&c.pxx, frf.edof, 0.95).unwrap();
    let inside = (1..256).filter(|&j| lo[j] <= truth && truth <= hi[j]).count() as f64 / 255.0;
    assert!(
        (inside - 0.95).abs() < 0.04,
        "coverage {inside} (edof {})",
        frf.edof
    );
}

#[test]
fn known_filter_is_recovered_with_unit_coherence() {
    let fs = 500.0;
    let x = gauss(300_000, 7);
    let (b, a) = biquad();
    let y = filter(&b, &a, &x);
    // Segments long against the filter's memory (1/(zeta w0) = 80 ms against 4 s) and bins narrow
    // against its resonance (0.24 Hz against 2 zeta f0 = 4 Hz).
    let w = Welch::new(WelchSettings::new(fs, 2048)).unwrap();
    let frf = Frf::from_cross(&w.cross(&x, &y).unwrap(), w.window());
    for (j, f) in frf.f_hz.iter().enumerate() {
        if *f < 1.0 || *f > 200.0 {
            continue;
        }
        let h = response(&b, &a, *f, fs);
        let err = (frf.h1[j] - h).norm() / h.norm();
        // Without noise two errors remain. Everywhere, the filter's memory: input from before
        // each segment carried into it (tau/T = 2 % unwindowed, far less under the Hann taper:
        // below 1e-3 here). Within a few Hz of the 20 Hz resonance, also the resolution bias
        // (see below), up to about 1 %: hence the wider tolerance there.
        let tol = if (*f - 20.0).abs() > 8.0 { 3e-3 } else { 2e-2 };
        assert!(err < tol, "f {f}: H1 {} vs {h} ({err:e})", frf.h1[j]);
        // Not exactly 1: the filter's memory carries input from before each segment into it, and
        // near the resonance the window's bandwidth (B_e = 0.37 Hz against B_r = 4 Hz) smears
        // |H|: a resolution bias of order (B_e/B_r)^2, about 1 %.
        assert!(frf.coherence[j] > 0.99, "f {f}: coherence {}", frf.coherence[j]);
        if (*f - 20.0).abs() > 8.0 {
            assert!(
                frf.coherence[j] > 0.9995,
                "f {f}: coherence {} away from the resonance",
                frf.coherence[j]
            );
        }
        assert!((frf.h2[j] - h).norm() / h.norm() < tol);
    }
}

#[test]
fn output_noise_lowers_coherence_as_predicted_and_h1_stays_unbiased() {
    let fs = 500.0;
    let n = 600_000;
    let x = gauss(n, 9);
    let (b, a) = biquad();
    let clean = filter(&b, &a, &x);
    let sigma_n = 0.5;
    let y: Vec<f64> = clean
        .iter()
        .zip(gauss(n, 10))
        .map(|(c, e)| c + sigma_n * e)
        .collect();
    let w = Welch::new(WelchSettings::new(fs, 4096)).unwrap();
    let frf = Frf::from_cross(&w.cross(&x, &y).unwrap(), w.window());
    let (lo, hi, _) = frf_band(&frf.h1, &frf.coherence, frf.edof, 0.99).unwrap();
    let mut checked = 0;
    let mut inside = 0;
    let mut z_sum = 0.0;
    let mut z_small = 0;
    let mut moderate = 0;
    for (j, f) in frf.f_hz.iter().enumerate() {
        if *f < 2.0 || *f > 150.0 {
            continue;
        }
        let h = response(&b, &a, *f, fs);
        // white x (variance 1) and white n: gamma^2 = |H|^2 / (|H|^2 + sigma_n^2)
        let predicted = h.norm_sqr() / (h.norm_sqr() + sigma_n * sigma_n);
        // Bendat & Piersol 9.52: standard deviation sqrt(2) gamma (1 - gamma^2) / sqrt(n_d) and
        // bias (1 - gamma^2)^2 / n_d, valid for moderate coherence: bins with 0.2 < gamma^2 < 0.98.
        if (0.2..0.98).contains(&predicted) {
            let nd = frf.edof / 2.0;
            let sd = 2f64.sqrt() * predicted.sqrt() * (1.0 - predicted) / nd.sqrt();
            let z = (frf.coherence[j] - predicted - (1.0 - predicted).powi(2) / nd) / sd;
            z_sum += z;
            if z.abs() < 3.0 {
                z_small += 1;
            }
            moderate += 1;
        }
        // H1 is unbiased by output noise: the truth lies inside its 99 % band in about 99 % of
        // the bins.
        if lo[j] <= h.norm() && h.norm() <= hi[j] {
            inside += 1;
        }
        checked += 1;
    }
    assert!(checked > 1000);
    // The estimates scatter about the prediction as the random-error formula says.
    assert!(moderate > 100, "{moderate} bins of moderate coherence");
    let z_mean = z_sum / moderate as f64;
    assert!(
        z_mean.abs() < 0.2,
        "mean standardized coherence error {z_mean} over {moderate} bins"
    );
    assert!(
        z_small as f64 / moderate as f64 > 0.98,
        "{z_small} of {moderate} within 3 sigma"
    );
    let coverage = inside as f64 / checked as f64;
    assert!(
        coverage > 0.975,
        "99 % band covers the truth in {coverage} of the bins"
    );
}
