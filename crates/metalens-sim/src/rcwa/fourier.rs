//! The permittivity of a patterned layer in the plane-wave basis: Laurent's rule and Li's rules.
//!
//! **Index convention.** Order `(m, n)` carries the in-plane wavevector `k_inc - 2 pi (m / Lx, n / Ly)`, so
//! multiplying a field by `f(x, y) = sum f_pq exp(2 pi i (p x / Lx + q y / Ly))` gives the matrix
//! `F[i, j] = f_(m_j - m_i, n_j - n_i)`. Every matrix here is built in the toolkit's `exp(-i omega t)`
//! convention and conjugated once, at the end, for Rumpf's equations (see the parent module).
//!
//! **Why the rule matters.** A product `D = eps E` of two functions that jump at the same interface converges
//! slowly when truncated as `[[eps]] [[E]]` (Laurent's rule); where `D` is continuous and `E` jumps (the
//! field component normal to an interface) the inverse rule `[[1 / eps]]^-1 [[E]]` converges fast
//! (Li, "Use of Fourier series in the analysis of discontinuous periodic structures", JOSA A 13, 1870, 1996,
//! theorems 1-3). In 2-D:
//! - rectangles take Li's zigzag rule (Li, "New formulation of the Fourier modal method for crossed
//!   surface-relief gratings", JOSA A 14, 2758, 1997, eqs. 41-42): `eps_xx` is the inverse rule along x (per
//!   row of the cell) followed by Laurent's rule along y, `eps_yy` the transpose of that recipe, and no
//!   off-diagonal terms;
//! - ellipses take the normal-vector formulation (Schuster, Ruoff, Kerwien, Rafler and Osten, "Normal vector
//!   method for convergence improvement using the RCWA for crossed gratings", JOSA A 24, 2880, 2007, eq. 14;
//!   Liu and Fan, S4, CPC 183, 2233, 2012): `eps = [[eps]] - ([[eps]] - [[1 / eps]]^-1) [[n n^T]]` with the
//!   smooth field `n ~ (x / a^2, y / b^2)` normal to every ellipse of the same aspect. It reduces to Li's
//!   inverse rule for a lamellar grating, where `n` is constant.
//!
//! The z component (tangential to every side wall) keeps Laurent's rule under both.

use faer::Mat;
use num_complex::Complex64;
use std::f64::consts::PI;

use super::dense::Dense;
use super::dense::Scalar;
use super::symmetry::Basis;
use super::{Layer, Shape};
use std::sync::{Arc, Mutex};

/// How the permittivity's Fourier series is factorised against the fields.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Factorization {
    /// Laurent's rule: the permittivity's convolution matrix for every component (slow for the field
    /// component normal to an interface).
    Laurent,
    /// Li's rules (the default): the inverse rule across each interface and Laurent's rule along it, as
    /// Li's zigzag rule for rectangles and the normal-vector formulation for ellipses.
    #[default]
    Li,
}

impl Factorization {
    /// The name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Factorization::Laurent => "laurent",
            Factorization::Li => "li",
        }
    }
}

fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-12 { 1.0 } else { x.sin() / x }
}

/// Fourier coefficient `(p, q)` of the pillar's indicator function (1 inside, 0 outside), in closed form:
/// sinc products for a rectangle, the Airy form `2 J1(rho) / rho` for an ellipse.
pub fn indicator_coefficient(shape: Shape, period: (f64, f64), p: i32, q: i32) -> f64 {
    let (lx, ly) = period;
    match shape {
        Shape::Rectangle { wx, wy } => wx * wy / (lx * ly) * sinc(PI * p as f64 * wx / lx) * sinc(PI * q as f64 * wy / ly),
        Shape::Ellipse { dx, dy } => {
            let area = PI * dx * dy / 4.0 / (lx * ly);
            let rho = PI * ((p as f64 * dx / lx).powi(2) + (q as f64 * dy / ly).powi(2)).sqrt();
            if rho < 1e-12 { area } else { area * 2.0 * libm::j1(rho) / rho }
        }
        // The corner copy is the centred one shifted by half the period: a factor (-1)^(p + q).
        Shape::Checkerboard { wx, wy } => {
            let centred = indicator_coefficient(Shape::Rectangle { wx, wy }, period, p, q);
            centred * (1.0 + if (p + q).rem_euclid(2) == 0 { 1.0 } else { -1.0 })
        }
    }
}

