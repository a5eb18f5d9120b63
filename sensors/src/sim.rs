//! The simulator as a sensor source: the MuJoCo [`Simulation`] of a scenario (physics, the IMU,
//! the truth of every step), its [`linearise`]d check against the reference model, stereo
//! frames rendered offscreen ([`render`] through [`egl`] or [`osmesa`], `render` feature) or
//! projected from the true pose ([`projector`]), and the [`source`] that turns each step into
//! the bus's messages.

#[cfg(feature = "render")]
pub mod egl;
pub mod linearise;
#[cfg(feature = "render")]
pub mod osmesa;
mod parts;
pub mod projector;
#[cfg(feature = "render")]
pub mod render;
mod simulation;
#[cfg(feature = "render")]
pub mod source;

pub use simulation::*;
