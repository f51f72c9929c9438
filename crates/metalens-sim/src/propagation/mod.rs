//! Scalar free-space propagation of a monochromatic [`Field`] from the plane z = 0 to a plane z > 0.
//!
//! One method per file, one trait ([`Propagator`]), and the slow, obviously-correct reference beside them
//! ([`RayleighSommerfeld`], the direct first-kind Rayleigh-Sommerfeld sum), the RustFFT pattern. The names
//! are exact: [`AngularSpectrum`] is the exact transfer function `exp(i kz z)`, [`BandLimitedAngularSpectrum`]
//! is Matsushima & Shimobaba's band-limited form of it, [`FresnelTransfer`] is the paraxial transfer function.
//!
//! Every method says where it is valid ([`Propagator::validity`]), with the criterion cited, so callers and
//! the planner can warn or refuse.
//!
//! No state is hidden: every call takes a [`Plans`], the FFT planner and the parallelism the caller holds
//! (RustFFT's planner pattern: made once, passed to every call, one plan per array shape reused across calls;
//! results are identical for `Parallelism::Sequential` and `Parallelism::Rayon`).
//!
//! ```
//! use metalens_sim::propagation::{AngularSpectrum, Plans, Propagator};
//! use optics_core::fft::Parallelism;
//! use optics_core::{Field, Grid};
//! use num_complex::Complex64;
//!
//! let lambda = 0.5e-6;
//! let grid = Grid::square(64, lambda / 2.0).unwrap();
//! let w0 = 3e-6;
//! let field = Field::from_fn(grid, lambda, |x, y| Complex64::new((-(x * x + y * y) / (w0 * w0)).exp(), 0.0)).unwrap();
//! let plans = Plans::new(Parallelism::Rayon);
//! let out = AngularSpectrum::new(2).propagate(&field, 5e-6, &plans).unwrap();
//! // Lossless propagation of a beam well inside the window conserves power.
//! assert!((out.power() / field.power() - 1.0).abs() < 1e-6);
//! ```

mod asm;
mod fresnel;
pub mod planner;
mod rayleigh_sommerfeld;
mod shifted;
mod spectrum;

pub use asm::{AngularSpectrum, BandLimitedAngularSpectrum, band_limit, bandwidth};
pub use fresnel::{FresnelImpulse, FresnelSingleFft, FresnelTransfer, MAX_FRESNEL_ERROR, fresnel_error};
pub use rayleigh_sommerfeld::RayleighSommerfeld;
pub use shifted::ShiftedAngularSpectrum;
pub use spectrum::{AngularSpectrumPlane, SpectrumAt, chief_slopes};

use crate::Error;
use ndarray::{Array2, s};
use num_complex::Complex64;
use optics_core::fft::{Direction, Fft2, Fft2Planner, Parallelism, fftshift};
use optics_core::{Field, Grid};
use rayon::prelude::*;
use std::sync::{Arc, Mutex};

/// The FFT planner and the parallelism propagation runs with, held by the caller and passed to every call:
/// each array shape is planned once (rustfft's 1-D plans included) and its plan reused by later calls, as
/// with RustFFT's `FftPlanner`. Thread-safe (`&self`; the planner is locked only while a plan is looked up,
/// not while it transforms), so parallel callers can share one. Nothing is process-wide: two `Plans` with
/// different parallelism can be used side by side, and the results are identical for either setting (the
/// same floating-point operations in the same order per output value).
pub struct Plans {
    parallelism: Parallelism,
    inner: Mutex<PlansInner>,
}

struct PlansInner {
    planner: Fft2Planner<f64>,
    shapes: Vec<(usize, usize)>,
}

impl Plans {
    /// Empty plans that run with `parallelism` (the FFT passes and the spectral and direct sums).
    pub fn new(parallelism: Parallelism) -> Self {
        Plans { parallelism, inner: Mutex::new(PlansInner { planner: Fft2Planner::new(), shapes: Vec::new() }) }
    }

