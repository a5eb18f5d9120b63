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
    use bumpstop_harness::suite::Suite;
    use bumpstop_harness::validation::Progress;
    use bumpstop_harness::{report, validation};

    let options =
        super::diagnose::options(args.false_alarm, bumpstop_diagnosis::DEFAULT_MAX_DISPERSION)?;
    let shard = super::shard(&args.shard)?;
    let suite = Suite::load(&args.suite)?;
    let dir = args
        .output
        .clone()
        .unwrap_or_else(|| std::path::PathBuf::from(format!("validate-{}", suite.name)));
    let bar = progress_bar();
    let start = std::time::Instant::now();
    let run = validation::run_suite(&suite, &args.suite, shard, &options, &mut |p| match p {
        Progress::Total(n) => bar.set_length(n),
        Progress::Now(what) => bar.set_message(what),
        Progress::Done => bar.inc(1),
    })?;
    bar.finish_and_clear();
    let (results, runs) = (run.cases, run.runs);
    let cases: Vec<serde_json::Value> = results
        .iter()
        .map(serde_json::to_value)
        .collect::<Result<_, _>>()?;
    let r = report::report(
        &suite.name,
        shard,
        &baselines_json(&run.baselines),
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
        write_table(out, &results)?;
        for p in &written {
            writeln!(out, "wrote {}", p.display())?;
        }
    }
    fail_on_failed(&results)
}

/// A progress bar on stderr over the suite's runs (hidden when stderr is not a terminal).
#[cfg(feature = "render")]
pub(crate) fn progress_bar() -> indicatif::ProgressBar {
    let bar =
        indicatif::ProgressBar::with_draw_target(None, indicatif::ProgressDrawTarget::stderr());
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} runs, {elapsed} {msg}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar
}

/// The baselines the suite ran against, as the report lists them.
#[cfg(feature = "render")]
fn baselines_json(
    baselines: &[(
        bumpstop_harness::suite::ChannelSet,
        bumpstop_diagnosis::baseline::Baseline,
        Option<Vec<u64>>,
    )],
) -> serde_json::Value {
    let baseline_json: Vec<serde_json::Value> = baselines
        .iter()
        .map(|(set, b, seeds)| {
            serde_json::json!({
                "channels": set.name(),
                "source": b.source,
                "seeds": seeds,
            })
        })
        .collect();
    serde_json::Value::from(baseline_json)
}

/// The text table: one line per case, with each run's verdicts (or, for a tracks-truth case,
/// its figures against the truth).
#[cfg(feature = "render")]
fn write_table(
    out: &mut dyn Write,
    results: &[bumpstop_harness::validation::CaseResult],
) -> Result<()> {
    use bumpstop_harness::validation;
    writeln!(
        out,
        "{:<48} {:<8} {:<10} {:>6}  model-based verdicts | modal signature",
        "case", "channels", "expected", "passed"
    )?;
    for c in results {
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
    Ok(())
}

/// Fails, naming the first failed run, when any case failed (the exit status says so).
#[cfg(feature = "render")]
fn fail_on_failed(results: &[bumpstop_harness::validation::CaseResult]) -> Result<()> {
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
