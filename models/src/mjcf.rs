//! MJCF scene generation: the 7-DOF car as MuJoCo bodies, the road it drives on (the same road
//! its tires feel), the cones, the stereo cameras and the IMU.
//!
//! How the MuJoCo model equals the reference (checked by linearisation in the tests):
//! * Chassis: slide x (held at the scenario speed by a velocity servo), slide z, pitch and roll
//!   hinges, all through the centre of gravity; its inertial frame sits there.
//! * Wheels: child bodies on slide joints along the chassis z axis whose stiffness/damping are
//!   the suspension, `springref` set so the design ride height is the static equilibrium. Their
//!   mass sits at the height of the pitch/roll axes: hanging lower, it would add m·h² to the body
//!   inertias. All visual geometry is massless (`inertiafromgeom="false"`).
//! * Tires: a spatial tendon from the wheel's mass centre down to a road-follower site (a mocap
//!   body the simulator places under it at the road input of
//!   [`crate::road::Road::wheel_input_m`] every step), stiffness = tire stiffness, a dead band
//!   beyond the unloaded length so the tire cannot pull: a linear spring while in contact, and
//!   the wheel lifts off the road like a real one. The tendon starts at the axes' height, not at
//!   the drawn hub 0.25 m lower: there, the preloaded tires (the car's whole weight) would add a
//!   destabilising moment of weight × 0.25 m per radian, −3 % on the roll frequency — a load
//!   path the 7-DOF model does not have.
//! * Contacts are disabled: nothing touches but through the tendons.

use std::fmt::Write;

use crate::cone;
use crate::road::Track;
use crate::scenario::Scenario;
use crate::vehicle::{Corner, GRAVITY_M_PER_S2};

pub mod names;

/// Static geometry derived from a scenario, shared by the scene and the simulator.
#[derive(Debug, Clone, PartialEq)]
pub struct CarGeometry {
    /// Chassis (CG) position at t = 0: front axle at x = 0.
    pub cg_start: [f64; 3],
    /// Wheel mass centre (and tire attachment) relative to the CG, per corner: at the CG's height.
    pub wheel_offset: [[f64; 3]; 4],
    /// Loaded tire radius at equilibrium, per corner (where the hub is drawn).
    pub loaded_radius_m: [f64; 4],
    /// Tire tendon length at which the tire carries no load, per corner.
    pub tire_free_length_m: [f64; 4],
    /// Left and right eye positions relative to the CG.
    pub eye_offset: [[f64; 3]; 2],
    /// IMU site (camera mount) position relative to the CG, m.
    pub imu_offset: [f64; 3],
}

impl CarGeometry {
    /// The geometry of a scenario's car at static equilibrium.
    pub fn new(s: &Scenario) -> Self {
        let v = &s.vehicle;
        let corners = s.reference_at(0.0).corners;
        let suspension = v.static_suspension_forces_n();
        let loaded_radius_m: [f64; 4] = std::array::from_fn(|i| {
            let tire_load = suspension[i] + corners[i].unsprung_kg * GRAVITY_M_PER_S2;
            v.tire_radius_m - tire_load / corners[i].tire_n_per_m
        });
        let mount = s.camera.mount(v);
        let half = s.camera.baseline_m / 2.0;
        Self {
            cg_start: [-v.cg_to_front_axle_m, 0.0, v.cg_height_m],
            wheel_offset: std::array::from_fn(|i| [corners[i].x_m, corners[i].y_m, 0.0]),
            tire_free_length_m: std::array::from_fn(|i| {
                v.cg_height_m + v.tire_radius_m - loaded_radius_m[i]
            }),
            loaded_radius_m,
            eye_offset: [half, -half].map(|y| {
                let e = s.camera.tilt() * nalgebra::Vector3::new(0.0, y, 0.0);
                [mount.x_m + e.x, e.y, mount.z_m + e.z]
            }),
            imu_offset: [mount.x_m, 0.0, mount.z_m],
        }
    }
}

