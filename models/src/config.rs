//! Strict TOML decoding shared by presets and scenarios: unknown keys and wrong types are errors
//! that name the key path and line, not a multi-line parser dump.

use serde::de::DeserializeOwned;

use crate::ModelError;

/// Decodes `text` (from `origin`, a file name used in messages) into `T`.
pub fn from_toml<T: DeserializeOwned>(text: &str, origin: &str) -> Result<T, ModelError> {
    let line_of =
        |offset: Option<usize>| offset.map(|o| text[..o.min(text.len())].matches('\n').count() + 1);
    let deserializer = toml::Deserializer::parse(text).map_err(|e| ModelError::Invalid {
        origin: origin.to_string(),
        line: line_of(e.span().map(|s| s.start)),
        key: "(document)".to_string(),
        message: e.message().trim().to_string(),
    })?;
    serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        ModelError::Invalid {
            origin: origin.to_string(),
            line: line_of(inner.span().map(|s| s.start)),
            key: if path == "." {
                "(document)".to_string()
            } else {
                path
            },
            message: inner.message().trim().to_string(),
        }
    })
}
