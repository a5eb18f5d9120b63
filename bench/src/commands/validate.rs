//! `bumpstop validate`: a suite's cases run closed-loop and judged against their truth.

use std::io::Write;

use anyhow::{Result, bail};

use crate::cli::ValidateArgs;

#[cfg(not(feature = "render"))]
pub fn run(_: &ValidateArgs, _: &mut dyn Write) -> Result<()> {
    bail!("validate: this bumpstop was built without the `render` feature (MuJoCo)")
}

#[cfg(feature = "render")]
pub fn run(args: &ValidateArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_harness::suite::{ChannelSet, Suite};
    use bumpstop_harness::{report, validation};

    let options =
        super::diagnose::options(args.false_alarm, bumpstop_diagnosis::DEFAULT_MAX_DISPERSION)?;
    let shard = super::shard(&args.shard)?;
    let suite = Suite::load(&args.suite)?;
    let dir = args
        .output
        .clone()
        .unwrap_or_else(|| std::path::PathBuf::from(format!("validate-{}", suite.name)));
    let mine: Vec<usize> = (0..suite.cases.len())
        .filter(|k| shard.is_none_or(|(i, n)| k % n == i))
        .collect();
    let runs: u64 = mine
        .iter()
        .map(|&k| suite.cases[k].seeds.len() as u64)
        .sum();
    let mut sets: Vec<ChannelSet> = mine.iter().map(|&k| suite.cases[k].channels).collect();
    sets.sort_by_key(|c| c.name());
    sets.dedup();
    let baseline_runs: u64 = sets
        .iter()
        .filter_map(|&c| suite.baseline_case(c))
        .map(|c| c.seeds.len() as u64)
        .sum();
    let scratch = validation::scratch_dir()?;
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(runs + baseline_runs),
        indicatif::ProgressDrawTarget::stderr(),
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} runs, {elapsed} {msg}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    let start = std::time::Instant::now();
    let preset = &suite.cases[mine.first().copied().unwrap_or(0)]
        .scenario
        .preset;
    let mut baselines = Vec::new();
    for &set in &sets {
        bar.set_message(format!("learning the {} baseline", set.name()));
        let b =
            validation::learn_baseline(suite.baseline_case(set), preset, &scratch, &|| bar.inc(1))
                .map_err(|e| anyhow::anyhow!("{}: {e:#}", args.suite))?;
        baselines.push((set, b));
    }
    let mut results = Vec::new();
    for &k in &mine {
        let case = &suite.cases[k];
        let baseline = &baselines
            .iter()
            .find(|(s, _)| *s == case.channels)
            .expect("a baseline per channel set")
            .1;
        let mut case_runs = Vec::new();
        for &seed in &case.seeds {
            bar.set_message(format!("{} seed {seed}", case.name));
            case_runs.push(validation::run_seed(
                case, seed, &scratch, baseline, &options,
            ));
            bar.inc(1);
        }
        results.push(validation::case_result(k, case, case_runs));
    }
    bar.finish_and_clear();
    let cases: Vec<serde_json::Value> = results
        .iter()
        .map(serde_json::to_value)
        .collect::<Result<_, _>>()?;
    let baseline_json: Vec<serde_json::Value> = baselines
        .iter()
        .map(|(set, b)| {
            serde_json::json!({
                "channels": set.name(),
                "source": b.source,
                "seeds": suite.baseline_case(*set).map(|c| c.seeds.clone()),
            })
        })
        .collect();
    let r = report::report(
        &suite.name,
        shard,
        &serde_json::Value::from(baseline_json),
        &cases,
        start.elapsed().as_secs_f64(),
    );
    let written = report::write_all(&dir, &r)?;
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&r)?)?;
    } else {
        writeln!(
            out,
            "bumpstop validate {}{}: {} cases, {runs} runs, {:.0} s",
            suite.name,
            shard.map_or(String::new(), |(i, n)| format!(" (shard {i}/{n})")),
            results.len(),
            start.elapsed().as_secs_f64()
        )?;
        writeln!(
            out,
            "{:<48} {:<8} {:<10} {:>6}  model-based verdicts | modal signature",
            "case", "channels", "expected", "passed"
        )?;
        for c in &results {
            let passed = c.runs.iter().filter(|r| r.passed).count();
            let says = |pick: &dyn Fn(&validation::Run) -> Option<&bumpstop_diagnosis::Verdict>| {
                c.runs
                    .iter()
                    .map(|r| pick(r).map_or("error".to_string(), short))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            // A tracks-truth case has no verdict: its figures against the truth instead.
            let results = if c.expect == bumpstop_harness::suite::Expect::TracksTruth {
                let figures: Vec<&str> = c.runs.iter().map(|r| r.judgement.as_str()).collect();
                figures.join("; ")
            } else {
                format!(
                    "{} | {}",
                    says(&|r| r.verdict.as_ref()),
                    says(&|r| r.modal_signature.as_ref())
                )
            };
            writeln!(
                out,
                "{:<48} {:<8} {:<10} {:>3}/{:<2}  {results}{}",
                c.name,
                c.channels,
                c.expect.name(),
                passed,
                c.runs.len(),
                if c.passed { "" } else { "  FAILED" }
            )?;
        }
        for p in &written {
            writeln!(out, "wrote {}", p.display())?;
        }
    }
    let failed = results.iter().filter(|c| !c.passed).count();
    if failed > 0 {
        let first = results
            .iter()
            .find(|c| !c.passed)
            .and_then(|c| c.runs.iter().find(|r| !r.passed).map(|r| (c, r)));
        let why = first.map_or(String::new(), |(c, r)| {
            format!(" (first: {}, seed {}: {})", c.name, r.seed, r.judgement)
        });
        bail!("{failed} of {} case(s) failed{why}", results.len());
    }
    Ok(())
}

/// A verdict in a few words.
#[cfg(feature = "render")]
fn short(v: &bumpstop_diagnosis::Verdict) -> String {
    use bumpstop_diagnosis::VerdictKind;
    match v.verdict {
        VerdictKind::Fault => format!(
            "{} {} {:.2}",
            v.component.map_or("?", |c| c.name()),
            v.corner.as_deref().unwrap_or("?"),
            v.ratio.unwrap_or(f64::NAN)
        ),
        VerdictKind::Healthy => "healthy".into(),
        VerdictKind::Unknown => "unknown".into(),
    }
}
