//! Closed-loop check of modal identification on the reference model's road responses: many
//! seeded roads, each identified, every labelled mode compared with the exact one.

use bumpstop_models::linear_run::{Noise, linear_record, linear_road_record_with_rates};
use bumpstop_models::road::{Road, Track};
use bumpstop_models::{Fault, ModeLabel, Scenario};
use serde::Serialize;

use bumpstop_modal::ModalError;
use bumpstop_modal::identify::{
    Identification, IdentifyConfig, Method, Passes, correlations_of, identify_passes,
};
use bumpstop_modal::labels::Projection;
use bumpstop_modal::road::RoadKinematics;

mod summary;
use summary::*;

/// Where the records come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Source {
    /// The reference model's exact response ([`linear_road_record_with_rates`]).
    Reference,
    /// MuJoCo truth signals (body-corner accelerometers, camera pose), with the `sim` feature.
    Mujoco,
    /// Control case: the reference model with the rear wheels on a road of their own
    /// (independent of the front), so the inputs are as white as SSI assumes.
    IndependentRear,
    /// The whole chain, as a user runs it: MuJoCo with the scenario's camera and IMU recorded to
    /// MCAP (`sim --record`), read back by `identify`'s reader — `z` from the monitor run over
    /// the recording ([`Campaign::z_from`]), the rates from the gyro, pitch and roll from the
    /// IMU's orientation. No noise is added: the sensors' own is there. With the `sim` feature.
    Monitor,
}

/// One campaign: `seeds` roads of the scenario's class at its speed, `duration_s` each,
/// seeded `first_seed` on.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// The scenario with its `[road]`; each campaign seed replaces the road's seed.
    pub scenario: Scenario,
    /// How many roads, on consecutive seeds.
    pub seeds: u64,
    /// The first road seed.
    pub first_seed: u64,
    /// White noise added to each channel, a fraction of its standard deviation (0: none; unused
    /// by [`Source::Monitor`]).
    pub noise_fraction: f64,
    /// The channels identified, by name.
    pub channels: Vec<String>,
    /// Where the records come from.
    pub source: Source,
    /// Fit the rear delay rather than take it from the speed ([`IdentifyConfig::fit_delay`]).
    pub fit_delay: bool,
    /// The identification is told the speed × (1 + this): a speedometer's error.
    pub speed_error: f64,
    /// [`Source::Monitor`]: which of the monitor's displacements is `z`.
    pub z_from: bumpstop_diagnosis::records::ZSource,
    /// Fit the road spectrum's shape ([`IdentifyConfig::fit_road_shape`]).
    pub fit_road_shape: bool,
    /// Measured profiles driven instead of seeded roads (CSV or OpenCRG, as `[road] file`): the
    /// seeds number them, `first_seed` the first; each seed's noise is seeded as a seeded
    /// road's is. Empty: a road generated per seed.
    pub road_files: Vec<std::path::PathBuf>,
}

