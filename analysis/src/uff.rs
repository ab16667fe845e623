//! Universal File Format dataset 58 ("Function at Nodal DOF", I-DEAS/SDRC), ASCII form:
//! spectra and transmission functions as the records modal software imports. Pure: records in,
//! text out; the caller writes the file ([`crate::recording::write_text`]).
//!
//! Each record is the 11 header records of the spec and the data lines:
//!
//! - records 1-5, ID lines (80A1, never blank: `NONE`): the function's description, the run
//!   (file name), the run's start `DD-MMM-YY HH:MM:SS`, the settings, the tool;
//! - record 6 `2(I5,I10),2(1X,10A1,I10,I4)`: function type ([`FunctionType`]), function id,
//!   version, load case 0 (single-point excitation), response and reference entity (`NONE`),
//!   node and direction ([`Dof`]);
//! - record 7 `3I10,3E13.5`: ordinate type (4 real double, 6 complex double), the number of
//!   values, spacing 1 (even), abscissa start and increment, z value 0;
//! - records 8-11 `I10,3I5,2(1X,20A1)`: abscissa, ordinate (numerator), ordinate denominator
//!   and z-axis data characteristics ([`Axis`]): specific data type, the length, force and
//!   temperature unit exponents, axis label, units label;
//! - the values, even spacing so no abscissa: `4E20.12` (four reals, or two complex pairs
//!   re, im, per line), then `    -1`.
//!
//! The E formats are written with the scale factor 1P (`d.dddddE+ee`, the form C's `%e`
//! and pyuff write): the same field widths, one significant digit more than bare `E`, and
//! every Fortran `E13.5`/`E20.12` read takes it. Record 7's increment has six significant
//! digits: a Δf that needs more (1000 Hz / 4096) is rebuilt by a reader as `k·Δf` within
//! 5e-6 relative; the values have 13 digits.

use crate::spectral::C64;

/// Record 6, field 1: what the function is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FunctionType {
    /// 2: auto spectrum, a power spectrum [unit²] (`--spectrum`).
    AutoSpectrum,
    /// 4: frequency response function, H1 = Pxy / Pxx. Modal software curve-fits type 4;
    /// 5 (transmissibility) is what H1 of angle against angle also is, but fewer tools take it.
    Frf,
    /// 6: ordinary coherence.
    Coherence,
    /// 9: power spectral density [unit²/Hz].
    Psd,
}

impl FunctionType {
    pub fn code(self) -> i32 {
        match self {
            FunctionType::AutoSpectrum => 2,
            FunctionType::Frf => 4,
            FunctionType::Coherence => 6,
            FunctionType::Psd => 9,
        }
    }
}

/// A node and direction (record 6). Our mapping: a field's node is its 1-based position in
/// the channel's layout (`/rig/samples`: base_angle_rad node 1, frame_angle_rad node 2, ...);
/// the direction is +RX (4) for an angle or a torque (about the rig's axis; +RY, 5, for the
/// inner axis of a two-axis rig, fields `*_inner_*`), 0 (scalar) for anything else
/// ([`direction_of`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dof {
    pub node: u32,
    pub direction: i32,
}

/// The direction code of field `name` with SI unit `unit`: see [`Dof`].
pub fn direction_of(name: &str, unit: &str) -> i32 {
    let rotational = matches!(unit, "rad" | "N m" | "N*m" | "N.m" | "Nm");
    match (rotational, name.contains("_inner_")) {
        (true, true) => 5,
        (true, false) => 4,
        (false, _) => 0,
    }
}

/// Records 8-11: one axis's data characteristics.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Axis {
    /// 0 unknown (unused), 1 general, 8 displacement, 13 excitation force, 15 pressure,
    /// 18 frequency.
    pub specific: i32,
    /// Exponents of length, force and temperature in the axis's unit.
    pub length_exp: i32,
    pub force_exp: i32,
    pub temp_exp: i32,
    /// At most 20 characters (longer is cut).
    pub label: String,
    pub units: String,
}

