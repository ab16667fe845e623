//! One replay's numbers, without files: the contiguity check of the device counter, the
//! engine call per [`Model`], and the simulated columns in the order of the model's channel
//! layout ([`Model::sim_layout`], `vocab::layout`). The `replay` binary's recording I/O
//! (`files`, feature `cli`) reads the inputs, calls [`simulate`] and writes what it returns.

use vocab::{Model, field};

use crate::engine::{self, ReplaySettings};
use crate::error::{ReplayError, Result};
use crate::params::ParamFile;

/// Refuses a device counter that skips: the first jump (`seq[i] != seq[i - 1] + 1`) is a
/// [`ReplayError::Gap`] at sample `i`.
pub fn check_contiguous(seq: &[u64]) -> Result<()> {
    match seq.windows(2).position(|w| w[1] != w[0].wrapping_add(1)) {
        None => Ok(()),
        Some(i) => {
            let (from, to) = (seq[i], seq[i + 1]);
            Err(ReplayError::Gap {
                index: i + 1,
                from,
                to,
                missing: to.saturating_sub(from.saturating_add(1)),
            })
        }
    }
}

/// The sampled inputs of one replay (times from 0, as the engine takes them).
#[derive(Debug, Clone, Copy)]
pub struct Drive<'a> {
    pub t_s: &'a [f64],
    /// The model's excitation ([`Model::excitation_field`]).
    pub excitation: &'a [f64],
    /// The inner axis's base angle (two-axis only; required there).
    pub inner: Option<&'a [f64]>,
    /// A recorded disturbance torque (force only; optional).
    pub disturbance: Option<&'a [f64]>,
}

/// A replay's outcome: one column per field of `model.sim_layout()`, in its order.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulated {
    pub columns: Vec<Vec<f64>>,
    /// The parameter file of the run: the model's table only (for provenance).
    pub params: ParamFile,
    /// Samples with the precession beyond the gyro-lock flag angle (80 deg).
    pub lock_flag_samples: u64,
}

/// Drives `drive` through `model` with the parameters of `file` (a missing table: MODEL.md's
/// values). `progress` hears the number of samples done (once at the end for the models
/// without a streaming engine).
pub fn simulate(
    model: Model,
    file: &ParamFile,
    settings: &ReplaySettings,
    drive: &Drive<'_>,
    progress: &mut dyn FnMut(usize),
) -> Result<Simulated> {
    let t = drive.t_s;
    Ok(match model {
        Model::Tandem => {
            let p = file.tandem.clone().unwrap_or_default();
            let sim = engine::replay_tandem_with_progress(&p, settings, t, drive.excitation, progress)?;
            Simulated {
                columns: vec![
                    sim.frame_angle_rad,
                    sim.precession_angle_rad,
                    sim.pendulum_angle_rad,
                    sim.spring_deflection_rad,
                    sim.sensor_angle_rad,
                    sim.air_torque_n_m,
                    sim.p1_pa,
                    sim.p2_pa,
                ],
                params: ParamFile {
                    tandem: Some(p),
                    ..ParamFile::default()
                },
                lock_flag_samples: sim.lock_flag_samples,
            }
        }
        Model::TwoAxis => {
            let two = file.two_axis.clone().unwrap_or_default();
            let inner = drive.inner.ok_or(ReplayError::MissingInput {
                model: model.name(),
                field: field::BASE_ANGLE_INNER_RAD,
            })?;
            let (outer, inner) = engine::replay_two_axis(&two, settings, t, drive.excitation, inner)?;
            progress(t.len());
            Simulated {
                lock_flag_samples: outer.lock_flag_samples + inner.lock_flag_samples,
                columns: vec![
                    outer.frame_angle_rad,
                    outer.precession_angle_rad,
                    inner.frame_angle_rad,
                    inner.precession_angle_rad,
                ],
                params: ParamFile {
                    two_axis: Some(two),
                    ..ParamFile::default()
                },
            }
        }
        Model::Force => {
            let p = file.force.clone().unwrap_or_default();
            let sim = engine::replay_force(&p, settings, t, drive.excitation, drive.disturbance)?;
            progress(t.len());
            Simulated {
                columns: vec![
                    sim.platform_angle_rad,
                    sim.platform_rel_body_rad,
                    sim.precession_angle_rad,
                    sim.motor_torque_n_m,
                    sim.torquer_torque_n_m,
                ],
                params: ParamFile {
                    force: Some(p),
                    ..ParamFile::default()
                },
                lock_flag_samples: sim.lock_flag_samples,
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_counter_check_names_the_first_jump() {
        assert!(check_contiguous(&[]).is_ok());
        assert!(check_contiguous(&[7]).is_ok());
        assert!(check_contiguous(&[3, 4, 5, 6]).is_ok());
        let e = check_contiguous(&[0, 1, 2, 12, 13, 20]).unwrap_err();
        assert!(
            matches!(
                e,
                ReplayError::Gap {
                    index: 3,
                    from: 2,
                    to: 12,
                    missing: 9
                }
            ),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            "device counter jumps from 2 to 12 at sample 3 (9 samples missing)"
        );
        // Backwards and repeated counts are jumps too, with nothing missing.
        assert!(matches!(
            check_contiguous(&[5, 5]),
            Err(ReplayError::Gap { missing: 0, .. })
        ));
        assert!(matches!(
            check_contiguous(&[5, 2]),
            Err(ReplayError::Gap { missing: 0, .. })
        ));
    }

    #[test]
    fn every_model_fills_its_layout_in_order() {
        let t: Vec<f64> = (0..400).map(|i| f64::from(i) * 1e-3).collect();
        let u: Vec<f64> = t
            .iter()
            .map(|t| 0.01 * (2.0 * std::f64::consts::PI * 5.0 * t).sin())
            .collect();
        let file = ParamFile::load_or_default(None).unwrap();
        let s = ReplaySettings::default();
        let drive = Drive {
            t_s: &t,
            excitation: &u,
            inner: Some(&u),
            disturbance: None,
        };
        for model in [Model::Tandem, Model::Force, Model::TwoAxis] {
            let mut last = 0;
            let sim = simulate(model, &file, &s, &drive, &mut |n| last = n).unwrap();
            assert_eq!(sim.columns.len(), model.sim_layout().fields.len(), "{model}");
            assert!(sim.columns.iter().all(|c| c.len() == t.len()), "{model}");
            assert_eq!(last, t.len(), "{model}");
            let tables = [
                sim.params.tandem.is_some(),
                sim.params.force.is_some(),
                sim.params.two_axis.is_some(),
            ];
            assert_eq!(tables.iter().filter(|&&b| b).count(), 1, "{model}");
        }
        // The tandem's columns are the engine's, in the layout's order.
        let direct = engine::replay_tandem(&file.tandem.clone().unwrap(), &s, &t, &u).unwrap();
        let sim = simulate(Model::Tandem, &file, &s, &drive, &mut |_| ()).unwrap();
        let names: Vec<_> = Model::Tandem.sim_layout().field_names().collect();
        assert_eq!(names[0], "frame_angle_rad");
        assert_eq!(sim.columns[0], direct.frame_angle_rad);
        assert_eq!(names[7], "p2_pa");
        assert_eq!(sim.columns[7], direct.p2_pa);
        // Two-axis without the inner axis's input.
        let e = simulate(
            Model::TwoAxis,
            &file,
            &s,
            &Drive { inner: None, ..drive },
            &mut |_| (),
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                ReplayError::MissingInput {
                    field: "base_angle_inner_rad",
                    ..
                }
            ),
            "{e:?}"
        );
    }
}
