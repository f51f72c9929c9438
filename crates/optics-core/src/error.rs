//! The one error type of optics-core.

use std::path::PathBuf;

/// Everything that can go wrong in optics-core. Each variant names what was wrong and what was
/// expected, in one line, so the command-line program can print it as it is.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A quantity string could not be read (unknown unit, wrong dimension, not a number).
    #[error("invalid {expected} `{input}`: {reason}")]
    Quantity {
        /// What kind of quantity was expected ("length", "angle", ...).
        expected: &'static str,
        /// The text as given.
        input: String,
        /// Why it was refused.
        reason: String,
    },
    /// A value is out of its allowed range (non-positive pitch, NaN, ...): `field: expected EXPECTED, got
    /// GOT`, the one shape of every crate's `Invalid` (the `, got` clause left out when `got` is empty).
    #[error("{field}: expected {expected}{}", got_clause(got))]
    Invalid {
        /// The parameter's name.
        field: String,
        /// What was expected.
        expected: String,
        /// What was given.
        got: String,
    },
    /// Two arrays or a grid and an array disagree in shape.
    #[error("shape mismatch: {0}")]
    Shape(String),
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A file was read but its content is not what was expected.
    #[error("{}: {reason}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What was wrong with it.
        reason: String,
    },
    /// A request would need more memory than its limit: estimated before allocating ([`crate::memory`]).
    #[error(
        "{what}: needs about {:.2} GB of memory, more than the limit of {:.2} GB (half the machine's memory by default; --max-memory sets it)",
        *bytes as f64 / 1e9,
        *limit as f64 / 1e9
    )]
    Memory {
        /// What needs it (`render`, `scene.toml: layer images`).
        what: String,
        /// The estimate, bytes.
        bytes: u64,
        /// The limit, bytes.
        limit: u64,
    },
    /// An allocation asked for fallibly ([`crate::memory::try_filled`]) failed.
    #[error("{what}: could not allocate {:.2} GB (the machine or the process's limits refused it)", *bytes as f64 / 1e9)]
    Allocation {
        /// What it was for.
        what: String,
        /// Its size, bytes.
        bytes: u64,
    },
    /// Drawing a figure failed.
    #[error("plot {}: {reason}", path.display())]
    Plot {
        /// The figure's file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
}

/// Result with optics-core's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), source }
    }
    pub(crate) fn format(path: impl Into<PathBuf>, reason: impl ToString) -> Self {
        Error::Format { path: path.into(), reason: reason.to_string() }
    }
}

/// `, got GOT`, or nothing when `got` is empty: the tail of every crate's `Invalid` message.
pub fn got_clause(got: &str) -> String {
    if got.is_empty() { String::new() } else { format!(", got {got}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_has_one_shape_with_an_optional_got_clause() {
        let with = Error::Invalid { field: "pitch".into(), expected: "a length > 0".into(), got: "-1 m".into() };
        assert_eq!(with.to_string(), "pitch: expected a length > 0, got -1 m");
        let without = Error::Invalid { field: "rays".into(), expected: "at least one pupil ray".into(), got: String::new() };
        assert_eq!(without.to_string(), "rays: expected at least one pupil ray");
    }
}
