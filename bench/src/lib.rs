//! The `bumpstop` command line: [`cli`] holds the raw flags (clap); [`commands`] turns them into
//! checked requests, one file per subcommand, calls the library crates (the monitor, modal
//! identification, diagnosis, the harness) and prints their results as text or JSON.
//!
//! Depends on every crate of the workspace; nothing depends on it. Without the default `sim`
//! feature it builds without MuJoCo, as the monitor would on a vehicle computer.

pub mod cli;
pub mod commands;
