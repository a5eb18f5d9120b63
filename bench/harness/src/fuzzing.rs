//! The fuzz targets: every decoder and parser a user or a device can feed the bench, each a
//! function of arbitrary bytes. An error is a fine answer; a panic, a hang or an allocation the
//! input's length fields ask for is a bug. `fuzz/` runs them under libFuzzer (`cargo fuzz`,
//! coverage-guided; `fuzz/run.sh` for the figures in docs/results/); the tests below run each over
//! its seed corpus and mutations of it, the smoke CI runs.

use std::path::PathBuf;

use bumpstop_models::Eye;
use bumpstop_transport::bus::{EndOfStream, Received};
use bumpstop_transport::messages::TYPES;
use bumpstop_transport::topics::Topics;

use bumpstop_monitor::{Monitor, MonitorOptions};

/// A fuzz target: its name and what it feeds the bytes to.
#[derive(Debug, Clone, Copy)]
pub struct Target {
    /// The target's name, as `fuzz/` and [`run`] call it.
    pub name: &'static str,
    /// What the bytes are fed as, in words.
    pub what: &'static str,
    /// Feeds the bytes to it.
    pub run: fn(&[u8]),
}

/// Every target.
pub const TARGETS: [Target; 10] = [
    Target {
        name: "cdr",
        what: "a CDR message of each ROS 2 type the bench reads (first byte: the type)",
        run: cdr,
    },
    Target {
        name: "sample",
        what: "a bus sample (key, encoding, attachment, payload) as record and the monitor take it",
        run: sample,
    },
    Target {
        name: "monitor",
        what: "a sequence of messages on the sensor keys fed to the monitor",
        run: monitor,
    },
    Target {
        name: "mcap",
        what: "an MCAP file read by the monitor, identify, replay's summary and recover",
        run: mcap,
    },
    Target {
        name: "scenario",
        what: "a scenario TOML file",
        run: scenario,
    },
    Target {
        name: "suite",
        what: "a validation suite TOML file",
        run: suite,
    },
    Target {
        name: "csv",
        what: "a CSV channel record read by identify",
        run: csv,
    },
    Target {
        name: "baseline",
        what: "a baseline JSON file read by diagnose",
        run: baseline,
    },
    Target {
        name: "calibration",
        what: "a calibration file (ROS camera_calibration YAML) read by camera and monitor",
        run: calibration,
    },
    Target {
        name: "serial",
        what: "a serial IMU's bytes (first byte: WIT frames or CSV lines) read by imu",
        run: serial,
    },
];

/// The target of that name.
pub fn target(name: &str) -> Option<Target> {
    TARGETS.iter().copied().find(|t| t.name == name)
}

/// Feeds `data` to the target `name`; panics on a name not in [`TARGETS`] (a fuzz binary's
/// mistake, not an input's).
pub fn run(name: &str, data: &[u8]) {
    let t = target(name).unwrap_or_else(|| panic!("no fuzz target {name:?}"));
    (t.run)(data);
}

/// The keys a namespace's sensors arrive on, in a fixed order (a byte picks one).
fn sensor_keys(t: &Topics) -> Vec<String> {
    let mut keys = Vec::new();
    for eye in [Eye::Left, Eye::Right] {
        keys.extend([t.image(eye), t.camera_info(eye), t.markers(eye)]);
    }
    keys.extend([t.imu(), t.camera_pose(), t.end_of_stream(), t.diagnosis()]);
    keys
}

fn cdr(data: &[u8]) {
    let Some((&which, bytes)) = data.split_first() else {
        return;
    };
    let _ = bumpstop_transport::messages::check(TYPES[which as usize % TYPES.len()], bytes);
}

/// `data` cut into length-prefixed parts (one length byte each) and what is left.
fn parts<const N: usize>(mut data: &[u8]) -> ([&[u8]; N], &[u8]) {
    let mut out = [&[][..]; N];
    for part in &mut out {
        let Some((&len, rest)) = data.split_first() else {
            break;
        };
        let len = (len as usize).min(rest.len());
        (*part, data) = rest.split_at(len);
    }
    (out, data)
}

fn sample(data: &[u8]) {
    let Some((&key, data)) = data.split_first() else {
        return;
    };
    let topics = Topics::new("bumpstop");
    let keys = sensor_keys(&topics);
    let key = &keys[key as usize % keys.len()];
    let ([encoding, attachment], payload) = parts::<2>(data);
    let attachment = (!attachment.is_empty()).then_some(attachment);
    let r = Received::from_parts(
        key,
        &String::from_utf8_lossy(encoding),
        attachment,
        payload.to_vec(),
    );
    let _ = r.checked();
    let _ = r.latency();
    if *key == topics.end_of_stream() {
        let _ = serde_json::from_slice::<EndOfStream>(&r.bytes);
    }
    let mut monitor = Monitor::new(topics);
    let _ = monitor.feed(&r.topic, &r.bytes);
    let _ = monitor.finish();
}

