//! `bumpstop demo`: the README's main job.

use std::io::Write;

use anyhow::Result;

use crate::cli::DemoArgs;

#[cfg(not(feature = "sim"))]
pub fn run(_: &DemoArgs, _: &mut dyn Write) -> Result<()> {
    anyhow::bail!("demo: this bumpstop was built without the `sim` feature (MuJoCo)")
}

#[cfg(feature = "sim")]
pub fn run(args: &DemoArgs, out: &mut dyn Write) -> Result<()> {
    let report = crate::harness::demo::run()?;
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
        return Ok(());
    }
    let b = report.bump;
    writeln!(
        out,
        "bumpstop demo: {:.0} mm x {:.1} m rectangular bump {:.0} m ahead; MuJoCo truth at the roof camera (mid-wheelbase)",
        b.height_m * 1e3,
        b.length_m,
        b.position_m
    )?;
    writeln!(
        out,
        "{:>8}  {:>16}  {:>10}  {:>15}  {:>13}",
        "speed", "camera peak", "at", "pitch peak", "peak/static"
    )?;
    for r in &report.runs {
        writeln!(
            out,
            "{:>5.0} km/h  {:>11.1} mm  {:>8.2} s  {:>11.2} deg  {:>13.2}",
            r.speed_kmh, r.camera_peak_mm, r.camera_peak_time_s, r.pitch_peak_deg, r.amplification
        )?;
    }
    writeln!(
        out,
        "Quasi-static camera rise with the front axle on the bump: {:.1} mm = half the bump height at mid-wheelbase\n\
         (the paper's ~35 mm). The bump is {:.1} m long: shorter than the {:.2} m wheelbase, so the axles climb it one\n\
         after the other, and long enough for each to rest on it. The dynamic peaks exceed the static rise by the\n\
         bounce/pitch overshoot (damping ratio ~0.21): a rigid wheel climbs the 70 mm edge within centimetres.",
        report.quasi_static_mm,
        b.length_m,
        bumpstop_models::VehicleParams::preset("default")?.wheelbase_m
    )?;
    Ok(())
}
