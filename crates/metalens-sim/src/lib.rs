//! # metalens-sim
//!
//! Metalens simulation for the metaii toolkit. This crate will hold the RCWA nanopillar solver and phase
//! library (`rcwa/`), lens and array design (`design`), scalar wave propagation with a validity-aware planner
//! (`propagation/`) and the PSF, MTF and depth-of-focus analyses (`analysis/`), each tracked by its own issue.
//! In this release it provides only the crate's place in the workspace and its error type.
//!
//! ```
//! let e = metalens_sim::Error::Invalid { field: "harmonics".into(), expected: "an odd count >= 1".into() };
//! assert_eq!(e.to_string(), "harmonics: expected an odd count >= 1");
//! ```
#![deny(missing_docs)]

/// Errors of metalens-sim.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter is outside its valid range.
    #[error("{field}: expected {expected}")]
    Invalid {
        /// The parameter.
        field: String,
        /// What was expected.
        expected: String,
    },
    /// An error from optics-core.
    #[error(transparent)]
    Core(#[from] optics_core::Error),
}
