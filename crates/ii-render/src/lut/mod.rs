//! The voxel-pixel look-up table (the paper's EIA rendering method) and the renderers built on it, beside the
//! viewpoint-based reference they replace.
//!
//! Conventions (docs/conventions.md): pixel (row r, col j) centre `x = (j + 0.5 - Nx/2) d`,
//! `y = (Ny/2 - r - 0.5) d`; the pixel belongs to the lens cell containing its centre (pixels outside the
//! array stay black); its chief ray through the lens centre c meets layer z at `x_v = c + (x - c)(-z / g)`;
//! the nearest voxel is taken; along the ray the first non-black voxel nearest the eye (largest z) wins.
//!
//! Three renderers, one answer (tested pixel for pixel):
//! - [`Lut`]: one `u32` voxel index per pixel per layer, pixel-major (a pixel's layers share a cache line);
//!   any calibration, including a rotated array. Its size is [`crate::system::System::lut_bytes`].
//! - [`SeparableLut`]: for an unrotated array the voxel row depends only on the pixel row and the lens
//!   column, and the voxel column only on the pixel column and the lens row, so two small tables
//!   (`(Mx Ny + My Nx) L` entries) replace the full one: the compact layout, and the fast path.
//! - [`render_viewpoint`]: the reference, the conventional viewpoint-based method (one pinhole camera per lens
//!   renders the layers into its elemental image, geometry recomputed every frame).
//!
//! The module is split by concern: [`Calibration`] (where the array really sits), the panel-and-array
//! geometry under it (`geometry.rs`), the two tables and their render plan (`tables.rs`), the paint kernels
//! with their run-time SIMD dispatch ([`Kernel`], `kernel.rs`) and the viewpoint reference (`reference.rs`).

mod calibration;
mod geometry;
mod kernel;
mod reference;
mod tables;

pub use calibration::Calibration;
pub(crate) use geometry::Geometry;
pub use kernel::Kernel;
pub use optics_core::fft::Parallelism;
pub use reference::render_viewpoint;
pub use tables::{
    CHOICE_BUDGET_S, CHOICE_ROUNDS, CONTENDER, FULL_ROUNDS, KernelChoice, Lut, RECHECK_BAND, RECHECK_FIRST, RECHECK_LAST, RECHECKS_ALONE,
    SWITCH_MARGIN, SeparableLut,
};
pub(crate) use tables::{Signature, check, check_output, signature};

/// No voxel: the ray misses the layer's image.
pub(crate) const NONE: u32 = u32::MAX;

#[cfg(test)]
mod tests;
