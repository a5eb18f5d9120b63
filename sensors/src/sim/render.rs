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

use crate::{SimError, Simulation};

mod eye;

pub use eye::{CONES_DRAWN_M, LEVEL_FROM_M};
use eye::{EyeSetup, EyeThread, Pose};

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

    /// Draws both eyes for the simulation's current state and waits for them; an error while
    /// another frame is drawing.
    pub fn render(&mut self, sim: &Simulation) -> Result<StereoFrame, SimError> {
        if !self.in_flight.is_empty() {
            return Err(SimError::Render {
                scenario: self.scenario.clone(),
                message: "a frame is drawing: collect it before rendering another".into(),
            });
        }
        self.submit(sim)?;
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
