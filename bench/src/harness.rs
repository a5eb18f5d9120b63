//! Scenario runners of the bench: each runs the real simulator and reports against the
//! reference model's ground truth.

#[cfg(feature = "sim")]
pub mod demo;
#[cfg(feature = "sim")]
pub mod physics;
