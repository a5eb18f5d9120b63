//! One eye of the stereo renderer: its thread, its OpenGL context and MuJoCo's scene of the
//! visual model, and what it leaves out of that scene (road tiles behind the camera or at a
//! detail their distance does not need, cones too far to be measured, the sky kept ahead).

use std::sync::Arc;
use std::time::Instant;

use bumpstop_models::mjcf;
use bumpstop_models::scenario::Gl;
use mujoco_rs::prelude::*;

use super::RenderTimes;
use crate::sim::egl::EglContext;
use crate::sim::osmesa::OsmesaContext;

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
pub(super) struct Pose {
    pub(super) qpos: Vec<f64>,
    pub(super) mocap_pos: Vec<[f64; 3]>,
    pub(super) mocap_quat: Vec<[f64; 4]>,
}

/// What an eye's thread answers: its image and the time it took, stage by stage.
type EyeAnswer = Result<(Vec<u8>, RenderTimes), String>;

/// One eye's renderer on the thread that made its OpenGL context.
pub(super) struct EyeThread {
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
    pub(super) fn spawn(setup: EyeSetup) -> Result<(Self, String), String> {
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

    pub(super) fn send(&self, pose: &Arc<Pose>) -> Result<(), String> {
        self.to
            .as_ref()
            .and_then(|to| to.send(pose.clone()).ok())
            .ok_or_else(|| "a render thread ended".to_string())
    }

    pub(super) fn answer(&self) -> EyeAnswer {
        self.from
            .recv()
            .map_err(|_| "a render thread ended".to_string())?
    }

    /// The answer if it is in, without waiting.
    pub(super) fn try_answer(&self) -> Option<EyeAnswer> {
        match self.from.try_recv() {
            Ok(answer) => Some(answer),
            Err(std::sync::mpsc::TryRecvError::Empty) => None,
            Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                Some(Err("a render thread ended".to_string()))
            }
        }
    }
}

/// What an eye's renderer is made from.
pub(super) struct EyeSetup {
    pub(super) model: Arc<MjModel>,
    pub(super) camera: usize,
    pub(super) gl: Gl,
    pub(super) width: u32,
    pub(super) height: u32,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Simulation;
    use bumpstop_models::Scenario;
    use bumpstop_models::mjcf::names;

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
}
