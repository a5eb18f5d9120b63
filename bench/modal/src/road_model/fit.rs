//! Setting up the fit from spectra and running it: starts, the delay and road-shape grids, the
//! jackknife replicates.

use super::*;

/// The problem the fit solves on `spectra` and the measured spectra in its scaled channels.
pub(super) fn setup<'a>(
    spectra: &'a Spectra,
    roles: &[ChannelRole],
    nominal: &'a FullCar,
    camera_x_m: f64,
    road: RoadKinematics,
    options: FitOptions,
) -> Result<(Problem<'a>, Vec<C>), ModalError> {
    let l = roles.len();
    if spectra.windows == 0 || spectra.channels != l {
        return Err(ModalError::Record(
            "no whole spectral window for the road-model fit".into(),
        ));
    }
    let measured_raw = spectra.estimate(None);
    let bins = spectra.frequencies_hz.len();
    let scale: Vec<f64> = (0..l)
        .map(|a| {
            let mean = (0..bins)
                .map(|k| measured_raw[(k * l + a) * l + a].re)
                .sum::<f64>()
                / bins as f64;
            1.0 / mean.max(1e-300).sqrt()
        })
        .collect();
    let measured = scaled(&measured_raw, &scale);
    let rows = rows(roles, nominal, camera_x_m)?;
    let problem = Problem {
        nominal,
        coupled: coupled_pairs(&rows, options),
        rows,
        scale: scale.clone(),
        estimate: spectra,
        model_frequencies_hz: spectra.model_frequencies_hz(),
        tau_s: road.delay_s(),
        options,
        road_corner: 2.0
            * std::f64::consts::PI
            * bumpstop_models::road::BAND_CYCLES_PER_M.0
            * road.speed_mps,
        carried: SMatrix::zeros(),
        held_corners: [false; 12],
        load_lever_range_m: None,
    };
    Ok((problem, measured))
}

