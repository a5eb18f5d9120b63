//! The `exact` and `vision` decoupling as one Kalman filter over the rig's vertical motion and
//! the markers it sees.
//!
//! State: the rig's displacement `d` and vertical velocity `v`, the accelerometer's vertical
//! bias, the rig's fore-aft shift per unit sine of pitch `κ`, and per marker in view its
//! fixed height `H` and the coefficients of its forward range `f(τ) = a + b·τ + c·τ² + κ·sin θ`
//! (τ from its first frame).
//!
//! Between frames `d` and `v` follow the accelerometer's world-vertical acceleration; each
//! frame each marker gives two measurements: its range from the disparity (coarse, ∝ Z²) and
//! the rigid-body relation `H − d = h(ray, f) + β·sin ε`, with `h` the height the ray and the
//! modelled range put it at relative to the rig (fine: the ray is known to a fraction of a
//! pixel, ∝ Z) and `β·sin ε` the drop of the tip centroid as the cone is seen more from above
//! (ε the line of sight's depression; β from the cone's shape, [`ConeTip::centroid_drop_m`]:
//! left out, each marker's height sinks ≈ 1.5 mm along its track and the output drifts). A
//! new marker enters with an unknown height, which co-visibility with the others fixes, so
//! hand-over has no step; a marker leaving is marginalised (its rows are dropped). Everything
//! is linear.
//!
//! `vision` runs the same filter on an attitude corrected by [`AttitudeCorrection`]: per frame,
//! the pitch and roll that make the markers agree (a rotation moves each marker's height by its
//! range times the angle, a translation all alike; the displacement is eliminated per frame, so
//! only markers at several depths inform it), smoothed as a slow, bounded error of the IMU's
//! (Gauss–Markov) that starts at zero: what the markers cannot see stays the IMU's.
//!
//! What "agree" means decides what can be seen. With each marker on its own learnt height, a
//! lasting tilt error δ cannot: it shifts a marker's height by range·δ, which its learnt height
//! absorbs, and as the car closes in every marker then drifts alike, by speed·δ per second —
//! exactly a vertical motion (speed·δ = 7 mm/s for 5 mrad at 5 km/h). Identical cones on one
//! flat ground share one height ([`FilterSettings::level_markers_m`]): then markers at
//! different ranges seen together disagree by Δrange·δ at once, and each frame measures the
//! tilt itself, from its own rays and disparities only.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Matrix4, UnitQuaternion, Vector2, Vector3};

use super::{Flags, RigGeometry, pitch_up};
use crate::sync::VerticalMotion;
use crate::vision::ConeTip;
use crate::vision::tracking::Track;

/// Filter settings. The centroid noise is about what `bumpstop bench projection` measures on
/// rendered tips (0.17 px in v); the disparity noise, the motion and bias figures and the
/// gate were chosen on the rendered bump runs.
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
    pub bias_sigma: f64,
    /// The tip centroid's drop per unit sine of depression (β), m.
    pub centroid_drop_m: f64,
    /// Prior standard deviation of κ, m.
    pub pitch_shift_sigma: f64,
    /// Frames a track needs before it is used, and before it informs the attitude correction.
    pub min_frames: u64,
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
static DEFAULT_CENTROID_DROP_M: std::sync::LazyLock<f64> =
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

/// [`FilterSettings::tilt_noise_rad`] per unit of the gyro's angle random walk, √s. Chosen on
/// one 120 s class-B road at 20 km/h (road seed 7, consumer IMU, projected camera; the
/// displacement's error band-passed 0.5–20 Hz, against the truth's 1.27 mm): 0 → 0.77 mm,
/// 4 √s → 0.51, 12 → 0.39, 41 → 0.30, 120 → 0.26, 410 → 0.25 mm, while the whole drive's error
/// grows from 209 mm to 214 (41 √s) and 231 mm (410 √s). As a per-frame noise it stands for
/// the angle random walk's error at a crossover ω_c (N/ω_c per √Hz) spread white over the
/// frame's 90 Hz and its half-dozen markers (× √(90 · 6 / 2)): 0.4 rad/s by that count. Measured,
/// the gyro's attitude error reaches the displacement through 18–22 m/s / (iω) at the body modes
/// (10 and 20 km/h), the filter's √2·ω_c × range: ω_c 0.5–1 rad/s for 15–25 m of range.
pub const TILT_NOISE_PER_GYRO_DENSITY_SQRT_S: f64 = 40.0;

/// [`FilterSettings::tilt_noise_rad`] of `vision` per standard deviation of its corrected
/// pitch ([`FilterSettings::tilt_noise_for_correction`]). The correction's error wanders over
/// seconds, so each frame's share of it is worth more than white noise of that size; left out,
/// a marker entering while the correction is off learns its height range × error off and keeps
/// it (`bench bumps`, seeds 1–60, consumer IMU: `vision` RMS median 1.28 / 1.49 / 1.27 mm and
/// worst 2.9 / 3.8 / 6.3 mm per 20 seeds). Chosen on those seeds: 1 → medians 1.08 / 1.12 /
/// 1.10, worst 2.8 mm; 3 → 0.87 / 1.02 / 1.04, worst 2.2 mm; 10 → 1.21 / 1.36 / 1.10, worst
/// 2.1 mm (all with the settled admission below). The ideal IMU states 10⁻⁵ rad: nothing.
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

/// A marker's height is known well enough to stand for the others' (level markers) once its
/// variance is below this, m² (chosen: (2 cm)²).
const LEVEL_REFERENCE_VARIANCE: f64 = 4e-4;

/// The kept level height before any marker has left, m (unknown: a standard deviation far
/// beyond any rig).
const LEVEL_UNKNOWN_M: f64 = 10.0;

// Global state indices.
const D: usize = 0;
const V: usize = 1;
const BIAS: usize = 2;
const KAPPA: usize = 3;
/// The level markers' height as the last settled one left it ([`FilterSettings::level_markers_m`]):
/// when every marker has left the view (an eye lost for seconds), the markers seen next tie
/// their heights to it, which puts the displacement back where it was.
const LEVEL: usize = 4;
/// The camera's mount against the IMU, pitch (nose up) and roll (left side up), rad
/// ([`FilterSettings::mount_sigma_rad`]).
const MOUNT: [usize; 2] = [5, 6];
/// The states the motion model moves (d, v, bias, κ) and all the global ones.
const MOVING: usize = 4;
const GLOBALS: usize = 7;
/// Per marker: H, a, b, c.
const PER_MARKER: usize = 4;

/// A marker in the state.
#[derive(Debug, Clone, Copy)]
struct Slot {
    t0: f64,
    /// Frames in a row its measurements failed the gate.
    strikes: u32,
    /// Frames it was measured in.
    frames: u64,
    /// Whether it is taken to stand level with the others (level markers only).
    level: bool,
}

