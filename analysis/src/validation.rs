//! Measured against simulated: the fit metrics of one transmission, and the tolerance checks
//! they are judged by. Slices in, a [`Comparison`] out; its text, JSON and one-row table are
//! what `analyze metrics` and `analyze report` print and write.

use crate::error::Result;
use crate::frf::Frf;
use crate::metrics::{self, Band, Check, Tolerances};
use crate::spectral::{CrossSpectra, Welch};

/// Coherence below which a bin is left out of the FRF error when the tolerances give none.
pub const DEFAULT_MIN_COHERENCE: f64 = 0.5;

/// The measured transmission against the simulated one.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// NRMSE fit of the simulated output to the measured one, whole record [%].
    pub fit_percent: f64,
    /// rms(output) / rms(input), measured and simulated.
    pub rms_attenuation_measured: f64,
    pub rms_attenuation_simulated: f64,
    /// Coherence-weighted relative FRF error over the band, and the bins it used.
    pub frf_error: f64,
    pub frf_error_bins: usize,
    /// The coherence threshold of the FRF error.
    pub min_coherence: f64,
    pub band: Band,
    /// Mean and max |H1| in the band, measured and simulated.
    pub band_mean_h1_measured: f64,
    pub band_max_h1_measured: f64,
    pub band_mean_h1_simulated: f64,
    pub band_max_h1_simulated: f64,
    /// Largest |output|, measured and simulated.
    pub peak_measured: f64,
    pub peak_simulated: f64,
    /// The tolerances given, as checks (none given: none).
    pub checks: Vec<Check>,
    /// The simulated transmission (input -> simulated output), on the measured one's bins.
    pub simulated: Frf,
}

/// Compares the simulated output `simulated_output` with the measured transmission
/// `input -> output` (whose FRF is `measured`, estimated with `welch`), and turns the
/// tolerances into checks.
pub fn compare(
    input: &[f64],
    output: &[f64],
    simulated_output: &[f64],
    welch: &Welch,
    measured: &Frf,
    tol: &Tolerances,
) -> Result<Comparison> {
    let peak = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let whole = WholeRecord {
        simulated_cross: welch.cross(input, simulated_output),
        fit_percent: metrics::nrmse_fit_percent(output, simulated_output),
        rms_attenuation_measured: metrics::rms_attenuation(input, output),
        rms_attenuation_simulated: metrics::rms_attenuation(input, simulated_output),
        peak_measured: peak(output),
        peak_simulated: peak(simulated_output),
    };
    compare_whole(whole, welch.window(), measured, tol)
}

/// [`compare`] over the clean pieces of `gate` only: the simulated cross spectra gated as the
/// measured ones, and the time-domain metrics (fit %, RMS attenuation, peaks) over the samples
/// of the clean pieces, taken together (a fault's stretch is neither measured nor compared).
/// A gate of one piece, the whole record, gives [`compare`]'s values bit for bit.
pub fn compare_gated(
    input: &[f64],
    output: &[f64],
    simulated_output: &[f64],
    welch: &Welch,
    measured: &Frf,
    tol: &Tolerances,
    gate: &crate::gate::Gate,
) -> Result<Comparison> {
    let n = input.len();
    if gate.pieces.len() == 1 && gate.pieces[0] == (0..n) {
        let whole = WholeRecord {
            simulated_cross: welch.cross_gated(input, simulated_output, gate).map(|r| r.0),
            ..whole_of(input, output, simulated_output)
        };
        return compare_whole(whole, welch.window(), measured, tol);
    }
    let clean = |v: &[f64]| -> Vec<f64> {
        gate.pieces
            .iter()
            .filter(|p| p.end <= v.len())
            .flat_map(|p| v[p.clone()].iter().copied())
            .collect()
    };
    let (x, y, ys) = (clean(input), clean(output), clean(simulated_output));
    let whole = WholeRecord {
        simulated_cross: welch.cross_gated(input, simulated_output, gate).map(|r| r.0),
        ..whole_of(&x, &y, &ys)
    };
    compare_whole(whole, welch.window(), measured, tol)
}

/// The time-domain values of [`compare`], with no simulated cross spectrum (set it after).
fn whole_of(input: &[f64], output: &[f64], simulated_output: &[f64]) -> WholeRecord {
    let peak = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    WholeRecord {
        simulated_cross: Err(crate::AnalysisError::TooFewSamples { got: 0, nperseg: 0 }),
        fit_percent: metrics::nrmse_fit_percent(output, simulated_output),
        rms_attenuation_measured: metrics::rms_attenuation(input, output),
        rms_attenuation_simulated: metrics::rms_attenuation(input, simulated_output),
        peak_measured: peak(output),
        peak_simulated: peak(simulated_output),
    }
}

