//! Reliability end to end, on the real processes: a recorder killed with SIGKILL or stopped by
//! a full disk loses at most its last second, and `recover` salvages the rest; every command
//! that opens a Zenoh session listens on loopback only, read off the OS socket table; the
//! processes end without a panic.

mod support;

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use support::*;

/// The IMU's stamps in a recording, ns.
fn imu_stamps(path: &Path) -> Vec<u64> {
    messages(path)
        .into_iter()
        .filter(|(topic, _, _)| topic.ends_with("imu/data"))
        .map(|(_, t, _)| t)
        .collect()
}

/// The stamps are the run's first ones, 400 Hz without a gap: nothing before the loss was lost.
fn assert_unbroken_from_the_start(stamps: &[u64]) {
    assert!(!stamps.is_empty());
    for (k, w) in stamps.windows(2).enumerate() {
        assert_eq!(w[1] - w[0], 2_500_000, "a gap after IMU message {k}");
    }
    assert!(stamps[0] <= 2_500_000, "starts at {} ns", stamps[0]);
}

/// A bump drive with no images, paced in real time so the recorder sees it arrive over seconds.
fn realtime_sim(e: &str, seconds: &str) -> std::process::Child {
    spawn(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        seconds,
        "--no-images",
        "--pacing",
        "realtime",
        "--listen",
        e,
        "--wait-for-subscribers",
        "30",
        "--wait-for-sinks",
        "1",
    ])
}

