//! Helpers for the reference-number tests: tolerances from the printed digits, sine fits.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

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

/// Least-squares fit of a sin(wt) + b cos(wt) + c to samples; returns (amplitude, phase) of
/// a sin(wt) + b cos(wt) = A sin(wt + phase).
pub fn sine_fit(t: &[f64], y: &[f64], f_hz: f64) -> (f64, f64) {
    let w = 2.0 * std::f64::consts::PI * f_hz;
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut v = nalgebra::Vector3::<f64>::zeros();
    for (&t, &y) in t.iter().zip(y) {
        let row = nalgebra::Vector3::new((w * t).sin(), (w * t).cos(), 1.0);
        m += row * row.transpose();
        v += row * y;
    }
    let x = m.lu().solve(&v).unwrap();
    (x[0].hypot(x[1]), x[1].atan2(x[0]))
}

pub fn deg(rad: f64) -> f64 {
    rad.to_degrees()
}
