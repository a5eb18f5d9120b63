//! The identification pipeline: record → segments → averaged correlations → SSI over model
//! orders → stabilisation → clustering → labels, with jackknife uncertainty over segments; run
//! plain (classic covariance SSI) and, when the road kinematics are known, road-corrected.

use std::collections::BTreeSet;

use bumpstop_models::channels::{ChannelRecord, ChannelRole};
use bumpstop_models::{Mode, ModeLabel};
use nalgebra::Complex;
use serde::Serialize;
use statrs::distribution::{ContinuousCDF, Normal, StudentsT};

use super::ModalError;
use super::cluster::{ClusterRule, PoleCluster, cluster};
use super::correlation::{Correlations, SegmentedCorrelations};
use super::labels::{Projection, assign};
use super::road::RoadKinematics;
use super::road_model::{self, CornerRatios};
use super::spectra::{Spectra, SpectralAccumulator, differences_for};
use super::ssi::{SsiParams, identify_poles, mac};
use super::stabilisation::{DiagramPoint, StabilityCriteria, stabilise};

/// Everything that tunes an identification.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentifyConfig {
    /// The plain pass (and the wheel-hop pass's orders).
    pub ssi: SsiParams,
    pub criteria: StabilityCriteria,
    pub cluster: ClusterRule,
    /// ACS segment length.
    pub segment_s: f64,
    /// Jackknife groups of segments for the uncertainty (0: none).
    pub jackknife_groups: usize,
    /// Known speed and wheelbase: enables the road-corrected pass and the road-model fit.
    pub road: Option<RoadKinematics>,
    /// Welch window of the road-model fit's spectra, seconds (half-overlapping Hann).
    pub model_segment_s: f64,
    pub model_band_hz: (f64, f64),
    /// Fit the rear wheels' delay too (within ±10 % of wheelbase/speed) rather than take it
    /// from the speed. On by default: held at wheelbase/speed, the fit is only as good as the
    /// speed — on corner accelerations a speed 0.1 % off moves pitch by 1 %, 1 % off by 18 %
    /// (20 seeds) — while the spectra pin the delay to 0.004 % (corners) or 0.13 % (camera).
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
}

impl IdentifyConfig {
    /// What the road-model fit fits beyond the car.
    pub fn fit_options(&self) -> road_model::FitOptions {
        road_model::FitOptions {
            fit_delay: self.fit_delay,
            road_shape: self.fit_road_shape,
            red_noise: self.red_noise,
            coupled_noise: self.coupled_noise,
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
        }
    }
}

/// How a result was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Plain,
    RoadCorrected,
    /// The reference structure with fitted corner parameters, driven by the delayed road
    /// ([`super::road_model`]).
    RoadModel,
}

impl Method {
    pub const ALL: [Method; 3] = [Method::Plain, Method::RoadCorrected, Method::RoadModel];

