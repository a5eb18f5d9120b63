//! The 3D view: the car on the rig's truth pose, the road's two tracks and the cones, and the
//! frames that tie the eyes to the rig.

use bumpstop_models::Scenario;
use bumpstop_models::mjcf::{CarGeometry, cone_positions};
use bumpstop_models::road::Track;
use foxglove::messages::{
    Color, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms, LinePrimitive,
    Point3, Pose, Quaternion, SceneEntity, SceneUpdate, Timestamp, Vector3, line_primitive,
};

/// The world frame (the simulator's).
pub const WORLD: &str = "world";
/// The rig (the IMU site the camera is mounted at), posed in the world by the truth.
pub const RIG: &str = "rig";
/// The eyes' optical frames (x right, y down, z forward), as the images' frame ids name them.
pub const EYES: [&str; 2] = ["left_camera", "right_camera"];

/// Road points drawn per track at most.
const ROAD_POINTS: usize = 4_000;

/// What the view knows of the car and its road.
#[derive(Debug, Clone)]
pub struct SceneModel {
    geometry: CarGeometry,
    wheel_radius_m: f64,
    /// Both tracks' surface, world frame.
    road: Option<[Vec<Point3>; 2]>,
    cones: Vec<[f64; 3]>,
}

/// A foxglove timestamp at `ns`.
pub fn stamp(ns: u64) -> Option<Timestamp> {
    Some(Timestamp::new(
        (ns / 1_000_000_000) as u32,
        (ns % 1_000_000_000) as u32,
    ))
}

fn v3(p: [f64; 3]) -> Option<Vector3> {
    Some(Vector3 {
        x: p[0],
        y: p[1],
        z: p[2],
    })
}

fn colour(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

fn at(p: [f64; 3], q: Quaternion) -> Option<Pose> {
    Some(Pose {
        position: v3(p),
        orientation: Some(q),
    })
}

fn identity() -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    }
}

impl SceneModel {
    /// The car of `s`; with `road`, its road and cones too (a source that knows the scenario).
    pub fn new(s: &Scenario, road: bool) -> Self {
        let geometry = CarGeometry::new(s);
        let wheel_radius_m = geometry.loaded_radius_m.iter().sum::<f64>() / 4.0;
        let cones = if road { cone_positions(s) } else { Vec::new() };
        let road = road.then(|| {
            let x0 = geometry.cg_start[0] - 10.0;
            let x1 = geometry.cg_start[0] + s.speed_mps * s.duration_s + 50.0;
            let step = ((x1 - x0) / ROAD_POINTS as f64).max(0.05);
            let half = s.scene.road_width_m / 4.0;
            let track = |t: Track, y: f64| {
                (0..)
                    .map(|k| x0 + k as f64 * step)
                    .take_while(|&x| x <= x1)
                    .map(|x| Point3 {
                        x,
                        y,
                        z: s.road.surface_height_m(t, x),
                    })
                    .collect::<Vec<_>>()
            };
            [track(Track::Left, half), track(Track::Right, -half)]
        });
        Self {
            geometry,
            wheel_radius_m,
            cones,
            road,
        }
    }

    /// The wheels where the truth has them: each hub `travel_m` along the road from its start
    /// and `wheel_z_m` above its equilibrium (FL, FR, RL, RR), in the world's frame.
    pub fn wheels(&self, stamp_ns: u64, travel_m: f64, wheel_z_m: [f64; 4]) -> SceneUpdate {
        let g = &self.geometry;
        let cylinders = (0..4)
            .map(|k| {
                let w = g.wheel_offset[k];
                self.wheel([
                    g.cg_start[0] + travel_m + w[0],
                    g.cg_start[1] + w[1],
                    g.loaded_radius_m[k] + wheel_z_m[k],
                ])
            })
            .collect();
        SceneUpdate {
            deletions: Vec::new(),
            entities: vec![SceneEntity {
                timestamp: stamp(stamp_ns),
                frame_id: WORLD.into(),
                id: "wheels".into(),
                cylinders,
                ..Default::default()
            }],
        }
    }

    /// A wheel with its hub at `centre` (its axis along y).
    fn wheel(&self, centre: [f64; 3]) -> CylinderPrimitive {
        // Cylinders stand on z: turned 90° about x.
        let axle = Quaternion {
            x: std::f64::consts::FRAC_1_SQRT_2,
            y: 0.0,
            z: 0.0,
            w: std::f64::consts::FRAC_1_SQRT_2,
        };
        CylinderPrimitive {
            pose: at(centre, axle),
            size: v3([2.0 * self.wheel_radius_m, 2.0 * self.wheel_radius_m, 0.2]),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: colour(0.1, 0.1, 0.1, 0.9),
        }
    }

