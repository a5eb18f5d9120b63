//! The bench side of bumpstop: the harness that runs scenarios and reports against ground truth,
//! and the `bumpstop` command line. (The monitor — vision, decoupling, modal and fault
//! identification — joins here, and must keep building without the `sim` feature, i.e. without
//! MuJoCo, as it would on a vehicle computer.)
//!
//! * [`cli`] holds the raw flags (clap); [`commands`] turns them into checked requests, one file
//!   per subcommand, and prints results as text or JSON.
//! * [`harness`] runs scenarios: the bump demo, the physics benchmark.
//!
//! Depends on `bumpstop-models` and `bumpstop-sensors`; nothing depends on it.

pub mod cli;
pub mod commands;
pub mod harness;
pub mod modal;
pub mod plots;
pub mod records;
