//! Real sensors end to end: `bumpstop imu` reading a pseudo-terminal pair as it would a USB
//! serial adapter, publishing on the bus, with `record` as the sink that shows what came out.

mod support;

use std::io::{BufRead, BufReader, Write};
use std::process::Child;
use std::sync::mpsc;
use std::time::Duration;

use support::*;

use bumpstop_sensors::real::wit;
use bumpstop_transport::messages::{Imu, Time, TwistStamped, decode};

/// Waits until the child's stderr says `what`, then keeps draining it (so it never blocks);
/// returns the lines read so far.
fn wait_for_stderr(child: &mut Child, what: &str, limit: Duration) -> Vec<String> {
    let stderr = child.stderr.take().expect("stderr is piped");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let mut seen = Vec::new();
    while let Ok(line) = rx.recv_timeout(limit) {
        let done = line.contains(what);
        seen.push(line);
        if done {
            return seen;
        }
    }
    panic!("no {what:?} on stderr within {limit:?}: {seen:?}");
}

/// A pseudo-terminal pair: the master end the test writes as the device, and the slave's
/// path the source opens (the slave end itself is closed here: the source takes its lock).
/// The master is reopened close-on-exec: a child holding it would keep the line up for ever.
fn serial_line() -> (std::fs::File, String) {
    use std::os::fd::{FromRawFd, IntoRawFd, OwnedFd};
    let (master, slave) = serialport::TTYPort::pair().expect("a pseudo-terminal pair");
    let name = serialport::SerialPort::name(&slave).expect("the slave has a path");
    drop(slave);
    // SAFETY: the descriptor was just released by its only owner.
    let inheritable = unsafe { OwnedFd::from_raw_fd(master.into_raw_fd()) };
    let master = inheritable.try_clone().expect("a close-on-exec duplicate");
    drop(inheritable);
    (std::fs::File::from(master), name)
}

/// Words of cycle `k`, every one different, covering both signs and most of the range.
fn words(k: i32) -> [[i16; 4]; 3] {
    let w = |a: i32| ((a * 7919) % 60000 - 30000) as i16;
    [
        [w(k), w(k + 1), w(k + 2), 2500],
        [w(3 * k), w(3 * k + 5), w(3 * k + 11), 330],
        [w(5 * k) / 4, w(5 * k + 3) / 8, w(5 * k + 9), 0],
    ]
}

/// A serial line with `bumpstop imu --protocol PROTOCOL` reading it and `record` keeping what
/// it publishes: the device end, the two processes and the recording's path.
struct SerialRun {
    device: std::fs::File,
    imu: Child,
    recorder: Child,
    output: std::path::PathBuf,
}

fn serial_run(name: &str, protocol: &str) -> SerialRun {
    let output = scratch(name).join("imu.mcap");
    let e = endpoint();
    let recorder = record(&output, &e);
    let (device, path) = serial_line();
    let mut imu = spawn(&[
        "imu",
        "--serial",
        &path,
        "--protocol",
        protocol,
        "--listen",
        &e,
        "--wait-for-sinks",
        "1",
        "--json",
    ]);
    wait_for_stderr(&mut imu, "imu: reading", Duration::from_secs(60));
    SerialRun {
        device,
        imu,
        recorder,
        output,
    }
}

