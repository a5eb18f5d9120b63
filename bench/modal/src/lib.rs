//! Modal identification of the monitor: ACS-SSI (covariance-driven stochastic subspace
//! identification on averaged correlation signals) with a stabilisation diagram, automatic
//! clustering of stable poles into physical modes, jackknife uncertainty over segments, labels by
//! MAC against the reference model, and a correction for road excitation that is not white
//! ([`road`]).
//!
//! It takes any multichannel record ([`bumpstop_models::channels::ChannelRecord`]); it does not
//! depend on MuJoCo.

#![warn(missing_docs)]

pub mod cluster;
pub mod correlation;
pub mod eigen;
pub mod identify;
pub mod labels;
pub mod road;
pub mod road_model;
pub mod spectra;
pub mod ssi;
pub mod stabilisation;
pub mod stats;

/// Why an identification could not run; a mode that is not found is a result, not an error.
#[derive(Debug, thiserror::Error)]
pub enum ModalError {
    /// One channel is unusable.
    #[error("channel `{channel}`: {message}")]
    Channel {
        /// The channel's name.
        channel: String,
        /// What is wrong with it.
        message: String,
    },
    /// The record as a whole is unusable (no channels, too short, …).
    #[error("record: {0}")]
    Record(String),
    /// The identification's parameters do not fit the record.
    #[error("parameters: {0}")]
    Params(String),
    /// A numerical step failed.
    #[error("numerical failure: {0}")]
    Numerical(String),
}
