//! Sine and cosine for the models' angles, inlined: the minimax polynomials of fdlibm's
//! `__kernel_sin` and `__kernel_cos` (Sun Microsystems, 1993: "Permission to use, copy, modify,
//! and distribute this software is freely granted, provided that this notice is preserved")
//! on |x| ≤ π/4, where their error is below one ulp, and the C library's `sin_cos` beyond.
//!
//! Model C's right-hand side takes ten sines and cosines of small angles (the gimbals, the
//! floats, the base pose, the pendulums) per evaluation; as calls into the C library they were
//! a third of a replay's time, one after the other, each saving and restoring the live
//! registers. Inlined, the ten independent polynomials overlap (docs/BENCHMARKS.md).

/// |x| at or below which the polynomials are used: π/4, fdlibm's reduced range.
const SMALL: f64 = std::f64::consts::FRAC_PI_4;

// fdlibm's constants as it prints them (each the nearest f64 to its decimal).

#[allow(clippy::excessive_precision)]
const S1: f64 = -1.666_666_666_666_663_243_48e-1;
#[allow(clippy::excessive_precision)]
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
#[allow(clippy::excessive_precision)]
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
#[allow(clippy::excessive_precision)]
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
#[allow(clippy::excessive_precision)]
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
#[allow(clippy::excessive_precision)]
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

#[allow(clippy::excessive_precision)]
const C1: f64 = 4.166_666_666_666_660_190_37e-2;
#[allow(clippy::excessive_precision)]
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
#[allow(clippy::excessive_precision)]
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
#[allow(clippy::excessive_precision)]
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
#[allow(clippy::excessive_precision)]
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
#[allow(clippy::excessive_precision)]
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// (sin x, cos x), as `f64::sin_cos` to within an ulp.
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() <= SMALL {
        let z = x * x;
        let w = z * z;
        let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
        let sin = x + z * x * (S1 + z * r);
        let rc = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
        let hz = 0.5 * z;
        let one_minus = 1.0 - hz;
        let cos = one_minus + (((1.0 - one_minus) - hz) + z * rc);
        (sin, cos)
    } else {
        x.sin_cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place.
    fn ulps(a: f64, b: f64) -> f64 {
        (a - b).abs() / (f64::EPSILON * b.abs().max(f64::MIN_POSITIVE))
    }

    #[test]
    fn within_an_ulp_of_the_c_library_on_the_reduced_range_and_equal_beyond() {
        let mut worst: f64 = 0.0;
        let n = 200_000;
        for i in 0..=n {
            // Uniform over [−π/4, π/4], and small angles on a log scale.
            let x = SMALL * (2.0 * i as f64 / n as f64 - 1.0);
            let tiny = 10f64.powf(-12.0 + 11.0 * i as f64 / n as f64);
            for v in [x, tiny, -tiny] {
                let (s, c) = sin_cos(v);
                let (s0, c0) = v.sin_cos();
                worst = worst.max(ulps(s, s0)).max(ulps(c, c0));
            }
        }
        // Both are within an ulp of the truth, so within two of each other.
        assert!(worst <= 2.0, "{worst} ulp");
        for x in [0.8, -1.0, 3.0, 1e3, -1e6, f64::NAN, f64::INFINITY] {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            assert!(s.to_bits() == s0.to_bits() && c.to_bits() == c0.to_bits(), "{x}");
        }
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
    }
}
