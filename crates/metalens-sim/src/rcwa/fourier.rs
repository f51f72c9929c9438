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
use faer::c64;
use num_complex::Complex64;
use std::f64::consts::PI;

use super::dense::Dense;
use super::{Layer, Shape, scaled};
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

/// The permittivity tensor of one layer in the retained orders, in Rumpf's convention (conjugated).
pub(crate) struct EpsTensor {
    /// `eps_xx`, `eps_xy`, `eps_yx`, `eps_yy` (in-plane, `D = eps E`).
    pub xx: Mat<c64>,
    pub xy: Option<Mat<c64>>,
    pub yx: Option<Mat<c64>>,
    pub yy: Mat<c64>,
    /// The inverse of Laurent's `eps_zz` matrix (what `P` needs).
    pub zz_inv: Mat<c64>,
}

fn conj(a: Mat<c64>) -> Mat<c64> {
    Mat::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)].conj())
}

/// The convolution matrix of a function from its coefficients (the module's index convention). Each
/// coefficient is evaluated once per difference `(p, q)`, not once per matrix entry.
fn toeplitz(ords: &[(i32, i32)], f: impl Fn(i32, i32) -> Complex64) -> Mat<c64> {
    let mp = 2 * ords.iter().map(|o| o.0.abs()).max().unwrap_or(0);
    let mq = 2 * ords.iter().map(|o| o.1.abs()).max().unwrap_or(0);
    let w = (2 * mp + 1) as usize;
    let table: Vec<Complex64> = (0..(2 * mq + 1) as usize * w).map(|k| f((k % w) as i32 - mp, (k / w) as i32 - mq)).collect();
    Mat::from_fn(ords.len(), ords.len(), |i, j| {
        let (p, q) = (ords[j].0 - ords[i].0, ords[j].1 - ords[i].1);
        table[(q + mq) as usize * w + (p + mp) as usize]
    })
}

/// Build the tensor of a patterned layer under `rule`.
pub(crate) fn tensor(
    layer: &Layer,
    period: (f64, f64),
    ords: &[(i32, i32)],
    rule: Factorization,
    la: &Dense,
    normals: &NormalCache,
) -> EpsTensor {
    let laurent = toeplitz(ords, |p, q| coefficient(layer, period, p, q, |e| e));
    let zz_inv = conj(la.inv(&laurent));
    let Some((shape, ip)) = layer.pillar else {
        let l = conj(laurent);
        return EpsTensor { xx: l.clone(), xy: None, yx: None, yy: l, zz_inv };
    };
    let (a, b) = match shape {
        Shape::Rectangle { wx, wy } | Shape::Checkerboard { wx, wy } => (wx, wy),
        Shape::Ellipse { dx, dy } => (dx, dy),
    };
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
            let inverse = toeplitz(ords, |p, q| coefficient(layer, period, p, q, |e| 1.0 / e));
            let delta = &laurent - la.inv(&inverse);
            let (nxx, nxy, nyy) = normal_field(ords, dx, dy, period, normals);
            // The symmetrised product (Delta N + N Delta) / 2 keeps the tensor Hermitian for lossless
            // media, so energy is conserved at every truncation (Delta N alone loses a few 1e-3).
            let sym = |n: &Mat<c64>| scaled(&(la.mul(&delta, n) + la.mul(n, &delta)), 0.5);
            let xx = &laurent - sym(&nxx);
            let xy = -sym(&nxy);
            let yy = &laurent - sym(&nyy);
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
fn zigzag(ords: &[(i32, i32)], eb: Complex64, ep: Complex64, fa: f64, fb: f64, swap: bool, corner: bool, la: &Dense) -> Mat<c64> {
    let a_idx = |o: (i32, i32)| if swap { o.1 } else { o.0 };
    let b_idx = |o: (i32, i32)| if swap { o.0 } else { o.1 };
    let ma = ords.iter().map(|&o| a_idx(o).abs()).max().unwrap_or(0);
    let size = (2 * ma + 1) as usize;
    let line = |shift: bool| {
        let g = |p: i32| {
            let d = if p == 0 { 1.0 / eb } else { Complex64::new(0.0, 0.0) };
            let sign = if shift && p.rem_euclid(2) == 1 { -1.0 } else { 1.0 };
            d + (1.0 / ep - 1.0 / eb) * fa * sinc(PI * p as f64 * fa) * sign
        };
        la.inv(&Mat::from_fn(size, size, |i, j| g(j as i32 - i as i32)))
    };
    let centred = line(false);
    let shifted = if corner { Some(line(true)) } else { None };
    // The bands of lines along `b`: the centred band's indicator, and the corner band's (shifted by half a period).
    let s = |q: i32| fb * sinc(PI * q as f64 * fb);
    let s_corner = |q: i32| if corner { s(q) * if q.rem_euclid(2) == 1 { -1.0 } else { 1.0 } } else { 0.0 };
    Mat::from_fn(ords.len(), ords.len(), |i, j| {
        let (ai, aj) = (a_idx(ords[i]), a_idx(ords[j]));
        let q = b_idx(ords[j]) - b_idx(ords[i]);
        let (ri, rj) = ((ai + ma) as usize, (aj + ma) as usize);
        let mut v = centred[(ri, rj)] * s(q);
        if let Some(m) = &shifted {
            v += m[(ri, rj)] * s_corner(q);
        }
        if ai == aj {
            v += eb * (if q == 0 { 1.0 } else { 0.0 } - s(q) - s_corner(q));
        }
        v
    })
}

/// Convolution matrices of `n_x^2`, `n_x n_y`, `n_y^2` for the unit field normal to the ellipses
/// `(x / a)^2 + (y / b)^2 = const` of diameters `(dx, dy)`, by a separable direct DFT of the field sampled at
/// cell-centred points (the field is smooth except at the centre, which no sample hits, and the cell edge,
/// where `n_x n_y` changes sign in the background; an inexact normal field only slows convergence, it does
/// not change the limit).
fn normal_field(ords: &[(i32, i32)], dx: f64, dy: f64, period: (f64, f64), cache: &NormalCache) -> (Mat<c64>, Mat<c64>, Mat<c64>) {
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
    (toeplitz(ords, |p, q| at(0, p, q)), toeplitz(ords, |p, q| at(1, p, q)), toeplitz(ords, |p, q| at(2, p, q)))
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