impl Axis {
    /// Record 10 or 11 when not used.
    pub fn unused() -> Self {
        Self {
            specific: 0,
            length_exp: 0,
            force_exp: 0,
            temp_exp: 0,
            label: "NONE".into(),
            units: "NONE".into(),
        }
    }

    /// The abscissa: frequency [Hz].
    pub fn frequency() -> Self {
        Self {
            specific: 18,
            label: "Frequency".into(),
            units: "Hz".into(),
            ..Self::unused()
        }
    }

    /// A dimensionless ratio (coherence).
    pub fn ratio(label: &str) -> Self {
        Self {
            specific: 1,
            label: label.into(),
            ..Self::unused()
        }
    }

    /// Field `name` of SI unit `unit`, raised to `power` (2 for a spectrum); `per_hz` adds
    /// `/Hz` to the units label (the exponents have no time: UFF's table is length, force and
    /// temperature). An angle is a rotational displacement: type 8, no length exponent (rad
    /// is dimensionless); a torque is type 13 with length 1, force 1; a pressure type 15
    /// with length -2, force 1; other units general (1) with no exponents.
    pub fn quantity(name: &str, unit: &str, power: i32, per_hz: bool) -> Self {
        let (specific, l, f) = match unit {
            "rad" => (8, 0, 0),
            "N m" | "N*m" | "N.m" | "Nm" => (13, 1, 1),
            "N" => (13, 0, 1),
            "Pa" => (15, -2, 1),
            "m" => (8, 1, 0),
            _ => (1, 0, 0),
        };
        let base = if unit.is_empty() { "1" } else { unit };
        let squared = match power {
            1 => base.to_owned(),
            p if base.contains(' ') => format!("({base})^{p}"),
            p => format!("{base}^{p}"),
        };
        Self {
            specific,
            length_exp: l * power,
            force_exp: f * power,
            temp_exp: 0,
            label: name.into(),
            units: if per_hz { format!("{squared}/Hz") } else { squared },
        }
    }
}

/// The values of a record.
#[derive(Debug, Clone, PartialEq)]
pub enum Ordinate {
    /// Ordinate type 4.
    Real(Vec<f64>),
    /// Ordinate type 6.
    Complex(Vec<C64>),
}

impl Ordinate {
    fn len(&self) -> usize {
        match self {
            Ordinate::Real(v) => v.len(),
            Ordinate::Complex(v) => v.len(),
        }
    }
}

/// One dataset-58 record, evenly spaced in frequency.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// ID lines 1-5 (each cut to 80 characters; empty is written `NONE`).
    pub id: [String; 5],
    pub function: FunctionType,
    /// Record 6 field 2: the function's number in the file.
    pub function_id: u32,
    pub response: Dof,
    pub reference: Dof,
    /// The first frequency and the spacing [Hz].
    pub f0_hz: f64,
    pub df_hz: f64,
    /// Record 9, the ordinate (numerator).
    pub ordinate: Axis,
    /// Record 10 ([`Axis::unused`] unless a ratio such as an FRF).
    pub denominator: Axis,
    pub data: Ordinate,
}

/// The records as one UFF text: each `    -1`, `    58`, the header and data, `    -1`.
pub fn write(records: &[Record]) -> String {
    let mut out = String::new();
    for r in records {
        record(&mut out, r);
    }
    out
}

