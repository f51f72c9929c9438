//! The one error type of the library API.

use std::fmt::Display;

/// What went wrong in an experiment: the caller's input (a CLI exits with code 2, a server answers 400), or the
/// work itself (code 1, or 500). The message is one line naming the field or file and what was expected.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The request, a system, scene or data file is invalid.
    #[error("{0}")]
    Input(String),
    /// The work failed: a file could not be written, or a computation broke down.
    #[error("{0}")]
    Failed(String),
}

impl Error {
    /// Whether the caller's input is at fault (exit code 2, HTTP 400).
    pub fn is_input(&self) -> bool {
        matches!(self, Error::Input(_))
    }
}

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// Any error as the caller's fault ([`Error::Input`]).
pub fn bad_input(e: impl Display) -> Error {
    Error::Input(e.to_string())
}

/// Any error as a failure of the work ([`Error::Failed`]).
pub fn failed(e: impl Display) -> Error {
    Error::Failed(e.to_string())
}

// A lower crate's error reached through `?` is a failure of the work (a plot, a full disk); errors that are the
// caller's fault are mapped explicitly with `.map_err(bad_input)`, as the CLI always did. Two are the caller's
// wherever they arise: an output path that cannot be written (no such folder, a file in the way, no
// permission, a read-only file system) and a request refused by its memory estimate.
impl From<optics_core::Error> for Error {
    fn from(e: optics_core::Error) -> Self {
        use std::io::ErrorKind::*;
        match &e {
            optics_core::Error::Io { source, .. }
                if matches!(source.kind(), NotFound | PermissionDenied | NotADirectory | IsADirectory | ReadOnlyFilesystem) =>
            {
                bad_input(e)
            }
            optics_core::Error::Memory { .. } => bad_input(e),
            _ => failed(e),
        }
    }
}
impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Self {
        failed(e)
    }
}
impl From<serde_json::Error> for Error {
    fn from(e: serde_json::Error) -> Self {
        failed(e)
    }
}
