//! The simulator as a sensor source: each physics step becomes the bus messages a real rig would
//! send — IMU samples (`<ns>/imu/data`), the true camera pose (`<ns>/truth/camera_pose`) and,
//! when a frame is due, both eyes' images and camera info, where the wheels are
//! (`<ns>/truth/wheels`) and the car's velocity (`<ns>/vehicle/twist`, as a rig's CAN gives
//! it) — all stamped in sim time.

use bumpstop_models::{CameraMode, Eye, PartRatios, Scenario};

use crate::sim::projector::Projector;
use crate::sim::render::StereoRenderer;
use crate::sim::{ImuSample, SimError, Simulation};
use bumpstop_transport::messages::{
    CameraInfo, Encoded, Header, Image, Imu, Point, Point32, Polygon, PolygonStamped, Pose,
    PoseStamped, Quaternion, StringMessage, Time, Twist, TwistStamped, Vector3,
};
use bumpstop_transport::topics::Topics;

/// Frame names in the message headers.
pub const FRAME_LEFT: &str = "camera_left";
/// Frame of the right eye's images, tips and camera info.
pub const FRAME_RIGHT: &str = "camera_right";
/// Frame of the IMU messages.
pub const FRAME_IMU: &str = "imu";
/// Frame of the true camera pose.
pub const FRAME_WORLD: &str = "world";
/// Frame of the vehicle's velocity (x forward).
pub const FRAME_VEHICLE: &str = "base_link";