/// Fourier coefficient `(p, q)` of `g(eps)` over the layer, for a function `g` of the permittivity (the
/// permittivity itself, or its inverse): `g(eps_b) delta + (g(eps_p) - g(eps_b)) chi_pq`.
fn coefficient(layer: &Layer, period: (f64, f64), p: i32, q: i32, g: fn(Complex64) -> Complex64) -> Complex64 {
    let gb = g(layer.index * layer.index);
    let base = if p == 0 && q == 0 { gb } else { Complex64::new(0.0, 0.0) };
    match layer.pillar {
        None => base,
        Some((shape, ip)) => base + (g(ip * ip) - gb) * indicator_coefficient(shape, period, p, q),
    }
}

/// Fourier coefficient `(m, n)` of the layer's permittivity, `eps(x, y) = sum eps_mn exp(2 pi i (m x / Lx + n y / Ly))`.
pub fn eps_coefficient(layer: &Layer, period: (f64, f64), m: i32, n: i32) -> Complex64 {
    coefficient(layer, period, m, n, |e| e)
}

/// The permittivity tensor of one layer in the retained orders, in Rumpf's convention (conjugated), with
/// entries of type `T`: `c64`, or `f64` for a lossless layer, whose centred pattern makes every coefficient
/// real.
pub(crate) struct EpsTensor<T> {
    /// `eps_xx`, `eps_xy`, `eps_yx`, `eps_yy` (in-plane, `D = eps E`).
    pub xx: Mat<T>,
    pub xy: Option<Mat<T>>,
    pub yx: Option<Mat<T>>,
    pub yy: Mat<T>,
    /// The inverse of Laurent's `eps_zz` matrix (what `P` needs).
    pub zz_inv: Mat<T>,
}

fn conj<T: Scalar>(a: Mat<T>) -> Mat<T> {
    Mat::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)].conj())
}

fn sub<T: Scalar>(a: &Mat<T>, b: &Mat<T>) -> Mat<T> {
    Mat::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)] - b[(i, j)])
}

/// A function's Fourier coefficients at every difference of two retained orders, each evaluated once.
pub(crate) struct Table<T> {
    mp: i32,
    mq: i32,
    values: Vec<T>,
}

impl<T: Scalar> Table<T> {
    fn new(ords: &[(i32, i32)], f: impl Fn(i32, i32) -> Complex64) -> Self {
        let mp = 2 * ords.iter().map(|o| o.0.abs()).max().unwrap_or(0);
        let mq = 2 * ords.iter().map(|o| o.1.abs()).max().unwrap_or(0);
        let w = (2 * mp + 1) as usize;
        let values = (0..(2 * mq + 1) as usize * w).map(|k| T::of(f((k % w) as i32 - mp, (k / w) as i32 - mq))).collect();
        Table { mp, mq, values }
    }

    /// The coefficient of the difference `(p, q)`.
    fn at(&self, p: i32, q: i32) -> T {
        self.values[(q + self.mq) as usize * (2 * self.mp + 1) as usize + (p + self.mp) as usize]
    }

    /// Entry `(i, j)` of the convolution matrix (the module's index convention).
    fn entry(&self, ords: &[(i32, i32)], i: usize, j: usize) -> T {
        self.at(ords[j].0 - ords[i].0, ords[j].1 - ords[i].1)
    }

    /// The whole convolution matrix.
    fn matrix(&self, ords: &[(i32, i32)]) -> Mat<T> {
        Mat::from_fn(ords.len(), ords.len(), |i, j| self.entry(ords, i, j))
    }
}

/// The four parity classes of scalar functions on the retained orders, even or odd under `m -> -m` and under
/// `n -> -n` (class `2 odd_m + odd_n`), each an orthonormal basis of mirror-image combinations. The
/// convolution matrix of a function even about each axis separately (`x -> -x` and `y -> -y`) maps each class
/// to itself,
/// so its inverse and products are those of four blocks of about `N / 4` orders (1/16 of the work); one odd
/// about both axes (`n_x n_y`) maps class `k` to class `3 - k`.
pub(crate) struct Classes {
    bases: [Basis; 4],
    /// Per order, per class: its column and coefficient there.
    member: Vec<[Option<(usize, f64)>; 4]>,
}

