//! The `bumpstop` binary: parse flags, run, map errors to exit codes (1: the request failed,
//! 2: bad flags, from clap).

use clap::Parser;

fn main() {
    let cli = bumpstop::cli::Cli::parse();
    if cli.command.gl() == Some(bumpstop::cli::GlArg::Osmesa) {
        // SAFETY: no other thread exists yet. MuJoCo reads this when it loads GL functions.
        unsafe { std::env::set_var("MUJOCO_GL", "osmesa") };
    }
    bumpstop_sensors::bus::init_logging();
    let stdout = std::io::stdout();
    if let Err(e) = bumpstop::commands::run(&cli.command, &mut stdout.lock()) {
        eprintln!("bumpstop: error: {e:#}");
        std::process::exit(1);
    }
}
