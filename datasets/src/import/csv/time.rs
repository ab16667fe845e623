//! The time column of a CSV/TSV source: its name, its unit, epoch times and ISO 8601 text.

use super::unquote;

/// A time value above this many seconds is a Unix epoch time (1973-03-03).
pub(super) const EPOCH_THRESHOLD_S: f64 = 1e8;

/// The unit of a time column: its factor to seconds, and whether the file states it (`[ms]`,
/// `(ms)`, a `_ms` suffix) or it is the default (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct TimeUnit {
    pub to_s: f64,
    pub stated: bool,
}

pub(super) fn is_time_name(name: &str) -> bool {
    matches!(
        bare_name(name).as_str(),
        "time"
            | "t"
            | "time_s"
            | "t_s"
            | "time_ms"
            | "t_ms"
            | "time_us"
            | "t_us"
            | "time_ns"
            | "t_ns"
            | "timestamp"
            | "time stamp"
            | "datetime"
            | "date/time"
            | "date_time"
            | "zeit"
            | "x_value"
            | "elapsed"
            | "elapsed time"
            | "relative time"
    )
}

/// The name without a `(unit)` at its end, lower case.
fn bare_name(name: &str) -> String {
    let n = name.trim();
    let n = match (n.rfind('('), n.ends_with(')')) {
        (Some(open), true) => n[..open].trim(),
        _ => n,
    };
    n.to_lowercase()
}

/// The time column's unit, from `unit` (`[unit]`), a `(unit)` or a `_ms`-like suffix of the
/// name, else seconds (not stated). `None`: a unit that is no time unit.
pub(super) fn time_unit(name: &str, unit: Option<&str>) -> Option<TimeUnit> {
    let lower = name.trim().to_lowercase();
    let from_parens = lower
        .strip_suffix(')')
        .and_then(|n| n.rsplit_once('('))
        .map(|(_, u)| u.trim().to_owned());
    let name = bare_name(name);
    let from_suffix = ["_s", "_ms", "_us", "_ns"]
        .into_iter()
        .find(|s| name.ends_with(s))
        .map(|s| s[1..].to_owned());
    let Some(unit) = unit.map(str::to_owned).or(from_parens).or(from_suffix) else {
        return Some(TimeUnit {
            to_s: 1.0,
            stated: false,
        });
    };
    let to_s = match unit.trim() {
        "s" | "sec" | "secs" | "seconds" => 1.0,
        "ms" => 1e-3,
        "us" | "µs" | "μs" => 1e-6,
        "ns" => 1e-9,
        "min" => 60.0,
        _ => return None,
    };
    Some(TimeUnit { to_s, stated: true })
}

/// The unit of an epoch time given with no unit, by its magnitude: up to 1e11 s (year 5138),
/// up to 1e14 ms, up to 1e17 µs, above that ns. `None` for a value that is no epoch time
/// (at most 1e8: seconds from the start of the recording).
pub(super) fn epoch_unit(value: f64) -> Option<f64> {
    match value {
        v if v.is_nan() || v <= EPOCH_THRESHOLD_S => None,
        v if v <= 1e11 => Some(1.0),
        v if v <= 1e14 => Some(1e-3),
        v if v <= 1e17 => Some(1e-6),
        _ => Some(1e-9),
    }
}

/// `seconds` since the epoch as ns, `None` if that is no i64 (before 1677 or after 2262).
pub(super) fn epoch_ns(seconds: f64) -> Option<i64> {
    let ns = (seconds * 1e9).round();
    // i64::MAX as f64 is 2^63, itself out of range.
    (ns.is_finite() && ns >= -(2f64.powi(63)) && ns < 2f64.powi(63)).then_some(ns as i64)
}

/// A number cell in plain decimal notation, exactly: `mantissa / 10^scale`. Epoch times lose
/// their fraction in f64 (ulp 0.24 µs at 1.7e9 s, 256 ns at 1.7e18 ns); differences of these
/// are exact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Decimal {
    mantissa: i128,
    scale: u32,
}

