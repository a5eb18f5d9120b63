//! What a detection campaign's drives show: the change detector run again over the kept part
//! tests at its design threshold (and over a grid of thresholds, the ROC), false alarms per
//! hour of healthy driving with a Poisson interval, and per fault the detection rate, the
//! naming of the part, the time to detect from the onset and the degree once settled.

use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF};

use bumpstop_diagnosis::change::{
    Alarm, ChangeDetector, Design, FALSE_ALARMS_PER_HOUR, WindowTests,
};

use super::{DriveResult, Onset, Plan, Shape};

/// How far the settled degree may miss the truth, a ratio (5 points).
pub const DEGREE_TOLERANCE: f64 = 0.05;
/// The shares a fault group must reach: detected, and of those the part and corner right.
pub const DETECTED_SHARE: f64 = 0.95;
/// The share of detections that must name the right part and corner.
pub const RIGHT_SHARE: f64 = 0.90;
/// Thresholds of the ROC, besides the design threshold.
const ROC_THRESHOLDS: [f64; 13] = [
    2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 9.0, 10.0, 11.0, 12.0, 14.0, 16.0, 20.0,
];
/// Slack on a time to detect against its target, s: window ends are sums of steps.
const TIME_SLACK_S: f64 = 1e-6;

/// The alarms over a drive's windows at threshold `h`: each alarm restarts the detector
/// (`renew`), or only the first is raised.
pub fn alarms(result: &DriveResult, plan: &Plan, h: f64, renew: bool) -> Vec<Alarm> {
    let design = Design {
        threshold: h,
        ..Design::for_false_alarms(FALSE_ALARMS_PER_HOUR, plan.window_s)
    };
    let fresh = || ChangeDetector::new(design, plan.every_s);
    let mut detector = fresh();
    let mut out = Vec::new();
    for tests in tested(result) {
        if let Some(a) = detector.push_tests(&tests) {
            out.push(Alarm {
                time_s: tests.end_s,
                ..a.clone()
            });
            if !renew {
                break;
            }
            detector = fresh();
        }
    }
    out
}

/// The windows of a drive that tested parts, in order, each marked unexplained where its verdict
/// was `unknown` (as the detector reads it live).
fn tested(result: &DriveResult) -> impl Iterator<Item = WindowTests> + '_ {
    result.windows.iter().filter_map(|w| {
        let t = w.tests.as_ref().filter(|t| !t.parts.is_empty())?;
        Some(WindowTests {
            unexplained: w.verdict == "unknown",
            ..t.clone()
        })
    })
}

/// Hours of driving the detector watched on a drive: a verdict's step per window tested.
fn watched_hours(result: &DriveResult, plan: &Plan) -> f64 {
    tested(result).count() as f64 * plan.every_s / 3600.0
}

/// An exact (Garwood) 95 % interval of a Poisson rate: `count` events in `hours`.
pub fn poisson_interval(count: usize, hours: f64) -> [f64; 2] {
    let quantile = |dof: f64, p: f64| {
        ChiSquared::new(dof).map_or(f64::NAN, |d| d.inverse_cdf(p)) / 2.0 / hours
    };
    let lower = if count == 0 {
        0.0
    } else {
        quantile(2.0 * count as f64, 0.025)
    };
    [lower, quantile(2.0 * count as f64 + 2.0, 0.975)]
}

/// The healthy drives at the design threshold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Healthy {
    /// Drives, and those that failed to run.
    pub drives: usize,
    /// Drives that failed to run.
    pub failed: usize,
    /// Hours the detector watched.
    pub hours: f64,
    /// False alarms (each restarting the detector).
    pub false_alarms: usize,
    /// False alarms per hour, and its 95 % interval.
    pub per_hour: f64,
    /// The 95 % interval of `per_hour`.
    pub per_hour_ci95: [f64; 2],
    /// Per drive, its label and the alarms it raised.
    pub alarms: Vec<(String, Vec<Alarm>)>,
}

