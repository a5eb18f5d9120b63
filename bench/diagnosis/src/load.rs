//! A load, not a fault: a point load on the body tested through the fit's mass response, a load
//! fitted on the baseline's car where the parts alone explain nothing, and its exact check.

use super::*;

/// Body points a load is tried at, per metre along and across (chosen: a seat's width is
/// 0.5 m; the statistic changes little over 0.1 m).
pub(super) const LOAD_GRID_PER_M: f64 = 10.0;
/// Degrees of freedom of the load hypothesis: its mass and where it sits, along and across.
pub(super) const LOAD_DOF: usize = 3;

/// Degrees of freedom of a load fitted on the baseline's car: its mass and its place along
/// the body (across it the model's body is symmetric, so it is not fitted).
pub(super) const CARRIED_LOAD_DOF: usize = 2;

/// Where the fit of the car alone explains nothing (a boot load's pitch inertia on corner
/// accelerations: the twelve parts walk to a car with dampers several times nominal and an
/// over-damped mode): a point load is fitted on the baseline's car, and where it is
/// significant (and its fit converged), the twelve parts are fitted again with the load beside
/// them and judged as any fit is (within their ranges, converged, the record explained). None
/// where that fails.
pub(super) fn carried_load(
    drive: &Drive,
    baseline: &Baseline,
    options: &DiagnosisOptions,
    why: &str,
) -> Option<Verdict> {
    let probe = drive.load_probe.as_ref()?;
    let vehicle = VehicleParams::preset(&baseline.preset).ok()?;
    let ([front, rear], [_, side]) = body_extent(&vehicle);
    let cg = vehicle.cg_to_front_axle_m;
    let load = probe.fit_load(&baseline.log_ratios, (cg - rear, cg - front))?;
    let threshold = chi_square_quantile(options.false_alarm, CARRIED_LOAD_DOF);
    if !load.converged || load.statistic <= threshold {
        return None;
    }
    let fit = probe.fit_carrying(&load, &baseline.log_ratios).ok()?;
    explained(
        &fit.ratios,
        Some(fit.converged),
        Some(fit.residual_dispersion),
        options,
    )
    .ok()?;
    let weighted = Weighted::new(&departure(&fit.ratios, baseline));
    let mut verdict = decide(
        MODEL_METHOD,
        options,
        &weighted,
        single_parts(&weighted),
        None,
    );
    // The load as the parts' fit refitted it beside them.
    let point = fit.load.unwrap_or(load.load);
    let h = 1.96 * point.mass_std_kg;
    let x_m = cg - point.lever_m;
    let estimate = LoadEstimate {
        mass_kg: point.mass_kg,
        mass_interval_kg: [(point.mass_kg - h).max(0.0), point.mass_kg + h],
        x_m,
        x_interval_m: [
            x_m - 1.96 * point.lever_std_m,
            x_m + 1.96 * point.lever_std_m,
        ],
        y_m: 0.0,
        y_interval_m: [0.0, side],
        statistic: load.statistic,
        p_value: chi_square_p(load.statistic, CARRIED_LOAD_DOF),
    };
    let carried = format!(
        "{} explains the record, which the car alone does not ({why})",
        estimate.describe()
    );
    verdict.reason = Some(match (verdict.verdict, verdict.reason.take()) {
        (_, Some(rest)) => format!("{carried}; carrying it, {rest}"),
        (VerdictKind::Fault, None) => format!("{carried}; carrying it, one part departs"),
        (_, None) => format!("{carried}; a load is not a fault"),
    });
    verdict.load = Some(estimate);
    Some(verdict)
}

/// Most fits a load's exact test runs (chosen: the secant settles to a kilogram in 3–5).
pub(super) const EXACT_LOAD_FITS: usize = 6;
/// The largest step of a load's exact test, unless half the coarse mass is more (chosen).
pub(super) const EXACT_LOAD_MIN_STEP_KG: f64 = 20.0;

