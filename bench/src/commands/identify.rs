//! `bumpstop identify`: ACS-SSI on a channel record, plain and (with the speed) road-corrected.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Result, bail};
use bumpstop_models::channels::ChannelRole;
use bumpstop_models::{FullCar, VehicleParams};

use crate::cli::IdentifyArgs;
use bumpstop_diagnosis::speed::DriveSpeed;
use bumpstop_modal::identify::{Identification, IdentifyConfig, Method, Passes, identify_passes};
use bumpstop_modal::labels::Projection;
use bumpstop_modal::road::RoadKinematics;
use bumpstop_modal::ssi::SsiParams;

pub fn run(args: &IdentifyArgs, out: &mut dyn Write) -> Result<()> {
    let (cfg, car, projection, speed) = setup(args)?;
    let input =
        bumpstop_diagnosis::records::correlations(&args.input, &args.read.record_read(), &cfg)?;
    let Passes {
        passes: results,
        model_failure,
        ..
    } = identify_passes(&input, &projection, &car.modes(), &cfg)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.input.display()))?;
    // A failed road-model fit fails the command, after the SSI passes are written out.
    let failed = |e: &bumpstop_modal::ModalError| {
        anyhow::anyhow!(
            "{}: the road-model fit failed (the SSI passes above stand): {e}",
            args.input.display()
        )
    };
    let written = if args.no_plots {
        Vec::new()
    } else {
        write_plots(args, &results, &input.roles())?
    };
    if args.json {
        let passes: Vec<serde_json::Value> = results.iter().map(|r| serde_json::json!({ "method": r.method, "channels": r.channels, "segments": r.segments, "modes": r.modes, "corner_ratios": r.corner_ratios, "residual_dispersion": r.residual_dispersion, "fitted_delay": r.fitted_delay, "fitted_road": r.fitted_road, "converged": r.converged, "skipped_orders": r.skipped_orders })).collect();
        // The headline: the road-model fit where it ran (the most accurate), else plain ACS-SSI.
        let best = results
            .iter()
            .find(|r| r.method == Method::RoadModel)
            .unwrap_or(&results[0]);
        writeln!(
            out,
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({ "method": best.method, "modes": best.modes, "speed": speed, "passes": passes, "road_model_error": model_failure.as_ref().map(ToString::to_string) })
            )?
        )?;
        return model_failure.as_ref().map_or(Ok(()), |e| Err(failed(e)));
    }
    for p in &written {
        writeln!(out, "wrote {}", p.display())?;
    }
    match &speed {
        Some(s) => writeln!(out, "{}", s.describe())?,
        None => writeln!(
            out,
            "no speed given or recorded: plain ACS-SSI only (--speed-kmh adds the road passes)"
        )?,
    }
    for r in &results {
        print_pass(r, args, speed.as_ref(), out)?;
    }
    model_failure.as_ref().map_or(Ok(()), |e| Err(failed(e)))
}

/// The identification the flags ask for: its configuration, the preset's car, where the
/// camera sits on it, and the speed (given, else recorded; none for a record without one).
fn setup(args: &IdentifyArgs) -> Result<(IdentifyConfig, FullCar, Projection, Option<DriveSpeed>)> {
    let vehicle = VehicleParams::preset_in(&args.read.preset, "--preset")?;
    bumpstop_diagnosis::records::regular_file(&args.input)?;
    let speed = match args.speed_kmh {
        Some(v) if v.is_finite() && v > 0.0 => Some(DriveSpeed::given(v)?),
        Some(v) => bail!("--speed-kmh: expected a speed > 0, got {v}"),
        None => DriveSpeed::in_record(&args.input, &args.read.namespace)?,
    };
    if speed.is_none() && (args.fixed_delay || args.iso_road) {
        bail!(
            "{}: the record holds no speed: give --speed-kmh",
            if args.fixed_delay {
                "--fixed-delay"
            } else {
                "--iso-road"
            }
        );
    }
    let road = speed.as_ref().map(|s| RoadKinematics {
        speed_mps: s.kmh / 3.6,
        wheelbase_m: vehicle.wheelbase_m,
    });
    let cfg = IdentifyConfig {
        ssi: SsiParams {
            block_rows: args.block_rows,
            max_order: args.max_order,
            ..SsiParams::default()
        },
        segment_s: args.segment_s,
        road,
        fit_delay: !args.fixed_delay,
        fit_road_shape: !args.iso_road,
        ..IdentifyConfig::default()
    };
    let car = FullCar::new(&vehicle, &[]);
    let camera = bumpstop_models::CameraRig::default();
    let projection = Projection {
        car: car.clone(),
        camera_x_m: camera.mount(&vehicle).x_m,
    };
    Ok((cfg, car, projection, speed))
}

