//! `bumpstop detection`: the running verdict's campaign — healthy drives and parts failing
//! mid-drive, closed-loop, judged on false alarms per hour and time to detect.

use std::io::Write;

use anyhow::{Result, bail};

use crate::cli::DetectionArgs;

#[cfg(not(feature = "render"))]
pub fn run(_: &DetectionArgs, _: &mut dyn Write) -> Result<()> {
    bail!("detection: this bumpstop was built without the `render` feature (MuJoCo)")
}

#[cfg(feature = "render")]
pub fn run(args: &DetectionArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_harness::detection::report::{Report, write_all};
    use bumpstop_harness::detection::{FORMAT, run as run_drive};

    // Ctrl-C from here on ends the campaign after the drive it is running.
    super::interrupted();
    let plan = plan(args)?;
    let shard = super::shard(&args.shard)?;
    let shard_name = shard.map(|(i, n)| format!("{i}/{n}"));
    let baseline = bumpstop_diagnosis::baseline::Baseline::nominal("default")?;
    let mut report = Report {
        format: FORMAT.into(),
        plan: plan.clone(),
        shard: shard_name.clone(),
        results: Vec::new(),
    };
    let previous = args.output.join("report.json");
    if args.resume && previous.exists() {
        let kept = Report::read(&previous)?;
        if kept.plan != plan || kept.shard != shard_name {
            bail!(
                "--resume: {} holds another plan or shard; give another --output or drop --resume",
                previous.display()
            );
        }
        // A drive that failed (a stopped machine, a full disk) runs again.
        report.results = kept
            .results
            .into_iter()
            .filter(|r| r.error.is_none())
            .collect();
    }
    let drives: Vec<_> = plan
        .drives()
        .into_iter()
        .filter(|d| shard.is_none_or(|(i, n)| d.index % n == i))
        .filter(|d| !report.results.iter().any(|r| r.drive.index == d.index))
        .collect();
    let bar = super::validate::progress_bar();
    bar.set_length(drives.len() as u64);
    let mut ran = 0;
    for d in &drives {
        if super::interrupted() {
            break;
        }
        ran += 1;
        bar.set_message(d.label());
        report.results.push(run_drive(d, &plan, &baseline));
        report.results.sort_by_key(|r| r.drive.index);
        // Written after every drive, so a campaign stopped part-way keeps what it ran.
        write_all(&args.output, &report)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let (summary, written) = write_all(&args.output, &report)?;
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&summary)?)?;
    } else {
        let text = std::fs::read_to_string(args.output.join("report.md"))?;
        writeln!(out, "{text}")?;
        for p in &written {
            writeln!(out, "wrote {}", p.display())?;
        }
    }
    if ran < drives.len() {
        bail!(
            "interrupted after {ran} of {} drives: {} holds them; --resume runs the rest",
            drives.len(),
            args.output.join("report.json").display()
        );
    }
    let failed = report.results.iter().filter(|r| r.error.is_some()).count();
    if failed > 0 {
        bail!("{failed} drive(s) failed to run (report.md lists them)");
    }
    let missed = summary.groups.iter().filter(|g| !g.passed).count()
        + usize::from(summary.healthy.drives > 0 && !summary.healthy_passed)
        + usize::from(summary.loads.drives > 0 && !summary.loads.passed);
    if missed > 0 {
        bail!("{missed} target(s) missed (report.md, junit.xml)");
    }
    Ok(())
}

/// The campaign's plan from the flags, checked.
#[cfg(feature = "render")]
fn plan(args: &DetectionArgs) -> Result<bumpstop_harness::detection::Plan> {
    use bumpstop_harness::detection::{Plan, Shape};
    let vehicle = bumpstop_models::VehicleParams::preset_in("default", "--preset")?;
    let components = args
        .parts
        .iter()
        .map(|p| {
            bumpstop_models::Fault::parse(&format!("{p}:FL:0.9"), &vehicle, "--parts")
                .map(|f| f.component)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let corners = args
        .corners
        .iter()
        .map(|c| {
            bumpstop_models::Corner::parse(c)
                .ok_or_else(|| anyhow::anyhow!("--corners: expected FL, FR, RL or RR, got {c}"))
        })
        .collect::<Result<Vec<_>>>()?;
    let shapes = args
        .shapes
        .iter()
        .map(|s| match s {
            crate::cli::ShapeArg::Step => Shape::Step,
            crate::cli::ShapeArg::Ramp => Shape::Ramp,
        })
        .collect();
    let plan = Plan {
        healthy_hours: args.hours,
        watch_s: args.watch_s,
        losses: args.losses.clone(),
        shapes,
        ramp_s: args.ramp_s,
        components,
        corners,
        seeds: args.seeds,
        load_drives: args.load_drives,
        first_seed: args.first_seed,
        onset_s: args.onset_s,
        window_s: args.window_s,
        ..Plan::default()
    };
    plan.check().map_err(flag_error)?;
    Ok(plan)
}

/// A plan's error, which names its field, as the flag the user gave.
#[cfg(feature = "render")]
pub(crate) fn flag_error(e: anyhow::Error) -> anyhow::Error {
    let text = e.to_string();
    let (field, rest) = text.split_once(':').unwrap_or(("", &text));
    let flag = match field {
        "healthy_hours" => "--hours".to_string(),
        f => format!("--{}", f.replace('_', "-")),
    };
    anyhow::anyhow!("{flag}:{rest}")
}
