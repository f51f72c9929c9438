//! Outputs that need no whole output plane: on-axis values, line cuts, zoomed windows and y-z maps,
//! evaluated directly from one angular spectrum.

use super::asm::{band_limit, kz};
use super::{check_z, fft_freq};
use crate::Error;
use ndarray::Array2;
use num_complex::Complex64;
use optics_core::Field;
use rayon::prelude::*;

/// The angular spectrum of a (zero-padded) field, kept so that any number of distances and output points
/// can be evaluated from it without another FFT.
///
/// `A(fx, fy) = dx dy sum U(x, y) exp(-2 pi i (fx x + fy y))` on the padded frequency grid, and the field at
/// `(x, y, z)` is the inverse sum `df_x df_y sum A H(z) exp(2 pi i (fx x + fy y))` with the exact transfer
/// function `H = exp(i kz z)` (optionally band-limited after Matsushima & Shimobaba 2009). At the input's
/// sample points this is exactly [`super::AngularSpectrum`] with the same padding; between them it is its
/// trigonometric interpolant, so a focal spot can be sampled as finely as wanted (a "zoomed" output,
/// Soummer et al., Opt. Express 15, 15935 (2007), done here as direct matrix sums over the spectrum).
/// The same validity criteria as the FFT form apply: the output repeats with the padded window's period
/// and the sampled transfer function aliases beyond the band limit.
#[derive(Clone, Debug)]
pub struct AngularSpectrumPlane {
    spectrum: Array2<Complex64>,
    fx: Vec<f64>,
    fy: Vec<f64>,
    dfx: f64,
    dfy: f64,
    k: f64,
    wavelength: f64,
    band_limited: bool,
}

impl AngularSpectrumPlane {
    /// Transform `field`, zero-padded by `pad` (>= 1) in each dimension.
    pub fn new(field: &Field, pad: usize, band_limited: bool) -> Result<Self, Error> {
        super::start(field, 0.0)?;
        let g = field.grid;
        let (mut spec, _, _) = super::padded_spectrum(field, pad)?;
        let (py, px) = spec.dim();
        let area = g.dx * g.dy;
        spec.mapv_inplace(|v| v * area);
        Ok(AngularSpectrumPlane {
            spectrum: spec,
            fx: (0..px).map(|k| fft_freq(k, px, g.dx)).collect(),
            fy: (0..py).map(|k| fft_freq(k, py, g.dy)).collect(),
            dfx: 1.0 / (px as f64 * g.dx),
            dfy: 1.0 / (py as f64 * g.dy),
            k: field.k(),
            wavelength: field.wavelength,
            band_limited,
        })
    }

    /// The transfer function at `(fx, fy)` for distance `z`, zero beyond the band limit when band-limited.
    fn h(&self, fx: f64, fy: f64, z: f64, limits: (f64, f64)) -> Complex64 {
        if self.band_limited && (fx.abs() > limits.0 || fy.abs() > limits.1) {
            return Complex64::new(0.0, 0.0);
        }
        (Complex64::i() * kz(self.k, fx, fy) * z).exp()
    }

    fn limits(&self, z: f64) -> (f64, f64) {
        (band_limit(self.wavelength, self.dfx, z), band_limit(self.wavelength, self.dfy, z))
    }

    /// `B(fx) = sum_fy A(fx, fy) H(fx, fy, z) exp(2 pi i fy y)`, one value per fx column.
    fn column_sums(&self, z: f64, y: f64) -> Vec<Complex64> {
        let lim = self.limits(z);
        let two_pi = 2.0 * std::f64::consts::PI;
        let ey: Vec<Complex64> = self.fy.iter().map(|&fy| Complex64::from_polar(1.0, two_pi * fy * y)).collect();
        (0..self.fx.len())
            .into_par_iter()
            .map(|c| {
                let fx = self.fx[c];
                let mut acc = Complex64::new(0.0, 0.0);
                for (r, &fy) in self.fy.iter().enumerate() {
                    let a = self.spectrum[[r, c]];
                    if a.norm_sqr() > 0.0 {
                        acc += a * self.h(fx, fy, z, lim) * ey[r];
                    }
                }
                acc
            })
            .collect()
    }

    /// Refuse output points outside the padded window: the spectral sums are periodic with the window's
    /// period, so such a point would silently return the field of another place.
    fn check_reach(&self, xs: &[f64], ys: &[f64]) -> Result<(), Error> {
        let (hx, hy) = (0.5 / self.dfx, 0.5 / self.dfy);
        if let Some(x) = xs.iter().find(|x| x.is_nan() || x.abs() > hx) {
            return Err(Error::Invalid {
                field: "output x".into(),
                expected: format!("|x| <= {hx:.4e} m (half the padded window), got {x:.4e} m; pad more"),
            });
        }
        if let Some(y) = ys.iter().find(|y| y.is_nan() || y.abs() > hy) {
            return Err(Error::Invalid {
                field: "output y".into(),
                expected: format!("|y| <= {hy:.4e} m (half the padded window), got {y:.4e} m; pad more"),
            });
        }
        Ok(())
    }