#[test]
fn a_recorder_killed_mid_run_leaves_a_file_that_recover_salvages() {
    let dir = scratch("sigkill");
    let path = dir.join("run.mcap");
    let partial = dir.join("run.mcap.partial");
    let e = endpoint();
    let recorder = record_sources(&path, ["--connect", &e], "0");
    let sim = realtime_sim(&e, "8");
    // Killed once some seconds of the drive have arrived.
    wait_for_on_disk(&partial, 2.0);
    std::thread::sleep(Duration::from_millis(700));
    kill_hard(recorder);
    ok(&finish(sim, Duration::from_secs(60)));
    assert!(!path.exists(), "an unfinished file under the real name");
    assert!(partial.exists(), "the killed recorder's file is gone");

    // Readable as it is up to its last complete chunk, then an error, not a crash.
    let bytes = std::fs::read(&partial).unwrap();
    let mut readable = 0u64;
    let mut error = None;
    for m in bumpstop_transport::recording::message_reader(&bytes[..]) {
        match m {
            Ok(_) => readable += 1,
            Err(e) => {
                error = Some(e.to_string());
                break;
            }
        }
    }
    assert!(error.is_some(), "a killed recording read as finished");

    let v = json(&bumpstop(&["recover", partial.to_str().unwrap(), "--json"]));
    assert_eq!(v["output"], path.to_str().unwrap());
    assert_eq!(v["messages"].as_u64(), Some(readable), "{v}");
    assert!(v["stopped"].is_string(), "{v}");
    let stamps = imu_stamps(&path);
    assert_unbroken_from_the_start(&stamps);
    // Killed 0.7 s after 2 s were on disk: at most the last second (FLUSH_INTERVAL) is lost.
    let kept_s = stamps.len() as f64 / 400.0;
    assert!(kept_s >= 2.0, "{kept_s} s kept");
    // A finished, indexed file that Foxglove's reader takes.
    let f = foxglove(&path);
    assert_eq!(
        f["bumpstop/imu/data"]["count"].as_u64(),
        Some(stamps.len() as u64),
        "{f}"
    );
    // Recovering again is refused: the output exists.
    let o = bumpstop(&["recover", partial.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("exists"));
    let o = bumpstop(&["recover", dir.join("absent.mcap").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("absent.mcap: no such recording"));
}

/// Kills `child` with SIGKILL, as a crash or the OOM killer would, and reaps it.
fn kill_hard(child: std::process::Child) {
    let pid = child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-KILL", &pid])
            .status()
            .unwrap()
            .success()
    );
    let o = finish(child, Duration::from_secs(10));
    assert!(!o.status.success(), "it finished before it was killed");
}

/// Waits until the complete chunks of the recording being written at `partial` hold `seconds`
/// of IMU data (at most a minute).
fn wait_for_on_disk(partial: &Path, seconds: f64) {
    let start = Instant::now();
    while imu_seconds_on_disk(partial) < seconds {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "nothing recorded"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Seconds of IMU data in the complete chunks of a recording being written (0 before the first).
fn imu_seconds_on_disk(partial: &Path) -> f64 {
    let Ok(bytes) = std::fs::read(partial) else {
        return 0.0;
    };
    let n = bumpstop_transport::recording::message_reader(&bytes[..])
        .map_while(Result::ok)
        .filter(|m| m.channel.topic.ends_with("imu/data"))
        .count();
    n as f64 / 400.0
}

/// A full disk, as a file-size limit on the recorder (its writes then fail with EFBIG): a clear
/// error naming the file, a non-zero exit, and what reached the disk kept for `recover`.
#[test]
fn a_full_disk_is_an_error_that_keeps_what_was_written() {
    let dir = scratch("full-disk");
    let path = dir.join("run.mcap");
    let partial = dir.join("run.mcap.partial");
    let e = endpoint();
    // 1200 KiB: about three seconds of IMU, poses and truth, uncompressed.
    let script = format!(
        "trap '' XFSZ; ulimit -f 1200; exec {} record -o {} --connect {e} --compression none",
        env!("CARGO_BIN_EXE_bumpstop"),
        path.display()
    );
    let recorder = Command::new("bash")
        .args(["-c", &script])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let sim = realtime_sim(&e, "8");
    let o = finish(recorder, Duration::from_secs(60));
    ok(&finish(sim, Duration::from_secs(60)));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("run.mcap: cannot write"), "{stderr}");
    assert!(stderr.contains("bumpstop recover"), "{stderr}");
    assert!(!path.exists());
    let v = json(&bumpstop(&["recover", partial.to_str().unwrap(), "--json"]));
    assert!(v["messages"].as_u64().unwrap() > 0, "{v}");
    let stamps = imu_stamps(&path);
    assert_unbroken_from_the_start(&stamps);
    assert!(stamps.len() >= 400, "{} IMU messages kept", stamps.len());
}

/// The local addresses of the sockets of process `pid` that accept traffic: TCP sockets in
/// LISTEN, and bound UDP sockets, as `/proc/net/{tcp,tcp6,udp,udp6}` give them (hex).
fn accepting_sockets(pid: u32) -> BTreeSet<String> {
    let inodes: BTreeSet<String> = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|fd| std::fs::read_link(fd.path()).ok())
        .filter_map(|l| {
            let l = l.to_string_lossy().into_owned();
            l.strip_prefix("socket:[")
                .and_then(|s| s.strip_suffix(']'))
                .map(str::to_owned)
        })
        .collect();
    let mut found = BTreeSet::new();
    for table in ["tcp", "tcp6", "udp", "udp6"] {
        let text = std::fs::read_to_string(format!("/proc/net/{table}")).unwrap_or_default();
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split_whitespace().collect();
            let (local, state, inode) = (f[1], f[3], f[9]);
            let accepting = if table.starts_with("tcp") {
                state == "0A"
            } else {
                true
            };
            if accepting && inodes.contains(inode) {
                found.insert(format!("{table} {local}"));
            }
        }
    }
    found
}

/// Whether a `/proc/net` local address (`hex-ip:hex-port`) is on loopback: 127.0.0.0/8, ::1, or
/// ::ffff:127.x.y.z.
fn on_loopback(entry: &str) -> bool {
    let (_, address) = entry.split_once(' ').unwrap();
    let ip = address.split(':').next().unwrap();
    match ip.len() {
        8 => ip.ends_with("7F"),
        32 => {
            ip == "00000000000000000000000001000000"
                || (ip.starts_with("0000000000000000FFFF0000") && ip.ends_with("7F"))
        }
        _ => false,
    }
}

