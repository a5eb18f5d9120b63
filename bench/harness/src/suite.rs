//! Validation suites: TOML files of cases, each a scenario with faults and loads, driven on
//! seeded roads through a channel set, with the verdict it must give. `validate` runs them.
//!
//! ```toml
//! name = "my-suite"
//! scenario = "road-b-20kmh"   # default for every case: a file (relative to the suite) or a built-in
//! seeds = [1, 2]              # road seed N, IMU seed 10 000 + N (a road file: the IMU's only)
//! channels = "monitor"        # monitor (z + gyro rates, MuJoCo) | corners (reference model)
//! imu = "consumer"            # ideal | consumer | tactical (monitor channels)
//! duration_s = 120.0          # default: the scenario's
//! baseline_seeds = [101, 102] # learn the healthy car from these drives (default: the preset's)
//!
//! [[cases]]
//! name = "spring RR 80 %"
//! faults = ["spring:RR:0.8"]  # COMPONENT:CORNER:RATIO or tire:RR:200kPa
//! expect = "fault"            # healthy | fault | not-fault (healthy or unknown: loads)
//! degree_tolerance = 0.05     # |ratio − truth| allowed for a fault (default 0.05)
//! loads = [{ mass_kg = 100.0, x_m = 3.06 }]
//! ```

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use bumpstop_models::imu::{ImuFile, ImuNoiseSpec, ImuProfile};
use bumpstop_models::rig::CameraMode;
use bumpstop_models::{Fault, Load, Scenario};
use serde::{Deserialize, Serialize};

/// The degree a fault verdict may miss the truth by, unless a case says otherwise (the issue's
/// "within 5 points").
pub const DEFAULT_DEGREE_TOLERANCE: f64 = 0.05;

/// The built-in suites, by name.
pub const BUILTIN: [(&str, &str); 2] = [
    ("paper", include_str!("../../suites/paper.toml")),
    ("rendered", include_str!("../../suites/rendered.toml")),
];

/// Which channels a case is identified on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ChannelSet {
    /// The monitor's `exact` z and the IMU's gyro rates, from MuJoCo with the projected camera.
    Monitor,
    /// Four body-corner accelerometers (the vibration-sensor baseline), from the reference model
    /// with 5 % white noise.
    Corners,
}

impl ChannelSet {
    /// The set's name as a suite file spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Monitor => "monitor",
            Self::Corners => "corners",
        }
    }
}

/// The verdict a case must give.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Expect {
    /// Healthy: no fault and no unknown.
    Healthy,
    /// The case's one fault: its part and corner, its ratio within the case's tolerance.
    Fault,
    /// Healthy or unknown, never a fault: a load on a healthy car.
    NotFault,
    /// The monitor's `exact` displacement follows the simulator's truth within the case's
    /// limits (the demo's bump checks); no diagnosis.
    TracksTruth,
}

/// How closely a `tracks-truth` case's displacement must follow the truth, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DisplacementLimits {
    /// Largest RMS error against truth, mm.
    pub rms_error_mm: f64,
    /// Largest peak error against truth, mm.
    pub peak_error_mm: f64,
}

/// The demo's targets for `exact` on the bump: RMS error ≤ 0.5 mm, peak error ≤ 1 mm.
pub const DEFAULT_LIMITS: DisplacementLimits = DisplacementLimits {
    rms_error_mm: 0.5,
    peak_error_mm: 1.0,
};

