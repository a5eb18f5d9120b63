//! The sensor sources of bumpstop, simulated and real, publishing the same messages on the same
//! keys (the wire format and the bus are `bumpstop-transport`'s):
//!
//! * [`sim`]: the MuJoCo simulation of a scenario (physics, IMU, truth; `sim` feature), its
//!   linearisation, stereo rendering through EGL or OSMesa and the projected camera, and the
//!   simulator as a message source (`render` feature).
//! * [`real`]: a serial IMU (WIT-motion frames or CSV lines) and a stereo camera read through
//!   OpenCV.
//! * [`imu_noise`]: the IMU noise model and the onboard attitude filter both kinds share.
//! * [`pacing`]: how a source paces its messages against the wall clock.
//! * [`source`]: the lifecycle every source shares, and the runner that publishes one.
//!
//! Depends on `bumpstop-models` and `bumpstop-transport`, and on MuJoCo behind `sim`; never on
//! the monitor or the bench.

#![warn(missing_docs)]

pub mod imu_noise;
pub mod pacing;
pub mod real;
#[cfg(feature = "sim")]
pub mod sim;
pub mod source;

#[cfg(feature = "sim")]
pub use sim::linearise::{Linearisation, ModeMatch};
#[cfg(feature = "sim")]
pub use sim::{ImuSample, Record, SimError, Simulation, TruthSample};
