//! The model-based verdict: the road-model fit's corner log-ratios against the baseline's, each
//! single-part hypothesis tested by its likelihood ratio, the largest deciding against a
//! Bonferroni threshold.

use super::*;
use crate::errors::bail;

/// The twelve parts in the fit's order: springs, dampers, tires, FL … RR.
pub(super) fn part(k: usize) -> (Component, Corner) {
    let component = [Component::Spring, Component::Damper, Component::Tire][k / 4];
    (component, Corner::ALL[k % 4])
}

/// Checks that a drive can be compared with a baseline at all (an error, not a verdict).
pub fn check_compatible(drive: &Drive, baseline: &Baseline, preset: &str) -> Result<()> {
    if baseline.preset != preset {
        bail!(
            "the baseline is of preset `{}`, the drive of `{preset}`: a baseline is of one car",
            baseline.preset
        );
    }
    if let Some(m) = drive.model().or(drive.ssi())
        && !baseline.channels.is_empty()
        && m.channels != baseline.channels
    {
        bail!(
            "{}: channels {} differ from the baseline's {} — learn a baseline on the same channel set",
            drive.input.display(),
            m.channels.join(","),
            baseline.channels.join(",")
        );
    }
    Ok(())
}

/// The tested hypotheses turned into a verdict: the strongest against the shared threshold, what
/// remains of the departure once it is explained, and the departure as a whole.
pub(super) fn decide(
    method: &'static str,
    options: &DiagnosisOptions,
    weighted: &Weighted,
    candidates: Vec<(Candidate, DVector<f64>)>,
    load: Option<LoadEstimate>,
) -> Verdict {
    if weighted.rank == 0 {
        return Verdict::unknown(
            method,
            options,
            "nothing to weigh: no feature of this record has a known uncertainty".into(),
        );
    }
    let tried = candidates.len().max(1);
    let threshold = chi_square_quantile(options.false_alarm / tried as f64, 1);
    let total = weighted.chi_square();
    let departure = Overall {
        statistic: total,
        dof: weighted.rank,
        threshold: chi_square_quantile(options.false_alarm, weighted.rank),
        p_value: chi_square_p(total, weighted.rank),
    };
    let mut candidates = candidates;
    candidates.sort_by(|a, b| b.0.statistic.total_cmp(&a.0.statistic));
    let mut verdict = Verdict::unknown(method, options, String::new());
    verdict.reason = None;
    verdict.departure = Some(departure);
    let Some((best, column)) = candidates.first().cloned() else {
        verdict.reason = Some("nothing to test: no parameter of this record is known".into());
        return verdict;
    };
    let corner = corners_of(&best, &column, &candidates);
    verdict.statistic = Some(best.statistic);
    verdict.threshold = Some(threshold);
    verdict.p_value = Some((best.p_value * tried as f64).min(1.0));
    verdict.candidates = candidates.into_iter().map(|(c, _)| c).collect();
    let load_threshold = chi_square_quantile(options.false_alarm, LOAD_DOF);
    if let Some(load) = load.filter(|l| l.statistic > load_threshold)
        && explained_by_load(&mut verdict, load, total, weighted.rank, &best, &corner)
    {
        return verdict;
    }
    if best.statistic > threshold {
        let rest = (total - best.statistic).max(0.0);
        let dof = weighted.rank.saturating_sub(1);
        let rest_threshold = chi_square_quantile(RESIDUAL_P, dof);
        if dof > 0 && rest > rest_threshold {
            verdict.verdict = VerdictKind::Unknown;
            verdict.reason = Some(format!(
                "no single part explains the departure: {} {} would leave χ² {rest:.1} on {dof} \
                 degrees of freedom (more than {rest_threshold:.1}, p < {RESIDUAL_P}) — several \
                 parts changed, a load, or a record the model does not fit",
                best.component.name(),
                corner.join("/")
            ));
            return verdict;
        }
        verdict.verdict = VerdictKind::Fault;
        verdict.component = Some(best.component);
        verdict.corner = Some(corner.join("/"));
        verdict.ratio = Some(best.ratio);
        verdict.ratio_interval = Some(best.ratio_interval);
    } else if total > departure.threshold {
        verdict.verdict = VerdictKind::Unknown;
        verdict.reason = Some(format!(
            "the car departs from the baseline (χ² {total:.1} on {} degrees of freedom, more than \
             {:.1}) but no single part does — several small changes, a load, or a record the \
             model does not fit",
            weighted.rank, departure.threshold
        ));
    } else {
        verdict.verdict = VerdictKind::Healthy;
    }
    verdict
}

