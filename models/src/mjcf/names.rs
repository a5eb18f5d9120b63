//! Names shared with the simulator that loads the scene.

use crate::Corner;

/// The chassis (sprung body).
pub const CHASSIS: &str = "chassis";
/// The chassis's slide joint along x: the car's travel.
pub const JOINT_X: &str = "travel";
/// The chassis's slide joint along z: bounce.
pub const JOINT_Z: &str = "bounce";
/// The chassis's hinge about y: pitch.
pub const JOINT_PITCH: &str = "pitch";
/// The chassis's hinge about x: roll.
pub const JOINT_ROLL: &str = "roll";
/// The velocity actuator on [`JOINT_X`] that holds the scenario speed.
pub const DRIVE: &str = "drive";
/// The left stereo camera.
pub const CAMERA_LEFT: &str = "camera_left";
/// The calibration chessboard's mocap body (`[scene.chessboard]`).
pub const CHESSBOARD: &str = "chessboard";
/// The right stereo camera.
pub const CAMERA_RIGHT: &str = "camera_right";
/// The IMU's site on the chassis, at the camera mount.
pub const IMU_SITE: &str = "imu";
/// The gyro sensor at [`IMU_SITE`].
pub const IMU_GYRO: &str = "imu_gyro";
/// The accelerometer sensor at [`IMU_SITE`].
pub const IMU_ACCEL: &str = "imu_accel";
/// The orientation (frame quaternion) sensor of [`IMU_SITE`].
pub const IMU_QUAT: &str = "imu_quat";
/// The ground-truth position sensor of [`IMU_SITE`], the camera mount.
pub const TRUTH_CAMERA_POS: &str = "truth_camera_pos";

/// The welded body of the `k`-th load put on board during the drive.
pub fn load(k: usize) -> String {
    format!("load{k}")
}
/// Mass (kg) and inertia (kg·m²) of a [`load`] body before its load is on board: MuJoCo wants
/// some, and this much changes nothing measurable.
pub const ABSENT_LOAD_KG: f64 = 1e-9;

/// The ground-truth position sensor of a corner's [`hub`] site.
pub fn truth_hub(c: Corner) -> String {
    format!("truth_hub_{c}")
}
/// Site on the body above a suspension mount (the classic corner vibration sensor).
pub fn body_corner(c: Corner) -> String {
    format!("body_{c}")
}
/// The accelerometer at a corner's [`body_corner`] site.
pub fn corner_accel(c: Corner) -> String {
    format!("accel_{c}")
}

/// A corner's wheel (unsprung) body.
pub fn wheel(c: Corner) -> String {
    format!("wheel_{c}")
}
/// A wheel's slide joint, which carries the suspension spring and damper.
pub fn suspension(c: Corner) -> String {
    format!("suspension_{c}")
}
/// The site at a wheel's mass centre, where its tire tendon attaches.
pub fn hub(c: Corner) -> String {
    format!("hub_{c}")
}
/// The road-follower mocap body (and its site) under a corner's wheel.
pub fn follower(c: Corner) -> String {
    format!("road_{c}")
}
/// A corner's tire: the spatial tendon from [`hub`] to [`follower`].
pub fn tire(c: Corner) -> String {
    format!("tire_{c}")
}