fn monitor(mut data: &[u8]) {
    let topics = Topics::new("bumpstop");
    let keys = sensor_keys(&topics);
    let mut monitor = Monitor::with_options(topics, MonitorOptions::default());
    while let [key, lo, hi, rest @ ..] = data {
        let len = (u16::from_le_bytes([*lo, *hi]) as usize).min(rest.len());
        let (message, tail) = rest.split_at(len);
        let _ = monitor.feed(&keys[*key as usize % keys.len()], message);
        data = tail;
    }
    let _ = monitor.finish();
}

/// A file of the process's own holding `data`, for the readers that take a path; removed when
/// dropped.
struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn scratch_file(name: &str, data: &[u8]) -> Scratch {
    let path = std::env::temp_dir().join(format!("bumpstop-fuzz-{}-{name}", std::process::id()));
    std::fs::write(&path, data).expect("the fuzz scratch file is writable");
    Scratch(path)
}

fn mcap(data: &[u8]) {
    use bumpstop_transport::recording::{Compression, salvage, summary};
    let scratch = scratch_file("input.mcap", data);
    let path = &scratch.0;
    let _ = bumpstop_monitor::recording::run_recording(path, "bumpstop", MonitorOptions::default());
    for z in [
        bumpstop_diagnosis::records::ZSource::Truth,
        bumpstop_diagnosis::records::ZSource::Exact,
    ] {
        let _ = bumpstop_diagnosis::records::resample_mcap(
            path,
            "bumpstop",
            z,
            100.0,
            &[],
            &mut |_| Ok(()),
        );
    }
    let _ = summary(path);
    let out = path.with_extension("salvaged.mcap");
    let _ = std::fs::remove_file(&out);
    let _ = salvage(path, &out, Compression::None);
    let _ = std::fs::remove_file(&out);
}

fn scenario(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let _ = bumpstop_models::scenario::Scenario::from_toml(&text, "fuzz.toml");
}

fn suite(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let _ = crate::suite::Suite::parse(&text, "fuzz.toml", None);
}

fn csv(data: &[u8]) {
    let scratch = scratch_file("record.csv", data);
    let _ = bumpstop_diagnosis::records::csv_correlations(
        &scratch.0,
        &[],
        &bumpstop_modal::identify::IdentifyConfig::default(),
    );
}

fn baseline(data: &[u8]) {
    let scratch = scratch_file("baseline.json", data);
    let _ = bumpstop_diagnosis::baseline::Baseline::load(&scratch.0);
}

