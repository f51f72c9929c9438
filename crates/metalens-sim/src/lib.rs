//! # metalens-sim
//!
//! Metalens simulation for the metaii toolkit.
//!
//! - [`propagation`]: scalar free-space propagation: the exact and band-limited angular spectrum, the
//!   Fresnel transfer function, and the direct Rayleigh-Sommerfeld sum they are tested against, each with
//!   its validity criterion. (The planner, the impulse-response and zoomed methods and the study follow.)
//!
//! Still to come, each tracked by its own issue: the RCWA nanopillar solver and phase library (`rcwa/`),
//! lens and array design (`design`), and the PSF, MTF and depth-of-focus analyses (`analysis/`).
//!
//! ```
//! let e = metalens_sim::Error::Invalid { field: "harmonics".into(), expected: "an odd count >= 1".into() };
//! assert_eq!(e.to_string(), "harmonics: expected an odd count >= 1");
//! ```
#![deny(missing_docs)]

pub mod analysis;
pub mod propagation;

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
