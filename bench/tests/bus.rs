//! The bus end to end: separate `bumpstop` processes (sim, record, replay) talking over Zenoh on
//! loopback, each test on its own port, and the recordings they write compared byte for byte.

mod support;

use std::process::Command;
use std::time::{Duration, Instant};

use support::*;

use bumpstop_transport::bus::{Bus, BusConfig, Role};
use bumpstop_transport::messages::{Encoded, Header, Image, Imu, RosMessage, Time};
use bumpstop_transport::topics::Topics;

#[test]
fn sim_to_record_to_replay_to_record_is_identical() {
    let dir = scratch("round-trip");
    let (first, second, direct) = (
        dir.join("first.mcap"),
        dir.join("second.mcap"),
        dir.join("direct.mcap"),
    );
    let e1 = endpoint();
    let recorder = record(&first, &e1);
    let sim = ok(&bumpstop(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        "0.5",
        "--listen",
        &e1,
        "--wait-for-subscribers",
        "30",
        "--record",
        direct.to_str().unwrap(),
    ]));
    assert!(sim.contains("published 924 messages on 8 keys"), "{sim}");
    let r1 = json(&finish(recorder, Duration::from_secs(60)));
    assert_eq!(r1["stopped_by"], "end of stream");
    for field in ["lost", "dropped", "gaps", "reordered"] {
        assert_eq!(r1[field], 0, "{field}: {r1}");
    }
    assert_eq!(
        r1["messages"], 924,
        "46 pairs × 4 + 200 IMU + 450 poses + 45 wheels and 45 twists (each frame after the first)"
    );

    let e2 = endpoint();
    let recorder = record(&second, &e2);
    let replay = ok(&bumpstop(&[
        "replay",
        first.to_str().unwrap(),
        "--fast",
        "--listen",
        &e2,
        "--wait-for-subscribers",
        "30",
    ]));
    assert!(replay.contains("replayed"), "{replay}");
    let r2 = json(&finish(recorder, Duration::from_secs(60)));
    assert_eq!(
        (r2["lost"].as_u64(), r2["messages"].as_u64()),
        (Some(0), Some(924)),
        "{r2}"
    );

    // Same keys, stamps and bytes — images, camera info, IMU and truth — in every recording.
    let (a, b, d) = (messages(&first), messages(&second), messages(&direct));
    assert_eq!(a.len(), 924);
    let (pa, pb, pd) = (per_topic(&a), per_topic(&b), per_topic(&d));
    assert_eq!(pa, pb, "replayed and recorded again");
    assert_eq!(pa, pd, "through the bus vs written by the sim itself");
    let imu = &pa["bumpstop/imu/data"];
    assert!(imu.windows(2).all(|w| w[1].0 - w[0].0 == 2_500_000));
    let images = &pa["bumpstop/camera/left/image_raw"];
    assert_eq!(images.len(), 46);
    assert!(images[0].1.len() > 640 * 480 * 3);

    // Foxglove's own reader and ROS 2 decoder read the recording with our schemas: every
    // message, the fields as we wrote them.
    let f = foxglove(&second);
    for (topic, messages) in &pa {
        assert_eq!(f[topic]["count"], messages.len(), "{topic}: {f}");
    }
    let image = &f["bumpstop/camera/left/image_raw"];
    assert_eq!(image["schema"], "sensor_msgs/msg/Image");
    let first = &image["first"];
    assert_eq!(
        (
            &first["width"],
            &first["height"],
            &first["encoding"],
            &first["data_len"]
        ),
        (
            &serde_json::json!(640),
            &serde_json::json!(480),
            &serde_json::json!("rgb8"),
            &serde_json::json!(921600)
        )
    );
    let ours: Image = bumpstop_transport::messages::decode(images[0].1).unwrap();
    let sum: u64 = ours.data[..1000].iter().map(|&b| b as u64).sum();
    assert_eq!(first["data_sum"], sum);
    let info = &f["bumpstop/camera/right/camera_info"]["first"];
    assert!(info["p"][3].as_f64().unwrap() < -180.0, "{info}");
    assert_eq!(info["distortion_model"], "plumb_bob");
    let imu = &f["bumpstop/imu/data"]["first"];
    assert_eq!(
        (&imu["stamp_ns"], &imu["frame_id"]),
        (&serde_json::json!(0), &serde_json::json!("imu"))
    );
    assert!((imu["az"].as_f64().unwrap() - 9.81).abs() < 0.5, "{imu}");
    let wheels = &f["bumpstop/truth/wheels"];
    assert_eq!(wheels["schema"], "std_msgs/msg/String");
    assert_eq!(
        wheels["first"]["data"]["wheel_z_m"]
            .as_array()
            .map(Vec::len),
        Some(4)
    );
    let twist = &f["bumpstop/vehicle/twist"];
    assert_eq!(twist["schema"], "geometry_msgs/msg/TwistStamped");
    assert_eq!(twist["first"]["frame_id"], "base_link");
    assert!(
        (twist["first"]["vx"].as_f64().unwrap() - 20.0 / 3.6).abs() < 1e-3,
        "{twist}"
    );
    let pose = &f["bumpstop/truth/camera_pose"];
    assert_eq!(pose["schema"], "geometry_msgs/msg/PoseStamped");
    assert!(pose["first"]["z"].as_f64().unwrap() > 1.0);
}

