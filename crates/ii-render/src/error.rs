//! The one error type of ii-render.

use std::path::PathBuf;

/// Everything that can go wrong in ii-render, each as one line naming the file or field.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A value is outside its valid range.
    #[error("{field}: expected {expected}{}", optics_core::error::got_clause(got))]
    Invalid {
        /// The key, as written in the file (`layout.gap`).
        field: String,
        /// What was expected.
        expected: String,
        /// What was given.
        got: String,
    },
    /// A system file or value is invalid, or a scene file is not valid TOML (ii-system's parser and checks).
    #[error(transparent)]
    System(#[from] ii_system::Error),
    /// An error from optics-core.
    #[error(transparent)]
    Core(#[from] optics_core::Error),
}

/// Result with ii-render's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