impl Classes {
    pub(crate) fn new(ords: &[(i32, i32)]) -> Self {
        let bases = [(true, true), (true, false), (false, true), (false, false)].map(|(m, n)| Basis::scalar(ords, m, n));
        let mut member = vec![[None; 4]; ords.len()];
        for (k, b) in bases.iter().enumerate() {
            for (c, col) in b.cols.iter().enumerate() {
                for &(i, u) in col {
                    member[i][k] = Some((c, u));
                }
            }
        }
        Classes { bases, member }
    }

    /// Block `(a, b)` of a convolution matrix (class `a`'s rows, `b`'s columns), for a function whose matrix
    /// maps class `b` into class `a`.
    fn block<T: Scalar>(&self, ords: &[(i32, i32)], f: &Table<T>, a: usize, b: usize) -> Mat<T> {
        Basis::project_invariant_with(&self.bases[a], &self.bases[b], |i, j| f.entry(ords, i, j))
    }

    /// The `N x N` matrix whose blocks are `blocks` (`(a, b, M)`: `M` maps class `b` into class `a`).
    fn assemble<T: Scalar>(&self, blocks: &[(usize, usize, Mat<T>)]) -> Mat<T> {
        let n = self.member.len();
        Mat::from_fn(n, n, |i, j| {
            let mut acc = T::of(Complex64::new(0.0, 0.0));
            for (a, b, m) in blocks {
                if let (Some((r, u)), Some((c, v))) = (self.member[i][*a], self.member[j][*b]) {
                    acc = acc + m[(r, c)] * (u * v);
                }
            }
            acc
        })
    }

    /// The inverse of an even function's convolution matrix, class by class.
    fn inverse<T: Scalar>(&self, ords: &[(i32, i32)], f: &Table<T>, la: &Dense) -> Mat<T> {
        self.assemble(&self.even_blocks(ords, f).iter().map(|(k, m)| (*k, *k, la.inv(m))).collect::<Vec<_>>())
    }

    /// An even function's non-empty diagonal blocks.
    fn even_blocks<T: Scalar>(&self, ords: &[(i32, i32)], f: &Table<T>) -> Vec<(usize, Mat<T>)> {
        (0..4).filter(|&k| self.bases[k].len() > 0).map(|k| (k, self.block(ords, f, k, k))).collect()
    }
}

/// Whether a layer's tensor is real: lossless background and pillar (the pattern is centred, so each
/// coefficient of an even function is real, and the normal field's products are even or odd in both axes).
pub(crate) fn is_real(layer: &Layer) -> bool {
    layer.index.im == 0.0 && layer.pillar.is_none_or(|(_, ip)| ip.im == 0.0)
}

