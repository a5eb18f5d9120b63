//! The locked bus of `bench/config/secure-bus/`, as its files are, on loopback with certificates
//! its `make-certs.sh` generates: mutual TLS and user/password authentication let the right
//! peers in, access control lets the device under test publish only its own keys, and a peer
//! without credentials can neither read nor inject anything.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use support::*;

/// The example's files copied into a scratch folder, with fresh certificates, and variants of
/// the device's configuration without its credentials.
fn secure_bus(name: &str) -> PathBuf {
    let dir = scratch(name);
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/secure-bus");
    for f in [
        "make-certs.sh",
        "credentials.txt",
        "hub.json5",
        "device.json5",
        "bench.json5",
    ] {
        std::fs::copy(example.join(f), dir.join(f)).unwrap();
    }
    let o = Command::new("bash")
        .arg(dir.join("make-certs.sh"))
        .output()
        .unwrap();
    ok(&o);
    let device = std::fs::read_to_string(dir.join("device.json5")).unwrap();
    // No client certificate: the hub's mutual TLS refuses the link.
    let no_certificate: String = device
        .lines()
        .filter(|l| !l.contains("connect_certificate") && !l.contains("connect_private_key"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(dir.join("no-certificate.json5"), no_certificate).unwrap();
    // The device's certificate, a wrong password.
    let wrong = device.replace("change-me-device", "guessed");
    assert_ne!(wrong, device);
    std::fs::write(dir.join("wrong-password.json5"), wrong).unwrap();
    dir
}

/// `bumpstop ARGS` run in `dir` (the configurations' relative paths are read from there).
fn spawn_in(dir: &Path, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_bumpstop"))
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn tls_endpoint() -> String {
    endpoint().replace("tcp/", "tls/")
}

/// A second of the bump drive, IMU, poses and truth, from a peer configured by `config`.
fn device(dir: &Path, config: &str, hub: &str, wait_s: &str) -> Child {
    spawn_in(
        dir,
        &[
            "sim",
            "--scenario",
            "bump-20kmh",
            "--duration-s",
            "1",
            "--no-images",
            "--zenoh-config",
            config,
            "--connect",
            hub,
            "--wait-for-subscribers",
            wait_s,
        ],
    )
}

#[test]
fn the_hub_takes_only_the_device_s_own_keys_and_nothing_from_a_peer_without_credentials() {
    let dir = secure_bus("secure-inject");
    let hub = tls_endpoint();
    let recording = dir.join("hub.mcap");
    let recorder = spawn_in(
        &dir,
        &[
            "record",
            "-o",
            recording.to_str().unwrap(),
            "--zenoh-config",
            "hub.json5",
            "--listen",
            &hub,
            "--sources",
            "1",
            "--json",
        ],
    );
    // Two peers without the credentials publish a drive each: it must not arrive.
    for rogue in ["no-certificate.json5", "wrong-password.json5"] {
        let o = finish(device(&dir, rogue, &hub, "2"), Duration::from_secs(60));
        ok(&o);
    }
    // The device under test: its IMU arrives, its other keys are refused by access control.
    let o = finish(
        device(&dir, "device.json5", &hub, "30"),
        Duration::from_secs(60),
    );
    ok(&o);
    let v = json(&finish(recorder, Duration::from_secs(30)));
    let keys: Vec<&String> = v["keys"].as_object().unwrap().keys().collect();
    assert_eq!(keys, ["bumpstop/imu/data"], "{v}");
    assert_eq!(v["keys"]["bumpstop/imu/data"]["received"], 400, "{v}");
    assert_eq!(v["keys"]["bumpstop/imu/data"]["lost"], 0, "{v}");
    let published = &v["sources"][0]["published"];
    let refused_published = published
        .as_object()
        .unwrap()
        .iter()
        .filter(|(k, _)| k.contains("/truth/") || k.ends_with("/vehicle/twist"))
        .map(|(_, n)| n.as_u64().unwrap())
        .sum::<u64>();
    assert!(refused_published > 0, "{v}");
    assert_eq!(v["lost"].as_u64(), Some(refused_published), "{v}");
    // The file holds exactly the device's second of IMU data, from its start.
    let imu: Vec<u64> = messages(&recording).iter().map(|m| m.1).collect();
    assert_eq!(imu.len(), 400);
    assert!(imu[0] <= 2_500_000 && imu.windows(2).all(|w| w[1] > w[0]));
}

#[test]
fn a_peer_without_credentials_reads_nothing_from_the_hub() {
    let dir = secure_bus("secure-read");
    let source = dir.join("source.mcap");
    bump_recording(&source, "0.5", &[]);
    let hub = tls_endpoint();
    let record = |name: &str, config: &str, extra: &[&str]| {
        let out = dir.join(name);
        let mut args = vec![
            "record",
            "-o",
            out.to_str().unwrap(),
            "--zenoh-config",
            config,
            "--connect",
            &hub,
            "--json",
        ];
        args.extend(extra);
        spawn_in(&dir, &args)
    };
    let rogues = [
        record(
            "rogue-a.mcap",
            "no-certificate.json5",
            &["--sources", "0", "--stop-after-s", "12"],
        ),
        record(
            "rogue-b.mcap",
            "wrong-password.json5",
            &["--sources", "0", "--stop-after-s", "12"],
        ),
    ];
    let bench = record("bench.mcap", "bench.json5", &["--sources", "1"]);
    let replay = spawn_in(
        &dir,
        &[
            "replay",
            source.to_str().unwrap(),
            "--fast",
            "--zenoh-config",
            "hub.json5",
            "--listen",
            &hub,
            "--wait-for-sinks",
            "1",
            "--wait-for-subscribers",
            "30",
        ],
    );
    ok(&finish(replay, Duration::from_secs(60)));
    let v = json(&finish(bench, Duration::from_secs(30)));
    let sent = messages(&source).len() as u64;
    assert_eq!(v["messages"].as_u64(), Some(sent), "{v}");
    assert_eq!(v["lost"], 0, "{v}");
    for rogue in rogues {
        let v = json(&finish(rogue, Duration::from_secs(30)));
        assert_eq!(v["messages"], 0, "a peer without credentials read: {v}");
        assert_eq!(v["received"], 0, "{v}");
    }
}
