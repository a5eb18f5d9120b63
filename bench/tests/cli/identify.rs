//! `identify` on corner, rigid-body and monitor records, with and without the road model.

use super::*;

#[test]
fn identify_rejects_bad_records_naming_the_file_and_channel() {
    let dir = scratch("badrec");
    let rows = |f: &dyn Fn(usize) -> String| -> String {
        (0..3000)
            .map(|k| format!("{:.2},{}\n", k as f64 * 0.01, f(k)))
            .collect()
    };
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "nan.csv",
            format!(
                "time,a,b\n{}",
                rows(&|k| format!(
                    "{},{}",
                    (k as f64).sin(),
                    if k == 7 {
                        "NaN".to_string()
                    } else {
                        (k as f64 * 0.3).cos().to_string()
                    }
                ))
            ),
            "channel `b`: sample 7 is NaN",
        ),
        (
            "flat.csv",
            format!(
                "time,a,b\n{}",
                rows(&|k| format!("{},1.5", (k as f64).sin()))
            ),
            "channel `b`: is constant",
        ),
        (
            "short.csv",
            "time,a\n0,1\n0.01,2\n0.02,1\n".to_string(),
            "expected at least one whole 10 s segment",
        ),
        (
            "ragged.csv",
            "time,a,b\n0,1,2\n0.01,2\n".to_string(),
            "ragged.csv:3",
        ),
        (
            "words.csv",
            "time,a\n0,1\n0.01,x\n".to_string(),
            "words.csv:3: column `a`: expected a number",
        ),
        (
            "notime.csv",
            "t,a\n0,1\n".to_string(),
            "notime.csv:1: expected the first column to be `time`",
        ),
    ];
    for (name, text, expected) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let o = bumpstop(&["identify", "--input", path.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert!(
            err.contains(expected) && err.contains(name),
            "{name}: {err}"
        );
        assert_eq!(err.lines().count(), 1, "{name}: {err}");
    }
    let o = bumpstop(&[
        "identify",
        "--input",
        dir.join("flat.csv").to_str().unwrap(),
        "--channels",
        "a,zz",
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("channels: `zz` is not a channel"));
    // Records are read twice: a folder (or a pipe) is refused before anything is read.
    let o = bumpstop(&["identify", "--input", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("expected a regular file"));
    // Channels of unknown meaning: the road-model fit cannot place them, the SSI passes run.
    let other = dir.join("other.csv");
    std::fs::write(
        &other,
        format!(
            "time,a,b\n{}",
            rows(&|k| format!(
                "{},{}",
                (k as f64 * 0.7).sin() + ((k * 7919 % 1000) as f64) / 3000.0,
                (k as f64 * 0.3).cos() + ((k * 104_729 % 997) as f64) / 3000.0
            ))
        ),
    )
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&[
        "identify",
        "--input",
        other.to_str().unwrap(),
        "--speed-kmh",
        "20",
        "--no-plots",
        "--json",
    ])))
    .unwrap();
    assert_eq!(pass_methods(&v), ["plain", "road-corrected"]);
}

