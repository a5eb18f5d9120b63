//! Dependencies point one way — models ← transport ← sensors; transport ← monitor ← diagnosis;
//! models ← modal ← diagnosis; all of them ← harness ← bumpstop — and the monitor builds without
//! MuJoCo, the sources or the command line: checked over `cargo tree`, as ARCHITECTURE.md says.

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

/// Each crate of ours and what it must never depend on (directly or through others). The
/// arrows point one way, as the module doc says.
const FORBIDDEN: &[(&str, &[&str])] = &[
    (
        "bumpstop-models",
        &[
            "bumpstop-transport",
            "bumpstop-sensors",
            "bumpstop-monitor",
            "bumpstop-modal",
            "bumpstop-diagnosis",
            "bumpstop-harness",
            "bumpstop",
            "mujoco-rs",
            "zenoh",
        ],
    ),
    (
        "bumpstop-transport",
        &[
            "bumpstop-sensors",
            "bumpstop-monitor",
            "bumpstop-modal",
            "bumpstop-diagnosis",
            "bumpstop-harness",
            "bumpstop",
            "mujoco-rs",
            "opencv",
            "clap",
        ],
    ),
    (
        "bumpstop-sensors",
        &[
            "bumpstop-monitor",
            "bumpstop-modal",
            "bumpstop-diagnosis",
            "bumpstop-harness",
            "bumpstop",
            "clap",
            "plotters",
        ],
    ),
    (
        "bumpstop-monitor",
        &[
            "bumpstop-sensors",
            "bumpstop-modal",
            "bumpstop-diagnosis",
            "bumpstop-harness",
            "bumpstop",
            "mujoco-rs",
            "clap",
            "plotters",
            "indicatif",
            "ctrlc",
        ],
    ),
    (
        "bumpstop-modal",
        &[
            "bumpstop-transport",
            "bumpstop-sensors",
            "bumpstop-monitor",
            "bumpstop-diagnosis",
            "bumpstop-harness",
            "bumpstop",
            "mujoco-rs",
            "opencv",
            "zenoh",
            "clap",
            "plotters",
            "anyhow",
        ],
    ),
    (
        "bumpstop-diagnosis",
        &[
            "bumpstop-sensors",
            "bumpstop-harness",
            "bumpstop",
            "mujoco-rs",
            "clap",
            "plotters",
            "indicatif",
        ],
    ),
    (
        "bumpstop-harness",
        &["bumpstop", "clap", "indicatif", "ctrlc"],
    ),
];

/// What a crate must not use itself, though a dependency may (Zenoh brings anyhow): the
/// system under test reports typed errors.
const FORBIDDEN_DIRECT: &[(&str, &[&str])] = &[
    ("bumpstop-monitor", &["anyhow"]),
    ("bumpstop-transport", &["anyhow"]),
];

#[test]
fn every_crate_keeps_off_what_its_layer_forbids() {
    for (package, forbidden) in FORBIDDEN {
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