impl Decimal {
    /// `[-+]digits[(.|,)digits]`, at most 30 digits, 18 after the point; else `None`.
    pub fn parse(cell: &str) -> Option<Decimal> {
        let c = unquote(cell);
        let (neg, digits) = match c.strip_prefix('-') {
            Some(d) => (true, d),
            None => (false, c.strip_prefix('+').unwrap_or(c)),
        };
        let (whole, frac) = digits.split_once(['.', ',']).unwrap_or((digits, ""));
        let all_digits = |s: &str| s.bytes().all(|b| b.is_ascii_digit());
        if !all_digits(whole) || !all_digits(frac) || whole.len() + frac.len() > 30 || frac.len() > 18 {
            return None;
        }
        let mantissa: i128 = format!("{whole}{frac}").parse().ok()?;
        Some(Decimal {
            mantissa: if neg { -mantissa } else { mantissa },
            scale: u32::try_from(frac.len()).ok()?,
        })
    }

    /// `self - earlier`, in the cells' unit.
    pub fn minus(self, earlier: Decimal) -> Option<f64> {
        let scale = self.scale.max(earlier.scale);
        let a = self.mantissa.checked_mul(10i128.pow(scale - self.scale))?;
        let b = earlier.mantissa.checked_mul(10i128.pow(scale - earlier.scale))?;
        Some(a.checked_sub(b)? as f64 / 10f64.powi(i32::try_from(scale).ok()?))
    }

    /// The value in ns for a unit of `ns_per_unit` ns, rounded half away from zero.
    pub fn ns(self, ns_per_unit: i128) -> Option<i128> {
        let p = 10i128.pow(self.scale);
        let n = self.mantissa.checked_mul(ns_per_unit)?;
        Some(n.checked_add(n.signum() * (p / 2))? / p)
    }
}

