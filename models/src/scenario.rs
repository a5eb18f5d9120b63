//! Scenarios: one TOML file says which car (preset, overrides, faults) drives over which road
//! (bump and/or ISO 8608 profile) at which speed, with which sensors. The format is documented in
//! docs/scenario-format.md; every key is checked, unknown keys are errors.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::imu::{ImuFile, ImuNoiseSpec};
use crate::rig::CameraRig;
use crate::road::{Bump, Road, Track};
use crate::{Fault, FaultSpec, FullCar, Load, ModelError, VehicleOverrides, VehicleParams, config};

/// The paper's scenarios, shipped in the binary (also in `models/scenarios/`).
const BUILTIN: [(&str, &str); 5] = [
    ("bump-5kmh", include_str!("../scenarios/bump-5kmh.toml")),
    ("bump-10kmh", include_str!("../scenarios/bump-10kmh.toml")),
    ("bump-20kmh", include_str!("../scenarios/bump-20kmh.toml")),
    (
        "road-b-20kmh",
        include_str!("../scenarios/road-b-20kmh.toml"),
    ),
    ("calibration", include_str!("../scenarios/calibration.toml")),
];

/// MuJoCo integrator for the physics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// Fourth-order Runge–Kutta: no measurable frequency error at the default 900 Hz.
    Rk4,
    /// MuJoCo's implicit-in-velocity integrator.
    Implicitfast,
    /// Semi-implicit Euler: lowers the 12 Hz wheel-hop modes by ≈ 0.7 % at 1 ms.
    Euler,
}

impl Integrator {
    /// The integrator's name as MJCF's `integrator` attribute takes it.
    pub fn mjcf_name(self) -> &'static str {
        match self {
            Integrator::Rk4 => "RK4",
            Integrator::Implicitfast => "implicitfast",
            Integrator::Euler => "Euler",
        }
    }
}

/// `[sim]`: physics and sampling.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimSettings {
    /// Physics timestep, s.
    pub timestep_s: f64,
    /// MuJoCo integrator.
    pub integrator: Integrator,
    /// IMU sample rate, Hz; at most the physics rate.
    pub imu_rate_hz: f64,
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            // 900 Hz: a whole number of steps per 90 Hz camera frame and per 100 Hz record sample.
            timestep_s: 1.0 / 900.0,
            integrator: Integrator::Rk4,
            imu_rate_hz: 400.0,
        }
    }
}

/// Which OpenGL the offscreen renderer runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Gl {
    /// EGL: Mesa llvmpipe on a CPU-only machine, the NVIDIA driver where a GPU exists.
    #[default]
    Egl,
    /// OSMesa (Mesa's off-screen software renderer, `libOSMesa.so.8`).
    Osmesa,
}

/// `[render]`: how the cameras' images are rendered. The defaults are the fast ones: no shadows
/// and no multisampling (each costs about 6x on a CPU renderer).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSettings {
    /// OpenGL backend of the offscreen renderer.
    pub gl: Gl,
    /// The sun casts shadows (shadow map 4096 px).
    pub shadows: bool,
    /// Multisample anti-aliasing samples of the offscreen buffer (0: off).
    pub multisample: u32,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            gl: Gl::Egl,
            shadows: false,
            multisample: 0,
        }
    }
}

/// `[scene]`: the markers along the road (paper Fig. 5: road cones, several in view).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneLayout {
    /// Distance of the first cone ahead of the camera's start position.
    pub first_cone_m: f64,
    /// Distance between successive cones, which alternate between the road sides.
    pub cone_spacing_m: f64,
    /// Lateral offset of the cones from the centreline.
    pub cone_lateral_m: f64,
    /// Height of each cone, m.
    pub cone_height_m: f64,
    /// Width of the road surface (and of the bump across it).
    pub road_width_m: f64,
    /// Calibration markers: small magenta spheres (radius 3 cm) at these world points (x from the
    /// front axle's start, y left, z up), e.g. to check the camera model against the renderer.
    #[serde(default)]
    pub markers: Vec<[f64; 3]>,
    /// A chessboard held before the cameras, for stereo calibration on frames of known
    /// intrinsics (`bumpstop calibrate`); none by default.
    #[serde(default)]
    pub chessboard: Option<Chessboard>,
}

