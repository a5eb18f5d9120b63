//! How the filter is tuned: its noises, priors and gates, and the tilt noise a gyro's stated
//! angle random walk implies.

use super::*;

/// Filter settings. The centroid noise is about what `bumpstop bench projection` measures on
/// rendered tips; the disparity noise, the motion and bias figures and the gate were chosen on
/// the rendered bump runs (docs/results/2026-12-22-constants.md#filter-settings).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterSettings {
    /// Marker centroid noise, pixels.
    pub pixel_sigma: f64,
    /// Disparity noise, pixels.
    pub disparity_sigma: f64,
    /// White acceleration error the motion model allows with the accelerometer (its noise and
    /// what 400 Hz sampling misses of a bump's edge), m/s²/√Hz.
    pub accel_noise: f64,
    /// The same without an accelerometer (the motion then is a random walk in velocity).
    pub free_accel_noise: f64,
    /// Accelerometer bias random walk, m/s²/√s, and its initial standard deviation, m/s².
    pub bias_walk: f64,
    /// Initial standard deviation of the accelerometer bias, m/s².
    pub bias_sigma: f64,
    /// The tip centroid's drop per unit sine of depression (β), m.
    pub centroid_drop_m: f64,
    /// Prior standard deviation of κ, m.
    pub pitch_shift_sigma: f64,
    /// Frames a track needs before it is used, and before it informs the attitude correction.
    pub min_frames: u64,
    /// Frames a track needs before it informs the attitude correction.
    pub settle_frames: u64,
    /// A marker whose range or height is further than this many standard deviations from the
    /// prediction is skipped for the frame (a stereo mismatch, a track that jumped to another
    /// cone) ...
    pub gate_sigmas: f64,
    /// ... and after this many such frames in a row it is dropped and starts afresh.
    pub strikes: u32,
    /// Without a marker measurement for this long, the output stops.
    pub coast_s: f64,
    /// Whether the markers' tips stand level (identical cones on one flat ground) and how far
    /// their heights scatter, m: the agreement then asks the markers seen together to share one
    /// height instead of each keeping the height learnt for it, which makes a lasting tilt error
    /// visible too. Markers that stand out (a cone on the bump) are left out of it.
    pub level_markers_m: Option<f64>,
    /// How far the camera's mount may be turned (pitch, roll) from the IMU's axes, rad (one
    /// standard deviation; 0: the camera sits as calibrated). See [`MarkerFilter::mount`].
    pub mount_sigma_rad: f64,
    /// The attitude's error as it reaches each marker's height row: white per frame, rad
    /// (0: the attitude taken as exact). A gyro's angle random walk tilts every ray, which
    /// puts a marker range × angle off in height; on the markers alone that error, rising
    /// towards low frequencies, follows the displacement down to the crossover with the
    /// accelerometer. Stated, it moves that crossover down to where the accelerometer is the
    /// better of the two ([`FilterSettings::tilt_noise_for_gyro`]; for `vision`, whose
    /// attitude the markers correct, [`FilterSettings::tilt_noise_for_correction`]).
    pub tilt_noise_rad: f64,
}

/// The default cone's centroid drop ([`ConeTip::centroid_drop_m`]), computed once: it
/// integrates the silhouette numerically (about 0.5 ms), and every monitor builds two filters.
pub(super) static DEFAULT_CENTROID_DROP_M: std::sync::LazyLock<f64> =
    std::sync::LazyLock::new(|| ConeTip::default().centroid_drop_m());

impl Default for FilterSettings {
    fn default() -> Self {
        Self {
            pixel_sigma: 0.2,
            disparity_sigma: 0.2,
            accel_noise: 0.002,
            free_accel_noise: 3.0,
            bias_walk: 1e-3,
            bias_sigma: 0.01,
            centroid_drop_m: *DEFAULT_CENTROID_DROP_M,
            pitch_shift_sigma: 1.0,
            min_frames: 3,
            settle_frames: 30,
            gate_sigmas: 6.0,
            strikes: 3,
            coast_s: 0.5,
            level_markers_m: None,
            mount_sigma_rad: 0.0,
            tilt_noise_rad: 0.0,
        }
    }
}

/// [`FilterSettings::tilt_noise_rad`] per unit of the gyro's angle random walk, √s. As a
/// per-frame noise it stands for the angle random walk's error at a crossover ω_c (N/ω_c per
/// √Hz) spread white over the frame's 90 Hz and its half-dozen markers (× √(90 · 6 / 2)):
/// ω_c ≈ 0.4 rad/s by that count. Chosen on a class-B road drive (consumer IMU, projected
/// camera) near where the displacement's in-band error (0.5–20 Hz) levels off, before the
/// whole drive's drift grows; the sweep:
/// docs/results/2026-12-22-constants.md#tilt-noise-per-gyro-density.
pub const TILT_NOISE_PER_GYRO_DENSITY_SQRT_S: f64 = 40.0;

/// [`FilterSettings::tilt_noise_rad`] of `vision` per standard deviation of its corrected
/// pitch ([`FilterSettings::tilt_noise_for_correction`]). The correction's error wanders over
/// seconds, so each frame's share of it is worth more than white noise of that size; left out,
/// a marker entering while the correction is off learns its height range × error off and keeps
/// it. Chosen on the bump family's seeds 1–60 (consumer IMU) for the lowest median `vision`
/// error at a worst seed near the lowest; the sweep:
/// docs/results/2026-12-22-constants.md#tilt-noise-per-correction-sd. For the ideal IMU, which
/// states 10⁻⁵ rad, it is nothing.
pub const TILT_NOISE_PER_CORRECTION_SD: f64 = 3.0;

impl FilterSettings {
    /// The per-frame tilt noise ([`Self::tilt_noise_rad`]) of a gyro whose angle random walk
    /// is `density` rad/s/√Hz: a consumer MEMS gyro (0.014 °/s/√Hz) 0.01 rad, a tactical one
    /// (0.1 °/√h) 1.2 mrad.
    pub fn tilt_noise_for_gyro(density: f64) -> f64 {
        TILT_NOISE_PER_GYRO_DENSITY_SQRT_S * density
    }

    /// The per-frame tilt noise of an attitude corrected by the markers' agreement
    /// ([`AttitudeCorrection`]), whose pitch error has the covariance `tilt` (rad²) states:
    /// [`TILT_NOISE_PER_CORRECTION_SD`] of its standard deviation.
    pub fn tilt_noise_for_correction(tilt: Matrix2<f64>) -> f64 {
        TILT_NOISE_PER_CORRECTION_SD * tilt[(0, 0)].max(0.0).sqrt()
    }
}
