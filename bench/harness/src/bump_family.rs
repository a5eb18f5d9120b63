//! Bumps beyond the demo's: a seeded family of rectangular bumps (height, length, speed, cone
//! layout, preset), each driven in MuJoCo with a given IMU grade and camera mode, the simulator's
//! messages fed to the monitor in-process, and each decoupling method's displacement compared
//! with MuJoCo's true camera height.

use bumpstop_models::Scenario;
use bumpstop_sensors::sim::source::SimSource;
use bumpstop_transport::topics::Topics;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::truth::{MethodErrors, Truth, compare};
use bumpstop_monitor::{Monitor, MonitorOptions};

mod summary;
pub use summary::*;

/// The family's ranges (the issue's): heights 30–100 mm, lengths 0.3–4 m, speeds 5–30 km/h;
/// the bump 8–12 m ahead, cones first 6–10 m ahead, 2.5–4 m apart, 1.5–2.2 m to the side; the
/// road and the bump across it 3–5 m wide (so that in about half the cases the cones over the
/// bump stand on it); the two presets alternate.
pub const HEIGHT_M: (f64, f64) = (0.03, 0.10);
/// The family's bump lengths, lowest and highest, m.
pub const LENGTH_M: (f64, f64) = (0.3, 4.0);
/// The family's speeds, lowest and highest, km/h.
pub const SPEED_KMH: (f64, f64) = (5.0, 30.0);

/// One member of the family.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BumpCase {
    /// The seed the case is drawn from (the IMU's is `1000 + seed`).
    pub seed: u64,
    /// The scenario preset: `paper-verbatim` for even seeds, `default` for odd ones.
    pub preset: &'static str,
    /// The bump's height, m.
    pub height_m: f64,
    /// The bump's length along the road, m.
    pub length_m: f64,
    /// How far ahead of the car's start the bump begins, m.
    pub position_m: f64,
    /// The car's speed, km/h.
    pub speed_kmh: f64,
    /// How far ahead of the car's start the first cone stands, m.
    pub first_cone_m: f64,
    /// Distance between successive cones along the road, m.
    pub cone_spacing_m: f64,
    /// The cones' distance to the side of the road's centre line, m.
    pub cone_lateral_m: f64,
    /// The road's width, and the bump's across it: cones closer to the road's centre line
    /// than half of it stand on the bump where it passes under them.
    pub road_width_m: f64,
    /// The camera turned against the IMU, pitch and roll, degrees ([`Self::tilted`]; 0 by
    /// default).
    pub camera_tilt_deg: [f64; 2],
}

impl BumpCase {
    /// The case of `seed` (the same seed, the same bump).
    pub fn seeded(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut within = |(lo, hi): (f64, f64)| lo + (hi - lo) * rng.random::<f64>();
        Self {
            seed,
            preset: if seed.is_multiple_of(2) {
                "paper-verbatim"
            } else {
                "default"
            },
            height_m: within(HEIGHT_M),
            length_m: within(LENGTH_M),
            position_m: within((8.0, 12.0)),
            speed_kmh: within(SPEED_KMH),
            first_cone_m: within((6.0, 10.0)),
            cone_spacing_m: within((2.5, 4.0)),
            cone_lateral_m: within((1.5, 2.2)),
            road_width_m: within((3.0, 5.0)),
            camera_tilt_deg: [0.0, 0.0],
        }
    }

    /// The same case with its camera turned by a pitch and a roll drawn within ±`max_deg`
    /// (from the case's seed, apart from the bump's draws: the bump stays the same).
    pub fn tilted(mut self, max_deg: f64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0x7117_7117);
        self.camera_tilt_deg = [(); 2].map(|_| max_deg * (2.0 * rng.random::<f64>() - 1.0));
        self
    }

    /// The scenario: the car from rest on flat ground over the bump, until both axles are 4 m
    /// past it, with `imu` (a profile name) seeded by the case and `camera` (rendered or
    /// projected).
    pub fn scenario(&self, imu: &str, camera: &str) -> Result<Scenario, String> {
        let travel = self.position_m + self.length_m + 2.5 + 4.0;
        let duration = travel / (self.speed_kmh / 3.6);
        let text = format!(
            "preset = \"{}\"\nspeed_kmh = {}\nduration_s = {duration}\n\
             [bump]\nheight_m = {}\nlength_m = {}\nposition_m = {}\n\
             [camera]\nmode = \"{camera}\"\ntilt_deg = [{}, {}]\n\
             [scene]\nfirst_cone_m = {}\ncone_spacing_m = {}\ncone_lateral_m = {}\n\
             road_width_m = {}\n\
             [imu]\nprofile = \"{imu}\"\nseed = {}\n",
            self.preset,
            self.speed_kmh,
            self.height_m,
            self.length_m,
            self.position_m,
            self.camera_tilt_deg[0],
            self.camera_tilt_deg[1],
            self.first_cone_m,
            self.cone_spacing_m,
            self.cone_lateral_m,
            self.road_width_m,
            1000 + self.seed,
        );
        Scenario::from_toml(&text, &format!("bump case {}", self.seed)).map_err(|e| e.to_string())
    }
}