/// What the source was asked for that it cannot do.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// A setting the source cannot work with.
    #[error("{field}: {message}")]
    Setting {
        /// Name of the setting (e.g. `camera_rate_hz`).
        field: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// The simulation failed to build or run.
    #[error(transparent)]
    Sim(#[from] SimError),
}

/// A scenario's simulation publishing what its sensors see.
#[derive(Debug)]
pub struct SimSource {
    sim: Simulation,
    renderer: Option<StereoRenderer>,
    /// The `projected` camera mode's tips, instead of rendered images.
    projector: Option<Projector>,
    topics: Topics,
    steps_per_frame: usize,
    step: usize,
    steps: usize,
    imu: Vec<ImuSample>,
    /// Orientation covariance published with each IMU sample (tilt known, yaw unknown).
    orientation_covariance: [f64; 9],
    /// Covariances of each gyro and accelerometer reading: their white noise per sample,
    /// density² × rate (a floor of 1e-12 for the ideal unit: all zeros would read as unknown).
    angular_velocity_covariance: [f64; 9],
    linear_acceleration_covariance: [f64; 9],
    /// Stereo pairs and IMU samples produced so far.
    pub frames: u64,
    /// IMU samples produced so far.
    pub imu_samples: u64,
    /// Time spent in the physics steps (IMU and truth included).
    pub physics: std::time::Duration,
    /// Time spent encoding the images into their messages.
    pub encoding: std::time::Duration,
    /// The parts last published on `<ns>/truth/parts`; `None` before the first, or always for
    /// a car without faults.
    parts: Option<PartRatios>,
    /// Whether the scenario has faults, so the parts are published.
    publish_parts: bool,
    /// Messages produced behind a frame still drawing, in stamp order: they leave once the
    /// frames before them have their images.
    waiting: std::collections::VecDeque<Waiting>,
}

/// A message held back, or the place of a frame's messages (both eyes' images and camera
/// info) while it draws.
#[derive(Debug)]
enum Waiting {
    Message(Encoded),
    Frame {
        time_s: f64,
        messages: Option<Vec<Encoded>>,
    },
}

fn header(t: f64, frame: &str) -> Header {
    Header {
        stamp: Time::from_seconds(t),
        frame_id: frame.to_string(),
    }
}

impl SimSource {
    /// `camera_rate_hz` must divide the physics rate; `images` false skips rendering.
    pub fn new(
        scenario: &Scenario,
        topics: Topics,
        camera_rate_hz: f64,
        images: bool,
    ) -> Result<Self, SourceError> {
        let physics_hz = 1.0 / scenario.sim.timestep_s;
        let ratio = physics_hz / camera_rate_hz;
        if !(camera_rate_hz.is_finite() && camera_rate_hz > 0.0)
            || ratio < 1.0 - 1e-9
            || (ratio - ratio.round()).abs() > 1e-6
        {
            return Err(SourceError::Setting {
                field: "camera_rate_hz",
                message: format!(
                    "expected a rate that divides the physics rate {} Hz, got {camera_rate_hz}",
                    (physics_hz * 1e6).round() / 1e6
                ),
            });
        }
        let sim = Simulation::new(scenario)?;
        let projected = scenario.camera.mode == CameraMode::Projected;
        let renderer = if images && !projected {
            Some(StereoRenderer::new(&sim)?)
        } else {
            None
        };
        // The noise is seeded from the IMU's seed: one seed per run.
        let projector = (images && projected).then(|| Projector::new(&sim, scenario.imu.seed));
        Ok(Self {
            sim,
            renderer,
            projector,
            topics,
            steps_per_frame: ratio.round() as usize,
            step: 0,
            steps: scenario.steps(),
            imu: Vec::new(),
            orientation_covariance: {
                let tilt = scenario.imu.tilt_sigma_rad().powi(2);
                [tilt, 0.0, 0.0, 0.0, tilt, 0.0, 0.0, 0.0, 1e6]
            },
            angular_velocity_covariance: crate::imu_noise::reading_covariance(
                scenario.imu.gyro.noise_density,
                scenario.sim.imu_rate_hz,
            ),
            linear_acceleration_covariance: crate::imu_noise::reading_covariance(
                scenario.imu.accel.noise_density,
                scenario.sim.imu_rate_hz,
            ),
            frames: 0,
            imu_samples: 0,
            physics: std::time::Duration::ZERO,
            encoding: std::time::Duration::ZERO,
            parts: None,
            publish_parts: !scenario.faults.is_empty(),
            waiting: std::collections::VecDeque::new(),
        })
    }

    /// Every key the source publishes on, with its type.
    pub fn keys(&self) -> Vec<(String, &'static str)> {
        use bumpstop_transport::messages::RosMessage;
        let mut keys = vec![
            (self.topics.imu(), Imu::TYPE),
            (self.topics.camera_pose(), PoseStamped::TYPE),
        ];
        for eye in [Eye::Left, Eye::Right] {
            if self.renderer.is_some() {
                keys.push((self.topics.image(eye), Image::TYPE));
            }
            if self.projector.is_some() {
                keys.push((self.topics.markers(eye), PolygonStamped::TYPE));
            }
            if self.renderer.is_some() || self.projector.is_some() {
                keys.push((self.topics.camera_info(eye), CameraInfo::TYPE));
            }
        }
        if self.publish_parts {
            keys.push((self.topics.parts(), StringMessage::TYPE));
        }
        keys.push((self.topics.wheels(), StringMessage::TYPE));
        keys.push((self.topics.twist(), TwistStamped::TYPE));
        keys
    }

    /// Where the renderer's time went so far; none without rendered images.
    pub fn render_times(&self) -> Option<crate::sim::render::RenderTimes> {
        self.renderer.as_ref().map(StereoRenderer::times)
    }

    /// The running simulation.
    pub fn simulation(&self) -> &Simulation {
        &self.sim
    }

    /// Sim time after the last step.
    pub fn time_s(&self) -> f64 {
        self.sim.time_s()
    }

    /// Sim time the scenario runs for: its steps × physics step (s).
    pub fn duration_s(&self) -> f64 {
        self.steps as f64 * self.sim.scenario().sim.timestep_s
    }

    /// Advances one physics step and appends its messages to `out` in stamp order; `false`
    /// once the scenario's duration is done. With rendered images, a step's messages wait
    /// behind a frame still drawing and come out, in order, with a later step's (the last step
    /// gives all that is left).
    pub fn next_step(&mut self, out: &mut Vec<Encoded>) -> Result<bool, SourceError> {
        if self.step >= self.steps {
            return Ok(false);
        }
        if self.renderer.is_none() {
            self.produce_step(out)?;
            return Ok(true);
        }
        let mut produced = Vec::new();
        self.produce_step(&mut produced)?;
        self.waiting
            .extend(produced.into_iter().map(Waiting::Message));
        if self.step >= self.steps {
            while self.renderer.as_ref().is_some_and(|r| r.in_flight() > 0) {
                self.collect_frame()?;
            }
        }
        // Frames already drawn leave now, not when the next frame needs their place.
        while let Some(frame) = self
            .renderer
            .as_mut()
            .map(|r| r.poll())
            .transpose()?
            .flatten()
        {
            self.place_frame(frame)?;
        }
        while let Some(w) = self.waiting.front() {
            if matches!(w, Waiting::Frame { messages: None, .. }) {
                break;
            }
            match self.waiting.pop_front() {
                Some(Waiting::Message(m)) => out.push(m),
                Some(Waiting::Frame {
                    messages: Some(m), ..
                }) => out.extend(m),
                _ => {}
            }
        }
        Ok(true)
    }

    /// One physics step's messages, a frame's as a [`Waiting::Frame`] placeholder when its
    /// images are still drawing.
    fn produce_step(&mut self, out: &mut Vec<Encoded>) -> Result<(), SourceError> {
        // Frames at exact multiples of the frame period: the first one of the initial state.
        if self.step == 0 {
            self.render(out)?;
        }
        let stepped = std::time::Instant::now();
        let truth = self.sim.step(&mut self.imu)?;
        self.physics += stepped.elapsed();
        self.step += 1;
        for s in self.imu.drain(..) {
            let [w, x, y, z] = s.orientation;
            let [gx, gy, gz] = s.gyro_rad_per_s;
            let [ax, ay, az] = s.accel_m_per_s2;
            let msg = Imu {
                header: header(s.time_s, FRAME_IMU),
                orientation: Quaternion { x, y, z, w },
                orientation_covariance: self.orientation_covariance,
                angular_velocity: Vector3 {
                    x: gx,
                    y: gy,
                    z: gz,
                },
                angular_velocity_covariance: self.angular_velocity_covariance,
                linear_acceleration: Vector3 {
                    x: ax,
                    y: ay,
                    z: az,
                },
                linear_acceleration_covariance: self.linear_acceleration_covariance,
            };
            out.push(Encoded::new(self.topics.imu(), msg.header.stamp, &msg));
            self.imu_samples += 1;
        }
        let [w, x, y, z] = truth.camera_quat;
        let [px, py, pz] = truth.camera_pos_m;
        let pose = PoseStamped {
            header: header(truth.time_s, FRAME_WORLD),
            pose: Pose {
                position: Point {
                    x: px,
                    y: py,
                    z: pz,
                },
                orientation: Quaternion { x, y, z, w },
            },
        };
        out.push(Encoded::new(
            self.topics.camera_pose(),
            pose.header.stamp,
            &pose,
        ));
        if self.publish_parts {
            self.publish_parts(truth.time_s, out);
        }
        if self.step.is_multiple_of(self.steps_per_frame) {
            self.render(out)?;
            self.wheels(&truth, out);
            self.twist(&truth, out);
        }
        Ok(())
    }

    /// Where the wheels are in `truth`, at the camera's rate.
    fn wheels(&self, truth: &crate::sim::simulation::TruthSample, out: &mut Vec<Encoded>) {
        let stamp = Time::from_seconds(truth.time_s);
        let msg = StringMessage {
            data: serde_json::json!({
                "stamp_ns": stamp.nanoseconds(),
                "travel_m": truth.travel_m,
                "wheel_z_m": truth.wheel_z_m,
                "road_m": truth.road_m,
            })
            .to_string(),
        };
        out.push(Encoded::new(self.topics.wheels(), stamp, &msg));
    }

    /// The car's velocity in `truth`, in its own frame, at the camera's rate.
    fn twist(&self, truth: &crate::sim::simulation::TruthSample, out: &mut Vec<Encoded>) {
        let msg = TwistStamped {
            header: header(truth.time_s, FRAME_VEHICLE),
            twist: Twist {
                linear: Vector3 {
                    x: truth.speed_mps,
                    y: 0.0,
                    z: 0.0,
                },
                angular: Vector3::default(),
            },
        };
        out.push(Encoded::new(self.topics.twist(), msg.header.stamp, &msg));
    }

    /// The car's parts at `t`, when they differ from those last published.
    fn publish_parts(&mut self, t: f64, out: &mut Vec<Encoded>) {
        let now = self.sim.parts();
        if self.parts == Some(now) {
            return;
        }
        let stamp = Time::from_seconds(t);
        let msg = StringMessage {
            data: serde_json::json!({
                "stamp_ns": stamp.nanoseconds(),
                "spring": now.spring,
                "damper": now.damper,
                "tire": now.tire,
            })
            .to_string(),
        };
        out.push(Encoded::new(self.topics.parts(), stamp, &msg));
        self.parts = Some(now);
    }

    /// One eye's CameraInfo at `t`, as a message.
    fn camera_info(&self, eye: Eye, t: f64, frame_id: &str) -> Encoded {
        let rig = &self.sim.scenario().camera;
        let info = CameraInfo::from_calibration(&rig.camera_info(eye), header(t, frame_id));
        Encoded::new(self.topics.camera_info(eye), info.header.stamp, &info)
    }

    /// Both eyes' projected tips and camera info of the current state.
    fn project(&mut self, out: &mut Vec<Encoded>) -> Result<(), SourceError> {
        let Some(p) = self.projector.as_mut() else {
            return Ok(());
        };
        let t = self.sim.time_s();
        let tips = p.project(&mut self.sim, false)?;
        for ((eye, frame_id), tips) in [(Eye::Left, FRAME_LEFT), (Eye::Right, FRAME_RIGHT)]
            .into_iter()
            .zip(tips)
        {
            let msg = PolygonStamped {
                header: header(t, frame_id),
                polygon: Polygon {
                    points: tips
                        .iter()
                        .map(|tip| Point32 {
                            x: tip.u as f32,
                            y: tip.v as f32,
                            z: tip.area_px as f32,
                        })
                        .collect(),
                },
            };
            out.push(Encoded::new(
                self.topics.markers(eye),
                msg.header.stamp,
                &msg,
            ));
            out.push(self.camera_info(eye, t, frame_id));
        }
        self.frames += 1;
        Ok(())
    }

    /// Both eyes' images and camera info of the current state, if rendering; the projected
    /// tips in the `projected` camera mode.
    fn render(&mut self, out: &mut Vec<Encoded>) -> Result<(), SourceError> {
        let Some(full) = self.renderer.as_ref().map(|r| !r.can_submit()) else {
            return self.project(out);
        };
        let t = self.sim.time_s();
        if let Some(board) = self.sim.scenario().scene.chessboard.clone() {
            let pose = board.poses[self.frames as usize % board.poses.len()];
            place_chessboard(&mut self.sim, pose)?;
        }
        if full {
            self.collect_frame()?;
        }
        if let Some(r) = self.renderer.as_mut() {
            r.submit(&self.sim)?;
        }
        // What this step produced so far goes ahead of the frame; the rest waits behind it.
        self.waiting.extend(out.drain(..).map(Waiting::Message));
        self.waiting.push_back(Waiting::Frame {
            time_s: t,
            messages: None,
        });
        self.frames += 1;
        Ok(())
    }

    /// Waits for the oldest frame drawing and puts its images and camera info in its place.
    fn collect_frame(&mut self) -> Result<(), SourceError> {
        let Some(r) = self.renderer.as_mut() else {
            return Ok(());
        };
        let frame = r.collect()?;
        self.place_frame(frame)
    }

    /// Puts `frame`'s images and camera info in the place of the oldest frame waited for.
    fn place_frame(&mut self, frame: crate::sim::render::StereoFrame) -> Result<(), SourceError> {
        // The oldest frame waited for is the first placeholder without its messages.
        let Some((k, time_s)) = self.waiting.iter().enumerate().find_map(|(k, w)| match w {
            Waiting::Frame {
                time_s,
                messages: None,
            } => Some((k, *time_s)),
            _ => None,
        }) else {
            return Err(SourceError::Sim(SimError::Render {
                scenario: self.sim.scenario().name.clone(),
                message: "a frame came back that was not waited for".into(),
            }));
        };
        let encoding = std::time::Instant::now();
        let mut messages = Vec::with_capacity(4);
        for (eye, data, frame_id) in [
            (Eye::Left, frame.left, FRAME_LEFT),
            (Eye::Right, frame.right, FRAME_RIGHT),
        ] {
            let image = Image {
                header: header(time_s, frame_id),
                height: frame.height as u32,
                width: frame.width as u32,
                encoding: "rgb8".into(),
                is_bigendian: 0,
                step: 3 * frame.width as u32,
                data,
            };
            messages.push(Encoded::new(
                self.topics.image(eye),
                image.header.stamp,
                &image,
            ));
            messages.push(self.camera_info(eye, time_s, frame_id));
        }
        if let Some(Waiting::Frame { messages: slot, .. }) = self.waiting.get_mut(k) {
            *slot = Some(messages);
        }
        self.encoding += encoding.elapsed();
        Ok(())
    }
}

/// Moves the chessboard to `pose` (x, y, z in m, then rotations about x, y, z in degrees, in
/// the left eye's optical frame) and brings the kinematics up to date for the render. Only the
/// mocap body moves; the physics state is untouched.
fn place_chessboard(sim: &mut Simulation, pose: [f64; 6]) -> Result<(), SourceError> {
    use mujoco_rs::prelude::*;
    use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
    let (eye, m) = crate::sim::projector::left_eye_pose(sim)?;
    let body = sim
        .model()
        .name_to_id(
            MjtObjBase::mjOBJ_BODY,
            bumpstop_models::mjcf::names::CHESSBOARD,
        )
        .ok_or_else(|| SimError::Missing {
            scenario: sim.scenario().name.clone(),
            kind: "body",
            name: bumpstop_models::mjcf::names::CHESSBOARD.into(),
        })?;
    let mocap = sim.model().body_mocapid()[body] as usize;
    // World from optical: MuJoCo's camera axes with y and z turned (optical y down, z forward).
    let cam = Matrix3::from_row_slice(&m);
    let world_from_optical =
        Matrix3::from_columns(&[cam.column(0).into_owned(), -cam.column(1), -cam.column(2)]);
    let deg = std::f64::consts::PI / 180.0;
    let optical_from_board = Rotation3::from_axis_angle(&Vector3::z_axis(), pose[5] * deg)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), pose[4] * deg)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), pose[3] * deg);
    let rotation =
        Rotation3::from_matrix_unchecked(world_from_optical * optical_from_board.matrix());
    let q = UnitQuaternion::from_rotation_matrix(&rotation);
    let position =
        Vector3::from(eye) + world_from_optical * Vector3::new(pose[0], pose[1], pose[2]);
    sim.data.mocap_pos_mut()[mocap] = [position.x, position.y, position.z];
    sim.data.mocap_quat_mut()[mocap] = [q.w, q.i, q.j, q.k];
    sim.data.kinematics();
    Ok(())
}

