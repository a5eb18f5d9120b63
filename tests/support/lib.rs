//! Shared helpers of bumpstop's end-to-end tests: build scenarios, run the real simulator, pair
//! its modes and responses with the reference model's.

pub mod exact_correlation;

use bumpstop_models::Scenario;
use bumpstop_sensors::{Record, Simulation};

/// A scenario from TOML text (panics with the loader's message: a test's own input is wrong).
pub fn scenario(text: &str) -> Scenario {
    Scenario::from_toml(text, "test scenario").unwrap_or_else(|e| panic!("{e}"))
}

/// Runs a scenario in MuJoCo to its end.
pub fn simulate(s: &Scenario) -> Record {
    Simulation::new(s)
        .and_then(|mut sim| sim.run())
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Root-mean-square difference of two equally long series.
pub fn rms_difference(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
}

/// Root-mean-square of a series.
pub fn rms(a: &[f64]) -> f64 {
    (a.iter().map(|v| v * v).sum::<f64>() / a.len() as f64).sqrt()
}

/// Largest absolute value of a series.
pub fn peak(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |m, v| m.max(v.abs()))
}