/// Each pass's stabilisation diagram and mode shapes as PNGs in `--plots` (default: beside the
/// input); the files written.
fn write_plots(
    args: &IdentifyArgs,
    results: &[Identification],
    roles: &[ChannelRole],
) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    let dir = args
        .plots
        .clone()
        .unwrap_or_else(|| args.input.with_extension("plots"));
    std::fs::create_dir_all(&dir)
        .map_err(|e| anyhow::anyhow!("{}: cannot create the plot folder: {e}", dir.display()))?;
    for r in results {
        let method = serde_json::to_value(r.method)?
            .as_str()
            .unwrap_or("pass")
            .to_string();
        if !r.bands.is_empty() {
            let diagram = dir.join(format!("stabilisation-{method}.png"));
            bumpstop_harness::plots::stabilisation_diagram(&diagram, r)?;
            written.push(diagram);
        }
        let shapes = dir.join(format!("mode-shapes-{method}.png"));
        bumpstop_harness::plots::mode_shapes(&shapes, r, roles)?;
        written.push(shapes);
    }
    Ok(written)
}

/// One pass as text: what it ran on, the fit's corner ratios, delay, road and dispersion where
/// it has them, then its modes.
fn print_pass(
    r: &Identification,
    args: &IdentifyArgs,
    speed: Option<&DriveSpeed>,
    out: &mut dyn Write,
) -> Result<()> {
    let (unit, length) = match r.method {
        Method::RoadModel => ("Welch windows", IdentifyConfig::default().model_segment_s),
        _ => ("segments", args.segment_s),
    };
    writeln!(
        out,
        "{} on {} ({} {unit} of {length} s): {} modes",
        r.method.describe(),
        r.channels.join(", "),
        r.segments,
        r.modes.len()
    )?;
    if let Some(c) = &r.corner_ratios {
        print_corner_ratios(c, out)?;
    }
    if !r.skipped_orders.is_empty() {
        let orders: Vec<String> = r.skipped_orders.iter().map(ToString::to_string).collect();
        writeln!(
            out,
            "model orders {} left out: no eigenvalue solver converged on them (the \
             stabilisation diagram goes on without them)",
            orders.join(", ")
        )?;
    }
    if r.converged == Some(false) {
        writeln!(
            out,
            "the fit stopped at its limit of {} iterations before converging: its result is \
             where it stopped, not an optimum",
            bumpstop_modal::road_model::MAX_ITERATIONS
        )?;
    }
    if let Some(d) = &r.fitted_delay {
        print_delay(d, speed, out)?;
    }
    if let Some(road) = &r.fitted_road {
        writeln!(out, "{}", describe_road(road))?;
    }
    if let Some(d) = r.residual_dispersion {
        writeln!(
            out,
            "residual dispersion {d:.2} (1 when the model explains the spectra within their \
             scatter; a wrong car, a speed beyond the delay's reach or held wrong, or \
             measurement errors other than white noise raise it)"
        )?;
    }
    print_modes(&r.modes, out)
}