    /// The parallelism every computation given these plans uses.
    pub fn parallelism(&self) -> Parallelism {
        self.parallelism
    }

    /// The plan for `(rows, cols)` arrays: made on first use, then reused.
    pub fn plan(&self, rows: usize, cols: usize) -> Arc<Fft2<f64>> {
        // A poisoned lock only means another thread panicked while planning; the cache is still valid.
        let mut g = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        if !g.shapes.contains(&(rows, cols)) {
            g.shapes.push((rows, cols));
        }
        g.planner.plan(rows, cols)
    }

    /// The array shapes planned so far, in the order first asked for.
    pub fn shapes(&self) -> Vec<(usize, usize)> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner()).shapes.clone()
    }

    /// Transform `data` in place (see [`optics_core::fft`] for the convention) with this parallelism.
    pub fn transform(&self, data: &mut Array2<Complex64>, dir: Direction) -> Result<(), Error> {
        let (r, c) = data.dim();
        Ok(self.plan(r, c).process(data, dir, self.parallelism)?)
    }
}

/// `f(0), ... f(n - 1)` in order, on the rayon pool or the caller's thread: each value is computed alone, so
/// the result does not depend on the parallelism.
pub(crate) fn par_map<T: Send>(par: Parallelism, n: usize, f: impl Fn(usize) -> T + Sync + Send) -> Vec<T> {
    match par {
        Parallelism::Sequential => (0..n).map(f).collect(),
        Parallelism::Rayon => (0..n).into_par_iter().map(f).collect(),
    }
}

impl std::fmt::Debug for Plans {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Plans").field("parallelism", &self.parallelism).field("shapes", &self.shapes()).finish()
    }
}

/// Whether a method is trustworthy for a request, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Validity {
    /// True when the method's stated criterion holds.
    pub valid: bool,
    /// The criterion and the numbers behind the verdict, one line.
    pub reason: String,
}

/// A method that propagates a field by a distance `z` (metres, > 0). The result carries its grid: the input's
/// for every method but [`FresnelSingleFft`], whose output pitch is `lambda z / (N dx)`.
pub trait Propagator: Send + Sync {
    /// Short name (`angular-spectrum`, `band-limited-asm`, ...).
    fn name(&self) -> &'static str;
    /// The field at distance `z` (z = 0 returns the input unchanged), its FFTs planned by and run with `plans`.
    fn propagate(&self, field: &Field, z: f64, plans: &Plans) -> Result<Field, Error>;
    /// Whether the method is valid for this field and distance, with the criterion (the field's bandwidth is
    /// measured by an FFT planned by `plans`).
    fn validity(&self, field: &Field, z: f64, plans: &Plans) -> Validity;
}

/// Relative L2 difference `|got - want| / |want|` of two sampled fields (infinite when `want` is zero): the
/// error measure of the propagation tests, the study and the planner's refinement.
pub fn relative_l2(got: &[Complex64], want: &[Complex64]) -> f64 {
    let num: f64 = got.iter().zip(want).map(|(a, b)| (a - b).norm_sqr()).sum();
    let den: f64 = want.iter().map(|b| b.norm_sqr()).sum();
    if den > 0.0 { (num / den).sqrt() } else { f64::INFINITY }
}

pub(crate) fn check_z(z: f64) -> Result<(), Error> {
    if z.is_finite() && z >= 0.0 { Ok(()) } else { Err(Error::invalid("z", "a finite distance >= 0", format!("{z}"))) }
}

/// Checks shared by every method: a finite, non-negative z and a field without NaN or infinity. Returns the
/// field itself for z = 0 (propagation by nothing is the identity, not a division by zero).
pub(crate) fn start(field: &Field, z: f64) -> Result<Option<Field>, Error> {
    check_z(z)?;
    check_finite(field)?;
    Ok((z == 0.0).then(|| field.clone()))
}

