//! The one error type of the models crate: every message names the file (or the caller's origin), the key and
//! what was expected, on one line.

use std::path::PathBuf;

/// What can go wrong while building vehicles, faults, roads and scenarios.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A file could not be read at all.
    #[error("{}: cannot read: {source}", file.display())]
    Read {
        /// The file that could not be read.
        file: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// A TOML document is malformed or a key holds a value of the wrong kind.
    #[error("{origin}{}: {key}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Invalid {
        /// Where the value came from: a file name, or what the caller names (a flag, a field).
        origin: String,
        /// 1-based line in the document where known; `None` for values checked after parsing.
        line: Option<usize>,
        /// Dotted path of the key (`bump.height_m`), or `(document)` for syntax errors.
        key: String,
        /// What was expected, or what is wrong.
        message: String,
    },
}

impl ModelError {
    /// A value that parsed but lies outside what is physically meaningful.
    pub fn invalid(origin: &str, key: &str, message: impl Into<String>) -> Self {
        Self::Invalid {
            origin: origin.to_string(),
            line: None,
            key: key.to_string(),
            message: message.into(),
        }
    }
}
