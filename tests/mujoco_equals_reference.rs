//! The MuJoCo car is the reference 7-DOF model: same modes (linearised about equilibrium), same
//! linear-regime time response. Every later check of the monitor leans on this.

use bumpstop_models::reference::point_displacement_m;
use bumpstop_sensors::Linearisation;
use bumpstop_tests::{peak, rms, rms_difference, scenario, simulate};

fn check_modes(case: &str, faults: &str) {
    let s = scenario(&format!("speed_kmh = 20.0\nduration_s = 1.0\n{faults}"));
    let matches = Linearisation::at_rest(&s)
        .unwrap()
        .match_modes(&s.reference().modes());
    assert_eq!(
        matches.len(),
        7,
        "{case}: every exact mode has a MuJoCo pole"
    );
    for m in matches {
        let (df, dz) = m.relative_errors();
        let mode = &m.exact;
        println!(
            "{case:12} {:14} exact {:.4} Hz ζ {:.4}  MuJoCo {:.4} Hz ζ {:.4}",
            mode.label.name(),
            mode.frequency_hz,
            mode.damping_ratio,
            m.frequency_hz,
            m.damping_ratio
        );
        assert!(
            df.abs() < 0.01,
            "{} frequency off by {:.3} %",
            mode.label.name(),
            df * 100.0
        );
        assert!(
            dz.abs() < 0.03,
            "{} damping off by {:.3} %",
            mode.label.name(),
            dz * 100.0
        );
    }
}

#[test]
fn healthy_car_modes_match() {
    check_modes("healthy", "");
}

#[test]
fn soft_spring_modes_match() {
    check_modes(
        "spring:RR:0.6",
        "[[faults]]\ncomponent = \"spring\"\ncorner = \"RR\"\nratio = 0.6\n",
    );
}

#[test]
fn weak_damper_modes_match() {
    check_modes(
        "damper:FL:0.5",
        "[[faults]]\ncomponent = \"damper\"\ncorner = \"FL\"\nratio = 0.5\n",
    );
}

#[test]
fn flat_tire_modes_match() {
    check_modes(
        "tire:RL:150kPa",
        "[[faults]]\ncomponent = \"tire\"\ncorner = \"RL\"\npressure_kpa = 150.0\n",
    );
}

#[test]
fn paper_verbatim_preset_with_two_faults_matches() {
    check_modes(
        "verbatim+2",
        "preset = \"paper-verbatim\"\n[[faults]]\ncomponent = \"spring\"\ncorner = \"FR\"\nratio = 0.8\n[[faults]]\ncomponent = \"damper\"\ncorner = \"RR\"\nratio = 1.3\n",
    );
}

#[test]
fn small_bump_response_matches_the_reference() {
    // 5 mm keeps every tire loaded and every angle small: the linear regime.
    let s = scenario(
        "speed_kmh = 10.0\nduration_s = 8.0\n[bump]\nheight_m = 0.005\nlength_m = 0.5\nposition_m = 5.0\n",
    );
    let record = simulate(&s);
    // The reference gets exactly the road inputs MuJoCo's tires got, held over each step.
    let inputs: Vec<[f64; 4]> = record.truth.iter().map(|t| t.road_m).collect();
    let q = s.reference().response(&inputs, s.sim.timestep_s);
    let mount = s.camera.mount(&s.vehicle);
    // response[k] is the state after input k, i.e. at truth[k + 1].
    let n = record.truth.len() - 1;
    let start = &record.truth[0];
    let mj_z: Vec<f64> = record.truth[1..]
        .iter()
        .map(|t| t.camera_dz_m(start))
        .collect();
    let ref_z: Vec<f64> = q[..n]
        .iter()
        .map(|q| point_displacement_m(q, mount.x_m, 0.0))
        .collect();
    let mj_pitch: Vec<f64> = record.truth[1..].iter().map(|t| t.pitch_rad).collect();
    let ref_pitch: Vec<f64> = q[..n].iter().map(|q| q[1]).collect();
    let z_error = rms_difference(&mj_z, &ref_z) / peak(&ref_z);
    let pitch_error = rms_difference(&mj_pitch, &ref_pitch) / peak(&ref_pitch);
    println!(
        "camera dz: peak {:.3} mm, RMS error {:.4} % of peak; pitch: peak {:.4} mrad, RMS error {:.4} %",
        peak(&ref_z) * 1e3,
        z_error * 100.0,
        peak(&ref_pitch) * 1e3,
        pitch_error * 100.0
    );
    assert!(peak(&ref_z) > 0.004, "the bump must move the camera");
    assert!(z_error < 0.02 && pitch_error < 0.02);
}

#[test]
fn random_road_channels_match_the_reference() {
    // Class-B road at 20 km/h: the corner accelerometers, camera height, pitch and roll that
    // MuJoCo records equal the reference model's driven by the tire inputs MuJoCo applied (the
    // road is rough down to 5 cm: a millimetre of travel lag already changes the inputs).
    let s = scenario("speed_kmh = 20.0\nduration_s = 20.0\n[road]\nclass = \"B\"\nseed = 4\n");
    let record = simulate(&s);
    let mujoco = record.channels(9);
    let inputs: Vec<[f64; 4]> = record.truth.iter().map(|t| t.road_m).collect();
    let reference = bumpstop_models::linear_run::linear_record(&s, &inputs, 100.0, None).unwrap();
    assert_eq!(mujoco.names, reference.names);
    assert_eq!(mujoco.len(), reference.len());
    // And the car keeps the scenario's speed, so the reference over the nominal wheel positions
    // sees the same road too.
    let nominal = bumpstop_models::linear_run::linear_road_record(&s, 100.0, None).unwrap();
    let last = record.truth.last().unwrap();
    assert!(
        (last.travel_m - s.speed_mps * last.time_s).abs() < 1e-3,
        "travel {} vs {}",
        last.travel_m,
        s.speed_mps * last.time_s
    );
    for (c, name) in reference.names.iter().enumerate() {
        let error = rms_difference(&mujoco.data[c], &reference.data[c]) / rms(&reference.data[c]);
        let nominal_error =
            rms_difference(&mujoco.data[c], &nominal.data[c]) / rms(&nominal.data[c]);
        println!(
            "{name:7} RMS difference {:.3} % of the channel's RMS ({:.3} % against nominal wheel positions)",
            error * 100.0,
            nominal_error * 100.0
        );
        assert!(
            error < 0.02 && nominal_error < 0.05,
            "{name}: {error} {nominal_error}"
        );
    }
}