impl Expect {
    /// The verdict as a suite file spells it (`expect`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Healthy => "healthy",
            Self::Fault => "fault",
            Self::NotFault => "not-fault",
            Self::TracksTruth => "tracks-truth",
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SuiteFile {
    name: Option<String>,
    scenario: Option<String>,
    seeds: Option<Vec<u64>>,
    channels: Option<ChannelSet>,
    imu: Option<ImuProfile>,
    camera: Option<CameraMode>,
    duration_s: Option<f64>,
    baseline_seeds: Option<Vec<u64>>,
    #[serde(default)]
    cases: Vec<CaseFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CaseFile {
    name: String,
    scenario: Option<String>,
    seeds: Option<Vec<u64>>,
    channels: Option<ChannelSet>,
    imu: Option<ImuProfile>,
    camera: Option<CameraMode>,
    duration_s: Option<f64>,
    #[serde(default)]
    faults: Vec<String>,
    #[serde(default)]
    loads: Vec<Load>,
    expect: Expect,
    degree_tolerance: Option<f64>,
    max_rms_error_mm: Option<f64>,
    max_peak_error_mm: Option<f64>,
}

/// A checked case: the scenario with its faults and loads applied (road and IMU seeds still the
/// scenario's; [`Case::seeded`] sets them).
#[derive(Debug, Clone)]
pub struct Case {
    /// The case's name, unique in its suite.
    pub name: String,
    /// The scenario with the case's faults and loads applied.
    pub scenario: Scenario,
    /// The road seeds it is driven on (at least one).
    pub seeds: Vec<u64>,
    /// The channels it is identified on.
    pub channels: ChannelSet,
    /// The verdict it must give.
    pub expect: Expect,
    /// The fault the verdict must name (for `expect = "fault"`: exactly one).
    pub fault: Option<Fault>,
    /// How far a fault verdict's ratio may miss the fault's, a ratio.
    pub degree_tolerance: f64,
    /// For `expect = "tracks-truth"`.
    pub limits: Option<DisplacementLimits>,
}

/// A checked suite: its cases and the baseline drives it learns the healthy car from.
#[derive(Debug, Clone)]
pub struct Suite {
    /// The suite's name (its `name`, else the file's stem).
    pub name: String,
    /// The cases, in the file's order.
    pub cases: Vec<Case>,
    /// Per channel set in use, the healthy drives a baseline is learnt from (`baseline_seeds`:
    /// the suite's scenario, no faults, no loads); none: the preset's nominal car.
    pub baselines: Vec<Case>,
}

impl Suite {
    /// The baseline drives of a channel set, where the suite learns one.
    pub fn baseline_case(&self, channels: ChannelSet) -> Option<&Case> {
        self.baselines.iter().find(|c| c.channels == channels)
    }
}

impl Suite {
    /// A suite file, or a built-in suite's name where no such file exists.
    pub fn load(name_or_path: &str) -> Result<Self> {
        let path = Path::new(name_or_path);
        match std::fs::read_to_string(path) {
            Ok(text) => Self::parse(&text, &path.display().to_string(), path.parent()),
            Err(e) => match BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
                Some((name, text)) => Self::parse(text, &format!("{name}.toml"), None),
                None => bail!(
                    "{name_or_path}: cannot read ({e}); expected a suite file or a built-in suite ({})",
                    BUILTIN.map(|(n, _)| n).join(", ")
                ),
            },
        }
    }

    /// Parses a suite; `dir` is where relative scenario paths are looked up.
    pub fn parse(text: &str, origin: &str, dir: Option<&Path>) -> Result<Self> {
        let file: SuiteFile = bumpstop_models::config::from_toml(text, origin)?;
        if file.cases.is_empty() {
            bail!("{origin}: cases: expected at least one [[cases]]");
        }
        let mut names = std::collections::BTreeSet::new();
        let cases = file
            .cases
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let at = |key: &str| format!("{origin}: cases[{i}] ({}).{key}", c.name);
                if !names.insert(c.name.clone()) {
                    bail!("{}: a case of that name comes earlier", at("name"));
                }
                c.check(&file, i, &at, origin, dir)
            })
            .collect::<Result<Vec<_>>>()?;
        let baselines = file.baselines(&cases, origin, dir)?;
        Ok(Self {
            baselines,
            name: file.name.unwrap_or_else(|| {
                Path::new(origin)
                    .file_stem()
                    .map_or("suite".into(), |s| s.to_string_lossy().into_owned())
            }),
            cases,
        })
    }
}

