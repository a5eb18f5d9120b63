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

mod agreement;
mod attitude_correction;
mod settings;
mod update;

pub use attitude_correction::*;
pub use settings::*;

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
    /// The filter's settings; fixed once it has started ([`Self::started`]).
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

/// The fading of [`Evidence`] per frame: a memory of about 100 frames, chosen on the bump
/// family's seeds 1–20, where shorter memories find a cone on the bump too late
/// (docs/results/2026-12-22-constants.md#level-markers-admission).
const LEVEL_EVIDENCE_FADE: f64 = 0.99;

impl MarkerFilter {
    /// An empty filter with `settings`; it starts on the first marker it sees.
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

    /// The tracks the filter holds a state for: the markers it measures the displacement by.
    pub fn marker_ids(&self) -> impl Iterator<Item = u64> + '_ {
        self.slots.iter().map(|(id, _)| *id)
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
    /// taken back out as it improves (a correction applied from outside the filter leaves the
    /// early estimate's error frozen in the heights;
    /// docs/results/2026-12-22-constants.md#the-cameras-mount).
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
    /// output steps by millimetres (docs/results/2026-12-22-constants.md#level-markers-admission).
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

    /// A marker further than this many standard deviations from the common height of
    /// [`FilterSettings::level_markers_m`] is left out of the agreement (chosen).
    pub const LEVEL_GATE_SIGMAS: f64 = 4.0;

    /// Markers needed for [`Self::agreement`].
    pub const AGREEING_MARKERS: usize = 4;
}

#[cfg(test)]
mod tests;
