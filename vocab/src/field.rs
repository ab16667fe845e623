//! Field names of the rig and simulated channels. The suffix is the SI unit.

/// Base (shaker) angle of the tandem rig: the excitation of Model A.
pub const BASE_ANGLE_RAD: &str = "base_angle_rad";
/// Stabilized frame angle q1 (absolute).
pub const FRAME_ANGLE_RAD: &str = "frame_angle_rad";
/// Gyro precession angle (q2 of Model A, beta of Model B).
pub const PRECESSION_ANGLE_RAD: &str = "precession_angle_rad";
/// Spring pressures of the pneumatic suspension.
pub const P1_PA: &str = "p1_pa";
pub const P2_PA: &str = "p2_pa";
/// Body (carrier) angle of the force stabilizer: the excitation of Model B.
pub const BODY_ANGLE_RAD: &str = "body_angle_rad";
/// Platform angle alpha of the force stabilizer, in space.
pub const PLATFORM_ANGLE_RAD: &str = "platform_angle_rad";
/// Platform-axis motor torque of the force stabilizer.
pub const MOTOR_TORQUE_N_M: &str = "motor_torque_n_m";
/// A disturbance torque on the force stabilizer's platform, when the rig records one.
pub const DISTURBANCE_TORQUE_N_M: &str = "disturbance_torque_n_m";
/// The two-axis bed's base angles about the outer and inner axes.
pub const BASE_ANGLE_OUTER_RAD: &str = "base_angle_outer_rad";
pub const BASE_ANGLE_INNER_RAD: &str = "base_angle_inner_rad";
/// The two-axis bed's simulated frame angles.
pub const FRAME_ANGLE_OUTER_RAD: &str = "frame_angle_outer_rad";
pub const FRAME_ANGLE_INNER_RAD: &str = "frame_angle_inner_rad";
/// The whole platform's (Model C, MODEL.md 4.3) base inputs: vertical translation z0, pitch
/// phi0 (first, about the transverse axis) and roll psi0 (then, about the pitched
/// longitudinal axis) of the lower base.
pub const BASE_Z_M: &str = "base_z_m";
pub const BASE_PITCH_RAD: &str = "base_pitch_rad";
pub const BASE_ROLL_RAD: &str = "base_roll_rad";
/// The whole platform's outputs: the bed's pitch and roll (the z-y-x decomposition of its
/// attitude, absolute), the vertical displacement of the gimbal centre (z0 included, 0 at
/// rest), the two single gyros' precession angles and the gimbal angles relative to their
/// carriers.
pub const BED_PITCH_RAD: &str = "bed_pitch_rad";
pub const BED_ROLL_RAD: &str = "bed_roll_rad";
pub const BED_Z_M: &str = "bed_z_m";
pub const BETA_X_RAD: &str = "beta_x_rad";
pub const BETA_Y_RAD: &str = "beta_y_rad";
pub const OUTER_RAD: &str = "outer_rad";
pub const INNER_RAD: &str = "inner_rad";
/// The platform's transmission matrix: its inputs in the order of Model C's u = [z0, φ0, ψ0],
/// its bed outputs in the order of Model C's outputs (θ_b, ϕ_b, z_b), and each output's
/// direct input (its index in [`PLATFORM_INPUTS`]); the other paths are cross terms.
pub const PLATFORM_INPUTS: [&str; 3] = [BASE_Z_M, BASE_PITCH_RAD, BASE_ROLL_RAD];
pub const PLATFORM_OUTPUTS: [&str; 3] = [BED_PITCH_RAD, BED_ROLL_RAD, BED_Z_M];
pub const PLATFORM_DIRECT_INPUT: [usize; 3] = [1, 2, 0];