    /// The car, drawn in the rig's frame (so the truth's pose of the rig poses it), and the road
    /// and cones in the world's. With `wheels`, the body carries its wheels at equilibrium (no
    /// wheel truth to pose them by).
    pub fn update(&self, stamp_ns: u64, wheels: bool) -> SceneUpdate {
        let g = &self.geometry;
        // The CG from the rig, in the body's axes.
        let cg = [-g.imu_offset[0], -g.imu_offset[1], -g.imu_offset[2]];
        let (front, rear) = (g.wheel_offset[0][0], g.wheel_offset[2][0]);
        let width = 2.0 * g.wheel_offset[0][1].abs();
        let body = CubePrimitive {
            pose: at([cg[0] + (front + rear) / 2.0, cg[1], cg[2]], identity()),
            size: v3([(front - rear) + 0.8, width, 0.5]),
            color: colour(0.2, 0.45, 0.8, 0.6),
        };
        let wheels = if wheels {
            g.wheel_offset
                .iter()
                .map(|w| self.wheel([cg[0] + w[0], cg[1] + w[1], cg[2] + w[2]]))
                .collect()
        } else {
            Vec::new()
        };
        let mut entities = vec![SceneEntity {
            timestamp: stamp(stamp_ns),
            frame_id: RIG.into(),
            id: "car".into(),
            frame_locked: true,
            cubes: vec![body],
            cylinders: wheels,
            ..Default::default()
        }];
        if let Some(tracks) = &self.road {
            let lines = tracks
                .iter()
                .map(|points| LinePrimitive {
                    r#type: line_primitive::Type::LineStrip as i32,
                    pose: at([0.0; 3], identity()),
                    thickness: 0.05,
                    scale_invariant: false,
                    points: points.clone(),
                    color: colour(0.4, 0.4, 0.4, 1.0),
                    ..Default::default()
                })
                .collect();
            let cones = self
                .cones
                .iter()
                .map(|c| CylinderPrimitive {
                    pose: at([c[0], c[1], c[2] + 0.2], identity()),
                    size: v3([0.3, 0.3, 0.4]),
                    bottom_scale: 1.0,
                    top_scale: 0.1,
                    color: colour(1.0, 0.45, 0.0, 1.0),
                })
                .collect();
            entities.push(SceneEntity {
                timestamp: stamp(stamp_ns),
                frame_id: WORLD.into(),
                id: "road".into(),
                lines,
                cylinders: cones,
                ..Default::default()
            });
        }
        SceneUpdate {
            deletions: Vec::new(),
            entities,
        }
    }

    /// The rig in the world at the truth's pose, and the eyes on the rig (optical axes: z
    /// forward along the rig's x, x right along its −y, y down along its −z).
    pub fn transforms(&self, stamp_ns: u64, position: [f64; 3], q: [f64; 4]) -> FrameTransforms {
        let g = &self.geometry;
        // Rig axes → optical axes: rows of the rotation are the optical axes in rig axes.
        let optical = Quaternion {
            x: -0.5,
            y: 0.5,
            z: -0.5,
            w: 0.5,
        };
        let mut transforms = vec![FrameTransform {
            timestamp: stamp(stamp_ns),
            parent_frame_id: WORLD.into(),
            child_frame_id: RIG.into(),
            translation: v3(position),
            rotation: Some(Quaternion {
                w: q[0],
                x: q[1],
                y: q[2],
                z: q[3],
            }),
        }];
        for (k, eye) in EYES.iter().enumerate() {
            let e = g.eye_offset[k];
            transforms.push(FrameTransform {
                timestamp: stamp(stamp_ns),
                parent_frame_id: RIG.into(),
                child_frame_id: (*eye).into(),
                translation: v3([
                    e[0] - g.imu_offset[0],
                    e[1] - g.imu_offset[1],
                    e[2] - g.imu_offset[2],
                ]),
                rotation: Some(optical),
            });
        }
        FrameTransforms { transforms }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_optical_rotation_turns_the_rigs_forward_into_the_eyes_z() {
        // Rotate the optical z axis (0, 0, 1) by q = (w, x, y, z) = (0.5, −0.5, 0.5, −0.5):
        // it must come out as the rig's forward x.
        let (w, x, y, z) = (0.5_f64, -0.5_f64, 0.5_f64, -0.5_f64);
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        let forward = q * nalgebra::Vector3::z();
        assert!(
            (forward - nalgebra::Vector3::x()).norm() < 1e-12,
            "{forward}"
        );
        let right = q * nalgebra::Vector3::x();
        assert!((right + nalgebra::Vector3::y()).norm() < 1e-12, "{right}");
        let down = q * nalgebra::Vector3::y();
        assert!((down + nalgebra::Vector3::z()).norm() < 1e-12, "{down}");
    }

    #[test]
    fn the_scene_holds_the_car_and_with_the_scenario_the_road_and_its_cones() {
        let s = Scenario::builtin("bump-10kmh").expect("built in");
        let with = SceneModel::new(&s, true).update(0, true);
        assert_eq!(with.entities.len(), 2);
        assert_eq!(with.entities[0].cylinders.len(), 4, "four wheels");
        assert_eq!(with.entities[1].cylinders.len(), cone_positions(&s).len());
        assert!(with.entities[1].lines.iter().all(|l| l.points.len() > 100));
        let without = SceneModel::new(&s, false).update(0, true);
        assert_eq!(without.entities.len(), 1);
        let posed = SceneModel::new(&s, false);
        assert!(posed.update(0, false).entities[0].cylinders.is_empty());
        // A hub 0.07 m up at the front left, 10 m down the road.
        let w = posed.wheels(0, 10.0, [0.07, 0.0, 0.0, 0.0]);
        let hubs: Vec<[f64; 3]> = w.entities[0]
            .cylinders
            .iter()
            .map(|c| {
                let p = c.pose.as_ref().unwrap().position.as_ref().unwrap();
                [p.x, p.y, p.z]
            })
            .collect();
        let g = CarGeometry::new(&s);
        assert!((hubs[0][0] - (g.cg_start[0] + 10.0 + g.wheel_offset[0][0])).abs() < 1e-12);
        assert!((hubs[0][2] - hubs[1][2] - 0.07).abs() < 1e-12, "{hubs:?}");
        assert!(hubs[0][1] > 0.0 && hubs[1][1] < 0.0, "left is +y: {hubs:?}");
    }
}
