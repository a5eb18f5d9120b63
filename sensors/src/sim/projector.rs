//! The `projected` camera mode: each eye's cone tips as pixel positions, without rendering.
//! A tip's rendered area centroid is the projection of a point on the cone's axis whose height
//! depends on how steeply the eye looks down at it ([`ConeTip::centroid_height`]); that point is
//! put through the left eye's true pose (MuJoCo's camera) and each eye's CameraInfo, and
//! Gaussian pixel noise is added (its size measured on rendered frames:
//! `bumpstop bench projection`). A tip is published where the detector would see it whole: in
//! front, its box inside the image, its silhouette at least the detector's smallest area.
//! Occlusion between cones is not modelled (on the scenes' staggered rows it does not occur
//! before the cones leave the view).

use bumpstop_models::cone::{self, ConeTip};
use bumpstop_models::{CameraInfo, Eye};
use mujoco_rs::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::imu_noise::gauss;
use bumpstop_models::mjcf::names;

use crate::sim::{SimError, Simulation};

/// Smallest tip silhouette published, pixels: rendered tips are found down to about this size
/// (the detector's 3×3 opening removes smaller ones; `bumpstop bench projection` frames).
pub const MIN_AREA_PX: f64 = 40.0;

/// Depressions tabulated, mrad (beyond: the last value; cones in view are seen at 30–150).
const TABLE_MRAD: usize = 400;

/// One projected tip: pixel position (u, v) and silhouette area, pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectedTip {
    /// Column of the tip's centroid (pixels, CameraInfo's convention).
    pub u: f64,
    /// Row of the tip's centroid (pixels, CameraInfo's convention).
    pub v: f64,
    /// Silhouette area of the tip (pixels).
    pub area_px: f64,
}

/// Projects the scene's cone tips into both eyes.
#[derive(Debug)]
pub struct Projector {
    /// Cone base centres, world.
    cones: Vec<[f64; 3]>,
    tip: ConeTip,
    /// The tip centroid's height above the tip's bottom at depressions 0, 1, 2, … mrad
    /// (interpolated between).
    centroid_table: Vec<f64>,
    /// Height of the tip's bottom above the cone's base.
    tip_bottom_m: f64,
    info: [CameraInfo; 2],
    noise_px: [f64; 2],
    rng: ChaCha8Rng,
}

/// The left eye's position and orientation (MuJoCo's cam_xmat, columns x right, y up, z back).
fn left_eye(sim: &mut Simulation) -> Result<([f64; 3], [f64; 9]), SimError> {
    let id = sim
        .model()
        .name_to_id(MjtObjBase::mjOBJ_CAMERA, names::CAMERA_LEFT)
        .ok_or_else(|| SimError::Missing {
            scenario: sim.scenario().name.clone(),
            kind: "camera",
            name: names::CAMERA_LEFT.into(),
        })?;
    sim.data.kinematics();
    sim.data.camlight();
    Ok((sim.data.cam_xpos()[id], sim.data.cam_xmat()[id]))
}

fn optical(eye: &([f64; 3], [f64; 9]), world: [f64; 3]) -> [f64; 3] {
    let (pos, m) = eye;
    let d = [world[0] - pos[0], world[1] - pos[1], world[2] - pos[2]];
    let along = |c: usize| m[c] * d[0] + m[3 + c] * d[1] + m[6 + c] * d[2];
    [along(0), -along(1), -along(2)]
}

/// The left eye's pose: position and MuJoCo's cam_xmat (row-major; columns x right, y up,
/// z back), with the kinematics brought up to date.
pub fn left_eye_pose(sim: &mut Simulation) -> Result<([f64; 3], [f64; 9]), SimError> {
    left_eye(sim)
}

/// A world point in the left eye's optical frame (x right, y down, z forward), the frame in
/// which both eyes' [`bumpstop_models::CameraInfo`] project; from MuJoCo's camera pose.
pub fn to_left_optical(sim: &mut Simulation, world: [f64; 3]) -> Result<[f64; 3], SimError> {
    Ok(optical(&left_eye(sim)?, world))
}

impl Projector {
    /// A projector for `sim`'s cones (where the scene stands them,
    /// [`bumpstop_models::mjcf::cone_positions`]) and rig; `seed` seeds the pixel noise.
    pub fn new(sim: &Simulation, seed: u64) -> Self {
        let scenario = sim.scenario();
        let h = scenario.scene.cone_height_m;
        let cones = bumpstop_models::mjcf::cone_positions(scenario);
        let rig = &scenario.camera;
        let tip = ConeTip::scaled(h);
        Self {
            cones,
            centroid_table: (0..=TABLE_MRAD)
                .map(|k| tip.centroid_height(k as f64 * 1e-3))
                .collect(),
            tip,
            tip_bottom_m: cone::BAND[1] * h,
            info: [rig.camera_info(Eye::Left), rig.camera_info(Eye::Right)],
            noise_px: rig.projected_noise_px,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    fn centroid_height(&self, depression: f64) -> f64 {
        let x = (depression.abs() * 1e3).min(TABLE_MRAD as f64);
        let k = (x.floor() as usize).min(TABLE_MRAD - 1);
        let w = x - k as f64;
        self.centroid_table[k] * (1.0 - w) + self.centroid_table[k + 1] * w
    }

    /// The tips each eye sees now (left, right); without noise with `noiseless`.
    pub fn project(
        &mut self,
        sim: &mut Simulation,
        noiseless: bool,
    ) -> Result<[Vec<ProjectedTip>; 2], SimError> {
        let eye = left_eye(sim)?;
        let focal = self.info[0].k[0];
        let (r0, r1, l) = (
            self.tip.bottom_radius_m,
            self.tip.top_radius_m,
            self.tip.height_m,
        );
        let mut out = [Vec::new(), Vec::new()];
        for c in &self.cones {
            let mid = [c[0], c[1], c[2] + self.tip_bottom_m + l / 2.0];
            if optical(&eye, mid)[2] < 1.0 {
                continue;
            }
            let d = [mid[0] - eye.0[0], mid[1] - eye.0[1], mid[2] - eye.0[2]];
            let depression = (-d[2]).atan2(d[0].hypot(d[1]));
            let point = [
                c[0],
                c[1],
                c[2] + self.tip_bottom_m + self.centroid_height(depression),
            ];
            let p = optical(&eye, point);
            let scale = focal / p[2];
            let area_px = (r0 + r1) * l * scale * scale;
            if area_px < MIN_AREA_PX {
                continue;
            }
            let (half_w, half_h) = (r0 * scale + 1.0, l * scale / 2.0 + 1.0);
            let mut tips = [None, None];
            for (k, info) in self.info.iter().enumerate() {
                let Some([u, v]) = info.project(p) else {
                    continue;
                };
                let inside = u - half_w > 0.0
                    && v - half_h > 0.0
                    && u + half_w < info.width as f64 - 1.0
                    && v + half_h < info.height as f64 - 1.0;
                if inside {
                    tips[k] = Some([u, v]);
                }
            }
            // The detector reports a tip per eye; one cut off in either eye is not matched.
            if let [Some(a), Some(b)] = tips {
                for (k, [u, v]) in [(0, a), (1, b)] {
                    let (nu, nv) = if noiseless {
                        (0.0, 0.0)
                    } else {
                        (gauss(&mut self.rng), gauss(&mut self.rng))
                    };
                    out[k].push(ProjectedTip {
                        u: u + self.noise_px[0] * nu,
                        v: v + self.noise_px[1] * nv,
                        area_px,
                    });
                }
            }
        }
        Ok(out)
    }
}
