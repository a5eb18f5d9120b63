//! A validation's reports: JSON (the record every other form is made from, so that `merge` can
//! join shards), JUnit XML (one testcase per case, its figures in system-out) and Markdown.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result, bail};
use serde_json::{Value, json};

/// The format tag of a validation's JSON report.
pub const FORMAT: &str = "bumpstop-validation/1";

/// The JSON report of a suite's cases (all, or one shard's).
pub fn report(
    suite: &str,
    shard: Option<(usize, usize)>,
    baselines: &Value,
    cases: &[Value],
    wall_s: f64,
) -> Value {
    let failed = cases.iter().filter(|c| c["passed"] != true).count();
    json!({
        "format": FORMAT,
        "suite": suite,
        "shard": shard.map(|(i, n)| format!("{i}/{n}")),
        "baselines": baselines,
        "cases": cases,
        "passed": cases.len() - failed,
        "failed": failed,
        "wall_s": wall_s,
        "calibration": calibration(cases),
    })
}

/// Healthy runs a channel set needs before its threshold is calibrated on them.
pub const MIN_CALIBRATION_RUNS: usize = 20;

/// Per channel set with at least [`MIN_CALIBRATION_RUNS`] healthy runs (cases expecting
/// `healthy`): the threshold their largest single-part statistics exceed in no more than the
/// false-alarm rate of the runs (an `unknown` verdict counts as not called), and per fault case
/// how many runs the strongest hypothesis names the right part and corner above it.
pub fn calibration(cases: &[Value]) -> Value {
    let mut out = serde_json::Map::new();
    let channel_sets: std::collections::BTreeSet<&str> = cases
        .iter()
        .filter_map(|c| c["channels"].as_str())
        .collect();
    for set in channel_sets {
        let of_set = || cases.iter().filter(move |c| c["channels"] == set);
        let healthy: Vec<&Value> = of_set()
            .filter(|c| c["expect"] == "healthy")
            .flat_map(|c| c["runs"].as_array().into_iter().flatten())
            .filter(|r| !r["verdict"].is_null())
            .collect();
        if healthy.len() < MIN_CALIBRATION_RUNS {
            continue;
        }
        let rate = healthy[0]["verdict"]["false_alarm_rate"]
            .as_f64()
            .unwrap_or(bumpstop_diagnosis::DEFAULT_FALSE_ALARM);
        let mut stats: Vec<f64> = healthy
            .iter()
            .map(|r| {
                r["verdict"]["statistic"]
                    .as_f64()
                    .unwrap_or(f64::NEG_INFINITY)
            })
            .collect();
        stats.sort_by(|a, b| b.total_cmp(a));
        // The largest threshold that at most `rate` of the runs exceed.
        let allowed = (rate * stats.len() as f64).floor() as usize;
        let threshold = stats[allowed.min(stats.len() - 1)].max(0.0);
        let called = stats.iter().filter(|&&v| v > threshold).count();
        let detection: Vec<Value> = of_set()
            .filter(|c| c["expect"] == "fault" && !c["truth"].is_null())
            .map(|c| {
                let runs = c["runs"].as_array().cloned().unwrap_or_default();
                let right = runs
                    .iter()
                    .filter(|r| {
                        let v = &r["verdict"];
                        let best = &v["candidates"][0];
                        v["verdict"] != "unknown"
                            && best["statistic"].as_f64().is_some_and(|t| t > threshold)
                            && best["component"] == c["truth"]["component"]
                            && best["corner"] == c["truth"]["corner"]
                    })
                    .count();
                json!({"case": c["name"], "runs": runs.len(), "detected": right})
            })
            .collect();
        out.insert(
            set.to_string(),
            json!({
                "healthy_runs": stats.len(),
                "false_alarm_rate": rate,
                "threshold": threshold,
                "healthy_called": called,
                "detection": detection,
            }),
        );
    }
    Value::Object(out)
}

