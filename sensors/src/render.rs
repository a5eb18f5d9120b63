//! Offscreen stereo rendering of a simulation: both eyes of the roof camera through EGL (Mesa's
//! llvmpipe on a CPU-only machine, the NVIDIA driver where one exists), RGB with top-down rows.
//! The car's own body and wheels (geom group 1) are hidden, as a roof camera looking ahead
//! does not see them; multisampling and shadows are off in the scene (`quality`).

use bumpstop_models::mjcf::names;
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;

use crate::{SimError, Simulation};

/// One rendered stereo pair.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoFrame {
    pub width: usize,
    pub height: usize,
    /// RGB8, row-major, first row at the top.
    pub left: Vec<u8>,
    pub right: Vec<u8>,
}

/// An EGL renderer with the scenario's camera resolution.
#[derive(Debug)]
pub struct StereoRenderer {
    renderer: MjRenderer,
    left: usize,
    right: usize,
    width: usize,
    height: usize,
}

impl StereoRenderer {
    pub fn new(sim: &Simulation) -> Result<Self, SimError> {
        let model = sim.model();
        let scenario = &sim.scenario().name;
        let camera = |name: &str| {
            model
                .name_to_id(MjtObjBase::mjOBJ_CAMERA, name)
                .ok_or_else(|| SimError::Missing {
                    scenario: scenario.clone(),
                    kind: "camera",
                    name: name.to_string(),
                })
        };
        let (left, right) = (camera(names::CAMERA_LEFT)?, camera(names::CAMERA_RIGHT)?);
        let [w, h] = sim.scenario().camera.resolution;
        let mut opts = MjvOption::default();
        opts.geomgroup[1] = 0;
        let renderer = MjRenderer::builder()
            .width(w)
            .height(h)
            .camera(MjvCamera::new_fixed(left))
            .opts(opts)
            .build(model)
            .map_err(|e| SimError::Render {
                scenario: scenario.clone(),
                message: format!("{e}"),
            })?;
        Ok(Self {
            renderer,
            left,
            right,
            width: w as usize,
            height: h as usize,
        })
    }

    /// Renders both eyes for the simulation's current state (time [`Simulation::time_s`]).
    pub fn render(&mut self, sim: &mut Simulation) -> Result<StereoFrame, SimError> {
        // After an RK4 step MuJoCo's poses are those of its last stage: recompute them for the
        // state the step ended in.
        sim.data.kinematics();
        sim.data.camlight();
        let scenario = sim.scenario().name.clone();
        let err = |e: mujoco_rs::prelude::RendererError| SimError::Render {
            scenario: scenario.clone(),
            message: format!("{e}"),
        };
        let mut eye = |id: usize, r: &mut MjRenderer| -> Result<Vec<u8>, SimError> {
            r.set_camera(MjvCamera::new_fixed(id));
            r.sync_data(&mut sim.data).map_err(err)?;
            r.render().map_err(err)?;
            Ok(r.rgb_flat().expect("RGB rendering is on").to_vec())
        };
        let left = eye(self.left, &mut self.renderer)?;
        let right = eye(self.right, &mut self.renderer)?;
        Ok(StereoFrame {
            width: self.width,
            height: self.height,
            left,
            right,
        })
    }
}

