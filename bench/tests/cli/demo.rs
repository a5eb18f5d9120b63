//! The demo, every command's help, and bad input.

use super::*;

#[test]
fn demo_runs_the_bump_through_the_bus_and_the_monitor_at_three_speeds() {
    let plots = scratch("demo-plots");
    let json: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&[
        "demo",
        "--json",
        "--plots",
        plots.to_str().unwrap(),
    ])))
    .unwrap();
    // Similar triangles: one axle 70 mm up lifts the mid-wheelbase camera by 35 mm. The
    // reference model's static answer differs only through its 45/55 load split on the springs.
    let quasi_static = json["quasi_static_mm"].as_f64().unwrap();
    assert!((quasi_static - 35.0).abs() < 1.0, "{quasi_static}");
    let runs = json["runs"].as_array().unwrap();
    let speeds: Vec<f64> = runs
        .iter()
        .map(|r| r["speed_kmh"].as_f64().unwrap())
        .collect();
    assert_eq!(speeds, [5.0, 10.0, 20.0]);
    for r in runs {
        let truth = r["truth_peak_mm"].as_f64().unwrap();
        assert!(truth > quasi_static && truth < 70.0, "{r}");
        // The target with the ideal IMU: peak error ≤ 1 mm, RMS ≤ 0.5 mm.
        for method in ["exact", "vision"] {
            let m = &r["methods"][method];
            assert!(
                m["peak_error_mm"].as_f64().unwrap().abs() <= 1.0,
                "{method}: {r}"
            );
            assert!(m["rms_error_mm"].as_f64().unwrap() <= 0.5, "{method}: {r}");
        }
        assert!(
            r["methods"]["paper"]["rms_error_mm"].as_f64().is_some(),
            "{r}"
        );
        assert!(r["pairs"].as_u64().unwrap() > 300, "{r}");
        let png = plots.join(format!("bump-{}kmh.png", r["speed_kmh"].as_f64().unwrap()));
        assert!(
            std::fs::metadata(&png).unwrap().len() > 10_000,
            "{}",
            png.display()
        );
    }
}

#[test]
fn bad_input_gives_one_line_naming_file_and_key_and_writes_nothing() {
    let dir = scratch("bad");
    let base = "speed_kmh = 10.0\nduration_s = 2.0\n";
    let cases = [
        (
            "unknown.toml",
            format!("{base}wheels = 4\n"),
            "unknown.toml:3: wheels: unknown field `wheels`",
        ),
        (
            "type.toml",
            "speed_kmh = \"x\"\nduration_s = 2.0\n".to_string(),
            "type.toml:1: speed_kmh: invalid type",
        ),
        (
            "ratio.toml",
            format!("{base}[[faults]]\ncomponent = \"damper\"\ncorner = \"FL\"\nratio = 0.0\n"),
            "ratio.toml: faults[0].ratio: expected a ratio in (0, 1.5]",
        ),
        (
            "preset.toml",
            format!("preset = \"tank\"\n{base}"),
            "preset.toml: preset: unknown preset `tank`",
        ),
    ];
    for (name, text, expected) in cases {
        let path = scenario_file(&dir, name, &text);
        let out = dir.join(format!("{name}.xml"));
        let o = bumpstop(&[
            "export",
            "mjcf",
            "--scenario",
            path.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert_eq!(err.lines().count(), 1, "{name}: one line: {err}");
        assert!(
            err.contains(&format!("{}/{expected}", dir.display())),
            "{name}: {err}"
        );
        assert!(!out.exists(), "{name}: nothing written");
    }
    let o = bumpstop(&[
        "export",
        "mjcf",
        "--scenario",
        "/no/such/file.toml",
        "-o",
        dir.join("x.xml").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/no/such/file.toml: cannot read"));
    let o = bumpstop(&["modes", "--fault", "spring:RR:2"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr)
            .contains("--fault: spring:RR:2: expected a ratio in (0, 1.5]")
    );
    let o = bumpstop(&["modes", "--preset", "sporty"]);
    assert_eq!(o.status.code(), Some(1));
    let o = bumpstop(&[
        "export",
        "mjcf",
        "--scenario",
        "bump-5kmh",
        "-o",
        "/no/such/dir/out.xml",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("does not exist"));
}

#[test]
fn every_command_has_help() {
    for args in [
        &["--help"][..],
        &["demo", "--help"],
        &["modes", "--help"],
        &["export", "mjcf", "--help"],
        &["export", "euroc", "--help"],
        &["sim", "--help"],
        &["record", "--help"],
        &["replay", "--help"],
        &["recover", "--help"],
        &["monitor", "--help"],
        &["bench", "monitor", "--help"],
        &["identify", "--help"],
        &["simulate-linear", "--help"],
        &["bench", "physics", "--help"],
        &["bench", "render", "--help"],
        &["bench", "bus", "--help"],
        &["bench", "faults", "--help"],
        &["bench", "ssi", "--help"],
        &["bench", "modal", "--help"],
        &["diagnose", "--help"],
        &["baseline", "--help"],
        &["validate", "--help"],
        &["merge", "--help"],
        &["sweep", "--help"],
    ] {
        let text = stdout(&bumpstop(args));
        assert!(text.contains("Usage:"), "{args:?}: {text}");
    }
}
