//! Channel records: CSV files (a `time` column in seconds, then one column per channel,
//! named by role (`acc_FL` … `acc_RR`, `z`, `pitch`, `roll`, see
//! [`bumpstop_models::channels::ChannelRole`]). Rows must be equally spaced in time.

use std::path::Path;

use crate::errors::{Result, bail};
use bumpstop_models::channels::ChannelRecord;

use bumpstop_modal::identify::{CorrelationInput, CorrelationStream, IdentifyConfig};

mod csv_file;
mod mcap_file;
mod resample;

pub use self::csv_file::*;
pub use self::mcap_file::*;
pub use self::resample::*;

/// Where the `z` channel of a record read from an MCAP recording comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ZSource {
    /// The monitor's `exact` displacement (recorded, or computed by running the monitor)
    Exact,
    /// The monitor's `vision` displacement
    Vision,
    /// The monitor's `paper` displacement
    Paper,
    /// The simulator's true camera pose (`truth/camera_pose`)
    Truth,
}

impl ZSource {
    /// The monitor's method of this source (`exact`, `vision`, `paper`); `None` for the truth.
    pub fn method(self) -> Option<&'static str> {
        match self {
            Self::Exact => Some("exact"),
            Self::Vision => Some("vision"),
            Self::Paper => Some("paper"),
            Self::Truth => None,
        }
    }
}

/// How to read a channel record's channels: for MCAP recordings where z comes from, the grid's
/// rate and the topics' namespace; for both, the channels picked (empty: the default set).
#[derive(Debug, Clone, PartialEq)]
pub struct RecordRead {
    /// Where an MCAP recording's `z` comes from.
    pub z_source: ZSource,
    /// Rate of the grid an MCAP recording (or a bus window) is resampled onto, Hz.
    pub rate_hz: f64,
    /// The namespace of an MCAP recording's topics.
    pub namespace: String,
    /// The channels picked, by name (empty: the default set).
    pub channels: Vec<String>,
}

/// A channel record's correlations and spectra, from an MCAP recording or a CSV record (told
/// apart by their first bytes).
pub fn correlations(
    path: &Path,
    read: &RecordRead,
    cfg: &IdentifyConfig,
) -> Result<CorrelationInput> {
    regular_file(path)?;
    if is_mcap(path) {
        mcap_correlations(
            path,
            &read.namespace,
            read.z_source,
            read.rate_hz,
            &read.channels,
            cfg,
        )
    } else {
        csv_correlations(path, &read.channels, cfg)
    }
}

/// Refuses a path that is not a regular file: records are read twice (a CSV's first pass finds
/// its sample rate, an MCAP's each channel's span) and their first bytes say which they are, so
/// a pipe would be half consumed.
pub fn regular_file(path: &Path) -> Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => Ok(()),
        Ok(_) => bail!(
            "{}: expected a regular file (records are read twice); save the stream to a file first",
            path.display()
        ),
        Err(e) => bail!("{}: cannot read: {e}", path.display()),
    }
}

/// Whether a file starts with the MCAP magic bytes.
pub fn is_mcap(path: &Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .is_ok()
        && magic == *b"\x89MCAP0\r\n"
}

#[cfg(test)]
mod tests;
