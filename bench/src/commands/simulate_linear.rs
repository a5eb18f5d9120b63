//! `bumpstop simulate-linear`: cheap data with an exact answer.

use std::io::Write;

use anyhow::{Result, bail};
use bumpstop_models::Scenario;
use bumpstop_models::linear_run::{Noise, linear_road_record, linear_road_record_with_rates};

use crate::cli::SimulateLinearArgs;

pub fn run(args: &SimulateLinearArgs, out: &mut dyn Write) -> Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        bail!("--noise: expected a fraction >= 0, got {}", args.noise);
    }
    let noise = (args.noise > 0.0).then_some(Noise {
        fraction: args.noise,
        seed: args.noise_seed,
    });
    let record = if args.rates {
        linear_road_record_with_rates(&scenario, args.rate_hz, noise)?
    } else {
        linear_road_record(&scenario, args.rate_hz, noise)?
    };
    bumpstop_diagnosis::records::write_csv(&args.output, &record)?;
    writeln!(
        out,
        "wrote {} ({} samples x {} channels at {} Hz, scenario {})",
        args.output.display(),
        record.len(),
        record.names.len(),
        record.rate_hz,
        scenario.name
    )?;
    Ok(())
}