/// What [`compare`] computes over the whole record, however it was computed (from slices, or
/// streamed through a long recording), each with its error.
#[derive(Debug)]
pub struct WholeRecord {
    /// Input against the simulated output.
    pub simulated_cross: Result<CrossSpectra>,
    pub fit_percent: Result<f64>,
    pub rms_attenuation_measured: Result<f64>,
    pub rms_attenuation_simulated: Result<f64>,
    /// Largest |output|, measured and simulated.
    pub peak_measured: f64,
    pub peak_simulated: f64,
}

/// [`compare`] from the whole-record values (`window` the Welch estimator's), its errors in
/// the same order.
pub fn compare_whole(w: WholeRecord, window: &[f64], measured: &Frf, tol: &Tolerances) -> Result<Comparison> {
    let band = tol.band()?;
    let simulated = Frf::from_cross(&w.simulated_cross?, window);
    let min_coherence = tol.min_coherence.unwrap_or(DEFAULT_MIN_COHERENCE);
    let fit_percent = w.fit_percent?;
    let rms_attenuation_measured = w.rms_attenuation_measured?;
    let rms_attenuation_simulated = w.rms_attenuation_simulated?;
    let (frf_error, frf_error_bins) = metrics::weighted_frf_error(
        &measured.f_hz,
        &measured.h1,
        &simulated.h1,
        &measured.coherence,
        band,
        min_coherence,
    )?;
    let (band_mean_h1_measured, band_max_h1_measured, _) =
        metrics::band_transmissibility(&measured.f_hz, &measured.h1, band)?;
    let (band_mean_h1_simulated, band_max_h1_simulated, _) =
        metrics::band_transmissibility(&simulated.f_hz, &simulated.h1, band)?;
    let mut checks = Vec::new();
    if let Some(l) = tol.max_band_transmissibility {
        checks.push(Check::at_most("max |H1| in band", band_max_h1_measured, l));
    }
    if let Some(l) = tol.max_mean_band_transmissibility {
        checks.push(Check::at_most("mean |H1| in band", band_mean_h1_measured, l));
    }
    if let Some(l) = tol.min_fit_percent {
        checks.push(Check::at_least("fit [%]", fit_percent, l));
    }
    if let Some(l) = tol.max_frf_error {
        checks.push(Check::at_most("coherence-weighted FRF error", frf_error, l));
    }
    checks.extend(random_error_checks(measured, tol)?);
    Ok(Comparison {
        fit_percent,
        rms_attenuation_measured,
        rms_attenuation_simulated,
        frf_error,
        frf_error_bins,
        min_coherence,
        band,
        band_mean_h1_measured,
        band_max_h1_measured,
        band_mean_h1_simulated,
        band_max_h1_simulated,
        peak_measured: w.peak_measured,
        peak_simulated: w.peak_simulated,
        checks,
        simulated,
    })
}

/// The checks of `max_h1_random_error` on the measured FRF, per band: the band's mean
/// coherence against `min_coherence`, and its random error of |H1| against the limit, with
/// the report's own n_d (`edof / 2`): what the confidence meter of `acquire` waits for.
pub fn random_error_checks(measured: &Frf, tol: &Tolerances) -> Result<Vec<Check>> {
    let Some(target) = crate::confidence::Target::of(tol)? else {
        return Ok(Vec::new());
    };
    let mut checks = Vec::new();
    for &band in &target.bands {
        let e = crate::confidence::band_error(
            &measured.f_hz,
            &measured.coherence,
            measured.edof / 2.0,
            band,
            target.min_coherence,
        )?;
        let name = format!("{}-{} Hz", band.lo_hz, band.hi_hz);
        checks.push(Check::at_least(
            &format!("mean coherence {name}"),
            e.mean_coherence,
            target.min_coherence,
        ));
        checks.push(Check::at_most(
            &format!("|H1| random error {name}"),
            e.error,
            target.max_error,
        ));
    }
    Ok(checks)
}

impl Comparison {
    /// Every check passed (true when there are none).
    pub fn pass(&self) -> bool {
        self.checks.iter().all(|c| c.pass)
    }