/// An attitude interpolated across a gap in the IMU, corrected by one frame's markers'
/// agreement (`delta`, `covariance`: [`MarkerFilter::agreement`]) under a prior of `sigma_rad`
/// on its tilt error: the markers take what the interpolation missed, as far as they see it.
pub fn across_gap(
    attitude: &UnitQuaternion<f64>,
    delta: Vector2<f64>,
    covariance: Matrix2<f64>,
    sigma_rad: f64,
) -> UnitQuaternion<f64> {
    let prior = Matrix2::identity() * sigma_rad * sigma_rad;
    let gain = (prior + covariance)
        .try_inverse()
        .map_or(Matrix2::zeros(), |i| prior * i);
    let d = gain * delta;
    corrected(attitude, [d.x, d.y])
}

/// `attitude` turned by a pitch (nose up) and roll (left side up) correction, rad.
fn corrected(attitude: &UnitQuaternion<f64>, d: [f64; 2]) -> UnitQuaternion<f64> {
    attitude * UnitQuaternion::from_euler_angles(d[1], -d[0], 0.0)
}

/// The IMU attitude's pitch and roll error, as `vision` estimates it: a Gauss–Markov process
/// (bounded by `sigma_rad`, correlated over `correlation_s`) starting at zero, updated by
/// [`MarkerFilter::agreement`] each frame — and, with it, the camera's clock against the IMU's.
///
/// A camera stamp late by τ against the IMU's clock looks the attitude up τ too late, so the
/// markers see the rig turned by −ω·τ from it (ω the body's pitch and roll rates): the same
/// agreement that measures a tilt error measures the offset wherever the body turns, and
/// nowhere else (on the bump at once, on a smooth road slowly). The offset is a random walk
/// (a drifting clock). The clocks are taken to agree until the estimate says otherwise (beyond
/// [`CLOCK_OFFSET_ENGAGE_SIGMAS`]): even a fraction of a millisecond of estimation noise moves
/// the displacement on a sharp bump (`bench bumps`, ideal IMU: 0.33 → 0.48 mm RMS median with
/// the estimate always applied). Until then the offset only listens — the tilt error is updated
/// as if the clocks agreed (a joint update let the offset take part of the tilt's signal:
/// consumer IMU 1.15 → 1.41 mm median) —; once applied, the two are estimated jointly.
///
/// Only a sharp lesson applies it: most of what the estimate knows must have come within the
/// last [`CLOCK_RECENT_S`] ([`CLOCK_RECENT_SHARE`]), as a bump's pitch gives it. What a random
/// road's gentle turning adds up over minutes is weighed with every slow error of the markers'
/// agreement treated as white, and crossed 3σ by chance: a consumer IMU's 70 s road drive had
/// 4.3 ms applied with the clocks agreeing, which quadrupled the displacement's error at the
/// body modes and turned a fault into `unknown`.
#[derive(Debug, Clone)]
pub struct AttitudeCorrection {
    pub sigma_rad: f64,
    pub correlation_s: f64,
    /// Pitch error, roll error (rad), camera clock offset (s).
    x: Vector3<f64>,
    p: Matrix3<f64>,
    last_stamp: Option<f64>,
    /// Whether the offset is applied (found significant once).
    engaged: bool,
    /// The information (1/variance) the offset gained lately, faded over [`CLOCK_RECENT_S`].
    recent_information: f64,
}

/// An agreement whose innovation's χ² (2 degrees of freedom, under the tilt's, the clock's and
/// its own covariance) is beyond this is left out, tilt and clock alike (χ²₂ at 1 − 3·10⁻⁷).
pub const AGREEMENT_OUTLIER_CHI2: f64 = 30.0;

/// How recent a lesson must be to apply the offset, s ...
pub const CLOCK_RECENT_S: f64 = 1.0;

/// ... and the share of the offset's information it must hold.
pub const CLOCK_RECENT_SHARE: f64 = 0.5;

/// The estimated offset is applied once it is this many standard deviations from 0. Chosen: on
/// the 120 runs of `bench bumps` (seeds 1–40, three IMU grades, clocks agreeing) the estimate
/// stayed within 0.38σ; at 4σ a 20 ms offset was applied too late on the bump to keep the
/// markers' heights (10 mm left after it against 0.5 mm at 3σ).
pub const CLOCK_OFFSET_ENGAGE_SIGMAS: f64 = 3.0;

/// The camera clock's offset before anything is seen, s (one standard deviation).
pub const CLOCK_OFFSET_SIGMA_S: f64 = 0.05;

/// How fast the offset may wander, s/√s (a clock drifting by 1000 ppm moves 1 ms per second).
pub const CLOCK_OFFSET_WALK: f64 = 1e-3;

/// The offset used is bounded by this, s.
pub const CLOCK_OFFSET_LIMIT_S: f64 = 0.2;

impl AttitudeCorrection {
    pub fn new(sigma_rad: f64, correlation_s: f64) -> Self {
        let mut p = Matrix3::identity() * sigma_rad * sigma_rad;
        p[(2, 2)] = CLOCK_OFFSET_SIGMA_S.powi(2);
        Self {
            sigma_rad,
            correlation_s,
            x: Vector3::zeros(),
            p,
            last_stamp: None,
            engaged: false,
            recent_information: 0.0,
        }
    }

    /// The same tilt error model, keeping the clock offset as estimated.
    pub fn with_tilt(&self, sigma_rad: f64, correlation_s: f64) -> Self {
        let mut c = Self::new(sigma_rad, correlation_s);
        c.x[2] = self.x[2];
        c.p[(2, 2)] = self.p[(2, 2)];
        c.last_stamp = self.last_stamp;
        c.engaged = self.engaged;
        c.recent_information = self.recent_information;
        c
    }

    /// The correction now (pitch nose up, roll left side up), rad.
    pub fn correction(&self) -> [f64; 2] {
        [self.x[0], self.x[1]]
    }

    /// The tilt error's covariance now (pitch, roll), rad².
    pub fn tilt_covariance(&self) -> Matrix2<f64> {
        self.p.fixed_view::<2, 2>(0, 0).into()
    }

    /// The camera clock's offset against the IMU's as estimated (positive: camera stamps
    /// late), s, its standard deviation, and whether it is applied.
    pub fn clock_estimate(&self) -> (f64, f64, bool) {
        (self.x[2], self.p[(2, 2)].sqrt(), self.engaged)
    }

    /// The offset to look the IMU up with, s: the estimate once significant, else 0.
    pub fn clock_offset(&self) -> f64 {
        if self.engaged {
            self.x[2].clamp(-CLOCK_OFFSET_LIMIT_S, CLOCK_OFFSET_LIMIT_S)
        } else {
            0.0
        }
    }

