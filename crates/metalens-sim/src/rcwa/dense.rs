//! The dense linear algebra of a solve with its parallelism explicit: products, LU inverses and solves, and the
//! eigendecompositions, each given the `faer::Par` of the solver instead of faer's process-wide setting. Each
//! function is generic over the scalar (`f64` for the real path of a lossless layer, `c64` otherwise).
//!
//! Each function runs the same faer kernels, in the same order, as faer's operator and solver conveniences
//! (`&a * &b`, `a.partial_piv_lu().inverse()`, `.solve(b)`, `.eigen()`), which read the global setting; under
//! the same `Par` the results are bit-identical to those.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{ComputeEigenvectors, EvdError, evd_cplx, evd_real, evd_scratch};
use faer::linalg::lu::partial_pivoting::{factor, inverse, solve};
use faer::perm::PermRef;
use faer::traits::ComplexField;
use faer::traits::math_utils::{one, zero};
use faer::{Accum, Mat, Par, c64};

/// The two scalars a solve works in: `c64`, and `f64` where the problem is real.
pub(crate) trait Scalar:
    ComplexField
    + Copy
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Neg<Output = Self>
    + std::ops::Mul<f64, Output = Self>
{
    /// The value of a complex number: for `f64` its real part (the caller knows the imaginary part is zero,
    /// or rounding of a quantity that is real).
    fn of(c: c64) -> Self;
    /// The complex conjugate (the identity on `f64`).
    fn conj(self) -> Self;
    /// As a complex number.
    #[cfg(test)]
    fn to_c64(self) -> c64;
}

impl Scalar for f64 {
    fn of(c: c64) -> Self {
        c.re
    }
    fn conj(self) -> Self {
        self
    }
    #[cfg(test)]
    fn to_c64(self) -> c64 {
        c64::new(self, 0.0)
    }
}

impl Scalar for c64 {
    fn of(c: c64) -> Self {
        c
    }
    fn conj(self) -> Self {
        num_complex::Complex::conj(&self)
    }
    #[cfg(test)]
    fn to_c64(self) -> c64 {
        self
    }
}

/// Dense algebra under one parallelism (`Par::Seq` or `Par::rayon(n)`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Dense {
    pub par: Par,
}

/// An LU factorisation with partial (row) pivoting: unit lower `l`, upper `u`, the row permutation.
struct Lu<T> {
    l: Mat<T>,
    u: Mat<T>,
    fwd: Vec<usize>,
    bwd: Vec<usize>,
}

impl<T> Lu<T> {
    fn perm(&self) -> PermRef<'_, usize> {
        PermRef::new_checked(&self.fwd, &self.bwd, self.fwd.len())
    }
}

impl Dense {
    /// Dense algebra under a toolkit parallelism: faer's sequential path, or its threads on the rayon pool.
    pub fn new(parallelism: optics_core::fft::Parallelism) -> Self {
        Dense {
            par: match parallelism {
                optics_core::fft::Parallelism::Sequential => Par::Seq,
                optics_core::fft::Parallelism::Rayon => Par::rayon(0),
            },
        }
    }

    /// `a b`.
    pub fn mul<T: ComplexField>(&self, a: &Mat<T>, b: &Mat<T>) -> Mat<T> {
        assert_eq!(a.ncols(), b.nrows(), "matrix product of mismatched shapes");
        let mut out = Mat::zeros(a.nrows(), b.ncols());
        faer::linalg::matmul::matmul(out.as_mut(), Accum::Replace, a.as_ref(), b.as_ref(), one::<T>(), self.par);
        out
    }

    /// The LU factorisation of a square matrix (as faer's `PartialPivLu::new`).
    fn lu<T: ComplexField>(&self, a: &Mat<T>) -> Lu<T> {
        let n = a.nrows();
        assert_eq!(n, a.ncols(), "LU of a non-square matrix");
        let mut lu = a.to_owned();
        let (mut fwd, mut bwd) = (vec![0usize; n], vec![0usize; n]);
        let mut mem = MemBuffer::new(factor::lu_in_place_scratch::<usize, T>(n, n, self.par, Default::default()));
        factor::lu_in_place(lu.as_mut(), &mut fwd, &mut bwd, self.par, MemStack::new(&mut mem), Default::default());
        // Split as faer does: U the upper triangle, L the strict lower triangle with a unit diagonal.
        let mut u = Mat::<T>::zeros(n, n);
        u.copy_from_triangular_upper(lu.as_ref());
        let mut l = lu;
        for j in 0..n {
            for i in 0..j {
                l[(i, j)] = zero();
            }
            l[(j, j)] = one();
        }
        Lu { l, u, fwd, bwd }
    }

