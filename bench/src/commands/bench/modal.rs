//! Accuracy campaigns of modal identification (`bench modal`).

use super::*;

/// Accuracy campaign: identification on the reference model's responses to seeded roads.
fn modal_fault(
    args: &crate::cli::BenchModalArgs,
    campaign: &bumpstop_harness::modal_validation::Campaign,
    fault: bumpstop_models::Fault,
    channels: &[String],
    out: &mut dyn Write,
) -> Result<()> {
    let campaign_result = bumpstop_harness::modal_validation::fault_shifts(campaign, fault)?;
    let rows = campaign_result.shifts;
    let name = args.fault.as_deref().unwrap_or_default();
    if args.json {
        let v = serde_json::json!({ "fault": name, "channels": channels, "shifts": rows, "model_failures": campaign_result.model_failures });
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "fault {name}: healthy vs faulted on the same {}",
        campaign_line(args, channels)
    )?;
    writeln!(
        out,
        "{:<15} {:<13} {:>9} {:>10} {:>7} {:>11} {:>9} {:>6} {:>10} {:>10}",
        "method",
        "mode",
        "exact Hz",
        "exact Δf",
        "found",
        "mean Δf",
        "Δf sd",
        "sign",
        "exact Δζ",
        "mean Δζ"
    )?;
    for r in rows {
        let pct = |v: f64| format!("{:+.2}%", 100.0 * v);
        let (mean, sd, sign, dz) = if r.found == 0 {
            ("-".into(), "-".into(), "-".into(), "-".into())
        } else {
            (
                pct(r.mean_frequency_shift),
                format!("{:.2}%", 100.0 * r.frequency_shift_sd),
                format!("{:.2}", r.sign_agreement),
                pct(r.mean_damping_shift),
            )
        };
        writeln!(
            out,
            "{:<15} {:<13} {:>9.3} {:>10} {:>4}/{:<2} {:>11} {:>9} {:>6} {:>10} {:>10}",
            method_name(r.method),
            r.label,
            r.exact_healthy_hz,
            pct(r.exact_frequency_shift),
            r.found,
            r.seeds,
            mean,
            sd,
            sign,
            pct(r.exact_damping_shift),
            dz
        )?;
    }
    model_failures(&campaign_result.model_failures, out)
}

pub(super) fn run(args: &crate::cli::BenchModalArgs, out: &mut dyn Write) -> Result<()> {
    let (campaign, channels) = campaign(args)?;
    if let Some(text) = &args.fault {
        let fault = bumpstop_models::Fault::parse(text, &campaign.scenario.vehicle, "--fault")?;
        return modal_fault(args, &campaign, fault, &channels, out);
    }
    let summary = bumpstop_harness::modal_validation::run(&campaign)?;
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "channels": channels,
                "modes": summary.modes,
                "delay": summary.delay,
                "model_failures": summary.model_failures,
                "corners_at_limit": summary.corners_at_limit,
                "unconverged": summary.unconverged,
                "corners_undetermined": summary.corners_undetermined,
                "ratios": summary.ratios,
                "dispersions": summary.dispersions
            }))?
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "modal identification on {}",
        campaign_line(args, &channels)
    )?;
    print_modes(&summary.modes, out)?;
    print_road_model(&summary, campaign.seeds, out)?;
    model_failures(&summary.model_failures, out)
}

/// The campaign the flags ask for, checked, and its channel set.
fn campaign(
    args: &crate::cli::BenchModalArgs,
) -> Result<(bumpstop_harness::modal_validation::Campaign, Vec<String>)> {
    use bumpstop_models::channels::{CAMERA_RIGID_BODY, CORNER_ACCELERATIONS};

    use crate::cli::ChannelSetArg;
    use bumpstop_harness::modal_validation::Campaign;
    if !(args.duration_s.is_finite()
        && args.duration_s > 0.0
        && args.speed_kmh.is_finite()
        && args.speed_kmh > 0.0)
    {
        anyhow::bail!("--duration-s and --speed-kmh: expected numbers > 0");
    }
    if !(args.speed_error.is_finite() && args.speed_error.abs() < 0.5) {
        anyhow::bail!(
            "--speed-error: expected a fraction between -0.5 and 0.5, got {}",
            args.speed_error
        );
    }
    if args.seeds == 0 {
        anyhow::bail!("--seeds: expected at least 1");
    }
    let seeds = seed_count(args);
    let channels: Vec<String> = match args.channels {
        ChannelSetArg::Corners => CORNER_ACCELERATIONS.iter().map(|s| s.to_string()).collect(),
        ChannelSetArg::Camera => CAMERA_RIGID_BODY.iter().map(|s| s.to_string()).collect(),
        ChannelSetArg::CameraRates => bumpstop_models::channels::CAMERA_WITH_RATES
            .iter()
            .map(|s| s.to_string())
            .collect(),
    };
    let campaign = Campaign {
        scenario: campaign_scenario(args)?,
        seeds,
        first_seed: args.first_seed,
        noise_fraction: args.noise,
        channels: channels.clone(),
        fit_delay: !args.fixed_delay,
        fit_road_shape: !args.iso_road,
        z_from: args.z_from.into(),
        speed_error: args.speed_error,
        source: match args.source {
            crate::cli::SourceArg::Reference => {
                bumpstop_harness::modal_validation::Source::Reference
            }
            crate::cli::SourceArg::Mujoco => bumpstop_harness::modal_validation::Source::Mujoco,
            crate::cli::SourceArg::IndependentRear => {
                bumpstop_harness::modal_validation::Source::IndependentRear
            }
            crate::cli::SourceArg::Monitor => bumpstop_harness::modal_validation::Source::Monitor,
        },
        road_files: args.road_file.clone(),
    };
    // Every road file read and checked before the first record is made.
    for seed in campaign.first_seed..campaign.first_seed + campaign.seeds {
        campaign.scenario_of(seed)?;
    }
    Ok((campaign, channels))
}