/// `[scene.chessboard]`: a flat chessboard on a white plate (one square of margin), moved to
/// pose k for the k-th stereo pair (cycling through the poses).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Chessboard {
    /// Inner corners along the rows and down the columns, as OpenCV counts them (9 × 6 is a
    /// board of 10 × 7 squares).
    pub inner_corners: [u32; 2],
    /// Side of one square, m.
    pub square_m: f64,
    /// Each pose in the left eye's optical frame (x right, y down, z forward): the board's
    /// centre x, y, z (m) and its rotation about x, y and z (degrees, applied in that order);
    /// all zero but z: the board square to the camera, its rows along x.
    pub poses: Vec<[f64; 6]>,
}

impl Default for SceneLayout {
    fn default() -> Self {
        Self {
            first_cone_m: 8.0,
            cone_spacing_m: 3.0,
            cone_lateral_m: 1.8,
            cone_height_m: 0.7,
            road_width_m: 3.0,
            markers: Vec::new(),
            chessboard: None,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: Option<String>,
    #[serde(default = "default_preset")]
    preset: String,
    speed_kmh: f64,
    duration_s: f64,
    #[serde(default)]
    vehicle: VehicleOverrides,
    #[serde(default)]
    faults: Vec<FaultSpec>,
    #[serde(default)]
    loads: Vec<Load>,
    bump: Option<Bump>,
    road: Option<RoadSpec>,
    #[serde(default)]
    camera: CameraRig,
    #[serde(default)]
    sim: SimSettings,
    #[serde(default)]
    scene: SceneLayout,
    #[serde(default)]
    imu: ImuFile,
    #[serde(default)]
    render: RenderSettings,
}

fn default_preset() -> String {
    "default".into()
}

/// A checked scenario, ready to generate a scene and a reference model.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Scenario name: the file's `name` key, else its file stem.
    pub name: String,
    /// Name of the vehicle preset the car starts from.
    pub preset: String,
    /// The car as it drives off: the preset, its overrides and the loads on board from the
    /// start.
    pub vehicle: VehicleParams,
    /// Faults on the car's corners.
    pub faults: Vec<Fault>,
    /// The loads: those on board from the start (already in `vehicle`) and those put on board
    /// during the drive (`start_s` > 0; [`Scenario::reference_at`]).
    pub loads: Vec<Load>,
    /// Driving speed, m/s (the file gives `speed_kmh`).
    pub speed_mps: f64,
    /// Length of the run, s.
    pub duration_s: f64,
    /// The road under the wheels.
    pub road: Road,
    /// The stereo camera rig.
    pub camera: CameraRig,
    /// Physics and sampling settings.
    pub sim: SimSettings,
    /// The markers along the road.
    pub scene: SceneLayout,
    /// IMU noise.
    pub imu: ImuNoiseSpec,
    /// How the cameras' images are rendered.
    pub render: RenderSettings,
}

impl Scenario {
    /// Names of the built-in scenarios.
    pub fn builtin_names() -> Vec<&'static str> {
        BUILTIN.iter().map(|(n, _)| *n).collect()
    }

    /// A built-in scenario by name (see [`Scenario::builtin_names`]).
    pub fn builtin(name: &str) -> Result<Self, ModelError> {
        let (_, text) = BUILTIN.iter().find(|(n, _)| *n == name).ok_or_else(|| {
            ModelError::invalid(
                "built-in scenarios",
                "scenario",
                format!(
                    "unknown built-in `{name}`, expected one of {}",
                    Self::builtin_names().join(", ")
                ),
            )
        })?;
        Self::from_toml(text, &format!("{name}.toml"))
    }

