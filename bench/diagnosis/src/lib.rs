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

pub mod baseline;
pub mod drive;
pub mod hypotheses;
pub mod online;
pub mod output;
pub mod records;

use anyhow::{Result, bail};
use bumpstop_models::load::{MAX_LOAD_KG, body_extent};
use bumpstop_models::{Component, Corner, FullCar, VehicleParams};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use self::baseline::{BODY_MODES, Baseline};
use self::drive::Drive;
use self::hypotheses::{Departure, SecantSearch, Weighted, chi_square_p, chi_square_quantile};
use bumpstop_modal::road_model::{CornerRatios, LoadProbe, load_response, point_load, scaled_car};

/// The false-alarm rate a healthy car is called faulted with, unless asked otherwise.
pub const DEFAULT_FALSE_ALARM: f64 = 0.05;
/// Residual dispersion above which the road model is taken not to explain the record (the
/// reference model's records: 0.92–1.17; the chain's `exact` channels on ISO and two-slope
/// roads: 0.9–1.6; a speed held 10 % off: 6 and more).
pub const DEFAULT_MAX_DISPERSION: f64 = 2.0;
/// Once one part is isolated, what remains of the departure must be chance at this tail
/// probability, else no single part explains it.
pub const RESIDUAL_P: f64 = 1e-3;

/// What the diagnosis is asked to hold to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiagnosisOptions {
    /// The chance a healthy car is called faulted.
    pub false_alarm: f64,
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

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum VerdictKind {
    Healthy,
    Fault,
    Unknown,
}

/// One single-part hypothesis as tested.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Candidate {
    pub component: Component,
    pub corner: Corner,
    /// The part's best ratio to the baseline's, and its 95 % interval.
    pub ratio: f64,
    pub ratio_interval: [f64; 2],
    /// Its likelihood-ratio statistic (χ² with one degree of freedom when nothing changed) and
    /// tail probability (not adjusted for the twelve tried).
    pub statistic: f64,
    pub p_value: f64,
}

/// The whole departure from the baseline: d'Σ⁻¹d, χ² with `dof` degrees when nothing changed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Overall {
    pub statistic: f64,
    pub dof: usize,
    pub threshold: f64,
    pub p_value: f64,
}

/// A body mode against the baseline's (modal signature).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModeChange {
    pub label: String,
    pub frequency_hz: f64,
    pub baseline_frequency_hz: f64,
    pub damping_ratio: f64,
    pub baseline_damping_ratio: f64,
    /// MAC of the identified shape against the baseline's (the reference model's for the
    /// nominal baseline).
    pub mac: Option<f64>,
}

/// Body points a load is tried at, per metre along and across (chosen: a seat's width is
/// 0.5 m; the statistic changes little over 0.1 m).
const LOAD_GRID_PER_M: f64 = 10.0;
/// Degrees of freedom of the load hypothesis: its mass and where it sits, along and across.
const LOAD_DOF: usize = 3;

/// A point load on the body that explains the departure: its mass (added to the baseline's
/// car; a mass taken off is not tried — on the corner accelerations a boot load then looked
/// like 240 kg taken off the front), where it sits (as a scenario's `loads` say it: behind the front
/// axle; off the centreline, on either side — the model's body is left–right symmetric in its
/// mass, see [`bumpstop_models::load`]), each with its 95 % profile interval over the grid
/// tried, and its likelihood-ratio statistic (about χ² with three degrees of freedom when
/// nothing changed).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoadEstimate {
    pub mass_kg: f64,
    pub mass_interval_kg: [f64; 2],
    pub x_m: f64,
    pub x_interval_m: [f64; 2],
    pub y_m: f64,
    pub y_interval_m: [f64; 2],
    pub statistic: f64,
    pub p_value: f64,
}

