//! The dense linear algebra of a solve with its parallelism explicit: products, LU inverses and solves, and the
//! complex eigendecomposition, each given the `faer::Par` of the solver instead of faer's process-wide setting.
//!
//! Each function runs the same faer kernels, in the same order, as faer's operator and solver conveniences
//! (`&a * &b`, `a.partial_piv_lu().inverse()`, `.solve(b)`, `.eigen()`), which read the global setting; under
//! the same `Par` the results are bit-identical to those.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{ComputeEigenvectors, evd_cplx, evd_scratch};
use faer::linalg::lu::partial_pivoting::{factor, inverse, solve};
use faer::perm::PermRef;
use faer::{Accum, Mat, Par, c64};

/// Dense algebra under one parallelism (`Par::Seq` or `Par::rayon(n)`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Dense {
    pub par: Par,
}

/// An LU factorisation with partial (row) pivoting: unit lower `l`, upper `u`, the row permutation.
struct Lu {
    l: Mat<c64>,
    u: Mat<c64>,
    fwd: Vec<usize>,
    bwd: Vec<usize>,
}

impl Lu {
    fn perm(&self) -> PermRef<'_, usize> {
        PermRef::new_checked(&self.fwd, &self.bwd, self.fwd.len())
    }
}

impl Dense {
    /// `a b`.
    pub fn mul(&self, a: &Mat<c64>, b: &Mat<c64>) -> Mat<c64> {
        assert_eq!(a.ncols(), b.nrows(), "matrix product of mismatched shapes");
        let mut out = Mat::zeros(a.nrows(), b.ncols());
        faer::linalg::matmul::matmul(out.as_mut(), Accum::Replace, a.as_ref(), b.as_ref(), c64::new(1.0, 0.0), self.par);
        out
    }

    /// The LU factorisation of a square matrix (as faer's `PartialPivLu::new`).
    fn lu(&self, a: &Mat<c64>) -> Lu {
        let n = a.nrows();
        assert_eq!(n, a.ncols(), "LU of a non-square matrix");
        let mut lu = a.to_owned();
        let (mut fwd, mut bwd) = (vec![0usize; n], vec![0usize; n]);
        let mut mem = MemBuffer::new(factor::lu_in_place_scratch::<usize, c64>(n, n, self.par, Default::default()));
        factor::lu_in_place(lu.as_mut(), &mut fwd, &mut bwd, self.par, MemStack::new(&mut mem), Default::default());
        // Split as faer does: U the upper triangle, L the strict lower triangle with a unit diagonal.
        let mut u = Mat::<c64>::zeros(n, n);
        u.copy_from_triangular_upper(lu.as_ref());
        let mut l = lu;
        for j in 0..n {
            for i in 0..j {
                l[(i, j)] = c64::new(0.0, 0.0);
            }
            l[(j, j)] = c64::new(1.0, 0.0);
        }
        Lu { l, u, fwd, bwd }
    }

    /// `a^-1`.
    pub fn inv(&self, a: &Mat<c64>) -> Mat<c64> {
        let lu = self.lu(a);
        let n = a.nrows();
        let mut out = Mat::zeros(n, n);
        let mut mem = MemBuffer::new(inverse::inverse_scratch::<usize, c64>(n, self.par));
        inverse::inverse(out.as_mut(), lu.l.as_ref(), lu.u.as_ref(), lu.perm(), self.par, MemStack::new(&mut mem));
        out
    }

    /// `a^-1 b`.
    pub fn solve(&self, a: &Mat<c64>, b: &Mat<c64>) -> Mat<c64> {
        let lu = self.lu(a);
        let mut out = b.to_owned();
        let mut mem = MemBuffer::new(solve::solve_in_place_scratch::<usize, c64>(a.nrows(), b.ncols(), self.par));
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
    pub fn eigen(&self, a: &Mat<c64>) -> Result<(Mat<c64>, Vec<c64>), faer::linalg::evd::EvdError> {
        let n = a.nrows();
        let mut u = Mat::zeros(n, n);
        let mut s = faer::diag::Diag::<c64>::zeros(n);
        let mut mem =
            MemBuffer::new(evd_scratch::<c64>(n, ComputeEigenvectors::No, ComputeEigenvectors::Yes, self.par, Default::default()));
        evd_cplx(a.as_ref(), s.as_mut(), None, Some(u.as_mut()), self.par, MemStack::new(&mut mem), Default::default())?;
        Ok((u, s.column_vector().iter().copied().collect()))
    }
}
