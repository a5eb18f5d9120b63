//! ROS 2 graphs feeding the monitor: a recorded drive published the way zenoh-bridge-ros2dds
//! publishes (the bench's keys, bare samples) and the way rmw_zenoh does (domain, topic, DDS
//! type and hash in the key; its 33-byte attachment). The publishers are written here from the
//! formats' descriptions, not with the bench's bus code, and the monitor must give the same
//! displacement as from the recording directly.

mod support;

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use support::*;

use bumpstop_transport::bus::{Bus, BusConfig, Role};
use zenoh::Wait;
use zenoh::qos::CongestionControl;

const DOMAIN: &str = "3";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Style {
    /// zenoh-bridge-ros2dds: the topic as the key, the CDR bytes, nothing else.
    Bridge,
    /// rmw_zenoh: `<domain>/<topic>/<dds type>/<hash>`, with its attachment.
    RmwZenoh,
}

/// `sensor_msgs/msg/Imu` → `sensor_msgs::msg::dds_::Imu_`, as DDS names ROS 2 types.
fn dds(ros_type: &str) -> String {
    let parts: Vec<&str> = ros_type.split('/').collect();
    format!("{}::{}::dds_::{}_", parts[0], parts[1], parts[2])
}

/// Publishes every message of `recording` in file order as `style` does, then returns.
fn publish(session: &zenoh::Session, recording: &Path, style: Style) -> usize {
    let bytes = std::fs::read(recording).unwrap();
    let mut publishers = HashMap::new();
    let mut sequences: HashMap<String, i64> = HashMap::new();
    let gid: [u8; 16] = std::array::from_fn(|k| 0xA0 + k as u8);
    let mut count = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.clone();
        let schema = m.channel.schema.as_ref().unwrap().name.clone();
        let key = match style {
            Style::Bridge => topic.clone(),
            Style::RmwZenoh => format!(
                "{DOMAIN}/{topic}/{}/RIHS01_{}",
                dds(&schema),
                "5a".repeat(32)
            ),
        };
        let publisher = publishers.entry(key.clone()).or_insert_with(|| {
            session
                .declare_publisher(key.clone())
                .congestion_control(CongestionControl::Block)
                .wait()
                .unwrap()
        });
        let put = publisher.put(m.data.into_owned());
        match style {
            Style::Bridge => put.wait().unwrap(),
            Style::RmwZenoh => {
                let sequence = sequences.entry(key).or_insert(0);
                *sequence += 1;
                let now = bumpstop_transport::bus::wall_ns() as i64;
                let mut attachment = Vec::with_capacity(33);
                attachment.extend(sequence.to_le_bytes());
                attachment.extend(now.to_le_bytes());
                attachment.push(16);
                attachment.extend(gid);
                put.attachment(attachment).wait().unwrap();
            }
        }
        count += 1;
    }
    count
}