/// Joins shard reports of one suite into one, cases in suite order.
pub fn merge(reports: &[(String, Value)]) -> Result<Value> {
    let Some((_, first)) = reports.first() else {
        bail!("merge: expected at least one report");
    };
    let suite = first["suite"].as_str().unwrap_or_default().to_string();
    let mut cases: Vec<Value> = Vec::new();
    let mut wall_s = 0.0;
    for (file, r) in reports {
        if r["format"] != FORMAT {
            bail!("{file}: format {}, expected \"{FORMAT}\"", r["format"]);
        }
        if r["suite"] != suite.as_str() {
            bail!(
                "{file}: suite {} differs from the first report's \"{suite}\"",
                r["suite"]
            );
        }
        for c in r["cases"]
            .as_array()
            .with_context(|| format!("{file}: cases: expected a list"))?
        {
            if cases.iter().any(|k| k["index"] == c["index"]) {
                bail!("{file}: case {} is in two reports", c["name"]);
            }
            cases.push(c.clone());
        }
        wall_s += r["wall_s"].as_f64().unwrap_or(0.0);
    }
    cases.sort_by_key(|c| c["index"].as_u64().unwrap_or(u64::MAX));
    // Every shard learns the same baselines (same seeds); the union is kept.
    let mut baselines: Vec<Value> = Vec::new();
    for (_, r) in reports {
        for b in r["baselines"].as_array().into_iter().flatten() {
            if !baselines.contains(b) {
                baselines.push(b.clone());
            }
        }
    }
    Ok(report(
        &suite,
        None,
        &Value::from(baselines),
        &cases,
        wall_s,
    ))
}

pub(crate) fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if (c as u32) < 0x20 && !matches!(c, '\n' | '\t' | '\r') => {}
            c => out.push(c),
        }
    }
    out
}

/// One line per run: seed, pass, what the model-based verdict and the modal signature said.
fn run_lines(case: &Value) -> Vec<String> {
    case["runs"]
        .as_array()
        .map(|runs| {
            runs.iter()
                .map(|r| {
                    let modal = r["modal_signature"]["verdict"].as_str().unwrap_or("-");
                    format!(
                        "seed {}: {} — {} (modal signature: {modal}; {:.1} s)",
                        r["seed"],
                        if r["passed"] == true { "pass" } else { "FAIL" },
                        r["judgement"].as_str().unwrap_or(""),
                        r["wall_s"].as_f64().unwrap_or(0.0)
                    )
                })
                .collect()
        })
        .unwrap_or_default()
}

/// JUnit XML: one testsuite, one testcase per case.
pub fn junit(r: &Value) -> String {
    let cases = r["cases"].as_array().cloned().unwrap_or_default();
    let suite = r["suite"].as_str().unwrap_or("suite");
    let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        x,
        "<testsuites name=\"bumpstop validate\" tests=\"{}\" failures=\"{}\" time=\"{:.1}\">",
        cases.len(),
        r["failed"],
        r["wall_s"].as_f64().unwrap_or(0.0)
    );
    let _ = writeln!(
        x,
        "  <testsuite name=\"{}\" tests=\"{}\" failures=\"{}\">",
        xml_escape(suite),
        cases.len(),
        r["failed"]
    );
    for c in &cases {
        let time: f64 = c["runs"].as_array().map_or(0.0, |rs| {
            rs.iter().map(|r| r["wall_s"].as_f64().unwrap_or(0.0)).sum()
        });
        let _ = writeln!(
            x,
            "    <testcase classname=\"{}.{}\" name=\"{}\" time=\"{time:.1}\">",
            xml_escape(suite),
            c["channels"].as_str().unwrap_or(""),
            xml_escape(c["name"].as_str().unwrap_or(""))
        );
        let lines = run_lines(c);
        if c["passed"] != true {
            let failed: Vec<&String> = lines.iter().filter(|l| l.contains(": FAIL")).collect();
            let _ = writeln!(
                x,
                "      <failure message=\"{}\">{}</failure>",
                xml_escape(failed.first().map_or("no runs", |l| l.as_str())),
                xml_escape(
                    &failed
                        .iter()
                        .map(|l| l.as_str())
                        .collect::<Vec<_>>()
                        .join("\n")
                )
            );
        }
        let _ = writeln!(
            x,
            "      <system-out>{}</system-out>",
            xml_escape(&lines.join("\n"))
        );
        let _ = writeln!(x, "    </testcase>");
    }
    x.push_str("  </testsuite>\n</testsuites>\n");
    x
}