#[test]
fn every_command_that_opens_a_session_listens_on_loopback_only() {
    // The reading of the table: loopback in both families, and what is not.
    assert!(on_loopback("tcp 0100007F:1D17") && on_loopback("tcp 0200007F:0050"));
    assert!(on_loopback("tcp6 00000000000000000000000001000000:1D17"));
    assert!(on_loopback("tcp6 0000000000000000FFFF00000100007F:1D17"));
    assert!(!on_loopback("tcp 00000000:1D17") && !on_loopback("udp 0A00020F:1D17"));
    assert!(!on_loopback("tcp6 00000000000000000000000000000000:1D17"));
    let dir = scratch("sockets");
    let recording = dir.join("r.mcap");
    bump_recording(&recording, "1", &[]);
    let r = recording.to_str().unwrap();
    let out = dir.join("out.mcap");
    // Each with its defaults: no endpoint given.
    let commands: [&[&str]; 8] = [
        &[
            "sim",
            "--scenario",
            "bump-20kmh",
            "--duration-s",
            "10",
            "--no-images",
        ],
        &["record", "-o", out.to_str().unwrap(), "--sources", "0"],
        &["replay", r],
        &["monitor"],
        &["monitor", "--diagnose", "--speed-kmh", "20"],
        &["demo"],
        &["validate", "paper"],
        &["bench", "bus", "--seconds", "3"],
    ];
    for args in commands {
        let mut child = Command::new(env!("CARGO_BIN_EXE_bumpstop"))
            .args(args)
            .current_dir(&dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let start = Instant::now();
        let mut seen = BTreeSet::new();
        let mut listening_since = None;
        // Watched until its session has listened for 2 s (or it ended, or 30 s passed).
        while start.elapsed() < Duration::from_secs(30)
            && listening_since.is_none_or(|t: Instant| t.elapsed() < Duration::from_secs(2))
            && child.try_wait().unwrap().is_none()
        {
            seen.extend(accepting_sockets(child.id()));
            if listening_since.is_none() && seen.iter().any(|s| s.starts_with("tcp")) {
                listening_since = Some(Instant::now());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = child.kill();
        let _ = child.wait();
        assert!(
            seen.iter().any(|s| s.starts_with("tcp")),
            "{args:?}: no listening socket seen: {seen:?}"
        );
        let open: Vec<&String> = seen.iter().filter(|s| !on_loopback(s)).collect();
        assert!(
            open.is_empty(),
            "{args:?} accepts beyond loopback: {open:?}"
        );
    }
}

/// Faults injected on the bus into the bump drive (`bench faults`): every run ends, the bus
/// tally and the monitor's flags account for what each fault did, and losses, repeats and
/// reordering leave the displacement as good as the clean run's.
#[test]
fn faults_on_the_bus_are_flagged_and_lost_frames_do_not_degrade_the_displacement() {
    let v = json(&finish(
        spawn(&["bench", "faults", "--json"]),
        Duration::from_secs(300),
    ));
    let runs = v.as_array().unwrap();
    let run = |fault: &str| {
        runs.iter()
            .find(|r| r["fault"] == fault)
            .unwrap_or_else(|| panic!("no {fault} run: {v}"))
    };
    let f = |r: &serde_json::Value, path: &[&str]| {
        path.iter()
            .fold(r, |r, k| &r[*k])
            .as_f64()
            .unwrap_or_else(|| panic!("{path:?}: {r}"))
    };
    let clean = run("clean");
    let clean_vision = f(clean, &["report", "vision", "rms_error_mm"]);
    assert!(clean_vision < 1.0, "{clean}");
    assert_eq!(f(clean, &["missing"]) + f(clean, &["duplicated"]), 0.0);
    let as_good_as_clean = |r: &serde_json::Value| {
        for m in ["exact", "vision"] {
            let e = f(r, &["report", m, "rms_error_mm"]);
            let c = f(clean, &["report", m, "rms_error_mm"]);
            assert!(e <= 1.3 * c + 0.05, "{m}: {e} mm against {c} mm clean: {r}");
        }
    };
    let lost = run("drop-frames");
    assert!(f(lost, &["missing"]) > 200.0 && f(lost, &["report", "counts", "alone"]) > 50.0);
    as_good_as_clean(lost);
    let duplicated = run("duplicate");
    assert!(f(duplicated, &["duplicated"]) > 100.0, "{duplicated}");
    as_good_as_clean(duplicated);
    let late = run("reorder");
    assert!(f(late, &["reordered"]) > 100.0, "{late}");
    as_good_as_clean(late);
    // A lost eye leaves its partner's frames alone for its 2 s (180 at 90 Hz); an IMU gap is
    // flagged on the frames decoupled across it.
    let eye = run("eye-lost");
    assert!(f(eye, &["report", "counts", "alone"]) >= 170.0, "{eye}");
    // Recovered: the motion across the 2 s integrated, the markers seen after it tied to the
    // level height the last one left (no step where the view comes back).
    assert!(f(eye, &["vision_settled_mm"]) < 1.5, "{eye}");
    assert!(f(eye, &["exact_settled_mm"]) < 2.0, "{eye}");
    // A camera clock late or drifting: the offset found on the bump and applied, after which
    // the displacement is back to clean; the clean run's clocks are left alone.
    assert_eq!(clean["clock_offset"]["applied"], false, "{clean}");
    for r in runs.iter().filter(|r| r["fault"] == "camera-clock") {
        assert_eq!(r["clock_offset"]["applied"], true, "{r}");
        let truth = f(r, &["offset_ms"]) + 8.0e-3 * f(r, &["drift_ppm"]);
        let (estimate, sd) = (
            f(r, &["clock_offset", "estimate_ms"]),
            f(r, &["clock_offset", "sd_ms"]),
        );
        assert!(
            (estimate - truth).abs() < 3.0 * sd + 3.0,
            "{estimate} ± {sd} ms against {truth}: {r}"
        );
        assert!(f(r, &["vision_settled_mm"]) < 1.5, "{r}");
        assert!(f(r, &["report", "vision", "rms_error_mm"]) < 5.0, "{r}");
    }
    let imu = run("imu-gaps");
    assert!(f(imu, &["missing"]) >= 250.0, "{imu}");
    assert!(f(imu, &["report", "flagged", "imu_gap"]) > 20.0, "{imu}");
    // Across the gaps both methods take the tilt from the markers: `vision` on the level
    // markers' agreement, `exact` on its learnt heights'.
    assert!(f(imu, &["report", "vision", "rms_error_mm"]) < 2.0, "{imu}");
    assert!(f(imu, &["report", "exact", "rms_error_mm"]) < 1.5, "{imu}");
    assert_eq!(
        runs.iter().filter(|r| r["fault"] == "camera-clock").count(),
        2
    );
}

/// A TCP relay between two peers whose link can be cut (every connection closed, new ones
/// refused) and restored.
struct Relay {
    port: u16,
    cut: std::sync::Arc<std::sync::atomic::AtomicBool>,
    open: std::sync::Arc<std::sync::Mutex<Vec<std::net::TcpStream>>>,
}

impl Relay {
    fn to(upstream: u16) -> Self {
        use std::sync::atomic::Ordering;
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let cut = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let open = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let (c, o) = (cut.clone(), open.clone());
        std::thread::spawn(move || {
            for client in listener.incoming().flatten() {
                if c.load(Ordering::SeqCst) {
                    continue; // refused while cut
                }
                let Ok(server) = std::net::TcpStream::connect(("127.0.0.1", upstream)) else {
                    continue;
                };
                let mut list = o.lock().unwrap();
                list.push(client.try_clone().unwrap());
                list.push(server.try_clone().unwrap());
                for (mut from, mut to) in [
                    (client.try_clone().unwrap(), server.try_clone().unwrap()),
                    (server, client),
                ] {
                    std::thread::spawn(move || {
                        let _ = std::io::copy(&mut from, &mut to);
                        let _ = to.shutdown(std::net::Shutdown::Both);
                    });
                }
            }
        });
        Self { port, cut, open }
    }

    fn cut(&self) {
        self.cut.store(true, std::sync::atomic::Ordering::SeqCst);
        for s in self.open.lock().unwrap().drain(..) {
            let _ = s.shutdown(std::net::Shutdown::Both);
        }
    }

    fn restore(&self) {
        self.cut.store(false, std::sync::atomic::Ordering::SeqCst);
    }
}

/// The link between a source and a recorder cut for 2 s mid-run and restored: the recorder
/// reconnects, keeps recording, and counts what the cut cost as lost against the source's end
/// of stream; neither hangs.
#[test]
fn a_link_cut_mid_run_reconnects_and_the_loss_is_counted() {
    let dir = scratch("link-cut");
    let path = dir.join("run.mcap");
    let e = endpoint();
    let upstream: u16 = e.rsplit(':').next().unwrap().parse().unwrap();
    let relay = Relay::to(upstream);
    // The recorder reaches the source only through the relay: no listening of its own, no
    // gossip that could find the source another way.
    let config = dir.join("through-relay.json5");
    std::fs::write(
        &config,
        format!(
            r#"{{ mode: "peer", scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }},
               listen: {{ endpoints: [] }},
               connect: {{ endpoints: ["tcp/127.0.0.1:{}"], timeout_ms: -1, exit_on_failure: false,
                          retry: {{ period_init_ms: 50, period_max_ms: 200, period_increase_factor: 2 }} }} }}"#,
            relay.port
        ),
    )
    .unwrap();
    let recorder = spawn(&[
        "record",
        "-o",
        path.to_str().unwrap(),
        "--zenoh-config",
        config.to_str().unwrap(),
        "--json",
    ]);
    let sim = spawn(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        "8",
        "--no-images",
        "--pacing",
        "realtime",
        "--listen",
        &e,
        "--no-shared-memory",
        "--wait-for-subscribers",
        "30",
        "--wait-for-sinks",
        "1",
    ]);
    wait_for_on_disk(&dir.join("run.mcap.partial"), 1.0);
    relay.cut();
    std::thread::sleep(Duration::from_secs(2));
    relay.restore();
    ok(&finish(sim, Duration::from_secs(60)));
    let v = json(&finish(recorder, Duration::from_secs(60)));
    assert_eq!(v["stopped_by"], "end of stream", "{v}");
    let imu = &v["keys"]["bumpstop/imu/data"];
    let (received, lost) = (
        imu["received"].as_u64().unwrap(),
        imu["lost"].as_u64().unwrap(),
    );
    assert_eq!(received + lost, 3200, "{v}");
    // About the 2 s cut (800 IMU messages) lost, the rest received, before and after it.
    assert!((500..=1600).contains(&lost), "{v}");
    assert!(imu["gaps"].as_u64().unwrap() >= 1, "{v}");
    let stamps = imu_stamps(&path);
    assert_eq!(stamps.len() as u64, received);
    assert!(
        *stamps.last().unwrap() > 7_000_000_000,
        "nothing after the cut: {v}"
    );
}

