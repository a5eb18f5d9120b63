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

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{Matrix3, Matrix4, UnitQuaternion, Vector3, Vector4};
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
    pub width_px: f64,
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
    /// Frames a marker needs before it is used.
    pub min_frames: usize,
    /// Frames over which a new marker is anchored to the running output, and over which its
    /// weight then rises to full.
    pub anchor_frames: usize,
    pub fade_in_frames: usize,
    /// Ridge weight on the pitch term of the range model (keeps it at 0 until pitch varies).
    pub pitch_ridge: f64,
}

impl Default for ExactSettings {
    fn default() -> Self {
        Self {
            min_frames: 8,
            anchor_frames: 10,
            fade_in_frames: 30,
            pitch_ridge: 1e-4,
        }
    }
}

/// What one frame tells about a marker: the regressors of its range model at that time, and
/// the geometry that turns the modelled range into the marker's height relative to the rig.
#[derive(Debug, Clone, Copy)]
struct Look {
    /// 1, τ, τ², sin θ (τ from the marker's first frame, θ pitch nose up).
    x: Vector4<f64>,
    /// Forward (along the rig's heading, horizontal) and vertical components of R·M·ray, and
    /// of the eye offset R·e.
    ray_forward: f64,
    ray_up: f64,
    eye_forward: f64,
    eye_up: f64,
}

impl Look {
    /// The marker's height relative to the rig centre for forward distance `forward`.
    fn height(&self, forward: f64) -> f64 {
        let z = (forward - self.eye_forward) / self.ray_forward;
        z * self.ray_up + self.eye_up
    }
}

#[derive(Debug)]
struct MarkerState {
    t0: f64,
    /// Normal equations of the range model f(t) = a + b·τ + c·τ² + κ·sin θ(t): the marker's
    /// forward distance from the rig, which the car's travel makes smooth; κ takes the rig's
    /// fore-aft motion as the body pitches.
    ata: Matrix4<f64>,
    atb: Vector4<f64>,
    frames: usize,
    /// Frames anchoring it, with the output then; anchored once there are enough.
    anchor: Vec<(Look, f64)>,
    anchored: bool,
    /// Frames since anchored.
    since_anchored: usize,
}

impl MarkerState {
    fn new(t0: f64) -> Self {
        Self {
            t0,
            ata: Matrix4::zeros(),
            atb: Vector4::zeros(),
            frames: 0,
            anchor: Vec::new(),
            anchored: false,
            since_anchored: 0,
        }
    }

    fn coefficients(&self, ridge: f64) -> Option<Vector4<f64>> {
        let mut a = self.ata;
        a[(3, 3)] += ridge * self.frames as f64;
        a.lu().solve(&self.atb)
    }

    /// The offset of Δz = offset − h, from the anchoring frames under the current model.
    fn offset(&self, c: &Vector4<f64>) -> f64 {
        let sum: f64 = self
            .anchor
            .iter()
            .map(|(look, out)| out + look.height(c.dot(&look.x)))
            .sum();
        sum / self.anchor.len() as f64
    }
}

/// Rigid-body decoupling with each marker's range modelled over its whole history and
/// anchors re-evaluated as the model improves.
#[derive(Debug, Default)]
pub struct Exact {
    pub settings: ExactSettings,
    markers: BTreeMap<u64, MarkerState>,
    behind: BTreeSet<u64>,
    last: Option<f64>,
}

/// The look of a marker at optical position `p` under `attitude`, `tau` after its first frame.
fn look_at(p: [f64; 3], tau: f64, attitude: &UnitQuaternion<f64>, rig: &RigGeometry) -> Look {
    let r = attitude.to_rotation_matrix();
    let heading = {
        let x = r * Vector3::x();
        Vector3::new(x.x, x.y, 0.0).normalize()
    };
    let eye = r * rig.eye();
    let ray = r * (RigGeometry::m() * Vector3::new(p[0] / p[2], p[1] / p[2], 1.0));
    Look {
        x: Vector4::new(1.0, tau, tau * tau, pitch_up(attitude).sin()),
        ray_forward: ray.dot(&heading),
        ray_up: ray.z,
        eye_forward: eye.dot(&heading),
        eye_up: eye.z,
    }
}

impl Exact {
    pub fn new(settings: ExactSettings) -> Self {
        Self {
            settings,
            ..Default::default()
        }
    }

    /// Anchored markers needed before their agreement corrects the attitude.
    pub const AGREEING_MARKERS: usize = 4;
    /// Largest correction of pitch or roll from the markers' agreement (about 1.1°).
    pub const MAX_CORRECTION_RAD: f64 = 0.02;