/// The fit's problem for `spectra`, the measured spectra scaled as the model is ([`setup`]),
/// and the first guess.
pub(super) fn prepare<'a>(
    spectra: &'a Spectra,
    roles: &[ChannelRole],
    nominal: &'a FullCar,
    camera_x_m: f64,
    road: RoadKinematics,
    options: FitOptions,
) -> Result<(Problem<'a>, Vec<C>, Vec<f64>), ModalError> {
    let (problem, measured) = setup(spectra, roles, nominal, camera_x_m, road, options)?;
    let (l, bins) = (roles.len(), spectra.frequencies_hz.len());
    // First guess: the nominal car, the input level matching the measured power.
    let mut start = vec![0.0; problem.parameters()];
    start[13] = (2.0 * std::f64::consts::PI * START_CORNER_HZ).ln();
    start[14..14 + l]
        .iter_mut()
        .for_each(|v| *v = START_NOISE.ln());
    let red = problem.red_index();
    start[red..red + RED_SLOPES.len() * problem.red_channels().len()]
        .iter_mut()
        .for_each(|v| *v = START_RED_NOISE.ln());
    if let Some(i) = problem.delay_index() {
        start[i] = problem.tau_s.ln();
    }
    let model = problem.spectra(&start);
    let trace = |s: &[C]| {
        (0..bins)
            .map(|k| (0..l).map(|a| s[(k * l + a) * l + a].re).sum::<f64>())
            .sum::<f64>()
    };
    start[12] = (trace(&measured) / trace(&model).max(1e-300)).ln();
    if let Some(i) = problem
        .shape_index()
        .filter(|_| problem.shape_form() == RoadShape::TwoSlope)
    {
        // A break of no size has no gradient in its frequency: start from the best of a grid
        // of changes (within 0.6 of their range) and frequencies, the level matched to each.
        let (changes, breaks) = BREAK_GRID;
        let (d, b) = (ROAD_BREAK_CHANGE_RANGE, problem.break_range());
        let candidates = (0..changes).flat_map(|j| {
            (0..breaks).map(move |k| {
                (
                    0.6 * (d.0 + (d.1 - d.0) * j as f64 / (changes - 1) as f64),
                    b.0 + (b.1 - b.0) * (k as f64 + 0.5) / breaks as f64,
                )
            })
        });
        let mut best = (f64::INFINITY, start.clone());
        for (change, at) in candidates {
            let mut q = start.clone();
            q[i + 1] = change;
            q[i + 2] = at;
            q[12] += (trace(&measured) / trace(&problem.spectra(&q)).max(1e-300)).ln();
            let v = evaluate(&problem, &measured, &q).map_or(f64::INFINITY, |e| e.value);
            if v < best.0 {
                best = (v, q);
            }
        }
        start = best.1;
    }
    if let Some(i) = problem.delay_index() {
        // The likelihood is not convex in the delay (started a few per cent off, a fit can
        // lock onto a wrong car): start from the best of a grid over the range.
        let (low, high) = problem.delay_range();
        let value = |v: f64| {
            let mut q = start.clone();
            q[i] = v;
            evaluate(&problem, &measured, &q).map_or(f64::INFINITY, |e| e.value)
        };
        start[i] = (0..=DELAY_GRID)
            .map(|k| low + (high - low) * k as f64 / DELAY_GRID as f64)
            .map(|v| (v, value(v)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or(start[i], |(v, _)| v);
    }
    Ok((problem, measured, start))
}

/// Fits the model to `spectra`; jackknife replicates leave out one group of windows each.
///
/// ```
/// use bumpstop_modal::identify::{IdentifyConfig, correlations_of};
/// use bumpstop_modal::road::RoadKinematics;
/// use bumpstop_modal::road_model::fit;
/// use bumpstop_models::channels::CORNER_ACCELERATIONS;
/// use bumpstop_models::{Scenario, linear_run::linear_road_record};
///
/// // The healthy reference car over a class-B road: every corner ratio near 1.
/// let s = Scenario::from_toml(
///     "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nclass = \"B\"\nseed = 2\n",
///     "doc",
/// )
/// .unwrap();
/// let record = linear_road_record(&s, 100.0, None).unwrap();
/// let record = record.select(&CORNER_ACCELERATIONS).unwrap();
/// let road = RoadKinematics { speed_mps: s.speed_mps, wheelbase_m: s.vehicle.wheelbase_m };
/// let cfg = IdentifyConfig { road: Some(road), ..IdentifyConfig::default() };
/// let input = correlations_of(&record, &cfg).unwrap();
/// let camera_x_m = s.camera.mount(&s.vehicle).x_m;
/// let spectra = input.spectra.as_ref().unwrap();
/// let fitted = fit(spectra, &input.roles(), &s.reference(), camera_x_m, road, cfg.fit_options())
///     .unwrap();
/// for ratio in fitted.ratios.spring.iter().chain(&fitted.ratios.damper) {
///     assert!((ratio - 1.0).abs() < 0.05, "{ratio}");
/// }
/// ```
pub fn fit(
    spectra: &Spectra,
    roles: &[ChannelRole],
    nominal: &FullCar,
    camera_x_m: f64,
    road: RoadKinematics,
    options: FitOptions,
) -> Result<RoadModelFit, ModalError> {
    let (mut problem, measured, start) =
        prepare(spectra, roles, nominal, camera_x_m, road, options)?;
    let (mut fitted, mut information) =
        fit_from(&problem, &measured, &start, roles, camera_x_m, road)?;
    // Parameters the record does not determine, held at nominal and the rest refitted: left
    // free, they wander and take the others with them
    // (docs/results/2026-12-24-channel-sets.md).
    for _ in 0..HOLD_ROUNDS {
        let more = undetermined(&problem, &fitted.ratios, information.as_ref());
        if more.is_empty() {
            break;
        }
        more.iter().for_each(|&i| problem.held_corners[i] = true);
        let mut restart = fitted.probe.fitted.clone();
        more.iter().for_each(|&i| restart[i] = 0.0);
        (fitted, information) = fit_from(&problem, &measured, &restart, roles, camera_x_m, road)?;
    }
    underdamped(fitted)
}

/// The corner parameters of `ratios` (the fit of `problem`, unit Fisher information
/// `information`) to hold next because the record does not determine them, none where every
/// 95 % half-width is within [`UNDETERMINED_HALF_WIDTH`]. Held one at a time, the widest
/// first, by the information's half-widths conditional on those already held: a parameter that
/// only wandered with another is determined once that one is held. Where the information finds
/// none (the jackknife's spread is what is wide), the widest by its reported interval.
fn undetermined(
    problem: &Problem,
    ratios: &CornerRatios,
    information: Option<&DMatrix<f64>>,
) -> Vec<usize> {
    let reported: Vec<f64> = [ratios.spring_ci95, ratios.damper_ci95, ratios.tire_ci95]
        .into_iter()
        .flatten()
        .map(|[lo, hi]| 0.5 * (hi / lo).ln())
        .collect();
    let wide = |half: &[f64], held: &[bool; 12]| {
        (0..12)
            .filter(|&i| !held[i] && half[i].is_finite() && half[i] > UNDETERMINED_HALF_WIDTH)
            .max_by(|&a, &b| half[a].total_cmp(&half[b]))
    };
    let mut held = problem.held_corners;
    let Some(widest) = wide(&reported, &held) else {
        return Vec::new();
    };
    let z = normal_quantile(LEVELS[0]);
    let conditional = |held: &[bool; 12]| -> Option<Vec<f64>> {
        let mut f = information?.clone();
        for i in (0..12).filter(|&i| held[i]) {
            f.row_mut(i).fill(0.0);
            f.column_mut(i).fill(0.0);
        }
        let c = covariance_of(f, problem.estimate)?;
        Some((0..12).map(|i| z * c[(i, i)].max(0.0).sqrt()).collect())
    };
    let mut out = Vec::new();
    while let Some(i) = conditional(&held).and_then(|half| wide(&half, &held)) {
        held[i] = true;
        out.push(i);
    }
    if out.is_empty() {
        out.push(widest);
    }
    out
}

/// Scoring of `problem` from `start`: the fit it ends at (its car not checked for
/// over-damped modes, [`underdamped`]) and the unit Fisher information there.
pub(super) fn fit_from(
    problem: &Problem,
    measured: &[C],
    start: &[f64],
    roles: &[ChannelRole],
    camera_x_m: f64,
    road: RoadKinematics,
) -> Result<(RoadModelFit, Option<DMatrix<f64>>), ModalError> {
    let spectra = problem.estimate;
    let Scored {
        parameters: p,
        iterations,
        information,
        evaluation,
        converged,
    } = scoring(problem, measured, start, MAX_ITERATIONS);
    if !p.iter().all(|v| v.is_finite()) {
        return Err(ModalError::Numerical("the road-model fit diverged".into()));
    }
    check_signal(problem, &p)?;
    let car = problem.car(&p);
    // An over-damped car (a tire the record does not see wandered off) is refused once the
    // parameters it does not determine are held ([`fit`]).
    let modes = car.try_modes().unwrap_or_default();
    // The parameters' covariance the Welch estimate's information allows: the pseudo-inverse of
    // its Fisher information (see `model_spread`).
    let covariance = information
        .clone()
        .and_then(|fisher| covariance_of(fisher, spectra));
    let model_spread = covariance
        .as_ref()
        .map(|c| model_spread(problem, &p, &modes, c))
        .unwrap_or_default();
    let mass_response = evaluation
        .as_ref()
        .zip(covariance.as_ref())
        .map(|(e, c)| mass_response(problem, &p, e, c, spectra.information_per_bin()));
    let residual_dispersion =
        evaluation.map_or(f64::NAN, |e| dispersion(&e, problem.channels(), spectra));
    let delay = fitted_delay(problem, &p, covariance.as_ref(), road);
    let replicates = jackknife_replicates(problem, &p);
    let ratios = corner_ratios(problem, &p, &replicates, covariance.as_ref(), mass_response);
    let fit = RoadModelFit {
        car,
        ratios,
        iterations,
        converged,
        replicates,
        variance_factor: spectra.jackknife_variance_factor(),
        model_spread,
        residual_dispersion,
        road: problem.fitted_road(&p, delay.map_or(road.speed_mps, |d| d.speed_mps)),
        delay,
        load: problem.fitted_load(&p, covariance.as_ref()),
        probe: LoadProbe {
            spectra: spectra.clone(),
            roles: roles.to_vec(),
            nominal: problem.nominal.clone(),
            camera_x_m,
            road,
            options: problem.options,
            // The probe's problem carries the fitted load as a fixed one.
            carried: problem.load_mass(&p),
            fitted: p[..problem.load_index()].to_vec(),
            held: problem.held_corners,
        },
    };
    Ok((fit, information))
}

/// That the fitted parameters `p` explain some channel's power at the body modes by the car: a
/// record whose every channel is mostly noise there carries no car the fit could find (its
/// corner parameters would be whatever the start was).
fn check_signal(problem: &Problem, p: &[f64]) -> Result<(), ModalError> {
    let shares = problem.signal_shares(p, BODY_BAND_HZ);
    let best = shares.iter().copied().fold(0.0, f64::max);
    if best < MIN_SIGNAL_SHARE {
        return Err(ModalError::Numerical(format!(
            "the fitted noise explains these spectra: at the body modes ({}–{} Hz) at most {:.0} % \
             of any channel's power is the car's (expected at least {:.0} %) — no car in this \
             record; check the speed, the vehicle preset and the channels",
            BODY_BAND_HZ.0,
            BODY_BAND_HZ.1,
            best * 100.0,
            MIN_SIGNAL_SHARE * 100.0
        )));
    }
    Ok(())
}

/// `fit`, or an error naming its corner ratios where one mode of its car is over-damped: then
/// the model does not explain the spectra.
pub(super) fn underdamped(fit: RoadModelFit) -> Result<RoadModelFit, ModalError> {
    if fit.car.try_modes().is_some() {
        return Ok(fit);
    }
    let p = fit.ratios.log_ratios();
    let ratios = |offset: usize| {
        (0..4)
            .map(|i| format!("{:.2}", p[offset + i].exp()))
            .collect::<Vec<_>>()
            .join(" ")
    };
    Err(ModalError::Numerical(format!(
        "the road-model fit reached a car with an over-damped mode (spring {}, damper {}, \
             tire {} of nominal, FL FR RL RR): the model does not explain these spectra — check \
             the speed, the vehicle preset and the channels",
        ratios(0),
        ratios(4),
        ratios(8)
    )))
}

/// The rear wheels' delay at `p` where the problem fits it, with the speed it implies on
/// `road`'s wheelbase; standard errors from the information's `covariance`, as for the modes.
fn fitted_delay(
    problem: &Problem,
    p: &[f64],
    covariance: Option<&DMatrix<f64>>,
    road: RoadKinematics,
) -> Option<FittedDelay> {
    problem.delay_index().map(|i| {
        let delay_s = p[i].exp();
        // The delay is fitted as its logarithm.
        let std_s = covariance.map_or(f64::NAN, |c| delay_s * c[(i, i)].max(0.0).sqrt());
        FittedDelay {
            given_s: problem.tau_s,
            delay_s,
            std_s,
            speed_mps: road.wheelbase_m / delay_s,
            speed_std_mps: road.wheelbase_m / delay_s * std_s / delay_s,
            at_limit: edge(problem.delay_range(), p[i]) != 0.0,
            // The speeds' ratio is the delays' inverse one.
            speed_disagrees: (problem.tau_s / delay_s - 1.0).abs() > SPEED_DISAGREEMENT,
        }
    })
}

/// The jackknife replicates of the fitted car: per group of windows, the car scoring from `p`
/// reaches on the estimate without that group (none with fewer than three groups).
fn jackknife_replicates(problem: &Problem, p: &[f64]) -> Vec<FullCar> {
    let spectra = problem.estimate;
    let groups = spectra.filled_groups();
    if groups >= 3 {
        (0..groups)
            .map(|g| {
                let m = scaled(&spectra.estimate(Some(g)), &problem.scale);
                problem.car(&scoring(problem, &m, p, REPLICATE_ITERATIONS).parameters)
            })
            .collect()
    } else {
        Vec::new()
    }
}

/// The corner parameters at `p` as ratios to nominal, with their confidence intervals at
/// [`LEVELS`] (from the jackknife `replicates` and the information's `covariance`), the corners
/// at a limit of their range and the mass response.
fn corner_ratios(
    problem: &Problem,
    p: &[f64],
    replicates: &[FullCar],
    covariance: Option<&DMatrix<f64>>,
    mass_response: Option<[[f64; 6]; 12]>,
) -> CornerRatios {
    let spectra = problem.estimate;
    let ratio = |offset: usize| std::array::from_fn(|i| p[offset + i].exp());
    let [half, half_999] = LEVELS.map(|level| {
        log_ratio_half_widths(
            &problem.held_corners,
            problem.nominal,
            p,
            replicates,
            spectra.jackknife_variance_factor(),
            covariance,
            level,
        )
    });
    let interval = |offset: usize, half: &[f64; 12]| {
        std::array::from_fn(|i| {
            let (v, h) = (p[offset + i], half[offset + i]);
            [(v - h).exp(), (v + h).exp()]
        })
    };
    CornerRatios {
        undetermined: (0..12)
            .filter(|&i| problem.held_corners[i])
            .map(corner_parameter_name)
            .collect(),
        spring: ratio(0),
        damper: ratio(4),
        tire: ratio(8),
        at_limit: corners_at_limit(problem, p),
        spring_ci95: interval(0, &half),
        damper_ci95: interval(4, &half),
        tire_ci95: interval(8, &half),
        spring_ci999: interval(0, &half_999),
        damper_ci999: interval(4, &half_999),
        tire_ci999: interval(8, &half_999),
        log_covariance: log_ratio_covariance(&half, covariance),
        mass_response,
    }
}

/// The corner parameters at `p` that sit on a limit of their range, as "spring FL" and so on.
fn corners_at_limit(problem: &Problem, p: &[f64]) -> Vec<String> {
    let ranges = problem.ranges();
    (0..12)
        .filter(|&i| edge(ranges[i], p[i]) != 0.0)
        .map(corner_parameter_name)
        .collect()
}
