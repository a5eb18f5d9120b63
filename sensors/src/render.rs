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

    /// Renders both eyes for the simulation's current state.
    pub fn render(&mut self, sim: &mut Simulation) -> Result<StereoFrame, SimError> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use bumpstop_models::Scenario;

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