/// A source killed mid-run and started again, and a sink restarted while its source runs: the
/// recorder keeps recording the new run (its sequence restarts, counted as such), a new monitor
/// joins mid-stream and measures from there.
#[test]
fn a_source_restarted_and_a_sink_restarted_mid_run_carry_on() {
    let dir = scratch("restarts");
    let path = dir.join("run.mcap");
    let e = endpoint();
    let recorder = record_sources(&path, ["--connect", &e], "1");
    let first = realtime_sim(&e, "20");
    wait_for_on_disk(&dir.join("run.mcap.partial"), 1.0);
    kill_hard(first);
    ok(&finish(realtime_sim(&e, "2"), Duration::from_secs(60)));
    let v = json(&finish(recorder, Duration::from_secs(60)));
    assert_eq!(v["stopped_by"], "end of stream", "{v}");
    // The second run whole (800 IMU messages), after the first's start.
    let imu = &v["keys"]["bumpstop/imu/data"];
    assert!(imu["received"].as_u64().unwrap() > 800 + 300, "{v}");
    assert_eq!(v["lost"], 0, "{v}");
    let stamps = imu_stamps(&path);
    let restarts = stamps.windows(2).filter(|w| w[1] < w[0]).count();
    assert_eq!(restarts, 1, "one restart of the sensor clock");

    // A monitor killed while the source runs, and a new one started: it measures the rest.
    let e = endpoint();
    let sim = spawn(&[
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        "6",
        "--camera",
        "projected",
        "--pacing",
        "realtime",
        "--listen",
        &e,
    ]);
    let monitor = spawn(&["monitor", "--connect", &e, "--json"]);
    std::thread::sleep(Duration::from_secs(3));
    kill_hard(monitor);
    let again = spawn(&["monitor", "--connect", &e, "--json"]);
    ok(&finish(sim, Duration::from_secs(60)));
    let v = json(&finish(again, Duration::from_secs(60)));
    let pairs = v["counts"]["pairs"].as_u64().unwrap_or(0);
    assert!(
        pairs > 90,
        "the restarted monitor measured {pairs} pairs: {v}"
    );
}