impl Campaign {
    /// The scenario of `seed`: on the road generated from it ([`seeded`]), or on its road file.
    pub fn scenario_of(&self, seed: u64) -> Result<Scenario, ModalError> {
        if self.road_files.is_empty() {
            return seeded(&self.scenario, seed);
        }
        let file = usize::try_from(seed - self.first_seed)
            .ok()
            .and_then(|i| self.road_files.get(i))
            .ok_or_else(|| ModalError::Params(format!("no road file for seed {seed}")))?;
        let mut s = self
            .scenario
            .on_road_file(file, "--road-file")
            .map_err(|e| ModalError::Params(e.to_string()))?;
        s.imu.seed = 10_000 + seed;
        Ok(s)
    }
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
            linear_road_record_with_rates(s, 100.0, noise).map_err(|e| params(e.to_string()))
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
        Source::Monitor => Err(params(
            "monitor records are read from their recording (monitor_input)".into(),
        )),
        Source::IndependentRear => {
            let profile = s
                .road
                .profile
                .as_ref()
                .ok_or_else(|| params("the campaign needs a [road]".into()))?;
            if profile.file.is_some() {
                return Err(params(
                    "independent rear tracks are drawn from the road's seed: a road from a file \
                     has none"
                        .into(),
                ));
            }
            let rear = Road {
                profile: Some(profile.reseeded(profile.seed + 1_000_000)),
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
    /// The identification method.
    pub method: Method,
    /// The mode's label, by name.
    pub label: String,
    /// The exact mode's frequency, Hz.
    pub exact_frequency_hz: f64,
    /// The exact mode's damping ratio, a fraction of critical.
    pub exact_damping_ratio: f64,
    /// Seeds in which a mode got this label.
    pub found: usize,
    /// Seeds in the campaign.
    pub seeds: u64,
    /// Mean and scatter over seeds of f/f_exact − 1.
    pub mean_frequency_error: f64,
    /// Standard deviation over those seeds of f/f_exact − 1.
    pub frequency_error_sd: f64,
    /// The largest |f/f_exact − 1| of any seed.
    pub max_frequency_error: f64,
    /// Mean over those seeds of ζ/ζ_exact − 1.
    pub mean_damping_error: f64,
    /// The smallest MAC against the exact shape over those seeds (1 when none found the mode).
    pub min_mac: f64,
    /// Share of seeds whose 95 % interval (estimate ±
    /// [`bumpstop_modal::identify::IdentifiedMode::frequency_ci95_hz`]) holds the exact frequency.
    pub coverage: f64,
    /// The seed of the largest |f/f_exact − 1| (none if no seed found the mode).
    pub worst_seed: Option<u64>,
    /// Seeds whose error lies beyond their own 99.9 % interval
    /// ([`bumpstop_modal::identify::IdentifiedMode::frequency_ci999_hz`]).
    pub outside_999: Vec<u64>,
    /// Every seed that found the mode, in seed order: what the figures above summarise.
    pub per_seed: Vec<SeedResult>,
}

/// One seed's identification of one exact mode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeedResult {
    /// The road seed.
    pub seed: u64,
    /// f/f_exact − 1.
    pub frequency_error: f64,
    /// ζ/ζ_exact − 1.
    pub damping_error: f64,
    /// MAC of the identified shape against the exact one (0 where it has none).
    pub mac: f64,
    /// Whether the 95 % interval holds the exact frequency.
    pub covered: bool,
    /// Whether the 99.9 % interval does.
    pub covered_999: bool,
}

/// How one corner parameter's ratio fared over the seeds (road-model fit), against the truth
/// (the campaign's nominal is the scenario's own car, so the truth is 1).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RatioSummary {
    /// e.g. "damper FR".
    pub name: String,
    /// Seeds whose fit gave corner ratios and determined this one (the figures below are over
    /// them).
    pub seeds: usize,
    /// Seeds whose fit did not determine it and held it at nominal
    /// ([`bumpstop_modal::road_model::CornerRatios::undetermined`]).
    pub undetermined: Vec<u64>,
    /// Mean and scatter of ratio − 1.
    pub mean_error: f64,
    /// Standard deviation of ratio − 1.
    pub error_sd: f64,
    /// The largest |ratio − 1|.
    pub max_error: f64,
    /// The seed of that largest.
    pub worst_seed: Option<u64>,
    /// Share of seeds whose 95 % interval holds 1.
    pub coverage: f64,
    /// Seeds whose 99.9 % interval does not.
    pub outside_999: Vec<u64>,
}

/// The scenario on the road of the same class, spectrum and extent generated from `seed`, with
/// the IMU's noise seeded from it too (10 000 + seed).
pub fn seeded(base: &Scenario, seed: u64) -> Result<Scenario, ModalError> {
    let p =
        base.road.profile.as_ref().ok_or_else(|| {
            ModalError::Params("a campaign needs a scenario with a [road]".into())
        })?;
    if let Some(file) = &p.file {
        return Err(ModalError::Params(format!(
            "a seeded campaign draws a road per seed: its scenario's road must be random \
             ([road] class and seed), not the profile of {}",
            file.display()
        )));
    }
    let mut s = base.clone();
    s.road.profile = Some(p.reseeded(seed));
    s.imu.seed = 10_000 + seed;
    Ok(s)
}