/// A verdict in a few words for the tables.
fn short(v: &Value) -> String {
    match v["verdict"].as_str() {
        Some("fault") => format!(
            "{} {} {:.2}",
            v["component"].as_str().unwrap_or("?"),
            v["corner"].as_str().unwrap_or("?"),
            v["ratio"].as_f64().unwrap_or(f64::NAN)
        ),
        Some(k) => k.to_string(),
        None => "—".into(),
    }
}

/// The Markdown report: a table of cases, then every run.
pub fn markdown(r: &Value, plot: Option<&str>) -> String {
    let cases = r["cases"].as_array().cloned().unwrap_or_default();
    let mut m = String::new();
    let _ = writeln!(
        m,
        "# bumpstop validate: {}\n",
        r["suite"].as_str().unwrap_or("")
    );
    let _ = writeln!(
        m,
        "{} of {} cases passed ({:.0} s of runs).\n",
        r["passed"],
        cases.len(),
        r["wall_s"].as_f64().unwrap_or(0.0)
    );
    m.push_str("| case | channels | expected | truth | seeds passed | model-based verdicts | modal-signature verdicts |\n");
    m.push_str("| --- | --- | --- | --- | --- | --- | --- |\n");
    for c in &cases {
        let runs = c["runs"].as_array().cloned().unwrap_or_default();
        let passed = runs.iter().filter(|r| r["passed"] == true).count();
        let truth = if c["truth"].is_null() {
            "—".to_string()
        } else {
            format!(
                "{} {} {:.2}",
                c["truth"]["component"].as_str().unwrap_or(""),
                c["truth"]["corner"].as_str().unwrap_or(""),
                c["truth"]["ratio"].as_f64().unwrap_or(f64::NAN)
            )
        };
        let model: Vec<String> = runs.iter().map(|r| short(&r["verdict"])).collect();
        let modal: Vec<String> = runs.iter().map(|r| short(&r["modal_signature"])).collect();
        let _ = writeln!(
            m,
            "| {}{} | {} | {} | {truth} | {passed}/{} | {} | {} |",
            c["name"].as_str().unwrap_or(""),
            if c["passed"] == true {
                ""
            } else {
                " **FAILED**"
            },
            c["channels"].as_str().unwrap_or(""),
            c["expect"].as_str().unwrap_or(""),
            runs.len(),
            model.join(", "),
            modal.join(", ")
        );
    }
    if let Some(p) = plot {
        let _ = writeln!(m, "\n![fitted against true ratios]({p})");
    }
    if let Some(cal) = r["calibration"].as_object().filter(|c| !c.is_empty()) {
        m.push_str("\n## Detection at a threshold calibrated on the healthy runs\n\n");
        for (set, c) in cal {
            let _ = writeln!(
                m,
                "{set}: {} healthy runs; the threshold {:.2} calls {} of them ({:.0} % asked for).\n",
                c["healthy_runs"],
                c["threshold"].as_f64().unwrap_or(f64::NAN),
                c["healthy_called"],
                c["false_alarm_rate"].as_f64().unwrap_or(f64::NAN) * 100.0
            );
            m.push_str("| case | detected, right part and corner |\n| --- | --- |\n");
            for d in c["detection"].as_array().into_iter().flatten() {
                let _ = writeln!(
                    m,
                    "| {} | {}/{} |",
                    d["case"].as_str().unwrap_or(""),
                    d["detected"],
                    d["runs"]
                );
            }
            m.push('\n');
        }
    }
    m.push_str("\n## Runs\n\n");
    for c in &cases {
        let _ = writeln!(m, "**{}**\n", c["name"].as_str().unwrap_or(""));
        for l in run_lines(c) {
            let _ = writeln!(m, "- {l}");
        }
        m.push('\n');
    }
    m
}

