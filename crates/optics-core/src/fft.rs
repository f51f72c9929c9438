//! Two-dimensional FFTs of `f32` and `f64` complex arrays, with cached plans and explicit parallelism.
//!
//! The pattern is RustFFT's: a [`Fft2Planner`] makes and caches a [`Fft2`] per shape; the plan transforms
//! a row-major `Array2` in place. The row pass runs rustfft over contiguous rows (several rows per call, so
//! rustfft's batched SIMD kernels are used); the column pass gathers a strip of [`STRIP`] columns into a
//! contiguous tile with the cache-blocked [`crate::transpose`] kernel, transforms the tile's rows and
//! scatters it back. Every array element is read and written once per pass, and no full-size scratch array
//! is allocated.
//!
//! # Normalisation
//! `Direction::Forward` computes `X[k, l] = sum_{m,n} x[m, n] exp(-2 pi i (k m / M + l n / N))`, unscaled;
//! `Direction::Inverse` computes the conjugate-sign sum and divides by `M N`, so a forward-inverse round trip
//! is the identity (numpy's `norm="backward"`). The arrays are in FFT order (zero frequency at index 0);
//! use [`fftshift`] and [`ifftshift`] to move between FFT order and the centred grids of [`crate::Grid`].
//!
//! [`dft2_naive`] is the obviously-correct O(N^4) reference every fast path is tested against.
//!
//! ```
//! use ndarray::Array2;
//! use num_complex::Complex64;
//! use optics_core::fft::{Direction, Fft2Planner, Parallelism};
//!
//! let mut planner = Fft2Planner::<f64>::new();
//! let plan = planner.plan(8, 6);
//! let mut a = Array2::from_shape_fn((8, 6), |(r, c)| Complex64::new((r * 6 + c) as f64, 0.0));
//! let orig = a.clone();
//! plan.process(&mut a, Direction::Forward, Parallelism::Rayon).unwrap();
//! assert!((a[[0, 0]].re - (0..48).sum::<usize>() as f64).abs() < 1e-9); // DC = sum
//! plan.process(&mut a, Direction::Inverse, Parallelism::Sequential).unwrap();
//! assert!(a.iter().zip(orig.iter()).all(|(x, y)| (x - y).norm() < 1e-12));
//! ```

use crate::error::{Error, Result};
use crate::transpose::{gather_columns, scatter_columns, tile_stride};
use ndarray::{Array2, ArrayViewMut2, Axis};
use num_complex::Complex;
use rayon::prelude::*;
use rustfft::{Fft, FftNum, FftPlanner};
use std::collections::HashMap;
use std::sync::Arc;

/// Columns gathered per strip in the column pass. Each row of a strip is a separate, strided read (a new
/// page for large arrays), so wider strips amortise the miss over more useful bytes: 32 complex f64 values
/// are 512 bytes (8 cache lines); the strip's tile (32 x rows, 1 MiB for 2048 rows of f64) stays in a
/// 2 MiB L2 up to about 4000 rows in f32 and 2000 in f64.
pub const STRIP: usize = 32;

/// Rows handed to rustfft per call in the row pass (amortises the call and lets tasks balance).
const ROW_BATCH: usize = 32;

/// Transform direction; see the module docs for the sign and scaling convention.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// `exp(-2 pi i k n / N)`, unscaled.
    Forward,
    /// `exp(+2 pi i k n / N)`, scaled by `1 / (M N)`.
    Inverse,
}

/// How much parallelism a computation may use. Results are identical either way (the same
/// sequence of floating-point operations is applied to each row and column).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Parallelism {
    /// One thread, the caller's.
    Sequential,
    /// The current rayon thread pool (set its size with `RAYON_NUM_THREADS` or a custom pool).
    Rayon,
}

/// Floating-point types the FFTs accept (`f32` and `f64`).
pub trait Float: FftNum + num_traits::Float + Send + Sync {}
impl Float for f32 {}
impl Float for f64 {}

/// A planned 2-D FFT for arrays of shape `(rows, cols)`.
pub struct Fft2<T: Float> {
    rows: usize,
    cols: usize,
    row_fwd: Arc<dyn Fft<T>>,
    row_inv: Arc<dyn Fft<T>>,
    col_fwd: Arc<dyn Fft<T>>,
    col_inv: Arc<dyn Fft<T>>,
}

