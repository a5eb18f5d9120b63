//! `calibrate` on stereo sets made outside the simulator's scene (`export calibration-views`):
//! each lens model against the truth the set was made with.

use super::*;

/// `export calibration-views --lens LENS --seed SEED`, then `calibrate --images` on it with
/// `model`; the report and the set's truth.
fn calibrated(
    name: &str,
    lens: &str,
    seed: &str,
    model: &[&str],
) -> (serde_json::Value, serde_json::Value) {
    let dir = scratch(name);
    let set = dir.join("set");
    stdout(&bumpstop(&[
        "export",
        "calibration-views",
        "--lens",
        lens,
        "--seed",
        seed,
        "-o",
        set.to_str().unwrap(),
    ]));
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(set.join("truth.json")).unwrap()).unwrap();
    let mut args = vec![
        "calibrate",
        "--images",
        set.to_str().unwrap(),
        "--board",
        "9x6",
        "--square-mm",
        "60",
        "-o",
    ];
    let out = dir.join("calib");
    args.push(out.to_str().unwrap());
    args.push("--json");
    args.extend_from_slice(model);
    let report: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&args))).unwrap();
    // The YAML states the model fitted.
    let yaml = std::fs::read_to_string(out.join("left.yaml")).unwrap();
    assert!(
        yaml.contains(&format!(
            "distortion_model: {}",
            report["distortion_model"].as_str().unwrap()
        )),
        "{yaml}"
    );
    (report, truth)
}

/// fx within 0.1 % in each eye and the baseline within 0.2 %; the unsynchronised pair
/// rejected by name, any other view rejected only for an error over the limit; only whole
/// views used.
fn assert_right(report: &serde_json::Value, truth: &serde_json::Value, model: &str) {
    assert_eq!(report["distortion_model"], model);
    for (e, eye) in ["left", "right"].iter().enumerate() {
        let fx = report["intrinsics"][e]["fx"].as_f64().unwrap();
        let want = truth[eye]["fx"].as_f64().unwrap();
        assert!(
            (fx / want - 1.0).abs() < 0.001,
            "{eye} fx {fx:.2} against {want:.2}"
        );
    }
    let (b, want) = (
        report["baseline_m"].as_f64().unwrap(),
        truth["baseline_m"].as_f64().unwrap(),
    );
    assert!(
        (b / want - 1.0).abs() < 0.002,
        "baseline {b} against {want}"
    );
    let kind = |name: &serde_json::Value| {
        truth["views"]
            .as_array()
            .unwrap()
            .iter()
            .find(|v| v["name"] == *name)
            .map(|v| v["kind"].as_str().unwrap().to_string())
            .unwrap()
    };
    let errors = report["view_errors"].as_array().unwrap();
    let rejected: Vec<&serde_json::Value> = errors.iter().filter(|v| v["used"] == false).collect();
    // The unsynchronised pair, where the board was found in both its eyes, is rejected.
    let unsynchronised_found = errors.iter().any(|v| kind(&v["name"]) == "unsynchronised");
    assert_eq!(
        rejected
            .iter()
            .any(|v| kind(&v["name"]) == "unsynchronised"),
        unsynchronised_found,
        "{}",
        report["views_rejected"]
    );
    assert!(rejected.len() <= 4, "{}", report["views_rejected"]);
    for v in rejected {
        let worst = v["left_rms_px"]
            .as_f64()
            .unwrap()
            .max(v["right_rms_px"].as_f64().unwrap());
        assert!(worst > 0.25, "{v}");
    }
    for v in errors.iter().filter(|v| v["used"] == true) {
        assert_eq!(kind(&v["name"]), "whole", "{v}");
    }
    assert!(
        report["views_used"].as_u64().unwrap() >= 20,
        "{}",
        report["views_used"]
    );
}

#[test]
fn a_wide_lens_from_outside_the_scene_calibrates_within_its_targets() {
    let (report, truth) = calibrated("wide", "wide", "1001", &["--k-coefficients", "3"]);
    assert_right(&report, &truth, "plumb_bob");
    // The board was moved across the image and tilted; its size in the image spans 16–40 px
    // squares, less than a full set wants, and the report says so.
    let c = &report["coverage"];
    for m in ["x", "y", "skew"] {
        assert!(c["progress"][m].as_f64().unwrap() >= 0.9, "{c}");
    }
    assert!(c["progress"]["size"].as_f64().unwrap() < 1.0, "{c}");
    assert_eq!(c["enough"], false, "{c}");
    assert!(c["more_views"][0].as_str().unwrap().contains("size"), "{c}");
}

#[test]
fn a_rational_lens_and_a_fisheye_calibrate_in_their_own_models() {
    let (report, truth) = calibrated("rational", "rational", "1002", &["--k-coefficients", "6"]);
    assert_right(&report, &truth, "rational_polynomial");
    assert_eq!(report["distortion"][0].as_array().unwrap().len(), 8);
    let (report, truth) = calibrated(
        "fisheye",
        "fisheye",
        "1003",
        &["--camera-model", "fisheye", "--k-coefficients", "4"],
    );
    assert_right(&report, &truth, "equidistant");
    assert_eq!(report["distortion"][0].as_array().unwrap().len(), 4);
}

#[test]
fn few_views_in_one_place_are_reported_as_not_enough_and_bad_models_are_refused() {
    let dir = scratch("calibrate-coverage");
    let set = dir.join("set");
    stdout(&bumpstop(&[
        "export",
        "calibration-views",
        "--seed",
        "1004",
        "--views",
        "8",
        "--partial",
        "0",
        "-o",
        set.to_str().unwrap(),
    ]));
    let out = dir.join("calib");
    let base = [
        "calibrate",
        "--images",
        set.to_str().unwrap(),
        "--square-mm",
        "60",
        "-o",
        out.to_str().unwrap(),
    ];
    let text = stdout(&bumpstop(&base));
    assert!(text.contains("coverage: X "), "{text}");
    assert!(text.contains("more views needed: "), "{text}");
    assert!(text.contains("rejected "), "{text}");
    // Refused before anything is written.
    let _ = std::fs::remove_dir_all(&out);
    for (extra, message) in [
        (
            &["--camera-model", "fisheye", "--k-coefficients", "5"][..],
            "--k-coefficients: 5; the fisheye model has at most 4",
        ),
        (
            &["--camera-model", "fisheye", "--zero-tangent-dist"][..],
            "--zero-tangent-dist: the fisheye model has no tangential terms",
        ),
    ] {
        let mut args = base.to_vec();
        args.extend_from_slice(extra);
        let o = bumpstop(&args);
        assert!(!o.status.success());
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(message), "{e}");
        assert!(!out.exists());
    }
    // The set's folder is never overwritten.
    let o = bumpstop(&["export", "calibration-views", "-o", set.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("exists"));
}
