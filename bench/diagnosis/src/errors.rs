//! The crate's error: one line that names the file (or setting), the key and what was expected,
//! with its causes joined as `outer: inner`.

use std::fmt::Display;

/// Why a diagnosis, a baseline or a channel record could not be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct DiagnosisError(pub String);

/// A result whose error is a [`DiagnosisError`].
pub type Result<T, E = DiagnosisError> = std::result::Result<T, E>;

impl DiagnosisError {
    /// `e` and its causes, joined as `outer: inner`.
    pub fn of(e: &(dyn std::error::Error + 'static)) -> Self {
        let mut text = e.to_string();
        let mut cause = e.source();
        while let Some(c) = cause {
            text.push_str(": ");
            text.push_str(&c.to_string());
            cause = c.source();
        }
        Self(text)
    }
}

macro_rules! from_errors {
    ($($t:ty),* $(,)?) => {$(
        impl From<$t> for DiagnosisError {
            fn from(e: $t) -> Self {
                Self::of(&e)
            }
        }
    )*};
}

from_errors!(
    bumpstop_modal::ModalError,
    bumpstop_models::ModelError,
    bumpstop_monitor::recording::RecordingError,
    std::io::Error,
    csv::Error,
    serde_json::Error,
);

/// What an error was about, put before it (`context: error`).
pub trait Context<T> {
    /// The error, or the absence of a value, said with `context` first.
    fn context(self, context: impl Display) -> Result<T>;
    /// [`Context::context`] with the context made only on an error.
    fn with_context<C: Display>(self, context: impl FnOnce() -> C) -> Result<T>;
}

impl<T, E: std::error::Error + 'static> Context<T> for std::result::Result<T, E> {
    fn context(self, context: impl Display) -> Result<T> {
        self.map_err(|e| DiagnosisError(format!("{context}: {}", DiagnosisError::of(&e))))
    }

    fn with_context<C: Display>(self, context: impl FnOnce() -> C) -> Result<T> {
        self.map_err(|e| DiagnosisError(format!("{}: {}", context(), DiagnosisError::of(&e))))
    }
}

impl<T> Context<T> for Option<T> {
    fn context(self, context: impl Display) -> Result<T> {
        self.ok_or_else(|| DiagnosisError(context.to_string()))
    }

    fn with_context<C: Display>(self, context: impl FnOnce() -> C) -> Result<T> {
        self.ok_or_else(|| DiagnosisError(context().to_string()))
    }
}

/// Returns early with a [`DiagnosisError`] of the formatted message.
macro_rules! bail {
    ($($arg:tt)*) => {
        return Err($crate::DiagnosisError(format!($($arg)*)))
    };
}

/// A [`DiagnosisError`] of the formatted message.
macro_rules! err {
    ($($arg:tt)*) => {
        $crate::DiagnosisError(format!($($arg)*))
    };
}

pub(crate) use {bail, err};
