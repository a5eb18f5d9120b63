//! What the end-to-end tests share: running `bumpstop`, waiting for it without hanging, reading
//! what it printed and what it recorded.
#![allow(dead_code)] // each test file uses its own part

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

pub fn bumpstop(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_bumpstop"))
        .args(args)
        .output()
        .expect("the binary runs")
}

pub fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_bumpstop"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts")
}

/// A child killed when dropped: a test that fails half-way leaves no process behind.
pub struct Reaped(Option<Child>);

impl Reaped {
    /// `bumpstop args`, started and reaped.
    pub fn spawn(args: &[&str]) -> Self {
        Self(Some(spawn(args)))
    }

    /// The child, no longer killed on drop (for [`finish`]).
    pub fn take(mut self) -> Child {
        self.0.take().expect("taken once")
    }
}

impl Drop for Reaped {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Waits for a child for at most `limit`; a hang is a failure, not a stuck test.
pub fn finish(mut child: Child, limit: Duration) -> Output {
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            child.kill().unwrap();
            let o = child.wait_with_output().unwrap();
            panic!("hung for {limit:?}: {}", String::from_utf8_lossy(&o.stderr));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

pub fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "failed ({:?}): {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout.clone()).unwrap()
}

pub fn json(o: &Output) -> serde_json::Value {
    let out = ok(o);
    serde_json::from_str(&out).unwrap_or_else(|e| {
        panic!(
            "no JSON on stdout ({e}): {out}\nstderr: {}",
            String::from_utf8_lossy(&o.stderr)
        )
    })
}

/// Removes the scratch folders `<prefix>-<pid>-<name>` that earlier test processes (no longer
/// running) left: the last run's stays for a look until the next, and no more pile up.
pub fn remove_stale_scratch(prefix: &str, name: &str) {
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else {
        return;
    };
    for entry in entries.flatten() {
        let file_name = entry.file_name();
        let Some(rest) = file_name
            .to_str()
            .and_then(|n| n.strip_prefix(prefix))
            .and_then(|n| n.strip_prefix('-'))
            .and_then(|n| n.strip_suffix(name))
            .and_then(|n| n.strip_suffix('-'))
        else {
            continue;
        };
        let Ok(pid) = rest.parse::<u32>() else {
            continue;
        };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

pub fn scratch(name: &str) -> PathBuf {
    remove_stale_scratch("bumpstop-bus", name);
    let dir = std::env::temp_dir().join(format!("bumpstop-bus-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn endpoint() -> String {
    bumpstop_transport::bus::free_loopback_endpoint().unwrap()
}

/// Every message of a recording: (topic, log time, bytes), in file order.
pub fn messages(path: &Path) -> Vec<(String, u64, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time, m.data.into_owned())
        })
        .collect()
}

/// Messages grouped per topic in order (arrival across keys may interleave differently).
pub fn per_topic(
    messages: &[(String, u64, Vec<u8>)],
) -> std::collections::BTreeMap<String, Vec<(u64, &[u8])>> {
    let mut m = std::collections::BTreeMap::<String, Vec<(u64, &[u8])>>::new();
    for (topic, t, bytes) in messages {
        m.entry(topic.clone()).or_default().push((*t, bytes));
    }
    m
}

/// Writes `seconds` of the bump drive without images (IMU, poses, truth) to `path` with
/// `sim --no-bus --record`, plus any `extra` flags.
pub fn bump_recording(path: &Path, seconds: &str, extra: &[&str]) {
    let mut args = vec![
        "sim",
        "--scenario",
        "bump-20kmh",
        "--duration-s",
        seconds,
        "--no-images",
        "--no-bus",
        "--record",
        path.to_str().unwrap(),
    ];
    args.extend(extra);
    ok(&bumpstop(&args));
}

pub fn record(output: &Path, connect: &str) -> Child {
    record_sources(output, ["--connect", connect], "1")
}

/// A recorder that stops after `sources` ends of stream ("0": only when interrupted).
/// `bus` is the recorder's endpoint flag and endpoint (`--connect E` or `--listen E`).
pub fn record_sources(output: &Path, bus: [&str; 2], sources: &str) -> Child {
    spawn(&[
        "record",
        "-o",
        output.to_str().unwrap(),
        bus[0],
        bus[1],
        "--sources",
        sources,
        "--json",
    ])
}

/// What Foxglove's reference reader and ROS 2 decoder make of a recording.
pub fn foxglove(path: &Path) -> serde_json::Value {
    json(&reference_python("foxglove_decode.py", &[path.as_os_str()]))
}

/// Runs `bench/tests/SCRIPT` with the reference tools set-up unpacked into `.python`
/// (Foxglove's MCAP reader and ROS 2 decoder, ASAM's OpenCRG reader and writer).
pub fn reference_python(script: &str, args: &[&std::ffi::OsStr]) -> Output {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let lib = root.join(".python");
    assert!(
        lib.join("mcap_ros2").is_dir() && lib.join("pycrg").is_dir(),
        "{}: missing or old; run `bash .ci/setup`",
        lib.display()
    );
    // Debian's interpreter, where set-up installed the decompressors (python3-zstandard, -lz4).
    let python = if Path::new("/usr/bin/python3").exists() {
        "/usr/bin/python3"
    } else {
        "python3"
    };
    Command::new(python)
        .arg(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests")
                .join(script),
        )
        .args(args)
        .env("PYTHONPATH", &lib)
        .output()
        .expect("python3 runs")
}