    /// Moves the estimate on to `stamp_s`.
    pub fn predict(&mut self, stamp_s: f64) {
        if let Some(t) = self.last_stamp {
            let dt = (stamp_s - t).max(0.0);
            let phi = (-dt / self.correlation_s).exp();
            let f = Matrix3::from_diagonal(&Vector3::new(phi, phi, 1.0));
            self.x = f * self.x;
            let q = self.sigma_rad.powi(2) * (1.0 - phi * phi);
            self.p = f * self.p * f
                + Matrix3::from_diagonal(&Vector3::new(q, q, CLOCK_OFFSET_WALK.powi(2) * dt));
            self.recent_information *= (-dt / CLOCK_RECENT_S).exp();
        }
        self.last_stamp = Some(stamp_s);
    }

    /// The attitude to be corrected is not measured now (interpolated across a gap in the IMU):
    /// its tilt error may be anything within `sigma_rad`, so the markers' agreement takes it.
    pub fn loosen(&mut self, sigma_rad: f64) {
        for i in 0..2 {
            if self.p[(i, i)] < sigma_rad * sigma_rad {
                self.p[(i, i)] = sigma_rad * sigma_rad;
            }
        }
    }

    /// `attitude` corrected.
    pub fn apply(&self, attitude: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
        corrected(attitude, self.correction())
    }

    /// Takes a further correction `relative` (measured on the corrected attitude, looked up at
    /// the camera stamp less [`Self::clock_offset`]) with its covariance, and the body's pitch
    /// and roll rates there (rad/s; `None`: the clock is not informed).
    pub fn update(
        &mut self,
        relative: Vector2<f64>,
        covariance: Matrix2<f64>,
        rates: Option<Vector2<f64>>,
    ) {
        // relative = (δ − δ̂) − ω·(τ − τ_used), so H = [I | −ω] and the estimate expects
        // −ω·(τ̂ − τ_used).
        let w = rates.unwrap_or_else(Vector2::zeros);
        let innovation = relative + w * (self.x[2] - self.clock_offset());
        let h = nalgebra::Matrix2x3::new(1.0, 0.0, -w[0], 0.0, 1.0, -w[1]);
        let Some(s_inv) = (h * self.p * h.transpose() + covariance).try_inverse() else {
            return;
        };
        if innovation.dot(&(s_inv * innovation)) > AGREEMENT_OUTLIER_CHI2 {
            // Neither the tilt nor the clock can have done this (a track gone to another
            // cone): taken, one frame's 0.44 rad of roll on a steep road put the offset at
            // −316 ms, applied, and every later frame looked the IMU up in its future.
            return;
        }
        let before = self.p[(2, 2)];
        if self.engaged {
            let gain = self.p * h.transpose() * s_inv;
            self.x += gain * innovation;
            self.p = (Matrix3::identity() - gain * h) * self.p;
        } else {
            // Until it is applied, the offset only listens: the tilt error is updated as if
            // the clocks agreed (the offset taking none of what the markers say from it), and
            // the offset from the same innovation, the tilt error's uncertainty counted as
            // noise — as updated: counted as it was before the update (the consistent
            // variance), a consumer's 0.01 rad drowned what the tilt left of the signal, and
            // the unit test's 20 ms were never found (0.5 ± 0.8 ms after 5 s).
            let p2: Matrix2<f64> = self.p.fixed_view::<2, 2>(0, 0).into();
            let Some(s_inv) = (p2 + covariance).try_inverse() else {
                return;
            };
            let gain = p2 * s_inv;
            let tilt = gain * relative;
            self.x[0] += tilt[0];
            self.x[1] += tilt[1];
            let p2 = (Matrix2::identity() - gain) * p2;
            self.p.fixed_view_mut::<2, 2>(0, 0).copy_from(&p2);
            let pt = self.p[(2, 2)];
            let h = -w;
            let st = (h * pt * h.transpose()) + self.p.fixed_view::<2, 2>(0, 0) + covariance;
            if let Some(st_inv) = st.try_inverse() {
                let k = st_inv * h * pt;
                self.x[2] += k.dot(&innovation);
                self.p[(2, 2)] = pt * (1.0 - k.dot(&h));
            }
        }
        self.p = (self.p + self.p.transpose()) * 0.5;
        let information = 1.0 / self.p[(2, 2)];
        self.recent_information += (information - 1.0 / before).max(0.0);
        self.engaged |= self.x[2].abs() > CLOCK_OFFSET_ENGAGE_SIGMAS * self.p[(2, 2)].sqrt()
            && self.recent_information >= CLOCK_RECENT_SHARE * information;
    }
}

/// The markers' agreement on a tilt correction: the correction and its covariance, and the
/// weighted means it is taken about.
struct Agreement {
    delta: Vector2<f64>,
    cov: Matrix2<f64>,
    y_mean: f64,
    j_mean: Vector2<f64>,
    wsum: f64,
}

/// What one frame says about a marker, under an attitude.
#[derive(Debug, Clone, Copy)]
struct Look {
    /// Forward (horizontal, along the heading) and vertical parts of the ray R·M·(x/z, y/z, 1)
    /// and of the eye offset R·e; the sine of the ray's depression.
    ray_forward: f64,
    ray_up: f64,
    eye_forward: f64,
    eye_up: f64,
    depression_sin: f64,
}

impl Look {
    fn new(p: [f64; 3], attitude: &UnitQuaternion<f64>, rig: &RigGeometry) -> Self {
        let r = attitude.to_rotation_matrix();
        let heading = {
            let x = r * Vector3::x();
            Vector3::new(x.x, x.y, 0.0).normalize()
        };
        let eye = r * rig.eye();
        let ray = r * (RigGeometry::m() * Vector3::new(p[0] / p[2], p[1] / p[2], 1.0));
        Self {
            ray_forward: ray.dot(&heading),
            ray_up: ray.z,
            eye_forward: eye.dot(&heading),
            eye_up: eye.z,
            depression_sin: -ray.z / ray.norm(),
        }
    }

    /// Slope of the height over the forward range.
    fn slope(&self) -> f64 {
        self.ray_up / self.ray_forward
    }

    /// The marker's height relative to the rig centre for forward range `forward`.
    fn height(&self, forward: f64) -> f64 {
        (forward - self.eye_forward) * self.slope() + self.eye_up
    }
}

/// The filter.
#[derive(Debug)]
pub struct MarkerFilter {
    pub settings: FilterSettings,
    x: DVector<f64>,
    p: DMatrix<f64>,
    /// Markers in the state, in block order.
    slots: Vec<(u64, Slot)>,
    last_stamp: Option<f64>,
    last_measured: Option<f64>,
    behind: BTreeSet<u64>,
    /// Markers found not to stand level with the others (a cone on the bump): their heights
    /// are their own from then on, and the agreement leaves them out.
    off_level: BTreeSet<u64>,
    /// Per marker, its agreement residuals summed (level markers only).
    level_evidence: BTreeMap<u64, Evidence>,
    /// The level markers whose evidence has been weighed and found level, as of the last
    /// agreement, and whether it could weigh any (it needs more than
    /// [`Self::AGREEING_MARKERS`]): while it can, an untried level marker waits.
    tried_level: BTreeSet<u64>,
    trying: bool,
}