#[test]
fn a_road_model_fit_that_cannot_explain_the_record_says_so_and_keeps_the_ssi_passes() {
    let dir = scratch("unexplained");
    // Independent white noise on z, pitch and roll: no car on a road gives that. The fitted
    // noise explains it all at the body modes; the command fails after writing the SSI passes.
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut text = String::from("time,z,pitch,roll\n");
    for k in 0..12_000 {
        text += &format!(
            "{:.2},{:e},{:e},{:e}\n",
            k as f64 * 0.01,
            uniform(),
            uniform(),
            uniform()
        );
    }
    let white = dir.join("white.csv");
    std::fs::write(&white, text).unwrap();
    let args = identify_at_20_kmh(&white);
    let o = bumpstop(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("white.csv")
            && err.contains("road-model fit failed")
            && err.contains("check the speed"),
        "{err}"
    );
    assert!(
        out.contains("plain ACS-SSI on z, pitch, roll") && out.contains("road-corrected"),
        "{out}"
    );
    let o = bumpstop(&[&args[..], &["--json"]].concat());
    assert_eq!(o.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(pass_methods(&v), ["plain", "road-corrected"]);
    assert!(
        v["road_model_error"]
            .as_str()
            .unwrap()
            .contains("no car in this record"),
        "{v}"
    );

    // Told 14 km/h for a 20 km/h record and held to its delay, the fit runs into the edge of its
    // parameters' range, and says which.
    let csv = dir.join("road.csv");
    simulate_linear("road-b-20kmh", &csv);
    let good = identify_corners(&csv, &[]);
    assert_eq!(
        road_model_pass(&good)["corner_ratios"]["at_limit"],
        serde_json::json!([])
    );
    assert!(good["road_model_error"].is_null());
    let held = identify_corners_told(&csv, "14", &["--fixed-delay", "--no-plots"]);
    let at_limit = road_model_pass(&held)["corner_ratios"]["at_limit"]
        .as_array()
        .unwrap()
        .clone();
    assert!(!at_limit.is_empty(), "{held}");
    assert!(
        at_limit
            .iter()
            .all(|p| p.as_str().is_some_and(|p| p.starts_with("spring ")
                || p.starts_with("damper ")
                || p.starts_with("tire "))),
        "{held}"
    );
    let text = stdout(&bumpstop(&identify_corners_args(
        &csv,
        "14",
        &["--fixed-delay", "--no-plots"],
    )));
    assert!(text.contains("on the edge of their range"), "{text}");
    // The same record with its channels mislabelled (z read as roll, pitch as z, roll as
    // pitch): the fit runs into the edge of a range (its parameters' or its delay's) or onto an
    // over-damped car, and says so either way.
    let record = std::fs::read_to_string(&csv).unwrap();
    let swapped: String = record
        .lines()
        .enumerate()
        .map(|(i, line)| {
            let c: Vec<&str> = line.split(',').collect();
            if i == 0 {
                "time,roll,z,pitch\n".to_string()
            } else {
                format!("{},{},{},{}\n", c[0], c[5], c[6], c[7])
            }
        })
        .collect();
    let mislabelled = dir.join("mislabelled.csv");
    std::fs::write(&mislabelled, swapped).unwrap();
    let o = bumpstop(&identify_at_20_kmh(&mislabelled));
    let (text, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    if o.status.success() {
        assert!(
            text.contains("on the edge of their range")
                || text.contains("the delay ended on the edge of its range"),
            "{text}"
        );
    } else {
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains("does not explain these spectra"), "{err}");
        assert!(text.contains("road-corrected"), "{text}");
    }
}

#[test]
fn identify_reads_rigid_body_channels_from_an_mcap_recording() {
    // A projected road run recorded to MCAP: z from the monitor (run over the recording, since
    // it holds no monitor output) or the true camera pose, pitch and roll from the IMU — checked
    // against MuJoCo's own hinge angles and camera position.
    let dir = scratch("identify-mcap");
    let toml = "speed_kmh = 20.0\nduration_s = 25.0\n[road]\nclass = \"B\"\nseed = 3\n";
    let scenario_path = scenario_file(&dir, "road.toml", toml);
    let run = dir.join("road.mcap");
    stdout(&sim_to_mcap(
        scenario_path.to_str().unwrap(),
        &run,
        &["--camera", "projected"],
    ));
    let scenario = bumpstop_models::Scenario::from_toml(toml, "road.toml").unwrap();
    let truth = bumpstop_sensors::Simulation::new(&scenario)
        .and_then(|mut s| s.run())
        .unwrap()
        .truth;
    use bumpstop_diagnosis::records::{ZSource, read_mcap};
    let true_at = |t: f64| {
        let k = truth.partition_point(|s| s.time_s < t - 1e-9);
        truth[k]
    };
    let from_truth = read_mcap(
        &run,
        "bumpstop",
        ZSource::Truth,
        100.0,
        &bumpstop_diagnosis::records::MCAP_CHANNELS,
    )
    .unwrap();
    assert_eq!(from_truth.names, bumpstop_diagnosis::records::MCAP_CHANNELS);
    assert!(from_truth.len() > 2400, "{} samples", from_truth.len());
    let (mut worst_angle, mut worst_z, mut angle_scale): (f64, f64, f64) = (0.0, 0.0, 0.0);
    let (mut worst_rate, mut rate_scale): (f64, f64) = (0.0, 0.0);
    for k in (0..from_truth.len()).step_by(7) {
        let t = from_truth.start_s + k as f64 / 100.0;
        let s = true_at(t);
        worst_angle = worst_angle
            .max((from_truth.data[1][k] - s.pitch_rad).abs())
            .max((from_truth.data[2][k] - s.roll_rad).abs());
        angle_scale = angle_scale.max(s.pitch_rad.abs()).max(s.roll_rad.abs());
        worst_z = worst_z.max((from_truth.data[0][k] - s.camera_pos_m[2]).abs());
        // The gyro's rates against MuJoCo's hinge angles differenced over ±10 ms.
        let last = truth.last().expect("truth").time_s;
        if t - 0.01 < truth[0].time_s || t + 0.01 > last {
            continue;
        }
        let (before, after) = (true_at(t - 0.01), true_at(t + 0.01));
        let dt = after.time_s - before.time_s;
        for (c, rate) in [
            (3, (after.pitch_rad - before.pitch_rad) / dt),
            (4, (after.roll_rad - before.roll_rad) / dt),
        ] {
            worst_rate = worst_rate.max((from_truth.data[c][k] - rate).abs());
            rate_scale = rate_scale.max(rate.abs());
        }
    }
    assert!(
        worst_rate < 0.04 * rate_scale,
        "pitch/roll rates from the gyro vs MuJoCo's hinges: {worst_rate} of {rate_scale} rad/s"
    );
    assert!(
        angle_scale > 3e-3,
        "the road moves the body: {angle_scale} rad"
    );
    assert!(
        worst_angle < 1e-3 * angle_scale,
        "pitch/roll from the IMU vs MuJoCo's hinges: {worst_angle} rad"
    );
    assert!(worst_z < 1e-6, "z from the camera pose: {worst_z} m");
    // The monitor's exact displacement follows the true camera height (minus its start).
    let exact = read_mcap(&run, "bumpstop", ZSource::Exact, 100.0, &["z"]).unwrap();
    let z0 = from_truth.data[0][0];
    let n = exact.len().min(from_truth.len());
    let offset = ((exact.start_s - from_truth.start_s) * 100.0).round() as usize;
    let diffs: Vec<f64> = (0..n - offset)
        .map(|k| exact.data[0][k] - (from_truth.data[0][k + offset] - z0))
        .collect();
    let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
    let rms = (diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / diffs.len() as f64).sqrt();
    assert!(rms < 3e-3, "monitor z vs truth: {rms} m RMS");
    // The command reads it: modes as JSON. The recording holds the car's speed, so the road
    // passes run too, and the road-model fit refuses 25 s: the SSI passes stand, and it says so.
    let o = bumpstop(&[
        "identify",
        "--input",
        run.to_str().unwrap(),
        "--z-from",
        "truth",
        "--segment-s",
        "5",
        "--no-plots",
        "--json",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("shorter than the road-model fit's 40 s segment"),
        "{err}"
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["speed"]["from"], "recorded", "{v}");
    // By default: the displacement and the gyro's rates (not the IMU's attitude filter).
    assert_eq!(
        v["passes"][0]["channels"],
        serde_json::json!(["z", "pitch_rate", "roll_rate"])
    );

    // An IMU that stops for half a second: refused, naming the channel and the topic.
    let gap = dir.join("gap.mcap");
    let mut rec = bumpstop_transport::recording::Recorder::create(&gap).unwrap();
    use bumpstop_transport::messages::{Header, Imu, Point, PointStamped, Time};
    for k in 0..2000u64 {
        let t = Time::from_nanoseconds(k * 5_000_000);
        let header = Header {
            stamp: t,
            frame_id: "imu".into(),
        };
        if !(800..900).contains(&k) {
            rec.write("bumpstop/imu/data", t, &Imu::level(header.clone()))
                .unwrap();
        }
        let point = PointStamped {
            header,
            point: Point {
                x: 0.0,
                y: 0.0,
                z: (k as f64 * 0.1).sin(),
            },
        };
        rec.write("bumpstop/monitor/exact/displacement", t, &point)
            .unwrap();
    }
    rec.finish().unwrap();
    let o = bumpstop(&["identify", "--input", gap.to_str().unwrap(), "--no-plots"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("gap.mcap") && err.contains("`pitch_rate`") && err.contains("imu/data"),
        "{err}"
    );
}

#[test]
fn a_record_whose_eigenvalue_iteration_cycled_identifies_without_error() {
    // A camera record of a w = 3.5 road (../shared/data/identify-qr-failure.csv, kept as a
    // regression case) on which one model order's QR iteration cycles: that order must fall
    // back on a Schur decomposition (or be skipped, and named), not end the command.
    let csv = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/identify-qr-failure.csv");
    let v: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&[
        "identify",
        "--input",
        csv.to_str().unwrap(),
        "--speed-kmh",
        "20",
        "--no-plots",
        "--json",
    ])))
    .unwrap();
    let passes = v["passes"].as_array().unwrap();
    assert_eq!(passes.len(), 3, "plain, road-corrected and road-model: {v}");
    for p in passes {
        assert!(p["skipped_orders"].is_array(), "{p}");
    }
}

