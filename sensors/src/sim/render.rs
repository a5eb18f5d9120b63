//! Offscreen stereo rendering of a simulation: both eyes of the roof camera through EGL (Mesa's
//! llvmpipe on a CPU-only machine, the NVIDIA driver where one exists) or OSMesa (scenario
//! `[render] gl`), RGB with top-down rows.
//!
//! The renderer keeps its own copy of the scene as the cameras see it ([`mjcf::Purpose::Visual`]);
//! the physics runs without the static geometry. Each frame takes the physics state, poses the
//! visual copy, and draws only what the camera can use: road tiles behind the camera are left
//! out, those ahead are drawn at the detail their distance needs ([`LEVEL_FROM_M`]), and cones
//! further than [`CONES_DRAWN_M`] are not drawn. The car's own body and wheels (geom
//! group 1) and its tendons are hidden, as a roof camera looking ahead does not see them; the
//! sky is a wall of one colour kept ahead of the camera, without haze; multisampling and
//! shadows are off unless the scenario's `[render]` asks.

use std::sync::Arc;
use std::time::{Duration, Instant};

use bumpstop_models::mjcf::{self, names};
use bumpstop_models::scenario::Gl;
use mujoco_rs::prelude::*;

use crate::sim::egl::EglContext;
use crate::sim::osmesa::OsmesaContext;
use crate::{SimError, Simulation};

/// From how far ahead of the camera (m) a road tile is drawn at each level of detail of
/// [`mjcf::ROAD_STRIDES`] (by where the tile starts): the profile's 5 cm samples within 10 m,
/// then 20 cm, 50 cm and 2 m, each about what a pixel row spans on the road there.
pub const LEVEL_FROM_M: [f64; 4] = [f64::NEG_INFINITY, 10.0, 25.0, 60.0];

/// How far behind the camera (m) a road tile may end, or a cone stand, and still be drawn.
const BEHIND_M: f64 = 5.0;

/// How far ahead of the camera (m) cones are drawn: beyond it a cone's silhouette is a few
/// pixels, far under the smallest the monitor takes
/// ([`crate::sim::projector::MIN_AREA_PX`]).
pub const CONES_DRAWN_M: f64 = 100.0;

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

/// Where a renderer's time went, summed over its frames; the stages over both eyes' threads,
/// which run at once.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RenderTimes {
    /// Stereo pairs rendered.
    pub pairs: u64,
    /// Wall time the caller spent submitting frames and waiting for their images (frames
    /// drawing while the caller steps the physics cost none).
    pub wall: Duration,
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
    fn renderer(&self) -> Option<String> {
        match self {
            Self::Egl(c) => c.renderer(),
            Self::Osmesa(c) => c.renderer(),
        }
    }

    fn make_current(&mut self) -> Result<(), String> {
        match self {
            Self::Egl(c) => c.make_current(),
            Self::Osmesa(c) => c.make_current(),
        }
    }
}

/// A static geom the renderer draws only near the camera.
#[derive(Debug, Clone, Copy)]
enum Near {
    /// A road tile's copy at a level of detail, and where the tile lies along the road.
    Tile { level: usize, x_range_m: (f64, f64) },
    /// A cone's body or band, and where it stands along the road.
    Cone { x_m: f64 },
}

/// The physics state a frame is drawn from: what poses the visual scene.
#[derive(Debug, Clone)]
struct Pose {
    qpos: Vec<f64>,
    mocap_pos: Vec<[f64; 3]>,
    mocap_quat: Vec<[f64; 4]>,
}

/// What an eye's thread answers: its image and the time it took, stage by stage.
type EyeAnswer = Result<(Vec<u8>, RenderTimes), String>;