/// The load `coarse` found through the fit's first-order response, its mass tested again
/// through the fit itself: the departure a load of m kg there gives is what the fit makes of
/// the baseline's car carrying it ([`LoadProbe::fitted_log_ratios`]). The intervals keep the
/// grid's profile (the mass's scaled to the exact mass).
pub(super) fn exact_load(
    weighted: &Weighted,
    mass_response: &[[f64; 6]; 12],
    probe: &LoadProbe,
    baseline: &Baseline,
    vehicle: &VehicleParams,
    coarse: &LoadEstimate,
) -> Option<LoadEstimate> {
    let x = vehicle.cg_to_front_axle_m - coarse.x_m;
    let y = coarse.y_m;
    let response = |mass: f64| {
        let fitted = probe.fitted_log_ratios(&baseline.log_ratios, &point_load(mass, x, y))?;
        Some(DVector::from_fn(12, |i, _| {
            fitted[i] - baseline.log_ratios[i]
        }))
    };
    let slope = DVector::from_row_slice(&load_response(mass_response, x, y));
    // The first-order response can be far off (a boot load's pitch inertia on corner
    // accelerations), so each step stays within half the coarse mass.
    let m = coarse.mass_kg;
    let t = weighted.test_secant(
        &response,
        &slope,
        SecantSearch {
            start: m,
            range: (0.0, MAX_LOAD_KG),
            evaluations: EXACT_LOAD_FITS,
            tolerance: 1.0,
            max_step: (0.5 * m.abs()).max(EXACT_LOAD_MIN_STEP_KG),
        },
    )?;
    let scale = if coarse.mass_kg * t.log_degree > 0.0 {
        t.log_degree / coarse.mass_kg
    } else {
        1.0
    };
    let h = 1.96 * t.log_degree_std;
    let [a, b] = coarse.mass_interval_kg.map(|v| v * scale);
    Some(LoadEstimate {
        mass_kg: t.log_degree,
        mass_interval_kg: [
            (t.log_degree - h).min(a.min(b)).max(0.0),
            (t.log_degree + h).max(a.max(b)),
        ],
        statistic: t.statistic,
        p_value: chi_square_p(t.statistic, LOAD_DOF),
        ..coarse.clone()
    })
}

/// The point load that explains the departure best, over a grid of body points
/// ([`LOAD_GRID_PER_M`] per metre within [`body_extent`], on one side of the centreline), its
/// mass fitted at each; the intervals are those of the profile likelihood over the grid (every
/// point and mass within χ²₁(95 %) of the best).
pub(super) fn best_load(
    weighted: &Weighted,
    mass_response: &[[f64; 6]; 12],
    vehicle: &VehicleParams,
) -> Option<LoadEstimate> {
    let ([front, rear], [_, side]) = body_extent(vehicle);
    // Whole steps within each range.
    let steps = |low: f64, high: f64| {
        let (first, last) = (
            (low * LOAD_GRID_PER_M).ceil() as i64,
            (high * LOAD_GRID_PER_M).floor() as i64,
        );
        (first..=last).map(|i| i as f64 / LOAD_GRID_PER_M)
    };
    let tried: Vec<(f64, f64, hypotheses::Tested)> = steps(front, rear)
        .flat_map(|x| steps(0.0, side).map(move |y| (x, y)))
        .filter_map(|(x_m, y_m)| {
            // The fit's frame: forward of the nominal centre of gravity.
            let column = DVector::from_row_slice(&load_response(
                mass_response,
                vehicle.cg_to_front_axle_m - x_m,
                y_m,
            ));
            let t = weighted.test_linear(&column, (0.0, MAX_LOAD_KG))?;
            Some((x_m, y_m, t))
        })
        .collect();
    let (x_m, y_m, best) = *tried
        .iter()
        .max_by(|a, b| a.2.statistic.total_cmp(&b.2.statistic))?;
    let floor = best.statistic - chi_square_quantile(0.05, 1);
    let (mut mass, mut x, mut y) = ([f64::INFINITY, f64::NEG_INFINITY], [x_m; 2], [y_m; 2]);
    let widen = |range: &mut [f64; 2], low: f64, high: f64| {
        range[0] = range[0].min(low);
        range[1] = range[1].max(high);
    };
    for (px, py, t) in &tried {
        let room = t.statistic - floor;
        if room < 0.0 {
            continue;
        }
        let h = t.log_degree_std * room.sqrt();
        widen(&mut mass, (t.log_degree - h).max(0.0), t.log_degree + h);
        widen(&mut x, *px, *px);
        widen(&mut y, *py, *py);
    }
    Some(LoadEstimate {
        mass_kg: best.log_degree,
        mass_interval_kg: mass,
        x_m,
        x_interval_m: x,
        y_m,
        y_interval_m: y,
        statistic: best.statistic,
        p_value: chi_square_p(best.statistic, LOAD_DOF),
    })
}