/// A world point in the left eye's optical frame (x right, y down, z forward), the frame in
/// which both eyes' [`bumpstop_models::CameraInfo`] project; from MuJoCo's camera pose.
pub fn to_left_optical(sim: &mut Simulation, world: [f64; 3]) -> Result<[f64; 3], SimError> {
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
    let (pos, m) = (sim.data.cam_xpos()[id], sim.data.cam_xmat()[id]);
    let d = [world[0] - pos[0], world[1] - pos[1], world[2] - pos[2]];
    // cam_xmat's columns are the camera axes (x right, y up, z backwards) in world coordinates.
    let along = |c: usize| m[c] * d[0] + m[3 + c] * d[1] + m[6 + c] * d[2];
    Ok([along(0), -along(1), -along(2)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use bumpstop_models::{Eye, Scenario};

    #[test]
    fn calibration_markers_land_where_camera_info_projects_them() {
        let markers = [
            [12.0, 0.5, 0.6],
            [15.0, -1.0, 0.3],
            [20.0, 0.0, 1.2],
            [9.0, 0.3, 1.0],
        ];
        let text = format!(
            "speed_kmh = 10.0\nduration_s = 1.0\n[scene]\nmarkers = [{}]\n",
            markers
                .iter()
                .map(|m| format!("[{}, {}, {}]", m[0], m[1], m[2]))
                .collect::<Vec<_>>()
                .join(", ")
        );
        let s = Scenario::from_toml(&text, "markers.toml").unwrap();
        let mut sim = Simulation::new(&s).unwrap();
        for _ in 0..50 {
            sim.step(&mut Vec::new()).unwrap();
        }
        let frame = StereoRenderer::new(&sim).unwrap().render(&mut sim).unwrap();
        for (eye, image) in [(Eye::Left, &frame.left), (Eye::Right, &frame.right)] {
            let info = s.camera.camera_info(eye);
            for m in markers {
                let [u, v] = info.project(to_left_optical(&mut sim, m).unwrap()).unwrap();
                // Centroid of the magenta pixels within 15 px of the prediction (pixel centres at
                // integer coordinates, as CameraInfo has them).
                let (mut su, mut sv, mut n) = (0.0, 0.0, 0.0);
                for row in (v as i64 - 15).max(0)..(v as i64 + 16).min(frame.height as i64) {
                    for col in (u as i64 - 15).max(0)..(u as i64 + 16).min(frame.width as i64) {
                        let p = &image[(row as usize * frame.width + col as usize) * 3..][..3];
                        if p[0] > 200 && p[1] < 90 && p[2] > 200 {
                            su += col as f64;
                            sv += row as f64;
                            n += 1.0;
                        }
                    }
                }
                assert!(
                    n >= 10.0,
                    "{eye:?} {m:?}: marker not found near ({u:.1}, {v:.1})"
                );
                let error = ((su / n - u).powi(2) + (sv / n - v).powi(2)).sqrt();
                println!(
                    "{eye:?} {m:?}: centroid ({:.2}, {:.2}) vs ({u:.2}, {v:.2})",
                    su / n,
                    sv / n
                );
                assert!(
                    error < 0.5,
                    "{eye:?} {m:?}: centroid ({:.2}, {:.2}) vs projection ({u:.2}, {v:.2})",
                    su / n,
                    sv / n
                );
            }
        }
    }

    #[test]
    fn both_eyes_see_the_cones_and_differ_by_the_baseline() {
        let s = Scenario::builtin("bump-10kmh").unwrap();
        let mut sim = Simulation::new(&s).unwrap();
        sim.step(&mut Vec::new()).unwrap();
        let mut r = StereoRenderer::new(&sim).unwrap();
        let f = r.render(&mut sim).unwrap();
        assert_eq!((f.width, f.height), (640, 480));
        assert_eq!(f.left.len(), 640 * 480 * 3);
        let orange = |img: &[u8]| {
            img.chunks_exact(3)
                .filter(|p| p[0] > 180 && p[1] > 60 && p[1] < 150 && p[2] < 60)
                .count()
        };
        assert!(
            orange(&f.left) > 500 && orange(&f.right) > 500,
            "cones in view: {} {}",
            orange(&f.left),
            orange(&f.right)
        );
        // Top row is sky (light blue), bottom rows road: rows are top-down.
        let top = &f.left[..3];
        assert!(top[2] > top[0] && top[2] > 150, "sky at the top: {top:?}");
        assert_ne!(f.left, f.right, "the eyes are 130 mm apart");
        if let Ok(path) = std::env::var("BUMPSTOP_DUMP_FRAME") {
            std::fs::write(path, &f.left).unwrap();
        }
    }
}
