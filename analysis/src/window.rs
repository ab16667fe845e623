//! Spectral windows exactly as `scipy.signal.get_window` makes them: periodic (`fftbins=True`,
//! the default for spectral estimation) or symmetric.

use crate::error::{AnalysisError, Result};

/// A window family.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", tag = "name")]
pub enum WindowKind {
    Hann,
    Hamming,
    Blackman,
    Flattop,
    Boxcar,
    /// Tapered cosine with the fraction `alpha` in the tapers (SciPy's default 0.5).
    Tukey {
        alpha: f64,
    },
}

impl WindowKind {
    /// Parses `hann`, `hamming`, `blackman`, `flattop`, `boxcar`, `tukey` or `tukey:0.25`.
    pub fn parse(text: &str) -> Result<Self> {
        let lower = text.trim().to_ascii_lowercase();
        let (name, arg) = lower
            .split_once(':')
            .map_or((lower.as_str(), None), |(n, a)| (n, Some(a)));
        let kind = match name {
            "hann" | "hanning" => WindowKind::Hann,
            "hamming" => WindowKind::Hamming,
            "blackman" => WindowKind::Blackman,
            "flattop" => WindowKind::Flattop,
            "boxcar" | "rect" | "rectangular" => WindowKind::Boxcar,
            "tukey" => {
                let alpha = match arg {
                    None => 0.5,
                    Some(a) => a.parse::<f64>().map_err(|_| AnalysisError::UnknownWindow {
                        name: text.to_owned(),
                    })?,
                };
                if !(0.0..=1.0).contains(&alpha) {
                    return Err(AnalysisError::UnknownWindow {
                        name: text.to_owned(),
                    });
                }
                WindowKind::Tukey { alpha }
            }
            _ => {
                return Err(AnalysisError::UnknownWindow {
                    name: text.to_owned(),
                });
            }
        };
        if arg.is_some() && !matches!(kind, WindowKind::Tukey { .. }) {
            return Err(AnalysisError::UnknownWindow {
                name: text.to_owned(),
            });
        }
        Ok(kind)
    }

    /// SciPy's name for the window (`('tukey', 0.5)` for Tukey).
    pub fn scipy_name(&self) -> String {
        match self {
            WindowKind::Hann => "hann".into(),
            WindowKind::Hamming => "hamming".into(),
            WindowKind::Blackman => "blackman".into(),
            WindowKind::Flattop => "flattop".into(),
            WindowKind::Boxcar => "boxcar".into(),
            WindowKind::Tukey { alpha } => format!("tukey:{alpha}"),
        }
    }

    /// The window of length `n`, periodic (`sym = false`) or symmetric.
    pub fn make(&self, n: usize, sym: bool) -> Vec<f64> {
        if n == 0 {
            return Vec::new();
        }
        if n == 1 {
            return vec![1.0];
        }
        // Periodic: the symmetric window one longer, truncated.
        let m = if sym { n } else { n + 1 };
        let mut w = match *self {
            WindowKind::Hann => general_cosine(m, &[0.5, 0.5]),
            WindowKind::Hamming => general_cosine(m, &[0.54, 0.46]),
            WindowKind::Blackman => general_cosine(m, &[0.42, 0.50, 0.08]),
            WindowKind::Flattop => general_cosine(
                m,
                &[0.21557895, 0.41663158, 0.277263158, 0.083578947, 0.006947368],
            ),
            WindowKind::Boxcar => vec![1.0; m],
            WindowKind::Tukey { alpha } => tukey(m, alpha),
        };
        w.truncate(n);
        w
    }
}

/// scipy.signal.windows.general_cosine: sum_k a_k cos(k x), x = linspace(-pi, pi, m).
fn general_cosine(m: usize, a: &[f64]) -> Vec<f64> {
    let pi = std::f64::consts::PI;
    (0..m)
        .map(|i| {
            // numpy linspace: start + i * step, step = (stop - start) / (m - 1)
            let x = -pi + i as f64 * ((2.0 * pi) / (m - 1) as f64);
            a.iter()
                .enumerate()
                .map(|(k, ak)| ak * (k as f64 * x).cos())
                .sum()
        })
        .collect()
}

/// scipy.signal.windows.tukey (symmetric form).
fn tukey(m: usize, alpha: f64) -> Vec<f64> {
    if alpha <= 0.0 {
        return vec![1.0; m];
    }
    if alpha >= 1.0 {
        return general_cosine(m, &[0.5, 0.5]);
    }
    let pi = std::f64::consts::PI;
    let width = (alpha * (m - 1) as f64 / 2.0).floor() as usize;
    let denom = alpha * (m - 1) as f64;
    (0..m)
        .map(|n| {
            let nf = n as f64;
            if n <= width {
                0.5 * (1.0 + (pi * (-1.0 + 2.0 * nf / denom)).cos())
            } else if n < m - width - 1 {
                1.0
            } else {
                0.5 * (1.0 + (pi * (-2.0 / alpha + 1.0 + 2.0 * nf / denom)).cos())
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        let h = WindowKind::Hann.make(4, false);
        let want = [0.0, 0.5, 1.0, 0.5];
        for (a, b) in h.iter().zip(want) {
            assert!((a - b).abs() < 1e-15, "{h:?}");
        }
        let s = WindowKind::Hann.make(5, true);
        assert!((s[2] - 1.0).abs() < 1e-15 && s[0].abs() < 1e-15 && s[4].abs() < 1e-15);
        assert_eq!(WindowKind::Boxcar.make(3, false), vec![1.0; 3]);
        assert!((WindowKind::Hamming.make(5, true)[0] - 0.08).abs() < 1e-15);
    }

    #[test]
    fn parse_names_and_reject_others() {
        assert_eq!(
            WindowKind::parse("Tukey:0.25").unwrap(),
            WindowKind::Tukey { alpha: 0.25 }
        );
        assert_eq!(WindowKind::parse("hann").unwrap(), WindowKind::Hann);
        for bad in ["kaiser", "hann:3", "tukey:2", ""] {
            assert!(WindowKind::parse(bad).is_err(), "{bad}");
        }
    }
}
