//! The running verdict's campaign: healthy drives, for the change detector's false alarms per
//! hour, and drives on which one part starts to fail mid-drive (a step or a ramp), for its time
//! to detect, detection rate and naming of the part — each drive MuJoCo → Zenoh → the monitor
//! (projected camera, consumer IMU), its windows diagnosed as `monitor --diagnose` diagnoses
//! them ([`bumpstop_diagnosis::replay`]). Every window's part tests are kept, so the detector
//! can be run again at any threshold ([`analysis`]: the ROC).

use std::time::Instant;

use anyhow::{Context, Result, bail};
use bumpstop_models::{Component, Corner, Scenario};
use serde::{Deserialize, Serialize};

use bumpstop_diagnosis::baseline::Baseline;
use bumpstop_diagnosis::change::WindowTests;
use bumpstop_diagnosis::drive::DriveSetup;
use bumpstop_diagnosis::online::{OnlineSettings, Published, Windowing};
use bumpstop_diagnosis::records::{RecordRead, ZSource};
use bumpstop_diagnosis::replay::{Replay, gyro_rates};

pub mod analysis;
pub mod report;

/// The format tag of a campaign's report.json.
pub const FORMAT: &str = "bumpstop-detection-1";

/// Road classes and speeds the drives cycle through.
const CLASSES: [&str; 3] = ["A", "B", "C"];
const SPEEDS_KMH: [f64; 5] = [10.0, 20.0, 30.0, 15.0, 25.0];

/// Who gets in on a load drive, in turn: a front passenger, a rear one, luggage in the boot.
pub const PASSENGERS: [(f64, f64, f64); 3] =
    [(80.0, 1.2, -0.37), (80.0, 2.1, 0.37), (100.0, 3.3, 0.0)];

fn default_load_drives() -> u64 {
    10
}

/// How a fault develops from its onset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// At once.
    Step,
    /// Linearly over the plan's `ramp_s`.
    Ramp,
}

impl Shape {
    /// Its name, as the plan and the report spell it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Step => "step",
            Self::Ramp => "ramp",
        }
    }
}

/// What the campaign drives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Healthy driving the detector watches, h, cut into drives of `watch_s` each.
    pub healthy_hours: f64,
    /// What each healthy drive gives the detector to watch, s (after its first window fills).
    pub watch_s: f64,
    /// Losses of a part, fractions of its healthy value (0.2: the part at 80 %).
    pub losses: Vec<f64>,
    /// How the faults develop.
    pub shapes: Vec<Shape>,
    /// A ramp's length, s.
    pub ramp_s: f64,
    /// Parts failed.
    pub components: Vec<Component>,
    /// Corners they fail at.
    pub corners: Vec<Corner>,
    /// Seeds (roads, speeds, IMUs) per fault.
    pub seeds: u64,
    /// Drives on which a passenger gets in at the onset ([`PASSENGERS`] in turn) and no part
    /// fails: none may alarm.
    #[serde(default = "default_load_drives")]
    pub load_drives: u64,
    /// The first seed; seed k drives road class `A, B, C`[k mod 3] at the k-th of 10, 20, 30,
    /// 15, 25 km/h (mod 5).
    pub first_seed: u64,
    /// Onset of the fault, s from the drive's start.
    pub onset_s: f64,
    /// Time to detect the campaign is judged on, s from the onset: a step's and a ramp's.
    pub targets_s: [f64; 2],
    /// The running verdict's window and the time between verdicts, s.
    pub window_s: f64,
    /// Time between verdicts, s.
    pub every_s: f64,
}

impl Default for Plan {
    fn default() -> Self {
        Self {
            healthy_hours: 2.0,
            watch_s: 600.0,
            losses: vec![0.2, 0.1],
            shapes: vec![Shape::Step, Shape::Ramp],
            ramp_s: 300.0,
            components: vec![Component::Spring, Component::Damper, Component::Tire],
            corners: vec![Corner::FL, Corner::FR, Corner::RL, Corner::RR],
            seeds: 10,
            load_drives: default_load_drives(),
            first_seed: 1,
            onset_s: 150.0,
            targets_s: [120.0, 600.0],
            window_s: 120.0,
            every_s: 10.0,
        }
    }
}

