//! `bumpstop export mjcf`: the MuJoCo scene of a scenario, checked by MuJoCo's own loader
//! (with the `sim` feature) before it is written.

use std::io::Write;

use anyhow::Result;
use bumpstop_models::{Scenario, mjcf};

use crate::cli::{ExportCalibrationViewsArgs, ExportCommand, ExportMjcfArgs, ExportRoadArgs};
use bumpstop_diagnosis::output::write_atomically;

pub fn run(command: &ExportCommand, out: &mut dyn Write) -> Result<()> {
    match command {
        ExportCommand::Mjcf(args) => mjcf_file(args, out),
        ExportCommand::Euroc(args) => bumpstop_harness::euroc::export(
            &bumpstop_harness::euroc::ExportRequest {
                input: args.input.clone(),
                output: args.output.clone(),
                namespace: args.namespace.clone(),
            },
            out,
        ),
        ExportCommand::Road(args) => road_file(args, out),
        ExportCommand::CalibrationViews(args) => calibration_views(args, out),
    }
}

fn calibration_views(args: &ExportCalibrationViewsArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_harness::calibration_views::{SetSpec, make};
    if args.views < bumpstop_harness::calibration::MIN_PAIRS {
        anyhow::bail!(
            "--views {}: a calibration needs at least {}",
            args.views,
            bumpstop_harness::calibration::MIN_PAIRS
        );
    }
    let spec = SetSpec {
        whole_views: args.views,
        partial_views: args.partial,
        ..SetSpec::new(args.lens.family(), args.seed)
    };
    let set = make(&spec);
    set.write(&args.output)?;
    writeln!(
        out,
        "wrote {} ({} stereo views: {} whole, {} partial, 1 unsynchronised; {} lens, seed {}; baseline {:.2} mm; truth in truth.json)",
        args.output.display(),
        set.views.len(),
        args.views,
        args.partial,
        spec.lens.name(),
        args.seed,
        set.rig.baseline_m() * 1e3
    )?;
    Ok(())
}

fn road_file(args: &ExportRoadArgs, out: &mut dyn Write) -> Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    let Some(profile) = &scenario.road.profile else {
        anyhow::bail!(
            "--scenario {}: its road has no random profile ([road] class); nothing to write",
            args.scenario.display()
        );
    };
    let file = bumpstop_models::road::profile_file::ProfileFile::from(profile);
    write_atomically(&args.output, file.csv().as_bytes())?;
    writeln!(
        out,
        "wrote {} ({} samples every {} m, class {:?}, scenario {})",
        args.output.display(),
        file.left_m.len(),
        file.step_m,
        profile.class,
        scenario.name
    )?;
    Ok(())
}

fn mjcf_file(args: &ExportMjcfArgs, out: &mut dyn Write) -> Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    let xml = mjcf::scene(&scenario);
    #[cfg(feature = "sim")]
    bumpstop_sensors::Simulation::new(&scenario)?;
    write_atomically(&args.output, xml.as_bytes())?;
    writeln!(
        out,
        "wrote {} ({} bytes, scenario {})",
        args.output.display(),
        xml.len(),
        scenario.name
    )?;
    Ok(())
}
