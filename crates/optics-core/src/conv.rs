//! Linear 2-D convolution of real images by zero-padded FFTs, with the direct sum as its reference.
//!
//! `full` output has shape `(ih + kh - 1, iw + kw - 1)`; `same` output has the image's shape and puts the
//! kernel's sample `(kh / 2, kw / 2)` at the origin, the grid convention of [`crate::Grid`] (a PSF's peak at
//! index n/2 does not shift the image). For odd kernel sizes this is `scipy.signal.convolve(..., mode="same")`;
//! for even sizes scipy centres on `(k - 1) / 2`, one sample earlier. The
//! FFT size is padded to the next 2^a 3^b 5^c 7^d length, so the circular convolution equals the linear one
//! (no wrap-around) and rustfft's fast kernels apply.
//!
//! [`FftConvolver`] keeps the kernel's spectrum, for many images convolved with one PSF.

use crate::error::{Error, Result};
use crate::fft::{Direction, Fft2, Fft2Planner, Parallelism};
use ndarray::{Array2, ArrayView2, s};
use num_complex::Complex64;
use std::sync::Arc;

/// Which part of the linear convolution to return.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConvMode {
    /// Everything: `(ih + kh - 1) x (iw + kw - 1)`.
    Full,
    /// The image's shape, centred on kernel sample `(kh / 2, kw / 2)`.
    Same,
}

/// The smallest `m >= n` whose prime factors are all 2, 3, 5 or 7.
pub fn next_fast_len(n: usize) -> usize {
    let mut m = n.max(1);
    loop {
        let mut r = m;
        for p in [2, 3, 5, 7] {
            while r.is_multiple_of(p) {
                r /= p;
            }
        }
        if r == 1 {
            return m;
        }
        m += 1;
    }
}

/// Convolution with one fixed kernel, for images of one fixed shape; the kernel spectrum is computed once.
pub struct FftConvolver {
    image_shape: (usize, usize),
    kernel_shape: (usize, usize),
    mode: ConvMode,
    plan: Arc<Fft2<f64>>,
    kernel_spectrum: Array2<Complex64>,
    par: Parallelism,
}

impl FftConvolver {
    /// The bytes its kernel spectrum holds (the plan's twiddles are shared through the planner's cache).
    pub fn heap_bytes(&self) -> u64 {
        (self.kernel_spectrum.len() * std::mem::size_of::<Complex64>()) as u64
    }

    /// Prepare to convolve `(ih, iw)` images with `kernel`.
    pub fn new(kernel: ArrayView2<f64>, image_shape: (usize, usize), mode: ConvMode, par: Parallelism) -> Result<Self> {
        let (kh, kw) = kernel.dim();
        let (ih, iw) = image_shape;
        if kh == 0 || kw == 0 || ih == 0 || iw == 0 {
            return Err(Error::Shape(format!(
                "convolution needs non-empty arrays, got image {image_shape:?} and kernel {:?}",
                kernel.dim()
            )));
        }
        if kernel.iter().any(|v| !v.is_finite()) {
            return Err(Error::Invalid { field: "kernel".into(), expected: "finite values".into(), got: "NaN or infinity".into() });
        }
        let (ph, pw) = (next_fast_len(ih + kh - 1), next_fast_len(iw + kw - 1));
        let plan = Fft2Planner::new().plan(ph, pw);
        let mut k = Array2::zeros((ph, pw));
        k.slice_mut(s![..kh, ..kw]).zip_mut_with(&kernel, |d, v| *d = Complex64::new(*v, 0.0));
        plan.process(&mut k, Direction::Forward, par)?;
        Ok(FftConvolver { image_shape, kernel_shape: (kh, kw), mode, plan, kernel_spectrum: k, par })
    }

    /// Convolve one image.
    pub fn apply(&self, image: ArrayView2<f64>) -> Result<Array2<f64>> {
        if image.dim() != self.image_shape {
            return Err(Error::Shape(format!("convolver prepared for images of {:?}, got {:?}", self.image_shape, image.dim())));
        }
        let (ih, iw) = self.image_shape;
        let (kh, kw) = self.kernel_shape;
        let mut a = Array2::zeros(self.plan.shape());
        a.slice_mut(s![..ih, ..iw]).zip_mut_with(&image, |d, v| *d = Complex64::new(*v, 0.0));
        self.plan.process(&mut a, Direction::Forward, self.par)?;
        a.zip_mut_with(&self.kernel_spectrum, |x, k| *x *= k);
        self.plan.process(&mut a, Direction::Inverse, self.par)?;
        let (r0, c0, h, w) = match self.mode {
            ConvMode::Full => (0, 0, ih + kh - 1, iw + kw - 1),
            ConvMode::Same => (kh / 2, kw / 2, ih, iw),
        };
        Ok(a.slice(s![r0..r0 + h, c0..c0 + w]).mapv(|c| c.re))
    }
}