    /// The attitude that makes the anchored markers seen now agree best on the displacement
    /// (a pitch error moves each marker's estimate by its range times the error, a roll error by
    /// its lateral offset times the error), by Gauss–Newton on pitch and roll about `start`,
    /// pulled towards `prior` (an IMU attitude and its weight, m²/rad²) where given, by at most
    /// [`Self::MAX_CORRECTION_RAD`]. With fewer than [`Self::AGREEING_MARKERS`] such markers,
    /// `start` is kept.
    pub fn agreeing_attitude(
        &self,
        stamp_s: f64,
        tracks: &[Track],
        seen_now: &BTreeSet<u64>,
        start: &UnitQuaternion<f64>,
        prior: Option<(&UnitQuaternion<f64>, f64)>,
        rig: &RigGeometry,
    ) -> UnitQuaternion<f64> {
        let markers: Vec<(&MarkerState, Vector4<f64>, [f64; 3])> = tracks
            .iter()
            .filter(|t| seen_now.contains(&t.id))
            .filter_map(|t| {
                let s = self.markers.get(&t.id)?;
                if !s.anchored || s.frames < self.settings.min_frames {
                    return None;
                }
                let c = s.coefficients(self.settings.pitch_ridge)?;
                Some((s, c, t.last().marker.position_m))
            })
            .collect();
        if markers.len() < Self::AGREEING_MARKERS {
            return *start;
        }
        let turn = |d: &[f64; 2]| start * UnitQuaternion::from_euler_angles(d[1], -d[0], 0.0);
        let residuals = |d: &[f64; 2]| -> Vec<f64> {
            let q = turn(d);
            let est: Vec<(f64, f64)> = markers
                .iter()
                .map(|(s, c, p)| {
                    let look = look_at(*p, stamp_s - s.t0, &q, rig);
                    (
                        s.offset(c) - look.height(c.dot(&look.x)),
                        1.0 / (p[2] * p[2]),
                    )
                })
                .collect();
            let wsum: f64 = est.iter().map(|e| e.1).sum();
            let mean = est.iter().map(|e| e.0 * e.1).sum::<f64>() / wsum;
            let mut r: Vec<f64> = est
                .iter()
                .map(|(v, w)| (w / wsum).sqrt() * (v - mean))
                .collect();
            if let Some((imu, weight)) = prior {
                let rel = imu.inverse() * q;
                let (roll, pitch, _) = rel.euler_angles();
                r.push(weight.sqrt() * pitch);
                r.push(weight.sqrt() * roll);
            }
            r
        };
        let mut d = [0.0f64; 2];
        for _ in 0..4 {
            let r0 = residuals(&d);
            let h = 1e-6;
            let cols: Vec<Vec<f64>> = (0..2)
                .map(|k| {
                    let mut dk = d;
                    dk[k] += h;
                    residuals(&dk)
                        .iter()
                        .zip(&r0)
                        .map(|(a, b)| (a - b) / h)
                        .collect()
                })
                .collect();
            let (mut a, mut g) = (
                nalgebra::Matrix2::<f64>::zeros(),
                nalgebra::Vector2::<f64>::zeros(),
            );
            for i in 0..r0.len() {
                let j = nalgebra::Vector2::new(cols[0][i], cols[1][i]);
                a += j * j.transpose();
                g += j * r0[i];
            }
            let Some(step) = (a + nalgebra::Matrix2::identity() * 1e-12).lu().solve(&g) else {
                break;
            };
            d[0] = (d[0] - step[0]).clamp(-Self::MAX_CORRECTION_RAD, Self::MAX_CORRECTION_RAD);
            d[1] = (d[1] - step[1]).clamp(-Self::MAX_CORRECTION_RAD, Self::MAX_CORRECTION_RAD);
            if step.norm() < 1e-9 {
                break;
            }
        }
        turn(&d)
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
        // (id, look, coefficients, depth, edge weight)
        let mut usable = Vec::new();
        for t in tracks.iter().filter(|t| seen_now.contains(&t.id)) {
            let p = t.last().marker.position_m;
            let state = self
                .markers
                .entry(t.id)
                .or_insert_with(|| MarkerState::new(stamp_s));
            let look = look_at(p, stamp_s - state.t0, attitude, rig);
            let forward = p[2] * look.ray_forward + look.eye_forward;
            state.ata += look.x * look.x.transpose();
            state.atb += look.x * forward;
            state.frames += 1;
            if state.frames < self.settings.min_frames {
                continue;
            }
            if let Some(c) = state.coefficients(self.settings.pitch_ridge) {
                let b = t.last().marker.left;
                let edge = rig.edge_weight(b.u, b.v);
                usable.push((t.id, look, c, p[2], edge));
            }
        }
        let mut flags = Flags::default();
        let anchored: Vec<_> = usable
            .iter()
            .filter(|(id, ..)| self.markers[id].anchored)
            .collect();
        let output = if anchored.is_empty() {
            // Start, or every anchored marker lost: anchor afresh on what is seen now.
            if usable.is_empty() {
                flags.marker_lost = true;
                None
            } else {
                let base = self.last.unwrap_or(0.0);
                flags.handover = self.last.is_some();
                for (id, look, ..) in &usable {
                    let s = self.markers.get_mut(id).expect("entered above");
                    s.anchor = vec![(*look, base)];
                    s.anchored = true;
                    // The first markers carry the output at once.
                    s.since_anchored = self.settings.fade_in_frames;
                }
                Some(base)
            }
        } else {
            let (mut num, mut den) = (0.0, 0.0);
            for (id, look, c, z, edge) in &anchored {
                let s = &self.markers[id];
                let age =
                    ((s.since_anchored + 1) as f64 / self.settings.fade_in_frames as f64).min(1.0);
                let w = edge * age / (z * z);
                num += w * (s.offset(c) - look.height(c.dot(&look.x)));
                den += w;
            }
            if den > 0.0 {
                Some(num / den)
            } else {
                // Every anchored marker at the border: hold the last value.
                self.last
            }
        };
        if let Some(out) = output {
            for (id, look, ..) in &usable {
                let s = self.markers.get_mut(id).expect("entered above");
                if s.anchored {
                    s.since_anchored += 1;
                } else {
                    s.anchor.push((*look, out));
                    s.anchored = s.anchor.len() >= self.settings.anchor_frames;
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
    fn pitch_is_nose_up_positive() {
        // A rotation about +y (left) by a positive angle turns x (forward) down.
        let q = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.1);
        assert!((pitch_up(&q) + 0.1).abs() < 1e-12);
    }
}
