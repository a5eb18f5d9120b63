//! A campaign summed up: the seeds' passes gathered row by row, then per mode and method, the
//! fitted delay and the road-model fit's corner ratios over the seeds.

use super::*;

/// What a campaign's identifications gave, seed by seed, before it is summed up.
#[derive(Default)]
pub(super) struct CampaignRows {
    /// Each labelled mode found: its method, label and errors against the exact mode.
    pub(super) modes: Vec<(Method, ModeLabel, SeedResult)>,
    /// Each fitted delay: τ̂/τ − 1, its standard error over τ, whether it is on its range's edge.
    pub(super) delays: Vec<(f64, f64, bool)>,
    /// Seeds whose record or road-model fit failed.
    pub(super) model_failures: Vec<ModelFailure>,
    /// Seeds whose fit put a corner parameter on the edge of its range.
    pub(super) corners_at_limit: Vec<u64>,
    /// Seeds whose fit stopped at its iteration limit.
    pub(super) unconverged: Vec<u64>,
    /// Each fit's corner ratios, by seed.
    pub(super) ratios: Vec<(u64, bumpstop_modal::road_model::CornerRatios)>,
    /// Each fit's residual dispersion, by seed.
    pub(super) dispersions: Vec<(u64, f64)>,
}

impl CampaignRows {
    /// Takes one pass of `seed`: its road-model figures and each labelled mode against the
    /// `exact` one; `tau_s` is the true rear delay.
    pub(super) fn take(
        &mut self,
        seed: u64,
        result: Identification,
        exact: &[bumpstop_models::Mode],
        tau_s: f64,
    ) {
        if result
            .corner_ratios
            .as_ref()
            .is_some_and(|r| !r.at_limit.is_empty())
        {
            self.corners_at_limit.push(seed);
        }
        if result.converged == Some(false) {
            self.unconverged.push(seed);
        }
        if let Some(d) = result.fitted_delay {
            self.delays
                .push((d.delay_s / tau_s - 1.0, d.std_s / tau_s, d.at_limit));
        }
        if let Some(r) = &result.corner_ratios {
            self.ratios.push((seed, r.clone()));
        }
        if let Some(d) = result.residual_dispersion {
            self.dispersions.push((seed, d));
        }
        for m in &result.modes {
            let Some(label) = m.label else { continue };
            let e = exact
                .iter()
                .find(|e| e.label == label)
                .expect("labels come from the exact modes");
            let miss = (m.frequency_hz - e.frequency_hz).abs();
            let covered = miss <= m.frequency_ci95_hz;
            let covered_999 = miss <= m.frequency_ci999_hz;
            self.modes.push((
                result.method,
                label,
                SeedResult {
                    seed,
                    frequency_error: m.frequency_hz / e.frequency_hz - 1.0,
                    damping_error: m.damping_ratio / e.damping_ratio - 1.0,
                    mac: m.mac_to_reference.unwrap_or(0.0),
                    covered,
                    covered_999,
                },
            ));
        }
    }
}

/// Per method, then per exact mode, how the mode fared over the campaign's `seeds`.
pub(super) fn mode_summaries(
    seeds: u64,
    rows: &[(Method, ModeLabel, SeedResult)],
    exact_modes: &[bumpstop_models::Mode],
) -> Vec<ModeSummary> {
    let mut out = Vec::new();
    for method in Method::ALL {
        for e in exact_modes {
            let r: Vec<&SeedResult> = rows
                .iter()
                .filter(|r| r.0 == method && r.1 == e.label)
                .map(|r| &r.2)
                .collect();
            let n = r.len().max(1) as f64;
            let (mean, sd) =
                bumpstop_modal::stats::mean_and_sd(r.iter().map(|r| r.frequency_error));
            let worst = r
                .iter()
                .max_by(|a, b| a.frequency_error.abs().total_cmp(&b.frequency_error.abs()));
            out.push(ModeSummary {
                method,
                label: e.label.name(),
                exact_frequency_hz: e.frequency_hz,
                exact_damping_ratio: e.damping_ratio,
                found: r.len(),
                seeds,
                mean_frequency_error: mean,
                frequency_error_sd: sd,
                max_frequency_error: worst.map_or(0.0, |w| w.frequency_error.abs()),
                mean_damping_error: r.iter().map(|r| r.damping_error).sum::<f64>() / n,
                min_mac: r.iter().map(|r| r.mac).fold(1.0, f64::min),
                coverage: r.iter().filter(|r| r.covered).count() as f64 / seeds as f64,
                worst_seed: worst.map(|w| w.seed),
                outside_999: r
                    .iter()
                    .filter(|r| !r.covered_999)
                    .map(|r| r.seed)
                    .collect(),
                per_seed: r.into_iter().cloned().collect(),
            });
        }
    }
    out
}

/// The fitted delays' figures (see [`CampaignRows::delays`]); none when no seed fitted one.
pub(super) fn delay_summary(delays: &[(f64, f64, bool)]) -> Option<DelaySummary> {
    (!delays.is_empty()).then(|| {
        let n = delays.len() as f64;
        let (mean, sd) = bumpstop_modal::stats::mean_and_sd(delays.iter().map(|d| d.0));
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
    })
}

/// The twelve corner ratios' figures over the seeds' fits (the truth is 1).
pub(super) fn ratio_summaries(
    rows: &[(u64, bumpstop_modal::road_model::CornerRatios)],
) -> Vec<RatioSummary> {
    if rows.is_empty() {
        return Vec::new();
    }
    (0..12)
        .map(|i| {
            let name = bumpstop_modal::road_model::corner_parameter_name(i);
            let held = |r: &bumpstop_modal::road_model::CornerRatios| r.held()[i];
            let values: Vec<(u64, f64, [f64; 2], [f64; 2])> = rows
                .iter()
                .filter(|(_, r)| !held(r))
                .map(|(seed, r)| {
                    let (v, ci, ci999) = match i / 4 {
                        0 => (r.spring, r.spring_ci95, r.spring_ci999),
                        1 => (r.damper, r.damper_ci95, r.damper_ci999),
                        _ => (r.tire, r.tire_ci95, r.tire_ci999),
                    };
                    (*seed, v[i % 4], ci[i % 4], ci999[i % 4])
                })
                .collect();
            let (mean, sd) = bumpstop_modal::stats::mean_and_sd(values.iter().map(|v| v.1 - 1.0));
            let worst = values
                .iter()
                .max_by(|a, b| (a.1 - 1.0).abs().total_cmp(&(b.1 - 1.0).abs()));
            let outside_999 = values
                .iter()
                .filter(|(_, _, _, [lo, hi])| !(*lo <= 1.0 && 1.0 <= *hi))
                .map(|v| v.0)
                .collect();
            RatioSummary {
                undetermined: rows
                    .iter()
                    .filter(|(_, r)| held(r))
                    .map(|(seed, _)| *seed)
                    .collect(),
                name,
                seeds: values.len(),
                mean_error: mean,
                error_sd: sd,
                max_error: worst.map_or(0.0, |w| (w.1 - 1.0).abs()),
                worst_seed: worst.map(|w| w.0),
                coverage: values
                    .iter()
                    .filter(|(_, _, [lo, hi], _)| *lo <= 1.0 && 1.0 <= *hi)
                    .count() as f64
                    / values.len().max(1) as f64,
                outside_999,
            }
        })
        .collect()
}
