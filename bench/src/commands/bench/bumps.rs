//! The monitor over a seeded family of bumps (`bench bumps`).

use super::*;

/// The monitor over a seeded family of bumps, per IMU grade: median and worst error of `exact`
/// and `vision`, against the targets (ideal IMU ≤ 1 mm RMS, consumer `vision` ≤ 5 mm RMS on
/// every bump, `vision` never worse than `exact` by more than 1 mm with the ideal IMU).
pub(super) fn run(args: &crate::cli::BenchBumpsArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_harness::bump_family::{FamilyRequest, HEIGHT_M, LENGTH_M, SPEED_KMH, run_family};
    if args.cases == 0 {
        anyhow::bail!("--cases: expected at least 1");
    }
    if !(args.camera_tilt_deg.is_finite() && (0.0..=10.0).contains(&args.camera_tilt_deg)) {
        anyhow::bail!(
            "--camera-tilt-deg: expected 0 to 10 degrees, got {}",
            args.camera_tilt_deg
        );
    }
    let camera = match args.camera {
        crate::cli::CameraArg::Rendered => "rendered",
        crate::cli::CameraArg::Projected => "projected",
    };
    let request = FamilyRequest {
        first_seed: args.first_seed,
        cases: args.cases,
        imus: args.imu.iter().map(|i| i.name().to_string()).collect(),
        camera: camera.into(),
        camera_tilt_deg: args.camera_tilt_deg,
    };
    let bar = indicatif::ProgressBar::new(args.cases * args.imu.len() as u64);
    let family = run_family(&request, &mut || bar.inc(1)).map_err(|e| anyhow::anyhow!("{e}"))?;
    bar.finish_and_clear();
    if args.json {
        let figures: serde_json::Map<String, serde_json::Value> = family
            .figures
            .iter()
            .map(|(imu, rows)| {
                let rows: serde_json::Map<String, serde_json::Value> = rows
                    .iter()
                    .map(|(n, s)| (n.clone(), serde_json::json!(s)))
                    .collect();
                (imu.to_string(), serde_json::Value::Object(rows))
            })
            .collect();
        let json = serde_json::json!({
            "camera": camera, "cases": family.cases, "figures": figures, "runs": family.runs
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&json)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "bumpstop bench bumps: {} bumps ({:.0}–{:.0} mm high, {:.1}–{:.1} m long, {:.0}–{:.0} km/h, \
         cone layouts and presets varied; seeds {}–{}), {camera} camera",
        family.cases.len(),
        HEIGHT_M.0 * 1e3,
        HEIGHT_M.1 * 1e3,
        LENGTH_M.0,
        LENGTH_M.1,
        SPEED_KMH.0,
        SPEED_KMH.1,
        args.first_seed,
        args.first_seed.saturating_add(args.cases) - 1
    )?;
    writeln!(
        out,
        "{:<10} {:<20} {:>10} {:>10} {:>7}",
        "IMU", "figure (mm)", "median", "worst", "(seed)"
    )?;
    for (imu, rows) in &family.figures {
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
    for t in &family.targets {
        writeln!(
            out,
            "target {} {}: {} of {} bumps",
            t.imu, t.what, t.met, t.of
        )?;
    }
    for m in &family.mount {
        match m.inside {
            None => writeln!(
                out,
                "mount {}: not estimated (the IMU states its tilt coarser than 1 mrad)",
                m.imu
            )?,
            Some((inside_90, inside_999, n)) => writeln!(
                out,
                "mount {}: both angles inside their 90 % interval in {inside_90} of {n} bumps, inside 99.9 % in {inside_999} of {n}",
                m.imu
            )?,
        }
    }
    Ok(())
}
