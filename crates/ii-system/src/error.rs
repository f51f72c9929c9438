//! The one error type of ii-system.

use std::path::PathBuf;

/// What can go wrong reading or changing a system, each as one line naming the file or field.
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
    /// A configuration file is not valid TOML or does not match the schema.
    #[error("{}:{line}:{column}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line of the offending text.
        line: usize,
        /// 1-based column of the offending text.
        column: usize,
        /// What was wrong, naming the key where known.
        message: String,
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
    /// A material index (`metasurface.pillar_index`) is not a number, a shipped material or a readable YAML
    /// file, or it has no data at the design wavelength.
    #[error("{field}: {source}")]
    Material {
        /// The key.
        field: String,
        /// What the material crate found.
        source: optics_materials::Error,
    },
}

impl Error {
    /// An [`Error::Invalid`]: `field: expected EXPECTED, got GOT`.
    pub fn invalid(field: impl Into<String>, expected: impl Into<String>, got: impl ToString) -> Self {
        Error::Invalid { field: field.into(), expected: expected.into(), got: got.to_string() }
    }
}

/// Result with ii-system's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
