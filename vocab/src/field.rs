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
