//! # metalens-sim
//!
//! Metalens simulation for the metaii toolkit.
//!
//! - [`design`]: the metalens phase (ideal hyperbolic, quantised per lattice cell, or realised by a pillar
//!   set's RCWA transmissions), its dispersion, and the lens array with a seeded fabrication-variation model.
//! - [`propagation`]: scalar free-space propagation: the exact and band-limited angular spectrum, the
//!   Fresnel transfer function, impulse response and single-FFT forms, outputs that need no whole plane
//!   (line cuts, zoomed windows, y-z maps), the planner, and the direct Rayleigh-Sommerfeld sum they are
//!   tested against, each with its validity criterion.
//! - [`gradient`]: adjoint gradients of focal-plane objectives with respect to every cell's phase or
//!   transmission (one forward and one backward propagation), tested against finite differences, and the
//!   gradient ascent that uses them.
//! - [`analysis`]: focal length, depth of focus, PSF, FWHM and Airy fit, MTF with its diffraction limits,
//!   efficiency, Strehl ratio, encircled energy; [`analysis::lens::characterise`] does all of them for one lens.
//!
//! - [`rcwa`]: scattering-matrix RCWA of periodic pillar layers (Li's factorisation rules by default,
//!   Laurent's on request; the normal-incidence mirror-symmetry reduction), tested against published
//!   gratings; [`library`]: the pillar width sweep, its discrete set, and import of libraries made elsewhere.
//! - [`birefringent`]: rectangular pillars `(wx, wy)` at both linear polarisations, the pillar for a target
//!   phase pair and the coverage of the `(phi_x, phi_y)` plane.
//!
//! ```no_run
//! use metalens_sim::analysis::lens::{Settings, characterise};
//! use metalens_sim::design::LensDesign;
//! use metalens_sim::propagation::Plans;
//! use optics_core::fft::Parallelism;
//!
//! let lens = LensDesign::paper();
//! let plans = Plans::new(Parallelism::Rayon);
//! let r = characterise(&lens, 547e-9, None, &Settings::default(), &plans).unwrap();
//! println!("focus {:.4} mm, FWHM {:.3} um", r.focal_length * 1e3, r.fwhm_x * 1e6);
//! ```
//!
//! ```
//! let e = metalens_sim::Error::invalid("harmonics", "an odd count >= 1", "");
//! assert_eq!(e.to_string(), "harmonics: expected an odd count >= 1");
//! ```
#![deny(missing_docs)]

pub mod analysis;
pub mod birefringent;
pub mod design;
pub mod gradient;
pub mod library;
pub mod propagation;
pub mod rcwa;

/// Errors of metalens-sim.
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
    /// An error from optics-core.
    #[error(transparent)]
    Core(#[from] optics_core::Error),
    /// A material's index is not defined where it is asked (its wavelength range, a pole).
    #[error(transparent)]
    Material(#[from] optics_materials::Error),
}

impl Error {
    /// An [`Error::Invalid`]: `field: expected EXPECTED, got GOT` (`got` empty: no `got` clause).
    pub fn invalid(field: impl Into<String>, expected: impl Into<String>, got: impl Into<String>) -> Self {
        Error::Invalid { field: field.into(), expected: expected.into(), got: got.into() }
    }
}