/// A short soak through the real processes: nothing lost, each process's memory sampled, the
/// monitor's latencies and the recording there (the hour's figures are in docs/results/).
#[test]
fn a_soak_loses_nothing_and_reports_memory_and_latency() {
    let dir = scratch("soak");
    let v = json(&finish(
        spawn(&[
            "bench",
            "soak",
            "--duration-s",
            "20",
            "--every-s",
            "2",
            "--dir",
            dir.to_str().unwrap(),
            "--json",
        ]),
        Duration::from_secs(120),
    ));
    assert_eq!(v["monitor_lost"], 0, "{v}");
    assert_eq!(v["record_lost"], 0, "{v}");
    let memory = v["memory"].as_array().unwrap();
    assert_eq!(memory.len(), 3, "{v}");
    for m in memory {
        assert!(m["end_mib"].as_f64().unwrap() > 1.0, "{m}");
    }
    let published = v["published"].as_u64().unwrap();
    // 20 s of 400 Hz IMU alone is 8000 messages; the recorder has them all (and the monitor's).
    assert!(published > 8_000, "{v}");
    assert!(
        v["record"]["messages"].as_u64().unwrap() >= published,
        "{v}"
    );
    let output = &v["monitor"]["bus"]["latency_ms"]["output"];
    assert!(output["count"].as_u64().unwrap() > 1_000, "{v}");
    assert!(output["p99"].as_f64().unwrap() > 0.0, "{v}");
    assert!(
        v["monitor"]["exact"]["samples"].as_u64().unwrap() > 1_000,
        "{v}"
    );
    let recording = Path::new(v["recording"].as_str().unwrap());
    assert!(messages(recording).len() as u64 >= published);
    let csv = std::fs::read_to_string(v["memory_csv"].as_str().unwrap()).unwrap();
    assert!(csv.lines().count() >= 5, "{csv}");
}

