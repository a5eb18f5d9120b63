//! What the monitor gives: per-frame samples, its clock-offset and camera-mount estimates, and
//! the counts of what it saw and refused.

use super::*;

/// One output sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    /// Stamp of the stereo pair (camera clock), ns.
    pub stamp_ns: u64,
    /// Vertical displacement of the rig, metres, per method.
    pub exact_m: Option<f64>,
    /// The paper's method ([`crate::decoupling::Paper`]), m.
    pub paper_m: Option<f64>,
    /// The attitude that makes the markers agree, pulled towards the IMU's.
    pub vision_m: Option<f64>,
    /// Stereo markers matched in this frame.
    pub markers: usize,
    /// Quality flags of this frame.
    pub flags: Flags,
}

/// The camera clock against the IMU's, as the markers and the gyro show it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClockOffset {
    /// Positive: the camera's stamps are late. With its standard deviation.
    pub estimate_ms: f64,
    /// Standard deviation of `estimate_ms`, ms.
    pub sd_ms: f64,
    /// What the monitor looks the IMU up with: the estimate once it was significant, else 0.
    pub applied_ms: f64,
    /// Whether the estimate is applied (it was significant).
    pub applied: bool,
}

/// The camera's mount against the IMU as `vision` estimates it ([`MarkerFilter::mount`]):
/// pitch (nose up) and roll (left side up) of the camera's axes against the IMU's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CameraMount {
    /// Pitch of the camera's axes against the IMU's, nose up positive, mrad.
    pub pitch_mrad: f64,
    /// Standard deviation of `pitch_mrad`, mrad.
    pub pitch_sd_mrad: f64,
    /// Roll of the camera's axes against the IMU's, left side up positive, mrad.
    pub roll_mrad: f64,
    /// Standard deviation of `roll_mrad`, mrad.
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
    /// Frames received from either eye (images or projected tips).
    pub images: u64,
    /// Stereo pairs formed.
    pub pairs: u64,
    /// Frames whose partner never came.
    pub alone: u64,
    /// IMU messages accepted.
    pub imu: u64,
    /// Messages refused (malformed, wrong encoding, NaN attitude), each logged.
    pub refused: u64,
}
