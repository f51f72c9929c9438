//! Sampling grids and complex fields that carry their grid and wavelength.
//!
//! A [`Grid`] is FFT-aligned: sample `i` of `n` sits at `(i - n/2) * pitch` (integer division), so the
//! origin is a sample for both even and odd `n`, and `ifftshift` moves it to index 0 for an FFT. The
//! spatial frequencies of the same grid follow the same rule with pitch `1 / (n * pitch)`.

use crate::error::{Error, Result};
use ndarray::Array2;
use num_complex::Complex64;

/// A rectangular, FFT-aligned sampling grid: `nx` columns (x) and `ny` rows (y), pitches `dx`, `dy` in metres.
///
/// Arrays on a grid have shape `[ny, nx]` (row-major, row index = y index). Row `r` sits at
/// `y = (r - ny/2) * dy`, i.e. row 0 is the most negative y: this is the numerical-optics convention
/// (numpy/prysm), not the image convention: convert with [`crate::io::grid_to_image`] before writing a
/// grid array as an image, whose row 0 is the top.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    /// Number of samples along x (columns).
    pub nx: usize,
    /// Number of samples along y (rows).
    pub ny: usize,
    /// Sample pitch along x, metres.
    pub dx: f64,
    /// Sample pitch along y, metres.
    pub dy: f64,
}

fn check_pitch(name: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::Invalid { field: name.into(), expected: "a finite pitch > 0".into(), got: v.to_string() })
    }
}

impl Grid {
    /// A square grid of `n x n` samples of pitch `pitch`.
    pub fn square(n: usize, pitch: f64) -> Result<Self> {
        Self::new(n, n, pitch, pitch)
    }

    /// A rectangular grid; refuses zero sizes and non-positive or non-finite pitches.
    pub fn new(nx: usize, ny: usize, dx: f64, dy: f64) -> Result<Self> {
        if nx == 0 || ny == 0 {
            return Err(Error::Invalid {
                field: "grid size".into(),
                expected: "at least 1 x 1 samples".into(),
                got: format!("{nx} x {ny}"),
            });
        }
        check_pitch("grid pitch x", dx)?;
        check_pitch("grid pitch y", dy)?;
        Ok(Grid { nx, ny, dx, dy })
    }

    /// The shape of arrays on this grid, `(ny, nx)`.
    pub fn shape(&self) -> (usize, usize) {
        (self.ny, self.nx)
    }

    /// x coordinate of column `i`, metres.
    pub fn x(&self, i: usize) -> f64 {
        (i as f64 - (self.nx / 2) as f64) * self.dx
    }

    /// y coordinate of row `r`, metres.
    pub fn y(&self, r: usize) -> f64 {
        (r as f64 - (self.ny / 2) as f64) * self.dy
    }

    /// All x coordinates.
    pub fn xs(&self) -> Vec<f64> {
        (0..self.nx).map(|i| self.x(i)).collect()
    }

    /// All y coordinates.
    pub fn ys(&self) -> Vec<f64> {
        (0..self.ny).map(|r| self.y(r)).collect()
    }

    /// Spatial frequency (cycles per metre) of column `i` of the centred (fft-shifted) spectrum.
    pub fn fx(&self, i: usize) -> f64 {
        (i as f64 - (self.nx / 2) as f64) / (self.nx as f64 * self.dx)
    }

    /// Spatial frequency (cycles per metre) of row `r` of the centred spectrum.
    pub fn fy(&self, r: usize) -> f64 {
        (r as f64 - (self.ny / 2) as f64) / (self.ny as f64 * self.dy)
    }

    /// Physical extent `(nx * dx, ny * dy)`, metres.
    pub fn extent(&self) -> (f64, f64) {
        (self.nx as f64 * self.dx, self.ny as f64 * self.dy)
    }

    /// The grid of the centred spectrum: same sizes, pitches `1 / (n * d)` in cycles per metre.
    pub fn reciprocal(&self) -> Grid {
        Grid { nx: self.nx, ny: self.ny, dx: 1.0 / (self.nx as f64 * self.dx), dy: 1.0 / (self.ny as f64 * self.dy) }
    }
}

/// A monochromatic complex scalar field sampled on a [`Grid`], with its vacuum wavelength.
///
/// The samples are centred: `data[[r, i]]` is the field at `(grid.x(i), grid.y(r))`. Time dependence is
/// `exp(-i omega t)`, so a plane wave travelling along +z is `exp(+i k z)`.
#[derive(Clone, Debug)]
pub struct Field {
    /// Complex amplitude, shape `(ny, nx)`.
    pub data: Array2<Complex64>,
    /// Where the samples sit.
    pub grid: Grid,
    /// Vacuum wavelength, metres.
    pub wavelength: f64,
}

impl Field {
    /// Wrap samples; checks that the array matches the grid and that the wavelength is positive and finite.
    pub fn new(data: Array2<Complex64>, grid: Grid, wavelength: f64) -> Result<Self> {
        if data.dim() != grid.shape() {
            return Err(Error::Shape(format!("field array is {:?}, grid is {:?}", data.dim(), grid.shape())));
        }
        if !(wavelength.is_finite() && wavelength > 0.0) {
            return Err(Error::Invalid { field: "wavelength".into(), expected: "a finite length > 0".into(), got: wavelength.to_string() });
        }
        Ok(Field { data, grid, wavelength })
    }

    /// A field built from a function of `(x, y)` in metres.
    pub fn from_fn(grid: Grid, wavelength: f64, mut f: impl FnMut(f64, f64) -> Complex64) -> Result<Self> {
        let data = Array2::from_shape_fn(grid.shape(), |(r, i)| f(grid.x(i), grid.y(r)));
        Self::new(data, grid, wavelength)
    }

    /// Wavenumber `2 pi / lambda`, radians per metre.
    pub fn k(&self) -> f64 {
        2.0 * std::f64::consts::PI / self.wavelength
    }

    /// Intensity `|u|^2` of every sample.
    pub fn intensity(&self) -> Array2<f64> {
        self.data.mapv(|c| c.norm_sqr())
    }

    /// Power: the sum of `|u|^2 dx dy` (the discrete energy of the field).
    pub fn power(&self) -> f64 {
        self.data.iter().map(|c| c.norm_sqr()).sum::<f64>() * self.grid.dx * self.grid.dy
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coordinates_are_fft_aligned_for_even_and_odd_sizes() {
        let g = Grid::square(4, 1.0).unwrap();
        assert_eq!(g.xs(), vec![-2.0, -1.0, 0.0, 1.0]);
        let g = Grid::square(5, 0.5).unwrap();
        assert_eq!(g.xs(), vec![-1.0, -0.5, 0.0, 0.5, 1.0]);
        assert_eq!(g.fx(2), 0.0);
        assert!((g.reciprocal().dx - 0.4).abs() < 1e-15);
    }

    #[test]
    fn refuses_bad_grids_and_fields() {
        assert!(Grid::square(0, 1.0).is_err());
        assert!(Grid::square(4, 0.0).is_err());
        assert!(Grid::square(4, -1.0).is_err());
        assert!(Grid::square(4, f64::NAN).is_err());
        let g = Grid::square(4, 1.0).unwrap();
        assert!(Field::new(Array2::zeros((4, 3)), g, 1e-6).is_err());
        assert!(Field::new(Array2::zeros((4, 4)), g, 0.0).is_err());
        let f = Field::from_fn(g, 500e-9, |_, _| Complex64::new(1.0, 0.0)).unwrap();
        assert_eq!(f.power(), 16.0);
    }
}
