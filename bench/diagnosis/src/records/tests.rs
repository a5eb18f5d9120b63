use super::*;
use bumpstop_transport::messages::{Header, Imu, Point, PointStamped, Quaternion, Time};
use bumpstop_transport::recording::Recorder;

/// IMU at 400 Hz pitching as 0.01·sin(t), z at 30 Hz as sin(2t); `z_last` writes every z
/// message after all IMU ones and in reverse (a recorder that flushed a topic late).
fn write(path: &Path, z_last: bool) {
    let mut rec = Recorder::create(path).unwrap();
    let z: Vec<(Time, PointStamped)> = (0..300u64)
        .map(|k| {
            let t = Time::from_nanoseconds(k * 33_333_333);
            let header = Header {
                stamp: t,
                frame_id: "camera".into(),
            };
            let point = Point {
                x: 0.0,
                y: 0.0,
                z: (2.0 * t.nanoseconds() as f64 * 1e-9).sin(),
            };
            (t, PointStamped { header, point })
        })
        .collect();
    let mut next_z = 0;
    for k in 0..4000u64 {
        let t = Time::from_nanoseconds(k * 2_500_000);
        while !z_last && next_z < z.len() && z[next_z].0.nanoseconds() <= t.nanoseconds() {
            rec.write(
                "bumpstop/monitor/exact/displacement",
                z[next_z].0,
                &z[next_z].1,
            )
            .unwrap();
            next_z += 1;
        }
        let half = 0.005 * (t.nanoseconds() as f64 * 1e-9).sin();
        let mut imu = Imu::level(Header {
            stamp: t,
            frame_id: "imu".into(),
        });
        imu.orientation = Quaternion {
            w: half.cos(),
            x: 0.0,
            y: half.sin(),
            z: 0.0,
        };
        imu.angular_velocity.y = 0.01 * (t.nanoseconds() as f64 * 1e-9).cos();
        rec.write("bumpstop/imu/data", t, &imu).unwrap();
    }
    if z_last {
        for (t, p) in z.iter().rev() {
            rec.write("bumpstop/monitor/exact/displacement", *t, p)
                .unwrap();
        }
    }
    rec.finish().unwrap();
}

/// Time stamps 3·10⁻¹¹ s apart are a rate the reader refuses, naming the file, rather than
/// buffers it allocates (docs/results/2026-12-22-constants.md#limits-found-by-fuzzing).
#[test]
fn a_record_at_terahertz_is_refused_not_allocated() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/fuzz-csv-rate-of-terahertz.csv");
    let Err(e) = csv_correlations(&path, &[], &IdentifyConfig::default()) else {
        panic!("a record at terahertz read");
    };
    let e = e.to_string();
    assert!(e.contains("fuzz-csv-rate-of-terahertz.csv"), "{e}");
    assert!(e.contains("Hz"), "{e}");
}

