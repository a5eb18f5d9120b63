//! The `bumpstop` binary as a user runs it: real subprocesses, real files, real MuJoCo.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod support;

fn bumpstop(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_bumpstop"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn stdout(o: &Output) -> String {
    assert!(
        o.status.success(),
        "failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout.clone()).unwrap()
}

/// `sim --scenario SCENARIO --no-bus --record PATH EXTRA…`: a run recorded to MCAP, no bus.
fn sim_to_mcap(scenario: &str, path: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["sim", "--scenario", scenario, "--no-bus", "--record"];
    args.push(path.to_str().unwrap());
    args.extend_from_slice(extra);
    bumpstop(&args)
}

/// `bumpstop monitor --input RUN --json` with `extra` arguments, its report parsed.
fn monitor_json(run: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["monitor", "--input", run.to_str().unwrap(), "--json"];
    args.extend_from_slice(extra);
    serde_json::from_str(&stdout(&bumpstop(&args))).unwrap()
}

fn scratch(name: &str) -> PathBuf {
    support::remove_stale_scratch("bumpstop-cli", name);
    let dir = std::env::temp_dir().join(format!("bumpstop-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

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
fn modes_json_lists_seven_labelled_modes_and_faults_move_them() {
    let parse = |args: &[&str]| -> serde_json::Value {
        serde_json::from_str(&stdout(&bumpstop(args))).unwrap()
    };
    let healthy = parse(&["modes", "--json"]);
    let modes = healthy["modes"].as_array().unwrap();
    let labels: std::collections::BTreeSet<&str> =
        modes.iter().map(|m| m["label"].as_str().unwrap()).collect();
    assert_eq!(labels.len(), 7);
    assert!(labels.contains("bounce") && labels.contains("wheel-hop RR"));
    assert!(modes[0]["shape"]["z"]["re"].is_f64());
    let pitch = |v: &serde_json::Value| {
        v["modes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|m| m["label"] == "pitch")
            .unwrap()["frequency_hz"]
            .as_f64()
            .unwrap()
    };
    let soft = parse(&["modes", "--fault", "spring:RR:0.6", "--json"]);
    assert!(pitch(&soft) < pitch(&healthy));
    let verbatim = parse(&["modes", "--preset", "paper-verbatim", "--json"]);
    let hop = verbatim["modes"].as_array().unwrap().last().unwrap()["frequency_hz"]
        .as_f64()
        .unwrap();
    assert!(
        hop < 8.0,
        "23 200 N/m tires put wheel hop near 5 Hz, got {hop}"
    );
}

#[test]
fn exported_mjcf_loads_in_mujoco() {
    let dir = scratch("mjcf");
    for name in ["bump-10kmh", "road-b-20kmh"] {
        let out = dir.join(format!("{name}.xml"));
        stdout(&bumpstop(&[
            "export",
            "mjcf",
            "--scenario",
            name,
            "-o",
            out.to_str().unwrap(),
        ]));
        let model =
            mujoco_rs::prelude::MjModel::from_xml(&out).unwrap_or_else(|e| panic!("{name}: {e:?}"));
        assert_eq!(model.ffi().ncam, 2, "two eyes");
        assert_eq!(model.ffi().nmocap, 4, "four road followers");
        assert_eq!(
            model.ffi().nv,
            8,
            "travel + bounce, pitch, roll + four wheels"
        );
    }
}

fn scenario_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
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

/// The reference model's response to `scenario` (file or built-in name), 5 % noise, as CSV.
fn simulate_linear(scenario: &str, csv: &Path) {
    stdout(&bumpstop(&[
        "simulate-linear",
        "--scenario",
        scenario,
        "--noise",
        "0.05",
        "-o",
        csv.to_str().unwrap(),
    ]));
}

/// `identify --json` on the corner accelerations of `csv`, driven at 20 km/h.
fn identify_corners(csv: &Path, extra: &[&str]) -> serde_json::Value {
    identify_corners_told(csv, "20", extra)
}

/// `identify` of the corner accelerations of `csv`, told the speed `kmh`.
fn identify_corners_args<'a>(csv: &'a Path, kmh: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec![
        "identify",
        "--input",
        csv.to_str().unwrap(),
        "--channels",
        "acc_FL,acc_FR,acc_RL,acc_RR",
        "--speed-kmh",
        kmh,
    ];
    args.extend_from_slice(extra);
    args
}

/// `identify --json` on the corner accelerations of `csv`, told the speed `kmh`.
fn identify_corners_told(csv: &Path, kmh: &str, extra: &[&str]) -> serde_json::Value {
    let args = identify_corners_args(csv, kmh, &[extra, &["--json"]].concat());
    serde_json::from_str(&stdout(&bumpstop(&args))).unwrap()
}

/// The road-model pass of `identify --json` output.
fn road_model_pass(v: &serde_json::Value) -> &serde_json::Value {
    v["passes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["method"] == "road-model")
        .expect("a road-model pass")
}

/// The methods of the passes of `identify --json` output, in order.
fn pass_methods(v: &serde_json::Value) -> Vec<&str> {
    v["passes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["method"].as_str().unwrap())
        .collect()
}

/// The frequency of the mode labelled `label` in a JSON list of modes.
fn frequency_of(modes: &serde_json::Value, label: &str) -> f64 {
    modes
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["label"] == label)
        .unwrap_or_else(|| panic!("{label} in {modes}"))["frequency_hz"]
        .as_f64()
        .unwrap()
}

#[test]
fn simulate_linear_writes_a_record_that_identify_reads() {
    let dir = scratch("linear");
    let csv = dir.join("road.csv");
    simulate_linear("road-b-20kmh", &csv);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("time,acc_FL,acc_FR,acc_RL,acc_RR,z,pitch,roll\n"));
    assert_eq!(text.lines().count(), 1 + 12_000, "120 s at 100 Hz");
    let v = identify_corners(&csv, &[]);
    assert_eq!(pass_methods(&v), ["plain", "road-corrected", "road-model"]);
    let passes = v["passes"].as_array().unwrap();
    // The plain pass finds the lowest body mode, whatever its bias: a cluster between 1 and 2 Hz.
    let plain = passes[0]["modes"].as_array().unwrap();
    assert!(
        plain
            .iter()
            .any(|m| (1.0..2.0).contains(&m["frequency_hz"].as_f64().unwrap())),
        "{v}"
    );
    // The headline is the road-model fit's: all seven modes, labelled, with intervals.
    assert_eq!(v["method"], "road-model");
    let modes = v["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 7, "{v}");
    assert!(
        modes
            .iter()
            .all(|m| m["label"].is_string() && m["frequency_ci95_hz"].as_f64().unwrap() > 0.0)
    );
}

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
    assert!(String::from_utf8_lossy(&o.stderr).contains("--channels: `zz` is not a channel"));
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

/// `identify --input PATH --speed-kmh 20 --no-plots`, all channels of the file.
fn identify_at_20_kmh(path: &Path) -> [&str; 6] {
    let input = path.to_str().unwrap();
    [
        "identify",
        "--input",
        input,
        "--speed-kmh",
        "20",
        "--no-plots",
    ]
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
            && err.contains("check --speed-kmh"),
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
    // pitch): the fit runs into the edge of the range or onto an over-damped car, and says so
    // either way.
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
        assert!(text.contains("on the edge of their range"), "{text}");
    } else {
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains("does not explain these spectra"), "{err}");
        assert!(text.contains("road-corrected"), "{text}");
    }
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
    // above 1 (6.8–9.5 measured; the right car reads 0.92–1.19).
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
fn render_benchmark_renders_stereo_pairs_through_egl() {
    let o = bumpstop(&["bench", "render", "--seconds", "0.1", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(
        (v["width"].as_u64(), v["height"].as_u64()),
        (Some(640), Some(480))
    );
    assert_eq!(v["frames"], 10, "frames at 0, 1/90, …, 9/90 s within 0.1 s");
    assert!(v["pairs_per_s"].as_f64().unwrap() > 1.0);
    assert_eq!(v["gl"], "egl");
}

#[test]
fn osmesa_renders_the_frames_egl_renders() {
    use bumpstop_transport::messages::{Image, decode};
    let dir = scratch("osmesa");
    let first_left = |gl: &str| {
        let path = dir.join(format!("{gl}.mcap"));
        stdout(&sim_to_mcap(
            "bump-10kmh",
            &path,
            &["--duration-s", "0.02", "--gl", gl],
        ));
        let bytes = std::fs::read(&path).unwrap();
        let m = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .find(|m| m.channel.topic == "bumpstop/camera/left/image_raw")
            .expect("a left image");
        decode::<Image>(&m.data).unwrap()
    };
    let (egl, osmesa) = (first_left("egl"), first_left("osmesa"));
    assert_eq!((osmesa.width, osmesa.height), (640, 480));
    let differ = egl
        .data
        .iter()
        .zip(&osmesa.data)
        .filter(|(a, b)| a.abs_diff(**b) > 8)
        .count();
    assert!(
        differ < egl.data.len() / 100,
        "{differ} of {} bytes differ by more than 8",
        egl.data.len()
    );
    let top = &osmesa.data[..3];
    assert!(top[2] > top[0] && top[2] > 150, "sky at the top: {top:?}");
}

#[test]
fn sim_records_images_camera_info_imu_and_truth_to_mcap() {
    use bumpstop_transport::messages::{CameraInfo, Image, Imu, decode};
    let dir = scratch("sim");
    let path = dir.join("run.mcap");
    stdout(&sim_to_mcap("bump-20kmh", &path, &["--duration-s", "0.2"]));
    let bytes = std::fs::read(&path).unwrap();
    let mut counts = std::collections::BTreeMap::<String, usize>::new();
    let mut last_imu_ns = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
        match m.channel.topic.as_str() {
            "bumpstop/camera/left/image_raw" => {
                let image: Image = decode(&m.data).unwrap();
                assert_eq!(
                    (
                        image.width,
                        image.height,
                        image.encoding.as_str(),
                        image.data.len()
                    ),
                    (640, 480, "rgb8", 640 * 480 * 3)
                );
            }
            "bumpstop/camera/right/camera_info" => {
                let info: CameraInfo = decode(&m.data).unwrap();
                assert!(info.p[3] < -180.0, "right eye P holds -fx*B: {}", info.p[3]);
            }
            "bumpstop/imu/data" => {
                let imu: Imu = decode(&m.data).unwrap();
                assert!(
                    m.log_time > last_imu_ns || last_imu_ns == 0,
                    "IMU in stamp order"
                );
                last_imu_ns = m.log_time;
                assert!((imu.linear_acceleration.z - 9.81).abs() < 0.5);
            }
            _ => {}
        }
    }
    // 0.2 s: IMU at 400 Hz, physics at 900 Hz, stereo at 90 Hz (t = 0, 1/90, …, 0.2 s).
    assert_eq!(counts["bumpstop/imu/data"], 80, "{counts:?}");
    assert_eq!(counts["bumpstop/truth/camera_pose"], 180);
    let pairs = counts["bumpstop/camera/left/image_raw"];
    assert_eq!(pairs, 19, "{counts:?}");
    for topic in [
        "bumpstop/camera/right/image_raw",
        "bumpstop/camera/left/camera_info",
        "bumpstop/camera/right/camera_info",
    ] {
        assert_eq!(counts[topic], pairs, "{topic}");
    }
    let o = bumpstop(&["sim", "--scenario", "bump-20kmh", "--no-bus"]);
    assert_eq!(o.status.code(), Some(2), "--no-bus needs --record");
    assert!(String::from_utf8_lossy(&o.stderr).contains("--record"));
    let o = sim_to_mcap("bump-20kmh", &path, &["--camera-rate-hz", "70"]);
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains(
            "--camera-rate-hz: expected a rate that divides the physics rate 900 Hz, got 70"
        ),
        "{e}"
    );
}

#[test]
fn euroc_export_lays_out_cameras_imu_and_ground_truth() {
    let dir = scratch("euroc");
    let mcap = dir.join("run.mcap");
    stdout(&sim_to_mcap("bump-20kmh", &mcap, &["--duration-s", "0.1"]));
    let out = dir.join("dataset");
    let _ = std::fs::remove_dir_all(&out);
    stdout(&bumpstop(&[
        "export",
        "euroc",
        mcap.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]));
    let mav = out.join("mav0");
    for cam in ["cam0", "cam1"] {
        let csv = std::fs::read_to_string(mav.join(cam).join("data.csv")).unwrap();
        let rows: Vec<&str> = csv.lines().skip(1).collect();
        assert_eq!(rows.len(), 10, "{cam}: 10 frames in 0.1 s at 90 Hz");
        let file = rows[0].split(',').nth(1).unwrap();
        let png = std::fs::read(mav.join(cam).join("data").join(file)).unwrap();
        assert!(png.starts_with(b"\x89PNG"));
        let yaml = std::fs::read_to_string(mav.join(cam).join("sensor.yaml")).unwrap();
        assert!(
            yaml.contains("intrinsics: [1422.2222222222222, 1422.2222222222222, 319.5, 239.5]"),
            "{yaml}"
        );
    }
    let cam1 = std::fs::read_to_string(mav.join("cam1/sensor.yaml")).unwrap();
    assert!(
        cam1.contains("-1.0, 0.0, 0.0, -0.065"),
        "right eye 65 mm to the right: {cam1}"
    );
    assert_eq!(
        std::fs::read_to_string(mav.join("imu0/data.csv"))
            .unwrap()
            .lines()
            .count(),
        41
    );
    assert_eq!(
        std::fs::read_to_string(mav.join("state_groundtruth_estimate0/data.csv"))
            .unwrap()
            .lines()
            .count(),
        91,
        "header + a pose per physics step at 900 Hz"
    );
    // A truncated recording is refused with a message and leaves nothing behind.
    let bytes = std::fs::read(&mcap).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let bad_out = dir.join("bad");
    let o = bumpstop(&[
        "export",
        "euroc",
        cut.to_str().unwrap(),
        "-o",
        bad_out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("corrupt or truncated MCAP"));
    assert!(!bad_out.exists() && !dir.join("bad.partial").exists());
}

#[test]
fn projected_camera_mode_feeds_the_monitor_without_rendering() {
    // The fast path: cone tips projected from the true pose with calibrated pixel noise; the
    // same monitor after the image stage meets the bump's accuracy target on them.
    let dir = scratch("projected");
    let run = dir.join("projected.mcap");
    stdout(&sim_to_mcap("bump-10kmh", &run, &["--camera", "projected"]));
    // Tips and camera info on the bus keys, no images: a small file.
    let size = std::fs::metadata(&run).unwrap().len();
    assert!(size < 5_000_000, "{size} bytes");
    let v = monitor_json(&run, &[]);
    assert_eq!(v["counts"]["pairs"].as_u64(), Some(730), "{v}");
    for method in ["exact", "vision"] {
        let m = &v[method];
        assert!(
            m["peak_error_mm"].as_f64().unwrap().abs() <= 1.0,
            "{method}: {v}"
        );
        assert!(m["rms_error_mm"].as_f64().unwrap() <= 0.5, "{method}: {v}");
    }
    // A bad mode names the key.
    sim_refuses_naming(
        &dir,
        "bad-mode.toml",
        "[camera]\nmode = \"painted\"\n",
        "mode",
    );
}

/// `sim` on a 1 s scenario with `tables` added fails with one line naming the file and `key`,
/// and writes nothing.
fn sim_refuses_naming(dir: &Path, name: &str, tables: &str, key: &str) {
    let bad = scenario_file(
        dir,
        name,
        &format!("speed_kmh = 10.0\nduration_s = 1.0\n{tables}"),
    );
    let out = dir.join("bad.mcap");
    let o = sim_to_mcap(bad.to_str().unwrap(), &out, &[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(!out.exists());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(name) && err.contains(key), "{err}");
}

#[test]
fn vision_estimates_a_camera_tilted_against_the_imu() {
    // The camera turned 0.3° nose up and 0.2° left side up on its bracket, the IMU level. An
    // IMU that states its tilt to 1e-5 rad leaves the mount to `vision`, which estimates it
    // with the markers' heights; `exact` takes the camera as calibrated, and the tilt is far
    // from negligible for it. A consumer IMU's stated 0.5° takes the mount into its tilt
    // error, and no mount is reported.
    let dir = scratch("camera-tilt");
    let (pitch, roll) = (0.3f64.to_radians() * 1e3, 0.2f64.to_radians() * 1e3);
    for imu in ["ideal", "consumer"] {
        let scenario = scenario_file(
            &dir,
            &format!("{imu}.toml"),
            &format!(
                "speed_kmh = 20.0\nduration_s = 3.0\n\
                 [bump]\nheight_m = 0.07\nlength_m = 2.0\nposition_m = 10.0\n\
                 [camera]\nmode = \"projected\"\ntilt_deg = [0.3, 0.2]\n\
                 [imu]\nprofile = \"{imu}\"\nseed = 7\n"
            ),
        );
        let run = dir.join(format!("{imu}.mcap"));
        stdout(&sim_to_mcap(scenario.to_str().unwrap(), &run, &[]));
        let v = monitor_json(&run, &[]);
        let rms = |m: &str| v[m]["rms_error_mm"].as_f64().unwrap();
        let mount = &v["camera_mount"];
        if imu == "ideal" {
            assert!(rms("vision") <= 0.5, "{v}");
            assert!(
                v["vision"]["peak_error_mm"].as_f64().unwrap().abs() <= 1.0,
                "{v}"
            );
            assert!(rms("exact") > 10.0, "{v}");
            for (angle, truth) in [("pitch", pitch), ("roll", roll)] {
                let got = mount[format!("{angle}_mrad")].as_f64().unwrap();
                let sd = mount[format!("{angle}_sd_mrad")].as_f64().unwrap();
                assert!(sd < 0.5, "{angle}: {mount}");
                assert!((got - truth).abs() < 3.29 * sd, "{angle} {truth}: {mount}");
            }
        } else {
            assert!(mount.is_null(), "{v}");
            assert!(rms("vision") <= 5.0, "{v}");
        }
    }
    // The family bench with tilted cameras: each case's mount against its drawn tilt.
    let text = stdout(&bumpstop(&[
        "bench",
        "bumps",
        "--cases",
        "2",
        "--imu",
        "ideal",
        "--camera-tilt-deg",
        "0.6",
    ]));
    assert!(
        text.contains("mount ideal: both angles inside their 90 % interval in 2 of 2 bumps"),
        "{text}"
    );
    let o = bumpstop(&["bench", "bumps", "--camera-tilt-deg", "11"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--camera-tilt-deg: expected 0 to 10"));
    // A tilt beyond a bracket's names the key.
    sim_refuses_naming(
        &dir,
        "bad-tilt.toml",
        "[camera]\ntilt_deg = [12.0, 0.0]\n",
        "camera.tilt_deg",
    );
}

#[test]
fn vision_finds_out_a_cone_standing_on_the_bump() {
    // A 92 mm x 2.3 m bump across a 5 m road: the cones 2.15 m to the side stand on it as it
    // passes under them, 92 mm above the others, and the nearest of them is the best measured.
    // Taken as level it pulled `vision` 20 mm off with an ideal IMU and 53 mm with a consumer
    // one; found out by its residuals, it keeps its own height.
    let dir = scratch("cone-on-bump");
    for (imu, bound_mm) in [("ideal", 1.0), ("consumer", 5.0)] {
        let scenario = scenario_file(
            &dir,
            &format!("{imu}.toml"),
            &format!(
                "preset = \"paper-verbatim\"\nspeed_kmh = 26.4\nduration_s = 2.73\n\
                 [bump]\nheight_m = 0.092\nlength_m = 2.33\nposition_m = 11.16\n\
                 [camera]\nmode = \"projected\"\n\
                 [scene]\nfirst_cone_m = 6.89\ncone_spacing_m = 3.51\ncone_lateral_m = 2.15\n\
                 road_width_m = 5.0\n[imu]\nprofile = \"{imu}\"\nseed = 1002\n"
            ),
        );
        let run = dir.join(format!("{imu}.mcap"));
        stdout(&sim_to_mcap(scenario.to_str().unwrap(), &run, &[]));
        let v = monitor_json(&run, &[]);
        let rms = v["vision"]["rms_error_mm"].as_f64().unwrap();
        assert!(rms < bound_mm, "{imu}: {v}");
    }
}

#[test]
fn vision_beats_imu_only_exact_with_a_consumer_imu() {
    // A consumer IMU's onboard filter tilts by milliradians (gyro drift, the bump's lever-arm
    // accelerations); at 5-15 m that is centimetres of height for `exact`. `vision` holds the
    // level cones to one height, which shows the tilt, and corrects it.
    let dir = scratch("consumer");
    for speed in [5.0, 20.0] {
        let scenario = scenario_file(
            &dir,
            &format!("consumer-{speed}.toml"),
            &format!(
                "speed_kmh = {speed}\nduration_s = {}\n[bump]\nheight_m = 0.07\nlength_m = 2.0\n\
                 position_m = 10.0\n[imu]\nprofile = \"consumer\"\n",
                81.0 / speed
            ),
        );
        let run = dir.join(format!("consumer-{speed}.mcap"));
        stdout(&sim_to_mcap(
            scenario.to_str().unwrap(),
            &run,
            &["--camera", "projected"],
        ));
        let monitor = |extra: &[&str]| monitor_json(&run, extra);
        let v = monitor(&["--marker-heights", "level"]);
        let rms = |m: &str| v[m]["rms_error_mm"].as_f64().unwrap();
        // The attitude from the gyro keeps the onboard filter's error out of the body modes,
        // not its lasting tilt: × range it still shows in `exact` (8.5 mm RMS at 5 km/h,
        // 3.5 mm at 20 km/h).
        assert!(rms("exact") > 2.0, "the IMU's tilt shows in exact: {v}");
        assert!(rms("vision") < 0.5 * rms("exact"), "{v}");
        assert!(rms("vision") < 6.0, "{v}");
        assert!(
            v["vision"]["peak_error_mm"].as_f64().unwrap().abs() < 3.0,
            "{v}"
        );
        // Markers of unknown heights: only changes of the tilt show; still a result.
        let unknown = monitor(&["--marker-heights", "unknown"]);
        assert!(
            unknown["vision"]["rms_error_mm"].as_f64().is_some(),
            "{unknown}"
        );
        // The cameras alone: the level markers give the whole tilt; nothing from the IMU.
        let cameras = monitor(&["--no-imu"]);
        assert!(
            cameras["exact"].is_null() && cameras["paper"].is_null(),
            "{cameras}"
        );
        assert_eq!(cameras["counts"]["imu"].as_u64(), Some(0), "{cameras}");
        // Each frame's tilt comes from that frame's markers alone: the output scatters by
        // about 3.5 mm from frame to frame (5 km/h), so its peak is the noise's largest
        // excursion; the RMS error is the figure (7.7 mm before a new marker had to be tried
        // before it entered the agreement — an offset of −6.9 mm — 3.5 mm after).
        let vision = &cameras["vision"];
        assert!(vision["rms_error_mm"].as_f64().unwrap() < 5.0, "{cameras}");
    }
    // Without the IMU, markers of unknown heights cannot give the tilt: refused by name.
    let run = dir.join("consumer-5.mcap");
    let o = bumpstop(&[
        "monitor",
        "--input",
        run.to_str().unwrap(),
        "--no-imu",
        "--marker-heights",
        "unknown",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--no-imu") && err.contains("level"), "{err}");
}

#[test]
fn projected_tips_land_where_the_renderer_draws_them() {
    // The projected mode's geometry against the renderer: the detector's centroids on rendered
    // frames sit on the noiseless projected tips within the noise the mode then adds.
    let v: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&[
        "bench",
        "projection",
        "--frames",
        "30",
        "--json",
    ])))
    .unwrap();
    assert!(v["tips"].as_u64().unwrap() > 150, "{v}");
    for (mean, sd, most) in [
        ("u_mean_px", "u_sd_px", 0.06),
        ("v_mean_px", "v_sd_px", 0.3),
    ] {
        assert!(v[mean].as_f64().unwrap().abs() < 0.05, "{v}");
        assert!(v[sd].as_f64().unwrap() < most, "{v}");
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
    // The command reads it: modes as JSON.
    let v: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&[
        "identify",
        "--input",
        run.to_str().unwrap(),
        "--z-from",
        "truth",
        "--segment-s",
        "5",
        "--no-plots",
        "--json",
    ])))
    .unwrap();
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
    // regression case) on which one model order's QR iteration used to cycle and end the
    // command: now that order falls back on a Schur decomposition (or is skipped, and named).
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
fn a_consumer_imu_road_drive_identifies_the_healthy_car_through_the_monitor() {
    // The chain as a user runs it: a class-B road at 20 km/h, projected camera, consumer IMU,
    // recorded; `identify` runs the monitor over the recording (z from `exact`) and takes the
    // gyro's rates. The healthy car must come out: each body mode within its own 99.9 %
    // interval (3.29 of its reported standard errors; sd 0.6 % over 20 campaign seeds) and
    // every spring and damper ratio too.
    let dir = scratch("chain");
    let scenario = scenario_file(
        &dir,
        "road.toml",
        "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nclass = \"B\"\nseed = 31\n\
         [camera]\nmode = \"projected\"\n[imu]\nprofile = \"consumer\"\nseed = 5\n",
    );
    let run = dir.join("road.mcap");
    stdout(&sim_to_mcap(scenario.to_str().unwrap(), &run, &[]));
    let v: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&[
        "identify",
        "--input",
        run.to_str().unwrap(),
        "--speed-kmh",
        "20",
        "--no-plots",
        "--json",
    ])))
    .unwrap();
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
        assert!(err.contains("check --speed-kmh"), "{err}");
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
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--speed-kmh"));
}

/// `diagnose --json` on the corner accelerations of `csv` (20 km/h), with `extra` arguments.
fn diagnose_corners(csv: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "diagnose",
        "--input",
        csv.to_str().unwrap(),
        "--speed-kmh",
        "20",
        "--channels",
        "acc_FL,acc_FR,acc_RL,acc_RR",
        "--json",
    ];
    args.extend_from_slice(extra);
    serde_json::from_str(&stdout(&bumpstop(&args))).unwrap()
}

/// A class-B road at 20 km/h for 120 s, seed `seed`, with `faults` (TOML `[[faults]]` tables).
fn road_scenario(dir: &Path, name: &str, seed: u32, faults: &str) -> PathBuf {
    scenario_file(
        dir,
        name,
        &format!(
            "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nclass = \"B\"\nseed = {seed}\n{faults}"
        ),
    )
}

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
    let v: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&[
        "diagnose",
        "--input",
        run.to_str().unwrap(),
        "--speed-kmh",
        "20",
        "--json",
    ])))
    .unwrap();
    assert_eq!(v["verdict"], "fault", "{v}");
    assert_eq!(v["component"], "spring", "{v}");
    assert_eq!(v["corner"], "RR", "{v}");
    let [lo, hi] = [0, 1].map(|i| v["ratio_interval"][i].as_f64().unwrap());
    assert!(lo < 0.7 && 0.7 < hi, "interval {lo}–{hi}");
    assert!((v["ratio"].as_f64().unwrap() - 0.7).abs() < 0.05, "{v}");
}