/// The fit's corner parameters against nominal, and those it stopped on the edge of their
/// range.
fn print_corner_ratios(
    c: &bumpstop_modal::road_model::CornerRatios,
    out: &mut dyn Write,
) -> Result<()> {
    let fmt = |v: &[f64; 4]| {
        v.iter()
            .map(|x| format!("{x:.3}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    writeln!(
        out,
        "corner parameters / nominal (FL FR RL RR): spring {}, damper {}, tire {}",
        fmt(&c.spring),
        fmt(&c.damper),
        fmt(&c.tire)
    )?;
    if !c.undetermined.is_empty() {
        writeln!(
            out,
            "not determined by this record (a 95 % interval wider than a factor of 2), held at nominal while \
             the rest were fitted: {} — a diagnosis does not test them",
            c.undetermined.join(", ")
        )?;
    }
    if !c.at_limit.is_empty() {
        writeln!(
            out,
            "on the edge of their range (×{} either way), where the fit was stopped: {} — \
             the model does not explain these spectra (check --speed-kmh, --preset and \
             the channels)",
            bumpstop_modal::road_model::MAX_RATIO,
            c.at_limit.join(", ")
        )?;
    }
    Ok(())
}

/// The fitted rear delay and the speed it implies, against the record's.
fn print_delay(
    d: &bumpstop_modal::road_model::FittedDelay,
    speed: Option<&DriveSpeed>,
    out: &mut dyn Write,
) -> Result<()> {
    writeln!(
        out,
        "rear delay {:.5} s ± {:.5} (from the speed {:.5} s): wheelbase / delay = {:.3} ± {:.3} \
         km/h (the record's {:.3})",
        d.delay_s,
        d.std_s,
        d.given_s,
        d.speed_mps * 3.6,
        d.speed_std_mps * 3.6,
        speed.map_or(f64::NAN, |s| s.kmh)
    )?;
    if d.speed_disagrees && !d.at_limit {
        writeln!(
            out,
            "the speed the delay implies is {:+.1} % off the record's speed (more than {:.0} %): \
             that speed is wrong, or the drive's speed changed",
            (d.given_s / d.delay_s - 1.0) * 100.0,
            bumpstop_modal::road_model::SPEED_DISAGREEMENT * 100.0
        )?;
    }
    if d.at_limit {
        writeln!(
            out,
            "the delay ended on the edge of its range (±{:.0} % of wheelbase/speed): the \
             record's speed is that far off, or the model does not fit these spectra",
            (bumpstop_modal::road_model::MAX_DELAY_RATIO - 1.0) * 100.0
        )?;
    }
    Ok(())
}

/// The modes' table: label, frequency, damping with their spreads, MAC and pole count.
fn print_modes(
    modes: &[bumpstop_modal::identify::IdentifiedMode],
    out: &mut dyn Write,
) -> Result<()> {
    writeln!(
        out,
        "{:<14} {:>10} {:>9} {:>8} {:>8} {:>6} {:>6}",
        "label", "f [Hz]", "±std", "zeta", "±std", "MAC", "poles"
    )?;
    for m in modes {
        writeln!(
            out,
            "{:<14} {:>10.4} {:>9.4} {:>8.4} {:>8.4} {:>6} {:>6}",
            m.label.map_or("-".to_string(), |l| l.name()),
            m.frequency_hz,
            m.frequency_std_hz,
            m.damping_ratio,
            m.damping_std,
            m.mac_to_reference.map_or("-".into(), |v| format!("{v:.3}")),
            m.poles_in_cluster
        )?;
    }
    Ok(())
}

/// One line on the fitted road spectrum, as a road description gives it.
fn describe_road(road: &bumpstop_modal::road_model::FittedRoad) -> String {
    let mut line = match (road.waviness_low, road.break_hz, road.break_cycles_per_m) {
        (Some(low), Some(hz), Some(n)) => format!(
            "road spectrum: waviness {:.2} above a break at {hz:.2} Hz ({n:.3} cycles/m), {low:.2} \
             below it (ISO 8608: 2)",
            road.waviness
        ),
        _ => format!(
            "road spectrum: waviness {:.2} at {} Hz, curvature {:+.2} (ISO 8608: 2, 0)",
            road.waviness,
            bumpstop_modal::road_model::ROAD_SHAPE_PIVOT_HZ,
            road.curvature.unwrap_or(0.0)
        ),
    };
    line.push_str(&format!(
        "; left–right coherence {:.2} (independent tracks: 0)",
        road.coherence
    ));
    if !road.at_limit.is_empty() {
        line.push_str(&format!(
            "; on the edge of its range: {}",
            road.at_limit.join(", ")
        ));
    }
    line
}
