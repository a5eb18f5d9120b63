//! Real sensors: the decoders of what devices send and the sources that publish it on the bus
//! as the simulator does (same messages, same keys), so the monitor cannot tell them apart.
//!
//! - [`wit`]: WIT-motion's binary serial frames;
//! - [`imu_lines`]: a plain CSV line protocol for any other IMU;
//! - [`serial_imu`]: a serial port read through either protocol, published as `sensor_msgs/Imu`;
//! - [`camera`]: a stereo camera (V4L2 device or video file) read through OpenCV, and the
//!   side-by-side video writer that lets a simulated drive play through the same path.

pub mod camera;
pub mod imu_lines;
pub mod serial_imu;
pub mod wit;

use nalgebra::UnitQuaternion;

/// One reading of an IMU in its own axes (which must be the rig's: x forward, y left, z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// Specific force: +g on z at rest and level, m/s².
    pub acceleration_m_per_s2: [f64; 3],
    /// Angular rate about x, y, z (rad/s).
    pub angular_rate_rad_per_s: [f64; 3],
    /// Sensor to world, where the unit reports one.
    pub orientation: Option<UnitQuaternion<f64>>,
}
