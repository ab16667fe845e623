#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // tests fail by panicking

use super::*;
use crate::spectral::Welch;
use crate::window::WindowKind;

fn gauss(n: usize, seed: u64) -> Vec<f64> {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| StandardNormal.sample(&mut rng)).collect()
}

/// White input x and y = x + noise of standard deviation `sigma`: H = 1 and, at every bin,
/// γ² = 1 / (1 + σ²), so (1 − γ²) / γ² = σ² and ε = σ / √(2 n_d) exactly.
fn pair(n: usize, sigma: f64, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let x = gauss(n, seed);
    let e = gauss(n, seed ^ 0x5eed_0000_0000_0001);
    let y = x.iter().zip(&e).map(|(a, b)| a + sigma * b).collect();
    (x, y)
}

fn target(max_error: f64, band: &str) -> Target {
    Target {
        max_error,
        min_coherence: 0.5,
        bands: vec![Band::parse(band).unwrap()],
    }
}

#[test]
fn the_random_error_is_bendat_and_piersols_formula() {
    // By hand: γ² = 0.9, n_d = 10: √0.1 / (√0.9 √20).
    let by_hand = 0.1f64.sqrt() / (0.9f64.sqrt() * 20f64.sqrt());
    assert!((random_error(0.9, 10.0) - by_hand).abs() < 1e-15);
    assert_eq!(random_error(1.0, 3.0), 0.0);
    assert!(random_error(0.0, 3.0).is_infinite() && random_error(0.5, 0.0).is_infinite());
    // The report's band uses the same ε: its half-width at 95 % is 1.96 ε |H|.
    let h = [crate::spectral::C64::new(2.0, 0.0)];
    let (lo, hi, _) = crate::frf::frf_band(&h, &[0.9], 20.0, 0.95).unwrap();
    assert!(
        ((hi[0] - lo[0]) / 4.0 - Z95 * by_hand).abs() < 1e-9,
        "{lo:?} {hi:?}"
    );
}

#[test]
fn a_band_is_the_rms_over_its_coherent_bins_and_needs_its_coherence() {
    let f = [4.0, 5.0, 6.0, 7.0, 8.0, 10.0];
    let g2 = [0.99, 0.9, 0.8, 0.3, f64::NAN, 0.99];
    let b = band_error(&f, &g2, 8.0, Band::parse("5-9").unwrap(), 0.5).unwrap();
    // Bins 5..8 Hz are in; 7 Hz (0.3) and 8 Hz (NaN, as 0) are not coherent.
    assert_eq!((b.bins, b.coherent_bins), (4, 2));
    assert!((b.mean_coherence - (0.9 + 0.8 + 0.3) / 4.0).abs() < 1e-12);
    let e2 = (random_error(0.9, 8.0).powi(2) + random_error(0.8, 8.0).powi(2)) / 2.0;
    assert!((b.error - e2.sqrt()).abs() < 1e-15);
    // Mean coherence 0.5 >= 0.5: at its limit; at 0.6 not.
    assert!(b.coherent(0.5) && !b.coherent(0.6));
    let none = band_error(&f, &[0.1; 6], 8.0, Band::parse("5-9").unwrap(), 0.5).unwrap();
    assert!(none.error.is_infinite() && !none.coherent(0.0));
    assert!(band_error(&f, &g2, 8.0, Band::parse("20-30").unwrap(), 0.5).is_err());
}

#[test]
fn the_segments_for_an_n_d_are_the_least_that_reach_it() {
    let w = WindowKind::Hann.make(256, false);
    for (step, nd) in [(128usize, 37.3f64), (128, 1.0), (64, 250.0), (256, 12.0)] {
        let brute = (1..100_000)
            .find(|&k| equivalent_dof(&w, step, k) / 2.0 >= nd)
            .unwrap();
        for guess in [1, brute / 2, brute, 3 * brute] {
            assert_eq!(
                segments_for(&w, step, nd, guess, 1 << 30),
                brute,
                "{step} {nd} {guess}"
            );
        }
    }
}

#[test]
fn the_tolerances_give_the_target_and_its_bands() {
    let t = Tolerances::parse("[tolerances]\nband_hz = \"5-9\"\nmax_h1_random_error = 0.05\n").unwrap();
    let target = Target::of(&t).unwrap().unwrap();
    assert_eq!(target.bands, vec![Band::parse("5-9").unwrap()]);
    assert_eq!((target.max_error, target.min_coherence), (0.05, 0.5));
    let t = Tolerances::parse(
        "[tolerances]\nmax_h1_random_error = 0.02\nmin_coherence = 0.8\nrandom_error_bands_hz = [\"2-4\", \"5-9\"]\n",
    )
    .unwrap();
    let target = Target::of(&t).unwrap().unwrap();
    assert_eq!(target.bands.len(), 2);
    assert_eq!(target.min_coherence, 0.8);
    // Without the key: no target; a bad band or limit is refused by name.
    assert_eq!(Target::of(&Tolerances::default()).unwrap(), None);
    let e =
        Tolerances::parse("[tolerances]\nmax_h1_random_error = 0.05\nrandom_error_bands_hz = [\"9-5\"]\n")
            .unwrap_err();
    assert!(datasets::error_line(&e).contains("\"9-5\""), "{e}");
    let e = Tolerances::parse("[tolerances]\nmax_h1_random_error = -1\n").unwrap_err();
    assert!(datasets::error_line(&e).contains("max_h1_random_error"), "{e}");
}

