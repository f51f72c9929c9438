//! The one error type of the sweep crate.

/// What went wrong: the caller's spec, folder or arguments (exit code 2), or the work (code 1).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The spec is malformed or names an unknown axis, metric or experiment.
    #[error("{0}")]
    Spec(String),
    /// An argument or the output folder is not what the sweep expects (a shard `k >= n`, another spec's folder).
    #[error("{0}")]
    Input(String),
    /// Points are missing from the shards at merge time.
    #[error("{0}")]
    Missing(String),
    /// Reading or writing a file failed.
    #[error("{0}")]
    Io(String),
}

impl Error {
    /// Whether the caller is at fault (exit code 2).
    pub fn is_input(&self) -> bool {
        !matches!(self, Error::Io(_))
    }
}

impl From<optics_core::Error> for Error {
    fn from(e: optics_core::Error) -> Self {
        Error::Io(e.to_string())
    }
}

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// An I/O error naming its path.
pub(crate) fn io(path: &std::path::Path, e: impl std::fmt::Display) -> Error {
    Error::Io(format!("{}: {e}", path.display()))
}
