//! Closed-loop check of modal identification on the reference model's road responses: many
//! seeded roads, each identified, every labelled mode compared with the exact one.

use bumpstop_models::linear_run::{Noise, linear_record, linear_road_record};
use bumpstop_models::road::{RandomProfile, Road, Track};
use bumpstop_models::{Fault, ModeLabel, Scenario};
use serde::Serialize;

use crate::modal::ModalError;
use crate::modal::identify::{
    Identification, IdentifyConfig, Method, Passes, correlations_of, identify_passes,
};
use crate::modal::labels::Projection;
use crate::modal::road::RoadKinematics;

/// Where the records come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Source {
    /// The reference model's exact response ([`linear_road_record`]).
    Reference,
    /// MuJoCo truth signals (body-corner accelerometers, camera pose), with the `sim` feature.
    Mujoco,
    /// Control case: the reference model with the rear wheels on a road of their own
    /// (independent of the front), so the inputs are as white as SSI assumes.
    IndependentRear,
}

/// One campaign: `seeds` roads of the scenario's class at its speed, `duration_s` each.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// The scenario with its `[road]`; each campaign seed replaces the road's seed.
    pub scenario: Scenario,
    pub seeds: u64,
    pub noise_fraction: f64,
    pub channels: Vec<String>,
    pub source: Source,
    /// Fit the rear delay rather than take it from the speed ([`IdentifyConfig::fit_delay`]).
    pub fit_delay: bool,
    /// The identification is told the speed × (1 + this): a speedometer's error.
    pub speed_error: f64,
}

fn record_of(
    c: &Campaign,
    s: &Scenario,
    seed: u64,
) -> Result<bumpstop_models::channels::ChannelRecord, ModalError> {
    let params = |e: String| ModalError::Params(e);
    match c.source {
        Source::Reference => {
            let noise = (c.noise_fraction > 0.0).then_some(Noise {
                fraction: c.noise_fraction,
                seed: 10_000 + seed,
            });
            linear_road_record(s, 100.0, noise).map_err(|e| params(e.to_string()))
        }
        #[cfg(feature = "sim")]
        Source::Mujoco => {
            let every = (0.01 / s.sim.timestep_s).round().max(1.0) as usize;
            let mut record = bumpstop_sensors::Simulation::new(s)
                .and_then(|mut sim| sim.run())
                .map_err(|e| params(e.to_string()))?
                .channels(every);
            if c.noise_fraction > 0.0 {
                Noise {
                    fraction: c.noise_fraction,
                    seed: 10_000 + seed,
                }
                .add_to(&mut record);
            }
            Ok(record)
        }
        #[cfg(not(feature = "sim"))]
        Source::Mujoco => Err(params("MuJoCo records need the `sim` feature".into())),
        Source::IndependentRear => {
            let profile = s
                .road
                .profile
                .as_ref()
                .ok_or_else(|| params("the campaign needs a [road]".into()))?;
            let rear = Road {
                profile: Some(RandomProfile::generate(
                    profile.class,
                    profile.seed + 1_000_000,
                    profile.start_m,
                    profile.end_m() - profile.start_m,
                    profile.step_m,
                )),
                ..s.road.clone()
            };
            let dt = s.sim.timestep_s;
            let inputs: Vec<[f64; 4]> = (0..s.steps())
                .map(|k| {
                    let x = s.speed_mps * k as f64 * dt;
                    let front = s.wheel_inputs_m(x);
                    [
                        front[0],
                        front[1],
                        rear.wheel_input_m(Track::Left, x),
                        rear.wheel_input_m(Track::Right, x),
                    ]
                })
                .collect();
            let noise = (c.noise_fraction > 0.0).then_some(Noise {
                fraction: c.noise_fraction,
                seed: 10_000 + seed,
            });
            linear_record(s, &inputs, 100.0, noise).map_err(|e| params(e.to_string()))
        }
    }
}

