//! Faults injected on the bus into the bump drive (`bench faults`).

use super::*;

/// Faults injected on the bus into the bump drive: the bus tally's and the monitor's account of
/// each, and its RMS error against truth over the clean run's.
pub(super) fn run(args: &crate::cli::BenchFaultsArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_harness::bus_faults::{BusFault, run, scenario};

    let runs = run(&scenario(), &BusFault::catalogue())?;
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&runs)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "bench faults: 70 mm bump at 10 km/h, projected camera, ideal IMU, over a Zenoh bus on loopback"
    )?;
    writeln!(
        out,
        "{:<30} {:>5} {:>7} {:>5} {:>5} {:>6} {:>6} {:>6} {:>7} {:>14} {:>14} {:>13} {:>16}",
        "fault",
        "gaps",
        "missing",
        "dup",
        "late",
        "pairs",
        "alone",
        "lost",
        "imu gap",
        "exact mm",
        "vision mm",
        "last 2 s e/v",
        "clock ms"
    )?;
    let mm = |m: &Option<bumpstop_harness::truth::MethodErrors>, r: Option<f64>| match m {
        Some(m) => format!(
            "{:.2}{}",
            m.rms_error_mm,
            r.map(|r| format!(" ({r:.1}x)")).unwrap_or_default()
        ),
        None => "-".into(),
    };
    for r in &runs {
        writeln!(
            out,
            "{:<30} {:>5} {:>7} {:>5} {:>5} {:>6} {:>6} {:>6} {:>7} {:>14} {:>14} {:>13} {:>16}",
            r.name,
            r.gaps,
            r.missing,
            r.duplicated,
            r.reordered,
            r.report.counts.pairs,
            r.report.counts.alone,
            r.report.flagged.marker_lost,
            r.report.flagged.imu_gap,
            mm(&r.report.exact, r.exact_ratio),
            mm(&r.report.vision, r.vision_ratio),
            format!(
                "{:.2}/{:.2}",
                r.exact_settled_mm.unwrap_or(f64::NAN),
                r.vision_settled_mm.unwrap_or(f64::NAN)
            ),
            r.clock_offset.map_or("-".into(), |c| format!(
                "{:+.1}±{:.1}{}",
                c.estimate_ms,
                c.sd_ms,
                if c.applied { " on" } else { "" }
            ))
        )?;
    }
    Ok(())
}
