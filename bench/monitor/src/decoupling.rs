//! Kinematic decoupling: the camera's vertical displacement from the tracked stereo markers and
//! the IMU attitude.
//!
//! Frames: the left eye's optical frame (x right, y down, z forward); the IMU frame (x forward,
//! y left, z up), which is the rig's, with the left eye B/2 to its left; the IMU attitude is
//! world ← IMU (yaw may drift: only its tilt is used). The displacement is that of the rig centre
//! (the IMU), upwards positive, from the first frame with a marker.
//!
//! * `exact` and `vision` ([`filter`]): one Kalman filter over the rig's vertical motion (driven
//!   by the accelerometer) and the markers in view (each a fixed height and a smooth range),
//!   fed by the rigid-body relation between a marker's ray, its range and the IMU attitude;
//!   `vision` also estimates the IMU attitude's pitch and roll error, which markers at several
//!   depths make observable (a rotation moves each marker's height by its range times the
//!   angle, a translation all alike).
//! * [`Paper`]: equations (3)–(4) with the scale of (5)–(7) as printed, on one marker at a time
//!   (the nearest, "Frame 1"; the next takes over when it leaves). Conventions: θ is the pitch
//!   from the IMU, nose up positive (the paper's counterclockwise); `Yw1` is the marker's height
//!   above the optical axis at the reference time, `D` its depth at the reference time, `Yw2`
//!   its distance from the axis now — below the axis positive in eq. (3) (used while θ ≥ 0, front
//!   lifted, paper Fig. 7), above the axis positive in eq. (4) (θ < 0, rear lifted, Fig. 8) — and
//!   `k` of eq. (6) is the field of view's height over distance, `H/l` = sensor height / focal
//!   length. Taken literally, (4)'s rotation term adds to the apparent motion instead of
//!   removing it (2·D·tan θ of error, metres at 10 m), and `k` scales the result by ≈ 0.34:
//!   the method is reported as measured.

mod filter;

use std::collections::BTreeSet;

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde::Serialize;

pub use filter::{AttitudeCorrection, FilterSettings, MarkerFilter, across_gap};

use crate::vision::tracking::Track;

/// Per-sample quality flags.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Flags {
    /// No usable marker: no displacement this frame.
    pub marker_lost: bool,
    /// The set of markers behind the output changed this frame.
    pub handover: bool,
    /// The attitude was interpolated across a gap in the IMU stream.
    pub imu_gap: bool,
}

/// The rig: eye offset and the paper's field-of-view scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigGeometry {
    /// Stereo baseline, m.
    pub baseline_m: f64,
    /// Vertical focal length fy, pixels.
    pub focal_px: f64,
    /// Image width, pixels.
    pub width_px: f64,
    /// Image height, pixels.
    pub height_px: f64,
}

impl RigGeometry {
    /// A marker's weight fades to 0 within this many pixels of the image border, so that one
    /// leaving the view hands over without a step.
    pub const EDGE_FADE_PX: f64 = 40.0;

    fn edge_weight(&self, u: f64, v: f64) -> f64 {
        let d = u
            .min(self.width_px - 1.0 - u)
            .min(v)
            .min(self.height_px - 1.0 - v);
        (d / Self::EDGE_FADE_PX).clamp(0.0, 1.0)
    }
}

impl RigGeometry {
    /// Whether a tip's bounding box touches the image border: part of it may be cut off, which
    /// moves its centroid (by centimetres of height on a cone leaving the view sideways).
    pub fn clipped(&self, blob: &crate::vision::Blob) -> bool {
        let [l, t, w, h] = blob.bbox;
        l <= 0 || t <= 0 || (l + w) as f64 >= self.width_px || (t + h) as f64 >= self.height_px
    }

    /// Optical → IMU axes.
    fn m() -> Matrix3<f64> {
        Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0)
    }

    /// The left eye in the IMU frame.
    fn eye(&self) -> Vector3<f64> {
        Vector3::new(0.0, self.baseline_m / 2.0, 0.0)
    }
}

/// Pitch nose-up positive from a world ← IMU attitude (x forward).
pub fn pitch_up(q: &UnitQuaternion<f64>) -> f64 {
    let x = q * Vector3::x();
    x.z.clamp(-1.0, 1.0).asin()
}

/// The paper's decoupling, eq. (3)–(7) as printed.
#[derive(Debug, Default)]
pub struct Paper {
    /// Track id, its Yw1 (height above the axis) and D at the reference time, and the output
    /// offset carried over at hand-over.
    main: Option<(u64, f64, f64, f64)>,
    last: Option<f64>,
}

impl Paper {
    /// The track of the main marker the displacement is taken from now.
    pub fn main_marker(&self) -> Option<u64> {
        self.main.map(|m| m.0)
    }

    /// Decouples one frame: the displacement of eq. (3)–(7) from the main marker among `tracks`
    /// (`seen_now`: the ids matched this frame), or `None` with `marker_lost` when none is usable.
    pub fn update(
        &mut self,
        tracks: &[Track],
        seen_now: &BTreeSet<u64>,
        attitude: &UnitQuaternion<f64>,
        rig: &RigGeometry,
    ) -> (Option<f64>, Flags) {
        let mut flags = Flags::default();
        let k = rig.height_px / rig.focal_px;
        let theta = pitch_up(attitude);
        let compute = |yw1: f64, d: f64, yw2: f64| {
            let d2 = d * theta.tan();
            // `yw2` comes in as depth below the axis (eq. 3's convention); eq. (4) measures it
            // above the axis (the marker sits above the axis in the paper's Fig. 8).
            let d1 = if theta >= 0.0 {
                (yw2 - d2) * theta.cos() + yw1
            } else {
                (d2 - (-yw2)) * theta.cos() + yw1
            };
            d1 * k
        };
        let main =
            self.main
                .filter(|(id, ..)| seen_now.contains(id))
                .and_then(|(id, yw1, d, offset)| {
                    tracks
                        .iter()
                        .find(|t| t.id == id)
                        .map(|t| (t, yw1, d, offset))
                });
        let out = match main {
            Some((t, yw1, d, offset)) => {
                let p = t.last().marker.position_m;
                Some(offset + compute(yw1, d, p[1]))
            }
            None => {
                // Frame 2 takes over: the nearest marker seen now (with some history).
                let next = tracks
                    .iter()
                    .filter(|t| seen_now.contains(&t.id) && t.seen >= 3)
                    .min_by(|a, b| {
                        a.last().marker.position_m[2].total_cmp(&b.last().marker.position_m[2])
                    });
                match next {
                    Some(t) => {
                        let p = t.last().marker.position_m;
                        let offset = self.last.unwrap_or(0.0);
                        if self.main.is_some() {
                            flags.handover = true;
                        }
                        self.main = Some((t.id, -p[1], p[2], offset));
                        Some(offset)
                    }
                    None => {
                        flags.marker_lost = true;
                        self.main = None;
                        None
                    }
                }
            }
        };
        if out.is_some() {
            self.last = out;
        }
        (out, flags)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pitch_is_nose_up_positive() {
        // A rotation about +y (left) by a positive angle turns x (forward) down.
        let q = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.1);
        assert!((pitch_up(&q) + 0.1).abs() < 1e-12);
    }
}
