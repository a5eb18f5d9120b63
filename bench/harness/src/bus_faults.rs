//! Faults injected on the bus between the simulator and the monitor (`bumpstop bench faults`):
//! messages lost on the link (10 % of frames, one eye for 2 s, IMU gaps), repeated and reordered
//! under their sequence numbers, and the camera's clock offset from or drifting against the
//! IMU's. Each runs the bump closed-loop over a real Zenoh bus (projected camera), and reports
//! what the bus tally and the monitor's flags say was lost, and how far the displacement is from
//! truth against the clean run.

use anyhow::Result;
use bumpstop_models::{CameraMode, Scenario};
use bumpstop_transport::bus::Tally;
use bumpstop_transport::topics::Topics;
use serde::Serialize;

pub use crate::injector::{BusFault, Injector};
use crate::truth::{Report, compare};
use bumpstop_monitor::MonitorOptions;

/// What one fault did.
#[derive(Debug, Clone, Serialize)]
pub struct FaultRun {
    /// The fault injected.
    #[serde(flatten)]
    pub fault: BusFault,
    /// The fault's name ([`BusFault::name`]).
    pub name: String,
    /// Sequence gaps and the messages they skipped, repeats and late messages, as the sink's
    /// tally of the bus counts them (sensor keys).
    pub gaps: u64,
    /// Messages those gaps skipped (less late ones that filled them).
    pub missing: u64,
    /// Messages received again under the sequence number just received.
    pub duplicated: u64,
    /// Messages older than one already received.
    pub reordered: u64,
    /// The monitor against truth: its counts (pairs, frames alone, IMU) and flags per frame.
    pub report: Report,
    /// `vision`'s and `exact`'s RMS error over that of the clean run.
    pub vision_ratio: Option<f64>,
    /// `exact`'s RMS error over that of the clean run.
    pub exact_ratio: Option<f64>,
    /// Their RMS errors over the drive's last [`SETTLED_S`], after every fault has passed: how
    /// far the monitor recovered, mm.
    pub exact_settled_mm: Option<f64>,
    /// `vision`'s RMS error over the last [`SETTLED_S`], mm.
    pub vision_settled_mm: Option<f64>,
    /// The camera clock's offset against the IMU's as the monitor estimated it at the end.
    pub clock_offset: Option<bumpstop_monitor::ClockOffset>,
}

/// The end of the drive over which recovery is judged, s.
pub const SETTLED_S: f64 = 2.0;

/// RMS error of `get` against truth over the samples from `from_ns` on, mm (truth's zero at
/// the first sample, as [`compare`] takes it).
fn rms_from(
    samples: &[bumpstop_monitor::Sample],
    truth: &mut crate::truth::Truth,
    from_ns: u64,
    get: fn(&bumpstop_monitor::Sample) -> Option<f64>,
) -> Option<f64> {
    let zero = truth.at(samples.first()?.stamp_ns)?;
    let errors: Vec<f64> = samples
        .iter()
        .filter(|s| s.stamp_ns >= from_ns)
        .filter_map(|s| Some(get(s)? - (truth.at(s.stamp_ns)? - zero)))
        .collect();
    (!errors.is_empty())
        .then(|| (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt() * 1e3)
}

/// The bump at 10 km/h, projected camera, ideal IMU: the drive every fault is injected into.
pub fn scenario() -> Scenario {
    let mut s = Scenario::builtin("bump-10kmh").expect("built-in scenarios are valid");
    s.camera.mode = CameraMode::Projected;
    s
}

/// Runs `s` through each of `faults` (the first is the reference the ratios are taken to).
pub fn run(s: &Scenario, faults: &[BusFault]) -> Result<Vec<FaultRun>> {
    let mut runs: Vec<FaultRun> = Vec::new();
    for &fault in faults {
        let namespace = "faults";
        let mut tally = Tally::default();
        let injector = Injector::new(fault, Topics::new(namespace));
        let (samples, mut truth, monitor) = super::closed_loop::run_over_bus_with(
            s,
            namespace,
            MonitorOptions::default(),
            &mut |r| tally.receive(&r.topic, r.sequence),
            injector,
        )?;
        let report = compare(&samples, &mut truth, &monitor.counts);
        let settled_ns = ((s.duration_s - SETTLED_S) * 1e9) as u64;
        let exact_settled_mm = rms_from(&samples, &mut truth, settled_ns, |s| s.exact_m);
        let vision_settled_mm = rms_from(&samples, &mut truth, settled_ns, |s| s.vision_m);
        let ratio =
            |get: fn(&Report) -> Option<f64>| Some(get(&report)? / get(&runs.first()?.report)?);
        let vision_ratio = ratio(|r| r.vision.as_ref().map(|m| m.rms_error_mm));
        let exact_ratio = ratio(|r| r.exact.as_ref().map(|m| m.rms_error_mm));
        runs.push(FaultRun {
            fault,
            name: fault.name(),
            gaps: tally.total_gaps(),
            missing: tally.keys.values().map(|k| k.missing).sum(),
            duplicated: tally.total_duplicated(),
            reordered: tally.total_reordered(),
            report,
            vision_ratio,
            exact_ratio,
            exact_settled_mm,
            vision_settled_mm,
            clock_offset: monitor.clock_offset(),
        });
    }
    Ok(runs)
}
