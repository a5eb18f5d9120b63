//! The live view end to end: `sim` → Zenoh → `monitor --foxglove`, watched by a client written
//! from Foxglove's WebSocket protocol specification (`live_view::viewer`, not the SDK's), and a
//! second viewer that subscribes and then stops reading.

mod support;

use std::collections::BTreeMap;
use std::time::Duration;

use bumpstop_harness::live_view::channels;
use bumpstop_harness::live_view::viewer::{Client, Received};
use bumpstop_monitor::vision::markers::is_orange;
use prost::Message;
use support::*;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// Whether an orange pixel of `image` lies within `r` pixels of (u, v).
fn orange_near(image: &image::RgbImage, u: f64, v: f64, r: i64) -> bool {
    let (w, h) = (image.width() as i64, image.height() as i64);
    let (u, v) = (u.round() as i64, v.round() as i64);
    (-r..=r).any(|dy| {
        (-r..=r).any(|dx| {
            let (x, y) = (u + dx, v + dy);
            (0..w).contains(&x) && (0..h).contains(&y) && {
                let p = image.get_pixel(x as u32, y as u32).0;
                is_orange(p[0], p[1], p[2])
            }
        })
    })
}

#[test]
fn a_viewer_watches_a_sim_to_monitor_run_and_a_stalled_one_holds_nothing_up() {
    let dir = scratch("live-view");
    let csv = dir.join("monitor.csv");
    let e = endpoint();
    let port = free_port();
    let address = format!("127.0.0.1:{port}");
    let monitor = Reaped::spawn(&[
        "monitor",
        "--connect",
        &e,
        "--csv",
        csv.to_str().unwrap(),
        "--json",
        "--foxglove",
        &address,
    ]);
    let mut viewer = Client::connect(port, Duration::from_secs(30)).unwrap();
    let documented: Vec<&str> = channels::ALL.iter().map(|c| c.topic).collect();
    viewer.await_channels(Duration::from_secs(10), |c| {
        c.channels.len() >= documented.len()
    });
    let advertised: Vec<String> = viewer.channels.values().map(|c| c.topic.clone()).collect();
    for topic in &documented {
        assert!(
            advertised.iter().any(|t| t == topic),
            "{topic} is advertised: {advertised:?}"
        );
    }
    for c in viewer.channels.values() {
        let spec = channels::ALL.iter().find(|s| s.topic == c.topic).unwrap();
        assert_eq!(c.encoding, spec.encoding, "{}", c.topic);
        assert_eq!(c.schema_name, spec.schema, "{}", c.topic);
    }
    viewer.subscribe_all().unwrap();
    // A second viewer subscribes to everything and never reads again.
    let mut stalled = Client::connect(port, Duration::from_secs(5)).unwrap();
    stalled.await_channels(Duration::from_secs(5), |c| {
        c.channels.len() >= documented.len()
    });
    stalled.subscribe_all().unwrap();

    let sim = Reaped::spawn(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        "3.0",
        "--listen",
        &e,
        "--wait-for-sinks",
        "1",
    ]);
    let received: Vec<Received> = viewer.drain_all(Duration::from_secs(240));
    let sim = finish(sim.take(), Duration::from_secs(240));
    ok(&sim);
    let monitor = finish(monitor.take(), Duration::from_secs(60));
    let report = json(&monitor);
    drop(stalled);

    let mut by_topic: BTreeMap<&str, Vec<&Received>> = BTreeMap::new();
    for m in &received {
        by_topic.entry(m.topic.as_str()).or_default().push(m);
    }
    let count = |t: &str| by_topic.get(t).map_or(0, Vec::len);
    eprintln!(
        "{:?}",
        by_topic
            .iter()
            .map(|(t, v)| (*t, v.len()))
            .collect::<Vec<_>>()
    );

    // The eyes: JPEGs of the rendered size, about 10 pairs per second of the 3 s.
    let mut images = BTreeMap::new();
    for m in by_topic.get("/left/image").into_iter().flatten() {
        let msg = foxglove::messages::CompressedImage::decode(m.payload.as_slice())
            .expect("a CompressedImage");
        assert_eq!(msg.format, "jpeg");
        let rgb = image::load_from_memory(&msg.data)
            .expect("a JPEG")
            .to_rgb8();
        assert_eq!((rgb.width(), rgb.height()), (640, 480));
        images.insert(m.log_time_ns, rgb);
    }
    assert!(
        (20..=40).contains(&images.len()),
        "left frames: {}",
        images.len()
    );
    assert!(count("/right/image") >= 20, "right frames");
    assert!(count("/left/calibration") > 0 && count("/right/calibration") > 0);

    // The markers: on frames shown, each circle lies on an orange tip of that frame's image.
    let (mut on, mut circles) = (0, 0);
    for m in by_topic.get("/left/annotations").into_iter().flatten() {
        let a = foxglove::messages::ImageAnnotations::decode(m.payload.as_slice())
            .expect("ImageAnnotations");
        let Some(image) = images.get(&m.log_time_ns) else {
            continue;
        };
        for c in &a.circles {
            let p = c.position.as_ref().expect("a position");
            circles += 1;
            on += orange_near(image, p.x, p.y, 2) as usize;
        }
    }
    assert!(circles >= 100, "circles on shown frames: {circles}");
    // Each track's id with the methods measuring by it: exact and vision hold several, paper
    // one main marker.
    let labels: Vec<String> = by_topic
        .get("/left/annotations")
        .into_iter()
        .flatten()
        .flat_map(|m| {
            foxglove::messages::ImageAnnotations::decode(m.payload.as_slice())
                .unwrap()
                .texts
                .into_iter()
                .map(|t| t.text)
        })
        .collect();
    for (method, letter) in [("exact", 'e'), ("vision", 'v'), ("paper", 'p')] {
        assert!(
            labels.iter().any(|l| l
                .split_once(' ')
                .is_some_and(|(id, m)| id.parse::<u64>().is_ok() && m.contains(letter))),
            "a track {method} measures by is labelled: {labels:?}"
        );
    }
    assert!(
        on as f64 >= 0.95 * circles as f64,
        "{on} of {circles} circles on an orange tip"
    );

    // Each method's displacement: the monitor's own value at each stamp (its CSV, to 1 µm).
    let table = std::fs::read_to_string(&csv).expect("the monitor's CSV");
    let mut rows = table.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (t_col, exact_col) = (col("time"), col("exact_m"));
    let expected: BTreeMap<u64, f64> = rows
        .filter_map(|r| {
            let f: Vec<&str> = r.split(',').collect();
            let t: f64 = f[t_col].parse().ok()?;
            Some(((t * 1e6).round() as u64, f[exact_col].parse().ok()?))
        })
        .collect();
    let shown = by_topic
        .get("/displacement/exact")
        .map_or(&[][..], Vec::as_slice);
    assert!(
        shown.len() as f64 >= 0.99 * expected.len() as f64 && shown.len() > 200,
        "{} exact values shown of {}",
        shown.len(),
        expected.len()
    );
    for m in shown {
        let v: serde_json::Value = serde_json::from_slice(&m.payload).expect("JSON");
        let stamp = v["stamp_ns"].as_u64().unwrap();
        assert_eq!(stamp, m.log_time_ns);
        let want = expected[&((stamp as f64 * 1e-3).round() as u64)];
        let got = v["z_mm"].as_f64().unwrap() * 1e-3;
        assert!(
            (got - want).abs() <= 1e-6,
            "at {stamp}: {got} against {want}"
        );
    }
    assert!(count("/displacement/vision") as f64 >= 0.8 * count("/displacement/exact") as f64);
    assert!(count("/displacement/paper") > 200);
    // The truth and the rig's frames at 100 Hz of sensor time, the calibrations once a second.
    assert!((250..=310).contains(&count("/displacement/truth")));
    assert!((2..=4).contains(&count("/left/calibration")));
    assert!(count("/imu") > 500);
    assert_eq!(count("/tf"), count("/displacement/truth"));
    // The scene: the car once a second of sensor time, its wheels where the truth has them.
    let updates: Vec<foxglove::messages::SceneUpdate> = by_topic
        .get("/scene")
        .expect("the scene")
        .iter()
        .map(|m| foxglove::messages::SceneUpdate::decode(m.payload.as_slice()).unwrap())
        .collect();
    assert!(
        updates
            .iter()
            .any(|u| u.entities.iter().any(|e| e.id == "car"))
    );
    let wheels: Vec<_> = updates
        .iter()
        .flat_map(|u| &u.entities)
        .filter(|e| e.id == "wheels")
        .collect();
    assert!(
        (60..=100).contains(&wheels.len()),
        "wheels at 30 Hz: {}",
        wheels.len()
    );
    assert!(
        wheels
            .iter()
            .all(|e| e.cylinders.len() == 4 && e.frame_id == "world")
    );
    // The front hubs go over the bump: at 20 km/h it comes under them within the 3 s.
    let hub_z = |e: &foxglove::messages::SceneEntity| {
        e.cylinders[0]
            .pose
            .as_ref()
            .unwrap()
            .position
            .as_ref()
            .unwrap()
            .z
    };
    let (low, high) = wheels
        .iter()
        .map(|e| hub_z(e))
        .fold((f64::MAX, f64::MIN), |(a, b), z| (a.min(z), b.max(z)));
    assert!(
        high - low > 0.03,
        "the front left hub rose {} m",
        high - low
    );
    assert!(count("/view/stats") >= 2);
    // The monitor's own report: every pair decoupled, the view notwithstanding.
    assert!(
        report["counts"]["pairs"].as_u64().unwrap() >= 260,
        "{report}"
    );
    let stderr = String::from_utf8_lossy(&monitor.stderr);
    assert!(
        stderr.contains("foxglove: live view on ws://127.0.0.1:"),
        "{stderr}"
    );
    assert!(stderr.contains("frames sent"), "{stderr}");
}