/// A verdict and what it rests on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    /// "model" (corner ratios) or "modal" (the paper's modal signature).
    pub method: &'static str,
    pub verdict: VerdictKind,
    pub component: Option<Component>,
    /// The corner, or a corner and its mirror twin ("RL/RR") where the evidence cannot tell them
    /// apart.
    pub corner: Option<String>,
    pub ratio: Option<f64>,
    pub ratio_interval: Option<[f64; 2]>,
    /// The largest single-part statistic, the threshold it is held to (the false-alarm rate
    /// shared over the parts tried) and its p-value (adjusted for them).
    pub statistic: Option<f64>,
    pub threshold: Option<f64>,
    pub p_value: Option<f64>,
    pub reason: Option<String>,
    pub false_alarm_rate: f64,
    pub departure: Option<Overall>,
    /// Every hypothesis tested, strongest first.
    pub candidates: Vec<Candidate>,
    /// Modal signature: the body modes compared, and those left out (not found by ACS-SSI, or
    /// not in the baseline).
    pub modes: Vec<ModeChange>,
    pub missing_modes: Vec<String>,
    /// The load that explains the departure best, where one is significant (model-based only).
    pub load: Option<LoadEstimate>,
}

impl Verdict {
    pub fn unknown(method: &'static str, options: &DiagnosisOptions, reason: String) -> Self {
        Self {
            method,
            verdict: VerdictKind::Unknown,
            component: None,
            corner: None,
            ratio: None,
            ratio_interval: None,
            statistic: None,
            threshold: None,
            p_value: None,
            reason: Some(reason),
            false_alarm_rate: options.false_alarm,
            departure: None,
            candidates: Vec::new(),
            modes: Vec::new(),
            missing_modes: Vec::new(),
            load: None,
        }
    }

    /// One line a person reads.
    pub fn describe(&self) -> String {
        let test = match (self.statistic, self.threshold, self.p_value) {
            (Some(s), Some(t), Some(p)) => {
                format!(" (statistic {s:.1}, threshold {t:.1}, p = {p:.2e})")
            }
            _ => String::new(),
        };
        match self.verdict {
            VerdictKind::Healthy => match &self.load {
                Some(l) => format!("healthy{test}, carrying {}", l.describe()),
                None => format!("healthy{test}"),
            },
            VerdictKind::Fault => format!(
                "fault: {} {} at {:.0} % of the baseline (95 % interval {:.0}–{:.0} %){test}",
                self.component.map_or("?", |c| c.name()),
                self.corner.as_deref().unwrap_or("?"),
                self.ratio.unwrap_or(f64::NAN) * 100.0,
                self.ratio_interval.map_or(f64::NAN, |i| i[0]) * 100.0,
                self.ratio_interval.map_or(f64::NAN, |i| i[1]) * 100.0,
            ),
            VerdictKind::Unknown => format!(
                "unknown: {}{test}",
                self.reason.as_deref().unwrap_or("no reason given")
            ),
        }
    }
}

impl LoadEstimate {
    /// "a load of about 80 kg (95 % interval 62–98 kg) 1.2 m behind the front axle (1.0–1.4 m),
    /// 0.4 m off the centreline (0.0–0.8 m)".
    pub fn describe(&self) -> String {
        format!(
            "a load of about {:.0} kg (95 % interval {:.0}–{:.0} kg) {:.1} m behind the front \
             axle ({:.1}–{:.1} m), {:.1} m off the centreline ({:.1}–{:.1} m)",
            self.mass_kg,
            self.mass_interval_kg[0],
            self.mass_interval_kg[1],
            self.x_m,
            self.x_interval_m[0],
            self.x_interval_m[1],
            self.y_m,
            self.y_interval_m[0],
            self.y_interval_m[1],
        )
    }
}

