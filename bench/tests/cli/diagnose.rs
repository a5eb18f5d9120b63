//! `diagnose` and `baseline`: the weak part, its degree, and loads that are not faults.

use super::*;

#[test]
fn diagnose_names_the_weak_part_and_its_degree_and_passes_the_healthy_car() {
    // The reference model's records (the vibration-sensor channel set, 5 % noise): a damper at
    // 70 % on one road, the healthy car on another.
    let dir = scratch("diagnose");
    let weak = dir.join("weak.csv");
    let healthy = dir.join("healthy.csv");
    let faults = "[[faults]]\ncomponent = \"damper\"\ncorner = \"RR\"\nratio = 0.7\n";
    simulate_linear(
        road_scenario(&dir, "weak.toml", 12, faults)
            .to_str()
            .unwrap(),
        &weak,
    );
    simulate_linear(
        road_scenario(&dir, "healthy.toml", 11, "")
            .to_str()
            .unwrap(),
        &healthy,
    );
    let check_fault = |v: &serde_json::Value| {
        assert_eq!(v["verdict"], "fault", "{v}");
        assert_eq!(v["component"], "damper", "{v}");
        assert_eq!(v["corner"], "RR", "{v}");
        let ratio = v["ratio"].as_f64().unwrap();
        let [lo, hi] = [0, 1].map(|i| v["ratio_interval"][i].as_f64().unwrap());
        assert!(
            (ratio - 0.7).abs() < 0.05 && lo < ratio && ratio < hi,
            "{v}"
        );
        assert!(hi - lo < 0.2, "a degree worth stating: {lo}–{hi}");
        assert!(v["statistic"].as_f64().unwrap() > v["threshold"].as_f64().unwrap());
        assert!(v["p_value"].as_f64().unwrap() < 0.05);
        assert!(v["reason"].is_null());
    };
    let v = diagnose_corners(&weak, &[]);
    check_fault(&v);
    assert_eq!(v["baseline"], "nominal");
    assert_eq!(v["candidates"].as_array().unwrap().len(), 12);
    assert_eq!(v["modal_signature"]["method"], "modal");
    let v = diagnose_corners(&healthy, &[]);
    assert_eq!(v["verdict"], "healthy", "{v}");
    assert!(v["statistic"].as_f64().unwrap() < v["threshold"].as_f64().unwrap());
    assert!(v["component"].is_null() && v["ratio"].is_null());
    // A baseline learnt from the healthy drive, the weak one against it.
    let file = dir.join("baseline.json");
    let text = stdout(&bumpstop(&[
        "baseline",
        "--input",
        healthy.to_str().unwrap(),
        "--speed-kmh",
        "20",
        "--channels",
        "acc_FL,acc_FR,acc_RL,acc_RR",
        "-o",
        file.to_str().unwrap(),
    ]));
    assert!(text.contains("from 1 drive(s)"), "{text}");
    let v = diagnose_corners(&weak, &["--baseline", file.to_str().unwrap()]);
    check_fault(&v);
    assert_eq!(v["baseline"], "learnt");
    // The text form says the same.
    let text = stdout(&bumpstop(&[
        "diagnose",
        "--input",
        weak.to_str().unwrap(),
        "--speed-kmh",
        "20",
        "--channels",
        "acc_FL,acc_FR,acc_RL,acc_RR",
    ]));
    assert!(
        text.contains("model-based (corner ratios): fault: damper RR"),
        "{text}"
    );
    assert!(text.contains("modal signature (ACS-SSI): "), "{text}");

    // Bad input: one line naming what is wrong, non-zero exit, nothing written.
    let empty = scenario_file(&dir, "empty.json", "");
    let wrong = scenario_file(&dir, "wrong.json", "{\"format\": \"bumpstop-baseline/1\"}");
    let cases: [(Vec<&str>, &str); 5] = [
        (
            vec!["--baseline", empty.to_str().unwrap()],
            "empty.json: empty",
        ),
        (
            vec!["--baseline", wrong.to_str().unwrap()],
            "wrong.json: not a baseline",
        ),
        (
            vec!["--false-alarm", "2"],
            "--false-alarm: expected a probability",
        ),
        (
            vec!["--max-dispersion=-1"],
            "--max-dispersion: expected a number > 0",
        ),
        // Learnt on corner accelerations, asked of the body channels.
        (
            vec![
                "--baseline",
                file.to_str().unwrap(),
                "--channels",
                "z,pitch,roll",
            ],
            "differ from the baseline's",
        ),
    ];
    for (extra, expected) in cases {
        let mut args = vec![
            "diagnose",
            "--input",
            weak.to_str().unwrap(),
            "--speed-kmh",
            "20",
        ];
        args.extend_from_slice(&extra);
        if !extra.contains(&"--channels") {
            args.extend_from_slice(&["--channels", "acc_FL,acc_FR,acc_RL,acc_RR"]);
        }
        let o = bumpstop(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{extra:?} passed");
        assert!(err.contains(expected), "{extra:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
    // A CSV record without a `speed_mps` column: without --speed-kmh it is refused before any
    // fit.
    let o = bumpstop(&["diagnose", "--input", weak.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("no `speed_mps` column"), "{err}");
    // The same record with the car's speed in a `speed_mps` column: read from it, the same
    // verdict as told. One that brakes from 20 to 16 km/h is refused, naming the column.
    let with_speed = |name: &str, speed: &dyn Fn(f64) -> f64| {
        let text = std::fs::read_to_string(&weak).unwrap();
        let mut lines = text.lines();
        let mut out = format!("{},speed_mps\n", lines.next().unwrap());
        for line in lines {
            let t: f64 = line.split(',').next().unwrap().parse().unwrap();
            out += &format!("{line},{}\n", speed(t));
        }
        let path = dir.join(name);
        std::fs::write(&path, out).unwrap();
        path
    };
    let steady = with_speed("weak-speed.csv", &|t| (20.0 + 0.01 * (t * 3.0).sin()) / 3.6);
    let corners = ["--channels", "acc_FL,acc_FR,acc_RL,acc_RR", "--json"];
    let mut args = vec!["diagnose", "--input", steady.to_str().unwrap()];
    args.extend_from_slice(&corners);
    let read: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&args))).unwrap();
    let told = diagnose_corners(&weak, &[]);
    assert_eq!(read["speed"]["from"], "recorded", "{read}");
    assert_eq!(read["speed"]["topic"], "column `speed_mps`", "{read}");
    for field in ["verdict", "component", "corner"] {
        assert_eq!(read[field], told[field], "{field}: {read}");
    }
    assert!((read["ratio"].as_f64().unwrap() - told["ratio"].as_f64().unwrap()).abs() < 1e-3);
    let braking = with_speed("weak-braking.csv", &|t| (20.0 - t / 30.0) / 3.6);
    let mut args = vec!["diagnose", "--input", braking.to_str().unwrap()];
    args.extend_from_slice(&corners);
    let o = bumpstop(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("column `speed_mps`") && err.contains("the speed changes from"),
        "{err}"
    );
    let missing = dir.join("none.csv");
    let out = dir.join("never.json");
    let o = bumpstop(&[
        "baseline",
        "--input",
        missing.to_str().unwrap(),
        "--speed-kmh",
        "20",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("none.csv"));
    assert!(!out.exists(), "nothing written");
}

/// On camera z with pitch and roll angles over a steep road (waviness 3) the tires are not
/// determined: `diagnose` holds them, says so, calls the healthy car healthy and still finds a
/// weak damper, against the preset and against a baseline learnt on the same channels.
#[test]
fn parts_the_channels_do_not_determine_are_not_tested() {
    let dir = scratch("undetermined");
    let steep = |name: &str, seed: u32, faults: &str| {
        let csv = dir.join(format!("{name}.csv"));
        let scenario = scenario_file(
            &dir,
            &format!("{name}.toml"),
            &format!(
                "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nclass = \"B\"\nseed = {seed}\n\
                 waviness = 3.0\n{faults}"
            ),
        );
        simulate_linear(scenario.to_str().unwrap(), &csv);
        csv
    };
    let healthy = [41, 42, 43].map(|seed| steep(&format!("healthy{seed}"), seed, ""));
    let weak = steep(
        "weak",
        44,
        "[[faults]]\ncomponent = \"damper\"\ncorner = \"RR\"\nratio = 0.6\n",
    );
    let diagnose = |csv: &Path, extra: &[&str]| diagnose_on(csv, "z,pitch,roll", extra);
    let tires_untested = |v: &serde_json::Value| {
        let untested: Vec<&str> = v["untested"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p.as_str().unwrap())
            .collect();
        assert!(untested.iter().any(|p| p.starts_with("tire")), "{v}");
        for c in v["candidates"].as_array().unwrap() {
            let part = format!(
                "{} {}",
                c["component"].as_str().unwrap(),
                c["corner"].as_str().unwrap()
            );
            assert!(!untested.contains(&part.as_str()), "{part} tested: {v}");
        }
    };
    let v = diagnose(&healthy[2], &[]);
    assert_eq!(v["verdict"], "healthy", "{v}");
    tires_untested(&v);
    let v = diagnose(&weak, &[]);
    assert_eq!(
        (&v["verdict"], &v["component"], &v["corner"]),
        (&"fault".into(), &"damper".into(), &"RR".into()),
        "{v}"
    );
    assert!((v["ratio"].as_f64().unwrap() - 0.6).abs() < 0.06, "{v}");
    tires_untested(&v);
    // A baseline learnt on these channels holds the tires too, and says so.
    let file = dir.join("baseline.json");
    let text = stdout(&bumpstop(&[
        "baseline",
        "--input",
        healthy[0].to_str().unwrap(),
        "--input",
        healthy[1].to_str().unwrap(),
        "--speed-kmh",
        "20",
        "--channels",
        "z,pitch,roll",
        "-o",
        file.to_str().unwrap(),
    ]));
    assert!(
        text.contains("tire    / preset (FL FR RL RR): not determined"),
        "{text}"
    );
    let b: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert!(!b["undetermined"].as_array().unwrap().is_empty(), "{b}");
    let learnt = ["--baseline", file.to_str().unwrap()];
    assert_eq!(diagnose(&healthy[2], &learnt)["verdict"], "healthy");
    let v = diagnose(&weak, &learnt);
    assert_eq!(
        (&v["verdict"], &v["component"], &v["corner"]),
        (&"fault".into(), &"damper".into(), &"RR".into()),
        "{v}"
    );
    tires_untested(&v);
}

#[test]
fn a_passenger_is_a_load_not_a_fault() {
    // The reference model's corner accelerations with 80 kg on the front right seat: to a fit
    // that holds the masses at the preset's the car departs from the nominal one far beyond
    // chance, yet no part does on its own; a load at the seat explains it.
    let dir = scratch("diagnose-load");
    let csv = dir.join("seat.csv");
    let loads = "[[loads]]\nmass_kg = 80.0\nx_m = 1.2\ny_m = -0.37\n";
    simulate_linear(
        road_scenario(&dir, "seat.toml", 2, loads).to_str().unwrap(),
        &csv,
    );
    let v = diagnose_corners(&csv, &[]);
    assert_eq!(v["verdict"], "healthy", "{v}");
    let departure = &v["departure"];
    assert!(
        departure["statistic"].as_f64().unwrap() > departure["threshold"].as_f64().unwrap(),
        "{v}"
    );
    let best = v["candidates"][0]["statistic"].as_f64().unwrap();
    let load = &v["load"];
    let within = |key: &str, truth: f64| {
        let [lo, hi] = [0, 1].map(|i| load[key][i].as_f64().unwrap());
        assert!(
            lo <= truth && truth <= hi,
            "{key} {lo}–{hi} misses {truth}: {v}"
        );
    };
    within("mass_interval_kg", 80.0);
    within("x_interval_m", 1.2);
    within("y_interval_m", 0.37);
    assert!(load["statistic"].as_f64().unwrap() > best, "{v}");
    assert!(
        v["reason"]
            .as_str()
            .unwrap()
            .contains("a load is not a fault"),
        "{v}"
    );
    // The healthy car on its own carries none.
    let healthy = dir.join("healthy.csv");
    simulate_linear(
        road_scenario(&dir, "healthy.toml", 2, "").to_str().unwrap(),
        &healthy,
    );
    let v = diagnose_corners(&healthy, &[]);
    assert_eq!(v["verdict"], "healthy", "{v}");
    assert!(v["load"].is_null(), "{v}");
}

#[test]
fn a_boot_load_the_car_alone_cannot_explain_is_fitted_on_it() {
    // The reference model's corner accelerations with 100 kg in the boot (pitch inertia 25 %
    // up): the twelve parts alone walk to an over-damped car, so the load is fitted on the
    // nominal car and the parts beside it — healthy, and a damper at 80 % found under the load.
    let dir = scratch("diagnose-boot");
    let boot = "[[loads]]\nmass_kg = 100.0\nx_m = 3.06\n";
    let load_within = |v: &serde_json::Value| {
        let load = &v["load"];
        for (key, truth) in [("mass_interval_kg", 100.0), ("x_interval_m", 3.06)] {
            let [lo, hi] = [0, 1].map(|i| load[key][i].as_f64().unwrap());
            assert!(lo <= truth && truth <= hi, "{key} {lo}–{hi}: {v}");
        }
        assert!(
            v["reason"]
                .as_str()
                .unwrap()
                .contains("which the car alone does not"),
            "{v}"
        );
    };
    let healthy = dir.join("boot.csv");
    simulate_linear(
        road_scenario(&dir, "boot.toml", 2, boot).to_str().unwrap(),
        &healthy,
    );
    let v = diagnose_corners(&healthy, &[]);
    assert_eq!(v["verdict"], "healthy", "{v}");
    load_within(&v);
    let weak = dir.join("weak.csv");
    let faults =
        format!("{boot}[[faults]]\ncomponent = \"damper\"\ncorner = \"FL\"\nratio = 0.8\n");
    simulate_linear(
        road_scenario(&dir, "weak.toml", 3, &faults)
            .to_str()
            .unwrap(),
        &weak,
    );
    let v = diagnose_corners(&weak, &[]);
    assert_eq!(
        (
            v["verdict"].as_str(),
            v["component"].as_str(),
            v["corner"].as_str()
        ),
        (Some("fault"), Some("damper"), Some("FL")),
        "{v}"
    );
    let [lo, hi] = [0, 1].map(|i| v["ratio_interval"][i].as_f64().unwrap());
    assert!(lo < 0.8 && 0.8 < hi, "{v}");
    load_within(&v);
}

#[test]
fn diagnose_finds_a_weak_spring_through_the_monitor_on_a_random_road() {
    // The whole chain: MuJoCo on a class-B road, projected camera, consumer IMU, the monitor's
    // `exact` z and the gyro rates, the road-model fit, the verdict against the nominal car.
    let dir = scratch("diagnose-chain");
    let scenario = scenario_file(
        &dir,
        "weak.toml",
        "speed_kmh = 20.0\nduration_s = 120.0\n[[faults]]\ncomponent = \"spring\"\n\
         corner = \"RR\"\nratio = 0.7\n[road]\nclass = \"B\"\nseed = 5\n\
         [camera]\nmode = \"projected\"\n[imu]\nprofile = \"consumer\"\nseed = 10005\n",
    );
    let run = dir.join("weak.mcap");
    stdout(&sim_to_mcap(scenario.to_str().unwrap(), &run, &[]));
    let diagnosis = |speed: &[&str]| -> serde_json::Value {
        let mut args = vec!["diagnose", "--input", run.to_str().unwrap(), "--json"];
        args.extend_from_slice(speed);
        serde_json::from_str(&stdout(&bumpstop(&args))).unwrap()
    };
    let given = diagnosis(&["--speed-kmh", "20"]);
    // Without --speed-kmh: the speed the simulator recorded on `vehicle/twist`.
    let recorded = diagnosis(&[]);
    for v in [&given, &recorded] {
        assert_eq!(v["verdict"], "fault", "{v}");
        assert_eq!(v["component"], "spring", "{v}");
        assert_eq!(v["corner"], "RR", "{v}");
        let [lo, hi] = [0, 1].map(|i| v["ratio_interval"][i].as_f64().unwrap());
        assert!(lo < 0.7 && 0.7 < hi, "interval {lo}–{hi}");
        assert!((v["ratio"].as_f64().unwrap() - 0.7).abs() < 0.05, "{v}");
        // The rear delay's speed agrees with the speed the fit ran at.
        let fitted = v["speed"]["fitted_kmh"].as_f64().unwrap();
        assert!((fitted / 20.0 - 1.0).abs() < 0.03, "{v}");
        assert_eq!(v["speed"]["disagrees"], false, "{v}");
    }
    assert_eq!(given["speed"]["from"], "given");
    assert_eq!(recorded["speed"]["from"], "recorded");
    assert_eq!(recorded["speed"]["topic"], "bumpstop/vehicle/twist");
    // MuJoCo holds the car at its speed to within 2e-6 of it (20.00004 km/h here).
    assert!((recorded["speed"]["kmh"].as_f64().unwrap() - 20.0).abs() < 1e-3);
    // As right as with it: the same ratio to the digits a speed 1e-6 off can move.
    let ratio = |v: &serde_json::Value| v["ratio"].as_f64().unwrap();
    assert!(
        (ratio(&given) - ratio(&recorded)).abs() < 1e-4,
        "{given} {recorded}"
    );
}