/// How one exact mode fared over the seeds, for one method.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModeSummary {
    pub method: Method,
    pub label: String,
    pub exact_frequency_hz: f64,
    pub exact_damping_ratio: f64,
    /// Seeds in which a mode got this label.
    pub found: usize,
    pub seeds: u64,
    /// Mean and scatter over seeds of f/f_exact − 1.
    pub mean_frequency_error: f64,
    pub frequency_error_sd: f64,
    /// The largest |f/f_exact − 1| of any seed.
    pub max_frequency_error: f64,
    pub mean_damping_error: f64,
    pub min_mac: f64,
    /// Share of seeds whose 95 % interval (estimate ±
    /// [`crate::modal::identify::IdentifiedMode::frequency_ci95_hz`]) holds the exact frequency.
    pub coverage: f64,
    /// The seed of the largest |f/f_exact − 1| (none if no seed found the mode).
    pub worst_seed: Option<u64>,
    /// Every seed that found the mode, in seed order: what the figures above summarise.
    pub per_seed: Vec<SeedResult>,
}

/// One seed's identification of one exact mode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeedResult {
    pub seed: u64,
    /// f/f_exact − 1.
    pub frequency_error: f64,
    /// ζ/ζ_exact − 1.
    pub damping_error: f64,
    pub mac: f64,
    /// Whether the 95 % interval holds the exact frequency.
    pub covered: bool,
}

/// Mean and (population) standard deviation; zeros for no values.
fn mean_and_sd(values: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = values.clone().count().max(1) as f64;
    let mean = values.clone().sum::<f64>() / n;
    let var = values.map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// The scenario on the road of the same class and extent generated from `seed`.
pub fn seeded(base: &Scenario, seed: u64) -> Result<Scenario, ModalError> {
    let p =
        base.road.profile.as_ref().ok_or_else(|| {
            ModalError::Params("a campaign needs a scenario with a [road]".into())
        })?;
    let mut s = base.clone();
    s.road.profile = Some(RandomProfile::generate(
        p.class,
        seed,
        p.start_m,
        p.end_m() - p.start_m,
        p.step_m,
    ));
    Ok(s)
}

/// Identifies the record of scenario `s` (road seed `seed`), labelling against `labels_from`'s
/// reference model.
fn identify_seed(
    c: &Campaign,
    s: &Scenario,
    labels_from: &Scenario,
    seed: u64,
) -> Result<Passes, ModalError> {
    let names: Vec<&str> = c.channels.iter().map(String::as_str).collect();
    let record = record_of(c, s, seed)?
        .select(&names)
        .map_err(|m| ModalError::Params(format!("no channel {m}")))?;
    let projection = Projection {
        car: labels_from.reference(),
        camera_x_m: labels_from.camera.mount(&labels_from.vehicle).x_m,
    };
    let cfg = IdentifyConfig {
        road: Some(RoadKinematics {
            speed_mps: s.speed_mps * (1.0 + c.speed_error),
            wheelbase_m: s.vehicle.wheelbase_m,
        }),
        fit_delay: c.fit_delay,
        ..IdentifyConfig::default()
    };
    identify_passes(
        &correlations_of(&record, &cfg)?,
        &projection,
        &labels_from.reference().modes(),
        &cfg,
    )
}

/// A seed whose road-model fit failed: the campaign goes on without it (the mode counts say
/// how many seeds each method found a mode in), and says why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelFailure {
    pub seed: u64,
    /// Which record of the seed: "healthy" or "faulted" in a fault campaign, else "record".
    pub record: &'static str,
    pub reason: String,
}

/// The passes of a seed, its road-model failure (if any) noted in `failures`.
fn passes_noting(
    passes: Passes,
    seed: u64,
    record: &'static str,
    failures: &mut Vec<ModelFailure>,
) -> Vec<Identification> {
    if let Some(e) = passes.model_failure {
        failures.push(ModelFailure {
            seed,
            record,
            reason: e.to_string(),
        });
    }
    passes.passes
}

/// How the road-model fit's delay fared over the seeds: relative errors τ̂/τ − 1 against the
/// true wheelbase/speed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DelaySummary {
    /// Seeds whose road-model fit ran.
    pub fitted: usize,
    pub mean_error: f64,
    pub error_sd: f64,
    pub max_error: f64,
    /// Root mean square of the error over the reported standard error.
    pub rms_standardised_error: f64,
    /// Share of fitted seeds whose ±1.96 standard errors hold the true delay.
    pub coverage: f64,
    /// Seeds whose delay ended on the edge of its range.
    pub at_limit: usize,
}