    /// The metrics and the verdicts as text, `output`/`input` naming the fields.
    pub fn text(&self, input: &str, output: &str) -> String {
        let mut t = format!(
            "fit (NRMSE, whole record, replay's initial condition)  {:.2} %\n",
            self.fit_percent
        );
        t += &format!(
            "RMS attenuation {output}/{input}: measured {:.5}, simulated {:.5}\n",
            self.rms_attenuation_measured, self.rms_attenuation_simulated
        );
        t += &format!(
            "band {}-{} Hz: |H1| measured mean {:.5} max {:.5}; simulated mean {:.5} max {:.5}\n",
            self.band.lo_hz,
            self.band.hi_hz,
            self.band_mean_h1_measured,
            self.band_max_h1_measured,
            self.band_mean_h1_simulated,
            self.band_max_h1_simulated
        );
        t += &format!(
            "FRF error weighted by coherence ({} bins with coherence >= {}): {:.4}\n",
            self.frf_error_bins, self.min_coherence, self.frf_error
        );
        for ch in &self.checks {
            t += &format!(
                "{} {:<32} {:.5} {} {}\n",
                if ch.pass { "PASS" } else { "FAIL" },
                ch.name,
                ch.value,
                ch.relation,
                ch.limit
            );
        }
        t
    }