/// Build the tensor of a patterned layer under `rule`, in `T` (`f64` only when [`is_real`]).
pub(crate) fn tensor<T: Scalar>(
    layer: &Layer,
    period: (f64, f64),
    ords: &[(i32, i32)],
    rule: Factorization,
    la: &Dense,
    normals: &NormalCache,
) -> EpsTensor<T> {
    let eps = Table::new(ords, |p, q| coefficient(layer, period, p, q, |e| e));
    let classes = Classes::new(ords);
    let laurent: Mat<T> = eps.matrix(ords);
    let zz_inv = conj(classes.inverse(ords, &eps, la));
    let Some((shape, ip)) = layer.pillar else {
        let l = conj(laurent);
        return EpsTensor { xx: l.clone(), xy: None, yx: None, yy: l, zz_inv };
    };
    let (a, b) = shape.widths();
    // A pillar of zero area (or no contrast) leaves a uniform layer, where every rule is Laurent's.
    let rule = if a == 0.0 || b == 0.0 || ip == layer.index { Factorization::Laurent } else { rule };
    match (rule, shape) {
        (Factorization::Laurent, _) => {
            let l = conj(laurent);
            EpsTensor { xx: l.clone(), xy: None, yx: None, yy: l, zz_inv }
        }
        (Factorization::Li, Shape::Rectangle { wx, wy } | Shape::Checkerboard { wx, wy }) => {
            let (eb, ep) = (layer.index * layer.index, ip * ip);
            let corner = matches!(shape, Shape::Checkerboard { .. });
            let xx = zigzag(ords, eb, ep, wx / period.0, wy / period.1, false, corner, la);
            let yy = zigzag(ords, eb, ep, wy / period.1, wx / period.0, true, corner, la);
            EpsTensor { xx: conj(xx), xy: None, yx: None, yy: conj(yy), zz_inv }
        }
        (Factorization::Li, Shape::Ellipse { dx, dy }) => {
            // Every factor class by class: Delta = [[eps]] - [[1 / eps]]^-1 per class.
            let inverse = Table::new(ords, |p, q| coefficient(layer, period, p, q, |e| 1.0 / e));
            let inverse_blocks = classes.even_blocks(ords, &inverse);
            let delta: Vec<Option<Mat<T>>> = (0..4)
                .map(|k| {
                    let (_, b) = inverse_blocks.iter().find(|(c, _)| *c == k)?;
                    Some(sub(&classes.block(ords, &eps, k, k), &la.inv(b)))
                })
                .collect();
            let (nxx, nxy, nyy) = normal_field::<T>(ords, dx, dy, period, normals);
            // The symmetrised product (Delta N + N Delta) / 2 keeps the tensor Hermitian for lossless
            // media, so energy is conserved at every truncation (Delta N alone loses a few 1e-3). For
            // n_x n_y, odd about both axes, the block from class k goes to class 3 - k.
            let sym = |n: &Table<T>, odd: bool| -> Mat<T> {
                let blocks: Vec<(usize, usize, Mat<T>)> = (0..4)
                    .filter_map(|k| {
                        let to = if odd { 3 - k } else { k };
                        let (d_to, d_from) = (delta[to].as_ref()?, delta[k].as_ref()?);
                        let nb = classes.block(ords, n, to, k);
                        let (dn, nd) = (la.mul(d_to, &nb), la.mul(&nb, d_from));
                        Some((to, k, Mat::from_fn(dn.nrows(), dn.ncols(), |i, j| (dn[(i, j)] + nd[(i, j)]) * 0.5)))
                    })
                    .collect();
                classes.assemble(&blocks)
            };
            let xx = sub(&laurent, &sym(&nxx, false));
            let xy = sym(&nxy, true);
            let xy = Mat::from_fn(xy.nrows(), xy.ncols(), |i, j| -xy[(i, j)]);
            let yy = sub(&laurent, &sym(&nyy, false));
            let yx = xy.clone();
            EpsTensor { xx: conj(xx), xy: Some(conj(xy)), yx: Some(conj(yx)), yy: conj(yy), zz_inv }
        }
    }
}

/// Li's zigzag rule for a centred rectangle of fractional widths `(fa, fb)` along the inverse-rule axis `a`
/// and the Laurent axis `b` (and, with `corner`, its copy on the cell corner): per line across `a` the
/// inverse rule (`[[1 / eps]]^-1` of that line), then Laurent's rule across `b` on the line-by-line matrices
/// (Li 1997, eqs. 41-42). The lines take at most three profiles: through the centred rectangle, through the
/// corner one (the same profile shifted by half the period, coefficients times `(-1)^p`), and background
/// (`eps_b I`). `swap` says `a` is y.
#[allow(clippy::too_many_arguments)]
fn zigzag<T: Scalar>(ords: &[(i32, i32)], eb: Complex64, ep: Complex64, fa: f64, fb: f64, swap: bool, corner: bool, la: &Dense) -> Mat<T> {
    let a_idx = |o: (i32, i32)| if swap { o.1 } else { o.0 };
    let b_idx = |o: (i32, i32)| if swap { o.0 } else { o.1 };
    let ma = ords.iter().map(|&o| a_idx(o).abs()).max().unwrap_or(0);
    let size = (2 * ma + 1) as usize;
    let line = |shift: bool| {
        let g = |p: i32| {
            let d = if p == 0 { 1.0 / eb } else { Complex64::new(0.0, 0.0) };
            let sign = if shift && p.rem_euclid(2) == 1 { -1.0 } else { 1.0 };
            T::of(d + (1.0 / ep - 1.0 / eb) * fa * sinc(PI * p as f64 * fa) * sign)
        };
        la.inv(&Mat::from_fn(size, size, |i, j| g(j as i32 - i as i32)))
    };
    let centred = line(false);
    let shifted = if corner { Some(line(true)) } else { None };
    // The bands of lines along `b`: the centred band's indicator, and the corner band's (shifted by half a period).
    // Tabulated by q (each sine once, not once per entry).
    let mb = ords.iter().map(|&o| b_idx(o).abs()).max().unwrap_or(0);
    let band = |q: i32| fb * sinc(PI * q as f64 * fb);
    let table: Vec<(f64, f64)> =
        (-2 * mb..=2 * mb).map(|q| (band(q), if corner { band(q) * if q.rem_euclid(2) == 1 { -1.0 } else { 1.0 } } else { 0.0 })).collect();
    let s = |q: i32| table[(q + 2 * mb) as usize].0;
    let s_corner = |q: i32| table[(q + 2 * mb) as usize].1;
    let eb = T::of(eb);
    Mat::from_fn(ords.len(), ords.len(), |i, j| {
        let (ai, aj) = (a_idx(ords[i]), a_idx(ords[j]));
        let q = b_idx(ords[j]) - b_idx(ords[i]);
        let (ri, rj) = ((ai + ma) as usize, (aj + ma) as usize);
        let mut v = centred[(ri, rj)] * s(q);
        if let Some(m) = &shifted {
            v = v + m[(ri, rj)] * s_corner(q);
        }
        if ai == aj {
            v = v + eb * (if q == 0 { 1.0 } else { 0.0 } - s(q) - s_corner(q));
        }
        v
    })
}

