//! The simulated platforms that recorded excitation is driven through: gyrorig's physics.
//!
//! Two models from `MODEL.md`: [`tandem`] (Model A, the vibration-isolation platform with a
//! gyroscopic tandem, compensation and correction feedback, pendulum sensor, optional friction
//! and air springs) and [`force`] (Model B, the single-axis force stabilizer with its PD
//! controller variants). Their parameters come from TOML ([`params`]), their linearizations,
//! modes, transfer functions and Routh–Hurwitz tests from [`linear`], their time integration
//! from [`integrate`] (RK4 and the adaptive 5(4) pairs of Tsitouras, the default, and
//! Dormand–Prince), and [`engine`] replays sampled inputs through them with provenance-ready
//! settings.
//!
//! [`sim`] is one replay's numbers (the counter's contiguity check, the engine per
//! `vocab::Model`, the simulated columns in the order of `vocab::layout`), on a whole record in
//! memory or a batch at a time through [`stream`] (the engine carried across batches, the same
//! outputs bit for bit), and [`linear::stability_margin`] the one stability rule of `modes`,
//! `tune` and the map.
//!
//! Pure numerics: without the `cli` feature this library reads one kind of file only (a
//! parameter file, `params::ParamFile::load`), does no port or terminal I/O and knows nothing
//! of MCAP, polars or serial ports. With it (the default), `files` wires it
//! to recordings and tables through `datasets`, `report` words what the `replay` binary prints
//! and `heatmap` draws the stability map; the binary is argument parsing around them.
//!
//! ```
//! use replay::{engine, params::TandemParams};
//! let t: Vec<f64> = (0..1000).map(|i| i as f64 * 1e-3).collect();
//! let phi0: Vec<f64> = t.iter().map(|t| 0.01 * (2.0 * std::f64::consts::PI * 5.0 * t).sin()).collect();
//! let sim = engine::replay_tandem(&TandemParams::default(), &engine::ReplaySettings::default(), &t, &phi0).unwrap();
//! assert_eq!(sim.frame_angle_rad.len(), t.len());
//! ```

pub mod base_motion;
pub mod base_spline;
pub mod calibrate;
pub mod elastic;
pub mod engine;
mod error;
#[cfg(feature = "cli")]
pub mod files;
pub mod force;
#[cfg(feature = "cli")]
pub mod heatmap;
pub mod integrate;
pub mod linear;
pub mod params;
pub mod platform;
pub mod pneumatic;
#[cfg(feature = "cli")]
pub mod report;
pub mod scenario;
pub mod sim;
pub mod stream;
pub mod tandem;
pub mod trig;
pub mod tune;

pub use error::{ReplayError, Result};
