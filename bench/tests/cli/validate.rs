//! `validate`, `merge` and `sweep`: suites closed loop, shards and sweeps.

use super::*;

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

/// A suite whose scenario drives a measured profile (`[road] file`): every seed drives that
/// road, with its own noise; the healthy car passes and a weak damper is found on it.
#[test]
fn validate_runs_a_suite_on_a_road_from_a_file() {
    let dir = scratch("validate-file");
    let seeded = scenario_file(
        &dir,
        "seeded.toml",
        "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nclass = \"B\"\nseed = 61\n",
    );
    export_road(&seeded, &dir.join("road.csv"));
    scenario_file(
        &dir,
        "drive.toml",
        "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nfile = \"road.csv\"\n",
    );
    let suite = scenario_file(
        &dir,
        "file.toml",
        "name = \"file\"\nscenario = \"drive.toml\"\nseeds = [1, 2]\nchannels = \"corners\"\n\
         [[cases]]\nname = \"healthy\"\nexpect = \"healthy\"\n\
         [[cases]]\nname = \"damper RR 70 %\"\nfaults = [\"damper:RR:0.7\"]\nexpect = \"fault\"\n",
    );
    let out = dir.join("out");
    stdout(&bumpstop(&[
        "validate",
        suite.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let cases = report["cases"].as_array().unwrap();
    assert!(cases.iter().all(|c| c["passed"] == true), "{report}");
    let runs = cases[1]["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2, "{report}");
    assert!(
        runs.iter().all(|r| r["verdict"]["component"] == "damper"),
        "{report}"
    );
    // Two seeds, one road: the verdicts differ by their noise only.
    assert_ne!(
        runs[0]["verdict"]["ratio"], runs[1]["verdict"]["ratio"],
        "{report}"
    );
}
