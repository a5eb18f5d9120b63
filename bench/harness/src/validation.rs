//! Closed-loop validation: each case of a suite driven on its seeded roads (MuJoCo → Zenoh →
//! the monitor, or the reference model's corner accelerations), identified, diagnosed against
//! its baseline, and the verdict judged against the case's truth.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use bumpstop_models::Scenario;
use serde::Serialize;

use super::suite::{Case, ChannelSet, Expect};
use bumpstop_diagnosis::baseline::Baseline;
use bumpstop_diagnosis::drive::{Drive, DriveSetup, identify};
use bumpstop_diagnosis::records::{RecordRead, ZSource};
use bumpstop_diagnosis::{DiagnosisOptions, Verdict, VerdictKind, diagnose};

/// White noise on the reference model's corner accelerations, as a fraction of each channel's
/// standard deviation (the modal campaign's).
pub const CORNER_NOISE: f64 = 0.05;

/// The truth a fault case is judged against.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Truth {
    /// The part at fault.
    pub component: bumpstop_models::Component,
    /// The corner it is at.
    pub corner: bumpstop_models::Corner,
    /// Its scale against the healthy value (1: healthy).
    pub ratio: f64,
}

/// One seed of a case, run and judged.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Run {
    /// The road seed.
    pub seed: u64,
    /// Whether the run passed.
    pub passed: bool,
    /// Why it failed, or what it was judged on.
    pub judgement: String,
    /// The model-based verdict (the one judged) and the modal signature beside it; none where
    /// the run failed before a verdict.
    pub verdict: Option<Verdict>,
    /// The modal signature's verdict, beside the judged one.
    pub modal_signature: Option<Verdict>,
    /// The error the run failed with, where it failed.
    pub error: Option<String>,
    /// Wall-clock time of the run, s.
    pub wall_s: f64,
}

/// A case's runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseResult {
    /// The case's index in its suite.
    pub index: usize,
    /// The case's name.
    pub name: String,
    /// The channel set's name (`monitor` or `corners`).
    pub channels: &'static str,
    /// The verdict it must give.
    pub expect: Expect,
    /// The fault the verdict must name; none for a case without one.
    pub truth: Option<Truth>,
    /// How far the verdict's ratio may miss the truth's, a ratio.
    pub degree_tolerance: f64,
    /// Whether it had runs and every one passed.
    pub passed: bool,
    /// One run per seed, in the case's order.
    pub runs: Vec<Run>,
}

/// The scenario closed-loop: the simulator publishing on a private Zenoh bus, the monitor on
/// it, and the monitor's `exact` displacement with the IMU's gyro rates — as `monitor
/// --diagnose` takes them from the bus — cut as one window over the whole drive and identified.
fn drive_over_bus(s: &Scenario, setup: &DriveSetup, name: &str) -> Result<Drive> {
    use bumpstop_diagnosis::online::{RunningDiagnosis, Windowing, identify_window};
    let topics = bumpstop_transport::topics::Topics::new("bumpstop");
    let mut running = RunningDiagnosis::new(Windowing::whole("exact"));
    let imu = topics.imu();
    let (samples, _, _) = super::closed_loop::run_over_bus(
        s,
        "bumpstop",
        bumpstop_monitor::MonitorOptions::default(),
        &mut |r| {
            if r.topic == imu {
                running.push_imu(&r.bytes);
            }
        },
    )?;
    samples.iter().for_each(|x| running.push_sample(x));
    let window = running
        .last()
        .context("the monitor gave no displacement, or the IMU no rates")?;
    Ok(identify_window(&window, setup, name)?)
}

/// The baseline a case set is diagnosed against: learnt from `drives` of the healthy car, or
/// the preset's nominal car.
pub fn learn_baseline(
    drives: Option<&Case>,
    preset: &str,
    scratch: &Path,
    progress: &mut dyn FnMut(),
) -> Result<Baseline> {
    let Some(case) = drives else {
        return Ok(Baseline::nominal(preset)?);
    };
    let mut found = Vec::new();
    for &seed in &case.seeds {
        found.push(
            drive(case, seed, scratch).with_context(|| format!("{}: seed {seed}", case.name))?,
        );
        progress();
    }
    Baseline::learn(preset, &found).with_context(|| case.name.clone())
}

