//! `sim` recordings, both renderers, the projected camera and `export euroc`.

use super::*;

#[test]
fn osmesa_renders_the_frames_egl_renders() {
    use bumpstop_transport::messages::{Image, decode};
    let dir = scratch("osmesa");
    let first_left = |gl: &str| {
        let path = dir.join(format!("{gl}.mcap"));
        stdout(&sim_to_mcap(
            "bump-10kmh",
            &path,
            &["--duration-s", "0.02", "--gl", gl],
        ));
        let bytes = std::fs::read(&path).unwrap();
        let m = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .find(|m| m.channel.topic == "bumpstop/camera/left/image_raw")
            .expect("a left image");
        decode::<Image>(&m.data).unwrap()
    };
    let (egl, osmesa) = (first_left("egl"), first_left("osmesa"));
    assert_eq!((osmesa.width, osmesa.height), (640, 480));
    let differ = egl
        .data
        .iter()
        .zip(&osmesa.data)
        .filter(|(a, b)| a.abs_diff(**b) > 8)
        .count();
    assert!(
        differ < egl.data.len() / 100,
        "{differ} of {} bytes differ by more than 8",
        egl.data.len()
    );
    let top = &osmesa.data[..3];
    assert!(top[2] > top[0] && top[2] > 150, "sky at the top: {top:?}");
}

#[test]
fn sim_records_images_camera_info_imu_and_truth_to_mcap() {
    use bumpstop_transport::messages::{CameraInfo, Image, Imu, decode};
    let dir = scratch("sim");
    let path = dir.join("run.mcap");
    stdout(&sim_to_mcap("bump-20kmh", &path, &["--duration-s", "0.2"]));
    let bytes = std::fs::read(&path).unwrap();
    let mut counts = std::collections::BTreeMap::<String, usize>::new();
    let mut last_imu_ns = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
        match m.channel.topic.as_str() {
            "bumpstop/camera/left/image_raw" => {
                let image: Image = decode(&m.data).unwrap();
                assert_eq!(
                    (
                        image.width,
                        image.height,
                        image.encoding.as_str(),
                        image.data.len()
                    ),
                    (640, 480, "rgb8", 640 * 480 * 3)
                );
            }
            "bumpstop/camera/right/camera_info" => {
                let info: CameraInfo = decode(&m.data).unwrap();
                assert!(info.p[3] < -180.0, "right eye P holds -fx*B: {}", info.p[3]);
            }
            "bumpstop/imu/data" => {
                let imu: Imu = decode(&m.data).unwrap();
                assert!(
                    m.log_time > last_imu_ns || last_imu_ns == 0,
                    "IMU in stamp order"
                );
                last_imu_ns = m.log_time;
                assert!((imu.linear_acceleration.z - 9.81).abs() < 0.5);
            }
            _ => {}
        }
    }
    // 0.2 s: IMU at 400 Hz, physics at 900 Hz, stereo at 90 Hz (t = 0, 1/90, …, 0.2 s).
    assert_eq!(counts["bumpstop/imu/data"], 80, "{counts:?}");
    assert_eq!(counts["bumpstop/truth/camera_pose"], 180);
    let pairs = counts["bumpstop/camera/left/image_raw"];
    assert_eq!(pairs, 19, "{counts:?}");
    for topic in [
        "bumpstop/camera/right/image_raw",
        "bumpstop/camera/left/camera_info",
        "bumpstop/camera/right/camera_info",
    ] {
        assert_eq!(counts[topic], pairs, "{topic}");
    }
    let o = bumpstop(&["sim", "--scenario", "bump-20kmh", "--no-bus"]);
    assert_eq!(o.status.code(), Some(2), "--no-bus needs --record");
    assert!(String::from_utf8_lossy(&o.stderr).contains("--record"));
    let o = sim_to_mcap("bump-20kmh", &path, &["--camera-rate-hz", "70"]);
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains(
            "--camera-rate-hz: expected a rate that divides the physics rate 900 Hz, got 70"
        ),
        "{e}"
    );
}