/// One row per method and mode: found, frequency error, coverage, damping error, MAC.
fn print_modes(
    rows: &[bumpstop_harness::modal_validation::ModeSummary],
    out: &mut dyn Write,
) -> Result<()> {
    writeln!(
        out,
        "{:<15} {:<13} {:>9} {:>7} {:>12} {:>9} {:>9} {:>6} {:>9} {:>12} {:>8}",
        "method",
        "mode",
        "exact Hz",
        "found",
        "mean f err",
        "f err sd",
        "max |err|",
        "(seed)",
        "coverage",
        "mean ζ err",
        "min MAC"
    )?;
    for r in rows {
        if r.found == 0 {
            writeln!(
                out,
                "{:<15} {:<13} {:>9.3} {:>4}/{:<2} {:>12} {:>9} {:>9} {:>6} {:>9.2} {:>12} {:>8}",
                method_name(r.method),
                r.label,
                r.exact_frequency_hz,
                0,
                r.seeds,
                "-",
                "-",
                "-",
                "-",
                0.0,
                "-",
                "-"
            )?;
            continue;
        }
        writeln!(
            out,
            "{:<15} {:<13} {:>9.3} {:>4}/{:<2} {:>11.2}% {:>8.2}% {:>8.2}% {:>6} {:>9.2} {:>11.1}% {:>8.3}",
            method_name(r.method),
            r.label,
            r.exact_frequency_hz,
            r.found,
            r.seeds,
            r.mean_frequency_error * 100.0,
            r.frequency_error_sd * 100.0,
            r.max_frequency_error * 100.0,
            r.worst_seed.map_or("-".into(), |s| format!("({s})")),
            r.coverage,
            r.mean_damping_error * 100.0,
            r.min_mac
        )?;
    }
    Ok(())
}

/// The road-model fit's rear delay, corner ratios, dispersion and the seeds it could not explain.
fn print_road_model(
    summary: &bumpstop_harness::modal_validation::CampaignSummary,
    seed_count: u64,
    out: &mut dyn Write,
) -> Result<()> {
    if let Some(d) = &summary.delay {
        writeln!(
            out,
            "road-model rear delay (fitted in {}/{} seeds): error {:+.4} % mean, {:.4} % sd, \
             {:.4} % worst; over its standard error RMS {:.2}, coverage {:.2}; {} on the edge \
             of its range",
            d.fitted,
            seed_count,
            d.mean_error * 100.0,
            d.error_sd * 100.0,
            d.max_error * 100.0,
            d.rms_standardised_error,
            d.coverage,
            d.at_limit
        )?;
    }
    let seeds = |list: &[u64]| {
        format!(
            "{} of {} seeds ({})",
            list.len(),
            seed_count,
            list.iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    if !summary.corners_at_limit.is_empty() {
        writeln!(
            out,
            "road-model corner parameters on the edge of their range in {}: the model does not \
             explain those records",
            seeds(&summary.corners_at_limit)
        )?;
    }
    if !summary.unconverged.is_empty() {
        writeln!(
            out,
            "road-model fit stopped at its iteration limit before converging in {}",
            seeds(&summary.unconverged)
        )?;
    }
    if !summary.corners_undetermined.is_empty() {
        writeln!(
            out,
            "road-model fit held corner parameters the record does not determine in {} (the \
             ratios below leave them out)",
            seeds(&summary.corners_undetermined)
        )?;
    }
    for (i, r) in summary.ratios.iter().enumerate() {
        if i == 0 {
            writeln!(
                out,
                "road-model corner ratios (truth 1): {:<10} {:>9} {:>8} {:>9} {:>6} {:>9} {:>11} {:>5}",
                "parameter",
                "mean err",
                "sd",
                "max |err|",
                "(seed)",
                "coverage",
                "out 99.9 %",
                "held"
            )?;
        }
        writeln!(
            out,
            "{:>35} {:<10} {:>8.2}% {:>7.2}% {:>8.2}% {:>6} {:>9.2} {:>11} {:>5}",
            "",
            r.name,
            r.mean_error * 100.0,
            r.error_sd * 100.0,
            r.max_error * 100.0,
            r.worst_seed.map_or("-".into(), |s| format!("({s})")),
            r.coverage,
            r.outside_999.len(),
            r.undetermined.len()
        )?;
    }
    if !summary.dispersions.is_empty() {
        let d: Vec<f64> = summary.dispersions.iter().map(|d| d.1).collect();
        let (lo, hi) = d
            .iter()
            .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(*v), hi.max(*v)));
        let mut sorted = d.clone();
        sorted.sort_by(f64::total_cmp);
        writeln!(
            out,
            "road-model residual dispersion: median {:.2}, range {lo:.2}–{hi:.2}",
            sorted[sorted.len() / 2]
        )?;
    }
    let outside: Vec<String> = summary
        .modes
        .iter()
        .filter(|m| {
            m.method == bumpstop_modal::identify::Method::RoadModel && !m.outside_999.is_empty()
        })
        .map(|m| format!("{} {:?}", m.label, m.outside_999))
        .collect();
    if !outside.is_empty() {
        writeln!(
            out,
            "seeds outside their own 99.9 % interval: {}",
            outside.join("; ")
        )?;
    }
    Ok(())
}

