//! # ii-view
//!
//! Retinal-image prediction for the metaii toolkit: eye and camera models, the retinal image of an
//! elemental image array by per-lens PSF convolution, its ray-sampled reference, and focus-cue and
//! motion-parallax metrics. In this release it provides only the crate's place in the workspace and its
//! error type; the simulator is tracked by its own issue.
//!
//! ```
//! let e = ii_view::Error::Invalid { field: "pupil".into(), expected: "a length > 0".into() };
//! assert_eq!(e.to_string(), "pupil: expected a length > 0");
//! ```
#![deny(missing_docs)]

/// Errors of ii-view.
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
    /// An error from ii-render.
    #[error(transparent)]
    Render(#[from] ii_render::Error),
    /// An error from metalens-sim.
    #[error(transparent)]
    Sim(#[from] metalens_sim::Error),
}
