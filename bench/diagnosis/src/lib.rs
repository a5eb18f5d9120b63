//! Fault diagnosis: is a suspension part failing, which one, at which corner, how badly — from a
//! record's identification and a baseline of the healthy car, never from the simulator.
//!
//! Two verdicts on the same drive, side by side:
//! * **model-based** (ours): the road-model fit's twelve corner log-ratios with their covariance
//!   against the baseline's. Each single-part hypothesis (spring, damper or tire at one corner)
//!   is tested by its generalised likelihood ratio ([`hypotheses`]); the largest decides, against
//!   a threshold that keeps the false-alarm rate at the rate asked for over the twelve
//!   (Bonferroni). The fault's degree is that hypothesis' best ratio with its interval.
//! * **modal signature** (the paper's §3.2, §4.3): the changes of the body modes' frequencies
//!   and damping ratios as ACS-SSI identifies them, mapped to a part and a degree through the
//!   reference model's modes (the healthy car with that one part scaled). A left–right
//!   symmetric car's modal frequencies cannot tell a corner from its mirror twin; the verdict
//!   names both. MAC against the baseline's shapes is reported beside it.
//!
//! A load is not a fault, yet more mass on the same springs looks like softer springs (and
//! dampers). The model-based verdict also tests a point load on the body, its mass and where it
//! sits, through the fit's own first-order answer to a change of the body's mass
//! ([`bumpstop_modal::road_model::CornerRatios::mass_response`]); where a load explains the departure at least as well as
//! any one part does, the car is healthy and carries that load (its estimate is reported).
//!
//! A verdict is `healthy`, `fault` (with the part and its degree) or `unknown` (the fit failed or
//! ended on an edge, the residual dispersion says the model does not explain the record, or the
//! departure is not one part's): each with its statistic, threshold and p-value. A fault is a
//! result, not an error.

#![warn(missing_docs)]

pub mod baseline;
pub mod change;
pub mod drive;
pub mod hypotheses;
pub mod online;
pub mod output;
pub mod records;
pub mod replay;
pub mod speed;

mod errors;
mod load;
mod modal_signature;
mod model_based;
mod verdict;

use load::*;
pub use modal_signature::*;
pub use model_based::*;
pub use verdict::*;

pub use errors::{Context, DiagnosisError, Result};

use bumpstop_models::load::{MAX_LOAD_KG, body_extent};
use bumpstop_models::{Component, Corner, FullCar, VehicleParams};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use self::baseline::{BODY_MODES, Baseline};
use self::drive::Drive;
use self::hypotheses::{Departure, SecantSearch, Weighted, chi_square_p, chi_square_quantile};
use bumpstop_modal::road_model::{
    CornerRatios, LoadProbe, corner_parameter_name, load_response, point_load, scaled_car,
};

/// The false-alarm rate a healthy car is called faulted with, unless asked otherwise.
pub const DEFAULT_FALSE_ALARM: f64 = 0.05;
/// Residual dispersion above which the road model is taken not to explain the record (chosen
/// between what records the model explains read and what a speed held 10 % off reads:
/// docs/results/2026-12-22-constants.md#residual-dispersion).
pub const DEFAULT_MAX_DISPERSION: f64 = 2.0;
/// Once one part is isolated, what remains of the departure must be chance at this tail
/// probability, else no single part explains it.
pub const RESIDUAL_P: f64 = 1e-3;

/// What the diagnosis is asked to hold to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiagnosisOptions {
    /// The chance a healthy car is called faulted.
    pub false_alarm: f64,
    /// Residual dispersion above which the road model is taken not to explain the record, and
    /// the model-based verdict is `unknown`.
    pub max_dispersion: f64,
}

impl Default for DiagnosisOptions {
    fn default() -> Self {
        Self {
            false_alarm: DEFAULT_FALSE_ALARM,
            max_dispersion: DEFAULT_MAX_DISPERSION,
        }
    }
}

/// Diagnoses a drive against a baseline: both verdicts.
///
/// ```
/// use bumpstop_diagnosis::baseline::Baseline;
/// use bumpstop_diagnosis::drive::{DriveSetup, identify};
/// use bumpstop_diagnosis::records::{RecordRead, ZSource, write_csv};
/// use bumpstop_diagnosis::{DiagnosisOptions, VerdictKind, diagnose};
/// use bumpstop_models::channels::CORNER_ACCELERATIONS;
/// use bumpstop_models::{Component, Scenario, linear_run::linear_road_record};
///
/// // The reference car with its rear-right damper at half its damping, 120 s on a class-B
/// // road at 20 km/h, as a CSV of corner accelerations.
/// let s = Scenario::from_toml(
///     "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nclass = \"B\"\nseed = 3\n\
///      [[faults]]\ncomponent = \"damper\"\ncorner = \"RR\"\nratio = 0.5\n",
///     "doc",
/// )
/// .unwrap();
/// let record = linear_road_record(&s, 100.0, None).unwrap();
/// let path = std::env::temp_dir().join(format!("bumpstop-doc-{}.csv", std::process::id()));
/// write_csv(&path, &record.select(&CORNER_ACCELERATIONS).unwrap()).unwrap();
/// let setup = DriveSetup {
///     preset: "default".into(),
///     speed_kmh: Some(20.0),
///     read: RecordRead {
///         z_source: ZSource::Exact,
///         rate_hz: 100.0,
///         namespace: "bumpstop".into(),
///         channels: Vec::new(),
///     },
/// };
/// let drive = identify(&path, &setup).unwrap();
/// let baseline = Baseline::nominal("default").unwrap();
/// let d = diagnose(&drive, &baseline, "default", &DiagnosisOptions::default()).unwrap();
/// std::fs::remove_file(&path).unwrap();
/// assert_eq!(d.model.verdict, VerdictKind::Fault);
/// assert_eq!(d.model.component, Some(Component::Damper));
/// assert_eq!(d.model.corner.as_deref(), Some("RR"));
/// ```
pub fn diagnose(
    drive: &Drive,
    baseline: &Baseline,
    preset: &str,
    options: &DiagnosisOptions,
) -> Result<Diagnosis> {
    check_compatible(drive, baseline, preset)?;
    Ok(Diagnosis {
        input: drive.input.display().to_string(),
        baseline: baseline.source.clone(),
        model: model_verdict(drive, baseline, options),
        modal: modal_verdict(drive, baseline, options)?,
        speed: Some(speed::SpeedCheck::of(drive)),
    })
}