#[test]
fn validate_runs_a_suite_closed_loop_reports_it_and_shards_merge_to_the_same_report() {
    let dir = scratch("validate");
    // Corner accelerations (the reference model) keep this quick; one case through MuJoCo and
    // the monitor; one case that must fail (a tolerance no fit meets) without stopping the rest.
    let suite = scenario_file(
        &dir,
        "mini.toml",
        "name = \"mini\"\nseeds = [4]\nchannels = \"corners\"\n\
         [[cases]]\nname = \"healthy\"\nexpect = \"healthy\"\n\
         [[cases]]\nname = \"damper RR 70 %\"\nfaults = [\"damper:RR:0.7\"]\nexpect = \"fault\"\n\
         [[cases]]\nname = \"too strict\"\nfaults = [\"spring:RR:0.7\"]\nexpect = \"fault\"\n\
         degree_tolerance = 1e-6\n\
         [[cases]]\nname = \"monitor spring RR 70 %\"\nchannels = \"monitor\"\nimu = \"consumer\"\n\
         faults = [\"spring:RR:0.7\"]\nexpect = \"fault\"\n",
    );
    let run = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "validate",
            suite.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        bumpstop(&args)
    };
    let whole = dir.join("whole");
    let o = run(&whole, &[]);
    assert!(!o.status.success(), "a failed case fails the command");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("1 of 4 case(s) failed") && err.contains("too strict"),
        "{err}"
    );
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("damper RR 70 %") && text.contains("FAILED"),
        "{text}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(whole.join("report.json")).unwrap()).unwrap();
    let cases = report["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 4);
    let passed: Vec<bool> = cases.iter().map(|c| c["passed"] == true).collect();
    assert_eq!(passed, [true, true, false, true], "{report}");
    assert_eq!(cases[1]["runs"][0]["verdict"]["component"], "damper");
    assert_eq!(cases[3]["runs"][0]["verdict"]["corner"], "RR");
    // JUnit: one testcase per case, the failure with its reason, figures in system-out.
    let junit = std::fs::read_to_string(whole.join("junit.xml")).unwrap();
    assert_eq!(junit.matches("<testcase ").count(), 4);
    assert_eq!(junit.matches("<failure ").count(), 1);
    assert!(junit.contains("tests=\"4\" failures=\"1\""), "{junit}");
    assert!(junit.contains("<system-out>seed 4: pass"), "{junit}");
    let md = std::fs::read_to_string(whole.join("report.md")).unwrap();
    assert!(md.contains("| too strict **FAILED** |"), "{md}");
    assert!(whole.join("degree.png").exists());

    // Two shards and a merge give the same cases and verdicts.
    let mut shard_reports = Vec::new();
    for i in 0..2 {
        let out = dir.join(format!("shard{i}"));
        run(&out, &["--shard", &format!("{i}/2")]);
        shard_reports.push(out.join("report.json"));
    }
    let merged = dir.join("merged");
    let o = bumpstop(&[
        "merge",
        shard_reports[0].to_str().unwrap(),
        shard_reports[1].to_str().unwrap(),
        "-o",
        merged.to_str().unwrap(),
    ]);
    assert!(!o.status.success(), "the merged report has the failed case");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(merged.join("report.json")).unwrap())
            .unwrap();
    // The same verdicts; figures to 1e-6 (the last digits of a fit are not bit-reproducible).
    let strip = |v: &serde_json::Value| -> Vec<String> {
        v["cases"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| {
                let r = &c["runs"][0]["verdict"];
                format!(
                    "{} {} {} {} {} {:.6}",
                    c["name"],
                    c["passed"],
                    r["verdict"],
                    r["component"],
                    r["corner"],
                    r["ratio"].as_f64().unwrap_or(0.0)
                )
            })
            .collect()
    };
    assert_eq!(strip(&m), strip(&report));
    // Bad shard flags and a bad suite: one line, exit 1.
    for (extra, expected) in [
        (vec!["--shard", "2/2"], "--shard: expected 0 ≤ I < N"),
        (vec!["--shard", "x"], "--shard: expected I/N"),
    ] {
        let o = run(&dir.join("never"), &extra);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(expected), "{err}");
    }
    let bad = scenario_file(
        &dir,
        "bad.toml",
        "[[cases]]\nname = \"a\"\nexpect = \"maybe\"\n",
    );
    let o = bumpstop(&["validate", bad.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("cases[0].expect"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

#[test]
fn sweep_draws_the_modes_against_the_fault_size_and_checks_the_papers_findings() {
    let dir = scratch("sweep");
    let out = dir.join("sw");
    let text = stdout(&bumpstop(&[
        "sweep",
        "--fault",
        "damper:RR",
        "--ratios",
        "1.0,0.8,0.6",
        "-o",
        out.to_str().unwrap(),
    ]));
    assert!(text.contains("damper RR"), "{text}");
    assert!(out.join("sweep.png").exists());
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    let exact = v["exact"].as_array().unwrap();
    assert_eq!(exact.len(), 3);
    // Truth from `modes --fault`: the same reference model, asked directly.
    let modes: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&[
        "modes",
        "--fault",
        "damper:RR:0.6",
        "--json",
    ])))
    .unwrap();
    let pitch = |ms: &serde_json::Value| {
        ms.as_array()
            .unwrap()
            .iter()
            .find(|m| m["label"] == "pitch")
            .unwrap()["damping_ratio"]
            .as_f64()
            .unwrap()
    };
    assert!((pitch(&exact[2]["modes"]) - pitch(&modes["modes"])).abs() < 1e-12);
    let f: serde_json::Value =
        serde_json::from_str(&stdout(&bumpstop(&["sweep", "--findings", "--json"]))).unwrap();
    let findings = f["findings"].as_array().unwrap();
    assert!(findings.len() >= 6);
    for x in findings {
        assert!(
            x["agrees"].is_boolean() && !x["evidence"].as_str().unwrap().is_empty(),
            "{x}"
        );
    }
    let o = bumpstop(&["sweep", "--fault", "spring:XX"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown corner `XX`"));
}

#[test]
fn sweep_shards_merge_to_the_whole_sweep() {
    // Two ratios × two seeds on corner accelerations: 4 fitted runs, over 3 shards (0 and 3 on
    // shard 0, 1 on shard 1, 2 on shard 2), merged, equal the unsharded sweep's runs.
    let dir = scratch("sweep-shards");
    let sweep = |out: &Path, shard: Option<&str>| -> serde_json::Value {
        let mut args = vec![
            "sweep",
            "--fault",
            "spring:FL",
            "--ratios",
            "1.0,0.8",
            "--seeds",
            "2",
            "-o",
            out.to_str().unwrap(),
            "--json",
        ];
        if let Some(s) = shard {
            args.extend(["--shard", s]);
        }
        serde_json::from_str(&stdout(&bumpstop(&args))).unwrap()
    };
    let whole = sweep(&dir.join("whole"), None);
    let mut files = Vec::new();
    for (i, runs) in [(0, 2), (1, 1), (2, 1)] {
        let out = dir.join(format!("shard-{i}"));
        let v = sweep(&out, Some(&format!("{i}/3")));
        assert_eq!(v["fitted"].as_array().unwrap().len(), runs, "{v}");
        files.push(out.join("sweep.json"));
    }
    let merged_dir = dir.join("merged");
    let mut args = vec!["merge"];
    let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    args.extend(names.iter().map(String::as_str));
    args.extend(["-o", merged_dir.to_str().unwrap()]);
    stdout(&bumpstop(&args));
    let merged: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(merged_dir.join("sweep.json")).unwrap())
            .unwrap();
    assert!(merged_dir.join("fitted.png").exists());
    let runs = |v: &serde_json::Value| -> Vec<(u64, f64, f64)> {
        v["fitted"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| {
                (
                    f["seed"].as_u64().unwrap(),
                    f["true_ratio"].as_f64().unwrap(),
                    f["fitted_ratio"].as_f64().unwrap(),
                )
            })
            .collect()
    };
    let (a, b) = (runs(&whole), runs(&merged));
    assert_eq!(a.len(), 4);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!((x.0, x.1), (y.0, y.1));
        assert!((x.2 - y.2).abs() < 1e-6, "{x:?} vs {y:?}");
    }
    // A shard missing, or one given twice, is refused by name.
    let o = bumpstop(&[
        "merge",
        &names[0],
        &names[1],
        "-o",
        dir.join("x").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("shard(s) 2/3 missing"));
    let o = bumpstop(&[
        "merge",
        &names[0],
        &names[0],
        "-o",
        dir.join("y").to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("given twice"));
}
