//! `monitor` on simulated drives: vision against the IMU-only estimate.

use super::*;

#[test]
fn vision_estimates_a_camera_tilted_against_the_imu() {
    // The camera turned 0.3° nose up and 0.2° left side up on its bracket, the IMU level. An
    // IMU that states its tilt to 1e-5 rad leaves the mount to `vision`, which estimates it
    // with the markers' heights; `exact` takes the camera as calibrated, and the tilt is far
    // from negligible for it. A consumer IMU's stated 0.5° takes the mount into its tilt
    // error, and no mount is reported.
    let dir = scratch("camera-tilt");
    let (pitch, roll) = (0.3f64.to_radians() * 1e3, 0.2f64.to_radians() * 1e3);
    for imu in ["ideal", "consumer"] {
        let scenario = scenario_file(
            &dir,
            &format!("{imu}.toml"),
            &format!(
                "speed_kmh = 20.0\nduration_s = 3.0\n\
                 [bump]\nheight_m = 0.07\nlength_m = 2.0\nposition_m = 10.0\n\
                 [camera]\nmode = \"projected\"\ntilt_deg = [0.3, 0.2]\n\
                 [imu]\nprofile = \"{imu}\"\nseed = 7\n"
            ),
        );
        let run = dir.join(format!("{imu}.mcap"));
        stdout(&sim_to_mcap(scenario.to_str().unwrap(), &run, &[]));
        let v = monitor_json(&run, &[]);
        let rms = |m: &str| v[m]["rms_error_mm"].as_f64().unwrap();
        let mount = &v["camera_mount"];
        if imu == "ideal" {
            assert!(rms("vision") <= 0.5, "{v}");
            assert!(
                v["vision"]["peak_error_mm"].as_f64().unwrap().abs() <= 1.0,
                "{v}"
            );
            assert!(rms("exact") > 10.0, "{v}");
            for (angle, truth) in [("pitch", pitch), ("roll", roll)] {
                let got = mount[format!("{angle}_mrad")].as_f64().unwrap();
                let sd = mount[format!("{angle}_sd_mrad")].as_f64().unwrap();
                assert!(sd < 0.5, "{angle}: {mount}");
                assert!((got - truth).abs() < 3.29 * sd, "{angle} {truth}: {mount}");
            }
        } else {
            assert!(mount.is_null(), "{v}");
            assert!(rms("vision") <= 5.0, "{v}");
        }
    }
    // The family bench with tilted cameras: each case's mount against its drawn tilt.
    let text = stdout(&bumpstop(&[
        "bench",
        "bumps",
        "--cases",
        "2",
        "--imu",
        "ideal",
        "--camera-tilt-deg",
        "0.6",
    ]));
    assert!(
        text.contains("mount ideal: both angles inside their 90 % interval in 2 of 2 bumps"),
        "{text}"
    );
    let o = bumpstop(&["bench", "bumps", "--camera-tilt-deg", "11"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--camera-tilt-deg: expected 0 to 10"));
    // A tilt beyond a bracket's names the key.
    sim_refuses_naming(
        &dir,
        "bad-tilt.toml",
        "[camera]\ntilt_deg = [12.0, 0.0]\n",
        "camera.tilt_deg",
    );
}

#[test]
fn vision_finds_out_a_cone_standing_on_the_bump() {
    // A 92 mm x 2.3 m bump across a 5 m road: the cones 2.15 m to the side stand on it as it
    // passes under them, 92 mm above the others, and the nearest of them is the best measured.
    // Taken as level it would pull `vision` off by centimetres; found out by its residuals, it
    // keeps its own height.
    let dir = scratch("cone-on-bump");
    for (imu, bound_mm) in [("ideal", 1.0), ("consumer", 5.0)] {
        let scenario = scenario_file(
            &dir,
            &format!("{imu}.toml"),
            &format!(
                "preset = \"paper-verbatim\"\nspeed_kmh = 26.4\nduration_s = 2.73\n\
                 [bump]\nheight_m = 0.092\nlength_m = 2.33\nposition_m = 11.16\n\
                 [camera]\nmode = \"projected\"\n\
                 [scene]\nfirst_cone_m = 6.89\ncone_spacing_m = 3.51\ncone_lateral_m = 2.15\n\
                 road_width_m = 5.0\n[imu]\nprofile = \"{imu}\"\nseed = 1002\n"
            ),
        );
        let run = dir.join(format!("{imu}.mcap"));
        stdout(&sim_to_mcap(scenario.to_str().unwrap(), &run, &[]));
        let v = monitor_json(&run, &[]);
        let rms = v["vision"]["rms_error_mm"].as_f64().unwrap();
        assert!(rms < bound_mm, "{imu}: {v}");
    }
}

#[test]
fn vision_beats_imu_only_exact_with_a_consumer_imu() {
    // A consumer IMU's onboard filter tilts by milliradians (gyro drift, the bump's lever-arm
    // accelerations); at 5-15 m that is centimetres of height for `exact`. `vision` holds the
    // level cones to one height, which shows the tilt, and corrects it.
    let dir = scratch("consumer");
    for speed in [5.0, 20.0] {
        let scenario = scenario_file(
            &dir,
            &format!("consumer-{speed}.toml"),
            &format!(
                "speed_kmh = {speed}\nduration_s = {}\n[bump]\nheight_m = 0.07\nlength_m = 2.0\n\
                 position_m = 10.0\n[imu]\nprofile = \"consumer\"\n",
                81.0 / speed
            ),
        );
        let run = dir.join(format!("consumer-{speed}.mcap"));
        stdout(&sim_to_mcap(
            scenario.to_str().unwrap(),
            &run,
            &["--camera", "projected"],
        ));
        let monitor = |extra: &[&str]| monitor_json(&run, extra);
        let v = monitor(&["--marker-heights", "level"]);
        let rms = |m: &str| v[m]["rms_error_mm"].as_f64().unwrap();
        // The attitude from the gyro keeps the onboard filter's error out of the body modes,
        // not its lasting tilt: × range it still shows in `exact` (8.5 mm RMS at 5 km/h,
        // 3.5 mm at 20 km/h).
        assert!(rms("exact") > 2.0, "the IMU's tilt shows in exact: {v}");
        assert!(rms("vision") < 0.5 * rms("exact"), "{v}");
        assert!(rms("vision") < 6.0, "{v}");
        assert!(
            v["vision"]["peak_error_mm"].as_f64().unwrap().abs() < 3.0,
            "{v}"
        );
        // Markers of unknown heights: only changes of the tilt show; still a result.
        let unknown = monitor(&["--marker-heights", "unknown"]);
        assert!(
            unknown["vision"]["rms_error_mm"].as_f64().is_some(),
            "{unknown}"
        );
        // The cameras alone: the level markers give the whole tilt; nothing from the IMU.
        let cameras = monitor(&["--no-imu"]);
        assert!(
            cameras["exact"].is_null() && cameras["paper"].is_null(),
            "{cameras}"
        );
        assert_eq!(cameras["counts"]["imu"].as_u64(), Some(0), "{cameras}");
        // Each frame's tilt comes from that frame's markers alone: the output scatters by
        // about 3.5 mm from frame to frame (5 km/h), so its peak is the noise's largest
        // excursion; the RMS error is the figure (a new marker is tried before it enters the
        // agreement, else it offsets it: docs/results/2026-12-22-constants.md#the-cameras-alone).
        let vision = &cameras["vision"];
        assert!(vision["rms_error_mm"].as_f64().unwrap() < 5.0, "{cameras}");
    }
    // Without the IMU, markers of unknown heights cannot give the tilt: refused by name.
    let run = dir.join("consumer-5.mcap");
    let o = bumpstop(&[
        "monitor",
        "--input",
        run.to_str().unwrap(),
        "--no-imu",
        "--marker-heights",
        "unknown",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--no-imu") && err.contains("level"), "{err}");
}

#[test]
fn a_fault_that_begins_mid_drive_raises_the_alarm_after_its_onset() {
    // The right rear spring drops to 60 % at 50 s of a 100 s drive (projected camera, consumer
    // IMU); the recording replayed through the running verdict (a 40 s window every 10 s): no
    // alarm while the windows hold the healthy car, then one naming the spring. The speed is
    // the one the simulator recorded on `vehicle/twist`.
    let dir = scratch("onset-alarm");
    let scenario = scenario_file(
        &dir,
        "onset.toml",
        "speed_kmh = 20.0\nduration_s = 100.0\n[[faults]]\ncomponent = \"spring\"\n\
         corner = \"RR\"\nratio = 0.6\nstart_s = 50.0\n[road]\nclass = \"B\"\nseed = 7\n\
         [camera]\nmode = \"projected\"\n[imu]\nprofile = \"consumer\"\nseed = 10007\n",
    );
    let run = dir.join("run.mcap");
    stdout(&sim_to_mcap(scenario.to_str().unwrap(), &run, &[]));
    let report = monitor_json(&run, &["--diagnose", "--window-s", "40", "--every-s", "10"]);
    let verdicts = report["diagnosis"].as_array().expect("the verdicts");
    let diagnosed: Vec<_> = verdicts.iter().filter(|v| !v["speed"].is_null()).collect();
    assert!(diagnosed.len() >= 6, "{report}");
    for v in diagnosed {
        assert_eq!(v["speed"]["from"], "recorded", "{v}");
        assert!(
            (v["speed_kmh"].as_f64().unwrap() - 20.0).abs() < 0.01,
            "{v}"
        );
    }
    for v in verdicts {
        if v["window"]["end_s"].as_f64().unwrap() <= 50.0 {
            assert!(v["alarm"].is_null(), "an alarm before the onset: {v}");
        }
    }
    let alarm = &report["first_alarm"];
    assert_eq!(alarm["component"], "spring", "{alarm}");
    assert_eq!(alarm["corner"], "RR", "{alarm}");
    assert_eq!(alarm["direction"], "loss", "{alarm}");
    let after = alarm["time_s"].as_f64().unwrap() - 50.0;
    println!("alarm {after:.0} s after the onset: {alarm}");
    assert!(after > 0.0 && after <= 50.0, "{alarm}");
}
