//! Dependencies point one way, models ← sensors ← bench, and the monitor side builds without
//! MuJoCo: checked over `cargo tree`, as the layer rules of ARCHITECTURE.md say.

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

#[test]
fn models_depend_on_nothing_of_ours_nor_on_mujoco() {
    let t = tree("bumpstop-models", &[]);
    for k in ["bumpstop-sensors", "bumpstop", "mujoco-rs"] {
        assert!(!depends_on(&t, k), "bumpstop-models must not depend on {k}");
    }
}

#[test]
fn sensors_do_not_depend_on_bench() {
    assert!(!depends_on(&tree("bumpstop-sensors", &[]), "bumpstop"));
}

#[test]
fn bench_without_the_sim_feature_has_no_mujoco() {
    let t = tree("bumpstop", &["--no-default-features"]);
    assert!(
        depends_on(&t, "bumpstop-sensors") && !depends_on(&t, "mujoco-rs"),
        "{t}"
    );
}
