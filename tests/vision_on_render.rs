//! The monitor's vision on rendered frames: cone tips found, matched and placed where the
//! simulator put the cones.

use bumpstop_models::{Eye, Scenario};
use bumpstop_monitor::vision::{MarkerSettings, StereoRig, detect};
use bumpstop_sensors::Simulation;
use bumpstop_sensors::sim::render::{StereoRenderer, to_left_optical};
use bumpstop_transport::messages::{CameraInfo, Header};
use mujoco_rs::prelude::*;

/// World positions of the scene's cones, from the model the renderer draws.
fn cones(model: &MjModel) -> Vec<[f64; 3]> {
    (0..)
        .map_while(|k| model.name_to_id(MjtObjBase::mjOBJ_GEOM, &format!("cone_{k}")))
        .map(|id| model.geom_pos()[id])
        .collect()
}

#[test]
fn rendered_cone_tips_triangulate_onto_the_true_cone_axes() {
    let s = Scenario::builtin("bump-10kmh").unwrap();
    let mut sim = Simulation::new(&s).unwrap();
    for _ in 0..90 {
        sim.step(&mut Vec::new()).unwrap();
    }
    let mut renderer = StereoRenderer::new(&sim).unwrap();
    let frame = renderer.render(&sim).unwrap();
    let info = |eye| CameraInfo::from_calibration(&s.camera.camera_info(eye), Header::default());
    let rig = StereoRig::new(&info(Eye::Left), &info(Eye::Right)).unwrap();
    let settings = MarkerSettings::default();
    let (w, h) = (frame.width as u32, frame.height as u32);
    let left = detect(&frame.left, w, h, &settings).unwrap();
    let right = detect(&frame.right, w, h, &settings).unwrap();
    let markers = rig.triangulate(&left, &right).unwrap();
    let truth: Vec<[f64; 3]> = cones(renderer.model())
        .into_iter()
        .map(|c| to_left_optical(&mut sim, c).unwrap())
        .filter(|p| p[2] > 1.0)
        .collect();
    assert!(
        markers.len() >= 6,
        "{} of {} tips matched",
        markers.len(),
        left.len()
    );
    let mut heights = Vec::new();
    for m in &markers {
        let [x, y, z] = m.position_m;
        let nearest = truth
            .iter()
            .min_by(|a, b| ((a[0] - x).hypot(a[2] - z)).total_cmp(&(b[0] - x).hypot(b[2] - z)))
            .unwrap();
        println!(
            "tip at ({x:.3}, {y:.3}, {z:.3}) m, disparity {:.2} px; cone axis x {:.3}, z {:.3}",
            m.disparity_px, nearest[0], nearest[2]
        );
        // On the axis within the depth error of a 0.1 px disparity error.
        let dz = z * z / (rig.fx * rig.baseline_m) * 0.1;
        assert!(
            (x - nearest[0]).abs() < 0.02 + dz * x.abs() / z,
            "lateral: {m:?} vs {nearest:?}"
        );
        assert!(
            (z - nearest[2]).abs() < 0.25 + dz,
            "depth: {m:?} vs {nearest:?}"
        );
        // Height of the tip centroid above the cone's base (optical y points down).
        heights.push(nearest[1] - y);
    }
    let mean = heights.iter().sum::<f64>() / heights.len() as f64;
    for h in &heights {
        assert!((h - mean).abs() < 0.03, "tip heights {heights:?}");
    }
    assert!(
        mean > 0.35 && mean < 0.7,
        "tip centroid {mean} m above the base"
    );
}
