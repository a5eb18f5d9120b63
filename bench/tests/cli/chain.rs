//! `identify` through the whole chain: MuJoCo on a road (generated, an OpenCRG surface, a CSV
//! profile), the projected camera and consumer IMU recorded, the monitor run over the recording;
//! the healthy car must come out.

use super::*;

#[test]
fn a_consumer_imu_road_drive_identifies_the_healthy_car_through_the_monitor() {
    // The chain as a user runs it: a class-B road at 20 km/h, projected camera, consumer IMU,
    // recorded; `identify` runs the monitor over the recording (z from `exact`) and takes the
    // gyro's rates. The healthy car must come out: each body mode within its own 99.9 %
    // interval (3.29 of its reported standard errors) and every spring and damper ratio too.
    let dir = scratch("chain");
    let scenario = scenario_file(
        &dir,
        "road.toml",
        "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nclass = \"B\"\nseed = 31\n\
         [camera]\nmode = \"projected\"\n[imu]\nprofile = \"consumer\"\nseed = 5\n",
    );
    assert_the_healthy_car(&driven_and_identified(&scenario, &dir.join("road.mcap")));
}

/// `scenario` driven into the recording `run` (no bus), then `identify --json` on it at 20
/// km/h through the monitor.
fn driven_and_identified(scenario: &std::path::Path, run: &std::path::Path) -> serde_json::Value {
    stdout(&sim_to_mcap(scenario.to_str().unwrap(), run, &[]));
    serde_json::from_str(&stdout(&bumpstop(&[
        "identify",
        "--input",
        run.to_str().unwrap(),
        "--speed-kmh",
        "20",
        "--no-plots",
        "--json",
    ])))
    .unwrap()
}

/// The healthy car out of `identify`'s report `v`: each body mode within its own 99.9 %
/// interval (3.29 of its reported standard errors) and 3 %, and every spring and damper ratio's
/// 99.9 % interval holding 1.
fn assert_the_healthy_car(v: &serde_json::Value) {
    assert_eq!(v["method"], "road-model", "{v}");
    let exact =
        bumpstop_models::Scenario::from_toml("speed_kmh = 20.0\nduration_s = 1.0\n", "nominal")
            .unwrap()
            .reference()
            .modes();
    for label in ["bounce", "pitch", "roll"] {
        let m = v["modes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|m| m["label"] == label)
            .unwrap_or_else(|| panic!("no {label}: {v}"));
        let truth = exact.iter().find(|e| e.label.name() == label).unwrap();
        let f = m["frequency_hz"].as_f64().unwrap();
        let sd = m["frequency_std_hz"].as_f64().unwrap();
        let error = f / truth.frequency_hz - 1.0;
        assert!(
            (f - truth.frequency_hz).abs() < 3.29 * sd && error.abs() < 0.03,
            "{label}: {:+.2} % (sd {:.2} %)",
            error * 100.0,
            sd / truth.frequency_hz * 100.0
        );
    }
    let pass = v["passes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["method"] == "road-model")
        .unwrap();
    // Each spring and damper ratio's 99.9 % interval (the 95 % one widened × 3.29/1.96 in the
    // logarithm) holds the truth, 1.
    for kind in ["spring", "damper"] {
        let ratios = pass["corner_ratios"][kind].as_array().unwrap();
        let intervals = pass["corner_ratios"][format!("{kind}_ci95")]
            .as_array()
            .unwrap();
        for (r, ci) in ratios.iter().zip(intervals) {
            let (r, lo, hi) = (
                r.as_f64().unwrap(),
                ci[0].as_f64().unwrap(),
                ci[1].as_f64().unwrap(),
            );
            let half = (hi / lo).ln() / 2.0 * 3.29 / 1.96;
            assert!(r.ln().abs() < half, "{kind} ratio {r} [{lo}, {hi}]: {pass}");
        }
    }
}

#[test]
fn drives_on_an_opencrg_surface_and_a_csv_profile_identify_the_healthy_car_through_the_monitor() {
    // The chain on roads from files: a surface written by ASAM's OpenCRG writer (class B, 800 m)
    // and a CSV profile exported from a seeded class-B road; projected camera, consumer IMU.
    let dir = scratch("chain-files");
    let o = support::reference_python(
        "crg_reference.py",
        &[
            dir.as_os_str(),
            "1.46".as_ref(),
            "11".as_ref(),
            "800".as_ref(),
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let seeded = scenario_file(
        &dir,
        "seeded.toml",
        "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nclass = \"B\"\nseed = 47\n",
    );
    export_road(&seeded, &dir.join("profile.csv"));
    for file in ["road.KRBI.crg", "profile.csv"] {
        let scenario = scenario_file(
            &dir,
            &format!("{file}.toml"),
            &format!(
                "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nfile = \"{file}\"\n\
                 [camera]\nmode = \"projected\"\n[imu]\nprofile = \"consumer\"\nseed = 5\n"
            ),
        );
        let v = driven_and_identified(&scenario, &dir.join(format!("{file}.mcap")));
        eprintln!("{file}: {}", v["modes"]);
        assert_the_healthy_car(&v);
    }
}
