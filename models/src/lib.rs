//! tmp
mod config;
mod error;
pub mod fault;
pub mod road;
pub mod vehicle;
pub use error::ModelError;
pub use fault::{Component, Fault, FaultSpec, faulted_corners};
pub use vehicle::{Corner, CornerParams, VehicleOverrides, VehicleParams};
pub mod reference;
pub use reference::FullCar;
pub mod modes;
pub use modes::{Mode, ModeLabel};
