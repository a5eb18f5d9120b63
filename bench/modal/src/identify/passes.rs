//! The identification's passes, plain and road-corrected, band by band, with the jackknife
//! over segment groups.

use super::*;

/// A band to run on the record's correlations: SSI settings, band of interest.
pub(super) struct BandPlan {
    pub(super) name: &'static str,
    pub(super) rate_hz: f64,
    pub(super) ssi: SsiParams,
    pub(super) band_hz: (f64, f64),
}

/// Runs the plain pass and, if `cfg.road` is set, the road-corrected one.
///
/// ```
/// use bumpstop_modal::identify::{IdentifyConfig, Method, identify};
/// use bumpstop_modal::labels::Projection;
/// use bumpstop_modal::road::RoadKinematics;
/// use bumpstop_models::channels::CORNER_ACCELERATIONS;
/// use bumpstop_models::{ModeLabel, Scenario, linear_run::linear_road_record};
///
/// // The reference car's corner accelerations over a class-B road, 120 s at 20 km/h.
/// let s = Scenario::from_toml(
///     "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nclass = \"B\"\nseed = 1\n",
///     "doc",
/// )
/// .unwrap();
/// let record = linear_road_record(&s, 100.0, None).unwrap();
/// let record = record.select(&CORNER_ACCELERATIONS).unwrap();
/// let car = s.reference();
/// let projection = Projection { car: car.clone(), camera_x_m: s.camera.mount(&s.vehicle).x_m };
/// let exact = car.modes();
/// // With the speed known, the road-model pass runs beside plain ACS-SSI.
/// let road = RoadKinematics { speed_mps: s.speed_mps, wheelbase_m: s.vehicle.wheelbase_m };
/// let cfg = IdentifyConfig { road: Some(road), ..IdentifyConfig::default() };
/// let passes = identify(&record, &projection, &exact, &cfg).unwrap();
/// assert_eq!(passes[0].method, Method::Plain);
/// let fitted = passes.iter().find(|p| p.method == Method::RoadModel).unwrap();
/// for label in [ModeLabel::Bounce, ModeLabel::Pitch, ModeLabel::Roll] {
///     let truth = exact.iter().find(|m| m.label == label).unwrap().frequency_hz;
///     let found = fitted.modes.iter().find(|m| m.label == Some(label)).unwrap();
///     assert!((found.frequency_hz / truth - 1.0).abs() < 0.02, "{label:?}");
/// }
/// ```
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
    /// The passes that ran, in order: plain; with a known road, road-corrected and road-model
    /// (where its fit succeeds).
    pub passes: Vec<Identification>,
    /// Why the road-model fit gave no pass, where it was tried and failed (none where it was not
    /// tried: no known road, or a channel of no known meaning).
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

pub(super) fn plain_plan(rate_hz: f64, cfg: &IdentifyConfig) -> Vec<BandPlan> {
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
pub(super) fn corrected_plan(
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
