//! What a running verdict costs against the clock it runs on (`bench verdict`).

use super::*;

/// One drive closed-loop (projected camera, consumer IMU), its windows diagnosed as `monitor
/// --diagnose` diagnoses them at each window length, each window's wall time against the
/// sensor time between verdicts.
pub(super) fn run(args: &crate::cli::BenchVerdictArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_harness::detection::{Drive, Plan, run as run_drive};
    let baseline = bumpstop_diagnosis::baseline::Baseline::nominal("default")?;
    let mut rows = Vec::new();
    for &window_s in &args.window_s {
        let plan = Plan {
            window_s,
            every_s: args.every_s,
            onset_s: window_s,
            ..Plan::default()
        };
        plan.check()
            .map_err(crate::commands::detection::flag_error)?;
        let drive = Drive {
            index: 0,
            seed: args.seed,
            class: args.class.clone(),
            speed_kmh: args.speed_kmh,
            duration_s: window_s + args.watch_s,
            onset: None,
            load: None,
        };
        let started = std::time::Instant::now();
        let result = run_drive(&drive, &plan, &baseline);
        if let Some(e) = &result.error {
            anyhow::bail!("{e}");
        }
        let mut costs: Vec<f64> = result.windows.iter().filter_map(|w| w.took_s).collect();
        costs.sort_by(f64::total_cmp);
        if costs.is_empty() {
            anyhow::bail!("--watch-s: no window was diagnosed; give a longer drive");
        }
        let mean = costs.iter().sum::<f64>() / costs.len() as f64;
        rows.push(serde_json::json!({
            "window_s": window_s,
            "every_s": args.every_s,
            "windows": costs.len(),
            "mean_s": mean,
            "median_s": costs[costs.len() / 2],
            "max_s": costs[costs.len() - 1],
            "core_share": mean / args.every_s,
            "real_time_factor": args.every_s / mean,
            "wall_s": started.elapsed().as_secs_f64(),
        }));
    }
    let json = serde_json::json!({
        "drive": {"class": args.class, "speed_kmh": args.speed_kmh, "seed": args.seed},
        "windows": rows,
    });
    if args.json {
        writeln!(out, "{json}")?;
        return Ok(());
    }
    writeln!(
        out,
        "running verdict, class {} road at {} km/h (seed {}), projected camera, consumer IMU, one core:",
        args.class, args.speed_kmh, args.seed
    )?;
    for r in &rows {
        let f = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
        writeln!(
            out,
            "  {:>4.0} s window every {:.0} s: {} windows, {:.2} s each (median {:.2}, worst {:.2}): \
             {:.0} % of one core, {:.1}x faster than the sensors",
            f("window_s"),
            f("every_s"),
            r["windows"],
            f("mean_s"),
            f("median_s"),
            f("max_s"),
            100.0 * f("core_share"),
            f("real_time_factor")
        )?;
    }
    Ok(())
}
