//! `bumpstop baseline`: the healthy car learnt from healthy drives, written for `diagnose`.

use std::io::Write;

use anyhow::Result;

use crate::cli::BaselineArgs;
use bumpstop_diagnosis::baseline::Baseline;
use bumpstop_diagnosis::drive::{DriveSetup, identify_at};

pub fn run(args: &BaselineArgs, out: &mut dyn Write) -> Result<()> {
    let setup = DriveSetup {
        preset: args.read.preset.clone(),
        speed_kmh: args.speed_kmh,
        read: args.read.record_read(),
    };
    // Every input, and its speed, is checked before minutes go into identifying the first.
    let mut speeds = Vec::new();
    for path in &args.input {
        bumpstop_diagnosis::records::regular_file(path)?;
        speeds.push(bumpstop_diagnosis::speed::DriveSpeed::of_record(
            path,
            args.speed_kmh,
            &args.read.namespace,
        )?);
    }
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(args.input.len() as u64),
        indicatif::ProgressDrawTarget::stderr(),
    );
    let mut drives = Vec::new();
    for (path, speed) in args.input.iter().zip(speeds) {
        bar.set_message(path.display().to_string());
        drives.push(identify_at(path, &setup, speed)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let baseline = Baseline::learn(&args.read.preset, &drives)?;
    bumpstop_diagnosis::output::write_atomically(
        &args.output,
        serde_json::to_string_pretty(&baseline)?.as_bytes(),
    )?;
    let pct = |i: usize| (baseline.log_ratios[i].exp() - 1.0) * 100.0;
    writeln!(
        out,
        "wrote {}: the healthy car from {} drive(s) on {}",
        args.output.display(),
        drives.len(),
        baseline.channels.join(", ")
    )?;
    for (k, part) in ["spring", "damper", "tire"].iter().enumerate() {
        let cells: Vec<String> = (0..4)
            .map(|i| {
                let j = 4 * k + i;
                if baseline.held()[j] {
                    return "not determined".into();
                }
                format!(
                    "{:+.1} ± {:.1} %",
                    pct(j),
                    196.0 * baseline.log_covariance[j][j].sqrt()
                )
            })
            .collect();
        writeln!(
            out,
            "{part:<7} / preset (FL FR RL RR): {}",
            cells.join(", ")
        )?;
    }
    for m in &baseline.modes {
        writeln!(
            out,
            "{:<7} {:.3} ± {:.3} Hz, zeta {:.3} ± {:.3}",
            m.label, m.frequency_hz, m.frequency_std_hz, m.damping_ratio, m.damping_std
        )?;
    }
    Ok(())
}
