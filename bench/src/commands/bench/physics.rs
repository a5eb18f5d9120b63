//! Physics without rendering, per integrator (`bench physics`).

use super::*;

/// Steps the scenario's physics with each integrator asked for: speed and the modes' accuracy.
pub(super) fn run(args: &crate::cli::BenchPhysicsArgs, out: &mut dyn Write) -> Result<()> {
    use bumpstop_models::Scenario;
    use bumpstop_models::scenario::Integrator;

    use crate::cli::IntegratorArg;
    let scenario = Scenario::load(&args.scenario)?;
    let seconds = args.seconds.unwrap_or(scenario.duration_s);
    if !(seconds.is_finite() && seconds > 0.0) {
        anyhow::bail!("--seconds: expected a duration > 0, got {seconds}");
    }
    let chosen = if args.integrators.is_empty() {
        vec![
            IntegratorArg::Rk4,
            IntegratorArg::Implicitfast,
            IntegratorArg::Euler,
        ]
    } else {
        args.integrators.clone()
    };
    let mut figures = Vec::new();
    for i in chosen {
        let integrator = match i {
            IntegratorArg::Rk4 => Integrator::Rk4,
            IntegratorArg::Implicitfast => Integrator::Implicitfast,
            IntegratorArg::Euler => Integrator::Euler,
        };
        figures.push(bumpstop_harness::physics::measure(
            &scenario, integrator, seconds,
        )?);
    }
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::json!({ "scenario": scenario.name, "figures": figures })
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "physics without rendering, scenario {} ({} s simulated per integrator, one core)",
        scenario.name, seconds
    )?;
    writeln!(
        out,
        "{:<13} {:>9} {:>11} {:>12} {:>16} {:>16}",
        "integrator", "dt [ms]", "us/step", "real-time x", "worst f error", "worst zeta error"
    )?;
    for f in &figures {
        writeln!(
            out,
            "{:<13} {:>9.3} {:>11.2} {:>12.1} {:>15.3}% {:>15.3}%",
            format!("{:?}", f.integrator).to_lowercase(),
            f.timestep_s * 1e3,
            f.us_per_step,
            f.real_time_factor,
            f.worst_frequency_error * 100.0,
            f.worst_damping_error * 100.0
        )?;
    }
    Ok(())
}