/// A campaign's outcome: per exact mode and method, the fitted delay (when fitted), and the
/// seeds whose road-model fit failed or ran to the edge of its range.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CampaignSummary {
    pub modes: Vec<ModeSummary>,
    pub delay: Option<DelaySummary>,
    pub model_failures: Vec<ModelFailure>,
    /// Seeds whose road-model fit ended with a corner parameter on the edge of its range
    /// ([`crate::modal::road_model::CornerRatios::at_limit`]).
    pub corners_at_limit: Vec<u64>,
    /// Seeds whose road-model fit stopped at its iteration limit still gaining
    /// ([`crate::modal::road_model::RoadModelFit::converged`]).
    pub unconverged: Vec<u64>,
}

/// Runs the campaign over roads seeded 1 … seeds.
pub fn run(c: &Campaign) -> Result<CampaignSummary, ModalError> {
    let mut rows: Vec<(Method, ModeLabel, SeedResult)> = Vec::new();
    let mut delays: Vec<(f64, f64, bool)> = Vec::new();
    let mut exact_modes = Vec::new();
    let mut model_failures = Vec::new();
    let mut corners_at_limit = Vec::new();
    let mut unconverged = Vec::new();
    for seed in 1..=c.seeds {
        let s = seeded(&c.scenario, seed)?;
        let exact = s.reference().modes();
        let tau_s = s.vehicle.wheelbase_m / s.speed_mps;
        let passes = identify_seed(c, &s, &s, seed)?;
        for result in passes_noting(passes, seed, "record", &mut model_failures) {
            if result
                .corner_ratios
                .as_ref()
                .is_some_and(|r| !r.at_limit.is_empty())
            {
                corners_at_limit.push(seed);
            }
            if result.converged == Some(false) {
                unconverged.push(seed);
            }
            if let Some(d) = result.fitted_delay {
                delays.push((d.delay_s / tau_s - 1.0, d.std_s / tau_s, d.at_limit));
            }
            for m in &result.modes {
                let Some(label) = m.label else { continue };
                let e = exact
                    .iter()
                    .find(|e| e.label == label)
                    .expect("labels come from the exact modes");
                let covered = (m.frequency_hz - e.frequency_hz).abs() <= m.frequency_ci95_hz;
                rows.push((
                    result.method,
                    label,
                    SeedResult {
                        seed,
                        frequency_error: m.frequency_hz / e.frequency_hz - 1.0,
                        damping_error: m.damping_ratio / e.damping_ratio - 1.0,
                        mac: m.mac_to_reference.unwrap_or(0.0),
                        covered,
                    },
                ));
            }
        }
        exact_modes = exact;
    }
    let mut out = Vec::new();
    for method in Method::ALL {
        for e in &exact_modes {
            let r: Vec<&SeedResult> = rows
                .iter()
                .filter(|r| r.0 == method && r.1 == e.label)
                .map(|r| &r.2)
                .collect();
            let n = r.len().max(1) as f64;
            let (mean, sd) = mean_and_sd(r.iter().map(|r| r.frequency_error));
            let worst = r
                .iter()
                .max_by(|a, b| a.frequency_error.abs().total_cmp(&b.frequency_error.abs()));
            out.push(ModeSummary {
                method,
                label: e.label.name(),
                exact_frequency_hz: e.frequency_hz,
                exact_damping_ratio: e.damping_ratio,
                found: r.len(),
                seeds: c.seeds,
                mean_frequency_error: mean,
                frequency_error_sd: sd,
                max_frequency_error: worst.map_or(0.0, |w| w.frequency_error.abs()),
                mean_damping_error: r.iter().map(|r| r.damping_error).sum::<f64>() / n,
                min_mac: r.iter().map(|r| r.mac).fold(1.0, f64::min),
                coverage: r.iter().filter(|r| r.covered).count() as f64 / c.seeds as f64,
                worst_seed: worst.map(|w| w.seed),
                per_seed: r.into_iter().cloned().collect(),
            });
        }
    }
    let delay = (!delays.is_empty()).then(|| {
        let n = delays.len() as f64;
        let (mean, sd) = mean_and_sd(delays.iter().map(|d| d.0));
        DelaySummary {
            fitted: delays.len(),
            mean_error: mean,
            error_sd: sd,
            max_error: delays.iter().map(|d| d.0.abs()).fold(0.0, f64::max),
            rms_standardised_error: (delays.iter().map(|d| (d.0 / d.1).powi(2)).sum::<f64>() / n)
                .sqrt(),
            coverage: delays.iter().filter(|d| d.0.abs() <= 1.96 * d.1).count() as f64 / n,
            at_limit: delays.iter().filter(|d| d.2).count(),
        }
    });
    Ok(CampaignSummary {
        modes: out,
        delay,
        model_failures,
        corners_at_limit,
        unconverged,
    })
}

