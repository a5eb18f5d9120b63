//! Scenario runners of the bench: each runs the real simulator and reports against the
//! reference model's ground truth.

#[cfg(feature = "render")]
pub mod bump_family;
#[cfg(feature = "render")]
pub mod bus_faults;
pub mod bus_traffic;
#[cfg(feature = "render")]
pub mod closed_loop;
#[cfg(feature = "render")]
pub mod demo;
pub mod modal_validation;
#[cfg(feature = "sim")]
pub mod physics;
pub mod report;
pub mod soak;
pub mod suite;
pub mod sweep;
#[cfg(feature = "render")]
pub mod validation;
