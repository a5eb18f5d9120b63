//! `bumpstop demo`: the main job — the bump at three speeds, rendered, through the bus
//! and the monitor, against the simulator's truth.

use std::io::Write;

use anyhow::Result;

use crate::cli::DemoArgs;

#[cfg(not(feature = "render"))]
pub fn run(_: &DemoArgs, _: &mut dyn Write) -> Result<()> {
    anyhow::bail!("demo: this bumpstop was built without the `render` feature (MuJoCo and EGL)")
}

#[cfg(feature = "render")]
pub fn run(args: &DemoArgs, out: &mut dyn Write) -> Result<()> {
    if let Some(dir) = &args.plots {
        std::fs::create_dir_all(dir)
            .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", dir.display()))?;
    }
    use bumpstop_models::imu::ImuProfile;
    let imu = match args.imu {
        crate::cli::ImuArg::Ideal => ImuProfile::Ideal,
        crate::cli::ImuArg::Consumer => ImuProfile::Consumer,
        crate::cli::ImuArg::Tactical => ImuProfile::Tactical,
    };
    let first = bumpstop_models::Scenario::builtin(bumpstop_harness::demo::SCENARIOS[0])
        .expect("the built-in scenarios are valid");
    let topics = bumpstop_transport::topics::Topics::new(bumpstop_harness::demo::NAMESPACE);
    let mut view = super::live_view::start(&args.view, &topics, &first, true)?;
    let report = bumpstop_harness::demo::run_viewed(imu, view.as_mut());
    super::live_view::finish(view);
    let report = report?;
    if let Some(dir) = &args.plots {
        for r in &report.runs {
            let path = dir.join(format!("bump-{:.0}kmh.png", r.speed_kmh));
            bumpstop_harness::plots::displacement(&path, r)?;
        }
    }
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
        return Ok(());
    }
    let b = report.bump;
    writeln!(
        out,
        "bumpstop demo: {:.0} mm x {:.1} m rectangular bump {:.0} m ahead; rendered stereo + {} IMU on the bus -> monitor, vs MuJoCo truth",
        b.height_m * 1e3,
        b.length_m,
        b.position_m,
        format!("{:?}", report.imu).to_lowercase()
    )?;
    writeln!(
        out,
        "{:>8}  {:>11}  {:<6} {:>10} {:>11} {:>10}  {:>6} {:>9}",
        "speed", "truth peak", "method", "peak", "peak error", "RMS error", "pairs", "handovers"
    )?;
    for r in &report.runs {
        for (k, (name, m)) in r.methods.iter().enumerate() {
            let lead = if k == 0 {
                format!("{:>5.0} km/h  {:>8.1} mm", r.speed_kmh, r.truth_peak_mm)
            } else {
                format!("{:>8}  {:>11}", "", "")
            };
            let tail = if k == 0 {
                format!("  {:>6} {:>9}", r.pairs, r.handovers)
            } else {
                String::new()
            };
            writeln!(
                out,
                "{lead}  {name:<6} {:>7.1} mm {:>+8.2} mm {:>7.2} mm{tail}",
                m.peak_mm, m.peak_error_mm, m.rms_error_mm
            )?;
        }
    }
    writeln!(
        out,
        "Quasi-static camera rise with the front axle on the bump: {:.1} mm = half the bump height at mid-wheelbase\n\
         (the paper's ~35 mm); the dynamic peaks exceed it by the bounce/pitch overshoot (damping ratio ~0.21).\n\
         exact: rigid-body decoupling from the IMU attitude and the stereo markers; paper: eq. (3)-(7) as printed\n\
         (see docs/monitor.md: its rear-wheel case and its scale k do not hold as printed).",
        report.quasi_static_mm,
    )?;
    Ok(())
}