/// Convolution matrices of `n_x^2`, `n_x n_y`, `n_y^2` for the unit field normal to the ellipses
/// `(x / a)^2 + (y / b)^2 = const` of diameters `(dx, dy)`, by a separable direct DFT of the field sampled at
/// cell-centred points (the field is smooth except at the centre, which no sample hits, and the cell edge,
/// where `n_x n_y` changes sign in the background; an inexact normal field only slows convergence, it does
/// not change the limit).
fn normal_field<T: Scalar>(
    ords: &[(i32, i32)],
    dx: f64,
    dy: f64,
    period: (f64, f64),
    cache: &NormalCache,
) -> (Table<T>, Table<T>, Table<T>) {
    let mp = 2 * ords.iter().map(|o| o.0.abs()).max().unwrap_or(0);
    let mq = 2 * ords.iter().map(|o| o.1.abs()).max().unwrap_or(0);
    // In cell fractions u = x / Lx, v = y / Ly the normal is along (u Lx / a^2, v Ly / b^2): its direction
    // depends only on beta = (b^2 Lx) / (a^2 Ly), so every circle on a square lattice shares one field. The
    // coefficients are computed from the key alone (deterministic whichever width asks first) and cached by
    // the solver.
    let beta = (dy * dy * period.0) / (dx * dx * period.1);
    let coef = cache.get_or_insert((beta.to_bits(), mp, mq), || normal_coefficients(mp, mq, beta));
    let np = (2 * mp + 1) as usize;
    let at = |c: usize, p: i32, q: i32| coef[c][((q + mq) as usize) * np + (p + mp) as usize];
    (Table::new(ords, |p, q| at(0, p, q)), Table::new(ords, |p, q| at(1, p, q)), Table::new(ords, |p, q| at(2, p, q)))
}

type NormalCoefficients = Arc<Vec<Vec<Complex64>>>;
/// `(beta bits, mp, mq)`: what the coefficients depend on.
type NormalKey = (u64, i32, i32);

/// A bounded cache of normal-field coefficients, owned by a [`super::Solver`]: at most `capacity` entries, the
/// least recently used evicted when a new one arrives at a full cache. Thread-safe; a poisoned lock only turns
/// caching off (every value is computed from its key alone, so the cache never changes a result).
pub(crate) struct NormalCache {
    capacity: usize,
    /// The use counter and the entries.
    entries: Mutex<(u64, Vec<CacheEntry>)>,
}

/// A cached field: its key, coefficients and the tick of its last use.
type CacheEntry = (NormalKey, NormalCoefficients, u64);

impl NormalCache {
    pub(crate) fn new(capacity: usize) -> Self {
        NormalCache { capacity, entries: Mutex::new((0, Vec::new())) }
    }

    pub(crate) fn capacity(&self) -> usize {
        self.capacity
    }

    pub(crate) fn len(&self) -> usize {
        self.entries.lock().map_or(0, |g| g.1.len())
    }