/// A marker's agreement residuals (standard deviations), summed with a fading memory.
#[derive(Debug, Clone, Copy, Default)]
struct Evidence {
    sum: f64,
    weight: f64,
    frames: u64,
}

impl Evidence {
    /// The summed residuals in standard deviations of their sum.
    fn sigmas(&self) -> f64 {
        self.sum.abs() / self.weight.sqrt()
    }
}

/// The fading of [`Evidence`] per frame (chosen: a memory of about 100 frames; 0.95 and 0.98
/// found the cones on one or two of the 20 tuning bumps too late).
const LEVEL_EVIDENCE_FADE: f64 = 0.99;

impl MarkerFilter {
    pub fn new(settings: FilterSettings) -> Self {
        Self {
            settings,
            x: DVector::zeros(0),
            p: DMatrix::zeros(0, 0),
            slots: Vec::new(),
            last_stamp: None,
            last_measured: None,
            behind: BTreeSet::new(),
            off_level: BTreeSet::new(),
            level_evidence: BTreeMap::new(),
            tried_level: BTreeSet::new(),
            trying: false,
        }
    }

    /// Whether the filter has seen its first marker (settings are fixed from then on).
    pub fn started(&self) -> bool {
        self.last_stamp.is_some()
    }

    /// The camera's mount against the IMU as estimated: pitch (nose up) and roll (left side
    /// up) of the camera's axes against the IMU's, rad, and their standard deviations.
    ///
    /// The rig's geometry takes the camera's axes as the IMU's (turned by the fixed optical →
    /// IMU permutation). A real camera sits on its bracket off that by a fraction of a degree,
    /// and a calibration's principal point turns the optical axis too (0.15 px of cy on
    /// 1422 px is 0.1 mrad): a lasting tilt of the camera, which puts each marker range × angle
    /// off in height, changing as the car closes in. Estimated here, with the markers'
    /// heights and the displacement, so that what an early, rough estimate put into them is
    /// taken back out as it improves (a correction applied from outside the filter leaves it
    /// frozen in the heights: 1.5 mm on the rendered bump from 0.08 mrad of noise at the first
    /// frames).
    pub fn mount(&self) -> Option<([f64; 2], [f64; 2])> {
        self.started().then(|| {
            (
                MOUNT.map(|i| self.x[i]),
                MOUNT.map(|i| self.p[(i, i)].sqrt()),
            )
        })
    }

    /// `attitude` turned by the mount as estimated now.
    pub fn mounted(&self, attitude: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
        match self.mount() {
            Some((m, _)) => corrected(attitude, m),
            None => *attitude,
        }
    }

    /// A measurement of the mount's error: `relative` is what the markers' agreement found
    /// on the attitude turned by the mount as estimated ([`Self::mounted`]), with covariance
    /// `covariance` (add what else the agreement's correction may stand for, e.g. the IMU's own
    /// tilt error). Nothing before the filter has started or without a mount to estimate.
    pub fn observe_mount(&mut self, relative: Vector2<f64>, covariance: Matrix2<f64>) {
        if !self.started() || self.settings.mount_sigma_rad <= 0.0 {
            return;
        }
        let n = self.x.len();
        let ph = DMatrix::from_fn(n, 2, |i, j| self.p[(i, MOUNT[j])]);
        let s = Matrix2::from_fn(|i, j| self.p[(MOUNT[i], MOUNT[j])]) + covariance;
        let Some(s_inv) = s.try_inverse() else {
            return;
        };
        let s_inv = DMatrix::from_fn(2, 2, |i, j| s_inv[(i, j)]);
        let gain = &ph * s_inv;
        self.x += &gain * DVector::from_column_slice(relative.as_slice());
        self.p -= &gain * ph.transpose();
        let sym = (&self.p + self.p.transpose()) * 0.5;
        self.p = sym;
    }

    fn start(&mut self) {
        let s = &self.settings;
        self.x = DVector::zeros(GLOBALS);
        let var = [
            1e-12,
            0.01f64.powi(2),
            s.bias_sigma.powi(2),
            s.pitch_shift_sigma.powi(2),
            LEVEL_UNKNOWN_M.powi(2),
            s.mount_sigma_rad.powi(2),
            s.mount_sigma_rad.powi(2),
        ];
        self.p = DMatrix::from_diagonal(&DVector::from_row_slice(&var));
        self.slots.clear();
    }

    /// The slot of marker `id` (a frame sees about ten).
    fn slot_of(&self, id: u64) -> Option<usize> {
        self.slots.iter().position(|(s, _)| *s == id)
    }

    /// Forward range of the marker whose block starts at `b`, `tau` after its first frame,
    /// under state `x`.
    fn modelled_range(x: &DVector<f64>, b: usize, tau: f64, theta_sin: f64) -> f64 {
        x[b + 1] + x[b + 2] * tau + x[b + 3] * tau * tau + x[KAPPA] * theta_sin
    }

    fn block(&self, k: usize) -> usize {
        GLOBALS + PER_MARKER * k
    }

    /// The settled level marker among those `chosen` whose height is known best.
    fn best_level_marker(&self, chosen: impl Fn(u64) -> bool) -> Option<usize> {
        (0..self.slots.len())
            .filter(|&k| {
                let (id, slot) = &self.slots[k];
                slot.level && slot.frames >= self.settings.settle_frames && chosen(*id)
            })
            .min_by(|&a, &b| {
                let (a, b) = (self.block(a), self.block(b));
                self.p[(a, a)].total_cmp(&self.p[(b, b)])
            })
    }

    /// Drops the markers no longer tracked (marginalising them out). Where the last settled
    /// level marker leaves, its height is kept as the level height first.
    fn forget(&mut self, live: &BTreeSet<u64>) {
        self.off_level.retain(|id| live.contains(id));
        self.level_evidence.retain(|id, _| live.contains(id));
        if self.best_level_marker(|id| live.contains(&id)).is_none()
            && let Some(k) = self.best_level_marker(|id| !live.contains(&id))
        {
            let b = self.block(k);
            self.x[LEVEL] = self.x[b];
            for j in 0..self.x.len() {
                self.p[(LEVEL, j)] = self.p[(b, j)];
                self.p[(j, LEVEL)] = self.p[(j, b)];
            }
            self.p[(LEVEL, LEVEL)] = self.p[(b, b)];
        }
        let mut k = self.slots.len();
        while k > 0 {
            k -= 1;
            if !live.contains(&self.slots[k].0) {
                self.remove_slot(k);
            }
        }
    }

    /// Marker `k` does not stand level with the others: it is no longer taken as level (new
    /// markers do not tie to it, the agreement leaves it out). Its height stays as learnt: a
    /// cone on the bump that entered tied to a level one fails the gate and comes back with
    /// its own; made uncertain instead, a level marker wrongly found out re-learns it, and the
    /// output steps by millimetres (the demo's 5 km/h run: 0.66 against 0.40 mm RMS).
    fn release(&mut self, k: usize) {
        self.slots[k].1.level = false;
        self.off_level.insert(self.slots[k].0);
    }

