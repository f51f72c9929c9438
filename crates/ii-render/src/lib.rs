//! # ii-render
//!
//! The integral-imaging side of metaii: the display-system model, layered scenes, and elemental-image-array
//! rendering by the voxel-pixel look-up table beside the viewpoint-based reference it replaces.
//!
//! - [`scene`]: depth layers of RGB voxels from the layered-scene TOML (PNG layers, `pitch = "auto"`).
//! - [`lut`]: the full look-up table (any calibration), the compact separable table of an unrotated array
//!   (the fast path), and the viewpoint reference; all three give the same pixels.
//! - [`metrics`]: PSNR and SSIM of a render against a reference (SSIM separable, tested against direct sums).
//! - [`ply`]: point clouds from PLY files (ASCII and binary), resampled into layers.
//! - [`raytrace`]: the exact reference for continuous-depth (RGB-D) scenes, against which layered
//!   renders of resampled RGB-D images are scored (PSNR rises with the layer count).
//! - [`thinlens`]: the thin-lens mapping (each pixel's beam footprint through its lens on every layer),
//!   its front-to-back renderer and the ray-sampled reference.
//! - [`system`]: load and validate a system file (display, lens array, gap, eye) and derive what an optics
//!   engineer asks first: the central depth plane, magnification, field of view, angular resolution (pixel-
//!   and diffraction-limited), eyebox, depth of field, and the memory of a look-up table.
//!
//! Geometry (see `docs/conventions.md`): the lens array lies in z = 0, the display at z = -g, the eye at
//! z = +d; x right, y up. Depths are signed: z < 0 is behind the array (virtual images).
//!
//! ## Example
//! ```
//! use ii_render::system::{System, DepthPlane};
//! let text = r#"
//! [display]
//! pixel_pitch = "4.6um"
//! resolution = [400, 400]
//! [lens_array]
//! pitch = "460um"
//! count = [4, 4]
//! focal_length = "5.8mm"
//! design_wavelength = "547nm"
//! aperture = "square"
//! [layout]
//! gap = "5mm"
//! [eye]
//! relief = "20mm"
//! pupil_diameter = "4mm"
//! "#;
//! let sys = System::from_toml(text, "inline.toml".as_ref()).unwrap();
//! let DepthPlane::Finite { z } = sys.central_depth_plane() else { panic!() };
//! assert!((z + 36.25e-3).abs() < 1e-12); // 1/g - 1/|z| = 1/f: 36.25 mm behind the array
//! ```
#![deny(missing_docs)]

pub mod error;
mod layer;
pub mod lut;
pub mod metrics;
pub mod ply;
pub mod raytrace;
pub mod scene;
pub mod system;
pub mod thinlens;

pub use error::{Error, Result};
