//! What the monitor gives: per-frame samples, its clock-offset and camera-mount estimates, and
//! the counts of what it saw and refused.

use super::*;

/// One output sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    pub stamp_ns: u64,
    /// Vertical displacement of the rig, metres, per method.
    pub exact_m: Option<f64>,
    pub paper_m: Option<f64>,
    /// The attitude that makes the markers agree, pulled towards the IMU's.
    pub vision_m: Option<f64>,
    /// Stereo markers matched in this frame.
    pub markers: usize,
    pub flags: Flags,
}

/// The camera clock against the IMU's, as the markers and the gyro show it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClockOffset {
    /// Positive: the camera's stamps are late. With its standard deviation.
    pub estimate_ms: f64,
    pub sd_ms: f64,
    /// What the monitor looks the IMU up with: the estimate once it was significant, else 0.
    pub applied_ms: f64,
    pub applied: bool,
}

/// The camera's mount against the IMU as `vision` estimates it ([`MarkerFilter::mount`]):
/// pitch (nose up) and roll (left side up) of the camera's axes against the IMU's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CameraMount {
    pub pitch_mrad: f64,
    pub pitch_sd_mrad: f64,
    pub roll_mrad: f64,
    pub roll_sd_mrad: f64,
}

/// Frames that do not fit the calibration given to the monitor: the calibration is not this
/// camera's.
#[derive(Debug, thiserror::Error)]
#[error("the calibration does not fit the frames: {0}")]
pub struct CalibrationMisfit(pub String);

/// What the monitor has seen and refused.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct Counts {
    pub images: u64,
    pub pairs: u64,
    /// Frames whose partner never came.
    pub alone: u64,
    pub imu: u64,
    /// Messages refused (malformed, wrong encoding, NaN attitude), each logged.
    pub refused: u64,
}
