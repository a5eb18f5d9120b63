//! The identification pipeline: record → segments → averaged correlations → SSI over model
//! orders → stabilisation → clustering → labels, with jackknife uncertainty over segments; run
//! plain (classic covariance SSI) and, when the road kinematics are known, road-corrected.

use bumpstop_models::channels::{ChannelRecord, ChannelRole};
use bumpstop_models::{Mode, ModeLabel};
use nalgebra::Complex;
use serde::Serialize;

use super::ModalError;
use super::cluster::{ClusterRule, PoleCluster, cluster};
use super::correlation::Correlations;
use super::labels::{Projection, assign};
use super::road::RoadKinematics;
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
    /// Known speed and wheelbase: enables the road-corrected pass.
    pub road: Option<RoadKinematics>,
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
        }
    }
}

/// How a result was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Plain,
    RoadCorrected,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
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
    /// Jackknife standard error over segment groups (0 when not computed).
    pub frequency_std_hz: f64,
    pub damping_ratio: f64,
    pub damping_std: f64,
    pub mac_to_reference: Option<f64>,
    /// Scatter of the cluster's poles over model orders.
    pub cluster_frequency_spread_hz: f64,
    pub cluster_damping_spread: f64,
    pub poles_in_cluster: usize,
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
    pub segments: usize,
    pub modes: Vec<IdentifiedMode>,
    pub bands: Vec<Band>,
}

/// A band to run: data pre-filtered and resampled, SSI settings, band of interest.
struct BandPlan {
    name: &'static str,
    data: Vec<Vec<f64>>,
    rate_hz: f64,
    ssi: SsiParams,
    band_hz: (f64, f64),
}

/// Checks a record: enough samples, finite, not constant, equal lengths.
pub fn check_record(record: &ChannelRecord, cfg: &IdentifyConfig) -> Result<(), ModalError> {
    if record.names.is_empty() {
        return Err(ModalError::Record("no channels".into()));
    }
    let n = record.data[0].len();
    for (name, d) in record.names.iter().zip(&record.data) {
        let err = |m: String| ModalError::Channel {
            channel: name.clone(),
            message: m,
        };
        if d.len() != n {
            return Err(err(format!(
                "has {} samples, expected {n} like `{}`",
                d.len(),
                record.names[0]
            )));
        }
        if let Some(k) = d.iter().position(|v| !v.is_finite()) {
            return Err(err(format!(
                "sample {k} is {}, expected a finite number",
                d[k]
            )));
        }
        let (lo, hi) = d
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        if hi - lo <= f64::EPSILON * hi.abs().max(lo.abs()).max(1e-300) {
            return Err(err("is constant, expected a varying signal".into()));
        }
    }
    let segment = (cfg.segment_s * record.rate_hz).round() as usize;
    let needed = 2 * cfg.ssi.block_rows + 1;
    if segment <= needed || n < segment {
        return Err(ModalError::Record(format!(
            "{n} samples at {} Hz: {} block rows need segments of more than {needed} samples and at least one whole {} s segment",
            record.rate_hz, cfg.ssi.block_rows, cfg.segment_s
        )));
    }
    Ok(())
}

/// Runs the plain pass and, if `cfg.road` is set, the road-corrected one.
pub fn identify(
    record: &ChannelRecord,
    projection: &Projection,
    exact: &[Mode],
    cfg: &IdentifyConfig,
) -> Result<Vec<Identification>, ModalError> {
    check_record(record, cfg)?;
    let mut out = vec![run_pass(
        record,
        projection,
        exact,
        cfg,
        Method::Plain,
        plain_plan(record, cfg),
    )?];
    if let Some(road) = cfg.road {
        out.push(run_pass(
            record,
            projection,
            exact,
            cfg,
            Method::RoadCorrected,
            corrected_plan(record, cfg, road)?,
        )?);
    }
    Ok(out)
}

fn plain_plan(record: &ChannelRecord, cfg: &IdentifyConfig) -> Vec<BandPlan> {
    let top = cfg.criteria.band_hz.1.min(0.45 * record.rate_hz);
    vec![BandPlan {
        name: "full",
        data: record.data.clone(),
        rate_hz: record.rate_hz,
        ssi: cfg.ssi,
        band_hz: (cfg.criteria.band_hz.0, top),
    }]
}

