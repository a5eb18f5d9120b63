//! tmp
mod config;
mod error;
pub mod fault;
pub mod modes;
pub mod reference;
pub mod rig;
pub mod road;
pub mod scenario;
pub mod vehicle;
pub use error::ModelError;
pub use fault::{Component, Fault, FaultSpec, faulted_corners};
pub use modes::{Mode, ModeLabel};
pub use reference::FullCar;
pub use rig::CameraRig;
pub use scenario::Scenario;
pub use vehicle::{Corner, CornerParams, VehicleOverrides, VehicleParams};
pub mod mjcf;