    /// A level marker whose summed agreement residuals ([`Evidence`]) reach this many
    /// standard deviations stands elsewhere (a cone on the bump): it is left out of the
    /// agreement for good and no new marker ties its height to it (chosen).
    pub const LEVEL_RELEASE_SIGMAS: f64 = 5.0;

    /// A level marker whose summed agreement residuals are beyond this many standard
    /// deviations sits out the agreement's fit until they fall back (chosen).
    pub const LEVEL_SUSPECT_SIGMAS: f64 = 3.0;

    fn remove_slot(&mut self, k: usize) {
        let at = self.block(k);
        self.x = self.x.clone().remove_rows(at, PER_MARKER);
        self.p = self
            .p
            .clone()
            .remove_rows(at, PER_MARKER)
            .remove_columns(at, PER_MARKER);
        self.slots.remove(k);
    }

    /// Adds a marker with its height near `height_guess` and range near `range_guess`, both
    /// loosely.
    fn enter(&mut self, id: u64, t0: f64, height_guess: f64, range_guess: f64) {
        let n = self.x.len();
        let mut x = self.x.clone().resize_vertically(n + PER_MARKER, 0.0);
        x[n] = height_guess;
        x[n + 1] = range_guess;
        // Every marker closes in at the car's speed: a new one starts from what the others
        // say of it (weighted by their certainty), if they know.
        let mut sd = [1.0, 5.0, 30.0, 3.0];
        let (mut num, mut den) = ([0.0; 2], [0.0; 2]);
        for k in 0..self.slots.len() {
            let b = self.block(k);
            for i in 0..2 {
                let var = self.p[(b + 2 + i, b + 2 + i)];
                if var < 1.0 {
                    num[i] += self.x[b + 2 + i] / var;
                    den[i] += 1.0 / var;
                }
            }
        }
        for i in 0..2 {
            if den[i] > 0.0 {
                x[n + 2 + i] = num[i] / den[i];
                sd[2 + i] = [2.0, 1.0][i];
            }
        }
        let mut p = self.p.clone().resize(n + PER_MARKER, n + PER_MARKER, 0.0);
        for (i, sd) in sd.into_iter().enumerate() {
            p[(n + i, n + i)] = sd * sd;
        }
        // Level markers: the new one's height is the best-known settled level marker's — or,
        // with none in view, the kept level height — give or take the spread (a copy of its
        // row and column, plus the spread on the diagonal), so that a tilt error of the moment
        // it enters is not frozen into its height.
        let level = self.settings.level_markers_m.is_some() && !self.off_level.contains(&id);
        if let Some(spread) = self.settings.level_markers_m.filter(|_| level) {
            let reference = self
                .best_level_marker(|_| true)
                .map(|k| self.block(k))
                .or(Some(LEVEL))
                .filter(|b| self.p[(*b, *b)] < LEVEL_REFERENCE_VARIANCE);
            if let Some(b) = reference {
                x[n] = self.x[b];
                for j in 0..n {
                    p[(n, j)] = self.p[(b, j)];
                    p[(j, n)] = self.p[(j, b)];
                }
                p[(n, n)] = self.p[(b, b)] + spread * spread;
            }
        }
        self.x = x;
        self.p = p;
        self.slots.push((
            id,
            Slot {
                t0,
                strikes: 0,
                frames: 0,
                level,
            },
        ));
    }

    fn predict(&mut self, dt: f64, motion: Option<VerticalMotion>) {
        let s = self.settings;
        let n = self.x.len();
        // x_d += v·dt + dd − bias·dt²/2, x_v += dv − bias·dt.
        let (dv, dd, q) = match motion {
            Some(m) => (m.dv_m_s, m.dd_m, s.accel_noise.powi(2)),
            None => (0.0, 0.0, s.free_accel_noise.powi(2)),
        };
        // F differs from the identity only in the moving block.
        let mut fg = Matrix4::<f64>::identity();
        fg[(D, V)] = dt;
        if motion.is_some() {
            fg[(D, BIAS)] = -dt * dt / 2.0;
            fg[(V, BIAS)] = -dt;
        }
        let x = &mut self.x;
        x[D] += dt * x[V] + dd + fg[(D, BIAS)] * x[BIAS];
        x[V] += dv + fg[(V, BIAS)] * x[BIAS];
        // P ← F P Fᵀ: only the moving rows and columns change.
        let top = fg * self.p.view((0, 0), (MOVING, n));
        self.p.view_mut((0, 0), (MOVING, n)).copy_from(&top);
        let left = self.p.view((0, 0), (n, MOVING)) * fg.transpose();
        self.p.view_mut((0, 0), (n, MOVING)).copy_from(&left);
        let p = &mut self.p;
        p[(D, D)] += q * dt.powi(3) / 3.0;
        p[(D, V)] += q * dt * dt / 2.0;
        p[(V, D)] += q * dt * dt / 2.0;
        p[(V, V)] += q * dt;
        p[(BIAS, BIAS)] += s.bias_walk.powi(2) * dt;
    }

    /// P·hᵀ and the innovation variance h·P·hᵀ + r of a measurement row (sparse).
    fn project(&self, row: &[(usize, f64)], r: f64) -> (DVector<f64>, f64) {
        let mut ph = DVector::<f64>::zeros(self.x.len());
        for &(j, h) in row {
            ph.axpy(h, &self.p.column(j), 1.0);
        }
        let s = row.iter().map(|&(j, h)| h * ph[j]).sum::<f64>() + r;
        (ph, s)
    }

    fn gated(&self, innovation: f64, s: f64) -> bool {
        innovation * innovation > self.settings.gate_sigmas.powi(2) * s
    }

    /// The Kalman update for one scalar measurement.
    fn apply(&mut self, ph: &DVector<f64>, s: f64, innovation: f64) {
        let k = ph / s;
        self.x.axpy(innovation, &k, 1.0);
        self.p.ger(-1.0, &k, ph, 1.0);
    }

