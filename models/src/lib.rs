//! The physics of bumpstop, without any simulator or I/O beyond reading TOML text: what the car
//! is, what is wrong with it, what it drives on, and what the exact answer is.
//!
//! * [`VehicleParams`] (paper Table 1 + DESIGN.md's assumptions, presets `default` and
//!   `paper-verbatim`) and [`Fault`]s (component × corner × ratio) give the per-corner
//!   [`CornerParams`] of a car; [`Load`]s (a passenger, luggage) add mass to its body.
//! * [`road`] holds ISO 8608 profiles and the rectangular bump, and the rigid-wheel envelope
//!   through which the tires see them.
//! * [`FullCar`] is the linear 7-DOF reference: M, C, K, state space, exact [`Mode`]s and the
//!   exact time response — the ground truth of every check.
//! * [`Scenario`] ties a car, a road, a speed and the sensor rig together; [`mjcf`] turns it into
//!   the MuJoCo scene that the `sensors` crate simulates.
//!
//! This crate must not depend on MuJoCo, the bus or the monitor: `sensors` and `bench` build on
//! it, never the other way round.

#![warn(missing_docs)]

pub mod channels;
pub mod cone;
pub mod config;
mod error;
pub mod fault;
pub mod imu;
pub mod linear_run;
pub mod load;
pub mod mjcf;
pub mod modes;
pub mod reference;
pub mod rig;
pub mod road;
pub mod scenario;
pub mod vehicle;

pub use error::ModelError;
pub use fault::{Component, Fault, FaultSpec, Onset, PART_HOLD_S, PartRatios, faulted_corners};
pub use load::Load;
pub use modes::{Mode, ModeLabel};
pub use reference::FullCar;
pub use rig::{CameraInfo, CameraMode, CameraRig, Eye};
pub use scenario::Scenario;
pub use vehicle::{Corner, CornerParams, VehicleOverrides, VehicleParams};