fn record(out: &mut String, r: &Record) {
    use std::fmt::Write as _;
    // Writing to a String cannot fail: the results are ignored.
    out.push_str("    -1\n    58\n");
    for id in &r.id {
        let _ = writeln!(out, "{}", text(id, 80));
    }
    let _ = writeln!(
        out,
        "{:>5}{:>10}{:>5}{:>10} {:<10}{:>10}{:>4} {:<10}{:>10}{:>4}",
        r.function.code(),
        r.function_id,
        1,
        0,
        "NONE",
        r.response.node,
        r.response.direction,
        "NONE",
        r.reference.node,
        r.reference.direction
    );
    let kind = match r.data {
        Ordinate::Real(_) => 4,
        Ordinate::Complex(_) => 6,
    };
    let _ = writeln!(
        out,
        "{kind:>10}{:>10}{:>10}{}{}{}",
        r.data.len(),
        1,
        e13(r.f0_hz),
        e13(r.df_hz),
        e13(0.0)
    );
    for axis in [&Axis::frequency(), &r.ordinate, &r.denominator, &Axis::unused()] {
        let _ = writeln!(
            out,
            "{:>10}{:>5}{:>5}{:>5} {:<20} {:<20}",
            axis.specific,
            axis.length_exp,
            axis.force_exp,
            axis.temp_exp,
            text(&axis.label, 20),
            text(&axis.units, 20)
        );
    }
    let values: Vec<f64> = match &r.data {
        Ordinate::Real(v) => v.clone(),
        Ordinate::Complex(v) => v.iter().flat_map(|c| [c.re, c.im]).collect(),
    };
    for line in values.chunks(4) {
        for v in line {
            out.push_str(&e20(*v));
        }
        out.push('\n');
    }
    out.push_str("    -1\n");
}

/// `s` on one line, at most `width` characters (ASCII; anything else `?`), `NONE` if empty.
fn text(s: &str, width: usize) -> String {
    let s: String = s
        .chars()
        .map(|c| if c.is_ascii_graphic() || c == ' ' { c } else { '?' })
        .take(width)
        .collect();
    if s.trim().is_empty() { "NONE".into() } else { s }
}

/// `v` as Fortran `1PE13.5`.
pub fn e13(v: f64) -> String {
    fortran_e(v, 13, 5)
}

/// `v` as Fortran `1PE20.12`.
pub fn e20(v: f64) -> String {
    fortran_e(v, 20, 12)
}

