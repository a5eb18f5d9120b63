//! The MuJoCo simulation of a scenario: loads the generated MJCF, places the road followers under
//! the tires every step, steps the physics, and samples the IMU and the ground truth.
//!
//! Time is the simulation's own: sample stamps are multiples of the physics step (truth) or of
//! the IMU period, never the wall clock.

use std::sync::Arc;

use bumpstop_models::channels::{ChannelRecord, vehicle_channel_names};
use bumpstop_models::mjcf::{self, CarGeometry, names, track_of};
use bumpstop_models::scenario::Integrator;
use bumpstop_models::vehicle::GRAVITY_M_PER_S2;
use bumpstop_models::{Corner, Scenario};

use crate::imu_noise::ImuNoise;
use mujoco_rs::prelude::*;
use nalgebra::{Quaternion, Rotation3, UnitQuaternion, Vector3};

/// What can go wrong when building or running a simulation.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// MuJoCo rejected the generated scene of `scenario`; `message` is its error.
    #[error("MuJoCo rejected the scene of scenario `{scenario}`: {message}")]
    Load {
        /// Name of the scenario.
        scenario: String,
        /// MuJoCo's error.
        message: String,
    },
    /// The scene lacks a named element the simulation needs.
    #[error("scene of scenario `{scenario}` lacks {kind} `{name}`")]
    Missing {
        /// Name of the scenario.
        scenario: String,
        /// Kind of element: `camera`, `site`, `joint`, `sensor`, `body`, …
        kind: &'static str,
        /// Name of the missing element.
        name: String,
    },
    /// Rendering `scenario` failed; `message` says why.
    #[error(
        "rendering scenario `{scenario}` failed: {message} (offscreen rendering needs EGL: libegl1 and Mesa, see .ci/setup)"
    )]
    Render {
        /// Name of the scenario.
        scenario: String,
        /// Why rendering failed.
        message: String,
    },
    /// The state of `scenario` stopped being finite in the step that began at `time_s` (s).
    #[error("simulation of `{scenario}` diverged at t = {time_s:.4} s (state no longer finite)")]
    Diverged {
        /// Name of the scenario.
        scenario: String,
        /// Start of the step that diverged (s).
        time_s: f64,
    },
}

/// Ground truth at one physics step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// Simulation time of the sample (s).
    pub time_s: f64,
    /// Distance travelled by the car since the start.
    pub travel_m: f64,
    /// The car's forward speed over the road (m/s).
    pub speed_mps: f64,
    /// Body bounce at the centre of gravity, from equilibrium.
    pub body_z_m: f64,
    /// Body pitch (nose down positive) and roll (left up positive).
    pub pitch_rad: f64,
    /// Body roll, left up positive (rad).
    pub roll_rad: f64,
    /// Vertical displacement of each hub from equilibrium (FL, FR, RL, RR).
    pub wheel_z_m: [f64; 4],
    /// Road input under each tire (the follower height).
    pub road_m: [f64; 4],
    /// Rig centre (the IMU site, on the camera's pitch axis) in world coordinates.
    pub camera_pos_m: [f64; 3],
    /// Orientation of the rig, world ← rig, as (w, x, y, z).
    pub camera_quat: [f64; 4],
    /// Vertical (world z) acceleration of the body above each suspension mount, gravity removed
    /// (FL, FR, RL, RR), from MuJoCo accelerometers there.
    pub body_corner_accel_m_per_s2: [f64; 4],
}

impl TruthSample {
    /// Vertical displacement of the camera from its start height.
    pub fn camera_dz_m(&self, start: &TruthSample) -> f64 {
        self.camera_pos_m[2] - start.camera_pos_m[2]
    }
}