/// Linear convolution of `image` with `kernel` by FFT (one-shot; see [`FftConvolver`] to reuse a kernel).
pub fn convolve2d(image: ArrayView2<f64>, kernel: ArrayView2<f64>, mode: ConvMode, par: Parallelism) -> Result<Array2<f64>> {
    FftConvolver::new(kernel, image.dim(), mode, par)?.apply(image)
}

/// The reference: the defining double sum, O(ih iw kh kw). Same output conventions as [`convolve2d`].
pub fn convolve2d_direct(image: ArrayView2<f64>, kernel: ArrayView2<f64>, mode: ConvMode) -> Array2<f64> {
    let (ih, iw) = image.dim();
    let (kh, kw) = kernel.dim();
    let mut full = Array2::zeros((ih + kh - 1, iw + kw - 1));
    for ((r, c), &v) in image.indexed_iter() {
        for ((kr, kc), &k) in kernel.indexed_iter() {
            full[[r + kr, c + kc]] += v * k;
        }
    }
    match mode {
        ConvMode::Full => full,
        ConvMode::Same => full.slice(s![kh / 2..kh / 2 + ih, kw / 2..kw / 2 + iw]).to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    fn rand_img(m: usize, n: usize, seed: u64) -> Array2<f64> {
        let mut rng = StdRng::seed_from_u64(seed);
        Array2::from_shape_fn((m, n), |_| rng.gen_range(0.0..1.0))
    }

    #[test]
    fn fft_convolution_equals_direct_sum() {
        let cases = [((1, 1), (1, 1)), ((17, 23), (5, 3)), ((32, 32), (9, 9)), ((40, 13), (7, 12)), ((8, 8), (11, 11))];
        for (i, (is, ks)) in cases.into_iter().enumerate() {
            let img = rand_img(is.0, is.1, i as u64);
            let ker = rand_img(ks.0, ks.1, 100 + i as u64);
            for mode in [ConvMode::Full, ConvMode::Same] {
                let want = convolve2d_direct(img.view(), ker.view(), mode);
                let got = convolve2d(img.view(), ker.view(), mode, Parallelism::Rayon).unwrap();
                assert_eq!(got.dim(), want.dim());
                let n = (next_fast_len(is.0 + ks.0 - 1) * next_fast_len(is.1 + ks.1 - 1)) as f64;
                let scale = want.iter().cloned().fold(1.0, f64::max);
                let err = got.iter().zip(want.iter()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                assert!(err <= f64::EPSILON * 8.0 * n.log2() * scale * 4.0, "{is:?}*{ks:?} {mode:?}: {err:e}");
            }
        }
    }

    #[test]
    fn delta_kernel_is_identity_in_same_mode() {
        let img = rand_img(20, 15, 9);
        let mut k = Array2::zeros((5, 5));
        k[[2, 2]] = 1.0;
        let out = convolve2d(img.view(), k.view(), ConvMode::Same, Parallelism::Sequential).unwrap();
        assert!(out.iter().zip(img.iter()).all(|(a, b)| (a - b).abs() < 1e-13));
    }

    #[test]
    fn fast_lengths_and_errors() {
        assert_eq!(next_fast_len(1), 1);
        assert_eq!(next_fast_len(11), 12);
        assert_eq!(next_fast_len(1025), 1029);
        let img = rand_img(4, 4, 1);
        assert!(convolve2d(img.view(), Array2::zeros((0, 3)).view(), ConvMode::Full, Parallelism::Sequential).is_err());
        let mut k = Array2::zeros((2, 2));
        k[[0, 0]] = f64::NAN;
        assert!(convolve2d(img.view(), k.view(), ConvMode::Full, Parallelism::Sequential).is_err());
        let c = FftConvolver::new(k.view().mapv(|_| 1.0).view(), (4, 4), ConvMode::Same, Parallelism::Sequential).unwrap();
        assert!(c.apply(rand_img(3, 4, 2).view()).is_err());
    }
}