/// ISO 8601 date and time: `YYYY-MM-DD[T ]hh:mm[:ss[.frac]][Z|±hh[:mm]]`, no zone = UTC; ns
/// since the Unix epoch.
pub fn parse_iso(cell: &str) -> Option<i128> {
    let c = unquote(cell);
    if c.len() < 16 || c.as_bytes().get(10).is_none_or(|b| *b != b'T' && *b != b' ') {
        return None;
    }
    // Byte 10 is ASCII, so 10 and 11 are char boundaries.
    let day = crate::meta::civil_day(c.get(..10)?)?;
    let rest = c.get(11..)?;
    let (clock, zone_s) = match rest.find(['Z', 'z', '+', '-']) {
        Some(i) => {
            let zone = &rest[i..];
            let off = if zone.eq_ignore_ascii_case("z") {
                0
            } else {
                let sign = if zone.starts_with('-') { -1 } else { 1 };
                let z = zone.get(1..)?.replace(':', "");
                if (z.len() != 4 && z.len() != 2) || !z.bytes().all(|b| b.is_ascii_digit()) {
                    return None;
                }
                let h: i64 = z.get(..2)?.parse().ok()?;
                let m: i64 = match z.get(2..) {
                    Some(m) if !m.is_empty() => m.parse().ok()?,
                    _ => 0,
                };
                sign * (h * 3600 + m * 60)
            };
            (&rest[..i], off)
        }
        None => (rest, 0),
    };
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    let mut parts = clock.splitn(3, ':');
    let h = parts.next().filter(|p| digits(p))?;
    let m = parts.next().filter(|p| digits(p))?;
    let (h, m): (i64, i64) = (h.parse().ok()?, m.parse().ok()?);
    let (s, frac_ns) = match parts.next() {
        None => (0, 0),
        Some(sec) => {
            let (whole, frac) = sec.split_once(['.', ',']).unwrap_or((sec, ""));
            if whole.len() != 2
                || !digits(whole)
                || frac.len() > 9
                || !frac.bytes().all(|b| b.is_ascii_digit())
            {
                return None;
            }
            let s: i64 = whole.parse().ok()?;
            let ns: i64 = if frac.is_empty() {
                0
            } else {
                format!("{frac:0<9}").parse().ok()?
            };
            (s, ns)
        }
    };
    if h > 23 || m > 59 || s > 60 {
        return None;
    }
    let secs = day * 86_400 + h * 3600 + m * 60 + s - zone_s;
    Some(i128::from(secs) * 1_000_000_000 + i128::from(frac_ns))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_times() {
        // date -u -d 2025-06-01T14:30:00Z +%s -> 1748788200
        let base = 1_748_788_200i128 * 1_000_000_000;
        assert_eq!(parse_iso("2025-06-01T14:30:00Z"), Some(base));
        assert_eq!(parse_iso("2025-06-01 14:30:00.25"), Some(base + 250_000_000));
        assert_eq!(parse_iso("2025-06-01T16:30:00.000000001+02:00"), Some(base + 1));
        assert_eq!(parse_iso("2025-06-01T17:00+0230"), Some(base));
        assert_eq!(parse_iso("2025-06-01T13:30-01"), Some(base));
        assert_eq!(parse_iso("2025-06-01T14:30"), Some(base));
        assert_eq!(parse_iso("2025-06-31T14:30:00"), None);
        assert_eq!(parse_iso("1.5"), None);
    }

    /// Non-ASCII text where the zone or the clock is (a typo, Latin-1 read as chars) is no
    /// time, and no panic (it was: `z[..2]` inside `€`).
    #[test]
    fn iso_with_non_ascii_text_is_no_time() {
        for cell in [
            "2025-06-01T14:30+€a",
            "2025-06-01T14:30+a€",
            "2025-06-01T14:30-€",
            "2025-06-01T14:30+0€",
            "2025-06-01T14:30+€:00",
            "2025-06-01T14:30:0€",
            "2025-06-01T1€:30:00",
            "2025-06-01T14:30:00.€",
            "2025-06-01T14:30+\u{b5}\u{b5}",
            "2025-06-01\u{b5}14:30:00",
            "2025-06-0\u{b5}T14:30:00",
            "\u{b5}\u{b5}\u{b5}\u{b5}\u{b5}\u{b5}\u{b5}\u{b5}T14:30",
            "2025-06-01T14:30++1",
            "2025-06-01T+14:30",
        ] {
            assert_eq!(parse_iso(cell), None, "{cell:?}");
        }
    }

    #[test]
    fn units_and_names() {
        assert!(is_time_name("Time") && is_time_name("X_Value") && is_time_name("Zeit"));
        assert!(!is_time_name("base_angle_rad"));
        let stated = |to_s| Some(TimeUnit { to_s, stated: true });
        assert_eq!(time_unit("t_ms", None), stated(1e-3));
        assert_eq!(time_unit("time_s", None), stated(1.0));
        assert_eq!(time_unit("Time (ms)", None), stated(1e-3));
        assert_eq!(time_unit("Time", Some("µs")), stated(1e-6));
        assert_eq!(time_unit("Time", Some("h")), None);
        let default = Some(TimeUnit {
            to_s: 1.0,
            stated: false,
        });
        assert_eq!(time_unit("timestamp", None), default);
    }

    #[test]
    fn epoch_units_by_magnitude() {
        // 2025-06-01T14:30:00Z in s, ms, us, ns; a relative time; the decade bounds.
        assert_eq!(epoch_unit(1_748_788_200.0), Some(1.0));
        assert_eq!(epoch_unit(1_748_788_200_000.0), Some(1e-3));
        assert_eq!(epoch_unit(1_748_788_200_000_000.0), Some(1e-6));
        assert_eq!(epoch_unit(1_748_788_200_000_000_000.0), Some(1e-9));
        assert_eq!(epoch_unit(12.5), None);
        assert_eq!(epoch_unit(1e8), None);
        assert_eq!(epoch_unit(f64::NAN), None);
        assert_eq!(epoch_ns(1_748_788_200.5), Some(1_748_788_200_500_000_000));
        // 2262-04-11T23:47:16.854775807Z is the last i64 ns.
        assert_eq!(epoch_ns(9.3e9), None);
        assert_eq!(epoch_ns(1.7e12), None);
        assert_eq!(epoch_ns(f64::INFINITY), None);
        assert_eq!(epoch_ns(9.2e9), Some(9_200_000_000_000_000_000));
    }

    #[test]
    fn decimals_are_exact() {
        let d = |s| Decimal::parse(s).unwrap();
        assert_eq!(d("1748788200.001").minus(d("1748788200")), Some(1e-3));
        assert_eq!(
            d("1748788200000000001").minus(d("1748788200000000000")),
            Some(1.0)
        );
        assert_eq!(d("-0,5").minus(d("1.25")), Some(-1.75));
        assert_eq!(
            d("1748788200.0000000015").ns(1_000_000_000),
            Some(1_748_788_200_000_000_002)
        );
        assert_eq!(d("-1.5").ns(1), Some(-2));
        assert_eq!(d("1748788200123").ns(1_000_000), Some(1_748_788_200_123_000_000));
        for bad in ["1e3", "1.2.3", "", ".", "0x10", "1234567890123456789012345678901"] {
            assert_eq!(Decimal::parse(bad), None, "{bad:?}");
        }
    }
}
