//! `bench physics`, `bench modal` and `bench render`.

use super::*;

#[test]
fn physics_benchmark_prints_real_time_factors() {
    let o = bumpstop(&[
        "bench",
        "physics",
        "--scenario",
        "bump-20kmh",
        "--seconds",
        "0.5",
        "--integrator",
        "rk4",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let f = &v["figures"][0];
    assert_eq!(f["integrator"], "rk4");
    assert!(f["real_time_factor"].as_f64().unwrap() > 1.0);
    assert!(
        f["worst_frequency_error"].as_f64().unwrap() < 1e-3,
        "RK4 at 1 ms reproduces the modes"
    );
}

#[test]
fn modal_campaign_reports_plain_and_corrected_for_every_exact_mode() {
    let o = bumpstop(&[
        "bench",
        "modal",
        "--seeds",
        "2",
        "--duration-s",
        "60",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let rows = v["modes"].as_array().unwrap();
    assert_eq!(rows.len(), 21, "7 exact modes x 3 methods");
    assert!(
        rows.iter()
            .all(|r| r["seeds"] == 2 && r["found"].as_u64().unwrap() <= 2)
    );
    // The road-model fit finds the body modes in both seeds, within 1 % of the exact ones.
    for r in rows.iter().filter(|r| r["method"] == "road-model").take(3) {
        assert_eq!(r["found"], 2, "{r}");
        assert!(r["max_frequency_error"].as_f64().unwrap() < 0.01, "{r}");
        // Every seed's result is listed, and the worst one is the largest of them.
        let per_seed = r["per_seed"].as_array().unwrap();
        let seeds: Vec<u64> = per_seed
            .iter()
            .map(|p| p["seed"].as_u64().unwrap())
            .collect();
        assert_eq!(seeds, [1, 2], "{r}");
        let worst = per_seed
            .iter()
            .max_by(|a, b| {
                let e = |p: &&serde_json::Value| p["frequency_error"].as_f64().unwrap().abs();
                e(a).total_cmp(&e(b))
            })
            .unwrap();
        assert_eq!(r["worst_seed"], worst["seed"], "{r}");
        assert_eq!(
            worst["frequency_error"].as_f64().unwrap().abs(),
            r["max_frequency_error"].as_f64().unwrap()
        );
    }
    // The fitted delay is within 0.1 % of wheelbase/speed in both seeds.
    assert_eq!(v["delay"]["fitted"], 2, "{}", v["delay"]);
    assert!(v["delay"]["max_error"].as_f64().unwrap() < 1e-3);
    let o = bumpstop(&["bench", "modal", "--seeds", "0"]);
    assert_eq!(o.status.code(), Some(1));
    // Seeds never looked at: the campaign starts where it is told.
    let args = [
        "bench",
        "modal",
        "--seeds",
        "1",
        "--first-seed",
        "37",
        "--duration-s",
        "60",
        "--json",
    ];
    let v: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&args))).unwrap();
    let bounce = v["modes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["method"] == "road-model" && r["label"] == "bounce")
        .unwrap();
    assert_eq!(bounce["per_seed"][0]["seed"], 37, "{bounce}");
    let o = bumpstop(&["bench", "modal", "--first-seed", "0"]);
    assert_eq!(o.status.code(), Some(2), "clap's usage error");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--first-seed"), "{err}");
}

/// Road files as the campaign's roads: profiles exported from seeded roads and driven from
/// their files give the seeded campaign's figures; a file too short for the drive is refused,
/// naming it, before any record is made.
#[test]
fn modal_campaign_drives_road_files_as_it_drives_seeded_roads() {
    let dir = scratch("modal-files");
    let mut files = Vec::new();
    for seed in [37, 38] {
        let scenario = scenario_file(
            &dir,
            &format!("road-{seed}.toml"),
            &format!("speed_kmh = 20.0\nduration_s = 60.0\n[road]\nclass = \"B\"\nseed = {seed}\n"),
        );
        let csv = dir.join(format!("road-{seed}.csv"));
        export_road(&scenario, &csv);
        files.push(csv);
    }
    let bounce = |args: &[&str]| -> Vec<f64> {
        let v: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(args))).unwrap();
        let row = v["modes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["method"] == "road-model" && r["label"] == "bounce")
            .unwrap()
            .clone();
        row["per_seed"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["frequency_error"].as_f64().unwrap())
            .collect()
    };
    let base = [
        "bench",
        "modal",
        "--duration-s",
        "60",
        "--first-seed",
        "37",
        "--json",
    ];
    let seeded = bounce(&[&base[..], &["--seeds", "2"]].concat());
    let [a, b] = [0, 1].map(|i| files[i].to_str().unwrap());
    let from_files = bounce(&[&base[..], &["--road-file", a, "--road-file", b]].concat());
    assert_eq!(from_files.len(), 2);
    for (s, f) in seeded.iter().zip(&from_files) {
        assert!(
            (s - f).abs() < 1e-4,
            "seeded {seeded:?}, from files {from_files:?}"
        );
    }
    // Too short for 120 s at 20 km/h (727 m): refused, naming the file.
    let o = bumpstop(&["bench", "modal", "--duration-s", "120", "--road-file", a]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("road-37.csv") && err.contains("the drive needs"),
        "{err}"
    );
    let o = bumpstop(&["bench", "modal", "--seeds", "2", "--road-file", a]);
    assert_eq!(o.status.code(), Some(2), "clap's usage error");
}

#[test]
fn modal_campaign_told_a_wrong_speed_fits_the_delay_or_bends_the_car_when_held() {
    let campaign = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec![
            "bench",
            "modal",
            "--seeds",
            "1",
            "--duration-s",
            "60",
            "--speed-error",
            "0.05",
            "--json",
        ];
        args.extend_from_slice(extra);
        serde_json::from_str(&stdout(&bumpstop(&args))).unwrap()
    };
    let bounce = |v: &serde_json::Value| {
        v["modes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["method"] == "road-model" && r["label"] == "bounce")
            .unwrap()["max_frequency_error"]
            .as_f64()
            .unwrap()
    };
    // Told 21 km/h for a 20 km/h record: the fitted delay is the true one, bounce as exact.
    let fitted = campaign(&[]);
    assert!(
        fitted["delay"]["max_error"].as_f64().unwrap() < 1e-3,
        "{fitted}"
    );
    assert_eq!(fitted["delay"]["at_limit"], 0);
    assert!(bounce(&fitted) < 0.01, "{fitted}");
    // Held at the wrong speed's delay, the fit bends the car.
    let held = campaign(&["--fixed-delay"]);
    assert!(held["delay"].is_null(), "{held}");
    assert!(bounce(&held) > 0.02, "{held}");
    assert_eq!(held["model_failures"], serde_json::json!([]), "{held}");
    assert_eq!(
        fitted["corners_at_limit"],
        serde_json::json!([]),
        "{fitted}"
    );
    assert_eq!(fitted["unconverged"], serde_json::json!([]), "{fitted}");
    // Held 30 % off, seed by seed the fit fails or runs to the edge of its range; the campaign
    // goes on and says which seeds did which.
    let args = [
        "bench",
        "modal",
        "--seeds",
        "4",
        "--speed-error",
        "-0.3",
        "--fixed-delay",
        "--json",
    ];
    let wild: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&args))).unwrap();
    let failed: Vec<u64> = wild["model_failures"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            assert!(f["reason"].as_str().unwrap().contains("over-damped"), "{f}");
            f["seed"].as_u64().unwrap()
        })
        .collect();
    let found = wild["modes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["method"] == "road-model" && r["label"] == "bounce")
        .unwrap()["found"]
        .as_u64()
        .unwrap();
    assert_eq!(found + failed.len() as u64, 4, "{wild}");
    let edge = wild["corners_at_limit"].as_array().unwrap();
    assert!(
        edge.iter().all(|s| !failed.contains(&s.as_u64().unwrap())),
        "{wild}"
    );
    // Every seed is flagged: its fit refused, a parameter on the edge, or the dispersion far
    // above 1 (above 3 here; the right car reads about 1).
    let dispersed: Vec<u64> = wild["dispersions"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|d| d[1].as_f64().unwrap() > 3.0)
        .map(|d| d[0].as_u64().unwrap())
        .collect();
    for seed in 1..=4u64 {
        assert!(
            failed.contains(&seed)
                || edge.iter().any(|s| s.as_u64() == Some(seed))
                || dispersed.contains(&seed),
            "seed {seed} unflagged: {wild}"
        );
    }
    let o = bumpstop(&["bench", "modal", "--speed-error", "0.9"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--speed-error"));
}

#[test]
fn fault_campaign_compares_identified_changes_with_the_exact_ones() {
    let v: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&[
        "bench",
        "modal",
        "--seeds",
        "2",
        "--duration-s",
        "60",
        "--fault",
        "spring:RL:0.6",
        "--json",
    ])))
    .unwrap();
    assert_eq!(v["fault"], "spring:RL:0.6");
    let rows = v["shifts"].as_array().unwrap();
    assert_eq!(rows.len(), 21, "7 exact modes x 3 methods");
    // The exact changes come from the faulted reference model (`modes --fault`).
    let exact = |fault: Option<&str>| -> serde_json::Value {
        let mut args = vec!["modes", "--json"];
        if let Some(f) = fault {
            args.extend(["--fault", f]);
        }
        serde_json::from_str(&stdout(&bumpstop(&args))).unwrap()
    };
    let (healthy, faulted) = (exact(None), exact(Some("spring:RL:0.6")));
    for r in rows {
        let label = r["label"].as_str().unwrap();
        let f = |v: &serde_json::Value| {
            v["modes"]
                .as_array()
                .unwrap()
                .iter()
                .find(|m| m["label"] == label)
                .unwrap()["frequency_hz"]
                .as_f64()
                .unwrap()
        };
        let expected = f(&faulted) / f(&healthy) - 1.0;
        assert!(
            (r["exact_frequency_shift"].as_f64().unwrap() - expected).abs() < 1e-9,
            "{label}: {r}"
        );
        assert!(r["found"].as_u64().unwrap() <= 2);
    }
    // A softer spring lowers the lowest body mode the corner takes part in.
    assert!(
        rows.iter()
            .any(|r| r["exact_frequency_shift"].as_f64().unwrap() < -0.01)
    );
    // The road-model fit reproduces the body modes' changes: sign, and size within 0.5 points.
    for r in rows.iter().filter(|r| r["method"] == "road-model").take(3) {
        let (exact, found) = (
            r["exact_frequency_shift"].as_f64().unwrap(),
            r["mean_frequency_shift"].as_f64().unwrap(),
        );
        assert!((found - exact).abs() < 0.005, "{r}");
        if exact.abs() > 0.005 {
            assert_eq!(r["sign_agreement"], 1.0, "{r}");
        }
    }
    let o = bumpstop(&["bench", "modal", "--seeds", "1", "--fault", "spring:XX:0.6"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--fault"));
}

#[test]
fn render_benchmark_renders_stereo_pairs_through_egl_and_osmesa() {
    // Each GL twice in one process: a renderer alone, then one in the simulator's loop.
    for gl in ["egl", "osmesa"] {
        let o = bumpstop(&["bench", "render", "--seconds", "0.1", "--gl", gl, "--json"]);
        let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
        assert_eq!(
            (v["width"].as_u64(), v["height"].as_u64()),
            (Some(640), Some(480))
        );
        assert_eq!(v["frames"], 10, "frames at 0, 1/90, …, 9/90 s within 0.1 s");
        assert!(v["pairs_per_s"].as_f64().unwrap() > 1.0);
        assert_eq!(v["target_pairs_per_s"], 90.0, "the camera's rate");
        assert_eq!(v["gl"], gl);
        // The GL renderer obtained is named (Mesa's software one here, a GPU's where one is).
        assert!(!v["gl_renderer"].as_str().unwrap().is_empty(), "{v}");
    }
}

#[test]
fn verdict_benchmark_times_each_window_against_the_sensor_clock() {
    let o = bumpstop(&[
        "bench",
        "verdict",
        "--window-s",
        "40",
        "--watch-s",
        "20",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let w = &v["windows"][0];
    assert_eq!(w["window_s"], 40.0);
    // Windows at 40, 50 and 60 s, and the stream's last.
    let n = w["windows"].as_u64().unwrap();
    assert!((3..=4).contains(&n), "{w}");
    let (mean, factor) = (
        w["mean_s"].as_f64().unwrap(),
        w["real_time_factor"].as_f64().unwrap(),
    );
    assert!(mean > 0.0 && (factor * mean - 10.0).abs() < 1e-9, "{w}");
    assert!(w["max_s"].as_f64().unwrap() >= w["median_s"].as_f64().unwrap());
    let bad = bumpstop(&["bench", "verdict", "--window-s", "5"]);
    assert_eq!(bad.status.code(), Some(1));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("--window-s: expected at least"), "{err}");
}