/// One eye's renderer on the thread that made its OpenGL context.
struct EyeThread {
    to: Option<std::sync::mpsc::Sender<Arc<Pose>>>,
    from: std::sync::mpsc::Receiver<EyeAnswer>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for EyeThread {
    fn drop(&mut self) {
        // Closing the channel ends the thread's loop; its renderer drops on its own thread.
        self.to.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl EyeThread {
    /// Starts the eye's thread; gives it and the name of the GL renderer it obtained.
    fn spawn(setup: EyeSetup) -> Result<(Self, String), String> {
        let (to, poses) = std::sync::mpsc::channel::<Arc<Pose>>();
        let (answer, from) = std::sync::mpsc::channel::<EyeAnswer>();
        let thread = std::thread::Builder::new()
            .name(format!("render-{}", setup.camera))
            .spawn(move || {
                let mut eye = match EyeRenderer::new(setup) {
                    Ok(eye) => {
                        // The first answer names the GL renderer.
                        let name = eye.gl_context.renderer().unwrap_or_default();
                        let _ = answer.send(Ok((name.into_bytes(), RenderTimes::default())));
                        eye
                    }
                    Err(e) => {
                        let _ = answer.send(Err(e));
                        return;
                    }
                };
                while let Ok(pose) = poses.recv() {
                    if answer.send(eye.render(&pose)).is_err() {
                        return;
                    }
                }
            })
            .map_err(|e| format!("cannot start a render thread: {e}"))?;
        let me = Self {
            to: Some(to),
            from,
            thread: Some(thread),
        };
        let (name, _) = me.answer()?;
        Ok((me, String::from_utf8_lossy(&name).into_owned()))
    }

    fn send(&self, pose: &Arc<Pose>) -> Result<(), String> {
        self.to
            .as_ref()
            .and_then(|to| to.send(pose.clone()).ok())
            .ok_or_else(|| "a render thread ended".to_string())
    }

    fn answer(&self) -> EyeAnswer {
        self.from
            .recv()
            .map_err(|_| "a render thread ended".to_string())?
    }

    /// The answer if it is in, without waiting.
    fn try_answer(&self) -> Option<EyeAnswer> {
        match self.from.try_recv() {
            Ok(answer) => Some(answer),
            Err(std::sync::mpsc::TryRecvError::Empty) => None,
            Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                Some(Err("a render thread ended".to_string()))
            }
        }
    }
}

/// Stereo pairs a [`StereoRenderer`] draws at once, each with its two eyes' threads and
/// contexts; the simulator steps on while they draw. One: with two pairs (four contexts) Mesa's
/// llvmpipe crashed once in nine rendered 120 s drives, a segfault in `swrast_dri.so` on an
/// eye's thread. Its contexts share one screen, and a read-back looks through every context's
/// scene while the others are drawing (docs/results/2026-12-25-real-time.md).
pub const FRAMES_IN_FLIGHT: usize = 1;

/// A stereo renderer with the scenario's camera resolution, on the scenario's OpenGL
/// (`[render] gl`): each eye of each of [`FRAMES_IN_FLIGHT`] pairs on a thread and an OpenGL
/// context of its own, so that one eye's geometry is transformed while another's is
/// rasterised. Frames are submitted ([`Self::submit`]) and collected ([`Self::collect`]) in
/// order.
pub struct StereoRenderer {
    pairs: Vec<[EyeThread; 2]>,
    /// The pair the next frame goes to.
    next: usize,
    /// The pairs of the frames submitted and not yet collected, oldest first.
    in_flight: std::collections::VecDeque<usize>,
    /// The oldest frame's images that are in, by eye.
    arrived: [Option<(Vec<u8>, RenderTimes)>; 2],
    scenario: String,
    /// The GL renderer's name, as `glGetString(GL_RENDERER)` gives it.
    renderer: String,
    model: Arc<MjModel>,
    gl: Gl,
    width: usize,
    height: usize,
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
        let gl = scenario.render.gl;
        if gl == Gl::Osmesa && std::env::var("MUJOCO_GL").as_deref() != Ok("osmesa") {
            return Err(fail(
                "OSMesa rendering needs MUJOCO_GL=osmesa in the environment before the program starts".into(),
            ));
        }
        let [w, h] = scenario.camera.resolution;
        let setup = |camera| EyeSetup {
            model: model.clone(),
            camera,
            gl,
            width: w,
            height: h,
        };
        let mut pairs = Vec::with_capacity(FRAMES_IN_FLIGHT);
        let mut renderer = String::new();
        for _ in 0..FRAMES_IN_FLIGHT {
            let (l, name) = EyeThread::spawn(setup(left)).map_err(&fail)?;
            let (r, _) = EyeThread::spawn(setup(right)).map_err(&fail)?;
            renderer = name;
            pairs.push([l, r]);
        }
        Ok(Self {
            pairs,
            next: 0,
            in_flight: std::collections::VecDeque::with_capacity(FRAMES_IN_FLIGHT),
            arrived: [None, None],
            scenario: scenario.name.clone(),
            renderer,
            model,
            gl,
            width: w as usize,
            height: h as usize,
            times: RenderTimes::default(),
        })
    }

    /// The OpenGL this renderer runs on.
    pub fn gl(&self) -> Gl {
        self.gl
    }

    /// The GL renderer obtained (`llvmpipe (LLVM …)` is Mesa's software renderer: EGL falls
    /// back to it where no GPU driver answers).
    pub fn gl_renderer(&self) -> &str {
        &self.renderer
    }

    /// Where this renderer's time went so far, summed over both eyes' threads.
    pub fn times(&self) -> RenderTimes {
        self.times
    }

    /// The visual scene's model, with the static geometry the physics leaves out.
    pub fn model(&self) -> &MjModel {
        &self.model
    }

    /// Frames submitted and not yet collected.
    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// Whether another frame can be submitted before the oldest is collected.
    pub fn can_submit(&self) -> bool {
        self.in_flight.len() < self.pairs.len()
    }

    /// Starts drawing both eyes for the simulation's current state (time
    /// [`Simulation::time_s`]); an error when [`FRAMES_IN_FLIGHT`] frames are already drawing.
    pub fn submit(&mut self, sim: &Simulation) -> Result<(), SimError> {
        let fail = |message: String| SimError::Render {
            scenario: sim.scenario().name.clone(),
            message,
        };
        if !self.can_submit() {
            return Err(fail(format!(
                "{FRAMES_IN_FLIGHT} frames are drawing: collect one before submitting another"
            )));
        }
        let start = Instant::now();
        let physics = &sim.data;
        let pose = Arc::new(Pose {
            qpos: physics.qpos().to_vec(),
            mocap_pos: physics.mocap_pos().to_vec(),
            mocap_quat: physics.mocap_quat().to_vec(),
        });
        self.times.scene += start.elapsed();
        for eye in &self.pairs[self.next] {
            eye.send(&pose).map_err(&fail)?;
        }
        self.in_flight.push_back(self.next);
        self.next = (self.next + 1) % self.pairs.len();
        self.times.wall += start.elapsed();
        Ok(())
    }

    /// Draws both eyes for the simulation's current state and waits for them (with no other
    /// frame drawing).
    pub fn render(&mut self, sim: &Simulation) -> Result<StereoFrame, SimError> {
        self.submit(sim)?;
        while self.in_flight.len() > 1 {
            self.collect()?;
        }
        self.collect()
    }

    /// The oldest frame's images if both eyes have finished it, without waiting.
    pub fn poll(&mut self) -> Result<Option<StereoFrame>, SimError> {
        let Some(&pair) = self.in_flight.front() else {
            return Ok(None);
        };
        for (k, eye) in self.pairs[pair].iter().enumerate() {
            if self.arrived[k].is_none()
                && let Some(answer) = eye.try_answer()
            {
                self.arrived[k] = Some(answer.map_err(|message| SimError::Render {
                    scenario: self.scenario.clone(),
                    message,
                })?);
            }
        }
        if self.arrived.iter().all(Option::is_some) {
            self.collect().map(Some)
        } else {
            Ok(None)
        }
    }

    /// Waits for the oldest frame submitted and gives its images; an error when none is
    /// drawing.
    pub fn collect(&mut self) -> Result<StereoFrame, SimError> {
        let start = Instant::now();
        let fail = |message: String| SimError::Render {
            scenario: self.scenario.clone(),
            message,
        };
        let pair = self
            .in_flight
            .pop_front()
            .ok_or_else(|| fail("no frame is drawing".into()))?;
        let mut images = Vec::with_capacity(2);
        for (k, eye) in self.pairs[pair].iter().enumerate() {
            let (image, t) = match self.arrived[k].take() {
                Some(answer) => answer,
                None => eye.answer().map_err(&fail)?,
            };
            self.times.scene += t.scene;
            self.times.draw += t.draw;
            self.times.read += t.read;
            images.push(image);
        }
        self.times.pairs += 1;
        self.times.wall += start.elapsed();
        let right = images.pop().unwrap_or_default();
        let left = images.pop().unwrap_or_default();
        Ok(StereoFrame {
            width: self.width,
            height: self.height,
            left,
            right,
        })
    }
}

/// What an eye's renderer is made from.
struct EyeSetup {
    model: Arc<MjModel>,
    camera: usize,
    gl: Gl,
    width: u32,
    height: u32,
}

/// One eye: its OpenGL context, MuJoCo's scene and rendering context, and the visual scene's
/// state. Fields drop in order: MuJoCo's GL resources go while the OpenGL context lives.
struct EyeRenderer {
    scene: MjvScene,
    context: MjrContext,
    gl_context: Context,
    option: MjvOption,
    /// The visual scene's state, posed from the physics at each frame.
    data: MjData<Arc<MjModel>>,
    /// By geom id: the static geoms drawn only near the camera.
    near: Vec<Option<Near>>,
    sky: Option<i32>,
    camera: usize,
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

impl EyeRenderer {
    /// Opens the OpenGL context on this thread and uploads the model to it.
    fn new(setup: EyeSetup) -> Result<Self, String> {
        let EyeSetup {
            model,
            camera,
            gl,
            width,
            height,
        } = setup;
        let mut option = MjvOption::default();
        option.geomgroup[1] = 0;
        option.geomgroup[mjcf::COARSE_GROUP] = 1;
        option.flags[MjtVisFlag::mjVIS_TENDON as usize] = 0;
        let gl_context = match gl {
            Gl::Egl => Context::Egl(EglContext::new(width, height)?),
            Gl::Osmesa => Context::Osmesa(OsmesaContext::new(width, height)?),
        };
        // SAFETY: the context was made current on this thread just above.
        let mut context = unsafe { MjrContext::new(&model) };
        context.offscreen();
        Ok(Self {
            scene: MjvScene::new(&model, model.ffi().ngeom as usize + 100),
            context,
            gl_context,
            option,
            near: near_geoms(&model),
            sky: model
                .name_to_id(MjtObjBase::mjOBJ_GEOM, mjcf::SKY)
                .map(|id| id as i32),
            data: MjData::new(model),
            camera,
            width: width as usize,
            height: height as usize,
            rgb: vec![0; width as usize * height as usize * 3],
        })
    }