#[test]
fn road_model_fit_finds_a_weak_spring_and_the_faulted_modes() {
    // The reference model's time-domain response (its own discretisation, the ISO generator and
    // the rigid-wheel envelope) to a class-B road with the RR spring at 60 %, 5 % noise; the
    // fit starts from the healthy car and must find the fault and the faulted car's modes.
    let dir = scratch("road-model");
    let scenario = scenario_file(
        &dir,
        "weak.toml",
        "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nclass = \"B\"\nseed = 7\n\
         [[faults]]\ncomponent = \"spring\"\ncorner = \"RR\"\nratio = 0.6\n",
    );
    let csv = dir.join("weak.csv");
    simulate_linear(scenario.to_str().unwrap(), &csv);
    let v = identify_corners(&csv, &["--no-plots"]);
    let pass = road_model_pass(&v);
    // The right car at the right speed explains the spectra, and the fit got there.
    assert_eq!(pass["converged"], true, "{pass}");
    let dispersion = pass["residual_dispersion"].as_f64().unwrap();
    assert!((0.7..1.3).contains(&dispersion), "dispersion {dispersion}");
    let ratios = &pass["corner_ratios"];
    let spring: Vec<f64> = ratios["spring"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_f64().unwrap())
        .collect();
    assert!((spring[3] - 0.6).abs() < 0.05, "RR spring {spring:?}");
    for healthy in &spring[..3] {
        assert!((healthy - 1.0).abs() < 0.05, "{spring:?}");
    }
    let exact: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&[
        "modes",
        "--fault",
        "spring:RR:0.6",
        "--json",
    ])))
    .unwrap();
    for label in ["bounce", "pitch", "roll"] {
        let (found, truth) = (
            frequency_of(&pass["modes"], label),
            frequency_of(&exact["modes"], label),
        );
        assert!(
            (found / truth - 1.0).abs() < 0.01,
            "{label}: {found} vs {truth}"
        );
    }
    // Told the wrong speed (the rear delay 10–25 % off) and held to it, the fit cannot explain
    // the spectra: the dispersion says so, the fit names the parameters it ran to the edge of
    // their range, or it ends on a car no road-driven record could come from and the command
    // fails with a reason — never a panic.
    let csv_arg = csv.to_str().unwrap();
    let wrong = |channels: &str, kmh: &str| {
        bumpstop(&[
            "identify",
            "--input",
            csv_arg,
            "--channels",
            channels,
            "--speed-kmh",
            kmh,
            "--fixed-delay",
            "--no-plots",
        ])
    };
    let dispersion_of = |o: &Output| {
        let text = stdout(o);
        let line = text
            .lines()
            .find(|l| l.starts_with("residual dispersion"))
            .unwrap_or_else(|| panic!("no dispersion line in {text}"))
            .to_owned();
        line.split_whitespace()
            .nth(2)
            .unwrap()
            .parse::<f64>()
            .unwrap()
    };
    let value = dispersion_of(&wrong("acc_FL,acc_FR,acc_RL,acc_RR", "25"));
    assert!(value > 5.0, "dispersion {value} at the wrong speed");
    let o = wrong("z,pitch,roll", "18");
    if o.status.success() {
        let value = dispersion_of(&o);
        assert!(
            value > 5.0 || stdout(&o).contains("on the edge of their range"),
            "dispersion {value} at the wrong speed"
        );
    } else {
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(err.contains("check the speed"), "{err}");
    }
}