/// The best hypothesis's corner and those of its mirror twins (hypotheses this evidence cannot
/// tell from the best: same part, same statistic, same response), sorted.
fn corners_of(
    best: &Candidate,
    column: &DVector<f64>,
    candidates: &[(Candidate, DVector<f64>)],
) -> Vec<&'static str> {
    let twins: Vec<&Candidate> = candidates
        .iter()
        .skip(1)
        .filter(|(c, col)| {
            c.component == best.component
                && (c.statistic - best.statistic).abs() <= 1e-6 * best.statistic.max(1.0)
                && (col - column).norm() <= 1e-6 * column.norm().max(1e-12)
        })
        .map(|(c, _)| c)
        .collect();
    let mut corner = std::iter::once(best.corner.name())
        .chain(twins.iter().map(|c| c.corner.name()))
        .collect::<Vec<_>>();
    corner.sort_unstable();
    corner
}

/// A significant load that leaves at least as likely a remainder as the best part explains the
/// departure better: the car is healthy and loaded, or (if even the load leaves too much) not
/// known. Returns whether the load decided `verdict`.
fn explained_by_load(
    verdict: &mut Verdict,
    load: LoadEstimate,
    total: f64,
    rank: usize,
    best: &Candidate,
    corner: &[&str],
) -> bool {
    let rest_p = |explained: f64, dof: usize| {
        chi_square_p((total - explained).max(0.0), rank.saturating_sub(dof))
    };
    let (load_p, part_p) = (rest_p(load.statistic, LOAD_DOF), rest_p(best.statistic, 1));
    if load_p >= part_p {
        if load_p < RESIDUAL_P && rank > LOAD_DOF {
            verdict.verdict = VerdictKind::Unknown;
            verdict.reason = Some(format!(
                "neither one part nor one load explains the departure: {} would leave \
                 p = {load_p:.1e} — several parts changed, or a record the model does not fit",
                load.describe()
            ));
        } else {
            verdict.verdict = VerdictKind::Healthy;
            verdict.reason = Some(format!(
                "{} explains the departure better than any one part (what remains: \
                 p = {load_p:.2}, against {part_p:.1e} for {} {}); a load is not a fault",
                load.describe(),
                best.component.name(),
                corner.join("/")
            ));
        }
        verdict.load = Some(load);
        return true;
    }
    false
}

pub(super) fn candidate(k: usize, t: hypotheses::Tested) -> Candidate {
    let (component, corner) = part(k);
    let h = 1.96 * t.log_degree_std;
    Candidate {
        component,
        corner,
        ratio: t.log_degree.exp(),
        ratio_interval: [(t.log_degree - h).exp(), (t.log_degree + h).exp()],
        statistic: t.statistic,
        p_value: chi_square_p(t.statistic, 1),
    }
}

