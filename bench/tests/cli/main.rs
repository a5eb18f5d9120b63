//! The `bumpstop` binary as a user runs it: real subprocesses, real files, real MuJoCo; one
//! module per command family, the helpers they share here.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

#[path = "../support/mod.rs"]
mod support;

mod bench;
mod calibrate;
mod chain;
mod demo;
mod detection;
mod diagnose;
mod identify;
mod models;
mod monitor;
mod sim;
mod validate;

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

fn scenario_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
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

/// `diagnose --json` on the corner accelerations of `csv` (20 km/h), with `extra` arguments.
fn diagnose_corners(csv: &Path, extra: &[&str]) -> serde_json::Value {
    diagnose_on(csv, "acc_FL,acc_FR,acc_RL,acc_RR", extra)
}

/// `diagnose --json` on `channels` of `csv` (20 km/h), with `extra` arguments.
fn diagnose_on(csv: &Path, channels: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "diagnose",
        "--input",
        csv.to_str().unwrap(),
        "--speed-kmh",
        "20",
        "--channels",
        channels,
        "--json",
    ];
    args.extend_from_slice(extra);
    serde_json::from_str(&stdout(&bumpstop(&args))).unwrap()
}

/// `export road`: the profile `scenario` drives, written to `csv`.
fn export_road(scenario: &Path, csv: &Path) {
    stdout(&bumpstop(&[
        "export",
        "road",
        "--scenario",
        scenario.to_str().unwrap(),
        "-o",
        csv.to_str().unwrap(),
    ]));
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
