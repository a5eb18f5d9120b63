//! Offscreen stereo rendering of a simulation: both eyes of the roof camera through EGL (Mesa's
//! llvmpipe on a CPU-only machine, the NVIDIA driver where one exists) or OSMesa (scenario
//! `[render] gl`), RGB with top-down rows.
//!
//! The renderer keeps its own copy of the scene as the cameras see it ([`mjcf::Purpose::Visual`]);
//! the physics runs without the static geometry. Each frame takes the physics state, poses the
//! visual copy, and draws only what the camera can use: road tiles behind the camera are left
//! out, tiles beyond [`FINE_ROAD_M`] are drawn coarse. The car's own body and wheels (geom
//! group 1) and its tendons are hidden, as a roof camera looking ahead does not see them; the
//! horizon's haze is off; multisampling and shadows are off unless the scenario's `[render]`
//! asks.

use std::sync::Arc;
use std::time::{Duration, Instant};

use bumpstop_models::mjcf::{self, names};
use bumpstop_models::scenario::Gl;
use mujoco_rs::prelude::*;

use crate::sim::egl::EglContext;
use crate::sim::osmesa::OsmesaContext;
use crate::{SimError, Simulation};

/// How far ahead of the camera (m) the road is drawn at the profile's resolution; beyond it a
/// centimetre of height is under half a pixel.
pub const FINE_ROAD_M: f64 = 30.0;

/// How far behind the camera (m) a road tile may end and still be drawn.
const BEHIND_M: f64 = 5.0;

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

/// Where a renderer's time went, summed over its frames.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RenderTimes {
    /// Stereo pairs rendered.
    pub pairs: u64,
    /// Posing the visual scene from the physics state and building MuJoCo's scene of it.
    pub scene: Duration,
    /// Handing the scene to OpenGL (a software renderer also transforms and bins it here).
    pub draw: Duration,
    /// Reading the pixels back: waits for the rasteriser, then copies and flips the rows.
    pub read: Duration,
}

/// The OpenGL context a renderer draws in.
enum Context {
    Egl(EglContext),
    Osmesa(OsmesaContext),
}

impl Context {
    fn make_current(&mut self) -> Result<(), String> {
        match self {
            Self::Egl(c) => c.make_current(),
            Self::Osmesa(c) => c.make_current(),
        }
    }
}

/// A road tile's geom and where it lies along the road.
#[derive(Debug, Clone, Copy)]
struct TileGeom {
    id: i32,
    coarse: bool,
    x_range_m: (f64, f64),
}