fn calibration(data: &[u8]) {
    use bumpstop_transport::calibration_file::{LEFT_FILE, RIGHT_FILE, StereoCalibration};
    let dir =
        std::env::temp_dir().join(format!("bumpstop-fuzz-{}-calibration", std::process::id()));
    std::fs::create_dir_all(&dir).expect("the fuzz scratch folder is writable");
    // The same bytes for both eyes: the rig then has no baseline, which must be refused too.
    std::fs::write(dir.join(LEFT_FILE), data).expect("writable");
    std::fs::write(dir.join(RIGHT_FILE), data).expect("writable");
    if let Ok(c) = StereoCalibration::load(&dir) {
        let mut monitor = Monitor::new(Topics::new("bumpstop"));
        let _ = monitor.fix_calibration(c.left, c.right);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn serial(data: &[u8]) {
    use bumpstop_sensors::real::serial_imu::{Protocol, SerialImu, Settings};
    let Some((&which, bytes)) = data.split_first() else {
        return;
    };
    let mut source = SerialImu::new(
        Settings {
            protocol: if which % 2 == 0 {
                Protocol::Wit
            } else {
                Protocol::Csv
            },
            baud: 115_200,
            rate_hz: 200.0,
            latency_ns: 0,
            profile: bumpstop_models::imu::ImuProfile::Consumer,
            frame_id: "imu".into(),
        },
        &Topics::new("bumpstop"),
    );
    // Read in pieces as a port gives them, the piece size from the first byte.
    let piece = 1 + (which as usize / 2) % 64;
    for (k, chunk) in bytes.chunks(piece).enumerate() {
        let _ = source.push(chunk, 1_000_000 + k as u64 * 1_000);
    }
    let _ = source.finish();
    let _ = source.report();
}

/// Seeds a target starts from: messages and files of the bench's own making (`fuzz/run.sh`
/// adds recordings of the simulator). Panics on a name not in [`TARGETS`].
pub fn seeds(name: &str) -> Vec<Vec<u8>> {
    use bumpstop_transport::messages::{Header, Imu, Time, encode};
    let imu = encode(&Imu::level(Header {
        stamp: Time::from_seconds(1.25),
        frame_id: "imu".into(),
    }));
    match name {
        "cdr" => vec![[&[2u8][..], &imu].concat()],
        "sample" => {
            let mut s = vec![6u8, 22];
            s.extend(b"application/cdr;sensor_msgs/msg/Imu");
            s.truncate(24);
            s.push(16);
            s.extend([0u8; 16]);
            s.extend(&imu);
            vec![s]
        }
        "monitor" => {
            let mut s = Vec::new();
            for _ in 0..3 {
                s.push(6);
                s.extend((imu.len() as u16).to_le_bytes());
                s.extend(&imu);
            }
            vec![s]
        }
        "mcap" => {
            let path = std::env::temp_dir()
                .join(format!("bumpstop-fuzz-seed-{}.mcap", std::process::id()));
            let mut r = bumpstop_transport::recording::Recorder::create(&path).unwrap();
            let t = Topics::new("bumpstop");
            for k in 0..20 {
                let stamp = Time::from_seconds(k as f64 * 0.0025);
                let imu = Imu::level(Header {
                    stamp,
                    frame_id: "imu".into(),
                });
                r.write(&t.imu(), stamp, &imu).unwrap();
            }
            r.finish().unwrap();
            let bytes = std::fs::read(&path).unwrap();
            std::fs::remove_file(&path).ok();
            vec![bytes]
        }
        "scenario" => vec![
            include_bytes!("../../../models/scenarios/bump-20kmh.toml").to_vec(),
            include_bytes!("../../../models/scenarios/road-b-20kmh.toml").to_vec(),
        ],
        "suite" => vec![crate::suite::BUILTIN[0].1.as_bytes().to_vec()],
        "csv" => {
            let mut s = String::from("t,z,pitch,roll\n");
            for k in 0..50 {
                let t = k as f64 * 0.01;
                s += &format!("{t},{},{},{}\n", (t * 9.0).sin(), (t * 7.0).cos(), t);
            }
            vec![s.into_bytes()]
        }
        "baseline" => vec![
            serde_json::to_vec_pretty(
                &bumpstop_diagnosis::baseline::Baseline::nominal("default").unwrap(),
            )
            .unwrap(),
        ],
        "calibration" => vec![
            include_bytes!("../../tests/data/calibration-left.yaml").to_vec(),
            include_bytes!("../../tests/data/calibration-right.yaml").to_vec(),
        ],
        "serial" => {
            use bumpstop_sensors::real::wit;
            let mut frames = vec![0u8];
            for k in 0..20i16 {
                frames.extend(wit::encode(wit::TYPE_ACCELERATION, [k, -k, 2048, 2500]));
                frames.extend(wit::encode(wit::TYPE_ANGULAR_RATE, [3 * k, 0, -k, 330]));
                frames.extend(wit::encode(wit::TYPE_ANGLE, [k, k, k, 0]));
                frames.extend(wit::encode(wit::TYPE_QUATERNION, [32767, 0, 0, 0]));
            }
            let mut lines = b"\x01ax,ay,az,gx,gy,gz\n".to_vec();
            for k in 0..20 {
                lines.extend(format!("{k}.5,0,9.81,0.01,{k},0,1,0,0,0\n").bytes());
            }
            vec![frames, lines]
        }
        other => panic!("no seeds for {other}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (xorshift), so a failing smoke run repeats exactly.
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }
        fn below(&mut self, n: usize) -> usize {
            (self.next() % n.max(1) as u64) as usize
        }
    }

    /// One of libFuzzer's kinds of mutation, chosen at random: bytes overwritten, a cut, a
    /// splice of random bytes, a length-like field set to an extreme, a part repeated.
    fn mutate(seed: &[u8], rng: &mut Rng) -> Vec<u8> {
        let mut v = seed.to_vec();
        for _ in 0..1 + rng.below(4) {
            let at = rng.below(v.len() + 1);
            match rng.below(5) {
                0 if !v.is_empty() => {
                    let i = rng.below(v.len());
                    v[i] = rng.next() as u8;
                }
                1 => v.truncate(at),
                2 => {
                    let junk: Vec<u8> = (0..rng.below(64)).map(|_| rng.next() as u8).collect();
                    v.splice(at..at, junk);
                }
                3 if at + 4 <= v.len() => {
                    let extreme = [u32::MAX, 0x8000_0000, 0x7fff_ffff, 0][rng.below(4)];
                    v[at..at + 4].copy_from_slice(&extreme.to_le_bytes());
                }
                _ => {
                    let end = (at + rng.below(32)).min(v.len());
                    let part = v[at..end].to_vec();
                    v.splice(at..at, part);
                }
            }
        }
        v
    }

    /// The smoke: every target over its seeds and 2000 mutations of each, without a panic.
    #[test]
    fn every_target_survives_its_seeds_and_their_mutations() {
        for t in TARGETS {
            let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
            for seed in seeds(t.name) {
                (t.run)(&seed);
                for _ in 0..2000 {
                    (t.run)(&mutate(&seed, &mut rng));
                }
            }
        }
    }
}
