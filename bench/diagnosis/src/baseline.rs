//! The healthy car a diagnosis compares with: the preset's nominal car, or one learnt from
//! healthy drives of the same car (a real car's parameters are not its preset's). Written and
//! read as JSON (`bumpstop baseline --output FILE`, `diagnose --baseline FILE`).

use std::path::Path;

use crate::errors::{Context, Result, bail, err};
use bumpstop_models::{FullCar, ModeLabel, VehicleParams};
use serde::{Deserialize, Serialize};

use super::drive::{Drive, projection};
use super::hypotheses::{Departure, Weighted, chi_square_p};
use bumpstop_modal::identify::{Identification, IdentifiedMode, ShapeComponent};
use bumpstop_modal::road_model::{CornerRatios, corner_parameter_name, named_parameters};

/// The format tag a baseline file carries.
pub const FORMAT: &str = "bumpstop-baseline/1";
/// A drive whose corner ratios depart from the other drives' with a χ² tail probability below
/// this is refused as part of a baseline: it is not the same healthy car.
pub const DRIVE_CONSISTENCY_P: f64 = 1e-3;

/// The body modes the modal signature compares.
pub const BODY_MODES: [ModeLabel; 3] = [ModeLabel::Bounce, ModeLabel::Pitch, ModeLabel::Roll];

/// A baseline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Baseline {
    /// The format tag, [`FORMAT`].
    pub format: String,
    /// The vehicle preset whose nominal car the ratios are relative to.
    pub preset: String,
    /// "nominal" (the preset as it is) or "learnt" (from `drives`).
    pub source: String,
    /// The channels the learnt ratios and shapes were identified on (empty for the nominal car).
    pub channels: Vec<String>,
    /// The healthy drives a learnt baseline comes from (empty for the nominal car).
    pub drives: Vec<BaselineDrive>,
    /// The healthy car's corner log-ratios to the preset (springs, dampers, tires, FL … RR) and
    /// their covariance (of the mean over the drives).
    pub log_ratios: [f64; 12],
    /// The covariance of `log_ratios` (zero for the nominal car).
    pub log_covariance: [[f64; 12]; 12],
    /// The parts the drives do not determine, e.g. "tire FL" (some drive's fit held them at
    /// nominal, [`CornerRatios::undetermined`]): their log-ratio is 0 and their covariance's
    /// row and column 0, and a diagnosis against this baseline does not test them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub undetermined: Vec<String>,
    /// The body modes as the paper's ACS-SSI identifies them (bounce, pitch, roll: those it
    /// found in at least two drives), with the standard errors of their mean.
    pub modes: Vec<BaselineMode>,
}

/// One healthy drive a baseline was learnt from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineDrive {
    /// The drive's record, as named when it was identified.
    pub input: String,
    /// The speed the drive was identified at, km/h.
    pub speed_kmh: f64,
    /// The drive's own corner log-ratios to the preset, in the order of [`Baseline::log_ratios`].
    pub log_ratios: [f64; 12],
    /// The drive's road-model residual dispersion (NaN where the fit gave none).
    pub residual_dispersion: f64,
}

/// A body mode of the healthy car.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineMode {
    /// The mode's name: `bounce`, `pitch` or `roll`.
    pub label: String,
    /// Natural frequency |λ|/2π, Hz.
    pub frequency_hz: f64,
    /// Standard error of `frequency_hz`, Hz (0 for the nominal car).
    pub frequency_std_hz: f64,
    /// Damping ratio −Re(λ)/|λ|.
    pub damping_ratio: f64,
    /// Standard error of `damping_ratio` (0 for the nominal car).
    pub damping_std: f64,
    /// The mode's shape on the channels (learnt baselines; the nominal car's is the reference
    /// model's, which the identification's own MAC already compares with).
    pub shape: Vec<ShapeComponent>,
}

impl Baseline {
    /// The preset's nominal car, exactly: no scatter, the reference model's modes.
    pub fn nominal(preset: &str) -> Result<Self> {
        let vehicle = VehicleParams::preset(preset)?;
        let modes = FullCar::new(&vehicle, &[])
            .modes()
            .into_iter()
            .filter(|m| BODY_MODES.contains(&m.label))
            .map(|m| BaselineMode {
                label: m.label.name(),
                frequency_hz: m.frequency_hz,
                frequency_std_hz: 0.0,
                damping_ratio: m.damping_ratio,
                damping_std: 0.0,
                shape: Vec::new(),
            })
            .collect();
        Ok(Self {
            format: FORMAT.into(),
            preset: preset.into(),
            source: "nominal".into(),
            channels: Vec::new(),
            drives: Vec::new(),
            log_ratios: [0.0; 12],
            log_covariance: [[0.0; 12]; 12],
            undetermined: Vec::new(),
            modes,
        })
    }