/// `v` in `1PEw.d` (`-d.dddE+ee`, right-aligned in `w`); an exponent of three digits takes
/// one digit of the mantissa, so the field stays `w` wide and reads back in every reader;
/// not finite: `NaN`, `Inf`, `-Inf`.
fn fortran_e(v: f64, w: usize, d: usize) -> String {
    if !v.is_finite() {
        let s = if v.is_nan() {
            "NaN"
        } else if v > 0.0 {
            "Inf"
        } else {
            "-Inf"
        };
        return format!("{s:>w$}");
    }
    let s = format!("{v:.d$e}");
    let (mantissa, exp) = s.split_once('e').unwrap_or((s.as_str(), "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let s = if exp.abs() >= 100 {
        let shorter = format!("{v:.prec$e}", prec = d - 1);
        let (m, e) = shorter.split_once('e').unwrap_or((shorter.as_str(), "0"));
        let e: i32 = e.parse().unwrap_or(0);
        format!("{m}E{}{:03}", if e < 0 { '-' } else { '+' }, e.abs())
    } else {
        format!("{mantissa}E{}{:02}", if exp < 0 { '-' } else { '+' }, exp.abs())
    };
    format!("{s:>w$}")
}

/// `DD-MMM-YY HH:MM:SS` (ID line 3's form) of RFC 3339 UTC text such as
/// `2026-01-01T00:00:00Z`; `None` if it is not that.
pub fn id_date(rfc3339: &str) -> Option<String> {
    const MONTHS: [&str; 12] = [
        "Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec",
    ];
    let (y, m, d) = (rfc3339.get(0..4)?, rfc3339.get(5..7)?, rfc3339.get(8..10)?);
    let time = rfc3339.get(11..19)?;
    let month = MONTHS.get(m.parse::<usize>().ok()?.checked_sub(1)?)?;
    let ok = rfc3339.get(4..5) == Some("-") && rfc3339.get(10..11) == Some("T");
    (ok && d.parse::<u8>().is_ok()).then(|| format!("{d}-{month}-{} {time}", &y[2..]))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn fortran_formats_keep_their_widths_and_values() {
        assert_eq!(e20(1.0), "  1.000000000000E+00");
        assert_eq!(e20(-0.244140625), " -2.441406250000E-01");
        assert_eq!(e20(0.0), "  0.000000000000E+00");
        assert_eq!(e20(-1.5e-300), " -1.50000000000E-300");
        assert_eq!(e20(f64::NAN), "                 NaN");
        assert_eq!(e13(0.244140625), "  2.44141E-01");
        assert_eq!(e13(1000.0), "  1.00000E+03");
        for v in [1.0, -3.25e-7, 6.02e23, -1.5e-300, 1.7e308] {
            let s = e20(v);
            assert_eq!(s.len(), 20, "{s}");
            let back: f64 = s.trim().parse().unwrap();
            assert!((back - v).abs() <= 5e-12 * v.abs(), "{s} {v}");
        }
    }

    #[test]
    fn id_date_is_dd_mmm_yy() {
        assert_eq!(
            id_date("2026-01-01T00:00:00Z").as_deref(),
            Some("01-Jan-26 00:00:00")
        );
        assert_eq!(
            id_date("2026-12-17T12:04:05.5Z").as_deref(),
            Some("17-Dec-26 12:04:05")
        );
        assert_eq!(id_date(""), None);
        assert_eq!(id_date("2026-13-01T00:00:00Z"), None);
    }

    #[test]
    fn a_record_has_the_spec_layout() {
        let r = Record {
            id: [
                "H1".into(),
                String::new(),
                "x".repeat(100),
                "a".into(),
                "b".into(),
            ],
            function: FunctionType::Frf,
            function_id: 1,
            response: Dof {
                node: 2,
                direction: 4,
            },
            reference: Dof {
                node: 1,
                direction: 4,
            },
            f0_hz: 0.0,
            df_hz: 2.0,
            ordinate: Axis::quantity("frame_angle_rad", "rad", 1, false),
            denominator: Axis::quantity("base_angle_rad", "rad", 1, false),
            data: Ordinate::Complex(vec![C64::new(1.0, -2.0); 3]),
        };
        let t = write(&[r]);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines[0], "    -1");
        assert_eq!(lines[1], "    58");
        assert_eq!(lines[3], "NONE");
        assert_eq!(lines[4].len(), 80);
        assert_eq!(
            lines[7],
            "    4         1    1         0 NONE               2   4 NONE               1   4"
        );
        assert_eq!(
            lines[8],
            "         6         3         1  0.00000E+00  2.00000E+00  0.00000E+00"
        );
        assert_eq!(
            lines[9].trim_end(),
            "        18    0    0    0 Frequency            Hz"
        );
        assert_eq!(
            lines[10].trim_end(),
            "         8    0    0    0 frame_angle_rad      rad"
        );
        // 3 complex values: 6 numbers, four to a line.
        assert_eq!(lines.len(), 13 + 2 + 1);
        assert_eq!(lines[13].len(), 80);
        assert_eq!(lines[14].len(), 40);
        assert_eq!(lines[15], "    -1");
    }

    #[test]
    fn units_of_a_spectrum_are_squared() {
        let a = Axis::quantity("p1_pa", "Pa", 2, true);
        assert_eq!((a.specific, a.length_exp, a.force_exp), (15, -4, 2));
        assert_eq!(a.units, "Pa^2/Hz");
        let t = Axis::quantity("motor_torque_n_m", "N m", 2, false);
        assert_eq!((t.specific, t.length_exp, t.force_exp), (13, 2, 2));
        assert_eq!(t.units, "(N m)^2");
        assert_eq!(direction_of("base_angle_inner_rad", "rad"), 5);
        assert_eq!(direction_of("p1_pa", "Pa"), 0);
    }
}