    /// This scenario driven over the measured profile in `file` (CSV or OpenCRG, as `[road]
    /// file`; relative to the working folder), which must cover the drive: its road replaced,
    /// all else kept. `origin` (e.g. a flag) names where the file was given in messages.
    pub fn on_road_file(&self, file: &Path, origin: &str) -> Result<Self, ModelError> {
        let length = self.speed_mps * self.duration_s + 60.0;
        let mut s = self.clone();
        s.road.profile = Some(file_profile(file, length, self.vehicle.track_m, origin)?);
        Ok(s)
    }

    /// Loads a scenario file; a name of a built-in scenario is accepted where no such file exists.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        match std::fs::read_to_string(path) {
            Ok(text) => Self::from_toml(&text, &path.display().to_string()),
            Err(source) => match path.to_str().filter(|n| Self::builtin_names().contains(n)) {
                Some(name) => Self::builtin(name),
                None => Err(ModelError::Read {
                    file: path.to_path_buf(),
                    source,
                }),
            },
        }
    }

    /// Parses and checks a scenario from TOML text; `origin` names it in messages.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, ModelError> {
        let file: ScenarioFile = config::from_toml(text, origin)?;
        let unloaded = VehicleParams::preset_in(&file.preset, origin)?
            .with_overrides(&file.vehicle, origin)?;
        for (i, load) in file.loads.iter().enumerate() {
            load.validate(&unloaded, origin, &format!("loads[{i}]"))?;
        }
        // The loads on board from the start are the car's; those put on board later join it.
        let from_start: Vec<Load> = file
            .loads
            .iter()
            .filter(|l| l.start_s == 0.0)
            .copied()
            .collect();
        let vehicle = crate::load::loaded(&unloaded, &from_start);
        let faults = file
            .faults
            .iter()
            .enumerate()
            .map(|(i, spec)| Fault::from_spec(spec, &vehicle, origin, &format!("faults[{i}]")))
            .collect::<Result<Vec<_>, _>>()?;
        let speed_mps = positive(origin, "speed_kmh", file.speed_kmh)? / 3.6;
        let duration_s = positive(origin, "duration_s", file.duration_s)?;
        if let Some(i) = file.loads.iter().position(|l| l.start_s >= duration_s) {
            return Err(ModelError::invalid(
                origin,
                &format!("loads[{i}].start_s"),
                format!(
                    "expected a start within the drive (duration_s = {duration_s}), got {}",
                    file.loads[i].start_s
                ),
            ));
        }
        for (i, f) in faults.iter().enumerate() {
            if f.onset.start_s >= duration_s {
                return Err(ModelError::invalid(
                    origin,
                    &format!("faults[{i}].start_s"),
                    format!(
                        "expected a start within the drive (duration_s = {duration_s}), got {}",
                        f.onset.start_s
                    ),
                ));
            }
        }
        if let Some(b) = &file.bump {
            check_bump(b, &vehicle, origin)?;
        }
        let profile = match &file.road {
            // Long enough for the run plus the cameras' look-ahead.
            Some(r) => Some(road_profile(
                r,
                speed_mps * duration_s + 60.0,
                vehicle.track_m,
                origin,
            )?),
            None => None,
        };
        let sim = file.sim;
        check_sim(&sim, origin)?;
        file.camera.validate(origin, &vehicle)?;
        let scene = file.scene;
        check_scene(&scene, &vehicle, origin)?;
        Ok(Self {
            name: file.name.unwrap_or_else(|| {
                Path::new(origin)
                    .file_stem()
                    .map_or_else(|| origin.to_string(), |s| s.to_string_lossy().into_owned())
            }),
            preset: file.preset,
            road: Road {
                profile,
                bump: file.bump,
                wheel_radius_m: vehicle.tire_radius_m,
            },
            vehicle,
            faults,
            loads: file.loads,
            speed_mps,
            duration_s,
            camera: file.camera,
            sim,
            scene,
            imu: ImuNoiseSpec::from_file(&file.imu, origin)?,
            render: file.render,
        })
    }

    /// The reference model of this scenario's car with its faults fully developed (with the
    /// loads it drove off with; see [`Scenario::reference_at`] for any instant).
    pub fn reference(&self) -> FullCar {
        FullCar::new(&self.vehicle, &self.faults)
    }

    /// Whether the car changes during the drive: a fault begins or develops, or a load is put
    /// on board.
    pub fn has_onsets(&self) -> bool {
        self.faults.iter().any(|f| !f.onset.is_immediate()) || self.later_loads().next().is_some()
    }

    /// The loads put on board during the drive.
    pub fn later_loads(&self) -> impl Iterator<Item = &Load> {
        self.loads.iter().filter(|l| l.start_s > 0.0)
    }

    /// The loads put on board during the drive that are on board at `t_s`.
    pub fn loads_joined(&self, t_s: f64) -> Vec<Load> {
        self.later_loads()
            .filter(|l| t_s >= l.start_s)
            .copied()
            .collect()
    }

    /// The static force on each suspension spring at `t_s`, N (FL FR RL RR): the car's own
    /// ([`VehicleParams::static_suspension_forces_n`]) and, for each load put on board by then,
    /// the share the car's stiffness at `t_s` gives each spring of its weight (on the
    /// centreline, as [`crate::load::mass_matrix`] has it).
    pub fn static_spring_forces_n(&self, t_s: f64) -> [f64; 4] {
        let mut forces = self.vehicle.static_suspension_forces_n();
        let joined = self.loads_joined(t_s);
        if joined.is_empty() {
            return forces;
        }
        let car = self.reference_at(t_s);
        let mut weight = crate::reference::Vector7::zeros();
        for l in &joined {
            let lever = [1.0, -(self.vehicle.cg_to_front_axle_m - l.x_m), 0.0];
            for (d, v) in lever.iter().enumerate() {
                weight[d] -= l.mass_kg * crate::vehicle::GRAVITY_M_PER_S2 * v;
            }
        }
        let Some(q) = car.stiffness_matrix().lu().solve(&weight) else {
            return forces;
        };
        for (i, c) in car.corners.iter().enumerate() {
            let [a, b, e] = c.body_lever();
            let extension = a * q[0] + b * q[1] + e * q[2] - q[3 + i];
            forces[i] -= c.spring_n_per_m * extension;
        }
        forces
    }

    /// The faults as they are at `t_s`.
    pub fn faults_at(&self, t_s: f64) -> Vec<Fault> {
        self.faults.iter().map(|f| f.at(t_s)).collect()
    }

    /// The reference model of the car as it is at `t_s`: its faults as they are then, the loads
    /// put on board by then carried on the body (about the centre of gravity it drove off with).
    pub fn reference_at(&self, t_s: f64) -> FullCar {
        let mut car = FullCar::new(&self.vehicle, &self.faults_at(t_s));
        for l in self.loads_joined(t_s) {
            car.carried += crate::load::mass_matrix(&l, &self.vehicle);
        }
        car
    }

    /// Physics steps a developing part is held over ([`crate::PART_HOLD_S`], at least one).
    pub fn part_hold_steps(&self) -> usize {
        ((crate::PART_HOLD_S / self.sim.timestep_s).round() as usize).max(1)
    }

    /// The time at which the parts in effect during physics step `step` are evaluated: the
    /// start of its hold ([`Scenario::part_hold_steps`]).
    pub fn part_time_s(&self, step: usize) -> f64 {
        let hold = self.part_hold_steps();
        (step / hold * hold) as f64 * self.sim.timestep_s
    }

    /// Road input under each wheel (FL, FR, RL, RR) when the front axle has travelled `x_m`
    /// from its start. The wheels move with the body; small pitch/roll shifts of their contact
    /// points are second order and ignored here (the simulator uses the true wheel positions).
    pub fn wheel_inputs_m(&self, front_axle_x_m: f64) -> [f64; 4] {
        let rear = front_axle_x_m - self.vehicle.wheelbase_m;
        [
            self.road.wheel_input_m(Track::Left, front_axle_x_m),
            self.road.wheel_input_m(Track::Right, front_axle_x_m),
            self.road.wheel_input_m(Track::Left, rear),
            self.road.wheel_input_m(Track::Right, rear),
        ]
    }

    /// Number of physics steps in the run.
    pub fn steps(&self) -> usize {
        (self.duration_s / self.sim.timestep_s).round() as usize
    }
}