/// The healthy drives' false alarms at threshold `h`.
pub fn healthy(results: &[DriveResult], plan: &Plan, h: f64) -> Healthy {
    let drives: Vec<&DriveResult> = results
        .iter()
        .filter(|r| r.drive.onset.is_none() && r.drive.load.is_none())
        .collect();
    // (An empty sum is −0.)
    let hours = drives.iter().map(|r| watched_hours(r, plan)).sum::<f64>() + 0.0;
    let alarms: Vec<(String, Vec<Alarm>)> = drives
        .iter()
        .map(|r| (r.drive.label(), self::alarms(r, plan, h, true)))
        .collect();
    let count = alarms.iter().map(|(_, a)| a.len()).sum();
    Healthy {
        drives: drives.len(),
        failed: drives.iter().filter(|r| r.error.is_some()).count(),
        hours,
        false_alarms: count,
        per_hour: count as f64 / hours.max(1e-12),
        per_hour_ci95: poisson_interval(count, hours.max(1e-12)),
        alarms: alarms.into_iter().filter(|(_, a)| !a.is_empty()).collect(),
    }
}

/// The drives a load joins, at threshold `h`: none may alarm.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Loads {
    /// Drives.
    pub drives: usize,
    /// Drives that failed to run.
    pub failed: usize,
    /// The drives that alarmed, and their first alarm.
    pub alarms: Vec<(String, Alarm)>,
    /// Whether there were drives and none alarmed or failed.
    pub passed: bool,
}

/// The drives a load joins, judged at threshold `h`.
pub fn loads(results: &[DriveResult], plan: &Plan, h: f64) -> Loads {
    let drives: Vec<&DriveResult> = results.iter().filter(|r| r.drive.load.is_some()).collect();
    let alarms: Vec<(String, Alarm)> = drives
        .iter()
        .filter_map(|r| {
            let a = self::alarms(r, plan, h, false).into_iter().next()?;
            Some((r.drive.label(), a))
        })
        .collect();
    let failed = drives.iter().filter(|r| r.error.is_some()).count();
    Loads {
        drives: drives.len(),
        failed,
        passed: !drives.is_empty() && failed == 0 && alarms.is_empty(),
        alarms,
    }
}

/// One failing drive judged at threshold `h`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Judged {
    /// The drive's label.
    pub label: String,
    /// Its seed.
    pub seed: u64,
    /// The part that failed, and how.
    pub onset: Onset,
    /// The alarm it raised, if any.
    pub alarm: Option<Alarm>,
    /// Whether it was raised before the onset (a false alarm).
    pub early: bool,
    /// Time from the onset to the alarm, s (none without an alarm after the onset).
    pub delay_s: Option<f64>,
    /// Whether the alarm named the failed part at its corner, as a loss.
    pub right: bool,
    /// The failed part's ratio in the first window that holds only the failed car, and the
    /// truth there; none where the drive was not diagnosed that far.
    pub settled: Option<[f64; 2]>,
    /// The error the drive failed with.
    pub error: Option<String>,
}

/// `result` (a failing drive) judged at threshold `h`.
pub fn judge(result: &DriveResult, plan: &Plan, h: f64) -> Option<Judged> {
    let onset = result.drive.onset?;
    let alarm = alarms(result, plan, h, false).into_iter().next();
    let early = alarm.as_ref().is_some_and(|a| a.time_s < onset.start_s);
    let delay_s = alarm
        .as_ref()
        .filter(|_| !early)
        .map(|a| a.time_s - onset.start_s);
    let right = alarm.as_ref().is_some_and(|a| {
        !early
            && a.component == onset.component.name()
            && a.corner == onset.corner.name()
            && a.direction == "loss"
    });
    Some(Judged {
        label: result.drive.label(),
        seed: result.drive.seed,
        onset,
        alarm,
        early,
        delay_s,
        right,
        settled: settled_degree(result, &onset, plan),
        error: result.error.clone(),
    })
}

/// The failed part's fitted ratio in the first window wholly after it reached its size, and
/// the truth.
fn settled_degree(result: &DriveResult, onset: &Onset, plan: &Plan) -> Option<[f64; 2]> {
    let settled = onset.settled_s(plan.window_s);
    let tests = tested(result).find(|t| t.end_s >= settled - 1e-6)?;
    let part = tests
        .parts
        .iter()
        .find(|p| p.component == onset.component.name() && p.corner == onset.corner.name())?;
    Some([part.ratio, 1.0 - onset.loss])
}

