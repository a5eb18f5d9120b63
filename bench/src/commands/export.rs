//! `bumpstop export mjcf`: the MuJoCo scene of a scenario, checked by MuJoCo's own loader
//! (with the `sim` feature) before it is written.

use std::io::Write;

use anyhow::Result;
use bumpstop_models::{Scenario, mjcf};

use crate::cli::{ExportCommand, ExportMjcfArgs};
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
    }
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
