//! How a monitor is set up: what `vision` may assume about the markers, where the attitude comes
//! from, and the priors and limits its filters start from.

/// The IMU attitude's tilt error the `vision` method assumes when the IMU does not give its
/// orientation covariance, rad (about 0.6°, a consumer MEMS attitude filter in motion).
pub const DEFAULT_TILT_SIGMA_RAD: f64 = 0.01;

/// How slowly the IMU's tilt error changes, s (an attitude filter's tilt time constant).
pub const TILT_CORRELATION_S: f64 = 5.0;

/// Frames over which the markers' agreement errors are taken as correlated when it rests on
/// their learnt heights (markers of unknown heights: a height learnt under an earlier correction
/// carries its error along); the per-frame covariance is scaled by it. Chosen, not measured:
/// the smallest `vision` error on the consumer-IMU bump runs
/// (docs/results/2026-12-22-constants.md#agreement-correlated-frames).
pub const AGREEMENT_CORRELATED_FRAMES: f64 = 300.0;

/// How far the tips of the markers scatter in height by default, m: identical cones on one flat
/// ground (the sim's scene is exactly level; a cone on the bump stands out and is left out of the
/// agreement). Not critical: docs/results/2026-12-22-constants.md#level-marker-spread.
pub const LEVEL_MARKER_SPREAD_M: f64 = 0.005;

/// How far the camera's mount may be turned (pitch, roll) from the IMU's axes before `vision`
/// has seen anything, rad (one standard deviation: about 0.6°, a camera and an IMU on one
/// bracket squared by eye; a calibration's principal point adds a fraction of a milliradian).
pub const MOUNT_SIGMA_RAD: f64 = 0.01;

/// `vision` estimates the camera's mount as a lasting error of its own only where the IMU
/// states its tilt to this or better, rad ([`MarkerFilter::mount`]). A coarser IMU's tilt
/// error model (bounded by the figure it states, correlated over [`TILT_CORRELATION_S`]) takes
/// a lasting offset of that size already; a mount state beside it takes a consumer or
/// tactical IMU's changing tilt error at the bump for a lasting mount
/// (docs/results/2026-12-22-constants.md#the-cameras-mount).
pub const MOUNT_TILT_SIGMA_RAD: f64 = 1e-3;

/// 400 Hz IMU: more than 20 ms between samples is a gap.
pub(super) const IMU_MAX_GAP_NS: u64 = 20_000_000;

/// What `vision` may assume about the markers' heights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MarkerHeights {
    /// Identical markers on one flat ground, tips level within 5 mm (the scene's cones): a
    /// lasting tilt error of the IMU shows as markers at different ranges disagreeing.
    #[default]
    Level,
    /// Each marker's height learnt from its own track: only changes of the tilt error show.
    Unknown,
}

/// Where the monitor's attitude comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AttitudeSource {
    /// The gyro integrated, pulled slowly towards the IMU's orientation
    /// ([`crate::sync::GYRO_TILT_GAIN_PER_S`]): the motion from the gyro, without the onboard
    /// filter's tilt corrections at the body modes (samples without a gyro: the orientation).
    #[default]
    Gyro,
    /// The IMU's reported orientation as it is (its onboard filter's).
    Orientation,
}

/// How a monitor is set up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MonitorOptions {
    /// What `vision` may assume about the markers' heights.
    pub marker_heights: MarkerHeights,
    /// `vision` on the cameras alone, whatever IMU messages come.
    pub ignore_imu: bool,
    /// Where the attitude comes from.
    pub attitude: AttitudeSource,
}

/// Without an IMU, the tilt prior of `vision`: the rig's mount and the road's grade, rad.
pub const CAMERA_ONLY_TILT_SIGMA_RAD: f64 = 0.05;

/// Without an IMU, how fast the tilt may change, s (Gauss–Markov correlation time with the
/// 0.05 rad prior: the body's pitching at 1–2 Hz must be followed frame by frame; much longer
/// lags). Chosen on the projected bump runs:
/// docs/results/2026-12-22-constants.md#camera-only-tilt-correlation.
pub const CAMERA_ONLY_TILT_CORRELATION_S: f64 = 1.0;

/// How far the attitude interpolated across a gap in the IMU may be off, rad (the body pitches
/// by about this much over a bump in 250 ms).
pub const IMU_GAP_TILT_SIGMA_RAD: f64 = 0.01;

/// The body's rates for the clock offset are taken from the attitude this far either side of a
/// frame, ns (one sample at 400 Hz).
pub const RATE_HALF_SPAN_NS: u64 = 2_500_000;

/// How long a stereo pair waits for the IMU to pass its stamp (in sensor time of newer frames).
pub const IMU_WAIT_NS: u64 = 100_000_000;
