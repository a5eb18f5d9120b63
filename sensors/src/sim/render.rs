//! Offscreen stereo rendering of a simulation: both eyes of the roof camera through EGL (Mesa's
//! llvmpipe on a CPU-only machine, the NVIDIA driver where one exists) or OSMesa (scenario
//! `[render] gl`), RGB with top-down rows.
//! The car's own body and wheels (geom group 1) are hidden, as a roof camera looking ahead
//! does not see them; multisampling and shadows are off unless the scenario's `[render]` asks.

use bumpstop_models::mjcf::names;
use bumpstop_models::scenario::Gl;
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;

use crate::sim::osmesa::OsmesaContext;
use crate::{SimError, Simulation};

/// One rendered stereo pair.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoFrame {
    /// Width of each eye (pixels).
    pub width: usize,
    /// Height of each eye (pixels).
    pub height: usize,
    /// RGB8, row-major, first row at the top.
    pub left: Vec<u8>,
    /// The right eye, laid out as `left`.
    pub right: Vec<u8>,
}

/// MuJoCo's renderer on an OSMesa context. Fields drop in order: MuJoCo's GL resources go
/// while the OSMesa context is still current.
struct OsmesaBackend {
    scene: MjvScene,
    context: MjrContext,
    option: MjvOption,
    gl: OsmesaContext,
    rgb: Vec<u8>,
}

enum Backend {
    Egl(Box<MjRenderer>),
    Osmesa(Box<OsmesaBackend>),
}

/// A stereo renderer with the scenario's camera resolution, on the scenario's OpenGL
/// (`[render] gl`).
pub struct StereoRenderer {
    backend: Backend,
    gl: Gl,
    left: usize,
    right: usize,
    width: usize,
    height: usize,
}

impl std::fmt::Debug for StereoRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StereoRenderer")
            .field("gl", &self.gl)
            .field("width", &self.width)
            .field("height", &self.height)
            .finish()
    }
}

impl StereoRenderer {
    /// A renderer for `sim`'s two roof cameras at the scenario's resolution and OpenGL; OSMesa
    /// needs `MUJOCO_GL=osmesa` set before the program starts.
    pub fn new(sim: &Simulation) -> Result<Self, SimError> {
        let model = sim.model();
        let scenario = &sim.scenario().name;
        let fail = |message: String| SimError::Render {
            scenario: scenario.clone(),
            message,
        };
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
        let gl = sim.scenario().render.gl;
        let backend = match gl {
            Gl::Egl => Backend::Egl(Box::new(
                MjRenderer::builder()
                    .width(w)
                    .height(h)
                    .camera(MjvCamera::new_fixed(left))
                    .opts(opts)
                    .build(model)
                    .map_err(|e| fail(format!("{e}")))?,
            )),
            Gl::Osmesa => {
                if std::env::var("MUJOCO_GL").as_deref() != Ok("osmesa") {
                    return Err(fail(
                        "OSMesa rendering needs MUJOCO_GL=osmesa in the environment before the program starts".into(),
                    ));
                }
                let gl = OsmesaContext::new(w, h).map_err(fail)?;
                // SAFETY: the OSMesa context was made current on this thread just above.
                let mut context = unsafe { MjrContext::new(model) };
                context.offscreen();
                Backend::Osmesa(Box::new(OsmesaBackend {
                    scene: MjvScene::new(model, model.ffi().ngeom as usize + 100),
                    context,
                    option: opts,
                    gl,
                    rgb: vec![0; w as usize * h as usize * 3],
                }))
            }
        };
        Ok(Self {
            backend,
            gl,
            left,
            right,
            width: w as usize,
            height: h as usize,
        })
    }

    /// The OpenGL this renderer runs on.
    pub fn gl(&self) -> Gl {
        self.gl
    }

    /// Renders both eyes for the simulation's current state (time [`Simulation::time_s`]).
    pub fn render(&mut self, sim: &mut Simulation) -> Result<StereoFrame, SimError> {
        // After an RK4 step MuJoCo's poses are those of its last stage: recompute them for the
        // state the step ended in.
        sim.data.kinematics();
        sim.data.camlight();
        let scenario = sim.scenario().name.clone();
        let fail = |message: String| SimError::Render {
            scenario: scenario.clone(),
            message,
        };
        let (width, height) = (self.width, self.height);
        let mut eye = |id: usize, backend: &mut Backend| -> Result<Vec<u8>, SimError> {
            match backend {
                Backend::Egl(r) => {
                    r.set_camera(MjvCamera::new_fixed(id));
                    r.sync_data(&mut sim.data)
                        .map_err(|e| fail(format!("{e}")))?;
                    r.render().map_err(|e| fail(format!("{e}")))?;
                    Ok(r.rgb_flat().expect("RGB rendering is on").to_vec())
                }
                Backend::Osmesa(o) => {
                    o.gl.make_current().map_err(&fail)?;
                    let mut camera = MjvCamera::new_fixed(id);
                    o.scene.update(
                        &mut sim.data,
                        &o.option,
                        &MjvPerturb::default(),
                        &mut camera,
                    );
                    let viewport = MjrRectangle::new(0, 0, width as i32, height as i32);
                    o.scene.render(&viewport, &o.context);
                    o.context
                        .read_pixels(Some(&mut o.rgb), None, &viewport)
                        .map_err(|e| fail(format!("{e}")))?;
                    // OpenGL reads rows bottom-up.
                    let row = width * 3;
                    let mut image = Vec::with_capacity(o.rgb.len());
                    for r in (0..height).rev() {
                        image.extend_from_slice(&o.rgb[r * row..(r + 1) * row]);
                    }
                    Ok(image)
                }
            }
        };
        let left = eye(self.left, &mut self.backend)?;
        let right = eye(self.right, &mut self.backend)?;
        Ok(StereoFrame {
            width,
            height,
            left,
            right,
        })
    }
}

pub use crate::sim::projector::to_left_optical;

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