/// The track a corner runs on.
pub fn track_of(c: Corner) -> Track {
    if c.is_left() {
        Track::Left
    } else {
        Track::Right
    }
}

fn f(x: f64) -> String {
    // Enough digits that MuJoCo parses back exactly what the reference model uses.
    let s = format!("{x:.9}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

fn v3(a: [f64; 3]) -> String {
    format!("{} {} {}", f(a[0]), f(a[1]), f(a[2]))
}

/// What a scene is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Purpose {
    /// What the cameras and a viewer see: ground, road, bump, cones and car.
    Visual,
    /// The physics alone: none of the static geometry (ground, road, bump, cones), which
    /// neither collides (contacts are off) nor moves, so that MuJoCo does not pose it at every
    /// evaluation. The car's bodies, joints, sites, sensors, markers and chessboard are those of
    /// the visual scene, so a state of one is a state of the other.
    Physics,
}

/// The sky: a wall of one colour this far ahead of the camera (m), inside MuJoCo's far clip
/// plane (400 m for this scene); a renderer keeps it there as the car drives.
pub const SKY_M: f64 = 300.0;

/// Name of the sky's geom.
pub const SKY: &str = "sky";

/// Writes the MJCF document of a scenario as the cameras see it.
pub fn scene(s: &Scenario) -> String {
    scene_for(s, Purpose::Visual)
}

/// Writes the MJCF document of a scenario for `purpose`.
pub fn scene_for(s: &Scenario, purpose: Purpose) -> String {
    let g = CarGeometry::new(s);
    let mut x = String::new();
    let travel = s.speed_mps * s.duration_s;
    write_header(&mut x, s);
    let tiles = match (purpose, s.road.profile.as_ref()) {
        (Purpose::Visual, Some(p)) => RoadTiles::new(s, p),
        _ => RoadTiles::default(),
    };
    write_assets(&mut x, s, &tiles);
    let _ = writeln!(x, "  <worldbody>");
    let _ = writeln!(
        x,
        "    <light name=\"sun\" directional=\"true\" castshadow=\"{}\" pos=\"0 0 50\" dir=\"0.3 0.2 -1\" diffuse=\"0.7 0.7 0.7\"/>",
        s.render.shadows
    );
    if purpose == Purpose::Visual {
        write_road(&mut x, s, &tiles, travel);
        write_cones(&mut x, s);
        let _ = writeln!(
            x,
            "    <geom name=\"{SKY}\" type=\"box\" size=\"0.5 250 250\" pos=\"{} 0 0\" material=\"sky\"/>",
            f(SKY_M)
        );
    }
    write_markers(&mut x, s);
    write_chessboard(&mut x, s);
    write_followers(&mut x, &g);
    write_car(&mut x, s, &g);
    let _ = writeln!(x, "  </worldbody>");
    write_tendons(&mut x, s, &g);
    write_actuator_and_sensors(&mut x, s);
    let _ = writeln!(x, "</mujoco>");
    x
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// A frustum as a convex mesh: base radius r0 at z0, top radius r1 at z1.
fn frustum(name: &str, r0: f64, r1: f64, z0: f64, z1: f64) -> String {
    let n = 24;
    let mut verts = Vec::new();
    for (r, z) in [(r0, z0), (r1, z1)] {
        for k in 0..n {
            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            verts.push(v3([r * a.cos(), r * a.sin(), z]));
        }
    }
    format!(
        "    <mesh name=\"{name}\" vertex=\"{}\"/>\n",
        verts.join("  ")
    )
}

fn write_assets(x: &mut String, s: &Scenario, tiles: &RoadTiles) {
    let h = s.scene.cone_height_m;
    let radius_at = |z: f64| cone::radius_at(h, z);
    let _ = writeln!(x, "  <asset>");
    // Sky and grass are plain colours: a software renderer pays for every textured pixel,
    // and neither carries anything a camera measures. Lit by the headlight and the sun, the
    // sky's face towards the camera shows about 1.05 × its colour.
    let _ = writeln!(
        x,
        "    <material name=\"sky\" rgba=\"0.71 0.79 0.9 1\" specular=\"0\" shininess=\"0\"/>"
    );
    let _ = writeln!(
        x,
        "    <material name=\"grass\" rgba=\"0.3 0.425 0.235 1\"/>"
    );
    let _ = writeln!(
        x,
        "    <texture name=\"asphalt\" type=\"2d\" builtin=\"flat\" rgb1=\"0.30 0.30 0.31\" rgb2=\"0.25 0.25 0.26\" mark=\"random\" random=\"0.3\" markrgb=\"0.45 0.45 0.45\" width=\"256\" height=\"256\"/>"
    );
    let _ = writeln!(
        x,
        "    <material name=\"asphalt\" texture=\"asphalt\" texrepeat=\"400 2\"/>"
    );
    let _ = writeln!(x, "    <material name=\"bump\" rgba=\"0.95 0.8 0.1 1\"/>");
    // Markers glow (emission): unshaded, their image is a uniform disc whose centroid is the centre.
    let _ = writeln!(
        x,
        "    <material name=\"marker\" rgba=\"1 0 1 1\" emission=\"1\" specular=\"0\"/>"
    );
    let _ = writeln!(x, "    <material name=\"cone\" rgba=\"1.0 0.42 0.0 1\"/>");
    let _ = writeln!(x, "    <material name=\"band\" rgba=\"0.95 0.95 0.95 1\"/>");
    let _ = writeln!(x, "    <material name=\"body\" rgba=\"0.2 0.3 0.6 0.3\"/>");
    let _ = writeln!(x, "    <material name=\"tire\" rgba=\"0.08 0.08 0.08 1\"/>");
    // Cone: orange body with a white band over it (texture for stereo matching).
    x.push_str(&frustum(
        "cone",
        cone::base_radius_m(h),
        cone::TOP_RADIUS_M,
        0.0,
        h,
    ));
    let [band0, band1] = cone::BAND.map(|f| f * h);
    x.push_str(&frustum(
        "cone_band",
        radius_at(band0) + cone::BAND_PROUD_M,
        radius_at(band1) + cone::BAND_PROUD_M,
        band0,
        band1,
    ));
    tiles.write_assets(x, s.scene.road_width_m);
    let _ = writeln!(x, "  </asset>");
}

fn write_road(x: &mut String, s: &Scenario, tiles: &RoadTiles, travel: f64) {
    let length = travel + 120.0;
    // A plane's third size is the spacing of the grid MuJoCo draws it with: coarse, as the
    // lights are directional and the grid's vertices cost a software renderer more than the
    // pixels.
    let _ = writeln!(
        x,
        "    <geom name=\"ground\" type=\"plane\" size=\"{} {} 10\" pos=\"{} 0 -0.002\" material=\"grass\"/>",
        f(length),
        f(length),
        f(length / 2.0 - 20.0)
    );
    if tiles.is_empty() {
        let _ = writeln!(
            x,
            "    <geom name=\"road\" type=\"box\" size=\"{} {} 0.01\" pos=\"{} 0 -0.01\" material=\"asphalt\"/>",
            f(length / 2.0),
            f(s.scene.road_width_m / 2.0),
            f(length / 2.0 - 20.0)
        );
    } else {
        tiles.write_geoms(x);
    }
    if let Some(b) = s.road.bump {
        let _ = writeln!(
            x,
            "    <geom name=\"bump\" type=\"box\" size=\"{} {} {}\" pos=\"{} 0 {}\" material=\"bump\"/>",
            f(b.length_m / 2.0),
            f(s.scene.road_width_m / 2.0),
            f(b.height_m / 2.0),
            f(b.position_m + b.length_m / 2.0),
            f(b.height_m / 2.0)
        );
    }
}

fn write_markers(x: &mut String, s: &Scenario) {
    for (k, p) in s.scene.markers.iter().enumerate() {
        let _ = writeln!(
            x,
            "    <geom name=\"marker_{k}\" type=\"sphere\" size=\"0.03\" pos=\"{}\" material=\"marker\"/>",
            v3(*p)
        );
    }
}

/// The calibration chessboard: a mocap body the sensors move before each frame, its squares
/// on the face towards −z (towards the camera at a pose of no rotation), never colliding.
fn write_chessboard(x: &mut String, s: &Scenario) {
    let Some(b) = &s.scene.chessboard else {
        return;
    };
    let (cols, rows) = (b.inner_corners[0] as i64 + 1, b.inner_corners[1] as i64 + 1);
    let q = b.square_m;
    let _ = writeln!(
        x,
        "    <body name=\"{}\" mocap=\"true\" pos=\"0 0 -50\">",
        names::CHESSBOARD
    );
    let _ = writeln!(
        x,
        "      <geom type=\"box\" size=\"{} {} 0.005\" rgba=\"1 1 1 1\" contype=\"0\" conaffinity=\"0\"/>",
        f(q * (cols as f64 + 2.0) / 2.0),
        f(q * (rows as f64 + 2.0) / 2.0)
    );
    for r in 0..rows {
        for c in 0..cols {
            if (r + c) % 2 == 1 {
                continue;
            }
            let centre = [
                (c as f64 - (cols as f64 - 1.0) / 2.0) * q,
                (r as f64 - (rows as f64 - 1.0) / 2.0) * q,
                -0.0055,
            ];
            let _ = writeln!(
                x,
                "      <geom type=\"box\" size=\"{} {} 0.0005\" pos=\"{}\" rgba=\"0 0 0 1\" contype=\"0\" conaffinity=\"0\"/>",
                f(q / 2.0),
                f(q / 2.0),
                v3(centre)
            );
        }
    }
    let _ = writeln!(x, "    </body>");
}

/// Where each cone's base stands, as the scene writes it (the values MuJoCo parses back):
/// along both sides of the road, alternating, from `scene.first_cone_m` ahead of the camera
/// to past the end of the drive.
pub fn cone_positions(s: &Scenario) -> Vec<[f64; 3]> {
    let g = CarGeometry::new(s);
    let camera_x0 = g.cg_start[0] + g.imu_offset[0];
    let l = &s.scene;
    let last = camera_x0 + s.speed_mps * s.duration_s + 45.0;
    let written = |x: f64| f(x).parse::<f64>().unwrap_or(x);
    (0..)
        .map(|k| (k, camera_x0 + l.first_cone_m + k as f64 * l.cone_spacing_m))
        .take_while(|&(_, cx)| cx <= last)
        .map(|(k, cx)| {
            let (side, track) = if k % 2 == 0 {
                (1.0, Track::Left)
            } else {
                (-1.0, Track::Right)
            };
            // A cone stands on the road's profile (the ground beside the road follows it) and
            // on the bump only where the bump is under it: the bump spans the road's width.
            let cz = if l.cone_lateral_m <= l.road_width_m / 2.0 {
                s.road.surface_height_m(track, cx)
            } else {
                s.road.profile_height_m(track, cx)
            };
            [cx, side * l.cone_lateral_m, cz].map(written)
        })
        .collect()
}

fn write_cones(x: &mut String, s: &Scenario) {
    // Two world geoms a cone, no bodies: MuJoCo's per-body and per-geom passes over hundreds of
    // cones would otherwise cost more than the car.
    for (k, p) in cone_positions(s).into_iter().enumerate() {
        let p = v3(p);
        let _ = writeln!(
            x,
            "    <geom name=\"cone_{k}\" type=\"mesh\" mesh=\"cone\" material=\"cone\" pos=\"{p}\"/>"
        );
        let _ = writeln!(
            x,
            "    <geom type=\"mesh\" mesh=\"cone_band\" material=\"band\" pos=\"{p}\"/>"
        );
    }
}

fn write_car(x: &mut String, s: &Scenario, g: &CarGeometry) {
    let v = &s.vehicle;
    let corners = s.reference_at(0.0).corners;
    let suspension = v.static_suspension_forces_n();
    let _ = writeln!(
        x,
        "    <body name=\"{}\" pos=\"{}\">",
        names::CHASSIS,
        v3(g.cg_start)
    );
    for (name, kind, axis) in [
        (names::JOINT_X, "slide", "1 0 0"),
        (names::JOINT_Z, "slide", "0 0 1"),
        (names::JOINT_PITCH, "hinge", "0 1 0"),
        (names::JOINT_ROLL, "hinge", "1 0 0"),
    ] {
        let _ = writeln!(
            x,
            "      <joint name=\"{name}\" type=\"{kind}\" axis=\"{axis}\"/>"
        );
    }
    let yaw_inertia = 0.9 * (v.pitch_inertia_kg_m2 + v.roll_inertia_kg_m2);
    let _ = writeln!(
        x,
        "      <inertial pos=\"0 0 0\" mass=\"{}\" diaginertia=\"{} {} {}\"/>",
        f(v.body_mass_kg),
        f(v.roll_inertia_kg_m2),
        f(v.pitch_inertia_kg_m2),
        f(yaw_inertia)
    );
    let body_len = v.wheelbase_m + 1.6;
    let body_center_x = (v.cg_to_front_axle_m - v.cg_to_rear_axle_m()) / 2.0;
    let roof = s.camera.height_m - v.cg_height_m;
    let _ = writeln!(
        x,
        "      <geom name=\"body\" type=\"box\" size=\"{} {} {}\" pos=\"{} 0 {}\" material=\"body\" group=\"1\"/>",
        f(body_len / 2.0),
        f(v.track_m / 2.0 + 0.1),
        f((roof - 0.1) / 2.0 + 0.15),
        f(body_center_x),
        f((roof - 0.1) / 2.0 - 0.15 - 0.05)
    );
    write_cameras(x, s, g);
    let _ = writeln!(
        x,
        "      <site name=\"{}\" pos=\"{}\" size=\"0.02\" rgba=\"0 1 0 1\" group=\"3\"/>",
        names::IMU_SITE,
        v3(g.imu_offset)
    );
    for c in Corner::ALL {
        let p = &corners[c.index()];
        let _ = writeln!(
            x,
            "      <site name=\"{}\" pos=\"{} {} 0\" size=\"0.02\" group=\"3\"/>",
            names::body_corner(c),
            f(p.x_m),
            f(p.y_m)
        );
    }
    write_later_loads(x, s);
    write_wheels(x, s, g, &corners, &suspension);
    let _ = writeln!(x, "    </body>");
}

/// The compiler, the physics options (contacts off: the car rides its road followers) and the
/// offscreen buffer's size and quality.
fn write_header(x: &mut String, s: &Scenario) {
    let _ = writeln!(x, "<mujoco model=\"bumpstop {}\">", s.name);
    let _ = writeln!(
        x,
        "  <compiler angle=\"radian\" inertiafromgeom=\"false\" autolimits=\"true\"/>"
    );
    let _ = writeln!(
        x,
        "  <option timestep=\"{}\" integrator=\"{}\" gravity=\"0 0 {}\">\n    <flag contact=\"disable\"/>\n  </option>",
        f(s.sim.timestep_s),
        s.sim.integrator.mjcf_name(),
        f(-GRAVITY_M_PER_S2)
    );
    let [w, h] = s.camera.resolution;
    let _ = writeln!(x, "  <statistic extent=\"20\" center=\"10 0 1\"/>");
    let shadow = if s.render.shadows { 4096 } else { 0 };
    let samples = s.render.multisample;
    let _ = writeln!(
        x,
        "  <visual>\n    <global offwidth=\"{w}\" offheight=\"{h}\"/>\n    <quality shadowsize=\"{shadow}\" offsamples=\"{samples}\"/>\n    <map znear=\"0.005\" zfar=\"20\"/>\n    <headlight ambient=\"0.35 0.35 0.35\" diffuse=\"0.5 0.5 0.5\"/>\n  </visual>"
    );
}

/// One mocap body per corner, the road follower that carries the tire's lower end along the
/// road; its height is set each step.
fn write_followers(x: &mut String, g: &CarGeometry) {
    for c in Corner::ALL {
        let hub = add(g.cg_start, g.wheel_offset[c.index()]);
        let _ = writeln!(
            x,
            "    <body name=\"{}\" mocap=\"true\" pos=\"{}\">\n      <site name=\"{}\" size=\"0.02\" rgba=\"1 0 0 0.5\" group=\"3\"/>\n    </body>",
            names::follower(c),
            v3([hub[0], hub[1], 0.0]),
            names::follower(c)
        );
    }
}

/// The tires: spatial tendons from hub to follower, their spring set to the corner's tire
/// stiffness.
fn write_tendons(x: &mut String, s: &Scenario, g: &CarGeometry) {
    let corners = s.reference_at(0.0).corners;
    let _ = writeln!(x, "  <tendon>");
    for c in Corner::ALL {
        // Dead band [free length, 1 km]: no force once the tire is unloaded (lift-off).
        let _ = writeln!(
            x,
            "    <spatial name=\"{}\" stiffness=\"{}\" springlength=\"{} 1000\" damping=\"0\" width=\"0.004\" rgba=\"0.1 0.1 0.1 1\" group=\"3\">\n      <site site=\"{}\"/>\n      <site site=\"{}\"/>\n    </spatial>",
            names::tire(c),
            f(corners[c.index()].tire_n_per_m),
            f(g.tire_free_length_m[c.index()]),
            names::hub(c),
            names::follower(c)
        );
    }
    let _ = writeln!(x, "  </tendon>");
}

/// The speed servo, the IMU's sensors and the ground-truth sensors.
fn write_actuator_and_sensors(x: &mut String, s: &Scenario) {
    let corners = s.reference_at(0.0).corners;
    let total_mass = s.vehicle.body_mass_kg + corners.iter().map(|c| c.unsprung_kg).sum::<f64>();
    // A servo with a 0.1 s time constant holds the speed against the small drag of tilted tires.
    let _ = writeln!(
        x,
        "  <actuator>\n    <velocity name=\"{}\" joint=\"{}\" kv=\"{}\"/>\n  </actuator>",
        names::DRIVE,
        names::JOINT_X,
        f(total_mass * 10.0)
    );
    let _ = writeln!(
        x,
        "  <sensor>\n    <gyro name=\"{}\" site=\"{}\"/>\n    <accelerometer name=\"{}\" site=\"{}\"/>\n    <framequat name=\"{}\" objtype=\"site\" objname=\"{}\"/>",
        names::IMU_GYRO,
        names::IMU_SITE,
        names::IMU_ACCEL,
        names::IMU_SITE,
        names::IMU_QUAT,
        names::IMU_SITE
    );
    // Ground truth, evaluated by MuJoCo with the rest of the state at the start of each step.
    let _ = writeln!(
        x,
        "    <framepos name=\"{}\" objtype=\"site\" objname=\"{}\"/>",
        names::TRUTH_CAMERA_POS,
        names::IMU_SITE
    );
    for c in Corner::ALL {
        let _ = writeln!(
            x,
            "    <framepos name=\"{}\" objtype=\"site\" objname=\"{}\"/>",
            names::truth_hub(c),
            names::hub(c)
        );
    }
    for c in Corner::ALL {
        let _ = writeln!(
            x,
            "    <accelerometer name=\"{}\" site=\"{}\"/>",
            names::corner_accel(c),
            names::body_corner(c)
        );
    }
    let _ = writeln!(x, "  </sensor>");
}

/// The two eyes, fixed to the body at the rig's mount and tilt.
fn write_cameras(x: &mut String, s: &Scenario, g: &CarGeometry) {
    // Cameras look along +x with image x to the right (−y) and image y up (+z): MuJoCo cameras
    // look down their −z axis.
    let [fw, fh] = s.camera.sensor_mm;
    let [w, h] = s.camera.resolution;
    // Image x to the right (−y), image y up (+z), both turned by the camera's tilt.
    let tilt = s.camera.tilt();
    let (cx, cy) = (
        tilt * -nalgebra::Vector3::y(),
        tilt * nalgebra::Vector3::z(),
    );
    let axes = v3([cx.x, cx.y, cx.z]) + " " + &v3([cy.x, cy.y, cy.z]);
    for (name, eye) in [
        (names::CAMERA_LEFT, g.eye_offset[0]),
        (names::CAMERA_RIGHT, g.eye_offset[1]),
    ] {
        let _ = writeln!(
            x,
            "      <camera name=\"{name}\" mode=\"fixed\" pos=\"{}\" xyaxes=\"{axes}\" focal=\"{} {}\" sensorsize=\"{} {}\" resolution=\"{w} {h}\"/>",
            v3(eye),
            f(s.camera.focal_mm * 1e-3),
            f(s.camera.focal_mm * 1e-3),
            f(fw * 1e-3),
            f(fh * 1e-3)
        );
    }
}

/// The four wheels, each on a slide joint whose stiffness and damping are the corner's spring
/// and damper.
/// The loads put on board during the drive: bodies welded to the chassis at their seats'
/// distance behind the front axle, on the centreline (their offset from it is roll inertia, as
/// for a load on board from the start), of no mass until the simulator puts them on board.
fn write_later_loads(x: &mut String, s: &Scenario) {
    let v = &s.vehicle;
    for (k, l) in s.later_loads().enumerate() {
        let _ = writeln!(
            x,
            "      <body name=\"{}\" pos=\"{} 0 0\">\n        <inertial pos=\"0 0 0\" mass=\"{}\" diaginertia=\"{} {} {}\"/>\n      </body>",
            names::load(k),
            f(v.cg_to_front_axle_m - l.x_m),
            f(names::ABSENT_LOAD_KG),
            f(names::ABSENT_LOAD_KG),
            f(names::ABSENT_LOAD_KG),
            f(names::ABSENT_LOAD_KG)
        );
    }
}

fn write_wheels(
    x: &mut String,
    s: &Scenario,
    g: &CarGeometry,
    corners: &[crate::CornerParams; 4],
    suspension: &[f64; 4],
) {
    let v = &s.vehicle;
    for c in Corner::ALL {
        let i = c.index();
        let cp = &corners[i];
        let hub_z = g.loaded_radius_m[i] - v.cg_height_m;
        let _ = writeln!(
            x,
            "      <body name=\"{}\" pos=\"{}\">",
            names::wheel(c),
            v3(g.wheel_offset[i])
        );
        // springref: at q = 0 the spring carries its static share of the body weight.
        let _ = writeln!(
            x,
            "        <joint name=\"{}\" type=\"slide\" axis=\"0 0 1\" stiffness=\"{}\" damping=\"{}\" springref=\"{}\"/>",
            names::suspension(c),
            f(cp.spring_n_per_m),
            f(cp.damper_n_s_per_m),
            f(-suspension[i] / cp.spring_n_per_m)
        );
        let _ = writeln!(
            x,
            "        <inertial pos=\"0 0 0\" mass=\"{}\" diaginertia=\"1e-3 1e-3 1e-3\"/>",
            f(cp.unsprung_kg)
        );
        let _ = writeln!(
            x,
            "        <geom type=\"cylinder\" size=\"{} 0.1\" pos=\"0 0 {}\" euler=\"1.5707963 0 0\" material=\"tire\" group=\"1\"/>",
            f(v.tire_radius_m),
            f(hub_z)
        );
        let _ = writeln!(
            x,
            "        <site name=\"{}\" size=\"0.02\" group=\"3\"/>",
            names::hub(c)
        );
        let _ = writeln!(x, "      </body>");
    }
}

mod road_tiles;
#[cfg(test)]
mod tests;

use road_tiles::RoadTiles;
pub use road_tiles::{COARSE_GROUP, ROAD_STRIDES, TILE_M, road_tile};