    /// Learns the healthy car from drives of it: the mean of their corner log-ratios (the
    /// covariance of that mean from each fit's own) and of their SSI body modes. Refuses drives
    /// whose fits gave no car, that disagree on channels, or whose ratios depart from the
    /// others' beyond [`DRIVE_CONSISTENCY_P`].
    pub fn learn(preset: &str, drives: &[Drive]) -> Result<Self> {
        if drives.is_empty() {
            bail!("a baseline needs at least one healthy drive");
        }
        let mut fits: Vec<(&Identification, &CornerRatios)> = Vec::new();
        for d in drives {
            let file = d.input.display();
            let Some(m) = d.model() else {
                bail!(
                    "{file}: the road-model fit gave no car ({}), so it cannot be part of a baseline",
                    d.model_failure
                        .as_deref()
                        .unwrap_or("its channels are not all of known meaning")
                );
            };
            let r = m
                .corner_ratios
                .as_ref()
                .context("road-model pass without ratios")?;
            if !r.at_limit.is_empty() {
                bail!(
                    "{file}: the fit ended on the edge of its range ({}): not a baseline drive",
                    r.at_limit.join(", ")
                );
            }
            if let Some((first, _)) = fits.first()
                && m.channels != first.channels
            {
                bail!(
                    "{file}: channels {} differ from the first drive's {} — a baseline is of one \
                     channel set",
                    m.channels.join(","),
                    first.channels.join(",")
                );
            }
            fits.push((m, r));
        }
        let n = fits.len() as f64;
        // A part some drive does not determine is not learnt: held at nominal, not tested.
        let free: [bool; 12] = std::array::from_fn(|k| fits.iter().any(|(_, r)| r.held()[k]));
        let logs: Vec<[f64; 12]> = fits
            .iter()
            .map(|(_, r)| {
                let l = r.log_ratios();
                std::array::from_fn(|i| if free[i] { 0.0 } else { l[i] })
            })
            .collect();
        let mean: [f64; 12] = std::array::from_fn(|i| logs.iter().map(|l| l[i]).sum::<f64>() / n);
        let covariance: [[f64; 12]; 12] = std::array::from_fn(|i| {
            std::array::from_fn(|j| {
                if free[i] || free[j] {
                    return 0.0;
                }
                fits.iter()
                    .map(|(_, r)| r.log_covariance[i][j])
                    .sum::<f64>()
                    / (n * n)
            })
        });
        // Each drive against the mean of the others: the same car, or not.
        if fits.len() > 1 {
            for (k, d) in drives.iter().enumerate() {
                let others = n - 1.0;
                let rest: [f64; 12] = std::array::from_fn(|i| (mean[i] * n - logs[k][i]) / others);
                let cov = nalgebra::DMatrix::from_fn(12, 12, |i, j| {
                    if free[i] || free[j] {
                        // Not weighed.
                        return if i == j { f64::INFINITY } else { 0.0 };
                    }
                    let own = fits[k].1.log_covariance[i][j];
                    let rest_cov = (covariance[i][j] * n * n - own) / (others * others);
                    own + rest_cov
                });
                let w = Weighted::new(&Departure {
                    d: nalgebra::DVector::from_fn(12, |i, _| logs[k][i] - rest[i]),
                    covariance: cov,
                });
                let p = chi_square_p(w.chi_square(), w.rank);
                if p < DRIVE_CONSISTENCY_P {
                    bail!(
                        "{}: its corner ratios depart from the other drives' (χ² {:.1} on {} degrees \
                         of freedom, p = {p:.1e} < {DRIVE_CONSISTENCY_P}): not the same healthy car, \
                         or a fit the record does not support",
                        d.input.display(),
                        w.chi_square(),
                        w.rank
                    );
                }
            }
        }
        let modes = learnt_modes(drives);
        Ok(Self {
            format: FORMAT.into(),
            preset: preset.into(),
            source: "learnt".into(),
            channels: fits[0].0.channels.clone(),
            drives: drives
                .iter()
                .zip(&logs)
                .zip(&fits)
                .map(|((d, l), (m, _))| BaselineDrive {
                    input: d.input.display().to_string(),
                    speed_kmh: d.speed.kmh,
                    log_ratios: *l,
                    residual_dispersion: m.residual_dispersion.unwrap_or(f64::NAN),
                })
                .collect(),
            log_ratios: mean,
            log_covariance: covariance,
            undetermined: (0..12)
                .filter(|&k| free[k])
                .map(corner_parameter_name)
                .collect(),
            modes,
        })
    }

    /// Which of the twelve parts the baseline does not determine, [`Self::undetermined`].
    pub fn held(&self) -> [bool; 12] {
        named_parameters(&self.undetermined)
    }