/// A stereo renderer with the scenario's camera resolution, on the scenario's OpenGL
/// (`[render] gl`). Fields drop in order: MuJoCo's GL resources go while the context lives.
pub struct StereoRenderer {
    scene: MjvScene,
    context: MjrContext,
    gl_context: Context,
    option: MjvOption,
    /// The visual scene's state, posed from the physics at each frame.
    data: MjData<Arc<MjModel>>,
    tiles: Vec<TileGeom>,
    gl: Gl,
    left: usize,
    right: usize,
    width: usize,
    height: usize,
    rgb: Vec<u8>,
    times: RenderTimes,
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
        let scenario = sim.scenario();
        let fail = |message: String| SimError::Render {
            scenario: scenario.name.clone(),
            message,
        };
        let model =
            MjModel::from_xml_string(&mjcf::scene(scenario)).map_err(|e| SimError::Load {
                scenario: scenario.name.clone(),
                message: format!("{e:?}"),
            })?;
        let model = Arc::new(model);
        let camera = |name: &str| {
            model
                .name_to_id(MjtObjBase::mjOBJ_CAMERA, name)
                .ok_or_else(|| SimError::Missing {
                    scenario: scenario.name.clone(),
                    kind: "camera",
                    name: name.to_string(),
                })
        };
        let (left, right) = (camera(names::CAMERA_LEFT)?, camera(names::CAMERA_RIGHT)?);
        let tiles = road_tiles(&model);
        let [w, h] = scenario.camera.resolution;
        let mut option = MjvOption::default();
        option.geomgroup[1] = 0;
        option.geomgroup[mjcf::COARSE_GROUP] = 1;
        option.flags[MjtVisFlag::mjVIS_TENDON as usize] = 0;
        let gl = scenario.render.gl;
        let gl_context = match gl {
            Gl::Egl => Context::Egl(EglContext::new(w, h).map_err(&fail)?),
            Gl::Osmesa => {
                if std::env::var("MUJOCO_GL").as_deref() != Ok("osmesa") {
                    return Err(fail(
                        "OSMesa rendering needs MUJOCO_GL=osmesa in the environment before the program starts".into(),
                    ));
                }
                Context::Osmesa(OsmesaContext::new(w, h).map_err(&fail)?)
            }
        };
        // SAFETY: the context was made current on this thread just above.
        let mut context = unsafe { MjrContext::new(&model) };
        context.offscreen();
        Ok(Self {
            scene: MjvScene::new(&model, model.ffi().ngeom as usize + 100),
            context,
            gl_context,
            option,
            data: MjData::new(model),
            tiles,
            gl,
            left,
            right,
            width: w as usize,
            height: h as usize,
            rgb: vec![0; w as usize * h as usize * 3],
            times: RenderTimes::default(),
        })
    }

    /// The OpenGL this renderer runs on.
    pub fn gl(&self) -> Gl {
        self.gl
    }

    /// Where this renderer's time went so far.
    pub fn times(&self) -> RenderTimes {
        self.times
    }

    /// The visual scene's model, with the static geometry the physics leaves out.
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// Renders both eyes for the simulation's current state (time [`Simulation::time_s`]).
    pub fn render(&mut self, sim: &Simulation) -> Result<StereoFrame, SimError> {
        let fail = |message: String| SimError::Render {
            scenario: sim.scenario().name.clone(),
            message,
        };
        let start = Instant::now();
        self.pose(sim);
        self.times.scene += start.elapsed();
        self.gl_context.make_current().map_err(&fail)?;
        let left = self.eye(self.left).map_err(&fail)?;
        let right = self.eye(self.right).map_err(&fail)?;
        self.times.pairs += 1;
        Ok(StereoFrame {
            width: self.width,
            height: self.height,
            left,
            right,
        })
    }

    /// Poses the visual scene as the physics stands. After an RK4 step MuJoCo's own poses are
    /// those of its last stage; these are computed for the state the step ended in.
    fn pose(&mut self, sim: &Simulation) {
        let physics = &sim.data;
        self.data.qpos_mut().copy_from_slice(physics.qpos());
        self.data
            .mocap_pos_mut()
            .copy_from_slice(physics.mocap_pos());
        self.data
            .mocap_quat_mut()
            .copy_from_slice(physics.mocap_quat());
        self.data.kinematics();
        self.data.camlight();
    }

    /// One eye's image, rows top-down.
    fn eye(&mut self, camera: usize) -> Result<Vec<u8>, String> {
        let start = Instant::now();
        let mut cam = MjvCamera::new_fixed(camera);
        self.scene.update(
            &mut self.data,
            &self.option,
            &MjvPerturb::default(),
            &mut cam,
        );
        let camera_x = self.data.cam_xpos()[camera][0];
        self.keep_road_near(camera_x);
        // SAFETY: a flag of the scene's own flag array.
        unsafe { self.scene.ffi_mut().flags[MjtRndFlag::mjRND_HAZE as usize] = 0 };
        let drawn = Instant::now();
        self.times.scene += drawn - start;
        let viewport = MjrRectangle::new(0, 0, self.width as i32, self.height as i32);
        self.scene.render(&viewport, &self.context);
        let read = Instant::now();
        self.times.draw += read - drawn;
        self.context
            .read_pixels(Some(&mut self.rgb), None, &viewport)
            .map_err(|e| e.to_string())?;
        // OpenGL reads rows bottom-up.
        let row = self.width * 3;
        let mut image = Vec::with_capacity(self.rgb.len());
        for r in (0..self.height).rev() {
            image.extend_from_slice(&self.rgb[r * row..(r + 1) * row]);
        }
        self.times.read += read.elapsed();
        Ok(image)
    }

    /// Leaves out of the scene the road tiles behind a camera at `camera_x`, and of each tile
    /// ahead either its coarse or its fine copy.
    fn keep_road_near(&mut self, camera_x: f64) {
        if self.tiles.is_empty() {
            return;
        }
        let wanted = |geom: &MjvGeom| {
            if geom.objtype != MjtObj::mjOBJ_GEOM as i32 {
                return true;
            }
            let Some(t) = self.tiles.iter().find(|t| t.id == geom.objid) else {
                return true;
            };
            let (x0, x1) = t.x_range_m;
            x1 >= camera_x - BEHIND_M && t.coarse == (x0 >= camera_x + FINE_ROAD_M)
        };
        // SAFETY: geoms are moved within the scene's own buffer, and the count only shrinks.
        unsafe {
            let n = self.scene.ngeom() as usize;
            let geoms = self.scene.geoms_mut();
            let mut kept = 0;
            for k in 0..n {
                if wanted(&geoms[k]) {
                    geoms.swap(kept, k);
                    kept += 1;
                }
            }
            self.scene.ffi_mut().ngeom = kept as i32;
        }
    }
}

/// The road tiles of a visual scene's model, by geom.
fn road_tiles(model: &MjModel) -> Vec<TileGeom> {
    let mut tiles = Vec::new();
    for coarse in [false, true] {
        for k in 0.. {
            let name = if coarse {
                mjcf::coarse_road_tile(k)
            } else {
                mjcf::road_tile(k)
            };
            let Some(id) = model.name_to_id(MjtObjBase::mjOBJ_GEOM, &name) else {
                break;
            };
            let x = model.geom_pos()[id][0];
            let half = model.hfield_size()[model.geom_dataid()[id] as usize][0];
            tiles.push(TileGeom {
                id: id as i32,
                coarse,
                x_range_m: (x - half, x + half),
            });
        }
    }
    tiles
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
        let frame = StereoRenderer::new(&sim).unwrap().render(&sim).unwrap();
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
        let f = r.render(&sim).unwrap();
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
