//! Mirror-symmetry reduction at normal incidence.
//!
//! Every layer's pattern is centred, so the cell is symmetric under `x -> -x` and `y -> -y`. At normal
//! incidence the zero order has `k = 0` and the retained orders are closed under `m -> -m`, `n -> -n`, so the
//! mode problem splits into parity sectors. An x-polarised source is odd under `x -> -x` and even under
//! `y -> -y`: its field has `e_x` even in both `m` and `n`, `e_y` odd in both, and (from `dH/dz = Q E`) `h_x`
//! odd in both, `h_y` even in both. A y-polarised source is the other sector (`e_x` odd-odd, `e_y`
//! even-even). Each sector is about a quarter of the `2N` unknowns, so the eigenproblem and every dense
//! operation cost about 1/64 as much; building the permittivity tensor in the whole space remains, and a
//! whole solve is about 25x faster at 200 orders (`metaii bench rcwa`).
//!
//! A [`Basis`] is a set of orthonormal columns in the `2N` space of `(x, y)` order amplitudes, each column a
//! parity-adapted combination of the (up to four) orders `(+-m, +-n)`; the identity basis serves the general
//! case, so one code path solves both.

use super::dense::Scalar;
use faer::{Mat, c64};

/// Orthonormal columns, each a sparse list of `(row, coefficient)`.
#[derive(Clone, Debug)]
pub(crate) struct Basis {
    pub cols: Vec<Vec<(usize, f64)>>,
}

impl Basis {
    /// The identity on `n` rows.
    pub fn identity(n: usize) -> Self {
        Basis { cols: (0..n).map(|i| vec![(i, 1.0)]).collect() }
    }

    /// Number of columns.
    pub fn len(&self) -> usize {
        self.cols.len()
    }

    /// Columns of one component (rows offset by `offset`) with parity `even_m`, `even_n` over the orders.
    fn component(ords: &[(i32, i32)], offset: usize, even_m: bool, even_n: bool, cols: &mut Vec<Vec<(usize, f64)>>) {
        let lookup: std::collections::HashMap<(i32, i32), usize> = ords.iter().enumerate().map(|(i, &o)| (o, i)).collect();
        let index = |o: (i32, i32)| lookup.get(&o).copied();
        for &(m, n) in ords {
            if m < 0 || n < 0 || (!even_m && m == 0) || (!even_n && n == 0) {
                continue;
            }
            let mut members: Vec<(usize, f64)> = Vec::with_capacity(4);
            for (sm, sn) in [(1, 1), (-1, 1), (1, -1), (-1, -1)] {
                let o = (sm * m, sn * n);
                if members.iter().any(|&(i, _)| ords[i - offset] == o) {
                    continue;
                }
                let sign = (if sm < 0 && !even_m { -1.0 } else { 1.0 }) * (if sn < 0 && !even_n { -1.0 } else { 1.0 });
                let i = index(o).expect("the truncation is closed under mirror images");
                members.push((i + offset, sign));
            }
            let norm = 1.0 / (members.len() as f64).sqrt();
            cols.push(members.into_iter().map(|(i, s)| (i, s * norm)).collect());
        }
    }

    /// The scalar functions on the orders with parity `even_m` under `m -> -m` and `even_n` under `n -> -n`:
    /// one class of the four into which every convolution matrix of a centred pattern splits.
    pub fn scalar(ords: &[(i32, i32)], even_m: bool, even_n: bool) -> Basis {
        let mut cols = Vec::new();
        Self::component(ords, 0, even_m, even_n, &mut cols);
        Basis { cols }
    }

    /// The E and H bases of one normal-incidence sector: `x_even` picks the x-polarised sector (`e_x`
    /// even-even), otherwise the y-polarised one (`e_x` odd-odd).
    pub fn sector(ords: &[(i32, i32)], x_even: bool) -> (Basis, Basis) {
        let n = ords.len();
        let (mut e, mut h) = (Vec::new(), Vec::new());
        Self::component(ords, 0, x_even, x_even, &mut e);
        Self::component(ords, n, !x_even, !x_even, &mut e);
        Self::component(ords, 0, !x_even, !x_even, &mut h);
        Self::component(ords, n, x_even, x_even, &mut h);
        (Basis { cols: e }, Basis { cols: h })
    }

    /// `rows^T a cols`: the operator whose entry `(i, j)` is `a(i, j)` restricted to the two bases (the
    /// operator is never formed whole).
    #[cfg(test)]
    pub fn project_with<T: Scalar>(rows: &Basis, cols: &Basis, a: impl Fn(usize, usize) -> T) -> Mat<T> {
        Mat::from_fn(rows.len(), cols.len(), |r, c| {
            let mut acc = T::of(c64::new(0.0, 0.0));
            for &(i, u) in &rows.cols[r] {
                for &(j, v) in &cols.cols[c] {
                    acc = acc + a(i, j) * (u * v);
                }
            }
            acc
        })
    }

    /// [`Basis::project_with`] for an operator that commutes with the mirrors (every layer's `P` and `Q` at
    /// normal incidence): `a cols[c]` then lies in `cols[c]`'s parity class, so it is `rows[r]` times its own
    /// value at `rows[r]`'s first member `i0` over that member's coefficient `u0`, and
    /// `rows[r]^T a cols[c] = (a cols[c])_i0 / u0`: one row of each column's sum, not all of them (four terms
    /// an entry instead of up to sixteen). Equal to `project_with` up to the rounding of `a`'s symmetry
    /// (tested).
    pub fn project_invariant_with<T: Scalar>(rows: &Basis, cols: &Basis, a: impl Fn(usize, usize) -> T) -> Mat<T> {
        Mat::from_fn(rows.len(), cols.len(), |r, c| {
            let (i0, u0) = rows.cols[r][0];
            let mut acc = T::of(c64::new(0.0, 0.0));
            for &(j, v) in &cols.cols[c] {
                acc = acc + a(i0, j) * v;
            }
            acc * (1.0 / u0)
        })
    }

    /// `rows^T v` for a column vector.
    pub fn restrict(&self, v: &Mat<c64>) -> Mat<c64> {
        Mat::from_fn(self.len(), 1, |r, _| self.cols[r].iter().map(|&(i, u)| v[(i, 0)] * u).sum())
    }

    /// `basis c` back in the full space of `n` rows.
    pub fn expand(&self, c: &Mat<c64>, n: usize) -> Mat<c64> {
        let mut out = Mat::<c64>::zeros(n, 1);
        for (r, col) in self.cols.iter().enumerate() {
            for &(i, u) in col {
                out[(i, 0)] += c[(r, 0)] * u;
            }
        }
        out
    }
}
