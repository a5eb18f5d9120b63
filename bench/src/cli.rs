//! Raw command-line flags, as clap parses them. Checking and meaning live in [`crate::commands`].

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// bumpstop: hardware-in-the-loop bench for suspension fault identification from a roof-mounted
/// stereo camera and an IMU.
#[derive(Debug, Parser)]
#[command(name = "bumpstop", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Drive the 70 mm bump at 5, 10 and 20 km/h in MuJoCo and report the camera's motion
    Demo(DemoArgs),
    /// Print the exact modes of the reference 7-DOF model (frequency, damping, shape)
    Modes(ModesArgs),
    /// Write a scenario in another format
    #[command(subcommand)]
    Export(ExportCommand),
    /// Measure performance figures
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Print the results as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct ModesArgs {
    /// Vehicle preset: default or paper-verbatim
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// Fault as COMPONENT:CORNER:RATIO (spring|damper|tire, FL|FR|RL|RR, ratio in (0, 1.5]) or
    /// tire:CORNER:PRESSUREkPa; repeatable
    #[arg(long = "fault", value_name = "FAULT")]
    pub faults: Vec<String>,
    /// Take the car (preset, overrides, faults) from a scenario file instead
    #[arg(long, conflicts_with = "preset")]
    pub scenario: Option<PathBuf>,
    /// Print the modes as JSON
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// Write the MuJoCo scene (MJCF) of a scenario
    Mjcf(ExportMjcfArgs),
}

#[derive(Debug, Args)]
pub struct ExportMjcfArgs {
    /// Scenario file (TOML), or the name of a built-in scenario
    #[arg(long)]
    pub scenario: PathBuf,
    /// Output file
    #[arg(short, long)]
    pub output: PathBuf,
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Real-time factor of the physics (no rendering) for each MuJoCo integrator
    Physics(BenchPhysicsArgs),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum IntegratorArg {
    Rk4,
    Implicitfast,
    Euler,
}

#[derive(Debug, Args)]
pub struct BenchPhysicsArgs {
    /// Scenario to step (file or built-in name)
    #[arg(long, default_value = "road-b-20kmh")]
    pub scenario: PathBuf,
    /// Simulated seconds per integrator (default: the scenario's duration)
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Integrators to measure (default: all)
    #[arg(long = "integrator", value_enum)]
    pub integrators: Vec<IntegratorArg>,
    /// Print the figures as JSON
    #[arg(long)]
    pub json: bool,
}