/// The twelve parts in the fit's order: springs, dampers, tires, FL … RR.
fn part(k: usize) -> (Component, Corner) {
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
fn decide(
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
    // A mirror twin: a hypothesis this evidence cannot tell from the best (same response).
    let twins: Vec<&Candidate> = candidates
        .iter()
        .skip(1)
        .filter(|(c, col)| {
            c.component == best.component
                && (c.statistic - best.statistic).abs() <= 1e-6 * best.statistic.max(1.0)
                && (col - &column).norm() <= 1e-6 * column.norm().max(1e-12)
        })
        .map(|(c, _)| c)
        .collect();
    let corner = std::iter::once(best.corner.name())
        .chain(twins.iter().map(|c| c.corner.name()))
        .collect::<Vec<_>>();
    let mut corner = corner;
    corner.sort_unstable();
    verdict.statistic = Some(best.statistic);
    verdict.threshold = Some(threshold);
    verdict.p_value = Some((best.p_value * tried as f64).min(1.0));
    verdict.candidates = candidates.into_iter().map(|(c, _)| c).collect();
    // A significant load that leaves at least as likely a remainder as the best part explains
    // the departure better: the car is healthy and loaded, or — if even the load leaves too
    // much — not known.
    let load_threshold = chi_square_quantile(options.false_alarm, LOAD_DOF);
    if let Some(load) = load.filter(|l| l.statistic > load_threshold) {
        let rest_p = |explained: f64, dof: usize| {
            chi_square_p(
                (total - explained).max(0.0),
                weighted.rank.saturating_sub(dof),
            )
        };
        let (load_p, part_p) = (rest_p(load.statistic, LOAD_DOF), rest_p(best.statistic, 1));
        if load_p >= part_p {
            if load_p < RESIDUAL_P && weighted.rank > LOAD_DOF {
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
            return verdict;
        }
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

fn candidate(k: usize, t: hypotheses::Tested) -> Candidate {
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
    decide(MODEL_METHOD, options, &weighted, candidates, load)
}

const MODEL_METHOD: &str = "model";

/// The road-model fit's corner ratios, or why there are none a verdict could rest on.
fn fitted_ratios<'a>(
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
fn explained(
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

/// The fitted car's departure from the baseline's, in log-ratios, with both covariances.
fn departure(ratios: &CornerRatios, baseline: &Baseline) -> Departure {
    let x = ratios.log_ratios();
    Departure {
        d: DVector::from_fn(12, |i, _| x[i] - baseline.log_ratios[i]),
        covariance: DMatrix::from_fn(12, 12, |i, j| {
            ratios.log_covariance[i][j] + baseline.log_covariance[i][j]
        }),
    }
}

/// Each of the twelve single-part hypotheses tested, with its response.
fn single_parts(weighted: &Weighted) -> Vec<(Candidate, DVector<f64>)> {
    (0..12)
        .filter_map(|k| {
            let column = DVector::from_fn(12, |i, _| f64::from(u8::from(i == k)));
            let response = |delta: f64| Some(&column * delta);
            let t = weighted.test(&response)?;
            Some((candidate(k, t), column.clone()))
        })
        .collect()
}

/// Degrees of freedom of a load fitted on the baseline's car: its mass and its place along
/// the body (across it the model's body is symmetric, so it is not fitted).
const CARRIED_LOAD_DOF: usize = 2;

/// Where the fit of the car alone explains nothing (a boot load's pitch inertia on corner
/// accelerations: the twelve parts walk to a car with dampers at 4.5× and an over-damped
/// mode): a point load is fitted on the baseline's car, and where it is significant (and its
/// fit converged), the twelve parts are fitted again with the load beside them and judged as
/// any fit is (within their ranges, converged, the record explained). None where that fails.
fn carried_load(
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
const EXACT_LOAD_FITS: usize = 6;
/// The largest step of a load's exact test, unless half the coarse mass is more (chosen).
const EXACT_LOAD_MIN_STEP_KG: f64 = 20.0;

/// The load `coarse` found through the fit's first-order response, its mass tested again
/// through the fit itself: the departure a load of m kg there gives is what the fit makes of
/// the baseline's car carrying it ([`LoadProbe::fitted_log_ratios`]). The intervals keep the
/// grid's profile (the mass's scaled to the exact mass).
fn exact_load(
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
fn best_load(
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

/// Frequencies then damping ratios of the body modes (NaN where a mode is missing).
fn modal_features(modes: &[bumpstop_models::Mode]) -> Option<DVector<f64>> {
    let found: Vec<&bumpstop_models::Mode> = BODY_MODES
        .iter()
        .map(|l| modes.iter().find(|m| m.label == *l))
        .collect::<Option<_>>()?;
    Some(DVector::from_fn(6, |i, _| {
        let m = found[i % 3];
        if i < 3 {
            m.frequency_hz
        } else {
            m.damping_ratio
        }
    }))
}

/// The modal-signature verdict (the paper's): ACS-SSI's body modes against the baseline's,
/// mapped to a part through the reference model.
pub fn modal_verdict(
    drive: &Drive,
    baseline: &Baseline,
    options: &DiagnosisOptions,
) -> Result<Verdict> {
    const METHOD: &str = "modal";
    let Some(pass) = drive.ssi() else {
        return Ok(Verdict::unknown(
            METHOD,
            options,
            "no ACS-SSI pass ran".into(),
        ));
    };
    let mut changes = Vec::new();
    let mut y = DVector::zeros(6);
    let mut var = DVector::from_element(6, f64::INFINITY);
    let mut missing = Vec::new();
    for (i, label) in BODY_MODES.iter().enumerate() {
        // A mode ACS-SSI did not find, or the baseline lacks, says nothing: its features are
        // left out (pitch and roll 0.03 Hz apart at ζ 0.2 are often one cluster on the road).
        let found = pass.modes.iter().find(|m| m.label == Some(*label));
        let (Some(m), Some(b)) = (found, baseline.mode(*label)) else {
            missing.push(label.name());
            continue;
        };
        y[i] = m.frequency_hz - b.frequency_hz;
        y[3 + i] = m.damping_ratio - b.damping_ratio;
        var[i] = m.frequency_std_hz.powi(2) + b.frequency_std_hz.powi(2);
        var[3 + i] = m.damping_std.powi(2) + b.damping_std.powi(2);
        changes.push(ModeChange {
            label: label.name(),
            frequency_hz: m.frequency_hz,
            baseline_frequency_hz: b.frequency_hz,
            damping_ratio: m.damping_ratio,
            baseline_damping_ratio: b.damping_ratio,
            mac: if b.shape.is_empty() {
                m.mac_to_reference
            } else {
                shape_mac(&m.shape, &b.shape)
            },
        });
    }
    if changes.is_empty() {
        return Ok(Verdict::unknown(
            METHOD,
            options,
            format!(
                "ACS-SSI found none of the body modes the baseline has ({})",
                missing.join(", ")
            ),
        ));
    }
    // An uncertainty the identification could not give says nothing about that feature.
    for v in var.iter_mut() {
        if !v.is_finite() || *v <= 0.0 {
            *v = f64::INFINITY;
        }
    }
    let weighted = Weighted::new(&Departure {
        d: y,
        covariance: DMatrix::from_diagonal(&var),
    });
    let healthy: FullCar = baseline.car()?;
    let Some(base) = healthy.try_modes().as_deref().and_then(modal_features) else {
        bail!("the baseline's car has an over-damped body mode");
    };
    let candidates = (0..12)
        .filter_map(|k| {
            let response = |delta: f64| {
                let mut p = [0.0; 12];
                p[k] = delta;
                let car = scaled_car(&healthy, &p);
                Some(modal_features(&car.try_modes()?)? - &base)
            };
            let t = weighted.test(&response)?;
            let h = 1e-4;
            let column = (response(h)? - response(0.0)?) / h;
            Some((candidate(k, t), column))
        })
        .collect();
    let mut verdict = decide(METHOD, options, &weighted, candidates, None);
    verdict.modes = changes;
    verdict.missing_modes = missing;
    Ok(verdict)
}

/// MAC of two shapes given on the same channels (matched by name).
fn shape_mac(
    a: &[bumpstop_modal::identify::ShapeComponent],
    b: &[bumpstop_modal::identify::ShapeComponent],
) -> Option<f64> {
    use nalgebra::Complex;
    let (x, y): (Vec<Complex<f64>>, Vec<Complex<f64>>) = a
        .iter()
        .filter_map(|x| {
            let y = b.iter().find(|y| y.channel == x.channel)?;
            Some((Complex::new(x.re, x.im), Complex::new(y.re, y.im)))
        })
        .unzip();
    (!x.is_empty()).then(|| bumpstop_modal::ssi::mac(&x, &y))
}

/// Both verdicts on one drive.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Diagnosis {
    pub input: String,
    pub baseline: String,
    pub model: Verdict,
    pub modal: Verdict,
}

impl Diagnosis {
    /// The JSON form: the model-based verdict's fields at the top, the modal signature beside it.
    pub fn to_json(&self) -> serde_json::Value {
        let mut top = serde_json::to_value(&self.model).expect("a verdict serialises");
        if let Some(map) = top.as_object_mut() {
            map.insert("input".into(), self.input.clone().into());
            map.insert("baseline".into(), self.baseline.clone().into());
            map.insert(
                "modal_signature".into(),
                serde_json::to_value(&self.modal).expect("a verdict serialises"),
            );
        }
        top
    }
}

/// Diagnoses a drive against a baseline: both verdicts.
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
    })
}