#[test]
fn a_bad_or_taken_address_is_one_line_and_exit_1_before_anything_runs() {
    let dir = scratch("live-view-bad");
    let recording = dir.join("never.mcap");
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("a port");
    let taken = taken.local_addr().unwrap().to_string();
    let rec = recording.to_str().unwrap();
    for (args, says) in [
        (
            vec![
                "sim",
                "--scenario",
                "bump-10kmh",
                "--no-bus",
                "--record",
                rec,
                "--foxglove",
                &taken,
            ],
            "cannot listen there",
        ),
        (
            vec![
                "sim",
                "--scenario",
                "bump-10kmh",
                "--no-bus",
                "--record",
                rec,
                "--foxglove",
                "localhost",
            ],
            "expected HOST:PORT",
        ),
        (
            vec!["demo", "--foxglove", "127.0.0.1:http"],
            "expected HOST:PORT",
        ),
        (vec!["monitor", "--foxglove", &taken], "cannot listen there"),
        (
            vec!["replay", rec, "--foxglove", "10.0.0.300:1"],
            "expected HOST:PORT",
        ),
        (
            vec!["monitor", "--input", rec, "--foxglove", "127.0.0.1:0"],
            "the live view watches the live bus",
        ),
    ] {
        let o = bumpstop(&args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
        assert_eq!(
            stderr.trim().lines().count(),
            1,
            "{args:?}: one line: {stderr}"
        );
        assert!(!recording.exists(), "{args:?} wrote nothing");
        assert!(!dir.join("never.mcap.partial").exists(), "{args:?}");
    }
}

#[test]
fn replay_shows_a_recording_after_the_fact_at_its_rate() {
    let dir = scratch("live-view-replay");
    let path = dir.join("run.mcap");
    ok(&bumpstop(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        "1.0",
        "--no-bus",
        "--record",
        path.to_str().unwrap(),
    ]));
    let port = free_port();
    let address = format!("127.0.0.1:{port}");
    let replay = Reaped::spawn(&[
        "replay",
        path.to_str().unwrap(),
        "--rate",
        "0.5",
        "--wait-for-subscribers",
        "3",
        "--connect",
        &endpoint(),
        "--foxglove",
        &address,
    ]);
    let mut viewer = Client::connect(port, Duration::from_secs(30)).unwrap();
    let n = channels::ALL.len();
    viewer.await_channels(Duration::from_secs(10), |c| c.channels.len() >= n);
    viewer.subscribe_all().unwrap();
    let started = std::time::Instant::now();
    let received = viewer.drain_all(Duration::from_secs(120));
    let replay = finish(replay.take(), Duration::from_secs(60));
    ok(&replay);
    let count = |t: &str| received.iter().filter(|m| m.topic == t).count();
    // 1 s of sensor time at half speed: frames at 10 pairs per second of sensor time.
    assert!(
        started.elapsed() >= Duration::from_millis(1500),
        "paced at --rate"
    );
    assert!(
        (8..=12).contains(&count("/left/image")),
        "{}",
        count("/left/image")
    );
    assert!((8..=12).contains(&count("/right/image")));
    assert!(count("/displacement/truth") >= 90);
    assert!(count("/imu") >= 300);
    assert!(count("/scene") >= 1 && count("/tf") >= 90);
    let image = received.iter().find(|m| m.topic == "/left/image").unwrap();
    let msg = foxglove::messages::CompressedImage::decode(image.payload.as_slice()).unwrap();
    let rgb = image::load_from_memory(&msg.data).unwrap().to_rgb8();
    assert_eq!((rgb.width(), rgb.height()), (640, 480));
}
