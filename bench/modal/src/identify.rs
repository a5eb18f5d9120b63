//! The identification pipeline: record → segments → averaged correlations → SSI over model
//! orders → stabilisation → clustering → labels, with jackknife uncertainty over segments; run
//! plain (classic covariance SSI) and, when the road kinematics are known, road-corrected.

use std::collections::BTreeSet;

use bumpstop_models::channels::{ChannelRecord, ChannelRole};
use bumpstop_models::{Mode, ModeLabel};
use nalgebra::Complex;
use serde::Serialize;

use super::ModalError;
use super::cluster::{ClusterRule, PoleCluster, cluster};
use super::correlation::{Correlations, SegmentedCorrelations};
use super::labels::{Projection, assign};
use super::road::RoadKinematics;
use super::road_model::{self, CornerRatios};
use super::spectra::{Spectra, SpectralAccumulator, differences_for};
use super::ssi::{SsiParams, identify_poles, mac};
use super::stabilisation::{DiagramPoint, StabilityCriteria, stabilise};
use super::stats::{LEVELS, student_t, t95};

mod passes;
mod stream;
pub use passes::*;
pub use stream::*;

/// Everything that tunes an identification.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentifyConfig {
    /// The plain pass (and the wheel-hop pass's orders).
    pub ssi: SsiParams,
    /// When a pole is stable.
    pub criteria: StabilityCriteria,
    /// How stable poles are clustered into modes.
    pub cluster: ClusterRule,
    /// ACS segment length.
    pub segment_s: f64,
    /// Jackknife groups of segments for the uncertainty (0: none).
    pub jackknife_groups: usize,
    /// Known speed and wheelbase: enables the road-corrected pass and the road-model fit.
    pub road: Option<RoadKinematics>,
    /// Welch window of the road-model fit's spectra, seconds (half-overlapping Hann).
    pub model_segment_s: f64,
    /// The band of the road-model fit's spectra, (low, high) Hz.
    pub model_band_hz: (f64, f64),
    /// Fit the rear wheels' delay too (within ±10 % of wheelbase/speed) rather than take it
    /// from the speed. On by default: held at wheelbase/speed, the fit is only as good as the
    /// speed, while the spectra pin the delay far better than any speedometer
    /// (docs/results/2026-12-22-constants.md#the-rear-wheels-delay).
    pub fit_delay: bool,
    /// Fit the road spectrum's shape too (slope and curvature on top of ISO 8608's n⁻²): on by
    /// default, since measured roads have waviness 1.5–3.5, often two slopes, and a fit held to
    /// n⁻² bends the car to explain another road ([`road_model::FitOptions::road_shape`]).
    pub fit_road_shape: bool,
    /// Give displacement and angle channels a red noise term too
    /// ([`road_model::FitOptions::red_noise`]).
    pub red_noise: bool,
    /// Let the displacement's noise share the rate channels' ([`road_model::FitOptions::
    /// coupled_noise`]).
    pub coupled_noise: bool,
    /// Fit the tracks' coherence ([`road_model::FitOptions::coherent_tracks`]).
    pub coherent_tracks: bool,
}

impl IdentifyConfig {
    /// What the road-model fit fits beyond the car.
    pub fn fit_options(&self) -> road_model::FitOptions {
        road_model::FitOptions {
            fit_delay: self.fit_delay,
            road_shape: self.fit_road_shape,
            red_noise: self.red_noise,
            coupled_noise: self.coupled_noise,
            coherent_tracks: self.coherent_tracks,
        }
    }
}

impl Default for IdentifyConfig {
    fn default() -> Self {
        Self {
            ssi: SsiParams::default(),
            criteria: StabilityCriteria::default(),
            cluster: ClusterRule::default(),
            segment_s: 10.0,
            jackknife_groups: 12,
            road: None,
            model_segment_s: 40.0,
            model_band_hz: (0.5, 20.0),
            fit_delay: true,
            fit_road_shape: true,
            red_noise: true,
            coupled_noise: true,
            coherent_tracks: true,
        }
    }
}

/// How a result was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Classic covariance ACS-SSI.
    Plain,
    /// ACS-SSI corrected for the rear wheels' delayed input ([`super::road`]).
    RoadCorrected,
    /// The reference structure with fitted corner parameters, driven by the delayed road
    /// ([`super::road_model`]).
    RoadModel,
}

impl Method {
    /// Every method, in the order the passes run.
    pub const ALL: [Method; 3] = [Method::Plain, Method::RoadCorrected, Method::RoadModel];

    /// The method's name as a person reads it.
    pub fn describe(self) -> &'static str {
        match self {
            Method::Plain => "plain ACS-SSI",
            Method::RoadCorrected => "road-corrected ACS-SSI",
            Method::RoadModel => "road-model fit",
        }
    }
}

/// One channel's component of a complex mode shape.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct ShapeComponent {
    /// The channel's name.
    pub channel: String,
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