#[test]
fn a_csv_rate_comes_from_the_whole_span_not_its_rounded_first_step() {
    // 120 s at 300 Hz with six-decimal stamps: the first step reads 0.003333 s (300.03 Hz),
    // which would make a 40 s window 12 001 samples and leave room for four, not five.
    let dir = std::env::temp_dir().join(format!("bumpstop-csv-rate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("r300.csv");
    let mut text = String::from("time,z,pitch\n");
    for k in 0..36_000u32 {
        let t = f64::from(k) / 300.0;
        let hash = |m: u32| f64::from(k.wrapping_mul(m) % 1000) / 1000.0;
        text += &format!(
            "{t:.6},{},{}\n",
            (3.0 * t).sin() + hash(7919),
            hash(104_729)
        );
    }
    std::fs::write(&path, text).unwrap();
    let cfg = IdentifyConfig {
        road: Some(bumpstop_modal::road::RoadKinematics {
            speed_mps: 20.0 / 3.6,
            wheelbase_m: 2.46,
        }),
        ..IdentifyConfig::default()
    };
    let input = csv_correlations(&path, &[], &cfg).unwrap();
    assert!((input.rate_hz - 300.0).abs() < 1e-6, "{}", input.rate_hz);
    assert_eq!(input.spectra.unwrap().windows, 5);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mcap_channels_are_interpolated_onto_the_grid_whatever_the_file_order() {
    let dir = std::env::temp_dir().join(format!("bumpstop-records-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (ordered, late) = (dir.join("ordered.mcap"), dir.join("late.mcap"));
    write(&ordered, false);
    write(&late, true);
    let all = MCAP_CHANNELS;
    let a = read_mcap(&ordered, "bumpstop", ZSource::Exact, 100.0, &all).unwrap();
    let b = read_mcap(&late, "bumpstop", ZSource::Exact, 100.0, &all).unwrap();
    assert_eq!(a, b);
    // The span all three cover: z ends at 299/30 s, the IMU at 3999/400 s.
    assert_eq!(a.len(), 997);
    for k in (0..a.len()).step_by(13) {
        let t = a.start_s + k as f64 / 100.0;
        // Linear interpolation of sin(2t) between samples 1/30 s apart: error ≤ 4·h²/8.
        assert!((a.data[0][k] - (2.0 * t).sin()).abs() < 6e-4, "z at {t}");
        assert!((a.data[1][k] - 0.01 * t.sin()).abs() < 1e-6, "pitch at {t}");
        assert!(a.data[2][k].abs() < 1e-12, "roll at {t}");
        // The gyro's rates, linear between samples 2.5 ms apart.
        assert!(
            (a.data[3][k] - 0.01 * t.cos()).abs() < 1e-7,
            "pitch rate at {t}"
        );
        assert_eq!(a.data[4][k], 0.0, "roll rate at {t}");
    }
    // By default: the displacement and the gyro's rates.
    let rates = read_mcap(&late, "bumpstop", ZSource::Exact, 100.0, &[]).unwrap();
    assert_eq!(rates.names, ["z", "pitch_rate", "roll_rate"]);
    assert_eq!(rates.data[1], a.data[3]);
    // `--channels` picks and orders them; a constant one and an unknown one are refused.
    let cfg = IdentifyConfig {
        segment_s: 2.0,
        ..IdentifyConfig::default()
    };
    let pick = |names: &[&str]| {
        let names: Vec<String> = names.iter().map(|n| n.to_string()).collect();
        mcap_correlations(&late, "bumpstop", ZSource::Exact, 100.0, &names, &cfg)
    };
    let input = pick(&["pitch", "z"]).unwrap();
    assert_eq!(input.names, ["pitch", "z"]);
    assert_eq!(input.corr.segments, 4);
    let err = pick(&["z", "roll"]).err().unwrap().to_string();
    assert!(err.contains("late.mcap") && err.contains("`roll`") && err.contains("constant"));
    let err = pick(&["zz"]).err().unwrap().to_string();
    assert!(err.contains("`zz` is not a channel") && err.contains("z, pitch, roll"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_csv_speed_column_is_the_car_s_speed_not_a_channel() {
    let path =
        std::env::temp_dir().join(format!("bumpstop-records-{}-speed.csv", std::process::id()));
    let mut text = String::from("time,z,speed_mps,pitch\n");
    for k in 0..6000 {
        let t = k as f64 / 100.0;
        text += &format!("{t},{},{},{}\n", (2.0 * t).sin(), 5.0, (3.0 * t).cos());
    }
    std::fs::write(&path, text).unwrap();
    let input = csv_correlations(&path, &[], &IdentifyConfig::default()).unwrap();
    assert_eq!(input.names, ["z", "pitch"]);
    let (speeds, span) = csv_speeds(&path).unwrap().unwrap();
    assert_eq!(speeds.len(), 6000);
    assert_eq!(span, (0, 59_990_000_000));
    let e = csv_correlations(
        &path,
        &["speed_mps".to_string()],
        &IdentifyConfig::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("channels: z, pitch"), "{e}");
    std::fs::remove_file(&path).unwrap();
}