    /// The metrics, the checks and the verdict as one JSON object.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "fit_percent": self.fit_percent,
            "rms_attenuation_measured": self.rms_attenuation_measured,
            "rms_attenuation_simulated": self.rms_attenuation_simulated,
            "frf_error": self.frf_error,
            "frf_error_bins": self.frf_error_bins,
            "min_coherence": self.min_coherence,
            "band": self.band,
            "band_mean_h1_measured": self.band_mean_h1_measured,
            "band_max_h1_measured": self.band_max_h1_measured,
            "band_mean_h1_simulated": self.band_mean_h1_simulated,
            "band_max_h1_simulated": self.band_max_h1_simulated,
            "peak_measured": self.peak_measured,
            "peak_simulated": self.peak_simulated,
            "checks": self.checks,
            "pass": self.pass(),
        })
    }

    /// The metrics as a one-row table: (column, value), the verdict as 1 or 0.
    pub fn table(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("fit_percent", self.fit_percent),
            ("rms_attenuation_measured", self.rms_attenuation_measured),
            ("rms_attenuation_simulated", self.rms_attenuation_simulated),
            ("peak_measured", self.peak_measured),
            ("peak_simulated", self.peak_simulated),
            ("frf_error", self.frf_error),
            ("frf_error_bins", self.frf_error_bins as f64),
            ("band_lo_hz", self.band.lo_hz),
            ("band_hi_hz", self.band.hi_hz),
            ("band_mean_h1_measured", self.band_mean_h1_measured),
            ("band_max_h1_measured", self.band_max_h1_measured),
            ("band_mean_h1_simulated", self.band_mean_h1_simulated),
            ("band_max_h1_simulated", self.band_max_h1_simulated),
            ("pass", if self.pass() { 1.0 } else { 0.0 }),
        ]
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::spectral::WelchSettings;

    /// White input, output a two-tap filter of it; the "simulation" the same filter scaled.
    fn signals(scale: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        // A deterministic, broadband input (no rand in the library's dev-dependencies here).
        let x: Vec<f64> = (0..16_384u64)
            .map(|i| {
                let h = i.wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(17);
                (h % 10_007) as f64 / 10_007.0 - 0.5
            })
            .collect();
        let y: Vec<f64> = (0..x.len())
            .map(|i| 0.5 * x[i] + if i > 0 { 0.3 * x[i - 1] } else { 0.0 })
            .collect();
        let s = y.iter().map(|v| v * scale).collect();
        (x, y, s)
    }

    fn run(scale: f64, tol: &Tolerances) -> Comparison {
        let (x, y, s) = signals(scale);
        let welch = Welch::new(WelchSettings::new(100.0, 256)).unwrap();
        let meas = Frf::from_cross(&welch.cross(&x, &y).unwrap(), welch.window());
        compare(&x, &y, &s, &welch, &meas, tol).unwrap()
    }

    #[test]
    fn the_measurement_against_itself_fits_exactly_and_passes() {
        let tol = Tolerances::parse(
            "[tolerances]\nmin_fit_percent = 99.0\nmax_frf_error = 1e-6\nmax_band_transmissibility = 0.9\n",
        )
        .unwrap();
        let c = run(1.0, &tol);
        assert!((c.fit_percent - 100.0).abs() < 1e-9, "{c:?}");
        assert!(c.frf_error < 1e-9 && c.frf_error_bins > 0, "{c:?}");
        assert_eq!(c.rms_attenuation_measured, c.rms_attenuation_simulated);
        assert_eq!((c.band.lo_hz, c.band.hi_hz), (5.0, 9.0));
        assert_eq!(c.min_coherence, DEFAULT_MIN_COHERENCE);
        let names: Vec<&str> = c.checks.iter().map(|k| k.name.as_str()).collect();
        assert_eq!(
            names,
            ["max |H1| in band", "fit [%]", "coherence-weighted FRF error"]
        );
        assert!(c.pass());
        assert_eq!(c.json()["pass"], true);
        assert_eq!(c.table().last(), Some(&("pass", 1.0)));
        let text = c.text("x", "y");
        assert!(
            text.contains("RMS attenuation y/x") && text.contains("PASS fit [%]"),
            "{text}"
        );
    }

    #[test]
    fn each_tolerance_becomes_one_check_and_a_miss_fails() {
        // The simulation 20 % too strong: |H| error 0.2, fit 80 %.
        let tol = Tolerances::parse(
            "[tolerances]\nband_hz = \"10-20\"\nmax_mean_band_transmissibility = 10.0\nmin_fit_percent = 90.0\nmax_frf_error = 0.25\nmin_coherence = 0.9\n",
        )
        .unwrap();
        let c = run(1.2, &tol);
        assert!((c.fit_percent - 80.0).abs() < 0.5, "{c:?}");
        assert!((c.frf_error - 0.2 / 1.2).abs() < 1e-6, "{c:?}");
        assert_eq!(c.min_coherence, 0.9);
        assert!((c.peak_simulated / c.peak_measured - 1.2).abs() < 1e-12);
        let verdicts: Vec<(&str, &str, bool)> = c
            .checks
            .iter()
            .map(|k| (k.name.as_str(), k.relation, k.pass))
            .collect();
        assert_eq!(
            verdicts,
            [
                ("mean |H1| in band", "<=", true),
                ("fit [%]", ">=", false),
                ("coherence-weighted FRF error", "<=", true),
            ]
        );
        assert!(!c.pass());
        assert_eq!(c.json()["pass"], false);
        assert_eq!(c.table().last(), Some(&("pass", 0.0)));
        assert!(c.text("x", "y").contains("FAIL fit [%]"));
        // no tolerances, no checks: nothing fails
        let none = run(1.2, &Tolerances::default());
        assert!(none.checks.is_empty() && none.pass());
    }

    #[test]
    fn the_random_error_check_is_the_rms_of_the_reports_own_band() {
        // Output noise so the coherence is below 1: y = filter(x) + noise.
        let (x, y, _) = signals(1.0);
        let y: Vec<f64> = y
            .iter()
            .enumerate()
            .map(|(i, v)| {
                v + 0.05
                    * (((i as u64).wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40) as f64 / 16_777_216.0 - 0.5)
            })
            .collect();
        let welch = Welch::new(WelchSettings::new(100.0, 256)).unwrap();
        let meas = Frf::from_cross(&welch.cross(&x, &y).unwrap(), welch.window());
        let tol =
            Tolerances::parse("[tolerances]\nband_hz = \"10-20\"\nmax_h1_random_error = 0.01\n").unwrap();
        let c = compare(&x, &y, &y, &welch, &meas, &tol).unwrap();
        let names: Vec<&str> = c.checks.iter().map(|k| k.name.as_str()).collect();
        assert_eq!(names, ["mean coherence 10-20 Hz", "|H1| random error 10-20 Hz"]);
        // Independently: ε per bin from the report's 68.27 % band (half-width ε |H1|), RMS.
        let (lo, hi, _) =
            crate::frf::frf_band(&meas.h1, &meas.coherence, meas.edof, 0.682_689_492_137).unwrap();
        let eps: Vec<f64> = (0..meas.f_hz.len())
            .filter(|&j| (10.0..=20.0).contains(&meas.f_hz[j]) && meas.coherence[j] >= 0.5)
            .map(|j| (hi[j] - lo[j]) / (2.0 * meas.h1[j].norm()))
            .collect();
        let rms = (eps.iter().map(|e| e * e).sum::<f64>() / eps.len() as f64).sqrt();
        assert!(
            (c.checks[1].value / rms - 1.0).abs() < 1e-6,
            "{} vs {rms}",
            c.checks[1].value
        );
        assert_eq!(c.checks[1].pass, c.checks[1].value <= 0.01);
        assert!(c.checks[0].pass && c.checks[0].value < 1.0);
    }
}