/// A part failing in one drive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Onset {
    /// The part.
    pub component: Component,
    /// Its corner.
    pub corner: Corner,
    /// Its loss, a fraction of the healthy value.
    pub loss: f64,
    /// How it develops.
    pub shape: Shape,
    /// When it starts, s from the drive's start.
    pub start_s: f64,
    /// How long it takes to reach its size, s (0 for a step).
    pub ramp_s: f64,
}

impl Onset {
    /// When the part has reached its size and a whole window holds only the failed car, s.
    pub fn settled_s(&self, window_s: f64) -> f64 {
        self.start_s + self.ramp_s + window_s
    }
}

/// One drive of the campaign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Drive {
    /// Its place in the campaign's order (what shards split on).
    pub index: usize,
    /// The seed of its road, speed and IMU.
    pub seed: u64,
    /// Road class.
    pub class: String,
    /// Speed, km/h.
    pub speed_kmh: f64,
    /// Length, s.
    pub duration_s: f64,
    /// The part failing, none for a healthy drive.
    pub onset: Option<Onset>,
    /// A load put on board during the drive (and no part failing).
    #[serde(default)]
    pub load: Option<bumpstop_models::Load>,
}

impl Drive {
    /// The drive's scenario: MuJoCo with the projected camera and the consumer IMU.
    pub fn scenario(&self) -> Result<Scenario> {
        let mut text = format!(
            "speed_kmh = {}\nduration_s = {}\n[road]\nclass = \"{}\"\nseed = {}\n\
             [camera]\nmode = \"projected\"\n[imu]\nprofile = \"consumer\"\nseed = {}\n",
            self.speed_kmh,
            self.duration_s,
            self.class,
            self.seed,
            10_000 + self.seed
        );
        if let Some(l) = &self.load {
            text.push_str(&format!(
                "[[loads]]\nmass_kg = {}\nx_m = {}\ny_m = {}\nstart_s = {}\n",
                l.mass_kg, l.x_m, l.y_m, l.start_s
            ));
        }
        if let Some(o) = &self.onset {
            text.push_str(&format!(
                "[[faults]]\ncomponent = \"{}\"\ncorner = \"{}\"\nratio = {}\nstart_s = {}\n\
                 ramp_s = {}\n",
                o.component.name(),
                o.corner.name(),
                1.0 - o.loss,
                o.start_s,
                o.ramp_s
            ));
        }
        Ok(Scenario::from_toml(&text, &self.label())?)
    }

    /// A name for messages: the fault (or healthy), road, speed and seed.
    pub fn label(&self) -> String {
        let what = match (&self.onset, &self.load) {
            (Some(o), _) => format!(
                "{} {} −{:.0} % {}",
                o.component.name(),
                o.corner.name(),
                o.loss * 100.0,
                o.shape.name()
            ),
            (None, Some(l)) => format!("{:.0} kg on board at {:.0} s", l.mass_kg, l.start_s),
            (None, None) => "healthy".into(),
        };
        format!(
            "drive {} ({what}, class {}, {} km/h, seed {})",
            self.index, self.class, self.speed_kmh, self.seed
        )
    }
}

impl Plan {
    /// Checks the plan's numbers, naming the field that is wrong.
    pub fn check(&self) -> Result<()> {
        let positive = |v: f64, field: &str| -> Result<()> {
            if !(v.is_finite() && v > 0.0) {
                bail!("{field}: expected a number > 0, got {v}");
            }
            Ok(())
        };
        if !(self.healthy_hours.is_finite() && self.healthy_hours >= 0.0) {
            bail!(
                "healthy_hours: expected hours ≥ 0, got {}",
                self.healthy_hours
            );
        }
        positive(self.watch_s, "watch_s")?;
        positive(self.window_s, "window_s")?;
        positive(self.every_s, "every_s")?;
        positive(self.ramp_s, "ramp_s")?;
        positive(self.onset_s, "onset_s")?;
        if let Some(l) = self.losses.iter().find(|l| !(**l > 0.0 && **l < 1.0)) {
            bail!("losses: expected fractions in (0, 1), got {l}");
        }
        let segment_s = bumpstop_modal::identify::IdentifyConfig::default().model_segment_s;
        if self.window_s < segment_s {
            bail!(
                "window_s: expected at least {segment_s} s (one road-model segment), got {}",
                self.window_s
            );
        }
        if self.onset_s < self.window_s {
            bail!(
                "onset_s: expected at least one window ({} s) of healthy driving first, got {}",
                self.window_s,
                self.onset_s
            );
        }
        Ok(())
    }