/// The points of the degree plot: (true ratio, fitted ratio, interval) of every fault run whose
/// model-based verdict named a part.
pub fn degree_points(r: &Value) -> Vec<(f64, f64, [f64; 2])> {
    let mut points = Vec::new();
    for c in r["cases"].as_array().into_iter().flatten() {
        let Some(truth) = c["truth"]["ratio"].as_f64() else {
            continue;
        };
        for run in c["runs"].as_array().into_iter().flatten() {
            let v = &run["verdict"];
            if let (Some(ratio), Some(lo), Some(hi)) = (
                v["ratio"].as_f64(),
                v["ratio_interval"][0].as_f64(),
                v["ratio_interval"][1].as_f64(),
            ) {
                points.push((truth, ratio, [lo, hi]));
            }
        }
    }
    points
}

/// Files written atomically into one folder, in the order written.
pub(crate) struct Folder {
    dir: std::path::PathBuf,
    /// The files written so far.
    pub(crate) written: Vec<std::path::PathBuf>,
}

impl Folder {
    /// `dir`, created if need be.
    pub(crate) fn create(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            written: Vec::new(),
        })
    }

    /// Writes `bytes` as `name` in the folder, atomically.
    pub(crate) fn put(&mut self, name: &str, bytes: &[u8]) -> Result<()> {
        let p = self.dir.join(name);
        bumpstop_diagnosis::output::write_atomically(&p, bytes)?;
        self.written.push(p);
        Ok(())
    }
}

/// Writes report.json, junit.xml, report.md (and degree.png) into `dir`, each atomically.
pub fn write_all(dir: &Path, r: &Value) -> Result<Vec<std::path::PathBuf>> {
    let mut folder = Folder::create(dir)?;
    let mut put = |name: &str, bytes: &[u8]| folder.put(name, bytes);
    put("report.json", serde_json::to_string_pretty(r)?.as_bytes())?;
    put("junit.xml", junit(r).as_bytes())?;
    let points = degree_points(r);
    let plot = if points.is_empty() {
        None
    } else {
        crate::plots::degree_plot(&dir.join("degree.png"), &points)?;
        Some("degree.png")
    };
    put("report.md", markdown(r, plot).as_bytes())?;
    if plot.is_some() {
        folder.written.push(dir.join("degree.png"));
    }
    Ok(folder.written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(verdict: &str, statistic: f64, part: (&str, &str)) -> Value {
        json!({"verdict": {
            "verdict": verdict,
            "statistic": statistic,
            "false_alarm_rate": 0.05,
            "candidates": [{"component": part.0, "corner": part.1, "statistic": statistic}],
        }})
    }

    #[test]
    fn the_threshold_is_calibrated_on_the_healthy_runs_and_detection_counted_above_it() {
        // Healthy statistics 1…20: at 5 %, one run may be called, so the threshold is 19.
        let healthy: Vec<Value> = (1..=20)
            .map(|k| run("healthy", k as f64, ("spring", "FL")))
            .collect();
        let fault = vec![
            run("fault", 25.0, ("damper", "RR")),
            run("healthy", 18.0, ("damper", "RR")),
            run("fault", 30.0, ("damper", "RL")),
            run("unknown", 40.0, ("damper", "RR")),
        ];
        let cases = vec![
            json!({"name": "h", "channels": "monitor", "expect": "healthy", "truth": null, "runs": healthy}),
            json!({"name": "d", "channels": "monitor", "expect": "fault",
                   "truth": {"component": "damper", "corner": "RR", "ratio": 0.8}, "runs": fault}),
            json!({"name": "c", "channels": "corners", "expect": "healthy", "truth": null,
                   "runs": [run("healthy", 1.0, ("tire", "FL"))]}),
        ];
        let c = calibration(&cases);
        let m = &c["monitor"];
        assert_eq!(m["threshold"], 19.0);
        assert_eq!(m["healthy_called"], 1);
        assert_eq!(m["detection"][0]["detected"], 1);
        assert_eq!(m["detection"][0]["runs"], 4);
        // Too few healthy runs on the corner set to calibrate anything.
        assert!(c.get("corners").is_none());
    }
}
