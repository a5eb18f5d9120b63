//! A detection campaign's files: report.json (the plan, every drive's windows, the summary),
//! junit.xml (the healthy drives and each fault group as test cases), report.md and the plots
//! (roc.png, delay.png), each written atomically.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use super::analysis::{Group, Summary, summarise};
use super::{DriveResult, FORMAT, Plan};
use crate::report::xml_escape;

/// What report.json holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Report {
    /// [`FORMAT`].
    pub format: String,
    /// The campaign's plan.
    pub plan: Plan,
    /// The shard this report holds (`I/N`), none for the whole campaign.
    pub shard: Option<String>,
    /// The drives run, in the plan's order.
    pub results: Vec<DriveResult>,
}

impl Report {
    /// The report at `path`, checked to be a campaign's.
    pub fn read(path: &Path) -> Result<Self> {
        let file = path.display();
        let text = std::fs::read_to_string(path).with_context(|| format!("{file}: cannot read"))?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{file}: not JSON ({e})"))?;
        if value["format"] != FORMAT {
            bail!("{file}: format: expected {FORMAT}, got {}", value["format"]);
        }
        serde_json::from_value(value).map_err(|e| anyhow::anyhow!("{file}: {e}"))
    }

    /// The shards' reports joined: one plan, every drive once.
    pub fn merge(reports: &[(String, Report)]) -> Result<Self> {
        let Some((_, first)) = reports.first() else {
            bail!("no reports to merge");
        };
        let mut results: Vec<DriveResult> = Vec::new();
        for (file, r) in reports {
            if r.plan != first.plan {
                bail!("{file}: plan: expected the first report's plan, got another");
            }
            for d in &r.results {
                if results.iter().any(|x| x.drive.index == d.drive.index) {
                    bail!("{file}: drive {} is in another report too", d.drive.index);
                }
                results.push(d.clone());
            }
        }
        results.sort_by_key(|r| r.drive.index);
        Ok(Self {
            format: FORMAT.into(),
            plan: first.plan.clone(),
            shard: None,
            results,
        })
    }
}