    /// The pitch and roll correction (nose up, left side up; rad) of `attitude` that makes the
    /// markers seen now agree, with its covariance — the displacement eliminated, so only their
    /// spread in range and sideways informs it. With [`FilterSettings::level_markers_m`] they
    /// agree on one common height (an absolute tilt measurement; markers that stand out are left
    /// out one by one), otherwise each settled marker on its learnt height (only changes of the
    /// tilt show). `None` with fewer than [`Self::AGREEING_MARKERS`] of them or no spread.
    pub fn agreement(
        &mut self,
        stamp_s: f64,
        tracks: &[Track],
        seen_now: &BTreeSet<u64>,
        attitude: &UnitQuaternion<f64>,
        rig: &RigGeometry,
    ) -> Option<(Vector2<f64>, Matrix2<f64>)> {
        let theta_sin = pitch_up(attitude).sin();
        let beta = self.settings.centroid_drop_m;
        let eps = 1e-6;
        // (y, ∂y/∂δ, weight) per marker: y = H − h − β·sin ε, which is d for every marker
        // (for level markers y = −h − β·sin ε = d − H, H their common height).
        let mut rows: Vec<(f64, Vector2<f64>, f64)> = Vec::new();
        let mut ids: Vec<u64> = Vec::new();
        let mut evidence_rows: Vec<(f64, Vector2<f64>, f64)> = Vec::new();
        let level = self.settings.level_markers_m;
        for t in tracks
            .iter()
            .filter(|t| seen_now.contains(&t.id) && !self.off_level.contains(&t.id))
        {
            let obs = t.last().marker;
            if rig.clipped(&obs.left) || rig.clipped(&obs.right) {
                continue;
            }
            let z = obs.position_m[2];
            let sigma = z * self.settings.pixel_sigma / rig.focal_px;
            // Height, forward range (None: from this frame's disparity under the attitude
            // tried) and the variance they add. Level markers share one height (0 here: the
            // common height goes with the displacement) and take the frame's own range, so
            // nothing the filter learnt under earlier corrections feeds back; otherwise each
            // settled marker's own height and modelled range.
            let (height, modelled, variance) = match level {
                Some(spread) => {
                    if t.seen < self.settings.min_frames {
                        continue;
                    }
                    let sigma_f =
                        z * z * self.settings.disparity_sigma / (rig.focal_px * rig.baseline_m);
                    let slope = Look::new(obs.position_m, attitude, rig).slope();
                    (0.0, None, spread * spread + (sigma_f * slope).powi(2))
                }
                None => {
                    let Some(k) = self.slot_of(t.id) else {
                        continue;
                    };
                    if self.slots[k].1.frames < self.settings.settle_frames {
                        continue;
                    }
                    let b = self.block(k);
                    let tau = stamp_s - self.slots[k].1.t0;
                    let f = Self::modelled_range(&self.x, b, tau, theta_sin);
                    (self.x[b], Some(f), self.p[(b, b)])
                }
            };
            let row = |modelled: Option<f64>, variance: f64| {
                let y = |q: &UnitQuaternion<f64>| {
                    let look = Look::new(obs.position_m, q, rig);
                    let range = modelled.unwrap_or(z * look.ray_forward + look.eye_forward);
                    height - look.height(range) - beta * look.depression_sin
                };
                let y0 = y(attitude);
                let j = Vector2::new(
                    (y(&corrected(attitude, [eps, 0.0])) - y0) / eps,
                    (y(&corrected(attitude, [0.0, eps])) - y0) / eps,
                );
                (y0, j, 1.0 / (sigma * sigma + variance))
            };
            rows.push(row(modelled, variance));
            ids.push(t.id);
            // Whether a level marker stands level is weighed on the filter's range for it
            // (fitted over its frames, far better than one frame's disparity; it does not
            // depend on the tilt) where it has one.
            if let Some(spread) = level {
                let modelled = self.slot_of(t.id).and_then(|k| {
                    let slot = &self.slots[k].1;
                    (slot.frames >= self.settings.min_frames).then(|| {
                        let b = self.block(k);
                        let tau = stamp_s - slot.t0;
                        let h = [
                            (b + 1, 1.0),
                            (b + 2, tau),
                            (b + 3, tau * tau),
                            (KAPPA, theta_sin),
                        ];
                        let var: f64 = h
                            .iter()
                            .flat_map(|&(i, hi)| h.iter().map(move |&(j, hj)| (i, j, hi * hj)))
                            .map(|(i, j, w)| w * self.p[(i, j)])
                            .sum();
                        (Self::modelled_range(&self.x, b, tau, theta_sin), var)
                    })
                });
                evidence_rows.push(match modelled {
                    Some((f, var)) => {
                        let slope = Look::new(obs.position_m, attitude, rig).slope();
                        row(Some(f), spread * spread + var * slope * slope)
                    }
                    None => *rows.last().expect("just pushed"),
                });
            }
        }
        let fit = |rows: &[(f64, Vector2<f64>, f64)]| -> Option<Agreement> {
            let wsum: f64 = rows.iter().map(|r| r.2).sum();
            let y_mean = rows.iter().map(|r| r.0 * r.2).sum::<f64>() / wsum;
            let j_mean = rows.iter().map(|r| r.1 * r.2).sum::<Vector2<f64>>() / wsum;
            let (mut a, mut g) = (Matrix2::zeros(), Vector2::zeros());
            for (y, j, w) in rows {
                let dj = j - j_mean;
                a += dj * dj.transpose() * *w;
                g += dj * (y - y_mean) * *w;
            }
            let cov = a.try_inverse()?;
            Some(Agreement {
                delta: -(cov * g),
                cov,
                y_mean,
                j_mean,
                wsum,
            })
        };
        // Each marker against the common height the others agree on (left out of the fit, so
        // that a marker off the level cannot tilt the fit towards itself — with the cones
        // alternating sides, one high cone is otherwise half absorbed by a roll): its residual
        // in standard deviations.
        let left_out = |rows: &[(f64, Vector2<f64>, f64)], k: usize| -> Option<f64> {
            let mut others = rows.to_vec();
            let (y, j, w) = others.swap_remove(k);
            let f = fit(&others)?;
            let dj = j - f.j_mean;
            let residual = (y - f.y_mean) + dj.dot(&f.delta);
            let variance = 1.0 / w + 1.0 / f.wsum + (dj.transpose() * f.cov * dj)[0];
            Some(residual / variance.sqrt())
        };
        if level.is_some() && rows.len() > Self::AGREEING_MARKERS {
            // One frame's residual is a few standard deviations at most (its ranges come from
            // its own disparities); a cone off the level stands out the same way frame after
            // frame, so the residuals are summed per marker (fading over ~100 frames).
            let scores: Vec<(usize, f64)> = (0..rows.len())
                .filter_map(|k| left_out(&evidence_rows, k).map(|z| (k, z)))
                .collect();
            let mut worst: Option<(usize, f64)> = None;
            for (k, z) in scores {
                let e = self.level_evidence.entry(ids[k]).or_default();
                e.sum = LEVEL_EVIDENCE_FADE * e.sum + z;
                e.weight = LEVEL_EVIDENCE_FADE * e.weight + 1.0;
                e.frames += 1;
                let stat = e.sigmas();
                if e.frames >= self.settings.min_frames
                    && stat > Self::LEVEL_RELEASE_SIGMAS
                    && worst.is_none_or(|w| stat > w.1)
                {
                    worst = Some((k, stat));
                }
            }
            if let Some((k, _)) = worst {
                let id = ids[k];
                match self.slot_of(id) {
                    Some(slot) if self.slots[slot].1.level => self.release(slot),
                    _ => {
                        self.off_level.insert(id);
                    }
                }
            }
            self.trying = true;
            self.tried_level.clear();
            // Only markers with evidence enough to have been found out take part, in the fit
            // and in the filter: settled ([`FilterSettings::settle_frames`]). One frame's
            // residual of a cone on a 30 mm bump 10 m ahead is about 1.5σ, so it takes a dozen
            // frames to reach [`Self::LEVEL_RELEASE_SIGMAS`]; admitted after three, it tilted
            // the correction by 3 mrad first (`bench bumps` seed 36: 16 mm RMS). (The filter
            // taking markers after three frames while the fit waits: the demo's 5 km/h
            // `vision` 0.54 mm RMS against 0.18.) None under suspicion (its evidence beyond
            // [`Self::LEVEL_SUSPECT_SIGMAS`]) takes part.
            let mut k = rows.len();
            while k > 0 {
                k -= 1;
                let (tried, suspect) =
                    self.level_evidence
                        .get(&ids[k])
                        .map_or((false, false), |e| {
                            (
                                e.frames >= self.settings.settle_frames,
                                e.sigmas() > Self::LEVEL_SUSPECT_SIGMAS,
                            )
                        });
                if suspect || !tried || self.off_level.contains(&ids[k]) {
                    rows.swap_remove(k);
                    ids.swap_remove(k);
                } else {
                    self.tried_level.insert(ids[k]);
                }
            }
        } else {
            self.trying = false;
        }
        loop {
            if rows.len() < Self::AGREEING_MARKERS {
                return None;
            }
            let all = fit(&rows)?;
            if level.is_none() {
                return Some((all.delta, all.cov));
            }
            let Some((worst, score)) = (0..rows.len())
                .filter_map(|k| left_out(&rows, k).map(|z| (k, z.abs())))
                .max_by(|a, b| a.1.total_cmp(&b.1))
            else {
                return Some((all.delta, all.cov));
            };
            if score <= Self::LEVEL_GATE_SIGMAS {
                return Some((all.delta, all.cov));
            }
            rows.swap_remove(worst);
        }
    }

