//! `bumpstop merge`: a suite's shard reports joined into one (or a sweep's shards).

use std::io::Write;

use anyhow::{Context, Result, bail};

use crate::cli::MergeArgs;
use bumpstop_harness::report;

pub fn run(args: &MergeArgs, out: &mut dyn Write) -> Result<()> {
    let mut reports = Vec::new();
    for p in &args.reports {
        let file = p.display().to_string();
        let text = std::fs::read_to_string(p).with_context(|| format!("{file}: cannot read"))?;
        let value: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| anyhow::anyhow!("{file}: not a validation report ({e})"))?;
        reports.push((file, value));
    }
    // Sweeps' shards (sweep.json) or validation reports (report.json), told by their format.
    if reports
        .first()
        .is_some_and(|(_, v)| v["format"] == super::sweep::SWEEP_FORMAT)
    {
        for p in super::sweep::merge_sweeps(&reports, &args.output)? {
            writeln!(out, "wrote {}", p.display())?;
        }
        return Ok(());
    }
    #[cfg(feature = "render")]
    if reports
        .first()
        .is_some_and(|(_, v)| v["format"] == bumpstop_harness::detection::FORMAT)
    {
        return merge_detection(args, out);
    }
    let merged = report::merge(&reports)?;
    for p in report::write_all(&args.output, &merged)? {
        writeln!(out, "wrote {}", p.display())?;
    }
    let failed = merged["failed"].as_u64().unwrap_or(0);
    writeln!(
        out,
        "{} of {} cases passed",
        merged["passed"],
        merged["cases"].as_array().map_or(0, Vec::len)
    )?;
    if failed > 0 {
        bail!("{failed} case(s) failed");
    }
    Ok(())
}

/// A detection campaign's shards joined, judged again and written.
#[cfg(feature = "render")]
fn merge_detection(args: &MergeArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_harness::detection::report::{Report, write_all};
    let reports = args
        .reports
        .iter()
        .map(|p| Ok((p.display().to_string(), Report::read(p)?)))
        .collect::<Result<Vec<_>>>()?;
    let merged = Report::merge(&reports)?;
    let (summary, written) = write_all(&args.output, &merged)?;
    for p in &written {
        writeln!(out, "wrote {}", p.display())?;
    }
    writeln!(
        out,
        "{} drives: {:.3} false alarms per hour over {:.2} h; {} of {} fault groups pass",
        merged.results.len(),
        summary.healthy.per_hour,
        summary.healthy.hours,
        summary.groups.iter().filter(|g| g.passed).count(),
        summary.groups.len()
    )?;
    Ok(())
}