#[test]
fn identify_reports_the_road_it_fitted() {
    // ISO 8608's two-slope road (waviness 3.5 below 0.25 cycles/m, 2 above; the scenario's
    // truth), corner accelerations: `identify` names the break it fitted, in the JSON and in
    // its report; held at n⁻² it reports no road shape.
    let dir = scratch("fitted-road");
    let scenario = scenario_file(
        &dir,
        "two-slope.toml",
        "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nclass = \"B\"\nseed = 5\n\
         waviness_low = 3.5\nbreak_cycles_per_m = 0.25\n",
    );
    let csv = dir.join("two-slope.csv");
    simulate_linear(scenario.to_str().unwrap(), &csv);
    let v = identify_corners_told(&csv, "20", &["--no-plots"]);
    let road = &road_model_pass(&v)["fitted_road"];
    assert_eq!(road["shape"], "two-slope", "{road}");
    let value = |k: &str| road[k].as_f64().unwrap();
    assert!((value("waviness") - 2.0).abs() < 0.3, "{road}");
    assert!((value("waviness_low") - 3.5).abs() < 0.5, "{road}");
    assert!(
        (0.18..0.35).contains(&value("break_cycles_per_m")),
        "{road}"
    );
    let text = stdout(&bumpstop(&identify_corners_args(
        &csv,
        "20",
        &["--no-plots"],
    )));
    assert!(text.contains("road spectrum: waviness"), "{text}");
    assert!(text.contains("cycles/m"), "{text}");
    let held = identify_corners_told(&csv, "20", &["--iso-road", "--no-plots"]);
    assert!(road_model_pass(&held)["fitted_road"].is_null(), "{held}");
}

