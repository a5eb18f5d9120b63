//! A drive: one channel record identified for a diagnosis — the SSI passes (the paper's modal
//! signature reads them) and the road-model fit (the corner ratios).

use std::path::{Path, PathBuf};

use crate::errors::{Result, bail, err};
use bumpstop_models::{FullCar, VehicleParams};

use crate::records::RecordRead;
use crate::speed::DriveSpeed;
use bumpstop_modal::identify::{
    CorrelationInput, Identification, IdentifyConfig, Method, Passes, identify_passes,
};
use bumpstop_modal::labels::Projection;
use bumpstop_modal::road::RoadKinematics;
use bumpstop_modal::road_model::LoadProbe;

/// What a drive was: the car's preset, its speed, and how its record is read.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveSetup {
    /// The vehicle preset of the car driven.
    pub preset: String,
    /// The speed the car was driven at, km/h (> 0): the road passes' kinematics; `None`: the
    /// speed the record holds ([`DriveSpeed::recorded`]).
    pub speed_kmh: Option<f64>,
    /// How the record is read.
    pub read: RecordRead,
}

/// A record identified.
#[derive(Debug, Clone)]
pub struct Drive {
    /// The record identified (a file, or a window of the bus).
    pub input: PathBuf,
    /// The speed it was identified at, and where it came from.
    pub speed: DriveSpeed,
    /// The identification passes that ran (plain, road-corrected, road-model).
    pub passes: Vec<Identification>,
    /// Why the road-model fit gave no car, where it gave none.
    pub model_failure: Option<String>,
    /// The road-model fit kept, to test a load on it exactly.
    pub load_probe: Option<LoadProbe>,
}

impl Drive {
    /// The road-model fit's pass, where it ran.
    pub fn model(&self) -> Option<&Identification> {
        self.passes.iter().find(|p| p.method == Method::RoadModel)
    }

    /// The paper's pass: ACS-SSI with the road correction (plain where that did not run).
    pub fn ssi(&self) -> Option<&Identification> {
        self.passes
            .iter()
            .find(|p| p.method == Method::RoadCorrected)
            .or_else(|| self.passes.iter().find(|p| p.method == Method::Plain))
    }
}

/// The nominal car of a preset and the camera's position on it, as the identification labels
/// modes with.
pub fn projection(vehicle: &VehicleParams) -> Projection {
    Projection {
        car: FullCar::new(vehicle, &[]),
        camera_x_m: bumpstop_models::CameraRig::default().mount(vehicle).x_m,
    }
}

/// Identifies the record at `path` with every pass a diagnosis reads, at the speed given or,
/// where none is, the one the record holds.
pub fn identify(path: &Path, setup: &DriveSetup) -> Result<Drive> {
    crate::records::regular_file(path)?;
    let speed = DriveSpeed::of_record(path, setup.speed_kmh, &setup.read.namespace)?;
    identify_at(path, setup, speed)
}

/// Identifies the record at `path` at `speed` (its [`DriveSpeed::of_record`], already read).
pub fn identify_at(path: &Path, setup: &DriveSetup, speed: DriveSpeed) -> Result<Drive> {
    let cfg = config(setup, speed.kmh)?;
    let input = crate::records::correlations(path, &setup.read, &cfg)?;
    identify_input(&input, path, setup, speed, &cfg)
}

/// The identification's set-up for a drive: its preset's wheelbase and its speed (km/h) for
/// the road passes.
pub fn config(setup: &DriveSetup, speed_kmh: f64) -> Result<IdentifyConfig> {
    let vehicle = VehicleParams::preset(&setup.preset)?;
    let v = speed_kmh;
    if !(v.is_finite() && v > 0.0) {
        bail!("speed_kmh: expected a speed > 0, got {v}");
    }
    Ok(IdentifyConfig {
        road: Some(RoadKinematics {
            speed_mps: v / 3.6,
            wheelbase_m: vehicle.wheelbase_m,
        }),
        ..IdentifyConfig::default()
    })
}

/// Identifies a record already reduced to its correlations (`source` names it: a file, or a
/// window of the bus) at `speed` (the one `cfg` was made for).
pub fn identify_input(
    input: &CorrelationInput,
    source: &Path,
    setup: &DriveSetup,
    speed: DriveSpeed,
    cfg: &IdentifyConfig,
) -> Result<Drive> {
    let projection = projection(&VehicleParams::preset(&setup.preset)?);
    let Passes {
        passes,
        model_failure,
        load_probe,
    } = identify_passes(input, &projection, &projection.car.modes(), cfg)
        .map_err(|e| err!("{}: {e}", source.display()))?;
    Ok(Drive {
        input: source.to_path_buf(),
        speed,
        passes,
        model_failure: model_failure.map(|e| e.to_string()),
        load_probe,
    })
}
