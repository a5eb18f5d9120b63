//! The IMU attitude's pitch and roll error as `vision` estimates it from the markers' agreement,
//! with the camera's clock offset against the IMU's; and an attitude carried across an IMU gap.

use super::*;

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
pub(super) fn corrected(attitude: &UnitQuaternion<f64>, d: [f64; 2]) -> UnitQuaternion<f64> {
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
/// the displacement on a sharp bump. Until then the offset only listens — the tilt error is
/// updated as if the clocks agreed (a joint update lets the offset take part of the tilt's
/// signal) —; once applied, the two are estimated jointly.
///
/// Only a sharp lesson applies it: most of what the estimate knows must have come within the
/// last [`CLOCK_RECENT_S`] ([`CLOCK_RECENT_SHARE`]), as a bump's pitch gives it. What a random
/// road's gentle turning adds up over minutes is weighed with every slow error of the markers'
/// agreement treated as white, and can cross 3σ by chance with the clocks agreeing. The
/// figures behind each of these: docs/results/2026-12-22-constants.md#the-camera-clock-offset.
#[derive(Debug, Clone)]
pub struct AttitudeCorrection {
    /// Standard deviation that bounds the tilt error, rad.
    pub sigma_rad: f64,
    /// Correlation time of the tilt error, s.
    pub correlation_s: f64,
    /// Pitch error, roll error (rad), camera clock offset (s).
    pub(super) x: Vector3<f64>,
    pub(super) p: Matrix3<f64>,
    pub(super) last_stamp: Option<f64>,
    /// Whether the offset is applied (found significant once).
    pub(super) engaged: bool,
    /// The information (1/variance) the offset gained lately, faded over [`CLOCK_RECENT_S`].
    pub(super) recent_information: f64,
}

/// An agreement whose innovation's χ² (2 degrees of freedom, under the tilt's, the clock's and
/// its own covariance) is beyond this is left out, tilt and clock alike (χ²₂ at 1 − 3·10⁻⁷).
pub const AGREEMENT_OUTLIER_CHI2: f64 = 30.0;

/// How recent a lesson must be to apply the offset, s ...
pub const CLOCK_RECENT_S: f64 = 1.0;

/// ... and the share of the offset's information it must hold.
pub const CLOCK_RECENT_SHARE: f64 = 0.5;

/// The estimated offset is applied once it is this many standard deviations from 0. Chosen on
/// the bump family with the clocks agreeing (never applied by chance there) and with a 20 ms
/// offset (applied early enough on the bump to keep the markers' heights, which 4σ is not):
/// docs/results/2026-12-22-constants.md#the-camera-clock-offset.
pub const CLOCK_OFFSET_ENGAGE_SIGMAS: f64 = 3.0;

/// The camera clock's offset before anything is seen, s (one standard deviation).
pub const CLOCK_OFFSET_SIGMA_S: f64 = 0.05;

/// How fast the offset may wander, s/√s (a clock drifting by 1000 ppm moves 1 ms per second).
pub const CLOCK_OFFSET_WALK: f64 = 1e-3;

/// The offset used is bounded by this, s.
pub const CLOCK_OFFSET_LIMIT_S: f64 = 0.2;

impl AttitudeCorrection {
    /// A correction starting at zero tilt error and zero clock offset, the offset's prior
    /// [`CLOCK_OFFSET_SIGMA_S`].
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
            // cone): taken, one such frame can put the offset hundreds of milliseconds off,
            // and every later frame would look the IMU up in its future.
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
            // variance), a consumer IMU's tilt uncertainty drowns what the tilt leaves of the
            // signal, and the offset is not found.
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
