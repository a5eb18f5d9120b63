//! The monitor over a seeded family of bumps (`bench bumps`).

use super::*;

/// The monitor over a seeded family of bumps, per IMU grade: median and worst error of `exact`
/// and `vision`, against the targets (ideal IMU ≤ 1 mm RMS, consumer `vision` ≤ 5 mm RMS on
/// every bump, `vision` never worse than `exact` by more than 1 mm with the ideal IMU).
pub(super) fn run(args: &crate::cli::BenchBumpsArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_harness::bump_family::{BumpCase, BumpRun, run_case, spread};
    if args.cases == 0 {
        anyhow::bail!("--cases: expected at least 1");
    }
    let camera = match args.camera {
        crate::cli::CameraArg::Rendered => "rendered",
        crate::cli::CameraArg::Projected => "projected",
    };
    if !(args.camera_tilt_deg.is_finite() && (0.0..=10.0).contains(&args.camera_tilt_deg)) {
        anyhow::bail!(
            "--camera-tilt-deg: expected 0 to 10 degrees, got {}",
            args.camera_tilt_deg
        );
    }
    let seeds = args.first_seed..args.first_seed.saturating_add(args.cases);
    let cases: Vec<BumpCase> = seeds
        .clone()
        .map(|seed| BumpCase::seeded(seed).tilted(args.camera_tilt_deg))
        .collect();
    let bar = indicatif::ProgressBar::new(cases.len() as u64 * args.imu.len() as u64);
    let mut runs: Vec<BumpRun> = Vec::new();
    for imu in &args.imu {
        for c in &cases {
            runs.push(run_case(c, imu.name(), camera).map_err(|e| anyhow::anyhow!("{e}"))?);
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let mut summary = Vec::new();
    for imu in &args.imu {
        let mine: Vec<BumpRun> = runs
            .iter()
            .filter(|r| r.imu == imu.name())
            .cloned()
            .collect();
        let figure =
            |name: &str, f: &dyn Fn(&BumpRun) -> Option<f64>| (name.to_string(), spread(&mine, f));
        let mut rows = vec![
            figure("exact RMS", &|r| r.exact.map(|e| e.rms_error_mm)),
            figure("exact |peak|", &|r| r.exact.map(|e| e.peak_error_mm.abs())),
            figure("vision RMS", &|r| r.vision.map(|e| e.rms_error_mm)),
            figure("vision |peak|", &|r| {
                r.vision.map(|e| e.peak_error_mm.abs())
            }),
            figure("vision − exact RMS", &|r| {
                Some(r.vision?.rms_error_mm - r.exact?.rms_error_mm)
            }),
        ];
        if args.camera_tilt_deg > 0.0 {
            let mount = |i: usize, sigmas: bool| {
                move |r: &BumpRun| {
                    r.mount_error()
                        .map(|(e, z)| if sigmas { z[i].abs() } else { e[i].abs() })
                }
            };
            rows.extend([
                (
                    "mount pitch |err| mrad".to_string(),
                    spread(&mine, mount(0, false)),
                ),
                (
                    "mount roll |err| mrad".to_string(),
                    spread(&mine, mount(1, false)),
                ),
                (
                    "mount pitch |err| σ".to_string(),
                    spread(&mine, mount(0, true)),
                ),
                (
                    "mount roll |err| σ".to_string(),
                    spread(&mine, mount(1, true)),
                ),
            ]);
        }
        summary.push((imu.name(), rows));
    }
    if args.json {
        let figures: serde_json::Map<String, serde_json::Value> = summary
            .iter()
            .map(|(imu, rows)| {
                let rows: serde_json::Map<String, serde_json::Value> = rows
                    .iter()
                    .map(|(n, s)| (n.clone(), serde_json::json!(s)))
                    .collect();
                (imu.to_string(), serde_json::Value::Object(rows))
            })
            .collect();
        writeln!(
            out,
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({ "camera": camera, "cases": cases, "figures": figures, "runs": runs })
            )?
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "bumpstop bench bumps: {} bumps ({:.0}–{:.0} mm high, {:.1}–{:.1} m long, {:.0}–{:.0} km/h, \
         cone layouts and presets varied; seeds {}–{}), {camera} camera",
        cases.len(),
        bumpstop_harness::bump_family::HEIGHT_M.0 * 1e3,
        bumpstop_harness::bump_family::HEIGHT_M.1 * 1e3,
        bumpstop_harness::bump_family::LENGTH_M.0,
        bumpstop_harness::bump_family::LENGTH_M.1,
        bumpstop_harness::bump_family::SPEED_KMH.0,
        bumpstop_harness::bump_family::SPEED_KMH.1,
        seeds.start,
        seeds.end - 1
    )?;
    writeln!(
        out,
        "{:<10} {:<20} {:>10} {:>10} {:>7}",
        "IMU", "figure (mm)", "median", "worst", "(seed)"
    )?;
    for (imu, rows) in &summary {
        for (name, s) in rows {
            match s {
                Some(s) => writeln!(
                    out,
                    "{imu:<10} {name:<20} {:>10.2} {:>10.2} {:>7}",
                    s.median,
                    s.worst,
                    format!("({})", s.worst_seed)
                )?,
                None => writeln!(out, "{imu:<10} {name:<20} {:>10} {:>10}", "-", "-")?,
            }
        }
    }
    let count = |imu: &str, pass: &dyn Fn(&BumpRun) -> bool| {
        let mine: Vec<&BumpRun> = runs.iter().filter(|r| r.imu == imu).collect();
        (mine.iter().filter(|r| pass(r)).count(), mine.len())
    };
    let within = |e: Option<bumpstop_harness::truth::MethodErrors>, mm: f64| {
        e.is_some_and(|e| e.rms_error_mm <= mm)
    };
    let targets = [
        (
            "ideal",
            "exact ≤ 1 mm RMS",
            &(|r: &BumpRun| within(r.exact, 1.0)) as &dyn Fn(&BumpRun) -> bool,
        ),
        ("ideal", "vision ≤ 1 mm RMS", &|r: &BumpRun| {
            within(r.vision, 1.0)
        }),
        (
            "ideal",
            "vision − exact ≤ 1 mm RMS",
            &|r: &BumpRun| matches!((r.vision, r.exact), (Some(v), Some(e)) if v.rms_error_mm - e.rms_error_mm <= 1.0),
        ),
        ("consumer", "vision ≤ 5 mm RMS", &|r: &BumpRun| {
            within(r.vision, 5.0)
        }),
    ];
    for (imu, what, pass) in targets {
        let (n, of) = count(imu, pass);
        if of > 0 {
            writeln!(out, "target {imu} {what}: {n} of {of} bumps")?;
        }
    }
    if args.camera_tilt_deg > 0.0 {
        // The mount's interval: covering the drawn tilt (90 % interval) and none outside its
        // own 99.9 % one, per IMU grade that estimates it.
        for imu in &args.imu {
            let z: Vec<f64> = runs
                .iter()
                .filter(|r| r.imu == imu.name())
                .filter_map(|r| r.mount_error())
                .map(|(_, z)| z[0].abs().max(z[1].abs()))
                .collect();
            if z.is_empty() {
                writeln!(
                    out,
                    "mount {}: not estimated (the IMU states its tilt coarser than 1 mrad)",
                    imu.name()
                )?;
                continue;
            }
            let within = |k: f64| z.iter().filter(|z| **z <= k).count();
            writeln!(
                out,
                "mount {}: both angles inside their 90 % interval in {} of {} bumps, inside 99.9 % in {} of {}",
                imu.name(),
                within(1.645),
                z.len(),
                within(3.29),
                z.len()
            )?;
        }
    }
    Ok(())
}