    pub fn describe(self) -> &'static str {
        match self {
            Method::Plain => "plain ACS-SSI",
            Method::RoadCorrected => "road-corrected ACS-SSI",
            Method::RoadModel => "road-model fit",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct ShapeComponent {
    pub channel: String,
    pub re: f64,
    pub im: f64,
}

/// One identified mode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdentifiedMode {
    /// Serialised as its name (`bounce`, `wheel-hop RR`, …).
    pub label: Option<ModeLabel>,
    pub frequency_hz: f64,
    /// Standard error: the jackknife's over segment groups (0 when not computed); for the
    /// road-model fit the larger of the jackknife's and the spectra's information's.
    pub frequency_std_hz: f64,
    pub damping_ratio: f64,
    pub damping_std: f64,
    pub mac_to_reference: Option<f64>,
    /// Scatter of the cluster's poles over model orders.
    pub cluster_frequency_spread_hz: f64,
    pub cluster_damping_spread: f64,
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
    pub shape: Vec<ShapeComponent>,
    /// For rigid-body channels: the shape on the body corners FL, FR, RL, RR.
    pub corner_shape: Option<Vec<ShapeComponent>>,
    #[serde(skip)]
    pub shape_values: Vec<Complex<f64>>,
}

/// One band of one pass: its diagram and clusters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Band {
    pub name: &'static str,
    pub rate_hz: f64,
    pub block_rows: usize,
    pub lag_offset: usize,
    pub band_hz: (f64, f64),
    pub diagram: Vec<DiagramPoint>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Identification {
    pub method: Method,
    pub channels: Vec<String>,
    /// ACS segments, or Welch windows for the road-model fit.
    pub segments: usize,
    pub modes: Vec<IdentifiedMode>,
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

/// A band to run on the record's correlations: SSI settings, band of interest.
struct BandPlan {
    name: &'static str,
    rate_hz: f64,
    ssi: SsiParams,
    band_hz: (f64, f64),
}

/// The part of an identification that does not grow with the record: averaged correlations
/// per jackknife group of segments, channel names and sample rate.
#[derive(Debug, Clone)]
pub struct CorrelationInput {
    pub names: Vec<String>,
    pub rate_hz: f64,
    pub corr: SegmentedCorrelations,
    /// Spectra for the road-model fit (when the road is known).
    pub spectra: Option<Spectra>,
}

impl CorrelationInput {
    pub fn roles(&self) -> Vec<ChannelRole> {
        self.names
            .iter()
            .map(|n| ChannelRole::from_name(n))
            .collect()
    }
}

/// The spectral accumulator of the road-model fit for `names` at `rate_hz`, if `cfg` knows the
/// road and the window is long enough to mean anything.
pub fn spectral_accumulator(
    names: &[String],
    rate_hz: f64,
    cfg: &IdentifyConfig,
) -> Option<SpectralAccumulator> {
    cfg.road?;
    let segment = (cfg.model_segment_s * rate_hz).round() as usize;
    (segment >= 16).then(|| {
        SpectralAccumulator::new(
            rate_hz,
            segment,
            names
                .iter()
                .map(|n| differences_for(ChannelRole::from_name(n)))
                .collect(),
            cfg.model_band_hz,
            cfg.jackknife_groups,
        )
    })
}

/// The highest sample rate a record may have, Hz (chosen: a thousand times a vehicle record's
/// 100 Hz, ten times a fast IMU's; found by fuzzing: a CSV whose time steps were 3·10⁻¹¹ s
/// asked for 2.6 TB of segment buffers).
pub const MAX_RATE_HZ: f64 = 100_000.0;

/// Samples per ACS segment at `rate_hz`, checked against the block rows asked for.
pub fn segment_samples(rate_hz: f64, cfg: &IdentifyConfig) -> Result<usize, ModalError> {
    if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= MAX_RATE_HZ) {
        return Err(ModalError::Params(format!(
            "a sample rate of {rate_hz} Hz: expected one above 0 and at most {MAX_RATE_HZ} Hz \
             (are the time stamps in seconds?)"
        )));
    }
    let segment = (cfg.segment_s * rate_hz).round() as usize;
    let needed = 2 * cfg.ssi.block_rows + 1;
    if cfg.segment_s.is_nan() || cfg.segment_s <= 0.0 || segment <= needed {
        return Err(ModalError::Params(format!(
            "{} s segments at {rate_hz} Hz hold {segment} samples: {} block rows need more than {needed}",
            cfg.segment_s, cfg.ssi.block_rows
        )));
    }
    Ok(segment)
}

/// The largest correlation lag any pass of `cfg` reads at `rate_hz`.
pub fn max_lag(rate_hz: f64, channels: usize, cfg: &IdentifyConfig) -> Result<usize, ModalError> {
    let mut plans = plain_plan(rate_hz, cfg);
    if let Some(road) = cfg.road {
        plans.extend(corrected_plan(rate_hz, channels, cfg, road)?);
    }
    Ok(plans
        .iter()
        .map(|p| p.ssi.lag_offset + 2 * p.ssi.block_rows)
        .max()
        .expect("a plan"))
}

/// Refuses a channel that is constant (`lo`..`hi` its range).
pub fn check_varies(name: &str, lo: f64, hi: f64) -> Result<(), ModalError> {
    if hi - lo <= f64::EPSILON * hi.abs().max(lo.abs()).max(1e-300) {
        return Err(ModalError::Channel {
            channel: name.to_string(),
            message: "is constant, expected a varying signal".into(),
        });
    }
    Ok(())
}

/// Refuses a record without one whole segment.
pub fn check_enough(
    samples: usize,
    segments: usize,
    rate_hz: f64,
    segment_s: f64,
) -> Result<(), ModalError> {
    if segments == 0 {
        return Err(ModalError::Record(format!(
            "{samples} samples at {rate_hz} Hz: expected at least one whole {segment_s} s segment"
        )));
    }
    Ok(())
}

/// Takes a record's samples one row at a time and accumulates what an identification needs (the
/// segments' correlations, the road-model fit's spectra), holding one segment: memory does not
/// grow with the record. Checks every sample is finite, and on [`Self::finish`] that every
/// channel varies and one whole segment came.
#[allow(missing_debug_implementations)]
pub struct CorrelationStream {
    names: Vec<String>,
    rate_hz: f64,
    segment_s: f64,
    segment_len: usize,
    segment: Vec<Vec<f64>>,
    corr: SegmentedCorrelations,
    spectra: Option<SpectralAccumulator>,
    range: Vec<(f64, f64)>,
    samples: usize,
    /// One row for the spectral accumulator (reused).
    row: Vec<f64>,
}

impl CorrelationStream {
    pub fn new(names: &[String], rate_hz: f64, cfg: &IdentifyConfig) -> Result<Self, ModalError> {
        if names.is_empty() {
            return Err(ModalError::Record("no channels".into()));
        }
        let l = names.len();
        let segment_len = segment_samples(rate_hz, cfg)?;
        Ok(Self {
            names: names.to_vec(),
            rate_hz,
            segment_s: cfg.segment_s,
            segment_len,
            segment: vec![Vec::with_capacity(segment_len); l],
            corr: SegmentedCorrelations::new(l, max_lag(rate_hz, l, cfg)?, cfg.jackknife_groups),
            spectra: spectral_accumulator(names, rate_hz, cfg),
            range: vec![(f64::MAX, f64::MIN); l],
            samples: 0,
            row: vec![0.0; l],
        })
    }

