//! Sensor sources of bumpstop. Today: the MuJoCo [`Simulation`] of a
//! [`bumpstop_models::Scenario`] — physics at the scenario's timestep, the IMU at its own rate
//! ([`ImuSample`], ideal or with the noise and onboard attitude filter of [`imu_noise`]), and
//! the ground truth of every step ([`TruthSample`], also as a channel record for modal
//! identification); its [`Linearisation`] for checking the scene against the reference model;
//! offscreen stereo rendering through EGL (`render` feature); and the wire format of the bus:
//! ROS 2 messages in CDR ([`messages`]) on ROS-like keys ([`topics`]).
//!
//! Depends on `bumpstop-models` (what to simulate) and MuJoCo (behind the default `sim`
//! feature); never on `bench`. The monitor in `bench` builds without `sim`, so without MuJoCo.

pub mod imu_noise;
#[cfg(feature = "sim")]
pub mod linearise;
#[cfg(feature = "render")]
pub mod osmesa;
pub mod pacing;
#[cfg(feature = "sim")]
pub mod projector;
pub mod real;
#[cfg(feature = "render")]
pub mod render;
#[cfg(feature = "sim")]
pub mod sim;
#[cfg(feature = "render")]
pub mod sim_source;

#[cfg(feature = "sim")]
pub use linearise::{Linearisation, ModeMatch};
#[cfg(feature = "sim")]
pub use sim::{ImuSample, Record, SimError, Simulation, TruthSample};