#[test]
fn euroc_export_lays_out_cameras_imu_and_ground_truth() {
    let dir = scratch("euroc");
    let mcap = dir.join("run.mcap");
    stdout(&sim_to_mcap("bump-20kmh", &mcap, &["--duration-s", "0.1"]));
    let out = dir.join("dataset");
    let _ = std::fs::remove_dir_all(&out);
    stdout(&bumpstop(&[
        "export",
        "euroc",
        mcap.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]));
    let mav = out.join("mav0");
    for cam in ["cam0", "cam1"] {
        let csv = std::fs::read_to_string(mav.join(cam).join("data.csv")).unwrap();
        let rows: Vec<&str> = csv.lines().skip(1).collect();
        assert_eq!(rows.len(), 10, "{cam}: 10 frames in 0.1 s at 90 Hz");
        let file = rows[0].split(',').nth(1).unwrap();
        let png = std::fs::read(mav.join(cam).join("data").join(file)).unwrap();
        assert!(png.starts_with(b"\x89PNG"));
        let yaml = std::fs::read_to_string(mav.join(cam).join("sensor.yaml")).unwrap();
        assert!(
            yaml.contains("intrinsics: [1422.2222222222222, 1422.2222222222222, 319.5, 239.5]"),
            "{yaml}"
        );
    }
    let cam1 = std::fs::read_to_string(mav.join("cam1/sensor.yaml")).unwrap();
    assert!(
        cam1.contains("-1.0, 0.0, 0.0, -0.065"),
        "right eye 65 mm to the right: {cam1}"
    );
    assert_eq!(
        std::fs::read_to_string(mav.join("imu0/data.csv"))
            .unwrap()
            .lines()
            .count(),
        41
    );
    assert_eq!(
        std::fs::read_to_string(mav.join("state_groundtruth_estimate0/data.csv"))
            .unwrap()
            .lines()
            .count(),
        91,
        "header + a pose per physics step at 900 Hz"
    );
    // A truncated recording is refused with a message and leaves nothing behind.
    let bytes = std::fs::read(&mcap).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let bad_out = dir.join("bad");
    let o = bumpstop(&[
        "export",
        "euroc",
        cut.to_str().unwrap(),
        "-o",
        bad_out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("corrupt or truncated MCAP"));
    assert!(!bad_out.exists() && !dir.join("bad.partial").exists());
}

#[test]
fn projected_camera_mode_feeds_the_monitor_without_rendering() {
    // The fast path: cone tips projected from the true pose with calibrated pixel noise; the
    // same monitor after the image stage meets the bump's accuracy target on them.
    let dir = scratch("projected");
    let run = dir.join("projected.mcap");
    stdout(&sim_to_mcap("bump-10kmh", &run, &["--camera", "projected"]));
    // Tips and camera info on the bus keys, no images: a small file.
    let size = std::fs::metadata(&run).unwrap().len();
    assert!(size < 5_000_000, "{size} bytes");
    let v = monitor_json(&run, &[]);
    assert_eq!(v["counts"]["pairs"].as_u64(), Some(730), "{v}");
    for method in ["exact", "vision"] {
        let m = &v[method];
        assert!(
            m["peak_error_mm"].as_f64().unwrap().abs() <= 1.0,
            "{method}: {v}"
        );
        assert!(m["rms_error_mm"].as_f64().unwrap() <= 0.5, "{method}: {v}");
    }
    // A bad mode names the key.
    sim_refuses_naming(
        &dir,
        "bad-mode.toml",
        "[camera]\nmode = \"painted\"\n",
        "mode",
    );
}

#[test]
fn projected_tips_land_where_the_renderer_draws_them() {
    // The projected mode's geometry against the renderer: the detector's centroids on rendered
    // frames sit on the noiseless projected tips within the noise the mode then adds.
    let v: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&[
        "bench",
        "projection",
        "--frames",
        "30",
        "--json",
    ])))
    .unwrap();
    assert!(v["tips"].as_u64().unwrap() > 150, "{v}");
    for (mean, sd, most) in [
        ("u_mean_px", "u_sd_px", 0.06),
        ("v_mean_px", "v_sd_px", 0.3),
    ] {
        assert!(v[mean].as_f64().unwrap().abs() < 0.05, "{v}");
        assert!(v[sd].as_f64().unwrap() < most, "{v}");
    }
}

#[test]
fn a_fault_developing_during_the_drive_is_in_the_recorded_truth() {
    use bumpstop_transport::messages::{StringMessage, decode};
    let dir = scratch("onset");
    let parts = |scenario: &Path| -> Vec<(u64, serde_json::Value)> {
        let path = dir.join("run.mcap");
        let _ = std::fs::remove_file(&path);
        stdout(&sim_to_mcap(scenario.to_str().unwrap(), &path, &[]));
        support::messages(&path)
            .into_iter()
            .filter(|(topic, _, _)| topic == "bumpstop/truth/parts")
            .map(|(_, t, bytes)| {
                let m: StringMessage = decode(&bytes).unwrap();
                (t, serde_json::from_str(&m.data).unwrap())
            })
            .collect()
    };
    let base = "speed_kmh = 20.0\nduration_s = 3.0\n[camera]\nmode = \"projected\"\n";
    // The RR tire loses 40 % between 1 s and 2 s: healthy at the start, a message per 10 ms
    // hold while it changes, then nothing more.
    let onset = scenario_file(
        &dir,
        "onset.toml",
        &format!(
            "{base}[[faults]]\ncomponent = \"tire\"\ncorner = \"RR\"\nratio = 0.6\nstart_s = 1.0\nramp_s = 1.0\n"
        ),
    );
    let truth = parts(&onset);
    let tire_rr = |v: &serde_json::Value| v["tire"][3].as_f64().unwrap();
    assert_eq!(truth[0].0, 0);
    assert_eq!(tire_rr(&truth[0].1), 1.0);
    assert_eq!(
        truth[0].1["spring"],
        serde_json::json!([1.0, 1.0, 1.0, 1.0])
    );
    let (last_ns, last) = truth.last().unwrap();
    assert!((tire_rr(last) - 0.6).abs() < 1e-12, "{last}");
    assert!(
        (*last_ns as f64 * 1e-9 - 2.0).abs() < 0.011,
        "ends at {last_ns} ns"
    );
    assert!(
        (95..=102).contains(&truth.len()),
        "{} messages",
        truth.len()
    );
    for w in truth.windows(2) {
        assert!(
            tire_rr(&w[1].1) < tire_rr(&w[0].1),
            "{} then {}",
            w[0].1,
            w[1].1
        );
        assert_eq!(w[1].1["stamp_ns"].as_u64(), Some(w[1].0));
    }
    // A car without faults publishes no parts.
    let healthy = scenario_file(&dir, "healthy.toml", base);
    assert!(parts(&healthy).is_empty());
}