/// A group of failing drives (one shape and loss, and a part or all parts) at threshold `h`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Group {
    /// `step` or `ramp`.
    pub shape: Shape,
    /// The loss, a fraction.
    pub loss: f64,
    /// The part (`spring FL`…), or `all`.
    pub part: String,
    /// Drives.
    pub drives: usize,
    /// Share detected after the onset within the drive.
    pub detected: f64,
    /// Share detected within the target time.
    pub within_target: f64,
    /// Of the detected, the share that named the part and corner.
    pub right: f64,
    /// Median and 95th percentile of the time to detect, s (infinite where more than that
    /// share was not detected).
    pub delay_median_s: f64,
    /// The 95th percentile of the time to detect, s.
    pub delay_p95_s: f64,
    /// Share of drives whose settled degree is within [`DEGREE_TOLERANCE`].
    pub degree_within: f64,
    /// The largest settled degree error, points, and its drive.
    pub worst_degree: Option<(f64, String)>,
    /// Drives that alarmed before the onset.
    pub early: usize,
    /// Drives that failed to run.
    pub failed: usize,
    /// The time to detect it is judged on, s.
    pub target_s: f64,
    /// Whether it meets every target.
    pub passed: bool,
}

/// `q`-quantile (nearest rank) of `values`, infinities included.
fn quantile(mut values: Vec<f64>, q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let rank = ((q * values.len() as f64).ceil() as usize).clamp(1, values.len());
    values[rank - 1]
}

/// The group of `judged` drives.
pub fn group(shape: Shape, loss: f64, part: String, judged: &[&Judged], plan: &Plan) -> Group {
    let n = judged.len();
    let share = |k: usize, of: usize| {
        if of == 0 {
            f64::NAN
        } else {
            k as f64 / of as f64
        }
    };
    let target_s = plan.target_s(shape);
    let delays: Vec<f64> = judged
        .iter()
        .map(|j| j.delay_s.unwrap_or(f64::INFINITY))
        .collect();
    let detected = judged.iter().filter(|j| j.delay_s.is_some()).count();
    let within = delays
        .iter()
        .filter(|d| **d <= target_s + TIME_SLACK_S)
        .count();
    let right = judged.iter().filter(|j| j.right).count();
    let errors: Vec<(f64, String)> = judged
        .iter()
        .map(|j| {
            let miss = j.settled.map_or(f64::INFINITY, |[r, t]| (r - t).abs());
            (miss * 100.0, j.label.clone())
        })
        .collect();
    let degree_within = errors
        .iter()
        .filter(|(e, _)| *e <= DEGREE_TOLERANCE * 100.0)
        .count();
    let worst_degree = errors.into_iter().max_by(|a, b| a.0.total_cmp(&b.0));
    let (delay_median_s, delay_p95_s) = (quantile(delays.clone(), 0.5), quantile(delays, 0.95));
    let failed = judged.iter().filter(|j| j.error.is_some()).count();
    let mut g = Group {
        shape,
        loss,
        part,
        drives: n,
        detected: share(detected, n),
        within_target: share(within, n),
        right: share(right, detected),
        delay_median_s,
        delay_p95_s,
        degree_within: share(degree_within, n),
        worst_degree,
        early: judged.iter().filter(|j| j.early).count(),
        failed,
        target_s,
        passed: false,
    };
    g.passed = n > 0
        && failed == 0
        && g.detected >= DETECTED_SHARE
        && g.right >= RIGHT_SHARE
        && g.delay_median_s <= target_s + TIME_SLACK_S
        && g.delay_p95_s <= target_s + TIME_SLACK_S
        && g.degree_within >= RIGHT_SHARE;
    g
}

/// One threshold of the ROC: false alarms per hour on the healthy drives, and on the failing
/// drives the share detected within the target and the median time to detect.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RocPoint {
    /// The threshold h.
    pub threshold: f64,
    /// False alarms per hour.
    pub false_alarms_per_hour: f64,
    /// Share of failing drives detected within their target.
    pub detected_within_target: f64,
    /// Median time to detect over the failing drives, s.
    pub delay_median_s: f64,
}

