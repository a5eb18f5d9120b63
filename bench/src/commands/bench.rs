//! `bumpstop bench …`: performance figures printed as ratios and numbers, one module per
//! benchmark.

use std::io::Write;

use anyhow::Result;

use crate::cli::BenchCommand;

#[cfg(feature = "render")]
mod bumps;
mod bus;
mod calibration;
#[cfg(feature = "render")]
mod faults;
#[cfg(feature = "render")]
mod live_view;
mod modal;
#[cfg(feature = "render")]
mod monitor;
#[cfg(feature = "sim")]
mod physics;
#[cfg(feature = "render")]
mod projection;
#[cfg(feature = "render")]
mod render;
mod road;
mod soak;
mod ssi;
#[cfg(feature = "render")]
mod verdict;

/// Runs the benchmark `command` names, writing its figures to `out`.
pub fn run(command: &BenchCommand, out: &mut dyn Write) -> Result<()> {
    match command {
        BenchCommand::Ssi(a) => ssi::run(a, out),
        BenchCommand::Modal(a) => modal::run(a, out),
        BenchCommand::Bus(a) => bus::run(a, out),
        BenchCommand::Soak(a) => soak::run(a, out),
        BenchCommand::Road(a) => road::run(a, out),
        BenchCommand::Calibration(a) => calibration::run(a, out),
        #[cfg(feature = "sim")]
        BenchCommand::Physics(a) => physics::run(a, out),
        #[cfg(feature = "render")]
        BenchCommand::Render(a) => render::run(a, out),
        #[cfg(feature = "render")]
        BenchCommand::Monitor(a) => monitor::run(a, out),
        #[cfg(feature = "render")]
        BenchCommand::Projection(a) => projection::run(a, out),
        #[cfg(feature = "render")]
        BenchCommand::Bumps(a) => bumps::run(a, out),
        #[cfg(feature = "render")]
        BenchCommand::Faults(a) => faults::run(a, out),
        #[cfg(feature = "render")]
        BenchCommand::Verdict(a) => verdict::run(a, out),
        #[cfg(feature = "render")]
        BenchCommand::LiveView(a) => live_view::run(a, out),
        #[allow(unreachable_patterns)]
        other => {
            let (name, feature) = match other {
                BenchCommand::Physics(_) => ("physics", "sim"),
                BenchCommand::Render(_) => ("render", "render"),
                BenchCommand::Monitor(_) => ("monitor", "render"),
                BenchCommand::Projection(_) => ("projection", "render"),
                BenchCommand::Bumps(_) => ("bumps", "render"),
                BenchCommand::Verdict(_) => ("verdict", "render"),
                BenchCommand::LiveView(_) => ("live-view", "render"),
                _ => ("faults", "render"),
            };
            let what = if feature == "sim" {
                "the `sim` feature (MuJoCo)"
            } else {
                "the `render` feature"
            };
            anyhow::bail!("bench {name}: this bumpstop was built without {what}")
        }
    }
}
