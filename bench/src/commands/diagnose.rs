//! `bumpstop diagnose`: the fault verdict on a channel record, model-based and by the paper's
//! modal signature.

use std::io::Write;

use anyhow::{Result, bail};

use crate::cli::DiagnoseArgs;
use bumpstop_diagnosis::baseline::Baseline;
use bumpstop_diagnosis::drive::{DriveSetup, identify};
use bumpstop_diagnosis::{Diagnosis, DiagnosisOptions, Verdict, diagnose};

pub fn run(args: &DiagnoseArgs, out: &mut dyn Write) -> Result<()> {
    let options = options(args.false_alarm, args.max_dispersion)?;
    // The baseline first: a bad file fails before minutes of identification.
    let baseline = Baseline::for_drive(args.baseline.as_deref(), &args.read.preset)?;
    let setup = DriveSetup {
        preset: args.read.preset.clone(),
        speed_kmh: args.speed_kmh,
        read: args.read.record_read(),
    };
    let drive = identify(&args.input, &setup)?;
    let diagnosis = diagnose(&drive, &baseline, &args.read.preset, &options)?;
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::to_string_pretty(&diagnosis.to_json())?
        )?;
    } else {
        write_text(&diagnosis, out)?;
    }
    Ok(())
}

/// Checks the diagnosis flags.
pub fn options(false_alarm: f64, max_dispersion: f64) -> Result<DiagnosisOptions> {
    if !(false_alarm > 0.0 && false_alarm < 1.0) {
        bail!("--false-alarm: expected a probability in (0, 1), got {false_alarm}");
    }
    if !(max_dispersion.is_finite() && max_dispersion > 0.0) {
        bail!("--max-dispersion: expected a number > 0, got {max_dispersion}");
    }
    Ok(DiagnosisOptions {
        false_alarm,
        max_dispersion,
    })
}

fn write_text(d: &Diagnosis, out: &mut dyn Write) -> Result<()> {
    writeln!(out, "{}: against the {} baseline", d.input, d.baseline)?;
    if let Some(s) = &d.speed {
        writeln!(out, "{}", s.describe())?;
    }
    writeln!(out, "model-based (corner ratios): {}", d.model.describe())?;
    write_candidates(&d.model, out)?;
    if !d.model.untested.is_empty() {
        writeln!(
            out,
            "  not tested (the record does not determine them; held at nominal): {}",
            d.model.untested.join(", ")
        )?;
    }
    writeln!(out, "modal signature (ACS-SSI): {}", d.modal.describe())?;
    for m in &d.modal.modes {
        writeln!(
            out,
            "  {:<7} f {:.3} Hz ({:+.2} %), zeta {:.3} ({:+.1} %), MAC {}",
            m.label,
            m.frequency_hz,
            (m.frequency_hz / m.baseline_frequency_hz - 1.0) * 100.0,
            m.damping_ratio,
            (m.damping_ratio / m.baseline_damping_ratio - 1.0) * 100.0,
            m.mac.map_or("-".into(), |v| format!("{v:.3}"))
        )?;
    }
    Ok(())
}

/// The strongest hypotheses behind a verdict, a line each.
fn write_candidates(v: &Verdict, out: &mut dyn Write) -> Result<()> {
    if v.candidates.is_empty() {
        return Ok(());
    }
    writeln!(
        out,
        "  {:<7} {:<6} {:>7} {:>17} {:>10} {:>9}",
        "part", "corner", "ratio", "95 % interval", "statistic", "p"
    )?;
    for c in &v.candidates {
        writeln!(
            out,
            "  {:<7} {:<6} {:>7.3} {:>8.3}–{:<8.3} {:>10.2} {:>9.2e}",
            c.component.name(),
            c.corner.name(),
            c.ratio,
            c.ratio_interval[0],
            c.ratio_interval[1],
            c.statistic,
            c.p_value
        )?;
    }
    Ok(())
}