#[test]
fn ten_seconds_of_stereo_and_imu_cross_the_bus_without_loss() {
    let v = json(&bumpstop(&[
        "bench",
        "bus",
        "--seconds",
        "10",
        "--burst-pairs",
        "50",
        "--json",
    ]));
    let f = &v["figures"][0];
    // 900 stereo pairs with their camera info, 4000 IMU samples.
    assert_eq!(f["published"], 7600, "{f}");
    assert_eq!(f["received"], 7600, "{f}");
    for field in ["lost", "gaps", "reordered"] {
        assert_eq!(f[field], 0, "{field}: {f}");
    }
    assert!(f["image_latency_ms"]["median"].as_f64().unwrap() > 0.0);
    assert!(f["burst_pairs_per_s"].as_f64().unwrap() > 0.0);
}

fn imu(t: f64) -> Imu {
    Imu::level(Header {
        stamp: Time::from_seconds(t),
        frame_id: "imu".into(),
    })
}

#[test]
fn record_drops_wrong_types_and_inconsistent_images_and_keeps_the_rest() {
    let dir = scratch("bad-input");
    let path = dir.join("run.mcap");
    let e = endpoint();
    let recorder = record(&path, &e);
    let topics = Topics::new("bumpstop");
    let bus = Bus::open(
        &BusConfig {
            listen: vec![e.clone()],
            ..Default::default()
        },
        Role::Source,
    )
    .unwrap();
    let mut outlet = bus.outlet(&topics, "test", true).unwrap();
    let left = topics.image(bumpstop_models::Eye::Left);
    outlet.declare(&topics.imu(), Imu::TYPE).unwrap();
    outlet
        .wait_for_subscribers(Duration::from_secs(30))
        .unwrap();
    let good = Encoded::new(topics.imu(), Time::from_seconds(0.1), &imu(0.1));
    outlet.publish(good.clone()).unwrap();
    // One publisher per key and type: the outlet refuses another type on a declared key.
    assert!(
        outlet
            .publish_bytes(&topics.imu(), Image::TYPE, good.bytes.clone())
            .is_err()
    );
    // An IMU message on the image key, saying so (a second outlet on the same session, so
    // that its messages stay in order with the first one's).
    let mut wrong = bus.outlet(&topics, "wrong", true).unwrap();
    wrong
        .publish_bytes(&left, Imu::TYPE, good.bytes.clone())
        .unwrap();
    // An image whose data disagrees with its header, and bytes that are no message at all.
    let short = Image {
        header: Header {
            stamp: Time::from_seconds(0.1),
            frame_id: "camera_left".into(),
        },
        height: 480,
        width: 640,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: 1920,
        data: vec![0; 1920 * 479],
    };
    outlet
        .publish(Encoded::new(left.clone(), short.header.stamp, &short))
        .unwrap();
    outlet
        .publish_bytes(&topics.imu(), Imu::TYPE, vec![0, 1, 0, 0, 7])
        .unwrap();
    // A NaN is a well-formed message: the recorder keeps it (the monitor flags it).
    let mut nan = imu(0.2);
    nan.linear_acceleration.z = f64::NAN;
    outlet
        .publish(Encoded::new(topics.imu(), Time::from_seconds(0.2), &nan))
        .unwrap();
    outlet.finish().unwrap();
    wrong.finish().unwrap();
    let o = finish(recorder, Duration::from_secs(60));
    let v = json(&o);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("carries sensor_msgs/msg/Image, got a message of type sensor_msgs/msg/Imu"),
        "{stderr}"
    );
    assert!(
        stderr.contains("image data has 919680 bytes, header says 921600"),
        "{stderr}"
    );
    assert!(stderr.contains("cannot decode"), "{stderr}");
    assert_eq!(
        v["keys"]["bumpstop/camera/left/image_raw"]["dropped"], 2,
        "{v}"
    );
    assert_eq!(v["keys"]["bumpstop/imu/data"]["dropped"], 1, "{v}");
    assert_eq!(v["keys"]["bumpstop/imu/data"]["received"], 2, "{v}");
    assert_eq!(v["lost"], 0, "dropped messages arrived: none lost");
    let kept = messages(&path);
    assert_eq!(kept.len(), 2);
    assert!(
        kept.iter()
            .all(|(topic, _, _)| topic == "bumpstop/imu/data")
    );
    assert_eq!(kept[0].2, good.bytes);
}

