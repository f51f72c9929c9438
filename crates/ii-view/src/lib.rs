//! # ii-view
//!
//! What an eye or camera sees through a metalens-array integral-imaging display: the role LightTools plays
//! in the paper (Fig. 3b-g, Fig. 4).
//!
//! - [`eye`]: the eye or camera (relief, pupil, accommodation, view angle about the array centre), the
//!   retina's angular sampling, and the first-order geometry of one lens's beams ([`eye::Beam`]).
//! - [`psf`]: the retinal kernel of a beam: wave optics through the metalens (metalens-sim's lens and
//!   angular spectrum, with the eye's defocus in the pupil function), a measured focal-plane PSF with its
//!   pitch (plus geometric defocus), or geometric.
//! - [`image`]: the fast method: each lens's view of the panel mapped through the lens and the eye, weighted
//!   by the pupil (vignetting), convolved with the kernel, summed incoherently; crosstalk through
//!   neighbouring lenses included; diagnostics of where it is approximate.
//! - [`reference`]: the ray-sampled eye (exact rays over the pupil through the metalens's grating equation
//!   to the panel, diffraction added) and per-pixel wave optics for small cases.
//! - [`metrics`], [`focus`]: sharpness, centroids, the paper's focus-cue and parallax experiment.
//! - [`resolution`]: the ring target and PPD, through-focus modulation, the depth of field, the eyebox
//!   against F-number.
//! - [`multiplex`]: polarisation-multiplexed arrays (a focal length per polarisation), their retinal image the
//!   incoherent sum of the polarisations'.
//!
//! Conventions: SI units; the array in z = 0, the panel at z = -g, the pupil at z = d cos(a); retinal
//! images in the camera's angles, row 0 at the top, linear irradiance normalised so that an in-focus white
//! layer's brightest sample is 1.
//!
//! ## Example
//! ```
//! use ii_render::system::{System, DepthPlane};
//! use ii_view::eye::{Eye, Retina};
//! use ii_view::image::{ViewOptions, retinal_image};
//! let sys = System::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/systems/paper-real.toml").as_ref()).unwrap();
//! let DepthPlane::Finite { z: cdp } = sys.central_depth_plane() else { panic!() };
//! // A white panel seen by an eye accommodated to the central depth plane.
//! let eia = vec![255u8; sys.resolution[0] * sys.resolution[1] * 3];
//! let mut opts = ViewOptions::default_for(&sys).unwrap();
//! opts.retina = Retina::spanning(128, 0.12).unwrap();
//! let img = retinal_image(&sys, &Eye::of_system(&sys, cdp), &eia, &opts).unwrap();
//! let peak = img.data.iter().fold(0.0f64, |m, &v| m.max(v));
//! assert!((peak - 1.0).abs() < 0.02, "{peak}");
//! ```
#![deny(missing_docs)]

pub mod eye;
pub mod focus;
pub mod image;
pub mod metrics;
pub mod multiplex;
pub mod psf;
pub mod reference;
pub mod resolution;

/// Errors of ii-view.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter is outside its valid range: `field: expected EXPECTED, got GOT` (the `, got` clause left out
    /// when `got` is empty). The shape of every crate's `Invalid`; made with [`Error::invalid`].
    #[error("{field}: expected {expected}{}", optics_core::error::got_clause(got))]
    Invalid {
        /// The parameter.
        field: String,
        /// What was expected.
        expected: String,
        /// What was given (empty when the message has no `got` part).
        got: String,
    },
    /// An error from ii-render.
    #[error(transparent)]
    Render(#[from] ii_render::Error),
    /// A system file or value is invalid.
    #[error(transparent)]
    System(#[from] ii_system::Error),
    /// An error from metalens-sim.
    #[error(transparent)]
    Sim(#[from] metalens_sim::Error),
    /// An error from optics-core.
    #[error(transparent)]
    Core(#[from] optics_core::Error),
}

impl Error {
    /// An [`Error::Invalid`]: `field: expected EXPECTED, got GOT` (`got` empty: no `got` clause).
    pub fn invalid(field: impl Into<String>, expected: impl Into<String>, got: impl Into<String>) -> Self {
        Error::Invalid { field: field.into(), expected: expected.into(), got: got.into() }
    }
}

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