    /// A marker further than this many standard deviations from the common height of
    /// [`FilterSettings::level_markers_m`] is left out of the agreement (chosen).
    pub const LEVEL_GATE_SIGMAS: f64 = 4.0;

    /// Markers needed for [`Self::agreement`].
    pub const AGREEING_MARKERS: usize = 4;

    /// The displacement at `stamp_s` from this frame's tracks (those seen in it), the IMU
    /// attitude at the frame's stamp and the accelerometer's motion since the previous frame.
    pub fn update(
        &mut self,
        stamp_s: f64,
        tracks: &[Track],
        seen_now: &BTreeSet<u64>,
        attitude: &UnitQuaternion<f64>,
        motion: Option<VerticalMotion>,
        rig: &RigGeometry,
    ) -> (Option<f64>, Flags) {
        let mut flags = Flags::default();
        let usable: Vec<&Track> = tracks
            .iter()
            .filter(|t| seen_now.contains(&t.id) && t.seen >= self.settings.min_frames)
            .filter(|t| {
                // Level markers wait until the agreement has tried them (a cone on the bump
                // would pull the common height until found out).
                self.settings.level_markers_m.is_none()
                    || !self.trying
                    || self.tried_level.contains(&t.id)
                    || self.off_level.contains(&t.id)
            })
            .filter(|t| {
                let m = t.last().marker;
                !rig.clipped(&m.left) && !rig.clipped(&m.right)
            })
            .collect();
        match self.last_stamp {
            None if usable.is_empty() => {
                flags.marker_lost = true;
                return (None, flags);
            }
            None => self.start(),
            Some(t) => self.predict((stamp_s - t).max(0.0), motion),
        }
        self.last_stamp = Some(stamp_s);
        let live: BTreeSet<u64> = tracks.iter().map(|t| t.id).collect();
        self.forget(&live);
        // Rays are turned by the mount as estimated now, and each height row carries its
        // slope against the mount's error.
        let mount_at = MOUNT.map(|i| self.x[i]);
        let estimate_mount = self.settings.mount_sigma_rad > 0.0;
        let attitude = &corrected(attitude, mount_at);
        let theta_sin = pitch_up(attitude).sin();
        let beta = self.settings.centroid_drop_m;
        let mut measured = BTreeSet::new();
        for t in usable {
            let obs = t.last().marker;
            let p = obs.position_m;
            let edge = rig.edge_weight(obs.left.u, obs.left.v);
            if edge < 0.05 {
                continue;
            }
            let look = Look::new(p, attitude, rig);
            let range = p[2] * look.ray_forward + look.eye_forward;
            let k = match self.slot_of(t.id) {
                Some(k) => k,
                None => {
                    let guess = self.x[D] + look.height(range) + beta * look.depression_sin;
                    self.enter(t.id, stamp_s, guess, range - self.x[KAPPA] * theta_sin);
                    self.slots.len() - 1
                }
            };
            let b = self.block(k);
            let tau = stamp_s - self.slots[k].1.t0;
            let basis = [1.0, tau, tau * tau];
            let modelled = |x: &DVector<f64>| Self::modelled_range(x, b, tau, theta_sin);
            // Range from the disparity: f(τ) = range.
            let z = p[2];
            let sigma_f = (z * z * self.settings.disparity_sigma / (rig.focal_px * rig.baseline_m))
                .max(0.01)
                / edge;
            let mut range_row: Vec<(usize, f64)> = basis
                .iter()
                .enumerate()
                .map(|(i, e)| (b + 1 + i, *e))
                .collect();
            range_row.push((KAPPA, theta_sin));
            // Rigid body: 0 = H − d − h(ray, f) − β·sin ε.
            let slope = look.slope();
            let mut height_row: Vec<(usize, f64)> = vec![(b, 1.0), (D, -1.0)];
            height_row.extend(
                basis
                    .iter()
                    .enumerate()
                    .map(|(i, e)| (b + 1 + i, -slope * e)),
            );
            height_row.push((KAPPA, -slope * theta_sin));
            // ∂(h + β·sin ε)/∂mount at the modelled range, by differences.
            let mount_slope = if estimate_mount {
                let f_hat = modelled(&self.x);
                let seen = |m: [f64; 2]| {
                    let l = Look::new(p, &corrected(attitude, m), rig);
                    l.height(f_hat) + beta * l.depression_sin
                };
                let at = seen([0.0, 0.0]);
                let eps = 1e-6;
                [(seen([eps, 0.0]) - at) / eps, (seen([0.0, eps]) - at) / eps]
            } else {
                [0.0, 0.0]
            };
            if estimate_mount {
                height_row.extend(MOUNT.iter().zip(mount_slope).map(|(&i, j)| (i, -j)));
            }
            let sigma_h = (z * self.settings.pixel_sigma / rig.focal_px / edge)
                .hypot(z * self.settings.tilt_noise_rad);
            let height_innovation = |x: &DVector<f64>| {
                let f_hat = modelled(x);
                let mount_step: f64 = (0..2)
                    .map(|i| mount_slope[i] * (x[MOUNT[i]] - mount_at[i]))
                    .sum();
                -(x[b] - x[D] - look.height(f_hat) - mount_step - beta * look.depression_sin)
            };
            // Both must pass the gate before either is used.
            let range_innovation = range - modelled(&self.x);
            let (ph_f, s_f) = self.project(&range_row, sigma_f * sigma_f);
            let s_h = self.project(&height_row, sigma_h * sigma_h).1;
            if self.gated(range_innovation, s_f) || self.gated(height_innovation(&self.x), s_h) {
                self.slots[k].1.strikes += 1;
                if self.slots[k].1.strikes >= self.settings.strikes {
                    self.remove_slot(k);
                }
                continue;
            }
            self.slots[k].1.strikes = 0;
            self.slots[k].1.frames += 1;
            self.apply(&ph_f, s_f, range_innovation);
            let (ph_h, s_h) = self.project(&height_row, sigma_h * sigma_h);
            let innovation = height_innovation(&self.x);
            self.apply(&ph_h, s_h, innovation);
            measured.insert(t.id);
        }
        // Keep P symmetric against round-off.
        let sym = (&self.p + self.p.transpose()) * 0.5;
        self.p = sym;
        if measured.is_empty() {
            flags.marker_lost = true;
        } else {
            self.last_measured = Some(stamp_s);
        }
        if !measured.is_empty() && !self.behind.is_empty() && measured != self.behind {
            flags.handover = true;
        }
        if !measured.is_empty() {
            self.behind = measured;
        }
        let fresh = self
            .last_measured
            .is_some_and(|t| stamp_s - t <= self.settings.coast_s);
        (fresh.then(|| self.x[D]), flags)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Across a gap the markers' agreement corrects the interpolated attitude as far as its
    /// covariance against the prior allows: all of a sharp one, none of one that says nothing.
    #[test]
    fn an_attitude_across_a_gap_takes_the_markers_tilt_as_far_as_they_see_it() {
        let level = UnitQuaternion::identity();
        let delta = Vector2::new(0.004, -0.002);
        let sharp = across_gap(&level, delta, Matrix2::identity() * 1e-12, 0.01);
        let [pitch, roll] = tilt_of(&sharp);
        assert!((pitch - 0.004).abs() < 1e-8 && (roll + 0.002).abs() < 1e-8);
        // As uncertain as the prior: half of it.
        let even = across_gap(&level, delta, Matrix2::identity() * 1e-4, 0.01);
        assert!((tilt_of(&even)[0] - 0.002).abs() < 1e-8);
        let blind = across_gap(&level, delta, Matrix2::identity() * 1e6, 0.01);
        assert!(tilt_of(&blind)[0].abs() < 1e-9);
    }

    /// Pitch (nose up) and roll (left side up) of `q`, as [`corrected`] turns them.
    fn tilt_of(q: &UnitQuaternion<f64>) -> [f64; 2] {
        let (roll, pitch, _) = q.euler_angles();
        [-pitch, roll]
    }

    /// The clock estimate on the corrections a body pitching at 1.5 Hz (0.2 rad/s) gives when
    /// the camera's stamps are `late_s` late, with 0.5 mrad of noise, at 90 Hz.
    fn clock_run(late_s: f64, frames: usize) -> AttitudeCorrection {
        clock_run_pitching(late_s, frames, 0.2, 0.01)
    }

    /// The same, the body pitching at `rate` rad/s, the IMU's tilt error within `tilt_rad`.
    fn clock_run_pitching(
        late_s: f64,
        frames: usize,
        rate: f64,
        tilt_rad: f64,
    ) -> AttitudeCorrection {
        let mut c = AttitudeCorrection::new(tilt_rad, 5.0);
        let mut rng = 0x9e37_79b9_7f4a_7c15u64;
        let mut noise = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            ((rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.5e-3 * 12f64.sqrt()
        };
        for k in 0..frames {
            let t = k as f64 / 90.0;
            c.predict(t);
            let w = Vector2::new(rate * (2.0 * std::f64::consts::PI * 1.5 * t).cos(), 0.0);
            // The markers see the true tilt (none) less the correction, and the lag.
            let [p, r] = c.correction();
            let relative = Vector2::new(noise() - p, noise() - r) - w * (late_s - c.clock_offset());
            c.update(relative, Matrix2::identity() * 0.25e-6, Some(w));
        }
        c
    }

    #[test]
    fn a_late_camera_clock_is_found_where_the_body_turns_and_then_applied() {
        let c = clock_run(0.02, 450);
        let (estimate, sd, applied) = c.clock_estimate();
        assert!(applied, "{estimate} ± {sd}");
        assert!((estimate - 0.02).abs() < 2.0 * sd, "{estimate} ± {sd}");
        assert!(sd < 5e-3, "{estimate} ± {sd}");
        assert!((c.clock_offset() - estimate).abs() < 1e-12);
    }

    #[test]
    fn a_clock_offset_learnt_only_slowly_is_reported_but_not_applied() {
        // A gentle road's turning (0.01 rad/s), an IMU that knows its tilt: a minute shows
        // 20 ms, but no moment does.
        let c = clock_run_pitching(0.02, 90 * 60, 0.01, 1e-4);
        let (estimate, sd, applied) = c.clock_estimate();
        assert!(estimate.abs() > 3.0 * sd, "{estimate} ± {sd}");
        assert!(!applied, "{estimate} ± {sd}");
        assert_eq!(c.clock_offset(), 0.0);
    }

    #[test]
    fn an_agreement_neither_tilt_nor_clock_explains_is_left_out() {
        // Half a second of a gently turning body, then one frame's 0.44 rad of roll (the steep
        // road's frame that once put the offset at −316 ms).
        let mut c = AttitudeCorrection::new(0.01, 5.0);
        let rates = Some(Vector2::new(0.02, 0.04));
        for k in 0..45 {
            c.predict(k as f64 / 90.0);
            c.update(Vector2::zeros(), Matrix2::identity() * 4e-6, rates);
        }
        c.predict(0.5);
        c.update(
            Vector2::new(5e-4, 0.44),
            Matrix2::identity() * 2.25e-4,
            rates,
        );
        let (estimate, sd, applied) = c.clock_estimate();
        assert!(!applied && estimate.abs() < 1e-3, "{estimate} ± {sd}");
        assert!(c.correction()[1].abs() < 1e-3, "{:?}", c.correction());
    }

    #[test]
    fn clocks_that_agree_are_left_alone() {
        let c = clock_run(0.0, 450);
        let (estimate, sd, applied) = c.clock_estimate();
        assert!(!applied, "{estimate} ± {sd}");
        assert_eq!(c.clock_offset(), 0.0);
        assert!(estimate.abs() < 3.0 * sd, "{estimate} ± {sd}");
    }
}