    /// The field at `(x, y, z)` for every x in `xs`: a line cut along x at height y.
    pub fn line_x(&self, z: f64, y: f64, xs: &[f64]) -> Result<Vec<Complex64>, Error> {
        check_z(z)?;
        self.check_reach(xs, &[y])?;
        let b = self.column_sums(z, y);
        let two_pi = 2.0 * std::f64::consts::PI;
        let scale = self.dfx * self.dfy;
        Ok(xs
            .par_iter()
            .map(|&x| b.iter().zip(&self.fx).map(|(bv, &fx)| bv * Complex64::from_polar(1.0, two_pi * fx * x)).sum::<Complex64>() * scale)
            .collect())
    }

    /// The field at `(x, y, z)` for every y in `ys`: a line cut along y at abscissa x.
    pub fn line_y(&self, z: f64, x: f64, ys: &[f64]) -> Result<Vec<Complex64>, Error> {
        check_z(z)?;
        self.check_reach(&[x], ys)?;
        let lim = self.limits(z);
        let two_pi = 2.0 * std::f64::consts::PI;
        let ex: Vec<Complex64> = self.fx.iter().map(|&fx| Complex64::from_polar(1.0, two_pi * fx * x)).collect();
        // Row sums over fx first, then the y sum per output point.
        let rows: Vec<Complex64> = (0..self.fy.len())
            .into_par_iter()
            .map(|r| {
                let fy = self.fy[r];
                let mut acc = Complex64::new(0.0, 0.0);
                for (c, &fx) in self.fx.iter().enumerate() {
                    let a = self.spectrum[[r, c]];
                    if a.norm_sqr() > 0.0 {
                        acc += a * self.h(fx, fy, z, lim) * ex[c];
                    }
                }
                acc
            })
            .collect();
        let scale = self.dfx * self.dfy;
        Ok(ys
            .par_iter()
            .map(|&y| {
                rows.iter().zip(&self.fy).map(|(rv, &fy)| rv * Complex64::from_polar(1.0, two_pi * fy * y)).sum::<Complex64>() * scale
            })
            .collect())
    }

    /// The on-axis field `U(0, 0, z)` for every z in `zs`.
    pub fn on_axis(&self, zs: &[f64]) -> Result<Vec<Complex64>, Error> {
        zs.iter().map(|&z| self.line_x(z, 0.0, &[0.0]).map(|v| v[0])).collect()
    }

    /// The field on a window `xs x ys` at distance z, shape `(ys.len(), xs.len())` (grid order: row i at
    /// `ys[i]`): `E_y (A H) E_x^T`, two matrix products over the spectrum, any output pitch.
    pub fn window(&self, z: f64, xs: &[f64], ys: &[f64]) -> Result<Array2<Complex64>, Error> {
        check_z(z)?;
        self.check_reach(xs, ys)?;
        let lim = self.limits(z);
        let two_pi = 2.0 * std::f64::consts::PI;
        let (nfy, nfx) = self.spectrum.dim();
        // T[r, j] = sum_c A[r, c] H exp(2 pi i fx_c x_j): rows of the spectrum taken to the output xs.
        let t: Vec<Vec<Complex64>> = (0..nfy)
            .into_par_iter()
            .map(|r| {
                let fy = self.fy[r];
                let ah: Vec<(f64, Complex64)> = (0..nfx)
                    .filter_map(|c| {
                        let a = self.spectrum[[r, c]];
                        (a.norm_sqr() > 0.0).then(|| (self.fx[c], a * self.h(self.fx[c], fy, z, lim)))
                    })
                    .collect();
                xs.iter().map(|&x| ah.iter().map(|(fx, v)| v * Complex64::from_polar(1.0, two_pi * fx * x)).sum()).collect()
            })
            .collect();
        let scale = self.dfx * self.dfy;
        let rows: Vec<Vec<Complex64>> = ys
            .par_iter()
            .map(|&y| {
                let ey: Vec<Complex64> = self.fy.iter().map(|&fy| Complex64::from_polar(1.0, two_pi * fy * y)).collect();
                (0..xs.len()).map(|j| (0..nfy).map(|r| t[r][j] * ey[r]).sum::<Complex64>() * scale).collect()
            })
            .collect();
        Array2::from_shape_vec((ys.len(), xs.len()), rows.into_iter().flatten().collect())
            .map_err(|e| Error::Invalid { field: "window".into(), expected: e.to_string() })
    }

    /// Intensity map over `(z, y)` at abscissa x: row i is `zs[i]`, column j is `ys[j]`, one line cut per z.
    pub fn yz_intensity(&self, zs: &[f64], x: f64, ys: &[f64]) -> Result<Array2<f64>, Error> {
        let mut m = Array2::zeros((zs.len(), ys.len()));
        for (i, &z) in zs.iter().enumerate() {
            for (j, v) in self.line_y(z, x, ys)?.into_iter().enumerate() {
                m[[i, j]] = v.norm_sqr();
            }
        }
        Ok(m)
    }
}
