//! Dependencies point one way (models ← transport ← sensors; transport ← monitor ← diagnosis;
//! models ← modal ← diagnosis; all of them ← harness ← bumpstop), and the lower layers keep off
//! the simulator, the bus and the command line: checked over `cargo tree`, as ARCHITECTURE.md
//! says.

use std::process::Command;

fn tree(package: &str, extra: &[&str]) -> String {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let out = Command::new(env!("CARGO"))
        .current_dir(root)
        .args([
            "tree",
            "--offline",
            "-e",
            "normal",
            "--prefix",
            "none",
            "-p",
            package,
        ])
        .args(extra)
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn depends_on(tree: &str, krate: &str) -> bool {
    tree.lines()
        .any(|l| l.split_whitespace().next() == Some(krate))
}

/// Our crates in layer order, each with the crates of ours it uses directly: the arrows of
/// ARCHITECTURE.md, and the only ones there are. Listed lowest first, so every arrow points up
/// the list and no circle can form.
const ARROWS: &[(&str, &[&str])] = &[
    ("bumpstop-models", &[]),
    ("bumpstop-transport", &["bumpstop-models"]),
    (
        "bumpstop-sensors",
        &["bumpstop-models", "bumpstop-transport"],
    ),
    (
        "bumpstop-monitor",
        &["bumpstop-models", "bumpstop-transport"],
    ),
    ("bumpstop-modal", &["bumpstop-models"]),
    (
        "bumpstop-diagnosis",
        &[
            "bumpstop-modal",
            "bumpstop-models",
            "bumpstop-monitor",
            "bumpstop-transport",
        ],
    ),
    (
        "bumpstop-harness",
        &[
            "bumpstop-diagnosis",
            "bumpstop-modal",
            "bumpstop-models",
            "bumpstop-monitor",
            "bumpstop-sensors",
            "bumpstop-transport",
        ],
    ),
    (
        "bumpstop",
        &[
            "bumpstop-diagnosis",
            "bumpstop-harness",
            "bumpstop-modal",
            "bumpstop-models",
            "bumpstop-monitor",
            "bumpstop-sensors",
            "bumpstop-transport",
        ],
    ),
];

/// Outside crates a layer keeps off, directly or through others: the models and the fit run
/// without the simulator or the bus, the monitor without MuJoCo or the command line.
const KEEPS_OFF: &[(&str, &[&str])] = &[
    ("bumpstop-models", &["mujoco-rs", "zenoh"]),
    ("bumpstop-transport", &["mujoco-rs", "opencv", "clap"]),
    ("bumpstop-sensors", &["clap", "plotters"]),
    (
        "bumpstop-monitor",
        &["mujoco-rs", "clap", "plotters", "indicatif", "ctrlc"],
    ),
    (
        "bumpstop-modal",
        &["mujoco-rs", "opencv", "zenoh", "clap", "plotters", "anyhow"],
    ),
    (
        "bumpstop-diagnosis",
        &["mujoco-rs", "clap", "plotters", "indicatif"],
    ),
    ("bumpstop-harness", &["clap", "indicatif", "ctrlc"]),
];

/// What a crate must not use itself, though a dependency may (Zenoh brings anyhow): the
/// libraries below the harness report typed errors.
const FORBIDDEN_DIRECT: &[(&str, &[&str])] = &[
    ("bumpstop-monitor", &["anyhow"]),
    ("bumpstop-transport", &["anyhow"]),
    ("bumpstop-diagnosis", &["anyhow"]),
];

/// The crates of ours that `package` uses directly.
fn ours_used_by(package: &str) -> Vec<String> {
    let mut used: Vec<String> = tree(package, &["--depth", "1"])
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|k| k.starts_with("bumpstop") && *k != package)
        .map(str::to_string)
        .collect();
    used.sort();
    used.dedup();
    used
}

#[test]
fn every_arrow_between_our_crates_is_a_listed_one() {
    for (i, (package, arrows)) in ARROWS.iter().enumerate() {
        let below: Vec<&str> = ARROWS[..i].iter().map(|(p, _)| *p).collect();
        for a in *arrows {
            assert!(below.contains(a), "{package} → {a} points down the layers");
        }
        let mut listed: Vec<String> = arrows.iter().map(|a| a.to_string()).collect();
        listed.sort();
        assert_eq!(ours_used_by(package), listed, "{package}'s arrows");
    }
}

#[test]
fn every_crate_keeps_off_what_its_layer_forbids() {
    for (package, forbidden) in KEEPS_OFF {
        let t = tree(package, &[]);
        for k in *forbidden {
            assert!(!depends_on(&t, k), "{package} must not depend on {k}");
        }
    }
}

#[test]
fn the_system_under_test_reports_typed_errors() {
    for (package, forbidden) in FORBIDDEN_DIRECT {
        let t = tree(package, &["--depth", "1"]);
        for k in *forbidden {
            assert!(!depends_on(&t, k), "{package} must not use {k} itself");
        }
    }
}

#[test]
fn bench_without_the_sim_feature_has_no_mujoco() {
    let t = tree("bumpstop", &["--no-default-features"]);
    assert!(
        depends_on(&t, "bumpstop-sensors") && !depends_on(&t, "mujoco-rs"),
        "{t}"
    );
}