/// Refuse a field with NaN or infinite samples, naming the first.
pub(crate) fn check_finite(field: &Field) -> Result<(), Error> {
    if let Some(((r, c), v)) = field.data.indexed_iter().find(|(_, v)| !(v.re.is_finite() && v.im.is_finite())) {
        return Err(Error::invalid("field", "finite samples", format!("{v} at row {r}, column {c}")));
    }
    Ok(())
}

/// Frequency (cycles per metre) of FFT-order index `k` of `n` samples of pitch `d` (numpy's `fftfreq`).
pub(crate) fn fft_freq(k: usize, n: usize, d: f64) -> f64 {
    let k = if k < n.div_ceil(2) { k as f64 } else { k as f64 - n as f64 };
    k / (n as f64 * d)
}

/// Propagate by multiplying the spectrum of the zero-padded field by a transfer function `h(fx, fy)`,
/// then crop back to the input grid. Padding `pad` >= 1 multiplies each dimension; 2 makes the circular
/// convolution linear for outputs that stay within the input window.
pub(crate) fn transfer_propagate(
    field: &Field,
    pad: usize,
    plans: &Plans,
    h: impl Fn(f64, f64) -> Complex64 + Sync,
) -> Result<Field, Error> {
    let g = field.grid;
    let (ny, nx) = g.shape();
    let (mut spec, (oy, ox), plan) = padded_spectrum(field, pad, plans)?;
    let (py, px) = spec.dim();
    let fxs: Vec<f64> = (0..px).map(|k| fft_freq(k, px, g.dx)).collect();
    let fys: Vec<f64> = (0..py).map(|k| fft_freq(k, py, g.dy)).collect();
    spec.indexed_iter_mut().for_each(|((r, c), v)| *v *= h(fxs[c], fys[r]));
    plan.process(&mut spec, Direction::Inverse, plans.parallelism())?;
    let out = fftshift(&spec).slice(s![oy..oy + ny, ox..ox + nx]).to_owned();
    Ok(Field::new(out, g, field.wavelength)?)
}

/// A padded spectrum, the input's offset in the padded array, and the plan that made it.
pub(crate) type PaddedSpectrum = (Array2<Complex64>, (usize, usize), Arc<Fft2<f64>>);

/// The field zero-padded by `pad` (>= 1) per dimension with its origin kept at the padded array's n/2,
/// in FFT order and forward-transformed (unscaled). Returns the spectrum, the offset of the input in the
/// padded array, and the plan (for the inverse).
pub(crate) fn padded_spectrum(field: &Field, pad: usize, plans: &Plans) -> Result<PaddedSpectrum, Error> {
    let pad = pad.max(1);
    let (ny, nx) = field.grid.shape();
    let (py, px) = (ny * pad, nx * pad);
    let (oy, ox) = (py / 2 - ny / 2, px / 2 - nx / 2);
    // Zero-pad and ifftshift in one pass into one array: padded index P lands at (P - p/2) mod p. (Separate
    // padding and shifting copies cost more than the FFT itself at lattice sampling: page faults.)
    let mut spec = Array2::zeros((py, px));
    let cols: Vec<usize> = (0..nx).map(|c| (ox + c + px - px / 2) % px).collect();
    for (r, row) in field.data.rows().into_iter().enumerate() {
        let mut out = spec.row_mut((oy + r + py - py / 2) % py);
        for (&c, v) in cols.iter().zip(row.iter()) {
            out[c] = *v;
        }
    }
    let plan = plans.plan(py, px);
    plan.process(&mut spec, Direction::Forward, plans.parallelism())?;
    Ok((spec, (oy, ox), plan))
}

/// The grid a field of this grid is padded to by `pad`.
pub(crate) fn padded(g: &Grid, pad: usize) -> Grid {
    Grid { nx: g.nx * pad, ny: g.ny * pad, dx: g.dx, dy: g.dy }
}

#[cfg(test)]
mod tests;