/// How one mode's identified change under a fault compares with the exact change, for one
/// method: relative changes f_faulted/f_healthy − 1 (and the same for ζ), healthy and faulted
/// records on the same road and noise seed, both labelled against the healthy car (as a monitor
/// would).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultShift {
    pub method: Method,
    pub label: String,
    pub exact_healthy_hz: f64,
    pub exact_frequency_shift: f64,
    pub exact_damping_shift: f64,
    /// Seeds in which the mode got its label in both records.
    pub found: usize,
    pub seeds: u64,
    pub mean_frequency_shift: f64,
    pub frequency_shift_sd: f64,
    pub mean_damping_shift: f64,
    /// Share of those seeds whose identified frequency change has the exact change's sign.
    pub sign_agreement: f64,
}

/// A fault campaign's outcome: per mode and method, and the seeds whose road-model fit failed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultCampaign {
    pub shifts: Vec<FaultShift>,
    pub model_failures: Vec<ModelFailure>,
}

/// Runs the campaign healthy and with `fault`, seed by seed, and compares the changes.
pub fn fault_shifts(c: &Campaign, fault: Fault) -> Result<FaultCampaign, ModalError> {
    let healthy_modes = c.scenario.reference().modes();
    let mut faulted_scenario = c.scenario.clone();
    faulted_scenario.faults.push(fault);
    let faulted_modes = faulted_scenario.reference().modes();
    let mut rows: Vec<(Method, ModeLabel, f64, f64)> = Vec::new();
    let mut model_failures = Vec::new();
    for seed in 1..=c.seeds {
        let healthy = seeded(&c.scenario, seed)?;
        let mut faulted = healthy.clone();
        faulted.faults.push(fault);
        let before = identify_seed(c, &healthy, &healthy, seed)?;
        let before = passes_noting(before, seed, "healthy", &mut model_failures);
        let after = identify_seed(c, &faulted, &healthy, seed)?;
        let after = passes_noting(after, seed, "faulted", &mut model_failures);
        for b in &before {
            let Some(a) = after.iter().find(|a| a.method == b.method) else {
                continue;
            };
            for mb in &b.modes {
                let Some(label) = mb.label else { continue };
                if let Some(ma) = a.modes.iter().find(|m| m.label == Some(label)) {
                    rows.push((
                        b.method,
                        label,
                        ma.frequency_hz / mb.frequency_hz - 1.0,
                        ma.damping_ratio / mb.damping_ratio - 1.0,
                    ));
                }
            }
        }
    }
    let mut out = Vec::new();
    for method in Method::ALL {
        for h in &healthy_modes {
            let Some(f) = faulted_modes.iter().find(|m| m.label == h.label) else {
                continue;
            };
            let exact_shift = f.frequency_hz / h.frequency_hz - 1.0;
            let r: Vec<_> = rows
                .iter()
                .filter(|r| r.0 == method && r.1 == h.label)
                .collect();
            let n = r.len().max(1) as f64;
            let (mean, sd) = mean_and_sd(r.iter().map(|r| r.2));
            out.push(FaultShift {
                method,
                label: h.label.name(),
                exact_healthy_hz: h.frequency_hz,
                exact_frequency_shift: exact_shift,
                exact_damping_shift: f.damping_ratio / h.damping_ratio - 1.0,
                found: r.len(),
                seeds: c.seeds,
                mean_frequency_shift: mean,
                frequency_shift_sd: sd,
                mean_damping_shift: r.iter().map(|r| r.3).sum::<f64>() / n,
                sign_agreement: r
                    .iter()
                    .filter(|r| r.2.signum() == exact_shift.signum())
                    .count() as f64
                    / n,
            });
        }
    }
    Ok(FaultCampaign {
        shifts: out,
        model_failures,
    })
}