/// [`Source::Monitor`]: the scenario simulated and recorded to a scratch MCAP file as `sim
/// --record` writes it, then read by `identify`'s MCAP reader (the monitor run over it).
#[cfg(feature = "render")]
fn monitor_input(
    c: &Campaign,
    s: &Scenario,
    seed: u64,
    cfg: &IdentifyConfig,
) -> Result<bumpstop_modal::identify::CorrelationInput, ModalError> {
    use bumpstop_sensors::sim::source::SimSource;
    use bumpstop_transport::recording::Recorder;
    let failed = |e: String| ModalError::Record(format!("seed {seed}: {e}"));
    let dir = std::env::temp_dir().join(format!("bumpstop-campaign-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| failed(e.to_string()))?;
    let path = dir.join(format!("seed-{seed}.mcap"));
    let topics = bumpstop_transport::topics::Topics::new("bumpstop");
    let record = || -> Result<(), String> {
        let mut source =
            SimSource::new(s, topics.clone(), 90.0, true).map_err(|e| e.to_string())?;
        let mut recorder = Recorder::create(&path).map_err(|e| e.to_string())?;
        let mut messages = Vec::new();
        while source.next_step(&mut messages).map_err(|e| e.to_string())? {
            for m in messages.drain(..) {
                recorder.write_encoded(&m).map_err(|e| e.to_string())?;
            }
        }
        recorder.finish().map(|_| ()).map_err(|e| e.to_string())
    };
    let input = record().and_then(|()| {
        bumpstop_diagnosis::records::mcap_correlations(
            &path,
            "bumpstop",
            c.z_from,
            100.0,
            &c.channels,
            cfg,
        )
        .map_err(|e| format!("{e:#}"))
    });
    let _ = std::fs::remove_file(&path);
    input.map_err(failed)
}

#[cfg(not(feature = "render"))]
fn monitor_input(
    _: &Campaign,
    _: &Scenario,
    _: u64,
    _: &IdentifyConfig,
) -> Result<bumpstop_modal::identify::CorrelationInput, ModalError> {
    Err(ModalError::Params(
        "monitor records need the `render` feature".into(),
    ))
}

/// Identifies the record of scenario `s` (road seed `seed`), labelling against `labels_from`'s
/// reference model.
fn identify_seed(
    c: &Campaign,
    s: &Scenario,
    labels_from: &Scenario,
    seed: u64,
) -> Result<Passes, ModalError> {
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
        fit_road_shape: c.fit_road_shape,
        ..IdentifyConfig::default()
    };
    let input = if c.source == Source::Monitor {
        monitor_input(c, s, seed, &cfg)?
    } else {
        let names: Vec<&str> = c.channels.iter().map(String::as_str).collect();
        let record = record_of(c, s, seed)?
            .select(&names)
            .map_err(|m| ModalError::Params(format!("no channel {m}")))?;
        correlations_of(&record, &cfg)?
    };
    identify_passes(&input, &projection, &labels_from.reference().modes(), &cfg)
}

/// A seed whose road-model fit failed: the campaign goes on without it (the mode counts say
/// how many seeds each method found a mode in), and says why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelFailure {
    /// The road seed.
    pub seed: u64,
    /// Which record of the seed: "healthy" or "faulted" in a fault campaign, else "record".
    pub record: &'static str,
    /// Why it failed, the error's message.
    pub reason: String,
}

/// The passes of a seed, its road-model failure (if any) noted in `failures`. A seed whose
/// record could not be made or read at all (the monitor blind throughout, no car in it) is
/// noted there too and yields no pass: the campaign goes on, the seed counted as uncovered. A
/// campaign set up wrong ([`ModalError::Params`]) stops.
fn passes_noting(
    passes: Result<Passes, ModalError>,
    seed: u64,
    record: &'static str,
    failures: &mut Vec<ModelFailure>,
) -> Result<Vec<Identification>, ModalError> {
    let mut note = |reason: String| {
        failures.push(ModelFailure {
            seed,
            record,
            reason,
        })
    };
    match passes {
        Err(e @ ModalError::Params(_)) => Err(e),
        Err(e) => {
            note(e.to_string());
            Ok(Vec::new())
        }
        Ok(passes) => {
            if let Some(e) = passes.model_failure {
                note(e.to_string());
            }
            Ok(passes.passes)
        }
    }
}

