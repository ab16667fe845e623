//! Spectra, transmission functions and the checks that come before them: the measurements that
//! decide whether the model is right.
//!
//! [`spectral`] holds Welch PSD, CSD and coherence defined exactly as SciPy's `welch`, `csd` and
//! `coherence` (every window, overlap, padding, detrend, scaling, side and averaging option),
//! with FFT plans and scratch made once, segments spread over all cores, and a streaming form in
//! bounded memory; [`frf`] turns cross spectra into H1, H2, Hv with coherence, equivalent degrees
//! of freedom and confidence bands; [`sampling`] checks that the sampling is uniform (device
//! counter and time stamps) before any FFT; [`window`] makes SciPy's windows.
//!
//! The numeric core knows no terminal and no file: slices in, vectors out.
//!
//! ```
//! use analysis::spectral::{Welch, WelchSettings};
//! let x: Vec<f64> = (0..4096).map(|i| (i as f64 * 0.3).sin()).collect();
//! let welch = Welch::new(WelchSettings::new(1000.0, 256)).unwrap();
//! let (f, pxx, segments) = welch.psd(&x).unwrap();
//! assert_eq!((f.len(), segments), (129, 31));
//! ```

mod error;
pub mod frf;
pub mod metrics;
pub mod report;
pub mod sampling;
pub mod spectral;
#[cfg(feature = "tui")]
pub mod tui;
pub mod window;

pub use error::{AnalysisError, Result};
