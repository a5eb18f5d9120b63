//! `modes`, `export mjcf` and `simulate-linear`: the reference model and its records.

use super::*;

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
fn road_classifies_an_exported_profile_and_refuses_bad_files() {
    let dir = scratch("road");
    let csv = dir.join("road-c.csv");
    let png = dir.join("road-c.png");
    // 2.5 km of a class-C road of waviness 2.5.
    let scenario = dir.join("road-c.toml");
    std::fs::write(
        &scenario,
        "speed_kmh = 30.0\nduration_s = 300.0\n[road]\nclass = \"C\"\nseed = 5\nwaviness = 2.5\n",
    )
    .unwrap();
    export_road(&scenario, &csv);
    let json: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&[
        "road",
        csv.to_str().unwrap(),
        "--json",
        "--plot",
        png.to_str().unwrap(),
    ])))
    .unwrap();
    for t in json["tracks"].as_array().unwrap() {
        assert_eq!(t["class"], "C", "{t}");
        let w = t["waviness"].as_f64().unwrap();
        assert!((w - 2.5).abs() <= 0.1, "{t}");
    }
    assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
    let gap = dir.join("gap.csv");
    std::fs::write(
        &gap,
        "distance_m,left_m,right_m\n0,0,0\n0.1,0,0\n0.2,0,0\n0.9,0,0\n",
    )
    .unwrap();
    for (file, says) in [
        (gap.to_str().unwrap(), "a gap at 0.200 m"),
        ("/nonexistent/road.csv", "cannot read"),
    ] {
        let o = bumpstop(&["road", file]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains(file) && stderr.contains(says), "{stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    }
}

#[test]
fn a_road_from_a_file_drives_as_the_road_it_was_exported_from() {
    let dir = scratch("road-file");
    let csv = dir.join("b.csv");
    stdout(&bumpstop(&[
        "export",
        "road",
        "--scenario",
        "road-b-20kmh",
        "-o",
        csv.to_str().unwrap(),
    ]));
    let from_file = dir.join("from-file.toml");
    std::fs::write(
        &from_file,
        "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nfile = \"b.csv\"\n",
    )
    .unwrap();
    let (a, b) = (dir.join("generated.csv"), dir.join("file.csv"));
    for (scenario, out) in [("road-b-20kmh", &a), (from_file.to_str().unwrap(), &b)] {
        stdout(&bumpstop(&[
            "simulate-linear",
            "--scenario",
            scenario,
            "--noise",
            "0",
            "-o",
            out.to_str().unwrap(),
        ]));
    }
    let read = |p: &std::path::Path| -> Vec<Vec<f64>> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').filter_map(|f| f.parse().ok()).collect())
            .collect()
    };
    let (ra, rb) = (read(&a), read(&b));
    assert_eq!(ra.len(), rb.len());
    assert!(ra.len() > 10_000, "{} rows", ra.len());
    // The file holds the heights to 0.1 µm: the responses agree to a micro-fraction of their size.
    let scale = ra.iter().flatten().fold(0.0_f64, |m, v| m.max(v.abs()));
    let worst = ra
        .iter()
        .zip(&rb)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs()))
        .fold(0.0_f64, f64::max);
    assert!(worst <= 1e-4 * scale, "worst {worst} of {scale}");

    // A seeded family draws a road per seed: not from a file.
    let o = bumpstop(&[
        "bench",
        "modal",
        "--seeds",
        "1",
        "--scenario",
        from_file.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(0), "{stderr}");
    assert!(
        stderr.contains("must be random") && stderr.contains("b.csv"),
        "{stderr}"
    );

    // A profile too short for the drive, or given with a class, is one line naming it.
    let long = dir.join("long.toml");
    std::fs::write(
        &long,
        "speed_kmh = 20.0\nduration_s = 600.0\n[road]\nfile = \"b.csv\"\n",
    )
    .unwrap();
    let both = dir.join("both.toml");
    std::fs::write(
        &both,
        "speed_kmh = 20.0\nduration_s = 10.0\n[road]\nfile = \"b.csv\"\nclass = \"B\"\n",
    )
    .unwrap();
    for (scenario, says) in [
        (&long, "m of profile; the drive needs"),
        (&both, "no class or seed"),
    ] {
        let o = bumpstop(&[
            "simulate-linear",
            "--scenario",
            scenario.to_str().unwrap(),
            "-o",
            b.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_ne!(o.status.code(), Some(0), "{stderr}");
        assert!(
            stderr.contains("road.file") && stderr.contains(says),
            "{stderr}"
        );
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    }
}

#[test]
fn an_opencrg_surface_in_each_format_drives_as_opencrgs_own_reader_reads_it() {
    let dir = scratch("crg");
    // ASAM's writer makes the surface in each format; its reader gives the wheel paths of the
    // default car (track 1.46 m).
    let o = support::reference_python(
        "crg_reference.py",
        &[dir.as_os_str(), "1.46".as_ref(), "7".as_ref()],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |p: &std::path::Path| -> Vec<[f64; 2]> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| {
                let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
                [f[1], f[2]]
            })
            .collect()
    };
    let expected = read(&dir.join("expected.csv"));
    let first = expected[0];
    for format in ["LRFI", "LDFI", "KRBI", "KDBI"] {
        let crg = format!("road.{format}.crg");
        let scenario = scenario_file(
            &dir,
            &format!("{format}.toml"),
            &format!("speed_kmh = 20.0\nduration_s = 40.0\n[road]\nfile = \"{crg}\"\n"),
        );
        let csv = dir.join(format!("{format}.csv"));
        export_road(&scenario, &csv);
        // The drive starts level: each track less its first height.
        let got = read(&csv);
        assert_eq!(got.len(), expected.len(), "{format}");
        let worst = got
            .iter()
            .zip(&expected)
            .flat_map(|(g, e)| {
                [
                    (g[0] - (e[0] - first[0])).abs(),
                    (g[1] - (e[1] - first[1])).abs(),
                ]
            })
            .fold(0.0_f64, f64::max);
        assert!(worst < 1e-6, "{format}: {worst} m off OpenCRG's reader");
        let json: serde_json::Value = serde_json::from_str(&stdout(&bumpstop(&[
            "road",
            dir.join(&crg).to_str().unwrap(),
            "--json",
        ])))
        .unwrap();
        assert_eq!(json["samples"], 6000, "{format}");
    }
    // The reference model drives it.
    let response = dir.join("response.csv");
    stdout(&bumpstop(&[
        "simulate-linear",
        "--scenario",
        dir.join("KDBI.toml").to_str().unwrap(),
        "--noise",
        "0",
        "-o",
        response.to_str().unwrap(),
    ]));
    assert!(std::fs::read_to_string(&response).unwrap().lines().count() > 1000);
    // A surface narrower than the car, and one with modifiers, are named.
    let narrow = bumpstop(&[
        "road",
        dir.join("road.KDBI.crg").to_str().unwrap(),
        "--track-m",
        "3.2",
    ]);
    assert!(!narrow.status.success());
    let e = String::from_utf8_lossy(&narrow.stderr);
    assert!(
        e.contains("road.KDBI.crg") && e.contains("needs ±1.6 m"),
        "{e}"
    );
    let text = std::fs::read_to_string(dir.join("road.LRFI.crg")).unwrap();
    let mods = dir.join("mods.crg");
    std::fs::write(
        &mods,
        text.replacen("$ROAD_CRG\n", "$ROAD_CRG_MODS\nscale_z = 2\n$ROAD_CRG\n", 1),
    )
    .unwrap();
    let o = bumpstop(&["road", mods.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("$ROAD_CRG_MODS"));
}