/// Waits until `n` bench sinks say they are alive on the bus.
fn wait_for_sinks(session: &zenoh::Session, n: usize) {
    let start = Instant::now();
    loop {
        let replies = session
            .liveliness()
            .get("bumpstop/bench/sink/*")
            .timeout(Duration::from_secs(1))
            .wait()
            .unwrap();
        let alive = std::iter::from_fn(|| replies.recv().ok()).count();
        if alive >= n {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "{alive} of {n} sinks came"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn interrupt(pid: u32) {
    let status = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

fn close(a: &serde_json::Value, b: &serde_json::Value, what: &str) {
    let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
    assert!((a - b).abs() < 0.01, "{what}: {a} against {b} mm");
}

#[test]
fn a_bridge_and_rmw_zenoh_feed_the_monitor_the_same_drive_as_the_bench_keys() {
    let dir = scratch("ros2");
    let drive = dir.join("drive.mcap");
    ok(&bumpstop(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        "3",
        "--camera",
        "projected",
        "--no-bus",
        "--record",
        drive.to_str().unwrap(),
    ]));
    let direct = json(&bumpstop(&[
        "monitor",
        "--input",
        drive.to_str().unwrap(),
        "--json",
    ]));
    assert!(direct["samples"].as_u64().unwrap() > 200, "{direct}");
    // The drive crosses the bump: a displacement worth comparing.
    assert!(
        direct["exact"]["peak_mm"].as_f64().unwrap() > 20.0,
        "{direct}"
    );

    for style in [Style::Bridge, Style::RmwZenoh] {
        let e = endpoint();
        let mut monitor_args = vec!["monitor", "--connect", &e, "--json"];
        let mut record_args = vec![
            "record",
            "-o",
            "",
            "--connect",
            &e,
            "--sources",
            "0",
            "--json",
        ];
        let recorded = dir.join(format!("{style:?}.mcap"));
        record_args[2] = recorded.to_str().unwrap();
        if style == Style::RmwZenoh {
            monitor_args.extend(["--ros-domain", DOMAIN]);
            record_args.extend(["--ros-domain", DOMAIN]);
        }
        let monitor = spawn(&monitor_args);
        let recorder = spawn(&record_args);
        let bus = Bus::open(
            &BusConfig {
                listen: vec![e.clone()],
                ..Default::default()
            },
            Role::Source,
        )
        .unwrap();
        let session = bus.session().clone();
        wait_for_sinks(&session, 2);
        let quality = session
            .declare_subscriber("bumpstop/monitor/quality")
            .wait()
            .unwrap();
        let sent = publish(&session, &drive, style);
        // No end of stream comes from a ROS graph: wait for the monitor to go quiet, then
        // stop the sinks as a user would.
        let mut frames = 0;
        let mut quiet_since = Instant::now();
        while quiet_since.elapsed() < Duration::from_secs(2) {
            if quality
                .recv_timeout(Duration::from_millis(100))
                .unwrap()
                .is_some()
            {
                frames += 1;
                quiet_since = Instant::now();
            }
        }
        assert!(frames > 200, "{style:?}: {frames} frames processed");
        interrupt(monitor.id());
        interrupt(recorder.id());
        let report = json(&finish(monitor, Duration::from_secs(60)));
        let summary = json(&finish(recorder, Duration::from_secs(60)));
        drop(quality);
        bus.close().unwrap();

        assert_eq!(report["samples"], direct["samples"], "{style:?}: {report}");
        for method in ["exact", "vision"] {
            for figure in ["rms_error_mm", "peak_error_mm", "peak_mm"] {
                close(
                    &report[method][figure],
                    &direct[method][figure],
                    &format!("{style:?} {method} {figure}"),
                );
            }
        }
        let b = &report["bus"];
        assert_eq!(b["received"], sent, "{style:?}: {b}");
        assert_eq!(b["lost"], 0, "{style:?}: {b}");
        assert_eq!(report["counts"]["refused"], 0, "{style:?}: {report}");
        match style {
            Style::Bridge => assert_eq!(b["unsequenced"], sent, "{b}"),
            Style::RmwZenoh => {
                assert_eq!(b["unsequenced"], 0, "{b}");
                assert_eq!(
                    (b["gaps"].as_u64(), b["reordered"].as_u64()),
                    (Some(0), Some(0))
                );
                assert_eq!(b["latency_ms"]["delivery"]["count"], sent, "{b}");
            }
        }
        // `record` keeps the drive on the bench's keys, byte for byte (the bridge's keys are
        // the bench's already; rmw_zenoh's are read back to them).
        assert_eq!(summary["dropped"], 0, "{style:?}: {summary}");
        let original = per_topic_owned(&messages(&drive));
        let kept = per_topic_owned(&messages(&recorded));
        let kept_sensors: std::collections::BTreeMap<_, _> = kept
            .into_iter()
            .filter(|(topic, _)| !topic.starts_with("bumpstop/monitor/"))
            .collect();
        assert_eq!(
            kept_sensors.keys().collect::<Vec<_>>(),
            original.keys().collect::<Vec<_>>(),
            "{style:?}"
        );
        for (topic, got) in &kept_sensors {
            assert!(got == &original[topic], "{style:?}: {topic} differs");
        }
    }
}

/// The payloads per topic, in order.
fn per_topic_owned(
    messages: &[(String, u64, Vec<u8>)],
) -> std::collections::BTreeMap<String, Vec<Vec<u8>>> {
    let mut m = std::collections::BTreeMap::<String, Vec<Vec<u8>>>::new();
    for (topic, _, bytes) in messages {
        m.entry(topic.clone()).or_default().push(bytes.clone());
    }
    m
}