/// The case's drive on `seed`: simulated, written to `scratch`, identified.
pub fn drive(case: &Case, seed: u64, scratch: &Path) -> Result<Drive> {
    let s = case.seeded(seed)?;
    let mut setup = DriveSetup {
        preset: s.preset.clone(),
        speed_kmh: Some(s.speed_mps * 3.6),
        read: RecordRead {
            z_source: ZSource::Exact,
            rate_hz: 100.0,
            namespace: "bumpstop".into(),
            channels: Vec::new(),
        },
    };
    let (path, channels) = match case.channels {
        ChannelSet::Monitor => {
            let name = format!("{} seed {seed} over the bus", case.name);
            return drive_over_bus(&s, &setup, &name)
                .with_context(|| format!("seed {seed} closed-loop"));
        }
        ChannelSet::Corners => {
            use bumpstop_models::linear_run::{Noise, linear_road_record};
            let path = scratch.join(format!("case-{}-seed-{seed}.csv", slug(&case.name)));
            let noise = Noise {
                fraction: CORNER_NOISE,
                seed: 10_000 + seed,
            };
            let record = linear_road_record(&s, 100.0, Some(noise))?;
            bumpstop_diagnosis::records::write_csv(&path, &record)?;
            let names = ["acc_FL", "acc_FR", "acc_RL", "acc_RR"];
            (path, names.map(String::from).to_vec())
        }
    };
    setup.read.channels = channels;
    let drive = identify(&path, &setup);
    let _ = std::fs::remove_file(&path);
    Ok(drive?)
}

/// A file-name-safe form of a case name.
pub fn slug(name: &str) -> String {
    name.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect()
}

/// Whether `v` is what `case` expects.
fn judge(case: &Case, v: &Verdict) -> (bool, String) {
    match (case.expect, v.verdict) {
        (Expect::Healthy, VerdictKind::Healthy) => (true, "healthy, as expected".into()),
        (Expect::NotFault, VerdictKind::Healthy | VerdictKind::Unknown) => {
            (true, format!("{}, not a fault, as expected", v.describe()))
        }
        (Expect::Fault, VerdictKind::Fault) => {
            let f = case.fault.expect("a fault case has its fault");
            let corner_ok = v
                .corner
                .as_deref()
                .is_some_and(|c| c.split('/').any(|x| x == f.corner.name()));
            let ratio = v.ratio.unwrap_or(f64::NAN);
            let miss = (ratio - f.ratio).abs();
            if v.component != Some(f.component) || !corner_ok {
                (
                    false,
                    format!("wrong part: {} (truth {})", v.describe(), f.label()),
                )
            } else if miss.is_nan() || miss > case.degree_tolerance {
                (
                    false,
                    format!(
                        "degree {:.3} is {:.1} points from the truth {:.3} (tolerance {:.1})",
                        ratio,
                        miss * 100.0,
                        f.ratio,
                        case.degree_tolerance * 100.0
                    ),
                )
            } else {
                (
                    true,
                    format!(
                        "{} (truth {}, {:+.1} points)",
                        v.describe(),
                        f.label(),
                        (ratio - f.ratio) * 100.0
                    ),
                )
            }
        }
        (_, _) => (
            false,
            format!(
                "expected {}, got {}",
                expect_name(case.expect),
                v.describe()
            ),
        ),
    }
}

/// What `e` expects, in words, for judgements.
pub fn expect_name(e: Expect) -> &'static str {
    match e {
        Expect::Healthy => "healthy",
        Expect::Fault => "fault",
        Expect::NotFault => "not a fault (healthy or unknown)",
        Expect::TracksTruth => "the displacement following the truth",
    }
}

/// A `tracks-truth` run: the scenario closed-loop over the bus, the monitor's `exact`
/// displacement against the truth the bus carried.
fn track(case: &Case, seed: u64) -> Run {
    let start = Instant::now();
    let limits = case.limits.unwrap_or(super::suite::DEFAULT_LIMITS);
    let result = (|| -> Result<crate::truth::MethodErrors> {
        let s = case.seeded(seed)?;
        let (samples, mut truth, monitor) = super::closed_loop::run_over_bus(
            &s,
            "bumpstop",
            bumpstop_monitor::MonitorOptions::default(),
            &mut |_| {},
        )?;
        let report = crate::truth::compare(&samples, &mut truth, &monitor.counts);
        report
            .exact
            .context("no `exact` displacement with truth beside it")
    })();
    let wall_s = start.elapsed().as_secs_f64();
    let (passed, judgement, error) = match result {
        Ok(e) => {
            let passed = e.rms_error_mm <= limits.rms_error_mm
                && e.peak_error_mm.abs() <= limits.peak_error_mm;
            let figures = format!(
                "exact: peak {:.2} mm, peak error {:+.2} mm (limit {:.2}), RMS error {:.2} mm (limit {:.2})",
                e.peak_mm,
                e.peak_error_mm,
                limits.peak_error_mm,
                e.rms_error_mm,
                limits.rms_error_mm
            );
            (passed, figures, None)
        }
        Err(e) => (
            false,
            format!("the run failed: {e:#}"),
            Some(format!("{e:#}")),
        ),
    };
    Run {
        seed,
        passed,
        judgement,
        verdict: None,
        modal_signature: None,
        error,
        wall_s,
    }
}

