//! The bench side of bumpstop: the monitor, the harness that runs scenarios and reports against
//! ground truth, and the `bumpstop` command line. The monitor must keep building without the
//! `sim` feature, i.e. without MuJoCo, as it would on a vehicle computer.
//!
//! * [`monitor`] is the monitor under test: bus messages in ([`sync`] pairs frames and
//!   interpolates the IMU attitude, [`vision`] finds and places the cone markers, [`decoupling`]
//!   turns them into the camera's vertical displacement), per-frame samples with flags out.
//! * [`modal`] is the monitor's modal identification (ACS-SSI with the road correction), fed by
//!   [`records`] (CSV channel records) and drawn by [`plots`].
//! * [`cli`] holds the raw flags (clap); [`commands`] turns them into checked requests, one file
//!   per subcommand, and prints results as text or JSON.
//! * [`harness`] runs scenarios: the bump demo, the physics benchmark, the modal accuracy
//!   campaign.
//! * [`calibration`] calibrates a stereo camera from chessboard views (OpenCV).
//! * [`diagnosis`] gives the fault verdict: a drive's identification against a baseline of the
//!   healthy car, model-based (corner ratios) and by the paper's modal signature.
//!
//! Depends on `bumpstop-models` and `bumpstop-sensors`; nothing depends on it.

pub mod calibration;
pub mod cli;
pub mod commands;
pub mod euroc;
pub mod fuzzing;
pub mod harness;
pub mod latency;
pub mod plots;
pub mod truth;