/// One IMU reading: rates and specific force in the IMU frame (x forward, y left, z up),
/// orientation world ← IMU as (w, x, y, z) — ideal, or with the scenario's `[imu]` noise and
/// the onboard attitude filter of [`crate::imu_noise`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Simulation time of the reading (s).
    pub time_s: f64,
    /// Angular rate about the IMU's x, y, z (rad/s).
    pub gyro_rad_per_s: [f64; 3],
    /// Specific force along the IMU's x, y, z (m/s²).
    pub accel_m_per_s2: [f64; 3],
    /// Orientation, world ← IMU, as a unit quaternion (w, x, y, z).
    pub orientation: [f64; 4],
}

/// A whole run: truth at every physics step, IMU at its own rate.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Record {
    /// Ground truth, one sample per physics step.
    pub truth: Vec<TruthSample>,
    /// IMU readings at the IMU's rate.
    pub imu: Vec<ImuSample>,
}

impl Record {
    /// The truth as a channel record for modal identification, every `every`-th physics step:
    /// body-corner accelerations, camera vertical displacement from its start, pitch, roll (the
    /// channels of [`bumpstop_models::linear_run::linear_road_record`]).
    pub fn channels(&self, every: usize) -> ChannelRecord {
        let every = every.max(1);
        let picked: Vec<&TruthSample> = self.truth.iter().step_by(every).collect();
        let start = self.truth.first().copied();
        let dt = match self.truth.get(1) {
            Some(t) => t.time_s - self.truth[0].time_s,
            None => 1.0,
        };
        let mut data: Vec<Vec<f64>> = (0..4)
            .map(|i| {
                picked
                    .iter()
                    .map(|t| t.body_corner_accel_m_per_s2[i])
                    .collect()
            })
            .collect();
        data.push(
            picked
                .iter()
                .map(|t| start.map_or(0.0, |s| t.camera_dz_m(&s)))
                .collect(),
        );
        data.push(picked.iter().map(|t| t.pitch_rad).collect());
        data.push(picked.iter().map(|t| t.roll_rad).collect());
        ChannelRecord {
            rate_hz: 1.0 / (dt * every as f64),
            start_s: start.map_or(0.0, |s| s.time_s),
            names: vehicle_channel_names(),
            data,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Ids {
    mocap: [usize; 4],
    gyro_adr: usize,
    accel_adr: usize,
    quat_adr: usize,
    camera_pos_adr: usize,
    hub_pos_adr: [usize; 4],
    corner_accel_adr: [usize; 4],
    qpos_x: usize,
    qpos_z: usize,
    qpos_pitch: usize,
    qpos_roll: usize,
    qpos_suspension: [usize; 4],
    qvel_x: usize,
}

/// A running simulation of one scenario.
#[derive(Debug)]
pub struct Simulation {
    scenario: Scenario,
    geometry: CarGeometry,
    pub(crate) data: MjData<Arc<MjModel>>,
    ids: Ids,
    step: u64,
    imu_taken: u64,
    last: Option<(TruthSample, ImuSample)>,
    noise: ImuNoise,
    parts: Option<super::parts::Parts>,
    /// Each part's ratio to nominal now, kept as the parts change.
    ratios: bumpstop_models::PartRatios,
}

impl Simulation {
    /// Loads `scenario`'s generated scene for the physics ([`mjcf::Purpose::Physics`]: no static
    /// geometry), with the car at its start speed; fails if MuJoCo rejects the scene or it
    /// lacks an element the simulation needs.
    pub fn new(scenario: &Scenario) -> Result<Self, SimError> {
        let xml = mjcf::scene_for(scenario, mjcf::Purpose::Physics);
        let model = MjModel::from_xml_string(&xml).map_err(|e| SimError::Load {
            scenario: scenario.name.clone(),
            message: format!("{e:?}"),
        })?;
        let model = Arc::new(model);
        let missing = |kind, name: &str| SimError::Missing {
            scenario: scenario.name.clone(),
            kind,
            name: name.to_string(),
        };
        let id = |t: MjtObjBase, kind: &'static str, name: &str| {
            model.name_to_id(t, name).ok_or_else(|| missing(kind, name))
        };
        let site = |name: &str| id(MjtObjBase::mjOBJ_SITE, "site", name);
        let joint = |name: &str| id(MjtObjBase::mjOBJ_JOINT, "joint", name);
        let sensor = |name: &str| {
            id(MjtObjBase::mjOBJ_SENSOR, "sensor", name).map(|s| model.sensor_adr()[s] as usize)
        };
        let qpos = |name: &str| joint(name).map(|j| model.jnt_qposadr()[j] as usize);
        let mut mocap = [0; 4];
        let mut hub_pos_adr = [0; 4];
        let mut qpos_suspension = [0; 4];
        let mut corner_accel_adr = [0; 4];
        for c in Corner::ALL {
            corner_accel_adr[c.index()] = sensor(&names::corner_accel(c))?;
            site(&names::hub(c))?;
            let body = id(MjtObjBase::mjOBJ_BODY, "body", &names::follower(c))?;
            mocap[c.index()] = model.body_mocapid()[body] as usize;
            hub_pos_adr[c.index()] = sensor(&names::truth_hub(c))?;
            qpos_suspension[c.index()] = qpos(&names::suspension(c))?;
        }
        site(names::IMU_SITE)?;
        let ids = Ids {
            mocap,
            gyro_adr: sensor(names::IMU_GYRO)?,
            accel_adr: sensor(names::IMU_ACCEL)?,
            quat_adr: sensor(names::IMU_QUAT)?,
            camera_pos_adr: sensor(names::TRUTH_CAMERA_POS)?,
            hub_pos_adr,
            corner_accel_adr,
            qpos_suspension,
            qpos_x: qpos(names::JOINT_X)?,
            qpos_z: qpos(names::JOINT_Z)?,
            qpos_pitch: qpos(names::JOINT_PITCH)?,
            qpos_roll: qpos(names::JOINT_ROLL)?,
            qvel_x: joint(names::JOINT_X).map(|j| model.jnt_dofadr()[j] as usize)?,
        };
        let parts = super::parts::Parts::new(scenario, &model)?;
        let mut data = MjData::new(model.clone());
        data.qvel_mut()[ids.qvel_x] = scenario.speed_mps;
        data.ctrl_mut()[0] = scenario.speed_mps;
        Ok(Self {
            scenario: scenario.clone(),
            geometry: CarGeometry::new(scenario),
            data,
            ids,
            step: 0,
            imu_taken: 0,
            last: None,
            noise: ImuNoise::new(&scenario.imu, scenario.sim.imu_rate_hz),
            parts,
            ratios: bumpstop_models::PartRatios::of(
                &scenario.vehicle,
                &scenario.reference_at(0.0).corners,
            ),
        })
    }

    /// The scenario simulated.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The MuJoCo model.
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// Each part's ratio to nominal in the step taken last (or about to be taken first): the
    /// scenario's faults as they have developed.
    pub fn parts(&self) -> bumpstop_models::PartRatios {
        self.ratios
    }

    /// Simulation time now: steps taken × physics step (s).
    pub fn time_s(&self) -> f64 {
        self.step as f64 * self.scenario.sim.timestep_s
    }

    /// World position of each wheel's tire attachment for the current joint positions: the chassis chain of the scene
    /// (slide x, slide z, pitch about y, roll about x, then each wheel's slide along chassis z).
    /// Computed here rather than by a MuJoCo kinematics pass, which would cost as much as the rest
    /// of a step; a test holds it equal to MuJoCo's own.
    fn hub_positions(&self) -> [Vector3<f64>; 4] {
        let q = self.data.qpos();
        let g = &self.geometry;
        let chassis = Vector3::new(
            g.cg_start[0] + q[self.ids.qpos_x],
            g.cg_start[1],
            g.cg_start[2] + q[self.ids.qpos_z],
        );
        let attitude = Rotation3::from_axis_angle(&Vector3::y_axis(), q[self.ids.qpos_pitch])
            * Rotation3::from_axis_angle(&Vector3::x_axis(), q[self.ids.qpos_roll]);
        std::array::from_fn(|i| {
            let o = g.wheel_offset[i];
            chassis + attitude * Vector3::new(o[0], o[1], o[2] + q[self.ids.qpos_suspension[i]])
        })
    }

    /// Puts each road follower under its hub at the road input for the hub's position.
    ///
    /// The input is the road at the hub's position at the step's start (held over the step, as
    /// the reference model's zero-order hold has it). For the step the follower sits half a
    /// step of travel ahead (`ahead` = 0.5): the hub moves v·dt during the step, and a follower
    /// left behind would tilt the preloaded tire tendons and push the car forward (≈ 60 N,
    /// +0.09 % speed at 20 km/h). For the sensors it sits under the hub (`ahead` = 0), as a
    /// tire's contact does: half a step ahead, the step's opening pass sees every tendon
    /// leaning back by v·dt/2, a drag the rest of the step returns, and its accelerometers would
    /// read it (−0.055 m/s² forward at 20 km/h, ∝ speed), which an IMU's attitude filter takes
    /// for a nose-down tilt and the monitor's `exact` turns into a drift of speed × that tilt
    /// (docs/results/2026-12-22-constants.md#the-road-followers).
    pub(crate) fn place_followers(&mut self, ahead: f64) {
        let under = self.followers_under_hubs();
        self.place_followers_from(&under, ahead);
    }

    /// Each follower's position under its hub: the hub's x and y, the road input at that x.
    /// The input is the costly part (the wheel's envelope), so a step computes it once.
    fn followers_under_hubs(&self) -> [[f64; 3]; 4] {
        let hubs = self.hub_positions();
        std::array::from_fn(|i| {
            let hub = hubs[i];
            let input = self
                .scenario
                .road
                .wheel_input_m(track_of(Corner::ALL[i]), hub.x);
            [hub.x, hub.y, input]
        })
    }

    fn place_followers_from(&mut self, under: &[[f64; 3]; 4], ahead: f64) {
        let ahead = ahead * self.data.qvel()[self.ids.qvel_x] * self.scenario.sim.timestep_s;
        for c in Corner::ALL {
            let [x, y, input] = under[c.index()];
            self.data.mocap_pos_mut()[self.ids.mocap[c.index()]] = [x + ahead, y, input];
        }
    }

    /// `mj_step` without the sensors: its opening forward pass runs with the followers half a
    /// step ahead, where no sample is read ([`Self::sample`] reads the pass before it). The
    /// sensors feed nothing back, so the state is the one `mj_step` gives, bit for bit.
    fn integrate(&mut self) {
        let d = &mut self.data;
        d.check_pos();
        d.check_vel();
        d.forward_skip(MjtStage::mjSTAGE_NONE, true);
        d.check_acc();
        match self.scenario.sim.integrator {
            Integrator::Rk4 => d.runge_kutta(4),
            Integrator::Euler => d.euler(),
            Integrator::Implicitfast => d.implicit(),
        }
    }

    /// Truth and IMU at the start of the step about to be taken, from a forward pass with the
    /// followers under their hubs ([`Self::place_followers`]).
    fn sample(&self, qpos: &[f64]) -> (TruthSample, ImuSample) {
        let d = &self.data;
        let s = d.sensordata();
        let time_s = self.time_s();
        let ids = &self.ids;
        let at = |adr: usize| [s[adr], s[adr + 1], s[adr + 2]];
        let quat = [
            s[ids.quat_adr],
            s[ids.quat_adr + 1],
            s[ids.quat_adr + 2],
            s[ids.quat_adr + 3],
        ];
        // Accelerometers read specific force in the body frame: a = R·f + g.
        let attitude =
            UnitQuaternion::from_quaternion(Quaternion::new(quat[0], quat[1], quat[2], quat[3]));
        let vertical = |adr: usize| {
            (attitude * Vector3::new(s[adr], s[adr + 1], s[adr + 2])).z - GRAVITY_M_PER_S2
        };
        let truth = TruthSample {
            time_s,
            travel_m: qpos[ids.qpos_x],
            speed_mps: d.qvel()[ids.qvel_x],
            body_z_m: qpos[ids.qpos_z],
            pitch_rad: qpos[ids.qpos_pitch],
            roll_rad: qpos[ids.qpos_roll],
            wheel_z_m: std::array::from_fn(|i| {
                s[ids.hub_pos_adr[i] + 2] - self.geometry.cg_start[2]
            }),
            road_m: std::array::from_fn(|i| d.mocap_pos()[ids.mocap[i]][2]),
            camera_pos_m: at(ids.camera_pos_adr),
            camera_quat: quat,
            body_corner_accel_m_per_s2: std::array::from_fn(|i| vertical(ids.corner_accel_adr[i])),
        };
        let imu = ImuSample {
            time_s,
            gyro_rad_per_s: at(ids.gyro_adr),
            accel_m_per_s2: at(ids.accel_adr),
            orientation: quat,
        };
        (truth, imu)
    }

    /// Advances one physics step. Returns the truth at the step's start time, and appends to
    /// `imu` every IMU sample whose stamp falls in (previous step, this step], interpolated
    /// between the two (the IMU period need not be a multiple of the physics step).
    pub fn step(&mut self, imu: &mut Vec<ImuSample>) -> Result<TruthSample, SimError> {
        if let Some(parts) = &mut self.parts
            && parts.update(&self.scenario, self.step as usize, &mut self.data)
        {
            self.ratios = bumpstop_models::PartRatios::of(&self.scenario.vehicle, parts.current());
        }
        let under = self.followers_under_hubs();
        self.place_followers_from(&under, 0.0);
        self.data.forward();
        let mut qpos = [0.0; 16];
        let nq = self.data.qpos().len();
        qpos[..nq].copy_from_slice(self.data.qpos());
        let (truth, now) = self.sample(&qpos[..nq]);
        self.place_followers_from(&under, 0.5);
        self.integrate();
        if !self.data.qpos().iter().all(|v| v.is_finite()) {
            return Err(SimError::Diverged {
                scenario: self.scenario.name.clone(),
                time_s: truth.time_s,
            });
        }
        let rate = self.scenario.sim.imu_rate_hz;
        loop {
            let t = self.imu_taken as f64 / rate;
            if t > truth.time_s + 1e-12 {
                break;
            }
            let sample = match &self.last {
                Some((_, prev)) if t < truth.time_s - 1e-12 => interpolate(
                    prev,
                    &now,
                    (t - prev.time_s) / (now.time_s - prev.time_s),
                    t,
                ),
                _ => ImuSample { time_s: t, ..now },
            };
            imu.push(self.noise.apply(&sample));
            self.imu_taken += 1;
        }
        self.last = Some((truth, now));
        self.step += 1;
        Ok(truth)
    }

    /// Runs the scenario to its end.
    pub fn run(&mut self) -> Result<Record, SimError> {
        let mut record = Record::default();
        for _ in 0..self.scenario.steps() {
            let t = self.step(&mut record.imu)?;
            record.truth.push(t);
        }
        Ok(record)
    }

    /// Mutable access to MuJoCo's data, for linearisation and diagnostics.
    pub fn data_mut(&mut self) -> &mut MjData<Arc<MjModel>> {
        &mut self.data
    }
}

fn interpolate(a: &ImuSample, b: &ImuSample, w: f64, time_s: f64) -> ImuSample {
    let lerp3 = |x: [f64; 3], y: [f64; 3]| std::array::from_fn(|k| x[k] + (y[k] - x[k]) * w);
    // Normalised linear interpolation on the shorter arc: at 1 kHz the two are milliradians apart.
    let sign = if a
        .orientation
        .iter()
        .zip(&b.orientation)
        .map(|(p, q)| p * q)
        .sum::<f64>()
        < 0.0
    {
        -1.0
    } else {
        1.0
    };
    let q: [f64; 4] = std::array::from_fn(|k| {
        a.orientation[k] + (sign * b.orientation[k] - a.orientation[k]) * w
    });
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    ImuSample {
        time_s,
        gyro_rad_per_s: lerp3(a.gyro_rad_per_s, b.gyro_rad_per_s),
        accel_m_per_s2: lerp3(a.accel_m_per_s2, b.accel_m_per_s2),
        orientation: q.map(|v| v / n),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bumpy() -> Simulation {
        let mut sim = Simulation::new(&Scenario::builtin("bump-20kmh").unwrap()).unwrap();
        let mut imu = Vec::new();
        // Onto the bump: the body pitches and rolls... and the wheels move on their slides.
        while sim.time_s() < 1.9 {
            sim.step(&mut imu).unwrap();
        }
        sim
    }

    #[test]
    fn hub_kinematics_match_mujoco() {
        let mut sim = bumpy();
        let q = sim.data.qpos().to_vec();
        assert!(
            q[sim.ids.qpos_pitch].abs() > 1e-3,
            "the test needs a pitched body"
        );
        let ours = sim.hub_positions();
        sim.data.kinematics();
        for c in Corner::ALL {
            let site = sim
                .model()
                .name_to_id(MjtObjBase::mjOBJ_SITE, &names::hub(c))
                .unwrap();
            let theirs = sim.data.site_xpos()[site];
            for k in 0..3 {
                assert!(
                    (ours[c.index()][k] - theirs[k]).abs() < 1e-9,
                    "{c} axis {k}: {} vs {}",
                    ours[c.index()][k],
                    theirs[k]
                );
            }
        }
    }

    /// The projected camera's markers stand where the visual scene draws its cones; the
    /// physics has no static geoms for MuJoCo to pose at every evaluation.
    #[test]
    fn the_cones_are_drawn_where_the_projector_places_them() {
        let s = Scenario::builtin("bump-20kmh").unwrap();
        let visual = MjModel::from_xml_string(&mjcf::scene(&s)).unwrap();
        let placed = mjcf::cone_positions(&s);
        assert!(placed.len() > 10, "{} cones", placed.len());
        let centre = bumpstop_models::cone::mesh_centre_height_m(s.scene.cone_height_m);
        for (k, p) in placed.iter().enumerate() {
            let id = visual
                .name_to_id(MjtObjBase::mjOBJ_GEOM, &format!("cone_{k}"))
                .unwrap();
            let g = visual.geom_pos()[id];
            let drawn = [g[0], g[1], g[2] - centre];
            // MuJoCo finds the mesh's centre from its single-precision vertices: nanometres.
            for a in 0..3 {
                assert!(
                    (drawn[a] - p[a]).abs() < 1e-8,
                    "cone {k}: {drawn:?} vs {p:?}"
                );
            }
        }
        let sim = Simulation::new(&s).unwrap();
        for name in ["cone_0", "ground", "road", "bump"] {
            assert_eq!(sim.model().name_to_id(MjtObjBase::mjOBJ_GEOM, name), None);
        }
        assert!(
            sim.model().ffi().ngeom < 20,
            "{} geoms",
            sim.model().ffi().ngeom
        );
    }

    #[test]
    fn the_accelerometer_reads_the_motion_the_step_takes() {
        // At a steady 20 km/h on a flat road the car does not accelerate: its accelerometer
        // reads gravity alone (followers half a step ahead would make it read a forward drag
        // with the Runge–Kutta integrator).
        let s = Scenario::from_toml("speed_kmh = 20.0\nduration_s = 3.0\n", "flat").unwrap();
        let mut sim = Simulation::new(&s).unwrap();
        let (mut imu, mut truth) = (Vec::new(), Vec::new());
        while sim.time_s() < 3.0 {
            truth.push(sim.step(&mut imu).unwrap());
        }
        let steady: Vec<_> = imu.iter().filter(|m| m.time_s > 1.0).collect();
        let forward = steady.iter().map(|m| m.accel_m_per_s2[0]).sum::<f64>() / steady.len() as f64;
        // The car's own acceleration, from its travel: the speed after 1 s and at the end.
        let n = truth.len();
        let k = truth.iter().position(|t| t.time_s > 1.0).unwrap();
        let dt = truth[1].time_s - truth[0].time_s;
        let speed_at = |i: usize| (truth[i + 1].travel_m - truth[i - 1].travel_m) / (2.0 * dt);
        let (v0, v1) = (speed_at(k), speed_at(n - 2));
        let accel = (v1 - v0) / (truth[n - 2].time_s - truth[k].time_s);
        assert!(accel.abs() < 1e-3, "the car accelerates: {accel} m/s²");
        assert!(
            (forward - accel).abs() < 2e-3,
            "accelerometer {forward} m/s² forward, the car {accel} m/s²"
        );
    }

    #[test]
    fn imu_samples_are_evenly_stamped_at_the_imu_rate() {
        let s = Scenario::builtin("bump-20kmh").unwrap();
        let mut sim = Simulation::new(&s).unwrap();
        let mut imu = Vec::new();
        for _ in 0..900 {
            sim.step(&mut imu).unwrap();
        }
        // 900 steps of 1/900 s, 0 .. 0.999 s at 400 Hz: stamps 0, 2.5 ms, ..., 997.5 ms.
        assert_eq!(imu.len(), 400);
        for (k, m) in imu.iter().enumerate() {
            assert!((m.time_s - k as f64 / 400.0).abs() < 1e-12);
            let n: f64 = m.orientation.iter().map(|v| v * v).sum();
            assert!((n - 1.0).abs() < 1e-12);
        }
        // At rest on flat road the accelerometer reads +g up, the gyro nothing.
        assert!(
            (imu[10].accel_m_per_s2[2] - 9.81).abs() < 0.01,
            "{:?}",
            imu[10]
        );
        assert!(imu[10].gyro_rad_per_s.iter().all(|w| w.abs() < 1e-3));
    }

    #[test]
    fn consumer_imu_adds_its_noise_and_keeps_attitude() {
        let text = "speed_kmh = 20.0\nduration_s = 5.0\n[bump]\nheight_m = 0.02\nlength_m = 1.0\nposition_m = 2.0\n";
        let run = |extra: &str| {
            let s = Scenario::from_toml(&format!("{text}{extra}"), "t").unwrap();
            Simulation::new(&s).unwrap().run().unwrap()
        };
        let ideal = run("");
        let noisy = run("[imu]\nprofile = \"consumer\"\nseed = 7\n");
        assert_eq!(ideal.imu.len(), noisy.imu.len());
        let (gyro, _) = bumpstop_models::imu::ImuProfile::Consumer.triads();
        let diff: Vec<f64> = ideal
            .imu
            .iter()
            .zip(&noisy.imu)
            .map(|(a, b)| b.gyro_rad_per_s[1] - a.gyro_rad_per_s[1])
            .collect();
        let mean = diff.iter().sum::<f64>() / diff.len() as f64;
        let sd = (diff.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / diff.len() as f64).sqrt();
        let expected = gyro.noise_density * 400f64.sqrt();
        assert!(
            (0.8..1.25).contains(&(sd / expected)),
            "gyro noise sd {sd} vs {expected}"
        );
        // The onboard filter tracks the truth through the bump's pitching.
        let worst = ideal
            .imu
            .iter()
            .zip(&noisy.imu)
            .map(|(a, b)| {
                let dot: f64 = a
                    .orientation
                    .iter()
                    .zip(&b.orientation)
                    .map(|(x, y)| x * y)
                    .sum();
                2.0 * dot.abs().min(1.0).acos()
            })
            .fold(0.0, f64::max);
        assert!(
            worst.to_degrees() < 0.5,
            "attitude error {:.3} deg",
            worst.to_degrees()
        );
    }
}