/// One line per seed whose road-model fit failed (the campaign went on without it).
fn model_failures(
    failures: &[bumpstop_harness::modal_validation::ModelFailure],
    out: &mut dyn Write,
) -> Result<()> {
    for f in failures {
        writeln!(
            out,
            "road-model fit failed on seed {} ({}): {}",
            f.seed, f.record, f.reason
        )?;
    }
    Ok(())
}

/// The campaign's scenario: `--scenario`'s (its road regenerated for `--speed-kmh` ×
/// `--duration-s`), or a class-B road.
fn campaign_scenario(args: &crate::cli::BenchModalArgs) -> Result<bumpstop_models::Scenario> {
    use bumpstop_models::Scenario;
    if !args.road_file.is_empty() {
        // The files are the roads: the scenario gives the car, its sensors and the drive.
        let mut s = match &args.scenario {
            Some(path) => Scenario::load(path)?,
            None => Scenario::from_toml(
                &format!(
                    "speed_kmh = {}\nduration_s = {}\n",
                    args.speed_kmh, args.duration_s
                ),
                "bench modal",
            )?,
        };
        s.speed_mps = args.speed_kmh / 3.6;
        s.duration_s = args.duration_s;
        return Ok(s);
    }
    let Some(path) = &args.scenario else {
        return Ok(Scenario::from_toml(
            &format!(
                "speed_kmh = {}\nduration_s = {}\n[road]\nclass = \"B\"\nseed = 1\n",
                args.speed_kmh, args.duration_s
            ),
            "bench modal",
        )?);
    };
    let mut s = Scenario::load(path)?;
    let Some(p) = s.road.profile.clone() else {
        anyhow::bail!(
            "{}: a campaign needs a scenario with a [road]",
            path.display()
        );
    };
    if let Some(file) = &p.file {
        anyhow::bail!(
            "{}: a seeded campaign draws a road per seed: its scenario's road must be random \
             ([road] class and seed), not the profile of {}",
            path.display(),
            file.display()
        );
    }
    s.speed_mps = args.speed_kmh / 3.6;
    s.duration_s = args.duration_s;
    // Long enough for the run plus the cameras' look-ahead, as the scenario's own.
    s.road.profile = Some(bumpstop_models::road::RandomProfile::generate_shaped(
        p.class,
        p.spectrum,
        p.seed,
        p.start_m,
        s.speed_mps * s.duration_s + 60.0,
        p.step_m,
    ));
    Ok(s)
}

/// The campaign's records: one per road file, else --seeds.
fn seed_count(args: &crate::cli::BenchModalArgs) -> u64 {
    match args.road_file.len() {
        0 => args.seeds,
        n => n as u64,
    }
}

fn campaign_line(args: &crate::cli::BenchModalArgs, channels: &[String]) -> String {
    let road = match (args.road_file.as_slice(), &args.scenario) {
        ([], None) => "class-B roads".into(),
        ([], Some(p)) => format!("roads of {}", p.display()),
        (files, _) => format!(
            "road files ({})",
            files
                .iter()
                .map(|f| f.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let seeds = seed_count(args);
    format!(
        "{seeds} {road} (seeds {}–{}, {:?} records), {} s at {} km/h, {} % noise, channels {}{}{}",
        args.first_seed,
        args.first_seed.saturating_add(seeds - 1),
        args.source,
        args.duration_s,
        args.speed_kmh,
        args.noise * 100.0,
        channels.join(", "),
        if args.fixed_delay {
            ", rear delay held at wheelbase/speed"
        } else {
            ""
        },
        if args.speed_error != 0.0 {
            format!(", told the speed {:+} % off", args.speed_error * 100.0)
        } else {
            String::new()
        }
    )
}

/// A method's name as the JSON spells it (`plain`, `road-corrected`, `road-model`).
fn method_name(method: bumpstop_modal::identify::Method) -> String {
    serde_json::to_value(method)
        .ok()
        .and_then(|v| v.as_str().map(String::from))
        .unwrap_or_default()
}
