//! tmp
pub mod linearise;
pub mod sim;
pub use linearise::Linearisation;
pub use sim::{ImuSample, Record, SimError, Simulation, TruthSample};
