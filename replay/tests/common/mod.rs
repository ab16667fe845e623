//! Helpers for the reference-number tests: tolerances from the printed digits, sine fits.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod platform;

/// Half a unit in the last digit of a printed reference number ("0.01283" -> 5e-6).
pub fn half_ulp_of(text: &str) -> f64 {
    let (mantissa, exp) = match text.split_once(['e', 'E']) {
        Some((m, e)) => (m, e.parse::<i32>().unwrap()),
        None => (text, 0),
    };
    let decimals = mantissa.split_once('.').map_or(0, |(_, d)| d.len()) as i32;
    0.5 * 10f64.powi(exp - decimals)
}

/// `value` equals the printed reference to its last digit (within half a unit, plus `slack`
/// units for values MODEL.md itself rounded from a simulation).
#[track_caller]
pub fn assert_digits(reference: &str, value: f64, slack: f64) {
    let r: f64 = reference.parse().unwrap();
    let tol = half_ulp_of(reference) * (1.0 + 2.0 * slack) * (1.0 + 1e-9);
    assert!(
        (value - r).abs() <= tol,
        "expected {reference} (+-{tol:e}), got {value}"
    );
}

/// The printed reference to its last digit, plus `rel` relative for the reference's own
/// rounding of inputs.
#[track_caller]
pub fn assert_digits_rel(reference: &str, value: f64, rel: f64) {
    let r: f64 = reference.parse().unwrap();
    let tol = half_ulp_of(reference) + rel * r.abs();
    assert!(
        (value - r).abs() <= tol,
        "expected {reference} (+-{tol:e}), got {value}"
    );
}

#[track_caller]
pub fn assert_rel(reference: f64, value: f64, rel: f64) {
    assert!(
        (value - reference).abs() <= rel * reference.abs(),
        "expected {reference} within {rel:e} relative, got {value} (rel err {:e})",
        ((value - reference) / reference).abs()
    );
}

/// Least-squares sine fit: (amplitude, phase) of a sin(wt) + b cos(wt), offset removed.
#[allow(unused_imports)] // used by model_b, not model_a
pub use replay::scenario::sine_fit;

pub fn deg(rad: f64) -> f64 {
    rad.to_degrees()
}