/// `v` when it is a finite number > 0, else an error naming `key`.
fn positive(origin: &str, key: &str, v: f64) -> Result<f64, ModelError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(ModelError::invalid(
            origin,
            key,
            format!("expected a number > 0, got {v}"),
        ))
    }
}

/// Checks the bump's size and place: a bump at least as high as the tire's radius would lift
/// the wheel off its road follower.
fn check_bump(b: &Bump, vehicle: &VehicleParams, origin: &str) -> Result<(), ModelError> {
    positive(origin, "bump.height_m", b.height_m)?;
    positive(origin, "bump.length_m", b.length_m)?;
    if !(b.position_m.is_finite() && b.position_m >= 0.0) {
        return Err(ModelError::invalid(
            origin,
            "bump.position_m",
            format!("expected a distance >= 0, got {}", b.position_m),
        ));
    }
    if b.height_m >= vehicle.tire_radius_m {
        return Err(ModelError::invalid(
            origin,
            "bump.height_m",
            format!(
                "expected less than the tire radius ({} m), got {}",
                vehicle.tire_radius_m, b.height_m
            ),
        ));
    }
    Ok(())
}

/// Checks the physics step and that the IMU samples no faster than the physics steps.
fn check_sim(sim: &SimSettings, origin: &str) -> Result<(), ModelError> {
    positive(origin, "sim.timestep_s", sim.timestep_s)?;
    positive(origin, "sim.imu_rate_hz", sim.imu_rate_hz)?;
    if sim.imu_rate_hz * sim.timestep_s > 1.0 + 1e-9 {
        return Err(ModelError::invalid(
            origin,
            "sim.imu_rate_hz",
            format!(
                "expected at most the physics rate ({} Hz), got {}",
                1.0 / sim.timestep_s,
                sim.imu_rate_hz
            ),
        ));
    }
    Ok(())
}