/// How the road-model fit's delay fared over the seeds: relative errors τ̂/τ − 1 against the
/// true wheelbase/speed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DelaySummary {
    /// Seeds whose road-model fit ran.
    pub fitted: usize,
    /// Mean of τ̂/τ − 1 over the fitted seeds.
    pub mean_error: f64,
    /// Standard deviation of τ̂/τ − 1.
    pub error_sd: f64,
    /// The largest |τ̂/τ − 1|.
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
    /// Per method, then per exact mode, how it fared.
    pub modes: Vec<ModeSummary>,
    /// The fitted delay's figures; none when no seed fitted one.
    pub delay: Option<DelaySummary>,
    /// Seeds whose record or road-model fit failed, and why.
    pub model_failures: Vec<ModelFailure>,
    /// Seeds whose road-model fit ended with a corner parameter on the edge of its range
    /// ([`bumpstop_modal::road_model::CornerRatios::at_limit`]).
    pub corners_at_limit: Vec<u64>,
    /// Seeds whose road-model fit stopped at its iteration limit still gaining
    /// ([`bumpstop_modal::road_model::RoadModelFit::converged`]).
    pub unconverged: Vec<u64>,
    /// Seeds whose road-model fit held some corner parameter it could not determine
    /// ([`bumpstop_modal::road_model::CornerRatios::undetermined`]).
    pub corners_undetermined: Vec<u64>,
    /// The road-model fit's corner ratios, springs, dampers, tires, FL … RR.
    pub ratios: Vec<RatioSummary>,
    /// Per seed the road-model fit's residual dispersion.
    pub dispersions: Vec<(u64, f64)>,
}

/// Runs the campaign over roads seeded first_seed … first_seed + seeds − 1.
pub fn run(c: &Campaign) -> Result<CampaignSummary, ModalError> {
    let mut rows = CampaignRows::default();
    let mut exact_modes = Vec::new();
    for seed in c.first_seed..c.first_seed.saturating_add(c.seeds) {
        let s = c.scenario_of(seed)?;
        let exact = s.reference().modes();
        let tau_s = s.vehicle.wheelbase_m / s.speed_mps;
        let passes = identify_seed(c, &s, &s, seed);
        for result in passes_noting(passes, seed, "record", &mut rows.model_failures)? {
            rows.take(seed, result, &exact, tau_s);
        }
        exact_modes = exact;
    }
    let out = mode_summaries(c.seeds, &rows.modes, &exact_modes);
    let delay = delay_summary(&rows.delays);
    Ok(CampaignSummary {
        modes: out,
        delay,
        model_failures: rows.model_failures,
        corners_at_limit: rows.corners_at_limit,
        unconverged: rows.unconverged,
        corners_undetermined: rows
            .ratios
            .iter()
            .filter(|(_, r)| !r.undetermined.is_empty())
            .map(|(seed, _)| *seed)
            .collect(),
        ratios: ratio_summaries(&rows.ratios),
        dispersions: rows.dispersions,
    })
}

/// How one mode's identified change under a fault compares with the exact change, for one
/// method: relative changes f_faulted/f_healthy − 1 (and the same for ζ), healthy and faulted
/// records on the same road and noise seed, both labelled against the healthy car (as a monitor
/// would).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultShift {
    /// The identification method.
    pub method: Method,
    /// The mode's label, by name.
    pub label: String,
    /// The healthy car's exact frequency, Hz.
    pub exact_healthy_hz: f64,
    /// The exact f_faulted/f_healthy − 1.
    pub exact_frequency_shift: f64,
    /// The exact ζ_faulted/ζ_healthy − 1.
    pub exact_damping_shift: f64,
    /// Seeds in which the mode got its label in both records.
    pub found: usize,
    /// Seeds in the campaign.
    pub seeds: u64,
    /// Mean over those seeds of the identified f_faulted/f_healthy − 1.
    pub mean_frequency_shift: f64,
    /// Standard deviation over those seeds of the identified f_faulted/f_healthy − 1.
    pub frequency_shift_sd: f64,
    /// Mean over those seeds of the identified ζ_faulted/ζ_healthy − 1.
    pub mean_damping_shift: f64,
    /// Share of those seeds whose identified frequency change has the exact change's sign.
    pub sign_agreement: f64,
}

/// A fault campaign's outcome: per mode and method, and the seeds whose road-model fit failed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultCampaign {
    /// Per method, then per mode of both cars, the changes.
    pub shifts: Vec<FaultShift>,
    /// Seeds whose record or road-model fit failed, and which record.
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
    for seed in c.first_seed..c.first_seed.saturating_add(c.seeds) {
        let healthy = c.scenario_of(seed)?;
        let mut faulted = healthy.clone();
        faulted.faults.push(fault);
        let before = identify_seed(c, &healthy, &healthy, seed);
        let before = passes_noting(before, seed, "healthy", &mut model_failures)?;
        let after = identify_seed(c, &faulted, &healthy, seed);
        let after = passes_noting(after, seed, "faulted", &mut model_failures)?;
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
            let (mean, sd) = bumpstop_modal::stats::mean_and_sd(r.iter().map(|r| r.2));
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

#[cfg(test)]
mod tests;