    /// The coefficients of `key`, computed by `make` (outside the lock) when not cached.
    fn get_or_insert(&self, key: NormalKey, make: impl FnOnce() -> Vec<Vec<Complex64>>) -> NormalCoefficients {
        if let Ok(mut g) = self.entries.lock() {
            g.0 += 1;
            let tick = g.0;
            if let Some(e) = g.1.iter_mut().find(|e| e.0 == key) {
                e.2 = tick;
                return e.1.clone();
            }
        }
        let c = Arc::new(make());
        if self.capacity == 0 {
            return c;
        }
        if let Ok(mut g) = self.entries.lock() {
            g.0 += 1;
            let tick = g.0;
            // Another thread may have computed the same key meanwhile: keep one copy.
            if let Some(e) = g.1.iter_mut().find(|e| e.0 == key) {
                e.2 = tick;
                return e.1.clone();
            }
            if g.1.len() >= self.capacity
                && let Some(oldest) = g.1.iter().enumerate().min_by_key(|(_, e)| e.2).map(|(i, _)| i)
            {
                g.1.swap_remove(oldest);
            }
            g.1.push((key, c.clone(), tick));
        }
        c
    }
}

/// Fourier coefficients `(p, q)`, `|p| <= mp`, `|q| <= mq`, of `n_x^2`, `n_x n_y`, `n_y^2` (row-major in `q`)
/// of the field `n ~ (u, v / beta)` in cell fractions.
fn normal_coefficients(mp: i32, mq: i32, beta: f64) -> Vec<Vec<Complex64>> {
    let g = 256usize.max(8 * (mp.max(mq) as usize + 1)).next_power_of_two();
    let u: Vec<f64> = (0..g).map(|k| (k as f64 + 0.5) / g as f64 - 0.5).collect();
    let (a2, b2) = (1.0, beta);
    let np = (2 * mp + 1) as usize;
    let nq = (2 * mq + 1) as usize;
    // Row transforms first: rows[k][l][p] = sum_x f_k(x, y_l) exp(-2 pi i p x).
    let ex: Vec<Vec<Complex64>> = (0..np)
        .map(|pi| {
            let p = pi as i32 - mp;
            u.iter().map(|&x| Complex64::from_polar(1.0, -2.0 * PI * p as f64 * x)).collect()
        })
        .collect();
    let ey: Vec<Vec<Complex64>> = (0..nq)
        .map(|qi| {
            let q = qi as i32 - mq;
            u.iter().map(|&y| Complex64::from_polar(1.0, -2.0 * PI * q as f64 * y)).collect()
        })
        .collect();
    let mut coef = vec![vec![Complex64::new(0.0, 0.0); np * nq]; 3];
    let mut row = vec![vec![Complex64::new(0.0, 0.0); np]; 3];
    for (l, &y) in u.iter().enumerate() {
        for r in row.iter_mut() {
            r.iter_mut().for_each(|v| *v = Complex64::new(0.0, 0.0));
        }
        for (k, &x) in u.iter().enumerate() {
            let (nx, ny) = (x / a2, y / b2);
            let norm = nx * nx + ny * ny;
            let f = [nx * nx / norm, nx * ny / norm, ny * ny / norm];
            for (pi, e) in ex.iter().enumerate() {
                let w = e[k];
                for c in 0..3 {
                    row[c][pi] += w * f[c];
                }
            }
        }
        for (qi, e) in ey.iter().enumerate() {
            let w = e[l];
            for c in 0..3 {
                for pi in 0..np {
                    coef[c][qi * np + pi] += w * row[c][pi];
                }
            }
        }
    }
    let scale = 1.0 / (g * g) as f64;
    coef.iter_mut().for_each(|c| c.iter_mut().for_each(|v| *v *= scale));
    coef
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rcwa::orders;
    use faer::Par;

    /// The tensor as the whole-space algebra gives it (the reference for the class-by-class one): full
    /// convolution matrices, their inverses and the two products of the symmetrised rule.
    fn whole_space<T: Scalar>(layer: &Layer, period: (f64, f64), ords: &[(i32, i32)], la: &Dense) -> (Mat<T>, Mat<T>, Mat<T>) {
        let laurent: Mat<T> = Table::new(ords, |p, q| coefficient(layer, period, p, q, |e| e)).matrix(ords);
        let zz_inv = conj(la.inv(&laurent));
        let Some((Shape::Ellipse { dx, dy }, _)) = layer.pillar else { unreachable!("an ellipse") };
        let inverse: Mat<T> = Table::new(ords, |p, q| coefficient(layer, period, p, q, |e| 1.0 / e)).matrix(ords);
        let delta = sub(&laurent, &la.inv(&inverse));
        let (nxx, nxy, _) = normal_field::<T>(ords, dx, dy, period, &NormalCache::new(0));
        let sym = |n: &Mat<T>| {
            let (dn, nd) = (la.mul(&delta, n), la.mul(n, &delta));
            Mat::from_fn(dn.nrows(), dn.ncols(), |i, j| (dn[(i, j)] + nd[(i, j)]) * 0.5)
        };
        let xx = conj(sub(&laurent, &sym(&nxx.matrix(ords))));
        let xy = sym(&nxy.matrix(ords));
        (zz_inv, xx, conj(Mat::from_fn(xy.nrows(), xy.ncols(), |i, j| -xy[(i, j)])))
    }

    fn max_abs<T: Scalar>(a: &Mat<T>, b: &Mat<T>) -> (f64, f64) {
        let d = (0..a.nrows()).flat_map(|i| (0..a.ncols()).map(move |j| (i, j)));
        d.fold((0.0, 0.0), |(diff, size), (i, j)| {
            let (x, y) = (a[(i, j)].to_c64(), b[(i, j)].to_c64());
            (f64::max(diff, (x - y).norm()), f64::max(size, y.norm()))
        })
    }

    /// The class-by-class inverse and products give the whole-space tensor to rounding, in real and complex
    /// arithmetic (a lossy ellipse), for truncations whose classes differ in size.
    #[test]
    fn class_blocks_give_the_whole_space_tensor() {
        let la = Dense { par: Par::Seq };
        let period = (416e-9, 416e-9);
        for (harmonics, pillar) in [(49, Complex64::new(1.9, 0.0)), (97, Complex64::new(1.9, 0.0)), (21, Complex64::new(2.4, 0.3))] {
            let ords = orders(period, harmonics);
            let layer = Layer::patterned(500e-9, Complex64::new(1.0, 0.0), Shape::Ellipse { dx: 300e-9, dy: 220e-9 }, pillar);
            let check = |name: &str, (diff, size): (f64, f64)| {
                assert!(diff < 1e-13 * size.max(1.0), "{harmonics} orders, {pillar}: {name} differs by {diff:e} (of {size:e})");
            };
            if pillar.im == 0.0 {
                let t: EpsTensor<f64> = tensor(&layer, period, &ords, Factorization::Li, &la, &NormalCache::new(0));
                let (zz, xx, xy) = whole_space::<f64>(&layer, period, &ords, &la);
                check("zz_inv", max_abs(&t.zz_inv, &zz));
                check("xx", max_abs(&t.xx, &xx));
                check("xy", max_abs(t.xy.as_ref().unwrap(), &xy));
            }
            let t: EpsTensor<Complex64> = tensor(&layer, period, &ords, Factorization::Li, &la, &NormalCache::new(0));
            let (zz, xx, xy) = whole_space::<Complex64>(&layer, period, &ords, &la);
            check("complex zz_inv", max_abs(&t.zz_inv, &zz));
            check("complex xx", max_abs(&t.xx, &xx));
            check("complex xy", max_abs(t.xy.as_ref().unwrap(), &xy));
            // A rectangle and a checkerboard (Li's zigzag rule): the class-by-class inverse of [[eps]].
            for shape in [Shape::Rectangle { wx: 250e-9, wy: 120e-9 }, Shape::Checkerboard { wx: 150e-9, wy: 200e-9 }] {
                let layer = Layer::patterned(500e-9, Complex64::new(1.0, 0.0), shape, pillar);
                let t: EpsTensor<Complex64> = tensor(&layer, period, &ords, Factorization::Li, &la, &NormalCache::new(0));
                let laurent: Mat<Complex64> = Table::new(&ords, |p, q| coefficient(&layer, period, p, q, |e| e)).matrix(&ords);
                check("zigzag zz_inv", max_abs(&t.zz_inv, &conj(la.inv(&laurent))));
            }
        }
    }
}