    /// The healthy car: the preset's nominal car scaled by the baseline's ratios.
    pub fn car(&self) -> Result<FullCar> {
        let vehicle = VehicleParams::preset(&self.preset)?;
        Ok(bumpstop_modal::road_model::scaled_car(
            &projection(&vehicle).car,
            &self.log_ratios,
        ))
    }

    /// The body mode of that label, where the baseline has it.
    pub fn mode(&self, label: ModeLabel) -> Option<&BaselineMode> {
        self.modes.iter().find(|m| m.label == label.name())
    }

    /// The baseline a drive of `preset` is diagnosed against: the file at `path` (refused when
    /// it is of another preset), or the preset's nominal car.
    pub fn for_drive(path: Option<&Path>, preset: &str) -> Result<Self> {
        let Some(path) = path else {
            return Self::nominal(preset);
        };
        let b = Self::load(path)?;
        if b.preset != preset {
            bail!(
                "{}: a baseline of preset `{}`, the drive is of `{preset}`: a baseline is of one car",
                path.display(),
                b.preset
            );
        }
        Ok(b)
    }

    /// Reads and checks a baseline file.
    pub fn load(path: &Path) -> Result<Self> {
        let file = path.display();
        let text = std::fs::read_to_string(path).with_context(|| format!("{file}: cannot read"))?;
        if text.trim().is_empty() {
            bail!("{file}: empty; expected a baseline written by `bumpstop baseline`");
        }
        let de = &mut serde_json::Deserializer::from_str(&text);
        let b: Self = serde_path_to_error::deserialize(de).map_err(|e| {
            err!(
                "{file}: not a baseline ({} at `{}`); expected the JSON `bumpstop baseline` writes",
                e.inner(),
                e.path()
            )
        })?;
        if b.format != FORMAT {
            bail!("{file}: format `{}`, expected `{FORMAT}`", b.format);
        }
        VehicleParams::preset(&b.preset).with_context(|| format!("{file}: preset"))?;
        let finite = b.log_ratios.iter().all(|v| v.is_finite())
            && b.log_covariance.iter().flatten().all(|v| v.is_finite());
        if !finite {
            bail!("{file}: log_ratios and log_covariance must be finite numbers");
        }
        for part in &b.undetermined {
            if !(0..12).any(|k| corner_parameter_name(k) == *part) {
                bail!(
                    "{file}: undetermined: `{part}` is not a part (expected e.g. `tire FL`: \
                     spring, damper or tire, then FL, FR, RL or RR)"
                );
            }
        }
        for m in &b.modes {
            if !BODY_MODES.iter().any(|l| l.name() == m.label) {
                bail!(
                    "{file}: modes: `{}` is not a body mode (expected bounce, pitch or roll)",
                    m.label
                );
            }
        }
        Ok(b)
    }
}

/// The drives' SSI body modes, averaged over the drives where ACS-SSI found them (a mode found
/// in fewer than two of them, or in none of a single drive, is left out: on the road pitch and
/// roll, 0.03 Hz apart at ζ 0.2, are often one cluster): standard error of the mean from the drives' own errors, or
/// from their scatter where that is larger.
fn learnt_modes(drives: &[Drive]) -> Vec<BaselineMode> {
    BODY_MODES
        .iter()
        .filter_map(|&label| {
            let found: Vec<&IdentifiedMode> = drives
                .iter()
                .filter_map(|d| d.ssi()?.modes.iter().find(|m| m.label == Some(label)))
                .collect();
            if found.is_empty() || found.len() < drives.len().min(2) {
                return None;
            }
            let n = found.len() as f64;
            let mean_sd = |value: &dyn Fn(&IdentifiedMode) -> f64,
                           std: &dyn Fn(&IdentifiedMode) -> f64| {
                let mean = found.iter().map(|m| value(m)).sum::<f64>() / n;
                let own = (found.iter().map(|m| std(m).powi(2)).sum::<f64>()).sqrt() / n;
                let scatter = if found.len() > 2 {
                    (found.iter().map(|m| (value(m) - mean).powi(2)).sum::<f64>() / (n - 1.0))
                        .sqrt()
                        / n.sqrt()
                } else {
                    0.0
                };
                (mean, own.max(scatter))
            };
            let (frequency_hz, frequency_std_hz) =
                mean_sd(&|m| m.frequency_hz, &|m| m.frequency_std_hz);
            let (damping_ratio, damping_std) = mean_sd(&|m| m.damping_ratio, &|m| m.damping_std);
            Some(BaselineMode {
                label: label.name(),
                frequency_hz,
                frequency_std_hz,
                damping_ratio,
                damping_std,
                shape: found[0].shape.clone(),
            })
        })
        .collect()
}