/// Writes report.json (with the summary), junit.xml, report.md, roc.png and delay.png into
/// `dir`; returns the files written.
pub fn write_all(dir: &Path, report: &Report) -> Result<(Summary, Vec<PathBuf>)> {
    let mut folder = crate::report::Folder::create(dir)?;
    let summary = summarise(&report.results, &report.plan);
    let mut put = |name: &str, bytes: &[u8]| folder.put(name, bytes);
    let mut json = serde_json::to_value(report)?;
    json["summary"] = serde_json::to_value(&summary)?;
    put(
        "report.json",
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    put("junit.xml", junit(&summary, report).as_bytes())?;
    put("report.md", markdown(&summary, report).as_bytes())?;
    let roc: Vec<(f64, f64, f64)> = summary
        .roc
        .iter()
        .map(|p| {
            (
                p.threshold,
                p.false_alarms_per_hour,
                p.detected_within_target,
            )
        })
        .collect();
    let delays: Vec<(String, Vec<f64>)> = summary
        .groups
        .iter()
        .filter(|g| g.part == "all")
        .map(|g| {
            let d = summary
                .judged
                .iter()
                .filter(|j| j.onset.shape == g.shape && (j.onset.loss - g.loss).abs() < 1e-9)
                .filter_map(|j| j.delay_s)
                .collect();
            (group_name(g), d)
        })
        .collect();
    if !summary.roc.is_empty() && summary.healthy.drives > 0 && !summary.judged.is_empty() {
        crate::plots::roc_plot(&dir.join("roc.png"), &roc, summary.threshold)?;
        folder.written.push(dir.join("roc.png"));
    }
    if !delays.is_empty() {
        crate::plots::delay_plot(&dir.join("delay.png"), &delays)?;
        folder.written.push(dir.join("delay.png"));
    }
    Ok((summary, folder.written))
}

fn group_name(g: &Group) -> String {
    format!("{} −{:.0} %", g.shape.name(), g.loss * 100.0)
}

/// Seconds for the tables: `—` where not a number, `> drive` where never.
fn seconds(v: f64) -> String {
    if v.is_nan() {
        "—".into()
    } else if v.is_infinite() {
        "not detected".into()
    } else {
        format!("{v:.0} s")
    }
}

fn percent(v: f64) -> String {
    if v.is_nan() {
        "—".into()
    } else {
        format!("{:.0} %", v * 100.0)
    }
}

/// A fault group's line of the Markdown table.
fn group_row(g: &Group) -> String {
    format!(
        "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
        group_name(g),
        g.part,
        g.drives,
        percent(g.detected),
        percent(g.right),
        seconds(g.delay_median_s),
        seconds(g.delay_p95_s),
        seconds(g.target_s),
        percent(g.degree_within),
        g.worst_degree
            .as_ref()
            .map_or("—".into(), |(e, d)| if e.is_finite() {
                format!("{e:.1} ({d})")
            } else {
                format!("not settled ({d})")
            }),
        if g.passed { "pass" } else { "FAIL" }
    )
}

/// The Markdown report.
pub fn markdown(summary: &Summary, report: &Report) -> String {
    let p = &report.plan;
    let h = &summary.healthy;
    let mut x = String::from("# Running verdict: false alarms and time to detect\n\n");
    let _ = writeln!(
        x,
        "MuJoCo → Zenoh → the monitor (projected camera, consumer IMU), a {} s window every \
         {} s, the change detector at h = {:.2}. Roads of class A, B and C at 10–30 km/h.\n",
        p.window_s, p.every_s, summary.threshold
    );
    let _ = writeln!(x, "## Healthy driving\n");
    if h.drives == 0 {
        let _ = writeln!(x, "None in this plan.\n");
    } else {
        let _ = writeln!(
            x,
            "{} drives, {:.2} h watched: **{} false alarms, {:.3} per hour** (95 % interval \
             {:.3}–{:.3}; design ≤ 0.1): {}.\n",
            h.drives,
            h.hours,
            h.false_alarms,
            h.per_hour,
            h.per_hour_ci95[0],
            h.per_hour_ci95[1],
            if summary.healthy_passed {
                "pass"
            } else {
                "FAIL"
            }
        );
    }
    for (drive, alarms) in &h.alarms {
        for a in alarms {
            let _ = writeln!(
                x,
                "- {drive}: {} {} {} at {:.0} s (ratio {:.3})",
                a.component, a.corner, a.direction, a.time_s, a.ratio
            );
        }
    }
    let l = &summary.loads;
    if l.drives > 0 {
        let _ = writeln!(
            x,
            "\n## A passenger getting in\n\n{} drives on which a load is put on board at {} s \
             (80 kg in front or behind, or 100 kg in the boot) and no part fails: **{} alarmed**: \
             {}.\n",
            l.drives,
            p.onset_s,
            l.alarms.len(),
            if l.passed { "pass" } else { "FAIL" }
        );
        for (drive, a) in &l.alarms {
            let _ = writeln!(
                x,
                "- {drive}: {} {} {} at {:.0} s (ratio {:.3})",
                a.component, a.corner, a.direction, a.time_s, a.ratio
            );
        }
    }
    let _ = writeln!(x, "\n## Faults starting mid-drive\n");
    let _ = writeln!(
        x,
        "Onset at {} s; a step, or a ramp over {} s. Detected: an alarm after the onset; right: \
         it names the part and corner, as a loss; degree: the part's ratio in the first window \
         wholly after it reached its size, within {:.0} points.\n",
        p.onset_s,
        p.ramp_s,
        super::analysis::DEGREE_TOLERANCE * 100.0
    );
    x.push_str(
        "| fault | part | drives | detected | right | median | 95th pct | target | degree \
         within 5 pts | worst degree (points) | |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---|---|\n",
    );
    for g in &summary.groups {
        let _ = writeln!(x, "{}", group_row(g));
    }
    let _ = writeln!(
        x,
        "\n## ROC over the threshold\n\n| h | false alarms / h | detected within target | \
         median time to detect |\n|---:|---:|---:|---:|"
    );
    for r in &summary.roc {
        let _ = writeln!(
            x,
            "| {:.2} | {:.3} | {} | {} |",
            r.threshold,
            r.false_alarms_per_hour,
            percent(r.detected_within_target),
            seconds(r.delay_median_s)
        );
    }
    let _ = writeln!(
        x,
        "\nAbove the design threshold a failing drive's later windows were not all diagnosed, \
         so there detection is a lower bound.\n\n![ROC](roc.png)\n![time to detect](delay.png)\n"
    );
    let _ = writeln!(
        x,
        "## Cost\n\n{} windows diagnosed, {:.2} s each on average: {:.0} % of one core at a \
         verdict every {} s.",
        summary.windows,
        summary.window_cost_s,
        100.0 * summary.window_cost_s / p.every_s,
        p.every_s
    );
    let failed: Vec<&DriveResult> = report
        .results
        .iter()
        .filter(|r| r.error.is_some())
        .collect();
    if !failed.is_empty() {
        let _ = writeln!(x, "\n## Drives that failed\n");
        for r in failed {
            let _ = writeln!(
                x,
                "- {}: {}",
                r.drive.label(),
                r.error.as_deref().unwrap_or("")
            );
        }
    }
    x
}

/// JUnit XML: the healthy drives and each fault group, one test case each.
pub fn junit(summary: &Summary, report: &Report) -> String {
    let mut cases: Vec<(String, bool, String)> = Vec::new();
    if summary.healthy.drives > 0 {
        cases.push((
            "healthy driving".into(),
            summary.healthy_passed,
            format!(
                "{} false alarms in {:.2} h: {:.3} per hour (95 % interval {:.3}–{:.3})",
                summary.healthy.false_alarms,
                summary.healthy.hours,
                summary.healthy.per_hour,
                summary.healthy.per_hour_ci95[0],
                summary.healthy.per_hour_ci95[1]
            ),
        ));
    }
    if summary.loads.drives > 0 {
        cases.push((
            "a load put on board".into(),
            summary.loads.passed,
            format!(
                "{} of {} drives a load joins alarmed",
                summary.loads.alarms.len(),
                summary.loads.drives
            ),
        ));
    }
    for g in &summary.groups {
        cases.push((
            format!("{} {}", group_name(g), g.part),
            g.passed,
            group_row(g),
        ));
    }
    let failures = cases.iter().filter(|c| !c.1).count();
    let wall: f64 = report.results.iter().map(|r| r.wall_s).sum();
    let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        x,
        "<testsuites name=\"bumpstop detection\" tests=\"{}\" failures=\"{failures}\" \
         time=\"{wall:.1}\">\n  <testsuite name=\"detection\" tests=\"{}\" failures=\"{failures}\">",
        cases.len(),
        cases.len()
    );
    for (name, passed, text) in &cases {
        let _ = writeln!(
            x,
            "    <testcase classname=\"detection\" name=\"{}\">",
            xml_escape(name)
        );
        if !passed {
            let _ = writeln!(x, "      <failure message=\"{}\"/>", xml_escape(text));
        }
        let _ = writeln!(
            x,
            "      <system-out>{}</system-out>\n    </testcase>",
            xml_escape(text)
        );
    }
    x.push_str("  </testsuite>\n</testsuites>\n");
    x
}