/// The model-based verdict: the road-model fit's corner ratios against the baseline's. Where
/// the fit of the car alone explains nothing, a load on the baseline's car may
/// ([`carried_load`]).
pub fn model_verdict(drive: &Drive, baseline: &Baseline, options: &DiagnosisOptions) -> Verdict {
    let ratios = match fitted_ratios(drive, options) {
        Ok(ratios) => ratios,
        Err(why) => {
            return carried_load(drive, baseline, options, &why)
                .unwrap_or_else(|| Verdict::unknown(MODEL_METHOD, options, why));
        }
    };
    let weighted = Weighted::new(&departure(ratios, baseline));
    let candidates = single_parts(&weighted);
    let untested: Vec<String> = (0..12)
        .filter(|&k| !weighted.weighs(k))
        .map(corner_parameter_name)
        .collect();
    let load = VehicleParams::preset(&baseline.preset)
        .ok()
        .zip(ratios.mass_response.as_ref())
        .and_then(|(vehicle, response)| {
            let coarse = best_load(&weighted, response, &vehicle)?;
            // A load worth weighing against the parts is tested exactly.
            let worth = coarse.statistic > chi_square_quantile(options.false_alarm, LOAD_DOF);
            Some(match drive.load_probe.as_ref() {
                Some(probe) if worth => {
                    exact_load(&weighted, response, probe, baseline, &vehicle, &coarse)
                        .unwrap_or(coarse)
                }
                _ => coarse,
            })
        });
    let mut verdict = decide(MODEL_METHOD, options, &weighted, candidates, load);
    verdict.untested = untested;
    verdict
}

pub(super) const MODEL_METHOD: &str = "model";

/// The road-model fit's corner ratios, or why there are none a verdict could rest on.
pub(super) fn fitted_ratios<'a>(
    drive: &'a Drive,
    options: &DiagnosisOptions,
) -> Result<&'a CornerRatios, String> {
    let Some(pass) = drive.model() else {
        let why = drive.model_failure.clone().unwrap_or_else(|| {
            "the road-model fit did not run: not every channel is of known meaning".into()
        });
        return Err(format!("the road-model fit gave no car: {why}"));
    };
    let ratios = pass
        .corner_ratios
        .as_ref()
        .ok_or_else(|| "the road-model fit gave no ratios".to_string())?;
    explained(ratios, pass.converged, pass.residual_dispersion, options)?;
    Ok(ratios)
}

/// Whether a fit's ratios may be judged: within their ranges, converged, and the record
/// explained (its residual dispersion); else why not.
pub(super) fn explained(
    ratios: &CornerRatios,
    converged: Option<bool>,
    dispersion: Option<f64>,
    options: &DiagnosisOptions,
) -> Result<(), String> {
    if !ratios.at_limit.is_empty() {
        return Err(format!(
            "the fit ended on the edge of its range ({}): the model does not explain the record",
            ratios.at_limit.join(", ")
        ));
    }
    if converged == Some(false) {
        return Err("the fit stopped at its iteration limit before converging".into());
    }
    if let Some(d) = dispersion
        && (d.is_nan() || d > options.max_dispersion)
    {
        return Err(format!(
            "residual dispersion {d:.2} is above {:.2}: the model does not explain the record \
             (a speed given wrong, another car, or measurement errors that are not noise)",
            options.max_dispersion
        ));
    }
    Ok(())
}

/// The fitted car's departure from the baseline's, in log-ratios, with both covariances; a
/// part either does not determine has no bound on its variance (so it is not weighed).
pub(super) fn departure(ratios: &CornerRatios, baseline: &Baseline) -> Departure {
    let x = ratios.log_ratios();
    let (drive, base) = (ratios.held(), baseline.held());
    let free: [bool; 12] = std::array::from_fn(|k| drive[k] || base[k]);
    Departure {
        d: DVector::from_fn(12, |i, _| x[i] - baseline.log_ratios[i]),
        covariance: DMatrix::from_fn(12, 12, |i, j| match (free[i], free[j]) {
            (true, true) if i == j => f64::INFINITY,
            (false, false) => ratios.log_covariance[i][j] + baseline.log_covariance[i][j],
            _ => 0.0,
        }),
    }
}

/// Each of the twelve single-part hypotheses the departure weighs, tested, with its response.
pub(super) fn single_parts(weighted: &Weighted) -> Vec<(Candidate, DVector<f64>)> {
    (0..12)
        .filter(|&k| weighted.weighs(k))
        .filter_map(|k| {
            let column = DVector::from_fn(12, |i, _| f64::from(u8::from(i == k)));
            let response = |delta: f64| Some(&column * delta);
            let t = weighted.test(&response)?;
            Some((candidate(k, t), column.clone()))
        })
        .collect()
}

#[cfg(test)]
mod tests;