impl SuiteFile {
    /// The baseline drives for each channel set the checked `cases` use, where the suite
    /// names `baseline_seeds`: the suite's scenario and settings, healthy.
    fn baselines(&self, cases: &[Case], origin: &str, dir: Option<&Path>) -> Result<Vec<Case>> {
        let mut baselines = Vec::new();
        if let Some(seeds) = &self.baseline_seeds {
            if seeds.is_empty() {
                bail!("{origin}: baseline_seeds: expected at least one seed, or no key");
            }
            for channels in [ChannelSet::Monitor, ChannelSet::Corners] {
                if !cases.iter().any(|c| c.channels == channels) {
                    continue;
                }
                let scenario = base_scenario(
                    self.scenario.as_deref(),
                    dir,
                    true,
                    channels,
                    Settings {
                        imu: self.imu,
                        camera: self.camera,
                        duration_s: self.duration_s,
                    },
                    origin,
                )
                .map_err(|e| anyhow::anyhow!("{origin}: {e:#}"))?;
                baselines.push(Case {
                    name: format!("baseline ({})", channels.name()),
                    scenario,
                    seeds: seeds.clone(),
                    channels,
                    expect: Expect::Healthy,
                    fault: None,
                    degree_tolerance: DEFAULT_DEGREE_TOLERANCE,
                    limits: None,
                });
            }
        }
        Ok(baselines)
    }
}

impl CaseFile {
    /// The checked case `i` of `file`, the suite's defaults filled in; `at` names a key of the
    /// case in errors.
    fn check(
        &self,
        file: &SuiteFile,
        i: usize,
        at: &dyn Fn(&str) -> String,
        origin: &str,
        dir: Option<&Path>,
    ) -> Result<Case> {
        let channels = self
            .channels
            .or(file.channels)
            .unwrap_or(ChannelSet::Monitor);
        let tracks = self.expect == Expect::TracksTruth;
        if tracks && channels != ChannelSet::Monitor {
            bail!(
                "{}: expect = \"tracks-truth\" checks the monitor's displacement: needs channels = \"monitor\"",
                at("channels")
            );
        }
        let limits = self.limits(tracks, at)?;
        let mut scenario = base_scenario(
            self.scenario.as_deref().or(file.scenario.as_deref()),
            dir,
            !tracks,
            channels,
            Settings {
                imu: self.imu.or(file.imu),
                camera: self.camera.or(file.camera),
                duration_s: self.duration_s.or(file.duration_s),
            },
            origin,
        )
        .map_err(|e| anyhow::anyhow!("{}{e:#}", at("")))?;
        self.apply_faults_and_loads(&mut scenario, i, at, origin)?;
        let fault = match (self.expect, scenario.faults.as_slice()) {
            (Expect::Fault, [f]) => Some(*f),
            (Expect::Fault, _) => bail!(
                "{}: expect = \"fault\" needs exactly one fault, the case has {}",
                at("faults"),
                scenario.faults.len()
            ),
            (_, []) => None,
            (_, _) => bail!("{}: a case with faults must expect \"fault\"", at("expect")),
        };
        let seeds = self
            .seeds
            .clone()
            .or(file.seeds.clone())
            .unwrap_or_else(|| vec![1]);
        if seeds.is_empty() {
            bail!("{}: expected at least one seed", at("seeds"));
        }
        let degree_tolerance = self.degree_tolerance.unwrap_or(DEFAULT_DEGREE_TOLERANCE);
        if !(degree_tolerance.is_finite() && degree_tolerance > 0.0) {
            bail!(
                "{}: expected a ratio > 0, got {degree_tolerance}",
                at("degree_tolerance")
            );
        }
        Ok(Case {
            name: self.name.clone(),
            scenario,
            seeds,
            channels,
            expect: self.expect,
            fault,
            degree_tolerance,
            limits,
        })
    }