/// A case's outcome for one IMU grade.
#[derive(Debug, Clone, Serialize)]
pub struct BumpRun {
    /// The case driven.
    pub case: BumpCase,
    /// The IMU profile (grade) it was driven with.
    pub imu: String,
    /// Peak of the true displacement, mm; none when no sample met truth.
    pub truth_peak_mm: Option<f64>,
    /// `exact`'s errors against truth; none when no sample of it met truth.
    pub exact: Option<MethodErrors>,
    /// `vision`'s errors against truth; none when no sample of it met truth.
    pub vision: Option<MethodErrors>,
    /// Stereo pairs the monitor formed.
    pub pairs: u64,
    /// The camera clock's offset against the IMU's as the monitor estimated it at the end (the
    /// sim's clocks agree: the truth is 0).
    pub clock_offset: Option<bumpstop_monitor::ClockOffset>,
    /// The camera's mount against the IMU as `vision` estimated it (the truth: the case's
    /// `camera_tilt_deg`).
    pub camera_mount: Option<bumpstop_monitor::CameraMount>,
}

impl BumpRun {
    /// The mount's error against the case's tilt (pitch, roll), in its own standard
    /// deviations too: `([mrad; 2], [σ; 2])`.
    pub fn mount_error(&self) -> Option<([f64; 2], [f64; 2])> {
        let m = self.camera_mount?;
        let truth = self.case.camera_tilt_deg.map(|d| d.to_radians() * 1e3);
        let err = [m.pitch_mrad - truth[0], m.roll_mrad - truth[1]];
        Some((err, [err[0] / m.pitch_sd_mrad, err[1] / m.roll_sd_mrad]))
    }
}

/// Drives `case` with `imu` and `camera`, the monitor fed the simulator's messages in order.
pub fn run_case(case: &BumpCase, imu: &str, camera: &str) -> Result<BumpRun, String> {
    let scenario = case.scenario(imu, camera)?;
    let topics = Topics::new("bumps");
    let mut source =
        SimSource::new(&scenario, topics.clone(), 90.0, true).map_err(|e| e.to_string())?;
    let mut monitor = Monitor::with_options(topics.clone(), MonitorOptions::default());
    let mut truth = Truth::default();
    let mut samples = Vec::new();
    let mut messages = Vec::new();
    while source.next_step(&mut messages).map_err(|e| e.to_string())? {
        for m in messages.drain(..) {
            if m.topic == topics.camera_pose() {
                truth.push(&m.bytes);
            } else {
                samples.extend(monitor.feed(&m.topic, &m.bytes));
            }
        }
    }
    samples.extend(monitor.finish());
    let report = compare(&samples, &mut truth, &monitor.counts);
    Ok(BumpRun {
        case: case.clone(),
        imu: imu.to_string(),
        truth_peak_mm: report.truth_peak_mm,
        exact: report.exact,
        vision: report.vision,
        pairs: monitor.counts.pairs,
        clock_offset: monitor.clock_offset(),
        camera_mount: monitor.camera_mount(),
    })
}

/// Median and worst of a figure over runs.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Spread {
    /// The figure's median over the runs that have it.
    pub median: f64,
    /// The figure's largest value over those runs.
    pub worst: f64,
    /// The seed of the worst.
    pub worst_seed: u64,
}

/// `figure` over the runs that have it (`None` if none has).
pub fn spread(runs: &[BumpRun], figure: impl Fn(&BumpRun) -> Option<f64>) -> Option<Spread> {
    let mut values: Vec<(f64, u64)> = runs
        .iter()
        .filter_map(|r| figure(r).map(|v| (v, r.case.seed)))
        .collect();
    if values.is_empty() {
        return None;
    }
    values.sort_by(|a, b| a.0.total_cmp(&b.0));
    let worst = *values.last().expect("not empty");
    Some(Spread {
        median: values[values.len() / 2].0,
        worst: worst.0,
        worst_seed: worst.1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cases_are_seeded_within_the_ranges_and_load() {
        assert_eq!(BumpCase::seeded(3), BumpCase::seeded(3));
        assert_ne!(BumpCase::seeded(3), BumpCase::seeded(4));
        for seed in 1..=50 {
            let c = BumpCase::seeded(seed);
            assert!((HEIGHT_M.0..HEIGHT_M.1).contains(&c.height_m));
            assert!((LENGTH_M.0..LENGTH_M.1).contains(&c.length_m));
            assert!((SPEED_KMH.0..SPEED_KMH.1).contains(&c.speed_kmh));
            let s = c.scenario("consumer", "projected").unwrap();
            assert_eq!(s.road.bump.unwrap().height_m, c.height_m);
            assert_eq!(s.preset, c.preset);
        }
    }

    /// Low, long bumps with a cone standing on them (seeds 36 and 43: 33 and 36 mm high,
    /// 2.6–2.7 m long, the second cone on it), with an IMU that states its tilt to 0.5°: the
    /// high cone must not tilt `vision`'s correction before it is found out, nor may markers
    /// entering while the correction wanders keep its error in their heights (the history:
    /// docs/results/2026-12-22-constants.md#level-markers-admission).
    #[test]
    fn a_cone_on_a_low_long_bump_leaves_vision_within_a_few_millimetres() {
        for seed in [36, 43] {
            let run = run_case(&BumpCase::seeded(seed), "tactical", "projected").unwrap();
            let vision = run.vision.expect("vision gave samples").rms_error_mm;
            let exact = run.exact.expect("exact gave samples").rms_error_mm;
            assert!(vision < 4.0, "seed {seed}: vision {vision:.2} mm RMS");
            assert!(exact < 2.0, "seed {seed}: exact {exact:.2} mm RMS");
        }
    }
}