impl<T: Float> Fft2<T> {
    /// The shape this plan transforms.
    pub fn shape(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// Transform `data` in place. It must have this plan's shape and be in standard (row-major,
    /// contiguous) layout.
    pub fn process(&self, data: &mut Array2<Complex<T>>, dir: Direction, par: Parallelism) -> Result<()> {
        if data.dim() != (self.rows, self.cols) {
            return Err(Error::Shape(format!("FFT planned for {:?}, array is {:?}", (self.rows, self.cols), data.dim())));
        }
        if self.rows == 0 || self.cols == 0 {
            return Err(Error::Shape(format!("cannot transform an empty {}x{} array", self.rows, self.cols)));
        }
        let (row_fft, col_fft) = match dir {
            Direction::Forward => (&self.row_fwd, &self.col_fwd),
            Direction::Inverse => (&self.row_inv, &self.col_inv),
        };
        let cols = self.cols;
        let slice = data.as_slice_mut().ok_or_else(|| Error::Shape("FFT input must be a contiguous row-major array".into()))?;
        // Row pass.
        let row_scratch = row_fft.get_inplace_scratch_len();
        let row_job = |chunk: &mut [Complex<T>], scratch: &mut Vec<Complex<T>>| {
            scratch.resize(row_scratch, Complex::new(T::zero(), T::zero()));
            row_fft.process_with_scratch(chunk, scratch);
        };
        match par {
            Parallelism::Sequential => {
                let mut scratch = Vec::new();
                slice.chunks_mut(cols * ROW_BATCH).for_each(|c| row_job(c, &mut scratch));
            }
            Parallelism::Rayon => {
                slice.par_chunks_mut(cols * ROW_BATCH).for_each_init(Vec::new, |s, c| row_job(c, s));
            }
        }
        // Column pass over strips of STRIP columns.
        let rows = self.rows;
        let col_scratch = col_fft.get_inplace_scratch_len();
        let scale = match dir {
            Direction::Forward => None,
            Direction::Inverse => Some(T::one() / T::from_usize(rows * cols).expect("size fits in a float")),
        };
        let stride = tile_stride(rows);
        let col_job = |mut strip: ArrayViewMut2<Complex<T>>, buf: &mut (Vec<Complex<T>>, Vec<Complex<T>>)| {
            let width = strip.ncols();
            let (tile, scratch) = buf;
            tile.resize(width * stride, Complex::new(T::zero(), T::zero()));
            scratch.resize(col_scratch, Complex::new(T::zero(), T::zero()));
            gather_columns(&strip.view(), tile);
            for col in tile.chunks_exact_mut(stride).take(width) {
                let col = &mut col[..rows];
                col_fft.process_with_scratch(col, scratch);
                if let Some(s) = scale {
                    col.iter_mut().for_each(|v| *v = *v * s);
                }
            }
            scatter_columns(tile, &mut strip);
        };
        let strips = data.axis_chunks_iter_mut(Axis(1), STRIP);
        match par {
            Parallelism::Sequential => {
                let mut buf = (Vec::new(), Vec::new());
                strips.for_each(|s| col_job(s, &mut buf));
            }
            Parallelism::Rayon => {
                strips.into_par_iter().for_each_init(|| (Vec::new(), Vec::new()), |b, s| col_job(s, b));
            }
        }
        Ok(())
    }
}

/// Makes and caches [`Fft2`] plans (and the underlying 1-D rustfft plans) by shape.
pub struct Fft2Planner<T: Float> {
    inner: FftPlanner<T>,
    cache: HashMap<(usize, usize), Arc<Fft2<T>>>,
}

impl<T: Float> Default for Fft2Planner<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Float> Fft2Planner<T> {
    /// A planner that picks rustfft's fastest algorithms for this CPU (AVX or SSE where present).
    pub fn new() -> Self {
        Fft2Planner { inner: FftPlanner::new(), cache: HashMap::new() }
    }

