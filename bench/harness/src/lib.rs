//! The harness: what runs the monitor, its identification and its verdict against ground
//! truth, and reports. Scenario runners (the bump demo, bump families, injected bus faults, the
//! physics benchmark, the modal accuracy campaign, soak, sweeps, validation suites), the
//! live monitor node on the bus ([`monitor_node`]), the comparison with the simulator's
//! [`truth`], reports and [`plots`], latency histograms
//! ([`latency`]), stereo [`calibration`] from chessboard views and its test sets made through
//! known lenses ([`calibration_views`]), the EuRoC export ([`euroc`]) and
//! the decoders' [`fuzzing`] entry points.
//!
//! Every sink on the bus (the monitor node, the closed loop, the bus benchmark, `record`)
//! receives through [`sink::listen`]; faults on the link are [`injector`]'s.
//!
//! The runners that need MuJoCo sit behind the `sim` and `render` features (default).

#![warn(missing_docs)]

#[cfg(feature = "render")]
pub mod bump_family;
#[cfg(feature = "render")]
pub mod bus_faults;
pub mod bus_traffic;
pub mod calibration;
pub mod calibration_views;
#[cfg(feature = "render")]
pub mod closed_loop;
#[cfg(feature = "render")]
pub mod demo;
#[cfg(feature = "render")]
pub mod detection;
pub mod euroc;
pub mod fuzzing;
pub mod injector;
pub mod latency;
pub mod live_view;
pub mod modal_validation;
pub mod monitor_node;
#[cfg(feature = "sim")]
pub mod physics;
pub mod plots;
pub mod report;
pub mod sink;
pub mod soak;
pub mod ssi_bench;
pub mod suite;
pub mod sweep;
pub mod truth;
#[cfg(feature = "render")]
pub mod validation;