    /// The displacement limits of a `tracks-truth` case (the defaults where it sets none),
    /// checked; a case of another verdict must set none.
    fn limits(
        &self,
        tracks: bool,
        at: &dyn Fn(&str) -> String,
    ) -> Result<Option<DisplacementLimits>> {
        if tracks {
            let l = DisplacementLimits {
                rms_error_mm: self.max_rms_error_mm.unwrap_or(DEFAULT_LIMITS.rms_error_mm),
                peak_error_mm: self
                    .max_peak_error_mm
                    .unwrap_or(DEFAULT_LIMITS.peak_error_mm),
            };
            for (key, v) in [
                ("max_rms_error_mm", l.rms_error_mm),
                ("max_peak_error_mm", l.peak_error_mm),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    bail!("{}: expected millimetres > 0, got {v}", at(key));
                }
            }
            Ok(Some(l))
        } else {
            if self.max_rms_error_mm.is_some() || self.max_peak_error_mm.is_some() {
                bail!(
                    "{}: only a case with expect = \"tracks-truth\" has displacement limits",
                    at("max_rms_error_mm")
                );
            }
            Ok(None)
        }
    }

    /// Parses the case's faults and checks its loads against `scenario`'s vehicle, then adds
    /// both to it (the loads also onto the vehicle's masses).
    fn apply_faults_and_loads(
        &self,
        scenario: &mut Scenario,
        i: usize,
        at: &dyn Fn(&str) -> String,
        origin: &str,
    ) -> Result<()> {
        let mut faults = Vec::new();
        for (k, text) in self.faults.iter().enumerate() {
            let f = Fault::parse(text, &scenario.vehicle, "fault")
                .map_err(|e| anyhow::anyhow!("{}: {e}", at(&format!("faults[{k}]"))))?;
            faults.push(f);
        }
        scenario.faults.extend(faults.iter().copied());
        for (k, load) in self.loads.iter().enumerate() {
            load.validate(&scenario.vehicle, origin, &format!("cases[{i}].loads[{k}]"))?;
        }
        let from_start: Vec<_> = self
            .loads
            .iter()
            .filter(|l| l.start_s == 0.0)
            .copied()
            .collect();
        scenario.vehicle = bumpstop_models::load::loaded(&scenario.vehicle, &from_start);
        scenario.loads.extend(self.loads.iter().copied());
        Ok(())
    }
}

/// What a case (or the suite for it) sets on its scenario.
#[derive(Debug, Clone, Copy)]
struct Settings {
    imu: Option<ImuProfile>,
    camera: Option<CameraMode>,
    duration_s: Option<f64>,
}

/// The scenario a case starts from, with the suite's settings for its channel set: the camera
/// asked for (default projected) and the IMU asked for (monitor channels), the duration asked
/// for. Errors start with the key they concern (`scenario`, `duration_s`).
fn base_scenario(
    name: Option<&str>,
    dir: Option<&Path>,
    needs_road: bool,
    channels: ChannelSet,
    settings: Settings,
    origin: &str,
) -> Result<Scenario> {
    let Settings {
        imu,
        camera,
        duration_s,
    } = settings;
    let name = name.unwrap_or("road-b-20kmh");
    let path = match dir {
        Some(d) if !d.as_os_str().is_empty() && Path::new(name).is_relative() => {
            let p = d.join(name);
            if p.exists() { p } else { PathBuf::from(name) }
        }
        _ => PathBuf::from(name),
    };
    let mut scenario = Scenario::load(&path).map_err(|e| anyhow::anyhow!("scenario: {e}"))?;
    if needs_road && scenario.road.profile.is_none() {
        bail!("scenario: `{name}` has no [road] to seed");
    }
    if let Some(d) = duration_s {
        if !(d.is_finite() && d > 0.0) {
            bail!("duration_s: expected seconds > 0, got {d}");
        }
        scenario.duration_s = d;
    }
    if channels == ChannelSet::Monitor {
        scenario.camera.mode = camera.unwrap_or(CameraMode::Projected);
        if let Some(profile) = imu {
            scenario.imu = ImuNoiseSpec::from_file(
                &ImuFile {
                    profile: Some(profile),
                    ..ImuFile::default()
                },
                origin,
            )?;
        }
    }
    Ok(scenario)
}