    /// The plan for `(rows, cols)` arrays, from the cache when it was made before.
    pub fn plan(&mut self, rows: usize, cols: usize) -> Arc<Fft2<T>> {
        if let Some(p) = self.cache.get(&(rows, cols)) {
            return p.clone();
        }
        let p = Arc::new(Fft2 {
            rows,
            cols,
            row_fwd: self.inner.plan_fft_forward(cols),
            row_inv: self.inner.plan_fft_inverse(cols),
            col_fwd: self.inner.plan_fft_forward(rows),
            col_inv: self.inner.plan_fft_inverse(rows),
        });
        self.cache.insert((rows, cols), p.clone());
        p
    }
}

/// One-shot convenience: plan and transform (plans are not kept; use a planner in loops).
pub fn fft2<T: Float>(data: &mut Array2<Complex<T>>, dir: Direction, par: Parallelism) -> Result<()> {
    let (r, c) = data.dim();
    Fft2Planner::new().plan(r, c).process(data, dir, par)
}

/// The reference: a direct 2-D DFT by the defining double sum, O((M N)^2), in f64 whatever the input
/// precision. Same sign and scaling conventions as [`Fft2`]. For tests and small arrays only.
pub fn dft2_naive<T: Float>(data: &Array2<Complex<T>>, dir: Direction) -> Array2<Complex<f64>> {
    let (m, n) = data.dim();
    let sign = match dir {
        Direction::Forward => -1.0,
        Direction::Inverse => 1.0,
    };
    let x = data.mapv(|c| Complex::new(c.re.to_f64().unwrap_or(f64::NAN), c.im.to_f64().unwrap_or(f64::NAN)));
    // Twiddles by exact integer reduction of the phase, so the reference itself loses no accuracy
    // for large k*m products.
    let tw = |k: usize, j: usize, len: usize| {
        let p = (k * j) % len;
        let a = sign * 2.0 * std::f64::consts::PI * p as f64 / len as f64;
        Complex::new(a.cos(), a.sin())
    };
    let mut out = Array2::zeros((m, n));
    for k in 0..m {
        for l in 0..n {
            let mut acc = Complex::new(0.0, 0.0);
            for r in 0..m {
                let wr = tw(k, r, m);
                for c in 0..n {
                    acc += x[[r, c]] * wr * tw(l, c, n);
                }
            }
            out[[k, l]] = acc;
        }
    }
    if dir == Direction::Inverse {
        out.mapv_inplace(|v| v / (m * n) as f64);
    }
    out
}

/// Move the zero-frequency sample from index 0 to index `n/2` along both axes (numpy's `fftshift`).
pub fn fftshift<A: Clone>(a: &Array2<A>) -> Array2<A> {
    let (m, n) = a.dim();
    roll(a, m / 2, n / 2)
}

/// Inverse of [`fftshift`]: move the sample at index `n/2` (the grid origin) to index 0.
pub fn ifftshift<A: Clone>(a: &Array2<A>) -> Array2<A> {
    let (m, n) = a.dim();
    roll(a, m - m / 2, n - n / 2)
}

fn roll<A: Clone>(a: &Array2<A>, sr: usize, sc: usize) -> Array2<A> {
    let (m, n) = a.dim();
    if m == 0 || n == 0 {
        return a.clone();
    }
    let (sr, sc) = (sr % m, sc % n);
    // Each output row is a source row rotated by sc: two contiguous copies per row, no per-element modulo.
    let mut out = Vec::with_capacity(m * n);
    for r in 0..m {
        let src = a.row((r + m - sr) % m);
        match src.as_slice() {
            Some(row) => {
                out.extend_from_slice(&row[n - sc..]);
                out.extend_from_slice(&row[..n - sc]);
            }
            None => out.extend((0..n).map(|c| src[(c + n - sc) % n].clone())),
        }
    }
    Array2::from_shape_vec((m, n), out).unwrap_or_else(|_| unreachable!("m * n elements were pushed"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    fn random<T: Float>(m: usize, n: usize, seed: u64) -> Array2<Complex<T>> {
        let mut rng = StdRng::seed_from_u64(seed);
        Array2::from_shape_fn((m, n), |_| {
            Complex::new(T::from_f64(rng.gen_range(-1.0..1.0)).unwrap(), T::from_f64(rng.gen_range(-1.0..1.0)).unwrap())
        })
    }

    fn max_err<T: Float>(a: &Array2<Complex<T>>, b: &Array2<Complex<f64>>) -> f64 {
        a.iter().zip(b.iter()).map(|(x, y)| (Complex::new(x.re.to_f64().unwrap(), x.im.to_f64().unwrap()) - y).norm()).fold(0.0, f64::max)
    }

    /// Odd, even, prime and mixed shapes, wider and narrower than one column strip.
    const SHAPES: &[(usize, usize)] = &[(1, 1), (1, 7), (5, 1), (8, 8), (7, 13), (16, 9), (17, 33), (31, 20), (12, 48)];

    fn check_against_naive<T: Float>(eps: f64) {
        for (i, &(m, n)) in SHAPES.iter().enumerate() {
            let x = random::<T>(m, n, 1000 + i as u64);
            let mut planner = Fft2Planner::<T>::new();
            let plan = planner.plan(m, n);
            for dir in [Direction::Forward, Direction::Inverse] {
                let want = dft2_naive(&x, dir);
                for par in [Parallelism::Sequential, Parallelism::Rayon] {
                    let mut got = x.clone();
                    plan.process(&mut got, dir, par).unwrap();
                    // The outputs are sums of N terms of magnitude <= sqrt(2), so |X| ~ sqrt(N); an FFT's
                    // relative error grows like eps * log2(N). Bound: eps * 8 * sqrt(N) * (log2(N) + 1)
                    // on the unscaled sum (faer's habit of a size-scaled tolerance).
                    let size = (m * n) as f64;
                    let scale = if dir == Direction::Forward { 1.0 } else { 1.0 / size };
                    let tol = eps * 8.0 * size.sqrt() * (size.log2() + 1.0) * scale;
                    let err = max_err(&got, &want);
                    assert!(err <= tol, "{m}x{n} {dir:?} {par:?}: error {err:e} > {tol:e}");
                }
            }
        }
    }

    #[test]
    fn f64_matches_naive_dft() {
        check_against_naive::<f64>(f64::EPSILON);
    }

    #[test]
    fn f32_matches_naive_dft() {
        check_against_naive::<f32>(f32::EPSILON as f64);
    }

    #[test]
    fn round_trip_and_parseval() {
        for (i, &(m, n)) in [(64usize, 64usize), (45, 77), (128, 30)].iter().enumerate() {
            let x = random::<f64>(m, n, 7 + i as u64);
            let mut y = x.clone();
            let plan = Fft2Planner::new().plan(m, n);
            plan.process(&mut y, Direction::Forward, Parallelism::Rayon).unwrap();
            let e_x: f64 = x.iter().map(|c| c.norm_sqr()).sum();
            let e_y: f64 = y.iter().map(|c| c.norm_sqr()).sum::<f64>() / (m * n) as f64;
            let size = (m * n) as f64;
            assert!((e_x - e_y).abs() <= f64::EPSILON * 8.0 * size * e_x, "Parseval {m}x{n}: {e_x} vs {e_y}");
            plan.process(&mut y, Direction::Inverse, Parallelism::Rayon).unwrap();
            let err = x.iter().zip(y.iter()).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
            assert!(err <= f64::EPSILON * 8.0 * size.log2() * 4.0, "round trip {m}x{n}: {err:e}");
        }
    }

    #[test]
    fn sequential_and_parallel_agree_bit_for_bit() {
        let x = random::<f64>(96, 80, 3);
        let plan = Fft2Planner::new().plan(96, 80);
        let (mut a, mut b) = (x.clone(), x);
        plan.process(&mut a, Direction::Forward, Parallelism::Sequential).unwrap();
        plan.process(&mut b, Direction::Forward, Parallelism::Rayon).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn refuses_wrong_shape_and_layout() {
        let plan = Fft2Planner::<f64>::new().plan(4, 4);
        let mut a = Array2::<Complex<f64>>::zeros((4, 5));
        assert!(plan.process(&mut a, Direction::Forward, Parallelism::Sequential).is_err());
        let mut t = Array2::<Complex<f64>>::zeros((4, 4)).reversed_axes();
        assert!(plan.process(&mut t, Direction::Forward, Parallelism::Sequential).is_err());
        let mut e = Array2::<Complex<f64>>::zeros((3, 0));
        assert!(fft2(&mut e, Direction::Forward, Parallelism::Rayon).is_err());
    }

    #[test]
    fn shifts_invert_each_other_and_centre_the_origin() {
        for (m, n) in [(4usize, 4usize), (5, 7), (6, 3)] {
            let a = Array2::from_shape_fn((m, n), |(r, c)| r * 100 + c);
            assert_eq!(ifftshift(&fftshift(&a)), a);
            // ifftshift moves the grid origin (m/2, n/2) to index 0.
            assert_eq!(ifftshift(&a)[[0, 0]], (m / 2) * 100 + n / 2);
        }
    }
}
