//! The bump demo (paper §4.2): the 70 mm rectangular bump at 5, 10 and 20 km/h, the camera's
//! vertical displacement and pitch from MuJoCo truth.
//!
//! Why a 2.0 m bump: the paper's ≈ 35 mm is the similar-triangles value for a car resting with
//! one axle on the bump — the mid-wheelbase camera rises by half the bump height. That needs a
//! bump shorter than the wheelbase (2.46 m; else both axles stand on it and the camera rises the
//! full 70 mm) and long enough for an axle to rest on it. [`DemoReport::quasi_static_mm`] is that
//! value from the reference model's static solution; the dynamic peak exceeds it by the bounce/
//! pitch overshoot (ζ ≈ 0.21 ⇒ up to e^(−πζ/√(1−ζ²)) ≈ 50 %), because a rigid wheel climbs a
//! 70 mm edge within a few centimetres of travel.

use bumpstop_models::Scenario;
use bumpstop_models::reference::point_displacement_m;
use bumpstop_models::road::Bump;
use bumpstop_sensors::{SimError, Simulation};
use serde::Serialize;

/// The paper's three speeds, as built-in scenarios.
pub const SCENARIOS: [&str; 3] = ["bump-5kmh", "bump-10kmh", "bump-20kmh"];

/// One speed's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DemoRun {
    pub speed_kmh: f64,
    /// Largest upward displacement of the camera from its start height.
    pub camera_peak_mm: f64,
    pub camera_peak_time_s: f64,
    /// Largest |pitch| of the body.
    pub pitch_peak_deg: f64,
    /// camera_peak_mm / quasi_static_mm.
    pub amplification: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DemoReport {
    pub bump: Bump,
    /// Camera rise with the front axle resting on the bump (reference model, static).
    pub quasi_static_mm: f64,
    pub runs: Vec<DemoRun>,
}

/// Runs the three bump scenarios in MuJoCo.
pub fn run() -> Result<DemoReport, SimError> {
    let scenarios: Vec<Scenario> = SCENARIOS
        .iter()
        .map(|n| Scenario::builtin(n).expect("built-in scenarios are valid"))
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
        let record = Simulation::new(s)?.run()?;
        let start = record.truth[0];
        let (camera_peak_time_s, peak_m) = record
            .truth
            .iter()
            .map(|t| (t.time_s, t.camera_dz_m(&start)))
            .fold(
                (0.0, f64::MIN),
                |best, x| if x.1 > best.1 { x } else { best },
            );
        let pitch_peak = record
            .truth
            .iter()
            .fold(0.0f64, |m, t| m.max(t.pitch_rad.abs()));
        runs.push(DemoRun {
            speed_kmh: s.speed_mps * 3.6,
            camera_peak_mm: peak_m * 1e3,
            camera_peak_time_s,
            pitch_peak_deg: pitch_peak.to_degrees(),
            amplification: peak_m * 1e3 / quasi_static_mm,
        });
    }
    Ok(DemoReport {
        bump,
        quasi_static_mm,
        runs,
    })
}