    /// The time to detect a fault of `shape` is judged on, s from the onset.
    pub fn target_s(&self, shape: Shape) -> f64 {
        match shape {
            Shape::Step => self.targets_s[0],
            Shape::Ramp => self.targets_s[1],
        }
    }

    /// Every drive, in order: the healthy ones first, then those a load joins, then each loss ×
    /// shape × part × corner × seed (the first loss's table whole before the next's).
    pub fn drives(&self) -> Vec<Drive> {
        let road = |seed: u64| {
            (
                CLASSES[(seed % 3) as usize].to_string(),
                SPEEDS_KMH[(seed % 5) as usize],
            )
        };
        let mut out = Vec::new();
        let healthy = (self.healthy_hours * 3600.0 / self.watch_s).ceil() as u64;
        for k in 0..healthy {
            let seed = self.first_seed + k;
            let (class, speed_kmh) = road(seed);
            out.push(Drive {
                index: out.len(),
                seed: 1_000 + seed,
                class,
                speed_kmh,
                duration_s: self.window_s + self.watch_s,
                onset: None,
                load: None,
            });
        }
        for k in 0..self.load_drives {
            let seed = self.first_seed + k;
            let (class, speed_kmh) = road(seed);
            let (mass_kg, x_m, y_m) = PASSENGERS[(k % 3) as usize];
            out.push(Drive {
                index: out.len(),
                seed: 3_000 + seed,
                class,
                speed_kmh,
                duration_s: self.onset_s + 2.0 * self.targets_s[0] + self.window_s,
                onset: None,
                load: Some(bumpstop_models::Load {
                    mass_kg,
                    x_m,
                    y_m,
                    start_s: self.onset_s,
                }),
            });
        }
        for &loss in &self.losses {
            for &shape in &self.shapes {
                for &component in &self.components {
                    for &corner in &self.corners {
                        for k in 0..self.seeds {
                            let seed = self.first_seed + k;
                            let (class, speed_kmh) = road(seed);
                            let ramp_s = match shape {
                                Shape::Step => 0.0,
                                Shape::Ramp => self.ramp_s,
                            };
                            let target = self.target_s(shape);
                            let onset = Onset {
                                component,
                                corner,
                                loss,
                                shape,
                                start_s: self.onset_s,
                                ramp_s,
                            };
                            // Long enough to judge the time to detect against twice its target
                            // and the degree on a settled window.
                            let end = (self.onset_s + 2.0 * target)
                                .max(onset.settled_s(self.window_s) + self.every_s);
                            out.push(Drive {
                                index: out.len(),
                                seed: 2_000 + seed + 100 * out.len() as u64,
                                class,
                                speed_kmh,
                                duration_s: end,
                                onset: Some(onset),
                                load: None,
                            });
                        }
                    }
                }
            }
        }
        out
    }
}

/// One window's verdict, as the campaign keeps it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowRecord {
    /// The window's end, s from the drive's start.
    pub end_s: f64,
    /// `healthy`, `fault` or `unknown`: the window's own verdict.
    pub verdict: String,
    /// The part it names, where it names one.
    pub part: Option<String>,
    /// The parts' tests the detector reads; none where the window tested nothing.
    pub tests: Option<WindowTests>,
    /// Time the window's diagnosis took, s.
    pub took_s: Option<f64>,
}

/// A drive of the campaign, run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriveResult {
    /// The drive.
    pub drive: Drive,
    /// Its windows' verdicts, in order (up to where the campaign stopped diagnosing it).
    pub windows: Vec<WindowRecord>,
    /// The error it failed with, where it failed.
    pub error: Option<String>,
    /// Wall-clock time of the drive: the simulated run and its diagnoses, s.
    pub wall_s: f64,
}