    /// `a^-1`.
    pub fn inv<T: ComplexField>(&self, a: &Mat<T>) -> Mat<T> {
        let lu = self.lu(a);
        let n = a.nrows();
        let mut out = Mat::zeros(n, n);
        let mut mem = MemBuffer::new(inverse::inverse_scratch::<usize, T>(n, self.par));
        inverse::inverse(out.as_mut(), lu.l.as_ref(), lu.u.as_ref(), lu.perm(), self.par, MemStack::new(&mut mem));
        out
    }

    /// `a^-1 b`.
    pub fn solve<T: ComplexField>(&self, a: &Mat<T>, b: &Mat<T>) -> Mat<T> {
        let lu = self.lu(a);
        let mut out = b.to_owned();
        let mut mem = MemBuffer::new(solve::solve_in_place_scratch::<usize, T>(a.nrows(), b.ncols(), self.par));
        solve::solve_in_place_with_conj(
            lu.l.as_ref(),
            lu.u.as_ref(),
            lu.perm(),
            faer::Conj::No,
            out.as_mut(),
            self.par,
            MemStack::new(&mut mem),
        );
        out
    }

    /// The eigendecomposition `a = U diag(s) U^-1`: `(U, s)`.
    pub fn eigen(&self, a: &Mat<c64>) -> Result<(Mat<c64>, Vec<c64>), EvdError> {
        let n = a.nrows();
        let mut u = Mat::zeros(n, n);
        let mut s = faer::diag::Diag::<c64>::zeros(n);
        let mut mem =
            MemBuffer::new(evd_scratch::<c64>(n, ComputeEigenvectors::No, ComputeEigenvectors::Yes, self.par, Default::default()));
        evd_cplx(a.as_ref(), s.as_mut(), None, Some(u.as_mut()), self.par, MemStack::new(&mut mem), Default::default())?;
        Ok((u, s.column_vector().iter().copied().collect()))
    }

    /// The eigendecomposition of a real matrix in real arithmetic (Hessenberg reduction and the real Schur
    /// form, about a third of the complex decomposition's work), returned as [`Dense::eigen`] returns it:
    /// `(U, s)` with `a = U diag(s) U^-1`. A complex-conjugate pair `s_j, s_(j+1) = conj(s_j)` comes from faer
    /// as the two real columns `(re, im)` of `s_j`'s eigenvector, which become `re + i im` and `re - i im`.
    pub fn eigen_real(&self, a: &Mat<f64>) -> Result<(Mat<c64>, Vec<c64>), EvdError> {
        let n = a.nrows();
        let mut u = Mat::<f64>::zeros(n, n);
        let (mut re, mut im) = (faer::diag::Diag::<f64>::zeros(n), faer::diag::Diag::<f64>::zeros(n));
        let mut mem =
            MemBuffer::new(evd_scratch::<f64>(n, ComputeEigenvectors::No, ComputeEigenvectors::Yes, self.par, Default::default()));
        evd_real(a.as_ref(), re.as_mut(), im.as_mut(), None, Some(u.as_mut()), self.par, MemStack::new(&mut mem), Default::default())?;
        let (re, im) = (re.column_vector(), im.column_vector());
        let s: Vec<c64> = (0..n).map(|j| c64::new(re[j], im[j])).collect();
        let mut w = Mat::<c64>::zeros(n, n);
        let mut j = 0;
        while j < n {
            if im[j] == 0.0 || j + 1 == n {
                for i in 0..n {
                    w[(i, j)] = c64::new(u[(i, j)], 0.0);
                }
                j += 1;
            } else {
                for i in 0..n {
                    w[(i, j)] = c64::new(u[(i, j)], u[(i, j + 1)]);
                    w[(i, j + 1)] = c64::new(u[(i, j)], -u[(i, j + 1)]);
                }
                j += 2;
            }
        }
        Ok((w, s))
    }
}