#[test]
fn a_fitted_delay_takes_a_rough_speed_to_the_right_modes_and_the_true_speed() {
    // A healthy car at 20 km/h, told 19 or 21 km/h (the rear delay 5 % off): the fit finds the
    // delay, the speed it implies is 20 km/h and the body modes are the exact ones. Held at
    // the delay of a speed 1 % off, the fit bends the car instead.
    let dir = scratch("fit-delay");
    let scenario = scenario_file(
        &dir,
        "healthy.toml",
        "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nclass = \"B\"\nseed = 3\n",
    );
    let csv = dir.join("healthy.csv");
    simulate_linear(scenario.to_str().unwrap(), &csv);
    let exact: serde_json::Value =
        serde_json::from_str(&stdout(&bumpstop(&["modes", "--json"]))).unwrap();
    for told in ["19", "21"] {
        let v = identify_corners_told(&csv, told, &["--no-plots"]);
        let pass = road_model_pass(&v);
        let delay = &pass["fitted_delay"];
        let speed_kmh = delay["speed_mps"].as_f64().unwrap() * 3.6;
        let std_kmh = delay["speed_std_mps"].as_f64().unwrap() * 3.6;
        assert!((speed_kmh - 20.0).abs() < 0.04, "told {told}: {delay}");
        assert!(std_kmh > 0.0 && std_kmh < 0.04, "told {told}: {delay}");
        assert_eq!(delay["at_limit"], false, "told {told}: {delay}");
        // 5 % off: more than the 3 % a speed may be off before it is reported.
        assert_eq!(delay["speed_disagrees"], true, "told {told}: {delay}");
        assert!(
            (delay["given_s"].as_f64().unwrap() * told.parse::<f64>().unwrap() / 3.6 - 2.46).abs()
                < 1e-9,
            "{delay}"
        );
        for label in ["bounce", "pitch", "roll"] {
            let (found, truth) = (
                frequency_of(&pass["modes"], label),
                frequency_of(&exact["modes"], label),
            );
            assert!(
                (found / truth - 1.0).abs() < 0.005,
                "told {told}, {label}: {found} vs {truth}"
            );
        }
    }
    // 10 % off, the true delay lies just beyond the fit's range: the fit says so.
    let far = identify_corners_told(&csv, "18", &["--no-plots"]);
    assert_eq!(
        road_model_pass(&far)["fitted_delay"]["at_limit"],
        true,
        "{far}"
    );
    // 1 % off: within what a speedometer may be.
    let near = identify_corners_told(&csv, "20.2", &["--no-plots"]);
    assert_eq!(
        road_model_pass(&near)["fitted_delay"]["speed_disagrees"],
        false,
        "{near}"
    );
    let held = identify_corners_told(&csv, "20.2", &["--fixed-delay", "--no-plots"]);
    assert!(road_model_pass(&held)["fitted_delay"].is_null(), "{held}");
    let pitch =
        frequency_of(&held["modes"], "pitch") / frequency_of(&exact["modes"], "pitch") - 1.0;
    assert!(pitch > 0.05, "pitch {pitch} with the delay held 1 % off");
    // Holding the delay needs a speed.
    let o = bumpstop(&[
        "identify",
        "--input",
        csv.to_str().unwrap(),
        "--fixed-delay",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--fixed-delay: the record holds no speed")
    );
}