    /// The eye's image of the visual scene posed as `pose`, rows top-down. MuJoCo's own poses
    /// after an RK4 step are those of its last stage; these are computed for the state the
    /// step ended in.
    fn render(&mut self, pose: &Pose) -> EyeAnswer {
        let mut times = RenderTimes::default();
        let start = Instant::now();
        self.gl_context.make_current()?;
        self.data.qpos_mut().copy_from_slice(&pose.qpos);
        self.data.mocap_pos_mut().copy_from_slice(&pose.mocap_pos);
        self.data.mocap_quat_mut().copy_from_slice(&pose.mocap_quat);
        self.data.kinematics();
        self.data.camlight();
        let mut cam = MjvCamera::new_fixed(self.camera);
        self.scene.update(
            &mut self.data,
            &self.option,
            &MjvPerturb::default(),
            &mut cam,
        );
        let eye = self.data.cam_xpos()[self.camera];
        self.keep_near(eye[0]);
        self.keep_sky_ahead(eye);
        // SAFETY: a flag of the scene's own flag array.
        unsafe { self.scene.ffi_mut().flags[MjtRndFlag::mjRND_HAZE as usize] = 0 };
        let drawn = Instant::now();
        times.scene = drawn - start;
        let viewport = MjrRectangle::new(0, 0, self.width as i32, self.height as i32);
        self.scene.render(&viewport, &self.context);
        let read = Instant::now();
        times.draw = read - drawn;
        self.context
            .read_pixels(Some(&mut self.rgb), None, &viewport)
            .map_err(|e| e.to_string())?;
        // OpenGL reads rows bottom-up.
        let row = self.width * 3;
        let mut image = Vec::with_capacity(self.rgb.len());
        for r in (0..self.height).rev() {
            image.extend_from_slice(&self.rgb[r * row..(r + 1) * row]);
        }
        times.read = read.elapsed();
        Ok((image, times))
    }