    /// One sample of every channel, in the order of the names.
    pub fn push(&mut self, row: &[f64]) -> Result<(), ModalError> {
        let columns: Vec<&[f64]> = row.iter().map(std::slice::from_ref).collect();
        self.extend(&columns)
    }

    /// Equally long runs of samples, one per channel in the order of the names (a whole
    /// in-memory record at once: column by column rather than row by row).
    pub fn extend(&mut self, columns: &[&[f64]]) -> Result<(), ModalError> {
        let n = columns[0].len();
        for (k, c) in columns.iter().enumerate() {
            if let Some(i) = c.iter().position(|v| !v.is_finite()) {
                return Err(ModalError::Channel {
                    channel: self.names[k].clone(),
                    message: format!(
                        "sample {} is {}, expected a finite number",
                        self.samples + i,
                        c[i]
                    ),
                });
            }
            self.range[k] = c
                .iter()
                .fold(self.range[k], |(lo, hi), &v| (lo.min(v), hi.max(v)));
        }
        if let Some(acc) = self.spectra.as_mut() {
            for t in 0..n {
                self.row
                    .iter_mut()
                    .zip(columns)
                    .for_each(|(r, c)| *r = c[t]);
                acc.push(&self.row);
            }
        }
        let mut t = 0;
        while t < n {
            let take = (self.segment_len - self.segment[0].len()).min(n - t);
            for (s, c) in self.segment.iter_mut().zip(columns) {
                s.extend_from_slice(&c[t..t + take]);
            }
            t += take;
            if self.segment[0].len() == self.segment_len {
                self.corr.add_segment(&self.segment);
                self.segment.iter_mut().for_each(Vec::clear);
            }
        }
        self.samples += n;
        Ok(())
    }

