//! # optics-core
//!
//! The shared numerics of the metaii toolkit: everything the optics crates need that is not itself optics.
//!
//! - [`units`]: quantities with units at the edges (`"5.8mm"`, `"1deg"`), SI `f64` inside.
//! - [`grid`]: FFT-aligned sampling [`Grid`]s and complex [`Field`]s that carry their grid and wavelength.
//! - [`fft`]: 2-D FFTs of `f32`/`f64` complex arrays with cached plans, explicit [`fft::Parallelism`], and
//!   the naive DFT they are tested against; [`transpose`]: the cache-blocked transposes behind them.
//! - [`conv`]: linear FFT convolution and its direct-sum reference.
//! - [`io`]: PNG (8/16-bit), OpenEXR, NPY/NPZ, all written atomically (temporary file, then rename).
//! - [`plot`]: line charts and heat maps with colour bars, as PNG and SVG, with an embedded font.
//!
//! ## Conventions
//! SI units everywhere (metres, radians, seconds); time dependence `exp(-i omega t)`, so a plane wave along
//! +z is `exp(+i k z)`; FFTs are unnormalised forward and `1/N` inverse; sample `i` of `n` sits at
//! `(i - n/2) * pitch`. See `docs/conventions.md` in the repository.
//!
//! ## Example
//! ```
//! use optics_core::{Grid, Field, units::{parse, Dimension}};
//! use num_complex::Complex64;
//!
//! let pitch = parse("4.6um", Dimension::Length).unwrap();
//! let grid = Grid::square(64, pitch).unwrap();
//! let lambda = parse("547nm", Dimension::Length).unwrap();
//! // A unit plane wave: its power is the grid's area.
//! let field = Field::from_fn(grid, lambda, |_, _| Complex64::new(1.0, 0.0)).unwrap();
//! let area = (64.0 * pitch) * (64.0 * pitch);
//! assert!((field.power() - area).abs() < 1e-12 * area);
//! ```
#![deny(missing_docs)]

pub mod conv;
pub mod error;
pub mod fft;
pub mod grid;
pub mod io;
pub mod memory;
pub mod plot;
pub mod transpose;
pub mod units;

pub use error::{Error, Result};
pub use grid::{Field, Grid};