/// One identified mode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdentifiedMode {
    /// Serialised as its name (`bounce`, `wheel-hop RR`, …).
    pub label: Option<ModeLabel>,
    /// Natural frequency, Hz (the cluster's median; the fitted car's mode's for the road-model
    /// fit).
    pub frequency_hz: f64,
    /// Standard error: the jackknife's over segment groups (0 when not computed); for the
    /// road-model fit the larger of the jackknife's and the spectra's information's.
    pub frequency_std_hz: f64,
    /// Damping ratio (the cluster's median; the fitted car's mode's for the road-model fit).
    pub damping_ratio: f64,
    /// Standard error of the damping ratio, as `frequency_std_hz`.
    pub damping_std: f64,
    /// MAC against the reference mode of its label on the channels (None where that is not known).
    pub mac_to_reference: Option<f64>,
    /// Scatter of the cluster's poles over model orders.
    pub cluster_frequency_spread_hz: f64,
    /// The same for the damping ratio (0 for the road-model fit).
    pub cluster_damping_spread: f64,
    /// Poles in the cluster (0 for the road-model fit).
    pub poles_in_cluster: usize,
    /// Jackknife replicates that found the mode.
    pub replicates: usize,
    /// Half-width of the 95 % interval of the frequency: Student's t with replicates − 1
    /// degrees of freedom times the jackknife standard error (NaN without replicates); for the
    /// road-model fit at least 1.96 times the information's standard error.
    pub frequency_ci95_hz: f64,
    /// The same at 99.9 % (t's and the normal's quantiles at that level: not a multiple of the
    /// 95 % one where the jackknife's few replicates set it).
    pub frequency_ci999_hz: f64,
    /// The mode's shape on the channels, scaled so its largest component is 1 (real).
    pub shape: Vec<ShapeComponent>,
    /// For rigid-body channels: the shape on the body corners FL, FR, RL, RR.
    pub corner_shape: Option<Vec<ShapeComponent>>,
    /// `shape` as complex values, in the order of the channels (not serialised).
    #[serde(skip)]
    pub shape_values: Vec<Complex<f64>>,
}

/// One band of one pass: its diagram and clusters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Band {
    /// What the band is: `full`, or which lags of the road-corrected pass.
    pub name: &'static str,
    /// The sample rate SSI ran at, Hz.
    pub rate_hz: f64,
    /// SSI's block rows ([`SsiParams::block_rows`]).
    pub block_rows: usize,
    /// Lags skipped before the Toeplitz matrix ([`SsiParams::lag_offset`]).
    pub lag_offset: usize,
    /// The band of interest, (low, high) Hz.
    pub band_hz: (f64, f64),
    /// The band's stabilisation diagram.
    pub diagram: Vec<DiagramPoint>,
}

/// One pass's result: its method, the modes it found, and what they rest on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Identification {
    /// How the pass obtained its result.
    pub method: Method,
    /// The channels identified on, by name.
    pub channels: Vec<String>,
    /// ACS segments, or Welch windows for the road-model fit.
    pub segments: usize,
    /// The modes found, by ascending frequency.
    pub modes: Vec<IdentifiedMode>,
    /// Each band's SSI run (empty for the road-model fit).
    pub bands: Vec<Band>,
    /// The road-model fit's corner parameters as ratios to the nominal car.
    pub corner_ratios: Option<CornerRatios>,
    /// The road-model fit's [`road_model::RoadModelFit::residual_dispersion`].
    pub residual_dispersion: Option<f64>,
    /// The road-model fit's rear delay, when fitted ([`IdentifyConfig::fit_delay`]).
    pub fitted_delay: Option<road_model::FittedDelay>,
    /// The road-model fit's road shape, when fitted ([`IdentifyConfig::fit_road_shape`]).
    pub fitted_road: Option<road_model::FittedRoad>,
    /// Whether the road-model fit converged ([`road_model::RoadModelFit::converged`]).
    pub converged: Option<bool>,
    /// SSI model orders left out of the diagram (of the record or of a jackknife replicate)
    /// because no eigenvalue solver converged on them ([`super::ssi::SsiResult::skipped_orders`]).
    pub skipped_orders: Vec<usize>,
}

/// The part of an identification that does not grow with the record: averaged correlations
/// per jackknife group of segments, channel names and sample rate.
#[derive(Debug, Clone)]
pub struct CorrelationInput {
    /// The channels' names.
    pub names: Vec<String>,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// The correlations, per jackknife group of segments.
    pub corr: SegmentedCorrelations,
    /// Spectra for the road-model fit (when the road is known).
    pub spectra: Option<Spectra>,
}

impl CorrelationInput {
    /// Each channel's role, read from its name.
    pub fn roles(&self) -> Vec<ChannelRole> {
        self.names
            .iter()
            .map(|n| ChannelRole::from_name(n))
            .collect()
    }
}