/// Checks the markers' layout, the calibration board's poses and that the road is wider than
/// the car's track.
fn check_scene(
    scene: &SceneLayout,
    vehicle: &VehicleParams,
    origin: &str,
) -> Result<(), ModelError> {
    for (key, v) in [
        ("scene.first_cone_m", scene.first_cone_m),
        ("scene.cone_spacing_m", scene.cone_spacing_m),
        ("scene.cone_lateral_m", scene.cone_lateral_m),
        ("scene.cone_height_m", scene.cone_height_m),
        ("scene.road_width_m", scene.road_width_m),
    ] {
        positive(origin, key, v)?;
    }
    if let Some(board) = &scene.chessboard {
        positive(origin, "scene.chessboard.square_m", board.square_m)?;
        if board.inner_corners.iter().any(|&n| n < 2) {
            return Err(ModelError::invalid(
                origin,
                "scene.chessboard.inner_corners",
                format!("expected at least 2 × 2, got {:?}", board.inner_corners),
            ));
        }
        if board.poses.is_empty() {
            return Err(ModelError::invalid(
                origin,
                "scene.chessboard.poses",
                "expected at least one pose [x, y, z, rx, ry, rz]",
            ));
        }
        if let Some(k) = board
            .poses
            .iter()
            .position(|p| p[2] < 0.3 || p.iter().any(|v| !v.is_finite()))
        {
            return Err(ModelError::invalid(
                origin,
                "scene.chessboard.poses",
                format!(
                    "pose {k}: expected finite numbers and the board at least 0.3 m ahead (z), got {:?}",
                    board.poses[k]
                ),
            ));
        }
    }
    if scene.road_width_m < vehicle.track_m + 0.3 {
        return Err(ModelError::invalid(
            origin,
            "scene.road_width_m",
            format!(
                "expected at least the track + 0.3 m ({} m), got {}",
                vehicle.track_m + 0.3,
                scene.road_width_m
            ),
        ));
    }
    Ok(())
}

mod road_spec;

use road_spec::{RoadSpec, file_profile, road_profile};

#[cfg(test)]
mod tests;
