use super::*;

#[test]
fn render_settings_reach_the_scene() {
    let fast = Scenario::builtin("bump-10kmh").unwrap();
    let x = scene(&fast);
    assert!(x.contains("shadowsize=\"0\" offsamples=\"0\""));
    assert!(x.contains("castshadow=\"false\""));
    let slow = Scenario::from_toml(
        "speed_kmh = 10.0\nduration_s = 1.0\n[render]\nshadows = true\nmultisample = 4\n",
        "slow.toml",
    )
    .unwrap();
    let x = scene(&slow);
    assert!(x.contains("shadowsize=\"4096\" offsamples=\"4\""));
    assert!(x.contains("castshadow=\"true\""));
    let e = Scenario::from_toml("[render]\ngl = \"vulkan\"\n", "bad.toml").unwrap_err();
    assert!(e.to_string().contains("render.gl"), "{e}");
}

/// Heights of the cones' bases in the scene, by cone number.
fn cone_bases(x: &str) -> Vec<f64> {
    x.lines()
        .filter(|l| l.contains("<geom name=\"cone_"))
        .map(|l| {
            let pos = l.split("pos=\"").nth(1).unwrap().split('"').next().unwrap();
            pos.split(' ').nth(2).unwrap().parse().unwrap()
        })
        .collect()
}

#[test]
fn cones_stand_on_the_bump_only_where_it_is_under_them() {
    let case = |road_width: f64| {
        let toml = format!(
            "speed_kmh = 10.0\nduration_s = 3.0\n[bump]\nheight_m = 0.08\nlength_m = 3.0\n\
             position_m = 10.0\n[scene]\nfirst_cone_m = 5.0\ncone_spacing_m = 1.0\n\
             cone_lateral_m = 1.9\nroad_width_m = {road_width}\n"
        );
        cone_bases(&scene(&Scenario::from_toml(&toml, "cones.toml").unwrap()))
    };
    // The road (and the bump across it) 3 m wide: cones 1.9 m to the side stand beside it.
    let beside = case(3.0);
    assert!(beside.len() > 10);
    assert!(beside.iter().all(|z| z.abs() < 1e-9), "{beside:?}");
    // 4 m wide: the cones over the bump stand on it, the others on the ground.
    let over = case(4.0);
    let on_bump = over.iter().filter(|z| (**z - 0.08).abs() < 1e-9).count();
    assert!((2..=4).contains(&on_bump), "{over:?}");
    assert_eq!(
        on_bump + over.iter().filter(|z| z.abs() < 1e-9).count(),
        over.len()
    );
}