#[test]
fn a_recording_the_mcap_crate_panics_on_is_a_one_line_error_everywhere() {
    // libFuzzer's input (`mcap` target): an attachment too short for its CRC.
    let input =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz-mcap-short-attachment.mcap");
    let input = input.to_str().unwrap();
    let dir = scratch("mcap-panic");
    let out = dir.join("out");
    let recovered = dir.join("recovered.mcap");
    let e = endpoint();
    for args in [
        vec!["monitor", "--input", input],
        vec!["identify", "--input", input],
        vec!["export", "euroc", input, "-o", out.to_str().unwrap()],
        vec!["replay", input, "--listen", &e],
        vec!["recover", input, "-o", recovered.to_str().unwrap()],
    ] {
        let o = bumpstop(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        if args[0] != "recover" {
            assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
            assert!(err.contains("malformed record"), "{args:?}: {err}");
        }
    }
}

/// Zenoh's runtime threads outlive `main`. While the binary ended through the exit handlers,
/// which drop Zenoh's shared-memory statics, a thread still handling the peer's close now and
/// then touched one of them and panicked (`AccessError { … FINALIZED … }`: 2 of 40 `sim` runs
/// with images to a recorder); it ends with `_exit` now. Ten runs would catch that rate with a
/// chance of about two in five; an exit path that panics more often, they catch.
#[test]
fn a_sim_with_images_and_its_recorder_end_without_a_panic() {
    let dir = scratch("exit");
    for run in 0..10 {
        let path = dir.join(format!("run-{run}.mcap"));
        let e = endpoint();
        let recorder = record_sources(&path, ["--connect", &e], "1");
        let sim = spawn(&[
            "sim",
            "--scenario",
            "bump-20kmh",
            "--duration-s",
            "1",
            "--camera-rate-hz",
            "30",
            // Lock-step: the bus holds the sim back rather than drop a frame, so that "nothing
            // lost" holds however busy the machine (realtime pacing drops what a slowed
            // recorder cannot take, by design).
            "--pacing",
            "lockstep",
            "--listen",
            &e,
            "--wait-for-subscribers",
            "30",
            "--wait-for-sinks",
            "1",
        ]);
        let sim = finish(sim, Duration::from_secs(60));
        let recorded = finish(recorder, Duration::from_secs(60));
        for (name, o) in [("sim", &sim), ("record", &recorded)] {
            ok(o);
            let stderr = String::from_utf8_lossy(&o.stderr);
            assert!(!stderr.contains("panicked"), "run {run}: {name}: {stderr}");
        }
        let v = json(&recorded);
        assert_eq!(v["stopped_by"], "end of stream", "run {run}: {v}");
        assert_eq!(v["lost"], 0, "run {run}: {v}");
        assert!(path.exists(), "run {run}: no {}", path.display());
    }
}
