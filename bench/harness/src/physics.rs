//! Physics benchmark: how fast MuJoCo steps a scenario without rendering, and how exactly each
//! integrator reproduces the reference model's modes at the scenario's timestep.

use std::time::Instant;

use bumpstop_models::Scenario;
use bumpstop_models::scenario::Integrator;
use bumpstop_sensors::{Linearisation, SimError, Simulation};
use serde::Serialize;

/// One integrator's speed and modal accuracy on a scenario.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhysicsFigure {
    /// The integrator stepped.
    pub integrator: Integrator,
    /// The scenario's physics timestep, s.
    pub timestep_s: f64,
    /// Simulated time stepped, s.
    pub simulated_s: f64,
    /// Wall-clock time the steps took, s.
    pub wall_s: f64,
    /// Wall-clock time per step, µs.
    pub us_per_step: f64,
    /// Simulated seconds per wall-clock second.
    pub real_time_factor: f64,
    /// Largest |relative error| over the seven modes of the linearised scene vs the reference.
    pub worst_frequency_error: f64,
    /// Largest |relative error| of the modes' damping ratios vs the reference, a fraction.
    pub worst_damping_error: f64,
}

/// Steps `scenario` with `integrator` for `seconds` of simulated time (IMU and truth sampled as
/// in a real run) and linearises it for the accuracy figures.
pub fn measure(
    scenario: &Scenario,
    integrator: Integrator,
    seconds: f64,
) -> Result<PhysicsFigure, SimError> {
    let mut s = scenario.clone();
    s.sim.integrator = integrator;
    let steps = (seconds / s.sim.timestep_s).round().max(1.0) as usize;
    let mut sim = Simulation::new(&s)?;
    let mut imu = Vec::new();
    let start = Instant::now();
    for _ in 0..steps {
        sim.step(&mut imu)?;
        if imu.len() > 4096 {
            imu.clear();
        }
    }
    let wall_s = start.elapsed().as_secs_f64();
    let simulated_s = steps as f64 * s.sim.timestep_s;
    let matches = Linearisation::at_rest(&s)?.match_modes(&s.reference().modes());
    let worst = |pick: fn((f64, f64)) -> f64| {
        matches
            .iter()
            .map(|m| pick(m.relative_errors()).abs())
            .fold(0.0, f64::max)
    };
    Ok(PhysicsFigure {
        integrator,
        timestep_s: s.sim.timestep_s,
        simulated_s,
        wall_s,
        us_per_step: wall_s * 1e6 / steps as f64,
        real_time_factor: simulated_s / wall_s,
        worst_frequency_error: worst(|e| e.0),
        worst_damping_error: worst(|e| e.1),
    })
}
