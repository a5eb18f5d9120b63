//! The bump demo (paper §4.2) end to end: the 70 mm rectangular bump at 5, 10 and 20 km/h,
//! rendered, published on a private Zenoh bus (two sessions on loopback, lock-step), received
//! by the monitor — which sees only the bus messages — and its camera displacement per method
//! compared with the simulator's truth (`<ns>/truth/camera_pose`, on the same bus).
//!
//! Why a 2.0 m bump: the paper's ≈ 35 mm is the similar-triangles value for a car resting with
//! one axle on the bump — the mid-wheelbase camera rises by half the bump height. That needs a
//! bump shorter than the wheelbase (2.46 m; else both axles stand on it and the camera rises the
//! full 70 mm) and long enough for an axle to rest on it. [`DemoReport::quasi_static_mm`] is that
//! value from the reference model's static solution; the dynamic peak exceeds it by the bounce/
//! pitch overshoot (ζ ≈ 0.21 ⇒ up to e^(−πζ/√(1−ζ²)) ≈ 50 %), because a rigid wheel climbs a
//! 70 mm edge within a few centimetres of travel.

use std::collections::BTreeMap;

use anyhow::{Context, Result};
use bumpstop_models::Scenario;
use bumpstop_models::imu::{ImuNoiseSpec, ImuProfile};
use bumpstop_models::reference::point_displacement_m;
use bumpstop_models::road::Bump;
use serde::Serialize;

use crate::live_view::LiveView;
use crate::truth::{MethodErrors, Truth, compare};
use bumpstop_monitor::{Monitor, MonitorOptions, Sample};

/// The paper's three speeds, as built-in scenarios.
pub const SCENARIOS: [&str; 3] = ["bump-5kmh", "bump-10kmh", "bump-20kmh"];

/// One method's figures at one speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MethodFigures {
    /// The method's peak displacement, mm.
    pub peak_mm: f64,
    /// Its peak less truth's, mm.
    pub peak_error_mm: f64,
    /// RMS of its error against truth, mm.
    pub rms_error_mm: f64,
}

impl From<MethodErrors> for MethodFigures {
    fn from(e: MethodErrors) -> Self {
        Self {
            peak_mm: e.peak_mm,
            peak_error_mm: e.peak_error_mm,
            rms_error_mm: e.rms_error_mm,
        }
    }
}

/// One speed's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DemoRun {
    /// The scenario's speed, km/h.
    pub speed_kmh: f64,
    /// Largest upward displacement of the camera (rig centre) from its height at the monitor's
    /// first sample, from truth.
    pub truth_peak_mm: f64,
    /// truth_peak_mm / quasi_static_mm.
    pub amplification: f64,
    /// Each method's figures by name (`exact`, `vision`, `paper`), for those that gave samples.
    pub methods: BTreeMap<String, MethodFigures>,
    /// Stereo pairs the monitor processed, and samples flagged.
    pub pairs: u64,
    /// Samples flagged with no usable marker.
    pub marker_lost: usize,
    /// Samples flagged with a marker handover.
    pub handovers: usize,
    /// The per-frame series, for plots.
    #[serde(skip)]
    pub series: Vec<SeriesPoint>,
}

/// One frame of a run: time and the displacement from truth and per method, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesPoint {
    /// The frame's stamp, s.
    pub time_s: f64,
    /// True displacement from the first sample's height, m; none where truth is missing.
    pub truth_m: Option<f64>,
    /// `exact`'s displacement, m.
    pub exact_m: Option<f64>,
    /// `vision`'s displacement, m.
    pub vision_m: Option<f64>,
    /// `paper`'s displacement, m.
    pub paper_m: Option<f64>,
}

/// The demo's result: the IMU, the bump, and each speed's run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DemoReport {
    /// The IMU profile every run used.
    pub imu: ImuProfile,
    /// The bump driven over.
    pub bump: Bump,
    /// Camera rise with the front axle resting on the bump (reference model, static).
    pub quasi_static_mm: f64,
    /// One run per scenario of [`SCENARIOS`], in that order.
    pub runs: Vec<DemoRun>,
}

/// Runs one scenario through the bus into the monitor.
pub fn run_scenario(s: &Scenario) -> Result<(Vec<Sample>, Truth, Monitor)> {
    super::closed_loop::run_over_bus(s, NAMESPACE, MonitorOptions::default(), &mut |_| {})
        .context("demo")
}

/// The namespace the demo's runs use.
pub const NAMESPACE: &str = "demo";

/// Runs the three bump scenarios end to end with the IMU of `imu`.
pub fn run(imu: ImuProfile) -> Result<DemoReport> {
    run_viewed(imu, None)
}

/// [`run`], each run shown live in `view`.
pub fn run_viewed(imu: ImuProfile, mut view: Option<&mut LiveView>) -> Result<DemoReport> {
    let (gyro, accel) = imu.triads();
    let scenarios: Vec<Scenario> = SCENARIOS
        .iter()
        .map(|n| {
            let mut s = Scenario::builtin(n).expect("built-in scenarios are valid");
            s.imu = ImuNoiseSpec {
                profile: imu,
                gyro,
                accel,
                seed: 1,
            };
            s
        })
        .collect();
    let first = &scenarios[0];
    let bump = first.road.bump.expect("the bump scenarios have a bump");
    let mount = first.camera.mount(&first.vehicle);
    let h = bump.height_m;
    let quasi_static_mm = point_displacement_m(
        &first.reference().static_response([h, h, 0.0, 0.0]),
        mount.x_m,
        0.0,
    ) * 1e3;
    let mut runs = Vec::new();
    for s in &scenarios {
        let (samples, mut truth, monitor) = match view.as_deref_mut() {
            Some(v) => {
                super::closed_loop::run_over_bus_viewed(s, NAMESPACE, MonitorOptions::default(), v)
                    .context("demo")?
            }
            None => run_scenario(s)?,
        };
        let report = compare(&samples, &mut truth, &monitor.counts);
        let truth_peak_mm = report.truth_peak_mm.context("demo: no truth on the bus")?;
        let mut methods = BTreeMap::new();
        for (name, e) in [
            ("exact", report.exact),
            ("vision", report.vision),
            ("paper", report.paper),
        ] {
            if let Some(e) = e {
                methods.insert(name.to_string(), e.into());
            }
        }
        let zero = samples.first().and_then(|x| truth.at(x.stamp_ns));
        let series = samples
            .iter()
            .map(|x| {
                let t = truth.at(x.stamp_ns).zip(zero).map(|(z, z0)| z - z0);
                SeriesPoint {
                    time_s: x.stamp_ns as f64 * 1e-9,
                    truth_m: t,
                    exact_m: x.exact_m,
                    vision_m: x.vision_m,
                    paper_m: x.paper_m,
                }
            })
            .collect();
        runs.push(DemoRun {
            speed_kmh: s.speed_mps * 3.6,
            truth_peak_mm,
            amplification: truth_peak_mm / quasi_static_mm,
            methods,
            pairs: report.counts.pairs,
            marker_lost: report.flagged.marker_lost,
            handovers: report.flagged.handover,
            series,
        });
    }
    Ok(DemoReport {
        imu,
        bump,
        quasi_static_mm,
        runs,
    })
}