#[test]
fn a_fault_developing_during_the_drive_keeps_mujoco_equal_to_the_reference() {
    // The RR tire loses 40 % over 8 s from t = 4 s and the FL damper halves at t = 12 s: MuJoCo
    // changes those parts as the reference model does, at the same instants, so the channels
    // still agree as for a car whose parts stay put; the car from the start does not.
    let s = scenario(
        "speed_kmh = 20.0\nduration_s = 20.0\n[road]\nclass = \"B\"\nseed = 4\n\
         [[faults]]\ncomponent = \"tire\"\ncorner = \"RR\"\nratio = 0.6\nstart_s = 4.0\nramp_s = 8.0\n\
         [[faults]]\ncomponent = \"damper\"\ncorner = \"FL\"\nratio = 0.5\nstart_s = 12.0\n",
    );
    let mut sim = bumpstop_sensors::Simulation::new(&s).unwrap();
    let healthy = sim.parts();
    assert_eq!((healthy.tire[3], healthy.damper[0]), (1.0, 1.0));
    let record = sim.run().unwrap();
    let end = sim.parts();
    assert!((end.tire[3] - 0.6).abs() < 1e-12 && (end.damper[0] - 0.5).abs() < 1e-12);
    let mujoco = record.channels(9);
    let inputs: Vec<[f64; 4]> = record.truth.iter().map(|t| t.road_m).collect();
    let reference = bumpstop_models::linear_run::linear_record(&s, &inputs, 100.0, None).unwrap();
    let mut from_start = s.clone();
    for f in &mut from_start.faults {
        f.onset = bumpstop_models::Onset::default();
    }
    let fixed =
        bumpstop_models::linear_run::linear_record(&from_start, &inputs, 100.0, None).unwrap();
    for (c, name) in reference.names.iter().enumerate() {
        let error = rms_difference(&mujoco.data[c], &reference.data[c]) / rms(&reference.data[c]);
        let fixed_error = rms_difference(&mujoco.data[c], &fixed.data[c]) / rms(&fixed.data[c]);
        println!(
            "{name:7} RMS difference {:.3} % of the channel's RMS ({:.3} % against the faults from the start)",
            error * 100.0,
            fixed_error * 100.0
        );
        assert!(error < 0.02, "{name}: {error}");
        if name == "acc_FL" || name == "acc_RR" {
            assert!(
                fixed_error > 3.0 * error,
                "{name}: {fixed_error} vs {error}"
            );
        }
    }
}

#[test]
fn a_load_put_on_board_during_the_drive_keeps_mujoco_equal_to_the_reference() {
    // Two passengers get in at 6 s (80 kg front left) and 11 s (100 kg in the boot): MuJoCo puts
    // their masses on the chassis as the reference model adds them to its mass matrix, at the
    // same instants, so the channels agree as for a car that stays as it is; once they are on
    // board, the car without them does not.
    let s = scenario(
        "speed_kmh = 20.0\nduration_s = 16.0\n[road]\nclass = \"B\"\nseed = 6\n\
         [[loads]]\nmass_kg = 80.0\nx_m = 1.2\ny_m = 0.37\nstart_s = 6.0\n\
         [[loads]]\nmass_kg = 100.0\nx_m = 3.3\nstart_s = 11.0\n",
    );
    assert!(s.has_onsets());
    let record = bumpstop_sensors::Simulation::new(&s)
        .unwrap()
        .run()
        .unwrap();
    let mujoco = record.channels(9);
    let inputs: Vec<[f64; 4]> = record.truth.iter().map(|t| t.road_m).collect();
    let reference = bumpstop_models::linear_run::linear_record(&s, &inputs, 100.0, None).unwrap();
    let mut empty = s.clone();
    empty.loads.clear();
    let unloaded =
        bumpstop_models::linear_run::linear_record(&empty, &inputs, 100.0, None).unwrap();
    // From a second after the second passenger got in.
    let late = |d: &[f64]| d[12 * 100..].to_vec();
    for (c, name) in reference.names.iter().enumerate() {
        let error = rms_difference(&mujoco.data[c], &reference.data[c]) / rms(&reference.data[c]);
        let (m, u) = (late(&mujoco.data[c]), late(&unloaded.data[c]));
        let unloaded_error = rms_difference(&m, &u) / rms(&u);
        println!(
            "{name:7} RMS difference {:.3} % of the channel's RMS ({:.3} % against the car \
             without them, once on board)",
            error * 100.0,
            unloaded_error * 100.0
        );
        assert!(error < 0.02, "{name}: {error}");
        if name.starts_with("acc_") {
            assert!(
                unloaded_error > 3.0 * error,
                "{name}: {unloaded_error} vs {error}"
            );
        }
    }
}