/// The two consistent views of a delayed-input record (see [`super::road`]): lags at or beyond
/// the delay (proper modal decays), and lags below it (decays plus their mirror images, so twice
/// the order; the mirrored poles have negative damping and are rejected as inadmissible). The
/// first resolves the slow body modes best, the second the fast wheel-hop modes and bounce.
fn corrected_plan(
    record: &ChannelRecord,
    cfg: &IdentifyConfig,
    road: RoadKinematics,
) -> Result<Vec<BandPlan>, ModalError> {
    let fs = record.rate_hz;
    let tau = road.delay_s();
    if !(tau.is_finite() && tau > 0.0) {
        return Err(ModalError::Params(format!(
            "road delay wheelbase/speed must be positive, got {tau} s"
        )));
    }
    let offset = (tau * fs).ceil() as usize;
    let mut beyond = plain_plan(record, cfg).remove(0);
    beyond.name = "lags beyond the front-rear delay";
    beyond.ssi.lag_offset = offset;
    let mut plans = vec![beyond];
    let l = record.data.len();
    let rows = (offset.saturating_sub(1) / 2).min(cfg.ssi.block_rows);
    if rows >= 3 {
        let mut below = plain_plan(record, cfg).remove(0);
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

/// Correlations per segment of a band's data.
fn segment_correlations(
    data: &[Vec<f64>],
    rate_hz: f64,
    segment_s: f64,
    max_lag: usize,
) -> Vec<Correlations> {
    let n = data[0].len();
    let seg = ((segment_s * rate_hz).round() as usize).max(max_lag + 2);
    (0..n / seg)
        .map(|k| Correlations::of_segment(data, k * seg..(k + 1) * seg, max_lag))
        .collect()
}

fn clusters_of(
    corr: &Correlations,
    plan: &BandPlan,
    cfg: &IdentifyConfig,
) -> Result<(Vec<DiagramPoint>, Vec<PoleCluster>), ModalError> {
    let result = identify_poles(corr, plan.rate_hz, &plan.ssi)?;
    let criteria = StabilityCriteria {
        band_hz: plan.band_hz,
        ..cfg.criteria
    };
    let (diagram, stable) = stabilise(&result, &criteria);
    let clusters = cluster(&stable, result.orders.len(), &cfg.cluster);
    Ok((diagram, clusters))
}

fn run_pass(
    record: &ChannelRecord,
    projection: &Projection,
    exact: &[Mode],
    cfg: &IdentifyConfig,
    method: Method,
    plans: Vec<BandPlan>,
) -> Result<Identification, ModalError> {
    let roles: Vec<ChannelRole> = record.roles();
    let mut modes = Vec::new();
    let mut bands = Vec::new();
    let mut segments = 0;
    for plan in plans {
        let max_lag = plan.ssi.lag_offset + 2 * plan.ssi.block_rows;
        let parts = segment_correlations(&plan.data, plan.rate_hz, cfg.segment_s, max_lag);
        segments = parts.len();
        let mut all = Correlations::zero(plan.data.len(), max_lag);
        parts.iter().for_each(|p| all.add(p));
        let (diagram, clusters) = clusters_of(&all, &plan, cfg)?;
        let spread = jackknife(&parts, &plan, cfg, &clusters)?;
        for (c, (f_std, z_std)) in clusters.iter().zip(spread) {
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
                shape: components(&record.names, &c.shape),
                corner_shape: projection
                    .corners_from_rigid_body(&c.shape, &roles)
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
        channels: record.names.clone(),
        segments,
        modes,
        bands,
    })
}

/// Jackknife standard errors of each cluster's frequency and damping: leave one group of
/// segments out, identify again, match the mode (frequency within 5 %, MAC ≥ 0.8), and scale the
/// scatter of the replicates by (G − 1)/G. Groups where the mode is not found are skipped.
fn jackknife(
    parts: &[Correlations],
    plan: &BandPlan,
    cfg: &IdentifyConfig,
    clusters: &[PoleCluster],
) -> Result<Vec<(f64, f64)>, ModalError> {
    let groups = cfg.jackknife_groups.min(parts.len());
    if groups < 3 {
        return Ok(vec![(0.0, 0.0); clusters.len()]);
    }
    let per = parts.len() / groups;
    let mut replicates: Vec<Vec<(f64, f64)>> = vec![Vec::new(); clusters.len()];
    for g in 0..groups {
        let mut corr = Correlations::zero(parts[0].channels, parts[0].max_lag);
        for (k, p) in parts.iter().enumerate() {
            if k / per != g || k >= groups * per {
                corr.add(p);
            }
        }
        let (_, found) = clusters_of(&corr, plan, cfg)?;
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
                return (f64::NAN, f64::NAN);
            }
            let mean = |k: fn(&(f64, f64)) -> f64| reps.iter().map(k).sum::<f64>() / g;
            let (mf, mz) = (mean(|r| r.0), mean(|r| r.1));
            let var = |k: fn(&(f64, f64)) -> f64, m: f64| {
                (g - 1.0) / g * reps.iter().map(|r| (k(r) - m).powi(2)).sum::<f64>()
            };
            (var(|r| r.0, mf).sqrt(), var(|r| r.1, mz).sqrt())
        })
        .collect())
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