/// Runs one seed of a case: never an error — a run that fails is a failed run, with its reason.
pub fn run_seed(
    case: &Case,
    seed: u64,
    scratch: &Path,
    baseline: &Baseline,
    options: &DiagnosisOptions,
) -> Run {
    if case.expect == Expect::TracksTruth {
        return track(case, seed);
    }
    let start = Instant::now();
    let result = (|| -> Result<(Verdict, Verdict)> {
        let d = drive(case, seed, scratch)?;
        let diagnosis = diagnose(&d, baseline, &case.scenario.preset, options)?;
        Ok((diagnosis.model, diagnosis.modal))
    })();
    let wall_s = start.elapsed().as_secs_f64();
    match result {
        Ok((model, modal)) => {
            let (passed, judgement) = judge(case, &model);
            Run {
                seed,
                passed,
                judgement,
                verdict: Some(model),
                modal_signature: Some(modal),
                error: None,
                wall_s,
            }
        }
        Err(e) => Run {
            seed,
            passed: false,
            judgement: format!("the run failed: {e:#}"),
            verdict: None,
            modal_signature: None,
            error: Some(format!("{e:#}")),
            wall_s,
        },
    }
}

/// The case's result from its runs.
pub fn case_result(index: usize, case: &Case, runs: Vec<Run>) -> CaseResult {
    CaseResult {
        index,
        name: case.name.clone(),
        channels: case.channels.name(),
        expect: case.expect,
        truth: case.fault.map(|f| Truth {
            component: f.component,
            corner: f.corner,
            ratio: f.ratio,
        }),
        degree_tolerance: case.degree_tolerance,
        passed: !runs.is_empty() && runs.iter().all(|r| r.passed),
        runs,
    }
}

/// A scratch folder for the runs' records (each removed as its run ends), removed with all in
/// it when dropped: at the end, on an error and on a panic alike.
#[derive(Debug)]
pub struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The scratch folder of this process's runs.
pub fn scratch_dir() -> Result<Scratch> {
    let dir = std::env::temp_dir().join(format!("bumpstop-validate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    Ok(Scratch(dir))
}

/// A suite run: each case's result, and the baselines they were judged against.
#[derive(Debug)]
pub struct SuiteRun {
    /// The results of the cases run, in the suite's order.
    pub cases: Vec<CaseResult>,
    /// Per channel set: the baseline and the seeds it was learnt on.
    pub baselines: Vec<(ChannelSet, Baseline, Option<Vec<u64>>)>,
    /// Seeds driven (not counting the baselines').
    pub runs: u64,
}

/// What a suite run is doing, for a progress display.
#[derive(Debug, Clone)]
pub enum Progress {
    /// Runs in all (the cases' seeds and the baselines').
    Total(u64),
    /// Now running this.
    Now(String),
    /// One run finished.
    Done,
}

/// Runs the cases of `suite` (as the user `named` it, for errors) that shard `(i, n)` holds
/// (every `n`-th from `i`; all without a shard): a baseline per channel set they use, learnt
/// first, then every seed of every case, judged with `options`.
pub fn run_suite(
    suite: &super::suite::Suite,
    named: &str,
    shard: Option<(usize, usize)>,
    options: &DiagnosisOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<SuiteRun> {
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
    progress(Progress::Total(runs + baseline_runs));
    let scratch = scratch_dir()?;
    let preset = &suite.cases[mine.first().copied().unwrap_or(0)]
        .scenario
        .preset;
    let mut baselines = Vec::new();
    for &set in &sets {
        progress(Progress::Now(format!(
            "learning the {} baseline",
            set.name()
        )));
        let case = suite.baseline_case(set);
        let b = learn_baseline(case, preset, &scratch, &mut || progress(Progress::Done))
            .map_err(|e| anyhow::anyhow!("{named}: {e:#}"))?;
        baselines.push((set, b, case.map(|c| c.seeds.clone())));
    }
    let mut cases = Vec::new();
    for &k in &mine {
        let case = &suite.cases[k];
        let baseline = &baselines
            .iter()
            .find(|(s, ..)| *s == case.channels)
            .expect("a baseline per channel set")
            .1;
        let mut case_runs = Vec::new();
        for &seed in &case.seeds {
            progress(Progress::Now(format!("{} seed {seed}", case.name)));
            case_runs.push(run_seed(case, seed, &scratch, baseline, options));
            progress(Progress::Done);
        }
        cases.push(case_result(k, case, case_runs));
    }
    Ok(SuiteRun {
        cases,
        baselines,
        runs,
    })
}