    /// Puts the sky [`mjcf::SKY_M`] ahead of a camera at `eye`.
    fn keep_sky_ahead(&mut self, eye: [f64; 3]) {
        let Some(sky) = self.sky else {
            return;
        };
        let n = self.scene.ngeom() as usize;
        // SAFETY: one geom of the scene's own buffer changes its position.
        let geoms = unsafe { self.scene.geoms_mut() };
        if let Some(g) = geoms[..n]
            .iter_mut()
            .find(|g| g.objtype == MjtObj::mjOBJ_GEOM as i32 && g.objid == sky)
        {
            g.pos = [(eye[0] + mjcf::SKY_M) as f32, eye[1] as f32, eye[2] as f32];
        }
    }

    /// Leaves out of the scene what a camera at `camera_x` cannot use: the road tiles behind
    /// it, of each tile ahead every copy but the one at the detail its distance needs, and the
    /// cones behind it or beyond [`CONES_DRAWN_M`].
    fn keep_near(&mut self, camera_x: f64) {
        let wanted = |geom: &MjvGeom| {
            if geom.objtype != MjtObj::mjOBJ_GEOM as i32 {
                return true;
            }
            match self.near.get(geom.objid as usize).copied().flatten() {
                None => true,
                Some(Near::Cone { x_m }) => {
                    x_m >= camera_x - BEHIND_M && x_m <= camera_x + CONES_DRAWN_M
                }
                Some(Near::Tile {
                    level,
                    x_range_m: (x0, x1),
                }) => {
                    let ahead = x0 - camera_x;
                    let wanted = LEVEL_FROM_M
                        .iter()
                        .rposition(|&from| ahead >= from)
                        .unwrap_or(0);
                    x1 >= camera_x - BEHIND_M && level == wanted
                }
            }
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

/// The static geoms of a visual scene's model drawn only near the camera, by geom id: the road
/// tiles, and the cones (the world's mesh geoms).
fn near_geoms(model: &MjModel) -> Vec<Option<Near>> {
    let ngeom = model.ffi().ngeom as usize;
    let mut near = vec![None; ngeom];
    for (id, slot) in near.iter_mut().enumerate() {
        if model.geom_bodyid()[id] == 0 && model.geom_type()[id] == MjtGeomBase::mjGEOM_MESH {
            *slot = Some(Near::Cone {
                x_m: model.geom_pos()[id][0],
            });
        }
    }
    for level in 0..mjcf::ROAD_STRIDES.len() {
        for k in 0.. {
            let Some(id) = model.name_to_id(MjtObjBase::mjOBJ_GEOM, &mjcf::road_tile(level, k))
            else {
                break;
            };
            let x = model.geom_pos()[id][0];
            let half = model.hfield_size()[model.geom_dataid()[id] as usize][0];
            near[id] = Some(Near::Tile {
                level,
                x_range_m: (x - half, x + half),
            });
        }
    }
    near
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

    /// What an eye's scene held after a frame: each road tile once, at the level its
    /// distance asks, none behind; no cone beyond the drawn distance; the sky ahead.
    #[test]
    fn the_scene_holds_what_the_camera_can_use() {
        let mut s = Scenario::builtin("road-b-20kmh").unwrap();
        s.duration_s = 30.0;
        let mut sim = Simulation::new(&s).unwrap();
        for _ in 0..9000 {
            sim.step(&mut Vec::new()).unwrap();
        }
        let model = Arc::new(MjModel::from_xml_string(&mjcf::scene(&s)).unwrap());
        let camera = model
            .name_to_id(MjtObjBase::mjOBJ_CAMERA, names::CAMERA_RIGHT)
            .unwrap();
        let mut r = EyeRenderer::new(EyeSetup {
            model,
            camera,
            gl: Gl::Egl,
            width: 640,
            height: 480,
        })
        .unwrap();
        let pose = Pose {
            qpos: sim.data.qpos().to_vec(),
            mocap_pos: sim.data.mocap_pos().to_vec(),
            mocap_quat: sim.data.mocap_quat().to_vec(),
        };
        r.render(&pose).unwrap();
        let eye = r.data.cam_xpos()[camera];
        let geoms = &r.scene.geoms()[..r.scene.ngeom() as usize];
        let mut tiles = std::collections::BTreeMap::new();
        let (mut cones, mut sky) = (0, None);
        for g in geoms
            .iter()
            .filter(|g| g.objtype == MjtObj::mjOBJ_GEOM as i32)
        {
            match r.near[g.objid as usize] {
                Some(Near::Tile { level, x_range_m }) => {
                    assert!(
                        x_range_m.1 >= eye[0] - BEHIND_M,
                        "{x_range_m:?} behind {eye:?}"
                    );
                    let ahead = x_range_m.0 - eye[0];
                    let expected = LEVEL_FROM_M.iter().rposition(|&f| ahead >= f).unwrap();
                    assert_eq!(level, expected, "tile at {x_range_m:?}, camera at {eye:?}");
                    *tiles.entry((x_range_m.0 * 1e3).round() as i64).or_insert(0) += 1;
                }
                Some(Near::Cone { x_m }) => {
                    assert!(x_m <= eye[0] + CONES_DRAWN_M && x_m >= eye[0] - BEHIND_M);
                    cones += 1;
                }
                None if Some(g.objid) == r.sky => sky = Some(g.pos),
                None => {}
            }
        }
        assert!(tiles.values().all(|&n| n == 1), "{tiles:?}");
        // The road ahead to the end of the drive, without a gap: 10 m tiles.
        assert!(
            tiles.len() as f64
                >= (s.speed_mps * s.duration_s + 120.0 - eye[0]) / mjcf::TILE_M - 1.0
        );
        assert!(cones > 20, "{cones} cones");
        let sky = sky.expect("the sky is drawn");
        assert!(
            (f64::from(sky[0]) - eye[0] - mjcf::SKY_M).abs() < 0.01,
            "{sky:?} vs {eye:?}"
        );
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