#[test]
fn a_wit_unit_on_a_serial_line_is_published_exactly_as_encoded() {
    let SerialRun {
        mut device,
        imu,
        recorder,
        output,
    } = serial_run("serial-wit", "wit");

    // 400 cycles of acceleration, angular rate and angle. Every 7th cycle has one frame's
    // checksum broken (in turn acceleration, rate, angle); every 11th is followed by garbage,
    // every 13th by half a frame; the bytes go out in pieces that split frames.
    let mut stream = Vec::new();
    let mut expected = Vec::new();
    let mut broken = 0;
    for k in 0..400 {
        let ws = words(k);
        let mut frames = [
            wit::encode(wit::TYPE_ACCELERATION, ws[0]),
            wit::encode(wit::TYPE_ANGULAR_RATE, ws[1]),
            wit::encode(wit::TYPE_ANGLE, ws[2]),
        ];
        let damaged = (k % 7 == 3).then_some((k / 7 % 3) as usize);
        if let Some(f) = damaged {
            frames[f][10] = frames[f][10].wrapping_add(1);
            broken += 1;
        }
        if damaged != Some(0) && damaged != Some(1) {
            expected.push((ws, damaged.is_none()));
        }
        stream.extend(frames.concat());
        if k % 11 == 5 {
            stream.extend([0x00, 0xFF, 0x55, 0x13, 0x37, 0x55, 0xAA, 0x01]);
        }
        if k % 13 == 8 {
            stream.extend(&wit::encode(wit::TYPE_ANGULAR_RATE, [1, 2, 3, 4])[..6]);
        }
    }
    let mut at = 0;
    for k in 0.. {
        if at >= stream.len() {
            break;
        }
        let n = [1, 5, 11, 17, 64, 3][k % 6].min(stream.len() - at);
        device.write_all(&stream[at..at + n]).unwrap();
        at += n;
        if k % 8 == 0 {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    device.flush().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    drop(device); // the device hangs up: the source ends its stream

    let report = json(&finish(imu, Duration::from_secs(60)));
    assert_eq!(report["ended"], "hang-up", "{report}");
    let r = &report["report"];
    assert_eq!(r["published"], expected.len(), "{report}");
    assert_eq!(r["frames"]["frames"], 3 * 400 - broken, "{report}");
    assert!(
        r["frames"]["bad_checksums"].as_u64().unwrap() >= broken as u64,
        "{report}"
    );
    let angle_broken = expected.iter().filter(|(_, intact)| !intact).count();
    assert_eq!(angle_broken, 19);
    assert_eq!(
        r["orientation"]["filter"], angle_broken,
        "cycles whose angle was broken"
    );
    let recorded = json(&finish(recorder, Duration::from_secs(60)));
    assert_eq!(recorded["lost"], 0, "{recorded}");

    let messages = messages(&output);
    let imus: Vec<Imu> = messages
        .iter()
        .filter(|(topic, _, _)| topic == "bumpstop/imu/data")
        .map(|(_, _, bytes)| decode(bytes).unwrap())
        .collect();
    assert_eq!(imus.len(), expected.len());
    let g = wit::STANDARD_GRAVITY_M_PER_S2;
    let scale = |w: i16, range: f64| f64::from(w) / 32768.0 * range;
    let mut last = 0;
    for (imu, (ws, angle_intact)) in imus.iter().zip(&expected) {
        let a = imu.linear_acceleration;
        let w = imu.angular_velocity;
        for (got, word) in [(a.x, ws[0][0]), (a.y, ws[0][1]), (a.z, ws[0][2])] {
            assert!(
                (got - scale(word, 16.0 * g)).abs() < 1e-9,
                "{got} vs {word}"
            );
        }
        let dps = 2000.0_f64.to_radians();
        for (got, word) in [(w.x, ws[1][0]), (w.y, ws[1][1]), (w.z, ws[1][2])] {
            assert!((got - scale(word, dps)).abs() < 1e-9, "{got} vs {word}");
        }
        if *angle_intact {
            let o = imu.orientation;
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                o.w, o.x, o.y, o.z,
            ));
            let (roll, pitch, yaw) = q.euler_angles();
            let deg = 180.0_f64.to_radians();
            let expect = [ws[2][0], ws[2][1], ws[2][2]].map(|w| scale(w, deg));
            let wrap = |d: f64| {
                (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
            };
            for (got, want) in [(roll, expect[0]), (pitch, expect[1]), (yaw, expect[2])] {
                assert!(wrap(got - want).abs() < 1e-9, "{got} vs {want}");
            }
        }
        let stamp = imu.header.stamp.nanoseconds();
        assert!(stamp > last, "stamps increase");
        last = stamp;
        assert!(imu.angular_velocity_covariance[0] > 0.0);
        assert!(imu.orientation_covariance[0] > 0.0);
    }
}

#[test]
fn csv_lines_on_a_serial_line_are_published_and_bad_ones_named() {
    let SerialRun {
        mut device,
        imu,
        recorder,
        output,
    } = serial_run("serial-csv", "csv");
    let mut text = String::from("ax,ay,az,gx,gy,gz\n");
    for k in 0..100 {
        text.push_str(&format!(
            "{},0.0,9.81,0.0,{},0.0\n",
            k as f64 * 0.01,
            -(k as f64) * 0.001
        ));
        if k == 50 {
            text.push_str("1,2,3\n0,0,9.81,0,0,x\n");
        }
        // The vehicle's speed from its CAN, after every tenth reading from the 60th.
        if k >= 60 && k % 10 == 9 {
            text.push_str(&format!("speed,{}\n", 5.0 + k as f64 * 0.01));
        }
    }
    device.write_all(text.as_bytes()).unwrap();
    std::thread::sleep(Duration::from_millis(500));
    drop(device);
    let report = json(&finish(imu, Duration::from_secs(60)));
    let r = &report["report"];
    assert_eq!(r["published"], 100, "{report}");
    assert_eq!(r["speeds_published"], 4, "{report}");
    assert_eq!(r["lines"]["speeds"], 4, "{report}");
    assert_eq!(r["lines"]["bad_lines"], 2, "{report}");
    assert!(
        r["lines"]["first_bad"][0]
            .as_str()
            .unwrap()
            .starts_with("line 53: 3 fields")
    );
    assert!(
        r["lines"]["first_bad"][1]
            .as_str()
            .unwrap()
            .starts_with("line 54: field 6")
    );
    json(&finish(recorder, Duration::from_secs(60)));
    let imus: Vec<Imu> = messages(&output)
        .iter()
        .filter(|(topic, _, _)| topic == "bumpstop/imu/data")
        .map(|(_, _, bytes)| decode(bytes).unwrap())
        .collect();
    assert_eq!(imus.len(), 100);
    for (k, imu) in imus.iter().enumerate() {
        assert!((imu.linear_acceleration.x - k as f64 * 0.01).abs() < 1e-12);
        assert!((imu.angular_velocity.y + k as f64 * 0.001).abs() < 1e-12);
    }
    let twists: Vec<TwistStamped> = messages(&output)
        .iter()
        .filter(|(topic, _, _)| topic == "bumpstop/vehicle/twist")
        .map(|(_, _, bytes)| decode(bytes).unwrap())
        .collect();
    let speeds: Vec<f64> = twists.iter().map(|t| t.twist.linear.x).collect();
    assert_eq!(speeds.len(), 4);
    for (v, k) in speeds.iter().zip([69.0, 79.0, 89.0, 99.0]) {
        assert!((v - (5.0 + k * 0.01)).abs() < 1e-12, "{speeds:?}");
    }
    assert!(twists.iter().all(|t| t.header.frame_id == "base_link"));
    // Stamped on the host clock as the readings are: after the reading before it in the
    // stream, before the one after it.
    let ns = |t: &Time| t.nanoseconds();
    for (t, k) in twists.iter().zip([69, 79, 89, 99]) {
        let stamp = ns(&t.header.stamp);
        assert!(stamp > ns(&imus[k].header.stamp), "speed after reading {k}");
        if k < 99 {
            assert!(
                stamp < ns(&imus[k + 1].header.stamp),
                "speed before reading {}",
                k + 1
            );
        }
    }
}

#[test]
fn a_missing_device_or_one_that_is_not_a_serial_port_is_named() {
    let o = bumpstop(&["imu", "--serial", "/nonexistent/ttyUSB7"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("--serial /nonexistent/ttyUSB7: no such device"),
        "{e}"
    );
    assert_eq!(e.trim().lines().count(), 1, "{e}");
    let e = endpoint();
    let o = bumpstop(&["imu", "--serial", "/dev/null", "--listen", &e]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("/dev/null: cannot open the serial port"), "{e}");
    let o = bumpstop(&["imu", "--serial", "/dev/null", "--protocol", "nmea"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("invalid value 'nmea'"));
    let o = bumpstop(&["imu", "--serial", "/dev/null", "--baud", "0"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("--baud: expected"));
}

/// The RMS difference of two `monitor --csv` files' `column`, mm, over frames both have.
fn rms_difference_mm(a: &std::path::Path, b: &std::path::Path, column: &str) -> f64 {
    let read = |p: &std::path::Path| -> Vec<Option<f64>> {
        let mut r = csv::Reader::from_path(p).unwrap();
        let k = r
            .headers()
            .unwrap()
            .iter()
            .position(|h| h == column)
            .unwrap();
        r.records()
            .map(|rec| rec.unwrap().get(k).and_then(|v| v.parse().ok()))
            .collect()
    };
    let (a, b) = (read(a), read(b));
    assert_eq!(a.len(), b.len(), "one row per frame in both");
    let d: Vec<f64> = a
        .iter()
        .zip(&b)
        .filter_map(|(x, y)| Some((x.as_ref()? - y.as_ref()?).powi(2)))
        .collect();
    // Wherever the direct run gives the displacement, the other does too (`vision` starts
    // once its level markers have settled: 30 frames of this 3 s drive give nothing).
    let given = a.iter().filter(|x| x.is_some()).count();
    assert!(
        given > a.len() * 3 / 4 && d.len() > given * 9 / 10,
        "{} of {} frames ({} given by the direct run)",
        d.len(),
        a.len(),
        given
    );
    (d.iter().sum::<f64>() / d.len() as f64).sqrt() * 1e3
}

/// Plays `video` through `camera --file` with `calibration` into a recording, beside the
/// IMU's; the monitor's CSV of both together.
fn through_the_camera(
    dir: &std::path::Path,
    video: &std::path::Path,
    calibration: &std::path::Path,
    imu: &std::path::Path,
    name: &str,
) -> std::path::PathBuf {
    let cam = dir.join(format!("{name}.mcap"));
    let e = endpoint();
    let recorder = record(&cam, &e);
    ok(&bumpstop(&[
        "camera",
        "--file",
        video.to_str().unwrap(),
        "--calibration",
        calibration.to_str().unwrap(),
        "--fast",
        "--listen",
        &e,
        "--wait-for-sinks",
        "1",
    ]));
    let r = json(&finish(recorder, Duration::from_secs(60)));
    assert_eq!(r["lost"], 0, "{r}");
    let csv = dir.join(format!("{name}.csv"));
    ok(&bumpstop(&[
        "monitor",
        "--input",
        cam.to_str().unwrap(),
        "--input",
        imu.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]));
    csv
}

#[test]
fn a_drive_played_through_the_camera_path_with_its_calibration_gives_the_direct_displacement() {
    use bumpstop_transport::calibration_file::StereoCalibration;
    use bumpstop_transport::messages::CameraInfo;
    let dir = scratch("camera-path");
    let path = |name: &str| dir.join(name);
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();

    // Calibration on the simulator's chessboard views, against the rig's own CameraInfo.
    ok(&bumpstop(&[
        "sim",
        "--scenario",
        "calibration",
        "--no-bus",
        "--record",
        &s(&path("chess.mcap")),
    ]));
    ok(&bumpstop(&[
        "export",
        "euroc",
        &s(&path("chess.mcap")),
        "-o",
        &s(&path("chess")),
    ]));
    let fit = json(&bumpstop(&[
        "calibrate",
        "--images",
        &s(&path("chess")),
        "--board",
        "9x6",
        "--square-mm",
        "50",
        "--zero-tangent-dist",
        "-o",
        &s(&path("calibrated")),
        "--json",
    ]));
    let infos: Vec<CameraInfo> = messages(&path("chess.mcap"))
        .iter()
        .filter(|(topic, _, _)| topic.ends_with("/camera_info"))
        .take(2)
        .map(|(_, _, bytes)| decode(bytes).unwrap())
        .collect();
    let (fx, baseline_m) = (infos[0].k[0], -infos[1].p[3] / infos[1].p[0]);
    assert_eq!(fit["views_used"], 40, "{fit}");
    assert!(fit["reprojection_rms_px"].as_f64().unwrap() < 0.3, "{fit}");
    for eye in 0..2 {
        let got = fit["intrinsics"][eye]["fx"].as_f64().unwrap();
        assert!((got / fx - 1.0).abs() < 0.005, "fx {got} against {fx}");
    }
    let got = fit["baseline_m"].as_f64().unwrap();
    assert!(
        (got / baseline_m - 1.0).abs() < 0.01,
        "baseline {got} against {baseline_m}"
    );
    let calibrated = StereoCalibration::load(&path("calibrated")).unwrap();
    assert!((calibrated.baseline_m() / baseline_m - 1.0).abs() < 0.01);

    // The bump drive: rendered into a video and a recording; its IMU and truth alone.
    ok(&bumpstop(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        "3",
        "--no-bus",
        "--video",
        &s(&path("drive.mkv")),
        "--record",
        &s(&path("direct.mcap")),
    ]));
    ok(&bumpstop(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        "3",
        "--no-images",
        "--no-bus",
        "--record",
        &s(&path("imu.mcap")),
    ]));
    ok(&bumpstop(&[
        "monitor",
        "--input",
        &s(&path("direct.mcap")),
        "--csv",
        &s(&path("direct.csv")),
    ]));

    // With the rig's own calibration in YAML the camera path changes nothing that matters:
    // the video is lossless, the stamps are the simulator's.
    StereoCalibration {
        left: infos[0].clone(),
        right: infos[1].clone(),
    }
    .save(&path("truth"))
    .unwrap();
    let exact_path = through_the_camera(
        &dir,
        &path("drive.mkv"),
        &path("truth"),
        &path("imu.mcap"),
        "truth",
    );
    for column in ["exact_m", "vision_m"] {
        let d = rms_difference_mm(&path("direct.csv"), &exact_path, column);
        assert!(d < 0.5, "{column}: {d} mm RMS from the direct run");
    }
    // With `calibrate`'s: its principal point is a tenth of a pixel off, a tenth of a
    // milliradian of pitch between camera and IMU, which the markers' ranges turn into mm.
    // `vision` estimates that mount (the ideal IMU states its tilt to 1e-5 rad); `exact` takes
    // the camera as calibrated.
    let calibrated_path = through_the_camera(
        &dir,
        &path("drive.mkv"),
        &path("calibrated"),
        &path("imu.mcap"),
        "calibrated",
    );
    for (column, bound_mm) in [("exact_m", 3.0), ("vision_m", 0.5)] {
        let d = rms_difference_mm(&path("direct.csv"), &calibrated_path, column);
        eprintln!("{column} through calibrate's calibration: {d:.2} mm RMS from the direct run");
        assert!(d < bound_mm, "{column}: {d} mm RMS from the direct run");
    }
    let report = json(&bumpstop(&[
        "monitor",
        "--input",
        &s(&path("calibrated.mcap")),
        "--input",
        &s(&path("imu.mcap")),
        "--json",
    ]));
    let mount = &report["camera_mount"];
    for angle in ["pitch_mrad", "roll_mrad"] {
        let a = mount[angle].as_f64().unwrap();
        assert!(a.abs() < 1.0, "{angle}: {mount}");
    }
}

#[test]
fn a_camera_or_calibration_that_does_not_fit_is_named() {
    use bumpstop_transport::calibration_file::StereoCalibration;
    let dir = scratch("camera-bad");
    let s = |p: std::path::PathBuf| p.to_str().unwrap().to_string();
    let video = s(dir.join("short.mkv"));
    let recording = s(dir.join("short.mcap"));
    ok(&bumpstop(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        "0.05",
        "--no-bus",
        "--video",
        &video,
        "--record",
        &recording,
    ]));
    // A calibration for smaller eyes than the video's.
    let info = |tx: f64| bumpstop_transport::messages::CameraInfo {
        header: Default::default(),
        height: 240,
        width: 320,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [700.0, 0.0, 160.0, 0.0, 700.0, 120.0, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            700.0, 0.0, 160.0, tx, 0.0, 700.0, 120.0, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        binning_x: 0,
        binning_y: 0,
        roi: Default::default(),
    };
    let small = dir.join("small");
    StereoCalibration {
        left: info(0.0),
        right: info(-91.0),
    }
    .save(&small)
    .unwrap();
    let e = endpoint();
    for (args, expected) in [
        (
            vec![
                "--file",
                video.as_str(),
                "--calibration",
                small.to_str().unwrap(),
            ],
            "frame 1280x480 does not fit the side-by-side layout with the calibration's 320x240 eyes",
        ),
        (
            vec![
                "--file",
                "/nonexistent/drive.mkv",
                "--calibration",
                small.to_str().unwrap(),
            ],
            "/nonexistent/drive.mkv: cannot open: no such file",
        ),
        (
            vec![
                "--device",
                "/dev/video97",
                "--calibration",
                small.to_str().unwrap(),
            ],
            "/dev/video97: cannot open: no such device",
        ),
        (
            vec![
                "--file",
                video.as_str(),
                "--calibration",
                "/nonexistent/calibration",
            ],
            "--calibration: /nonexistent/calibration/left.yaml: cannot read",
        ),
    ] {
        let mut all = vec!["camera", "--listen", e.as_str()];
        all.extend(args);
        let o = bumpstop(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{all:?}: {err}");
        assert!(err.contains(expected), "{all:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    }
    let o = bumpstop(&[
        "monitor",
        "--input",
        &video,
        "--calibration",
        "/nonexistent/cal",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--calibration: /nonexistent/cal/left.yaml: cannot read"),
        "{err}"
    );
    // The monitor given a calibration that is not this camera's says so at the first frame,
    // and writes nothing.
    let csv = s(dir.join("misfit.csv"));
    let o = bumpstop(&[
        "monitor",
        "--input",
        &recording,
        "--calibration",
        small.to_str().unwrap(),
        "--csv",
        &csv,
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&format!("--calibration {}", small.display()))
            && err.contains("image 640x480 does not match the calibration's 320x240"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(!std::path::Path::new(&csv).exists());
    // `sim --video` refuses what it cannot write, and leaves nothing behind.
    let o = bumpstop(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        "0.05",
        "--no-bus",
        "--video",
        &s(dir.join("drive.webm")),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("expected a .mkv"));
    let o = bumpstop(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        "0.05",
        "--no-bus",
        "--camera",
        "projected",
        "--video",
        &s(dir.join("p.mkv")),
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("needs rendered images"));
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("partial") || n == "p.mkv" || n == "drive.webm")
        .collect();
    assert!(left.is_empty(), "{left:?}");
}