#[test]
fn replay_refuses_missing_and_corrupt_recordings_and_still_ends_the_stream() {
    // 10 s without images: two chunks of the recorder's 1 MiB. Cut in half, the first chunk is
    // whole and replayed; the cut one is refused before any of its messages goes out.
    let dir = scratch("corrupt");
    let path = dir.join("run.mcap");
    bump_recording(&path, "10", &["--compression", "none"]);
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = endpoint();
    let out = dir.join("out.mcap");
    let recorder = record(&out, &e);
    let o = bumpstop(&[
        "replay",
        cut.to_str().unwrap(),
        "--fast",
        "--listen",
        &e,
        "--wait-for-subscribers",
        "30",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("cut.mcap: not a readable MCAP file after"),
        "{err}"
    );
    let v = json(&finish(recorder, Duration::from_secs(60)));
    assert_eq!(
        v["stopped_by"], "end of stream",
        "the recorder is not left hanging"
    );
    assert_eq!(v["lost"], 0);
    assert!(v["messages"].as_u64().unwrap() > 100);

    let o = bumpstop(&["replay", dir.join("absent.mcap").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("absent.mcap: cannot read"));
}

#[test]
fn record_finishes_its_file_on_ctrl_c_and_refuses_an_unwritable_path() {
    let dir = scratch("interrupt");
    let path = dir.join("run.mcap");
    let e = endpoint();
    let recorder = record_sources(&path, ["--connect", &e], "0");
    ok(&bumpstop(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        "0.3",
        "--no-images",
        "--listen",
        &e,
        "--wait-for-subscribers",
        "30",
    ]));
    std::thread::sleep(Duration::from_millis(300));
    let status = Command::new("kill")
        .args(["-INT", &recorder.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let v = json(&finish(recorder, Duration::from_secs(30)));
    assert_eq!(v["stopped_by"], "interrupt");
    // 0.3 s: 120 IMU samples, 270 poses, 27 wheels and 27 twists, all in a finished file.
    assert_eq!(v["messages"], 444, "{v}");
    assert_eq!(messages(&path).len(), 444);
    assert!(!dir.join("run.mcap.partial").exists());

    let o = bumpstop(&["record", "-o", "/nonexistent/dir/run.mcap"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/dir/run.mcap"));
}

#[test]
fn realtime_pacing_follows_the_wall_clock() {
    let e = endpoint();
    let start = Instant::now();
    let out = ok(&bumpstop(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        "1",
        "--no-images",
        "--pacing",
        "realtime",
        "--rate",
        "2",
        "--listen",
        &e,
    ]));
    assert!(
        start.elapsed() >= Duration::from_millis(490),
        "1 s of sensor time at 2x takes half a second"
    );
    assert!(out.contains("pacing realtime"), "{out}");
}

#[test]
fn the_monitor_on_the_live_bus_publishes_its_displacement() {
    let dir = scratch("monitor");
    let path = dir.join("run.mcap");
    let (e, e_recorder) = (endpoint(), endpoint());
    // Two sources end their streams: the sim and the monitor. The recorder listens and the sim
    // connects to it as its session opens: the monitor's subscriptions alone satisfy the sim's
    // wait, so a recorder that had to find the sim itself could miss the first frames.
    let recorder = record_sources(&path, ["--listen", &e_recorder], "2");
    let monitor = spawn(&["monitor", "--connect", &e, "--json"]);
    std::thread::sleep(Duration::from_millis(500));
    ok(&bumpstop(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        "1.0",
        "--listen",
        &e,
        "--connect",
        &e_recorder,
        "--wait-for-subscribers",
        "30",
    ]));
    let report = json(&finish(monitor, Duration::from_secs(60)));
    assert!(report["samples"].as_u64().unwrap() > 60, "{report}");
    assert_eq!(report["counts"]["refused"], 0, "{report}");
    // Still on level road: every method's displacement is small.
    assert!(
        report["exact"]["rms_error_mm"].as_f64().unwrap() < 5.0,
        "{report}"
    );
    let r = json(&finish(recorder, Duration::from_secs(60)));
    assert_eq!(r["lost"], 0, "{r}");
    let all = messages(&path);
    let got = per_topic(&all);
    let exact = got
        .get("bumpstop/monitor/exact/displacement")
        .expect("the monitor's output on the bus");
    assert!(exact.len() > 30, "{} displacement messages", exact.len());
    let first: bumpstop_transport::messages::PointStamped =
        bumpstop_transport::messages::decode(exact[0].1).unwrap();
    assert!(first.point.z.abs() < 0.005, "{first:?}");
    // A quality record for every frame the monitor processed, flags included.
    let quality = got
        .get("bumpstop/monitor/quality")
        .expect("the monitor's quality on the bus");
    assert_eq!(quality.len() as u64, report["samples"].as_u64().unwrap());
    let q: bumpstop_transport::messages::StringMessage =
        bumpstop_transport::messages::decode(quality[0].1).unwrap();
    let q: serde_json::Value = serde_json::from_str(&q.data).unwrap();
    assert!(
        q["markers"].as_u64().is_some() && q["marker_lost"].is_boolean(),
        "{q}"
    );
}

#[test]
fn the_monitor_publishes_a_running_verdict_and_its_alarm_that_record_keeps() {
    // sim → bus → monitor --diagnose → bus → record: MuJoCo on a class-B road, the right rear
    // spring dropping to 60 % at 30 s, projected camera, consumer IMU, paced at 2× real time. A
    // 60 s window every 20 s of a 100 s drive: two verdicts while the window fills, then the
    // windows ending at 60, 80 and 100 s; the alarm goes out with the verdict that raises it.
    let dir = scratch("diagnosis");
    let scenario = dir.join("weak.toml");
    let onset_s = 30.0;
    std::fs::write(
        &scenario,
        format!(
            "speed_kmh = 20.0\nduration_s = 100.0\n[[faults]]\ncomponent = \"spring\"\n\
             corner = \"RR\"\nratio = 0.6\nstart_s = {onset_s}\n[road]\nclass = \"B\"\n\
             seed = 7\n[camera]\nmode = \"projected\"\n[imu]\nprofile = \"consumer\"\n\
             seed = 10007\n"
        ),
    )
    .unwrap();
    let path = dir.join("run.mcap");
    let (e_monitor, e_recorder) = (endpoint(), endpoint());
    let recorder = record_sources(&path, ["--listen", &e_recorder], "2");
    let monitor = spawn(&[
        "monitor",
        "--listen",
        &e_monitor,
        "--diagnose",
        "--speed-kmh",
        "20",
        "--window-s",
        "60",
        "--every-s",
        "20",
        "--json",
    ]);
    // Both sinks get the drive from its first message; real-time pacing gives the monitor's
    // worker the sensor time between verdicts to diagnose each window in.
    ok(&bumpstop(&[
        "sim",
        "--scenario",
        scenario.to_str().unwrap(),
        "--connect",
        &e_monitor,
        "--connect",
        &e_recorder,
        "--wait-for-sinks",
        "2",
        "--pacing",
        "realtime",
        "--rate",
        "2",
    ]));
    let report = json(&finish(monitor, Duration::from_secs(180)));
    let verdicts = report["diagnosis"].as_array().expect("the verdicts");
    let ends: Vec<f64> = verdicts
        .iter()
        .map(|v| v["window"]["end_s"].as_f64().unwrap())
        .collect();
    assert_eq!(ends.len(), 5, "{ends:?}");
    for (v, end) in verdicts.iter().zip([20.0, 40.0, 60.0, 80.0, 100.0]) {
        assert!(
            (v["window"]["end_s"].as_f64().unwrap() - end).abs() < 0.5,
            "{v}"
        );
        assert_eq!(v["windows_skipped"], 0, "{v}");
        if end < 60.0 {
            assert_eq!(v["verdict"], "unknown", "{v}");
            assert!(
                v["reason"].as_str().unwrap().starts_with("collecting"),
                "{v}"
            );
        }
    }
    // The last window holds only the changed car: the spring at its 60 %.
    let last = verdicts.last().unwrap();
    assert_eq!(last["verdict"], "fault", "{last}");
    assert_eq!(
        (last["component"].as_str(), last["corner"].as_str()),
        (Some("spring"), Some("RR"))
    );
    assert!(
        (last["ratio"].as_f64().unwrap() - 0.6).abs() < 0.05,
        "{last}"
    );
    // The alarm: null until the verdict that raises it, stamped with that window's end in
    // sensor time, after the onset, and carried by every verdict after it.
    let raised = verdicts
        .iter()
        .position(|v| !v["alarm"].is_null())
        .expect("an alarm");
    let alarm = &verdicts[raised]["alarm"];
    assert_eq!(
        (
            alarm["component"].as_str(),
            alarm["corner"].as_str(),
            alarm["direction"].as_str()
        ),
        (Some("spring"), Some("RR"), Some("loss")),
        "{alarm}"
    );
    let time_s = alarm["time_s"].as_f64().unwrap();
    assert!(
        (time_s - ends[raised]).abs() < 0.5,
        "{alarm} from the window ending {}",
        ends[raised]
    );
    assert!(time_s > onset_s, "{alarm}");
    assert!(verdicts[raised..].iter().all(|v| v["alarm"] == *alarm));
    let r = json(&finish(recorder, Duration::from_secs(60)));
    assert_eq!(r["keys"]["bumpstop/monitor/diagnosis"]["lost"], 0, "{r}");
    // The recording keeps every verdict as the monitor gave it, the alarm with them.
    let all = messages(&path);
    let kept: Vec<serde_json::Value> = per_topic(&all)
        .get("bumpstop/monitor/diagnosis")
        .expect("the verdicts recorded")
        .iter()
        .map(|(_, bytes)| {
            let m: bumpstop_transport::messages::StringMessage =
                bumpstop_transport::messages::decode(bytes).unwrap();
            serde_json::from_str(&m.data).unwrap()
        })
        .collect();
    assert_eq!(&kept, verdicts);
    // Nothing else under the namespace was refused: other sinks' acknowledgements are not data.
    assert_eq!(r["dropped"], 0, "{r}");
    // The same drive replayed from its recording gives the same verdicts and the same first
    // alarm (but for the worker's time on each, which is wall time).
    let replayed = json(&bumpstop(&[
        "monitor",
        "--input",
        path.to_str().unwrap(),
        "--diagnose",
        "--speed-kmh",
        "20",
        "--window-s",
        "60",
        "--every-s",
        "20",
        "--json",
    ]));
    let without_time = |v: &serde_json::Value| {
        let mut v = v.clone();
        v.as_object_mut().unwrap().remove("took_s");
        v
    };
    assert_eq!(&replayed["first_alarm"], alarm);
    assert_eq!(replayed["change_detector"]["false_alarms_per_hour"], 0.1);
    let replayed: Vec<serde_json::Value> = replayed["diagnosis"]
        .as_array()
        .expect("the replayed verdicts")
        .iter()
        .map(without_time)
        .collect();
    let live: Vec<serde_json::Value> = verdicts.iter().map(without_time).collect();
    assert_eq!(replayed, live);
}

#[test]
fn a_source_told_to_wait_for_sinks_that_never_come_fails_naming_them() {
    let e = endpoint();
    let o = bumpstop(&[
        "sim",
        "--scenario",
        "bump-5kmh",
        "--camera",
        "projected",
        "--duration-s",
        "0.1",
        "--listen",
        &e,
        "--wait-for-sinks",
        "1",
        "--wait-for-subscribers",
        "1",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("0 of the 1 bench sinks asked for alive after 1 s"),
        "{err}"
    );
    let o = bumpstop(&[
        "sim",
        "--scenario",
        "bump-5kmh",
        "--listen",
        &e,
        "--wait-for-sinks",
        "1",
        "--wait-for-subscribers",
        "0",
    ]);
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("nothing would be waited for"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn the_running_diagnosis_refuses_what_it_cannot_do() {
    for (args, expected) in [
        (
            vec![
                "monitor",
                "--diagnose",
                "--speed-kmh",
                "20",
                "--window-s",
                "5",
            ],
            "--window-s: expected at least 40 s",
        ),
        (
            vec!["monitor", "--diagnose", "--speed-kmh", "0"],
            "speed_kmh: expected a speed > 0",
        ),
        (
            vec![
                "monitor",
                "--diagnose",
                "--speed-kmh",
                "20",
                "--diagnose-from",
                "truth",
            ],
            "--diagnose-from truth",
        ),
        (
            vec![
                "monitor",
                "--diagnose",
                "--speed-kmh",
                "20",
                "--baseline",
                "/no/such.json",
            ],
            "/no/such.json",
        ),
        (vec!["monitor", "--speed-kmh", "20"], "--diagnose"),
    ] {
        let o = bumpstop(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_ne!(o.status.code(), Some(0), "{args:?}");
        assert!(err.contains(expected), "{args:?}: {err}");
    }
}