/// The ROC over [`ROC_THRESHOLDS`] and the design threshold. A failing drive is diagnosed until the design threshold's
/// alarm and a settled window: above the design threshold a later alarm may lie beyond what
/// was diagnosed, so there the detection is a lower bound.
pub fn roc(results: &[DriveResult], plan: &Plan) -> Vec<RocPoint> {
    let design = Design::for_false_alarms(FALSE_ALARMS_PER_HOUR, plan.window_s).threshold;
    let mut thresholds = ROC_THRESHOLDS.to_vec();
    thresholds.push(design);
    thresholds.sort_by(f64::total_cmp);
    thresholds
        .into_iter()
        .map(|h| {
            let judged: Vec<Judged> = results.iter().filter_map(|r| judge(r, plan, h)).collect();
            let refs: Vec<&Judged> = judged.iter().collect();
            let within = refs
                .iter()
                .filter(|j| {
                    j.delay_s
                        .is_some_and(|d| d <= plan.target_s(j.onset.shape) + TIME_SLACK_S)
                })
                .count();
            let delays = refs
                .iter()
                .map(|j| j.delay_s.unwrap_or(f64::INFINITY))
                .collect();
            RocPoint {
                threshold: h,
                false_alarms_per_hour: healthy(results, plan, h).per_hour,
                detected_within_target: within as f64 / refs.len().max(1) as f64,
                delay_median_s: quantile(delays, 0.5),
            }
        })
        .collect()
}

/// The campaign's judgement at the design threshold: the healthy drives, each fault group
/// (per shape and loss: all parts, then each part at each corner) and the ROC.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The design threshold judged at.
    pub threshold: f64,
    /// The healthy drives.
    pub healthy: Healthy,
    /// Whether the healthy drives meet the design false-alarm rate.
    pub healthy_passed: bool,
    /// The drives a load joins.
    pub loads: Loads,
    /// The fault groups.
    pub groups: Vec<Group>,
    /// Every failing drive, judged.
    pub judged: Vec<Judged>,
    /// The ROC.
    pub roc: Vec<RocPoint>,
    /// Mean wall time of a window's diagnosis, s, and windows diagnosed.
    pub window_cost_s: f64,
    /// Windows diagnosed.
    pub windows: usize,
}

/// The campaign judged at the design threshold.
pub fn summarise(results: &[DriveResult], plan: &Plan) -> Summary {
    let h = Design::for_false_alarms(FALSE_ALARMS_PER_HOUR, plan.window_s).threshold;
    let judged: Vec<Judged> = results.iter().filter_map(|r| judge(r, plan, h)).collect();
    let mut groups = Vec::new();
    for &shape in &plan.shapes {
        for &loss in &plan.losses {
            let all: Vec<&Judged> = judged
                .iter()
                .filter(|j| j.onset.shape == shape && (j.onset.loss - loss).abs() < 1e-9)
                .collect();
            if all.is_empty() {
                continue;
            }
            groups.push(group(shape, loss, "all".into(), &all, plan));
            for &component in &plan.components {
                for &corner in &plan.corners {
                    let part: Vec<&Judged> = all
                        .iter()
                        .filter(|j| j.onset.component == component && j.onset.corner == corner)
                        .copied()
                        .collect();
                    if !part.is_empty() {
                        let name = format!("{} {}", component.name(), corner.name());
                        groups.push(group(shape, loss, name, &part, plan));
                    }
                }
            }
        }
    }
    let healthy = healthy(results, plan, h);
    let costs: Vec<f64> = results
        .iter()
        .flat_map(|r| r.windows.iter().filter_map(|w| w.took_s))
        .collect();
    Summary {
        threshold: h,
        healthy_passed: healthy.failed == 0
            && healthy.drives > 0
            && healthy.per_hour <= FALSE_ALARMS_PER_HOUR,
        healthy,
        loads: loads(results, plan, h),
        groups,
        judged,
        roc: roc(results, plan),
        window_cost_s: costs.iter().sum::<f64>() / costs.len().max(1) as f64,
        windows: costs.len(),
    }
}

#[cfg(test)]
mod tests;
