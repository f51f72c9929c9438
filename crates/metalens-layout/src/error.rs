//! The one error type of metalens-layout.

/// Everything that can go wrong in metalens-layout, each as one line naming the field and what was expected.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A value is outside its valid range: `field: expected EXPECTED, got GOT`.
    #[error("{field}: expected {expected}, got {got}")]
    Invalid {
        /// The parameter's name (`--db-unit`, `pillar set`).
        field: String,
        /// What was expected.
        expected: String,
        /// What was given.
        got: String,
    },
    /// The layout check failed under `strict`.
    #[error("layout check: {0}")]
    Check(String),
    /// Writing the stream failed.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The layout would not fit the memory limit (optics-core's estimate).
    #[error(transparent)]
    Core(#[from] optics_core::Error),
    /// The design is invalid (metalens-sim).
    #[error(transparent)]
    Design(#[from] metalens_sim::Error),
}

/// Result with metalens-layout's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

pub(crate) fn invalid(field: &str, expected: impl Into<String>, got: impl ToString) -> Error {
    Error::Invalid { field: field.into(), expected: expected.into(), got: got.to_string() }
}
