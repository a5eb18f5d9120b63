//! Kinematic decoupling: the camera's vertical displacement from the tracked stereo markers and
//! the IMU attitude.
//!
//! Frames: the left eye's optical frame (x right, y down, z forward); the IMU frame (x forward,
//! y left, z up), which is the rig's, with the left eye B/2 to its left; the IMU attitude is
//! world ← IMU (yaw may drift: only its tilt is used). The displacement is that of the rig centre
//! (the IMU), upwards positive, from the first frame with a marker.
//!
//! * [`Exact`]: rigid-body geometry. A marker fixed in the world at vertical offset
//!   `h = [R·(Z·M·ray + e)]_z` from the rig (`M` optical → IMU, `e` the eye offset) gives
//!   `Δz = h(t₀) − h(t)`. Depth from one frame's disparity is coarse (≈ 0.5 m per pixel at 10 m),
//!   so each marker's horizontal range from the eye is fused over its recent frames (a causal
//!   quadratic fit), and the ray — known to a fraction of a pixel — carries the rest. Every
//!   anchored marker gives an estimate; the output is their mean weighted by 1/Z². A new marker
//!   is anchored to the running output over its first frames, so markers leaving and entering
//!   the view hand over without a step.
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

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde::Serialize;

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
    pub baseline_m: f64,
    pub focal_px: f64,
    pub height_px: f64,
}

impl RigGeometry {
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

/// Settings of the exact decoupling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExactSettings {
    /// Frames over which a marker's range is fused, and the fewest before it is used.
    pub window: usize,
    pub min_frames: usize,
    /// Frames over which a new marker is anchored to the running output.
    pub anchor_frames: usize,
}

impl Default for ExactSettings {
    fn default() -> Self {
        Self {
            window: 400,
            min_frames: 8,
            anchor_frames: 10,
        }
    }
}

#[derive(Debug, Default)]
struct MarkerState {
    /// (stamp s, horizontal range from the eye) per frame.
    ranges: VecDeque<(f64, f64)>,
    /// Offset once anchored: Δz = offset − h.
    offset: Option<f64>,
    /// Sum and count of (output + h) while anchoring.
    anchoring: (f64, usize),
}

/// Causal least-squares quadratic through (t, y), evaluated at the last t.
fn fit_last(points: &VecDeque<(f64, f64)>) -> f64 {
    let n = points.len();
    let (t_last, y_last) = *points.back().expect("at least one point");
    if n < 3 {
        return y_last;
    }
    // Centre on the last time for conditioning; solve the 3×3 normal equations.
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for &(t, y) in points {
        let x = t - t_last;
        let row = Vector3::new(1.0, x, x * x);
        a += row * row.transpose();
        b += row * y;
    }
    a.lu().solve(&b).map_or(y_last, |c| c[0])
}

/// Rigid-body decoupling with depth fused over time and anchored hand-over.
#[derive(Debug, Default)]
pub struct Exact {
    pub settings: ExactSettings,
    markers: BTreeMap<u64, MarkerState>,
    behind: BTreeSet<u64>,
    last: Option<f64>,
}

impl Exact {
    pub fn new(settings: ExactSettings) -> Self {
        Self {
            settings,
            ..Default::default()
        }
    }

    /// The displacement at `stamp_s` from this frame's tracks (those seen in it) and the
    /// attitude at the frame's stamp.
    pub fn update(
        &mut self,
        stamp_s: f64,
        tracks: &[Track],
        seen_now: &BTreeSet<u64>,
        attitude: &UnitQuaternion<f64>,
        rig: &RigGeometry,
    ) -> (Option<f64>, Flags) {
        let live: BTreeSet<u64> = tracks.iter().map(|t| t.id).collect();
        self.markers.retain(|id, _| live.contains(id));
        let r = attitude.to_rotation_matrix();
        let m = RigGeometry::m();
        let mut heights = Vec::new();
        for t in tracks.iter().filter(|t| seen_now.contains(&t.id)) {
            let p = t.last().marker.position_m;
            let ray = Vector3::new(p[0] / p[2], p[1] / p[2], 1.0);
            let dir = r * (m * ray);
            let horizontal = dir.x.hypot(dir.y);
            let state = self.markers.entry(t.id).or_default();
            state.ranges.push_back((stamp_s, p[2] * horizontal));
            if state.ranges.len() > self.settings.window {
                state.ranges.pop_front();
            }
            if state.ranges.len() < self.settings.min_frames {
                continue;
            }
            let z = fit_last(&state.ranges) / horizontal;
            let h = z * dir.z + (r * rig.eye()).z;
            heights.push((t.id, h, z));
        }
        let mut flags = Flags::default();
        let anchored: Vec<(u64, f64, f64)> = heights
            .iter()
            .copied()
            .filter(|(id, _, _)| self.markers[id].offset.is_some())
            .collect();
        let output = if anchored.is_empty() {
            // Start, or every anchored marker lost: anchor afresh on what is seen now.
            if heights.is_empty() {
                flags.marker_lost = true;
                None
            } else {
                let base = self.last.unwrap_or(0.0);
                if self.last.is_some() {
                    flags.handover = true;
                }
                for (id, h, _) in &heights {
                    let s = self.markers.get_mut(id).expect("entered above");
                    s.offset = Some(base + h);
                }
                Some(base)
            }
        } else {
            let (mut num, mut den) = (0.0, 0.0);
            for (id, h, z) in &anchored {
                let w = 1.0 / (z * z);
                num += w * (self.markers[id].offset.expect("anchored") - h);
                den += w;
            }
            Some(num / den)
        };
        if let Some(out) = output {
            for (id, h, _) in &heights {
                let s = self.markers.get_mut(id).expect("entered above");
                if s.offset.is_none() {
                    s.anchoring.0 += out + h;
                    s.anchoring.1 += 1;
                    if s.anchoring.1 >= self.settings.anchor_frames {
                        s.offset = Some(s.anchoring.0 / s.anchoring.1 as f64);
                    }
                }
            }
        }
        let behind: BTreeSet<u64> = anchored.iter().map(|a| a.0).collect();
        if !behind.is_empty() && !self.behind.is_empty() && behind != self.behind {
            flags.handover = true;
        }
        self.behind = behind;
        if output.is_some() {
            self.last = output;
        }
        (output, flags)
    }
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
    fn quadratic_fit_recovers_a_parabola_at_its_last_point() {
        let pts: VecDeque<(f64, f64)> = (0..10)
            .map(|k| {
                let t = k as f64 * 0.1;
                (t, 3.0 - 2.0 * t + 0.5 * t * t)
            })
            .collect();
        assert!((fit_last(&pts) - (3.0 - 1.8 + 0.5 * 0.81)).abs() < 1e-12);
    }

    #[test]
    fn pitch_is_nose_up_positive() {
        // A rotation about +y (left) by a positive angle turns x (forward) down.
        let q = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.1);
        assert!((pitch_up(&q) + 0.1).abs() < 1e-12);
    }
}