/// The stated ε against the observed scatter of |H1| over many independent seeded runs:
/// the relative standard deviation of |H1| per bin, pooled over the bins of 20-200 Hz, is
/// the mean stated ε within 10 % (the Monte Carlo's own error is about 2 %; the formula is a
/// first-order one). Hann, half overlap: the overlap correction of n_d is in the stated ε.
#[test]
fn the_stated_random_error_is_the_observed_scatter_of_h1() {
    let (fs, nperseg, n, sigma, runs) = (1000.0, 128usize, 128 * 24, 0.6, 400u64);
    let welch = Welch::new(WelchSettings::new(fs, nperseg)).unwrap();
    let w = welch.window().to_vec();
    let bins: Vec<usize> = welch
        .frequencies()
        .iter()
        .enumerate()
        .filter(|(_, f)| (20.0..=200.0).contains(*f))
        .map(|(i, _)| i)
        .collect();
    let (mut sum, mut sum2) = (vec![0.0; bins.len()], vec![0.0; bins.len()]);
    let mut stated = 0.0;
    for seed in 0..runs {
        let (x, y) = pair(n, sigma, 1000 + seed);
        let c = welch.cross(&x, &y).unwrap();
        let nd = equivalent_dof(&w, nperseg / 2, c.segments) / 2.0;
        let g2 = c.coherence();
        for (k, &j) in bins.iter().enumerate() {
            let h = c.pxy[j].norm() / c.pxx[j];
            sum[k] += h;
            sum2[k] += h * h;
            stated += random_error(g2[j], nd);
        }
    }
    let r = runs as f64;
    let observed = (bins
        .iter()
        .enumerate()
        .map(|(k, _)| {
            let mean = sum[k] / r;
            (sum2[k] / r - mean * mean) / (mean * mean)
        })
        .sum::<f64>()
        / bins.len() as f64)
        .sqrt();
    let stated = stated / (r * bins.len() as f64);
    // And the closed form with the true coherence: σ / √(2 n_d).
    let nd = equivalent_dof(&w, nperseg / 2, WelchSettings::new(fs, nperseg).segments(n)) / 2.0;
    let exact = sigma / (2.0 * nd).sqrt();
    assert!(
        (observed / stated - 1.0).abs() < 0.10,
        "observed {observed}, stated {stated}"
    );
    assert!(
        (stated / exact - 1.0).abs() < 0.10,
        "stated {stated}, exact {exact}"
    );
}

/// A stationary rig of known coherence (γ² = 0.86): the meter meets its target within a
/// few segments of when ε = σ / √(2 n_d) reaches it, and what it predicted after a tenth of
/// the run is within 15 % of the data it took (the band's 64 bins over 21 segments: the
/// prediction's own scatter is about 5 %).
#[test]
fn the_meter_meets_its_target_when_predicted() {
    let (fs, nperseg, sigma, max) = (1000.0, 256usize, 0.4f64, 0.02f64);
    let w = WindowKind::Hann.make(nperseg, false);
    let k_exact = segments_for(&w, nperseg / 2, (sigma / max).powi(2) / 2.0, 100, 1 << 30);
    let exact_s = ((k_exact - 1) * nperseg / 2 + nperseg) as f64 / fs;
    for seed in [7, 8, 9] {
        let mut m = Meter::new(WelchSettings::new(fs, nperseg), target(max, "50-300")).unwrap();
        let (x, y) = pair(2 * k_exact * nperseg, sigma, seed);
        let mut early = None;
        for (a, b) in x.chunks(97).zip(y.chunks(97)) {
            if m.feed(a, b).unwrap() {
                let s = m.status().unwrap();
                if early.is_none() && s.segments >= k_exact / 10 {
                    early = s.needed_s;
                }
                if s.met {
                    break;
                }
            }
        }
        let met = m.met_at().expect("met").clone();
        assert!(
            (met.data_s / exact_s - 1.0).abs() < 0.1,
            "seed {seed}: met at {} s, exact {exact_s} s",
            met.data_s
        );
        let early = early.unwrap();
        assert!(
            (early / met.data_s - 1.0).abs() < 0.15,
            "seed {seed}: predicted {early} s, took {} s",
            met.data_s
        );
        assert!(met.bands[0].error.error <= max && met.remaining_s() == Some(0.0));
        assert!(m.prediction_after(1.0).is_some_and(|p| p.data_s >= 1.0));
        let line = met.line(m.target());
        assert!(
            line.contains("ε 50-300 Hz") && line.ends_with("| confident"),
            "{line}"
        );
    }
}

/// One segment's coherence is 1 and its ε 0: never "met" before [`MIN_SEGMENTS`].
#[test]
fn few_averages_are_never_confident() {
    let mut m = Meter::new(WelchSettings::new(1000.0, 64), target(0.5, "50-300")).unwrap();
    let (x, y) = pair(64 * 40, 0.1, 3);
    for (a, b) in x.chunks(32).zip(y.chunks(32)) {
        if m.feed(a, b).unwrap() {
            let s = m.status().unwrap();
            assert_eq!(s.met, s.segments >= MIN_SEGMENTS, "{s:?}");
            assert!(s.needed_s.unwrap() >= (15 * 32 + 64) as f64 / 1000.0 - 1e-12);
        }
    }
    // An exponential average is refused: the meter is the report's linear mean.
    let exp = WelchSettings {
        average: crate::spectral::Average::Exponential { tau_s: 1.0 },
        ..WelchSettings::new(1000.0, 64)
    };
    assert!(Meter::new(exp, target(0.05, "50-300")).is_err());
    // Non-finite samples are refused, and nothing is taken.
    assert!(m.feed(&[f64::NAN], &[0.0]).is_err());
}
