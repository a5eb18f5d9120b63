//! `bumpstop detection`: the running verdict's campaign, a healthy drive and a failing one, run
//! as two shards and merged.

use super::*;

/// A short plan: one healthy drive (40 s watched) and the right rear spring losing 40 % at
/// 40 s, with 40 s windows every 10 s.
const PLAN: [&str; 20] = [
    "detection",
    "--hours",
    "0.011",
    "--watch-s",
    "40",
    "--shapes",
    "step",
    "--losses",
    "0.4",
    "--parts",
    "spring",
    "--corners",
    "RR",
    "--seeds",
    "1",
    "--window-s",
    "40",
    "--onset-s=40",
    "--load-drives",
    "0",
];

#[test]
fn a_campaign_in_two_shards_merges_into_its_false_alarms_and_its_time_to_detect() {
    let dir = scratch("detection");
    let shard = |k: usize| {
        let out = dir.join(format!("shard{k}"));
        let mut args = PLAN.to_vec();
        let (name, path) = (format!("{k}/2"), out.to_str().unwrap().to_string());
        args.extend(["--shard", &name, "-o", &path]);
        let o = bumpstop(&args);
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap())
                .unwrap();
        // The exit status says whether the shard met its targets.
        let missed = std::fs::read_to_string(out.join("junit.xml"))
            .unwrap()
            .contains("<failure");
        assert_eq!(
            o.status.success(),
            !missed,
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert_eq!(report["shard"], name.as_str());
        assert_eq!(
            report["results"].as_array().map(Vec::len),
            Some(1),
            "{report}"
        );
        out.join("report.json")
    };
    let (healthy, failing) = (shard(0), shard(1));
    let merged = dir.join("merged");
    stdout(&bumpstop(&[
        "merge",
        healthy.to_str().unwrap(),
        failing.to_str().unwrap(),
        "-o",
        merged.to_str().unwrap(),
    ]));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(merged.join("report.json")).unwrap())
            .unwrap();
    assert_eq!(r["format"], "bumpstop-detection-1");
    let results = r["results"].as_array().unwrap();
    assert_eq!(results.len(), 2, "{r}");
    let s = &r["summary"];
    // The healthy drive's windows from the first full one, 40 s of them.
    let hours = s["healthy"]["hours"].as_f64().unwrap();
    assert!((hours - 50.0 / 3600.0).abs() < 11.0 / 3600.0, "{hours}");
    let judged = &s["judged"][0];
    let alarm = &judged["alarm"];
    assert_eq!(alarm["component"], "spring", "{judged}");
    assert_eq!(alarm["corner"], "RR", "{judged}");
    assert!(alarm["time_s"].as_f64().unwrap() > 40.0, "{judged}");
    assert_eq!(judged["right"], true, "{judged}");
    // The settled window (after 80 s) holds the spring at its 60 %.
    let [fitted, truth] = [0, 1].map(|k| judged["settled"][k].as_f64().unwrap());
    assert_eq!(truth, 0.6);
    assert!((fitted - truth).abs() < 0.08, "{judged}");
    for f in ["junit.xml", "report.md", "roc.png", "delay.png"] {
        assert!(merged.join(f).exists(), "{f}");
    }
    let md = std::fs::read_to_string(merged.join("report.md")).unwrap();
    assert!(md.contains("| step −40 % | spring RR | 1 |"), "{md}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_bad_plan_is_one_line_naming_its_flag() {
    for (flag, value, says) in [
        ("--losses", "1.5", "--losses: expected fractions in (0, 1)"),
        ("--onset-s", "30", "--onset-s: expected at least one window"),
        ("--window-s", "5", "--window-s: expected at least"),
        ("--hours=-1", "", "--hours: expected hours ≥ 0"),
    ] {
        let mut args = vec!["detection", flag, "-o", "/nonexistent/x"];
        if !value.is_empty() {
            args.insert(2, value);
        }
        let o = bumpstop(&args);
        assert_eq!(o.status.code(), Some(1), "{flag}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(says), "{flag}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
}

/// Stopped with Ctrl-C during its first drive, the campaign finishes that drive, keeps it, says
/// so and exits 1; `--resume` runs only the rest.
#[test]
fn an_interrupted_campaign_keeps_its_drives_and_resumes() {
    let dir = scratch("detection-resume");
    let out = dir.join("out");
    let args = [
        "detection",
        "--hours",
        "0.011",
        "--watch-s",
        "20",
        "--seeds",
        "0",
        "--load-drives",
        "0",
        "--window-s",
        "40",
        "--onset-s",
        "40",
        "-o",
        out.to_str().unwrap(),
    ];
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_bumpstop"))
        .args(args)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let report = out.join("report.json");
    // Well into the first drive (the handler is installed before it starts).
    std::thread::sleep(std::time::Duration::from_secs(2));
    assert!(!report.exists(), "the first drive ended within 2 s");
    // SAFETY: signalling a child this test started.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("interrupted after 1 of 2 drives") && err.contains("--resume"),
        "{err}"
    );
    let kept: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(kept["results"].as_array().unwrap().len(), 1);
    let first = kept["results"][0].clone();
    let mut resumed = args.to_vec();
    resumed.push("--resume");
    let o = bumpstop(&resumed);
    let after: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let results = after["results"].as_array().unwrap();
    assert_eq!(results.len(), 2, "{}", String::from_utf8_lossy(&o.stderr));
    // The kept drive is the one run before, not run again.
    assert_eq!(results[0], first);
    assert_eq!(results[1]["drive"]["index"], 1);
    std::fs::remove_dir_all(&dir).ok();
}
