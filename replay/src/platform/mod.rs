//! Model C (MODEL.md section 4): the papers' whole platform. A parallelogram vertical
//! suspension, an outer and an inner gimbal, and a two-axis stabilizer of two single gyros
//! with opposite spins on the inner gimbal, driven by the lower base's vertical translation,
//! pitch and roll (z0, φ0, ψ0, with their rates and accelerations).
//!
//! [`params`] is the `[platform]` table (the symbols of 4.7 with their units); [`linear`] the
//! linearization of 4.8 (state space, T(s) in both forms, poles, the caged and tandem-limit
//! variants) and [`coupling`] the decomposed model and the coupling numbers of 4.9;
//! `report` (feature `cli`) words what `replay modes --model platform` prints.
//! [`model`] is the nonlinear model on the equations [`generated`] from
//! `tools/modelc/derive.py` (never edited by hand), integrated in the variables of
//! [`shift`]. [`stream`] replays the three recorded base channels through it, a batch at a
//! time, on the spline of [`crate::base_spline`].

#[cfg(feature = "cli")]
pub mod calib_report;
pub mod coupling;
pub mod generated;
pub mod linear;
pub mod model;
pub mod params;
#[cfg(feature = "cli")]
pub mod report;
pub mod shift;
pub mod stream;

pub use params::PlatformParams;