impl crate::source::Source for SimSource {
    type Error = SourceError;

    fn keys(&self) -> Vec<(String, String)> {
        SimSource::keys(self)
            .into_iter()
            .map(|(k, t)| (k, t.to_string()))
            .collect()
    }

    fn next(&mut self, out: &mut Vec<Encoded>) -> Result<bool, SourceError> {
        self.next_step(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Frames draw while the physics goes on, yet every message leaves in stamp order, each
    /// image with its camera info, and the last step gives the frames still drawing.
    #[test]
    fn rendered_frames_leave_in_stamp_order_and_none_is_lost() {
        let mut s = Scenario::builtin("bump-20kmh").unwrap();
        s.duration_s = 0.2;
        let topics = Topics::new("t");
        let mut source = SimSource::new(&s, topics.clone(), 90.0, true).unwrap();
        let mut all = Vec::new();
        let mut drawn_ahead = 0;
        let dt = s.sim.timestep_s;
        loop {
            let mut out = Vec::new();
            if !source.next_step(&mut out).unwrap() {
                break;
            }
            // A frame drawn ahead leaves with a later step than the one it shows.
            drawn_ahead += out
                .iter()
                .filter(|m| m.topic == topics.image(Eye::Left))
                .filter(|m| (m.stamp.nanoseconds() as f64 * 1e-9 / dt).round() < source.step as f64)
                .count();
            all.extend(out);
        }
        assert!(
            drawn_ahead > 0,
            "every frame came out with the step that drew it"
        );
        // Each topic in stamp order, and each image in its place in the truth stream: after
        // every true pose stamped before it, before every one stamped after it.
        let stamp = |k: usize| all[k].stamp.nanoseconds();
        let pose = topics.camera_pose();
        for topic in [topics.imu(), pose.clone(), topics.image(Eye::Left)] {
            let at: Vec<usize> = (0..all.len()).filter(|&k| all[k].topic == topic).collect();
            assert!(
                at.windows(2).all(|w| stamp(w[0]) < stamp(w[1])),
                "{topic} out of stamp order"
            );
        }
        for k in (0..all.len()).filter(|&k| all[k].topic == topics.image(Eye::Left)) {
            let misplaced = (0..all.len()).find(|&j| {
                all[j].topic == pose
                    && ((j < k && stamp(j) > stamp(k)) || (j > k && stamp(j) < stamp(k)))
            });
            assert!(
                misplaced.is_none(),
                "image at {} out of its place",
                stamp(k)
            );
        }
        let frames = (s.duration_s * 90.0).round() as usize + 1;
        for eye in [Eye::Left, Eye::Right] {
            let (image, info) = (topics.image(eye), topics.camera_info(eye));
            let at: Vec<usize> = (0..all.len()).filter(|&k| all[k].topic == image).collect();
            assert_eq!(at.len(), frames, "{eye:?} images");
            for k in at {
                assert_eq!(all[k + 1].topic, info, "an image without its camera info");
                assert_eq!(all[k + 1].stamp, all[k].stamp);
            }
        }
        assert_eq!(source.frames as usize, frames);
    }
}