/// Runs `drive` over the bus and diagnoses its windows (every one on a healthy drive; on a
/// failing one, until the detector has alarmed and a settled window has been judged, or the
/// drive ends).
pub fn run(drive: &Drive, plan: &Plan, baseline: &Baseline) -> DriveResult {
    let started = Instant::now();
    let mut result = DriveResult {
        drive: drive.clone(),
        windows: Vec::new(),
        error: None,
        wall_s: 0.0,
    };
    if let Err(e) = run_into(&mut result, plan, baseline) {
        result.error = Some(format!("{e:#}"));
    }
    result.wall_s = started.elapsed().as_secs_f64();
    result
}

fn run_into(result: &mut DriveResult, plan: &Plan, baseline: &Baseline) -> Result<()> {
    let drive = result.drive.clone();
    let s = drive.scenario()?;
    let topics = bumpstop_transport::topics::Topics::new("bumpstop");
    let imu = topics.imu();
    let settings = OnlineSettings {
        windowing: Windowing {
            method: "exact",
            window_s: plan.window_s,
            every_s: plan.every_s,
        },
        setup: DriveSetup {
            preset: s.preset.clone(),
            speed_kmh: Some(drive.speed_kmh),
            read: RecordRead {
                z_source: ZSource::Exact,
                rate_hz: 100.0,
                namespace: "bumpstop".into(),
                channels: Vec::new(),
            },
        },
        baseline: baseline.clone(),
        options: bumpstop_diagnosis::DiagnosisOptions::default(),
    };
    // The windows are diagnosed as the drive streams in; a failing drive ends once the detector
    // has alarmed and a settled window has been judged, and the windows between the alarm and
    // the settled one are not diagnosed.
    let settled_s = drive.onset.map(|o| o.settled_s(plan.window_s));
    let mut stream = Replay::new(&settings);
    let (mut fed, mut state) = (0, Progress::default());
    let windows = &mut result.windows;
    // Keeps a batch of verdicts; once the alarm is in, the stream skips to the settled window.
    let mut keep = |stream: &mut Replay, verdicts: Vec<Published>, state: &mut Progress| {
        for v in verdicts {
            if state.done {
                return;
            }
            let json: serde_json::Value = serde_json::from_str(&v.json).unwrap_or_default();
            let record = window_record(&json);
            state.alarmed |= !json["alarm"].is_null();
            state.done = state.alarmed && settled_s.is_some_and(|t| record.end_s >= t - 1e-6);
            windows.push(record);
        }
        if let (true, Some(t)) = (state.alarmed, settled_s) {
            stream.skip_before(((t - 1e-6) * 1e9) as u64);
        }
    };
    let (samples, _, _) = super::closed_loop::run_over_bus_until(
        &s,
        "bumpstop",
        bumpstop_monitor::MonitorOptions::default(),
        &mut |r, samples| {
            if r.topic == imu
                && let Some(rate) = gyro_rates(&r.bytes)
            {
                let v = stream.push_rate(rate);
                keep(&mut stream, v, &mut state);
            }
            for x in samples {
                let v = stream.push_sample(*x);
                keep(&mut stream, v, &mut state);
            }
            fed += samples.len();
            !state.done
        },
    )
    .with_context(|| drive.label())?;
    if samples.is_empty() {
        bail!("{}: the monitor gave no displacement", drive.label());
    }
    if !state.done {
        for x in &samples[fed..] {
            let v = stream.push_sample(*x);
            keep(&mut stream, v, &mut state);
        }
        let v = stream.finish();
        keep(&mut stream, v, &mut state);
    }
    Ok(())
}

/// How far a drive's verdicts have come.
#[derive(Debug, Default)]
struct Progress {
    /// The detector has alarmed.
    alarmed: bool,
    /// The verdicts needed are in.
    done: bool,
}

/// What the campaign keeps of a running verdict's JSON (the simulator stamps in sim time, so
/// its times are from the drive's start).
fn window_record(json: &serde_json::Value) -> WindowRecord {
    let tests = WindowTests::of(json);
    let part = json["component"]
        .as_str()
        .map(|c| format!("{c} {}", json["corner"].as_str().unwrap_or("?")));
    WindowRecord {
        end_s: json["window"]["end_s"].as_f64().unwrap_or(f64::NAN),
        verdict: json["verdict"].as_str().unwrap_or("unknown").to_string(),
        part,
        tests,
        took_s: json["took_s"].as_f64(),
    }
}