    pub fn finish(self) -> Result<CorrelationInput, ModalError> {
        for (name, (lo, hi)) in self.names.iter().zip(&self.range) {
            check_varies(name, *lo, *hi)?;
        }
        check_enough(
            self.samples,
            self.corr.segments,
            self.rate_hz,
            self.segment_s,
        )?;
        Ok(CorrelationInput {
            names: self.names,
            rate_hz: self.rate_hz,
            corr: self.corr,
            spectra: self.spectra.map(SpectralAccumulator::finish),
        })
    }
}

/// Checks an in-memory record (equal lengths, finite, varying, long enough) and accumulates its
/// correlations segment by segment.
pub fn correlations_of(
    record: &ChannelRecord,
    cfg: &IdentifyConfig,
) -> Result<CorrelationInput, ModalError> {
    if record.names.is_empty() {
        return Err(ModalError::Record("no channels".into()));
    }
    let n = record.data[0].len();
    for (name, d) in record.names.iter().zip(&record.data) {
        if d.len() != n {
            return Err(ModalError::Channel {
                channel: name.clone(),
                message: format!(
                    "has {} samples, expected {n} like `{}`",
                    d.len(),
                    record.names[0]
                ),
            });
        }
    }
    let mut stream = CorrelationStream::new(&record.names, record.rate_hz, cfg)?;
    let columns: Vec<&[f64]> = record.data.iter().map(Vec::as_slice).collect();
    stream.extend(&columns)?;
    stream.finish()
}

/// Runs the plain pass and, if `cfg.road` is set, the road-corrected one.
pub fn identify(
    record: &ChannelRecord,
    projection: &Projection,
    exact: &[Mode],
    cfg: &IdentifyConfig,
) -> Result<Vec<Identification>, ModalError> {
    identify_correlations(&correlations_of(record, cfg)?, projection, exact, cfg)
}

/// [`identify`] on correlations accumulated elsewhere (e.g. streamed from a file).
pub fn identify_correlations(
    input: &CorrelationInput,
    projection: &Projection,
    exact: &[Mode],
    cfg: &IdentifyConfig,
) -> Result<Vec<Identification>, ModalError> {
    match identify_passes(input, projection, exact, cfg)? {
        Passes {
            model_failure: Some(e),
            ..
        } => Err(e),
        Passes { passes, .. } => Ok(passes),
    }
}

/// What [`identify_passes`] gives: the passes that ran, and why the road-model fit did not
/// give one when it failed (the SSI passes stand without it).
#[derive(Debug)]
pub struct Passes {
    pub passes: Vec<Identification>,
    pub model_failure: Option<ModalError>,
    /// The road-model fit kept, for a diagnosis' load hypothesis (where the fit failed, its
    /// spectra and start, to fit a load on the baseline's car).
    pub load_probe: Option<road_model::LoadProbe>,
}

/// [`identify_correlations`], keeping the SSI passes when the road-model fit fails.
pub fn identify_passes(
    input: &CorrelationInput,
    projection: &Projection,
    exact: &[Mode],
    cfg: &IdentifyConfig,
) -> Result<Passes, ModalError> {
    let mut model_failure = None;
    let mut load_probe = None;
    let mut out = vec![run_pass(
        input,
        projection,
        exact,
        cfg,
        Method::Plain,
        plain_plan(input.rate_hz, cfg),
    )?];
    if let Some(road) = cfg.road {
        out.push(run_pass(
            input,
            projection,
            exact,
            cfg,
            Method::RoadCorrected,
            corrected_plan(input.rate_hz, input.names.len(), cfg, road)?,
        )?);
        // The road model needs to know what every channel measures; records with other
        // channels get the two SSI passes only.
        let known = input.roles().iter().all(|r| *r != ChannelRole::Other);
        match input.spectra.as_ref() {
            Some(spectra) if known && spectra.windows > 0 => {
                match model_pass(input, spectra, projection, exact, road, cfg.fit_options()) {
                    Ok((pass, probe)) => {
                        out.push(pass);
                        load_probe = Some(probe);
                    }
                    Err(e) => {
                        // Kept for a diagnosis: a load the car alone cannot explain may.
                        load_probe = road_model::LoadProbe::unfitted(
                            spectra,
                            &input.roles(),
                            &projection.car,
                            projection.camera_x_m,
                            road,
                            cfg.fit_options(),
                        );
                        model_failure = Some(e);
                    }
                }
            }
            Some(_) if known => {
                model_failure = Some(ModalError::Record(format!(
                    "the record is shorter than the road-model fit's {} s segment",
                    cfg.model_segment_s
                )))
            }
            _ => {}
        }
    }
    Ok(Passes {
        passes: out,
        model_failure,
        load_probe,
    })
}

/// The road-model fit as an identification: the fitted car's modes, labelled by its own energy
/// shares (as the reference's are), shapes on the channels, MAC against the reference mode of
/// the same label.
fn model_pass(
    input: &CorrelationInput,
    spectra: &Spectra,
    projection: &Projection,
    exact: &[Mode],
    road: RoadKinematics,
    options: road_model::FitOptions,
) -> Result<(Identification, road_model::LoadProbe), ModalError> {
    let roles = input.roles();
    let fit = road_model::fit(
        spectra,
        &roles,
        &projection.car,
        projection.camera_x_m,
        road,
        options,
    )?;
    let modes = road_model::modes_with_spread(&fit)
        .into_iter()
        .filter_map(|spread| {
            let m = &spread.mode;
            let raw = projection.on_channels(m, &roles)?;
            let big = *raw.iter().max_by(|a, b| a.norm().total_cmp(&b.norm()))?;
            let shape: Vec<Complex<f64>> = raw.iter().map(|v| v / big).collect();
            let reference = exact
                .iter()
                .find(|e| e.label == m.label)
                .and_then(|e| projection.on_channels(e, &roles));
            Some(IdentifiedMode {
                label: Some(m.label),
                frequency_hz: m.frequency_hz,
                frequency_std_hz: spread.frequency_std_hz,
                damping_ratio: m.damping_ratio,
                damping_std: spread.damping_std,
                mac_to_reference: reference.map(|r| mac(&shape, &r)),
                cluster_frequency_spread_hz: 0.0,
                cluster_damping_spread: 0.0,
                poles_in_cluster: 0,
                replicates: spread.replicates,
                frequency_ci95_hz: spread.frequency_half_widths_hz[0],
                frequency_ci999_hz: spread.frequency_half_widths_hz[1],
                shape: components(&input.names, &shape),
                corner_shape: projection
                    .corners_from_rigid_body(&shape, &roles, m.eigenvalue)
                    .map(|s| components(&["FL", "FR", "RL", "RR"].map(String::from), &s)),
                shape_values: shape,
            })
        })
        .collect();
    let pass = Identification {
        method: Method::RoadModel,
        channels: input.names.clone(),
        segments: spectra.windows,
        modes,
        bands: Vec::new(),
        corner_ratios: Some(fit.ratios),
        residual_dispersion: Some(fit.residual_dispersion),
        fitted_delay: fit.delay,
        fitted_road: fit.road,
        converged: Some(fit.converged),
        skipped_orders: Vec::new(),
    };
    Ok((pass, fit.probe))
}

fn plain_plan(rate_hz: f64, cfg: &IdentifyConfig) -> Vec<BandPlan> {
    let top = cfg.criteria.band_hz.1.min(0.45 * rate_hz);
    vec![BandPlan {
        name: "full",
        rate_hz,
        ssi: cfg.ssi,
        band_hz: (cfg.criteria.band_hz.0, top),
    }]
}

/// The two consistent views of a delayed-input record (see [`super::road`]): lags at or beyond
/// the delay (proper modal decays), and lags below it (decays plus their mirror images, so twice
/// the order; the mirrored poles have negative damping and are rejected as inadmissible). The
/// first resolves the slow body modes best, the second the fast wheel-hop modes and bounce.
fn corrected_plan(
    fs: f64,
    l: usize,
    cfg: &IdentifyConfig,
    road: RoadKinematics,
) -> Result<Vec<BandPlan>, ModalError> {
    let tau = road.delay_s();
    if !(tau.is_finite() && tau > 0.0) {
        return Err(ModalError::Params(format!(
            "road delay wheelbase/speed must be positive, got {tau} s"
        )));
    }
    let offset = (tau * fs).ceil() as usize;
    let mut beyond = plain_plan(fs, cfg).remove(0);
    beyond.name = "lags beyond the front-rear delay";
    beyond.ssi.lag_offset = offset;
    let mut plans = vec![beyond];
    let rows = (offset.saturating_sub(1) / 2).min(cfg.ssi.block_rows);
    if rows >= 3 {
        let mut below = plain_plan(fs, cfg).remove(0);
        below.name = "lags below the front-rear delay";
        below.ssi.block_rows = rows;
        below.ssi.max_order = (2 * cfg.ssi.max_order).min(rows * l - l);
        plans.push(below);
    }
    Ok(plans)
}

/// Where several bands found the same mode (frequency within 5 %, MAC ≥ 0.8), keeps the estimate
/// with the smaller jackknife standard error (the cluster spread where the jackknife is missing).
fn keep_best_of_duplicates(modes: Vec<IdentifiedMode>) -> Vec<IdentifiedMode> {
    let score = |m: &IdentifiedMode| {
        let s = if m.frequency_std_hz.is_finite() && m.frequency_std_hz > 0.0 {
            m.frequency_std_hz
        } else {
            m.cluster_frequency_spread_hz + 1e-9
        };
        s / m.frequency_hz
    };
    let mut order: Vec<usize> = (0..modes.len()).collect();
    order.sort_by(|&a, &b| score(&modes[a]).total_cmp(&score(&modes[b])));
    let mut kept: Vec<IdentifiedMode> = Vec::new();
    for i in order {
        let m = &modes[i];
        let duplicate = kept.iter().any(|k| {
            (k.frequency_hz - m.frequency_hz).abs() <= 0.05 * m.frequency_hz
                && mac(&k.shape_values, &m.shape_values) >= 0.8
        });
        if !duplicate {
            kept.push(m.clone());
        }
    }
    kept
}

/// One band's stabilisation diagram, its clusters and the orders skipped on the way.
struct BandClusters {
    diagram: Vec<DiagramPoint>,
    clusters: Vec<PoleCluster>,
    skipped_orders: Vec<usize>,
}

fn clusters_of(
    corr: &Correlations,
    plan: &BandPlan,
    cfg: &IdentifyConfig,
) -> Result<BandClusters, ModalError> {
    let result = identify_poles(corr, plan.rate_hz, &plan.ssi)?;
    let criteria = StabilityCriteria {
        band_hz: plan.band_hz,
        ..cfg.criteria
    };
    let (diagram, stable) = stabilise(&result, &criteria);
    let clusters = cluster(&stable, result.orders.len(), &cfg.cluster);
    Ok(BandClusters {
        diagram,
        clusters,
        skipped_orders: result.skipped_orders,
    })
}

fn run_pass(
    input: &CorrelationInput,
    projection: &Projection,
    exact: &[Mode],
    cfg: &IdentifyConfig,
    method: Method,
    plans: Vec<BandPlan>,
) -> Result<Identification, ModalError> {
    let roles: Vec<ChannelRole> = input.roles();
    let mut modes = Vec::new();
    let mut bands = Vec::new();
    let mut skipped_orders = BTreeSet::new();
    for plan in plans {
        let BandClusters {
            diagram,
            clusters,
            skipped_orders: skipped,
        } = clusters_of(&input.corr.total(), &plan, cfg)?;
        skipped_orders.extend(skipped);
        let spread = jackknife(&input.corr, &plan, cfg, &clusters, &mut skipped_orders)?;
        for (c, (f_std, z_std, replicates)) in clusters.iter().zip(spread) {
            modes.push(IdentifiedMode {
                label: None,
                frequency_hz: c.frequency_hz,
                frequency_std_hz: f_std,
                damping_ratio: c.damping_ratio,
                damping_std: z_std,
                mac_to_reference: None,
                cluster_frequency_spread_hz: c.frequency_spread_hz,
                cluster_damping_spread: c.damping_spread,
                poles_in_cluster: c.poles.len(),
                replicates,
                frequency_ci95_hz: t95(replicates) * f_std,
                frequency_ci999_hz: student_t(replicates, LEVELS[1]) * f_std,
                shape: components(&input.names, &c.shape),
                corner_shape: projection
                    .corners_from_rigid_body(&c.shape, &roles, c.lambda())
                    .map(|s| components(&["FL", "FR", "RL", "RR"].map(String::from), &s)),
                shape_values: c.shape.clone(),
            });
        }
        bands.push(Band {
            name: plan.name,
            rate_hz: plan.rate_hz,
            block_rows: plan.ssi.block_rows,
            lag_offset: plan.ssi.lag_offset,
            band_hz: plan.band_hz,
            diagram,
        });
    }
    if method == Method::RoadCorrected {
        modes = keep_best_of_duplicates(modes);
    }
    modes.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
    if let Some(projected) = exact
        .iter()
        .map(|m| projection.on_channels(m, &roles))
        .collect::<Option<Vec<_>>>()
    {
        let identified: Vec<(f64, Vec<Complex<f64>>)> = modes
            .iter()
            .map(|m| (m.frequency_hz, m.shape_values.clone()))
            .collect();
        for (m, l) in modes.iter_mut().zip(assign(&identified, exact, &projected)) {
            if let Some((label, value)) = l {
                m.label = Some(label);
                m.mac_to_reference = Some(value);
            }
        }
    }
    Ok(Identification {
        method,
        channels: input.names.clone(),
        segments: input.corr.segments,
        modes,
        bands,
        corner_ratios: None,
        residual_dispersion: None,
        fitted_delay: None,
        fitted_road: None,
        converged: None,
        skipped_orders: skipped_orders.into_iter().collect(),
    })
}

/// Jackknife standard errors of each cluster's frequency and damping: leave one group of
/// segments out (segment k belongs to group k mod G), identify again, match the mode (frequency within 5 %, MAC ≥ 0.8), and scale the
/// scatter of the replicates by (G − 1)/G. Groups where the mode is not found are skipped.
fn jackknife(
    corr: &SegmentedCorrelations,
    plan: &BandPlan,
    cfg: &IdentifyConfig,
    clusters: &[PoleCluster],
    skipped_orders: &mut BTreeSet<usize>,
) -> Result<Vec<(f64, f64, usize)>, ModalError> {
    let groups = corr.filled_groups();
    if cfg.jackknife_groups < 3 || groups < 3 {
        return Ok(vec![(0.0, 0.0, 0); clusters.len()]);
    }
    let mut replicates: Vec<Vec<(f64, f64)>> = vec![Vec::new(); clusters.len()];
    for g in 0..groups {
        let band = clusters_of(&corr.without(Some(g)), plan, cfg)?;
        skipped_orders.extend(band.skipped_orders);
        let found = band.clusters;
        for (c, reps) in clusters.iter().zip(replicates.iter_mut()) {
            let best = found
                .iter()
                .filter(|f| {
                    (f.frequency_hz - c.frequency_hz).abs() <= 0.05 * c.frequency_hz
                        && mac(&f.shape, &c.shape) >= 0.8
                })
                .min_by(|a, b| {
                    (a.frequency_hz - c.frequency_hz)
                        .abs()
                        .total_cmp(&(b.frequency_hz - c.frequency_hz).abs())
                });
            if let Some(f) = best {
                reps.push((f.frequency_hz, f.damping_ratio));
            }
        }
    }
    Ok(replicates
        .iter()
        .map(|reps| {
            let g = reps.len() as f64;
            if reps.len() < 3 {
                return (f64::NAN, f64::NAN, reps.len());
            }
            let mean = |k: fn(&(f64, f64)) -> f64| reps.iter().map(k).sum::<f64>() / g;
            let (mf, mz) = (mean(|r| r.0), mean(|r| r.1));
            let var = |k: fn(&(f64, f64)) -> f64, m: f64| {
                (g - 1.0) / g * reps.iter().map(|r| (k(r) - m).powi(2)).sum::<f64>()
            };
            (var(|r| r.0, mf).sqrt(), var(|r| r.1, mz).sqrt(), reps.len())
        })
        .collect())
}

/// The two interval levels the identification reports: 95 % (what it prints) and 99.9 % (what
/// "no seed outside its own interval" is checked against).
pub const LEVELS: [f64; 2] = [0.95, 0.999];

/// Two-sided `level` quantile of Student's t for a jackknife over `replicates` (replicates − 1
/// degrees of freedom); NaN below two replicates. Few replicates have heavy tails: with four,
/// 3.18 at 95 % but 12.9 at 99.9 % (the normal's 1.96 and 3.29).
pub fn student_t(replicates: usize, level: f64) -> f64 {
    if replicates < 2 {
        return f64::NAN;
    }
    StudentsT::new(0.0, 1.0, (replicates - 1) as f64)
        .map_or(f64::NAN, |t| t.inverse_cdf(0.5 + level / 2.0))
}

/// Two-sided `level` quantile of the normal distribution (1.96 at 95 %).
pub fn normal_quantile(level: f64) -> f64 {
    Normal::standard().inverse_cdf(0.5 + level / 2.0)
}

/// [`student_t`] at 95 %.
pub fn t95(replicates: usize) -> f64 {
    student_t(replicates, LEVELS[0])
}

fn components(names: &[String], shape: &[Complex<f64>]) -> Vec<ShapeComponent> {
    names
        .iter()
        .zip(shape)
        .map(|(n, c)| ShapeComponent {
            channel: n.clone(),
            re: c.re,
            im: c.im,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The quantiles the intervals are built with: Student's t's tail grows with the level far
    /// faster than the normal's for a jackknife of few replicates, so a 99.9 % interval is not
    /// the 95 % one × 3.29/1.96 (published t tables: 3.182 and 12.924 for 3 degrees of freedom,
    /// 2.201 and 4.437 for 11).
    #[test]
    fn intervals_take_each_level_from_its_own_quantile() {
        assert!((student_t(4, 0.95) - 3.182).abs() < 1e-3);
        assert!((student_t(4, 0.999) - 12.924).abs() < 1e-3);
        assert!((student_t(12, 0.95) - 2.201).abs() < 1e-3);
        assert!((student_t(12, 0.999) - 4.437).abs() < 1e-3);
        assert!((normal_quantile(0.95) - 1.960).abs() < 1e-3);
        assert!((normal_quantile(0.999) - 3.291).abs() < 1e-3);
        assert!(student_t(1, 0.95).is_nan());
    }
}