impl Case {
    /// The case's scenario on road seed `seed`, IMU seed 10 000 + `seed` (a scenario without a
    /// random road, such as a bump or a measured profile, `[road] file`: the IMU seed only).
    pub fn seeded(&self, seed: u64) -> Result<Scenario> {
        if self
            .scenario
            .road
            .profile
            .as_ref()
            .is_none_or(|p| p.file.is_some())
        {
            let mut s = self.scenario.clone();
            s.imu.seed = 10_000 + seed;
            return Ok(s);
        }
        super::modal_validation::seeded(&self.scenario, seed).map_err(|e| anyhow::anyhow!("{e}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_paper_suite_parses_with_one_fault_per_fault_case() {
        let s = Suite::load("paper").unwrap();
        assert_eq!(s.name, "paper");
        assert!(s.cases.len() >= 7);
        for c in &s.cases {
            assert_eq!(c.fault.is_some(), c.expect == Expect::Fault, "{}", c.name);
            assert_eq!(c.scenario.camera.mode, CameraMode::Projected);
        }
        // The demo's three bump checks, with the demo's limits and an ideal IMU.
        let bumps: Vec<&Case> = s
            .cases
            .iter()
            .filter(|c| c.expect == Expect::TracksTruth)
            .collect();
        assert_eq!(bumps.len(), 3);
        for c in bumps {
            assert_eq!(c.limits, Some(DEFAULT_LIMITS));
            assert!(c.scenario.road.bump.is_some(), "{}", c.name);
            assert_eq!(c.scenario.imu.profile, ImuProfile::Ideal);
        }
    }

    #[test]
    fn the_builtin_rendered_suite_renders_one_drive_per_component() {
        let s = Suite::load("rendered").unwrap();
        let parts: Vec<bumpstop_models::Component> = s
            .cases
            .iter()
            .map(|c| {
                assert_eq!(c.scenario.camera.mode, CameraMode::Rendered, "{}", c.name);
                c.fault.expect("a fault case").component
            })
            .collect();
        use bumpstop_models::Component;
        assert_eq!(
            parts,
            [Component::Spring, Component::Damper, Component::Tire]
        );
    }

    #[test]
    fn the_camera_is_projected_unless_a_case_asks_for_rendered_frames() {
        let text = "camera = \"rendered\"\n[[cases]]\nname = \"r\"\nexpect = \"healthy\"\n\
                    [[cases]]\nname = \"p\"\nexpect = \"healthy\"\ncamera = \"projected\"\n";
        let s = Suite::parse(text, "s.toml", None).unwrap();
        assert_eq!(s.cases[0].scenario.camera.mode, CameraMode::Rendered);
        assert_eq!(s.cases[1].scenario.camera.mode, CameraMode::Projected);
    }

    #[test]
    fn a_bad_suite_is_one_line_naming_the_case_and_key() {
        let cases = [
            (
                "[[cases]]\nname = \"a\"\nexpect = \"sick\"\n",
                "cases[0].expect",
            ),
            (
                "[[cases]]\nname = \"a\"\nexpect = \"fault\"\n",
                "cases[0] (a).faults: expect = \"fault\" needs exactly one fault",
            ),
            (
                "[[cases]]\nname = \"a\"\nexpect = \"healthy\"\nscenario = \"nowhere.toml\"\n",
                "cases[0] (a).scenario",
            ),
            (
                "[[cases]]\nname = \"a\"\nexpect = \"fault\"\nfaults = [\"spring:XX:0.8\"]\n",
                "cases[0] (a).faults[0]",
            ),
            (
                "[[cases]]\nname = \"a\"\nexpect = \"healthy\"\nscenario = \"bump-5kmh\"\n",
                "has no [road]",
            ),
            ("name = \"x\"\n", "cases: expected at least one"),
            (
                "[[cases]]\nname = \"a\"\nexpect = \"healthy\"\ncamera = \"pinhole\"\n",
                "cases[0].camera",
            ),
            (
                "[[cases]]\nname = \"a\"\nexpect = \"healthy\"\nmax_rms_error_mm = 1.0\n",
                "cases[0] (a).max_rms_error_mm: only a case with expect = \"tracks-truth\"",
            ),
            (
                "[[cases]]\nname = \"b\"\nexpect = \"tracks-truth\"\nchannels = \"corners\"\nscenario = \"bump-5kmh\"\n",
                "cases[0] (b).channels: expect = \"tracks-truth\" checks the monitor's displacement",
            ),
            (
                "[[cases]]\nname = \"b\"\nexpect = \"tracks-truth\"\nscenario = \"bump-5kmh\"\nmax_peak_error_mm = -1\n",
                "cases[0] (b).max_peak_error_mm: expected millimetres > 0",
            ),
            (
                "[[cases]]\nname = \"a\"\nexpect = \"healthy\"\n[[cases]]\nname = \"a\"\nexpect = \"healthy\"\n",
                "cases[1] (a).name",
            ),
        ];
        for (text, expected) in cases {
            let e = format!("{:#}", Suite::parse(text, "s.toml", None).unwrap_err());
            assert!(e.contains(expected), "{e}\nwant {expected}");
            assert!(!e.contains('\n'), "{e}");
        }
    }
}
