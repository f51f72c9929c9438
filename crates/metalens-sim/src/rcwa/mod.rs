//! Rigorous coupled-wave analysis (the Fourier modal method) of 2-D periodic layer stacks: the solver behind
//! the nanopillar phase library.
//!
//! **Formulation.** The scattering-matrix RCWA of Rumpf, "Improved formulation of scattering matrices for
//! semi-analytical methods that is consistent with convention", PIER B 35, 241 (2011): fields expanded in
//! the retained plane-wave orders `(m, n)` of the lattice, each layer's modes from the eigenproblem
//! `Omega^2 = P Q` (uniform layers solved analytically, no eigenproblem), layer S-matrices referred to a
//! zero-thickness vacuum gap and composed by the Redheffer star product, which is unconditionally stable for
//! thick layers (only decaying exponentials appear). Rumpf writes fields with `exp(+j omega t)`; this module
//! takes and returns quantities in the toolkit's `exp(-i omega t)` convention (docs/conventions.md: a lossy
//! index has a positive imaginary part) and converts by complex conjugation, which maps one convention onto
//! the other exactly.
//!
//! **Truncation.** `harmonics` is the total number of retained orders, as S4's NumG and grcwa's nG: the
//! orders are sorted by `|G|` (circular truncation) and the largest set closed under equal `|G|` with at most
//! that many orders is kept (so the truncation keeps the lattice's symmetry).
//!
//! **Factorisation.** Li's rules by default (the inverse rule across each interface: Li's zigzag rule for
//! rectangles, the normal-vector formulation for ellipses), Laurent's rule on request; see
//! [`Factorization`] and the `fourier` module's notes for the references.
//!
//! **Symmetry.** At normal incidence the centred pattern's two mirror symmetries split the problem into
//! parity sectors about a quarter the size ([`Settings::symmetry`]); the `symmetry` module explains it.
//!
//! **Real arithmetic and the direct solve.** A lossless layer's tensor, `P`, `Q` and eigenproblem are real
//! (the centred pattern's coefficients are) and are solved in `f64` ([`Settings::real`]; a repeated
//! eigenvalue falls back to the complex decomposition); a one-layer stack is solved for the incident wave
//! alone as one `2r x 2r` system ([`Settings::direct`]). Both are tested against [`Settings::reference`]
//! (complex arithmetic, S-matrices and star products) to 1e-12 and make a library solve about 5x faster
//! (docs/rcwa.md).
//!
//! ```
//! use metalens_sim::rcwa::{Layer, Stack, Incidence, Settings, solve};
//! use num_complex::Complex64;
//! // A lossless 500 nm slab of n = 1.9 between glass and air: R + T = 1.
//! let stack = Stack {
//!     period: (416e-9, 416e-9),
//!     incident_index: 1.46,
//!     exit_index: 1.0,
//!     layers: vec![Layer::uniform(500e-9, Complex64::new(1.9, 0.0))],
//! };
//! let s = solve(&stack, &Incidence::normal_x(547e-9), &Settings::new(9)).unwrap();
//! assert!((s.r_total + s.t_total - 1.0).abs() < 1e-12);
//! ```

use crate::Error;
use faer::{Mat, c64};
use num_complex::Complex64;
use optics_core::fft::Parallelism;

pub(crate) mod dense;
mod fourier;
mod symmetry;

use dense::{Dense, Scalar};
pub use fourier::{Factorization, eps_coefficient, indicator_coefficient};
use symmetry::Basis;

/// How a stack is solved: the truncation, the factorisation rule and whether the mirror symmetry of normal
/// incidence is used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Settings {
    /// Total retained orders (S4's NumG), at least 1.
    pub harmonics: usize,
    /// The Fourier factorisation rule.
    pub factorization: Factorization,
    /// Solve the two parity sectors of normal incidence separately (about 25x faster at 200 orders,
    /// `metaii bench rcwa`; the same answer to 1e-13); off solves the whole `2N` space, the reference the
    /// reduction is tested against. Oblique incidence always solves the whole space.
    pub symmetry: bool,
    /// Build and solve a lossless patterned layer's mode problem in real arithmetic: its permittivity
    /// tensor, `P`, `Q`, `Omega^2 = P Q` and the eigendecomposition (faer's real Schur path), which are real
    /// for a centred pattern of real indices at any incidence; the modes then enter the complex algebra. Off
    /// (or for a lossy layer) everything is complex.
    pub real: bool,
    /// Solve a stack of one layer for the incident wave alone: one `2r x 2r` linear system in the layer's
    /// mode amplitudes, with the half-spaces' matrices applied as the sparse matrices they are, instead of the
    /// layer's whole S-matrix and two Redheffer star products. Off (or with other than one layer) the
    /// S-matrices are composed.
    pub direct: bool,
}

impl Settings {
    /// `harmonics` orders, Li's rules, symmetry, real arithmetic and the direct one-layer solve on.
    pub fn new(harmonics: usize) -> Self {
        Settings { harmonics, factorization: Factorization::Li, symmetry: true, real: true, direct: true }
    }

    /// The same settings under another factorisation rule.
    pub fn with(self, factorization: Factorization) -> Self {
        Settings { factorization, ..self }
    }

    /// The same settings solved the reference way: complex arithmetic throughout and the S-matrices composed
    /// by star products (Rumpf's algorithm), what the real and direct paths are tested against. It shares the
    /// exact algebra of both paths (the tensor's per-class inverses and the one-row sector projections), which
    /// is tested on its own against the whole-space algebra.
    pub fn reference(self) -> Self {
        Settings { real: false, direct: false, ..self }
    }
}

/// A pillar's cross-section, centred in the unit cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A rectangle of widths `(wx, wy)` (a square when equal).
    Rectangle {
        /// Width along x, metres.
        wx: f64,
        /// Width along y, metres.
        wy: f64,
    },
    /// An ellipse of diameters `(dx, dy)` (a circle when equal).
    Ellipse {
        /// Diameter along x, metres.
        dx: f64,
        /// Diameter along y, metres.
        dy: f64,
    },
    /// Two rectangles of widths `(wx, wy)`, one centred and one on the cell's corner (each at most half the
    /// period): a checkerboard when they are half the period, Li's 1997 crossed-grating example.
    Checkerboard {
        /// Width along x, metres.
        wx: f64,
        /// Width along y, metres.
        wy: f64,
    },
}

impl Shape {
    /// The widths along x and y (a rectangle's sides, an ellipse's diameters), metres.
    pub fn widths(self) -> (f64, f64) {
        match self {
            Shape::Rectangle { wx, wy } | Shape::Checkerboard { wx, wy } => (wx, wy),
            Shape::Ellipse { dx, dy } => (dx, dy),
        }
    }
}

/// One layer of the stack.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Layer {
    /// Thickness, metres.
    pub thickness: f64,
    /// Refractive index of the layer (of the background, for a patterned layer).
    pub index: Complex64,
    /// The pillar and its index, for a patterned layer.
    pub pillar: Option<(Shape, Complex64)>,
}

impl Layer {
    /// A uniform layer.
    pub fn uniform(thickness: f64, index: Complex64) -> Self {
        Layer { thickness, index, pillar: None }
    }

    /// A layer of `background` with one centred pillar of `shape` and index `pillar`.
    pub fn patterned(thickness: f64, background: Complex64, shape: Shape, pillar: Complex64) -> Self {
        Layer { thickness, index: background, pillar: Some((shape, pillar)) }
    }
}

/// A periodic stack: light comes from the incident half-space, crosses the layers in order, and leaves into
/// the exit half-space.
#[derive(Clone, Debug, PartialEq)]
pub struct Stack {
    /// Lattice periods `(x, y)`, metres (rectangular lattice).
    pub period: (f64, f64),
    /// Real index of the incident half-space.
    pub incident_index: f64,
    /// Real index of the exit half-space.
    pub exit_index: f64,
    /// The layers, from the incident side.
    pub layers: Vec<Layer>,
}

/// The incident plane wave.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Incidence {
    /// Vacuum wavelength, metres.
    pub wavelength: f64,
    /// Polar angle in the incident medium, radians.
    pub theta: f64,
    /// Azimuth, radians.
    pub phi: f64,
    /// TE amplitude (electric field along `k x z`, or y at normal incidence).
    pub te: Complex64,
    /// TM amplitude (the other transverse direction; x at normal incidence).
    pub tm: Complex64,
}

impl Incidence {
    /// Normal incidence, x-polarised (the library's case).
    pub fn normal_x(wavelength: f64) -> Self {
        Incidence { wavelength, theta: 0.0, phi: 0.0, te: Complex64::new(0.0, 0.0), tm: Complex64::new(1.0, 0.0) }
    }
}

/// The result of one solve.
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// Retained orders.
    pub orders: Vec<(i32, i32)>,
    /// Zero-order transmitted field `(x, y, z)` per unit incident field, this toolkit's convention.
    pub t00: [Complex64; 3],
    /// Zero-order reflected field `(x, y, z)`.
    pub r00: [Complex64; 3],
    /// Power in the zero transmitted order, as a fraction of the incident power.
    pub t00_power: f64,
    /// Total reflected power fraction (all propagating orders).
    pub r_total: f64,
    /// Total transmitted power fraction.
    pub t_total: f64,
    /// Transmitted power per order.
    pub t_orders: Vec<f64>,
}

impl Solution {
    /// The largest difference from `other` in the zero-order fields, the total powers and every order's power
    /// (the measure the fast paths are tested by against [`Settings::reference`]). Both must have the same
    /// orders.
    pub fn max_difference(&self, other: &Solution) -> f64 {
        assert_eq!(self.orders, other.orders, "solutions of different truncations");
        let fields = (0..3).map(|k| (self.t00[k] - other.t00[k]).norm().max((self.r00[k] - other.r00[k]).norm()));
        let orders = self.t_orders.iter().zip(&other.t_orders).map(|(x, y)| (x - y).abs());
        let totals = [(self.t_total - other.t_total).abs(), (self.r_total - other.r_total).abs()];
        fields.chain(orders).chain(totals).fold(0.0, f64::max)
    }
}

fn bad(field: &str, expected: String) -> Error {
    Error::invalid(field, expected, "")
}

/// The retained orders: sorted by `|G|`, the largest tie-closed set of at most `n`.
pub fn orders(period: (f64, f64), n: usize) -> Vec<(i32, i32)> {
    // Per-axis bounds that hold the n orders of smallest |G| on any lattice aspect (the disc of n orders has
    // radius about sqrt(n / (pi Lx Ly)) in |G|, i.e. sqrt(n Lx / (pi Ly)) orders along x).
    let (lx, ly) = period;
    let rm = ((n as f64 * lx / ly).sqrt().ceil() as i32) + 2;
    let rn = ((n as f64 * ly / lx).sqrt().ceil() as i32) + 2;
    let mut all: Vec<((i32, i32), f64)> = (-rm..=rm)
        .flat_map(|m| (-rn..=rn).map(move |k| (m, k)))
        .map(|(m, k)| ((m, k), (m as f64 / period.0).powi(2) + (k as f64 / period.1).powi(2)))
        .collect();
    all.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    let mut keep = n.min(all.len());
    // Drop a partial shell: keep only orders strictly inside the first excluded |G|.
    while keep > 1 && keep < all.len() && (all[keep].1 - all[keep - 1].1).abs() <= 1e-12 * all[keep].1 {
        keep -= 1;
    }
    all.truncate(keep.max(1));
    all.into_iter().map(|(o, _)| o).collect()
}

/// The memory one solve at `harmonics` orders needs, bytes: eighteen 2N x 2N complex matrices. The layers'
/// eigenproblems and S-matrices take twelve; the direct one-layer solve of the whole space (oblique
/// incidence) holds its `4N x 4N` system three times over (the matrix, its LU and the split factors), twelve
/// more, besides the modes. 1.15 GB at 1001 orders, where 1.06 GB was measured for a whole `metaii rcwa` run
/// (in parity sectors) before the direct solve.
pub fn solve_bytes(harmonics: usize) -> u64 {
    (16.0 * (2.0 * harmonics as f64).powi(2) * 18.0).min(u64::MAX as f64) as u64
}

fn check(stack: &Stack, inc: &Incidence, harmonics: usize) -> Result<(), Error> {
    let (lx, ly) = stack.period;
    for (name, v) in [("period x", lx), ("period y", ly), ("wavelength", inc.wavelength)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(name, format!("a finite length > 0, got {v}")));
        }
    }
    for (name, v) in [("incident index", stack.incident_index), ("exit index", stack.exit_index)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(name, format!("a finite real index > 0, got {v}")));
        }
    }
    if harmonics == 0 {
        return Err(bad("harmonics", "at least 1 retained order".into()));
    }
    let bytes = solve_bytes(harmonics) as f64;
    if bytes > 8e9 {
        return Err(bad(
            "harmonics",
            format!("a truncation whose matrices fit in memory: {harmonics} orders need about {:.1} GB", bytes / 1e9),
        ));
    }
    if !(inc.theta.is_finite() && inc.theta.abs() < std::f64::consts::FRAC_PI_2 && inc.phi.is_finite()) {
        return Err(bad("incidence angle", format!("|theta| < 90 deg, got {} rad", inc.theta)));
    }
    for (i, l) in stack.layers.iter().enumerate() {
        let ok = |c: Complex64| c.re.is_finite() && c.im.is_finite() && c.re > 0.0 && c.im >= 0.0;
        if !(l.thickness.is_finite() && l.thickness >= 0.0) {
            return Err(bad(&format!("layer {i} thickness"), format!("a finite length >= 0, got {}", l.thickness)));
        }
        if !ok(l.index) {
            return Err(bad(
                &format!("layer {i} index"),
                format!("a finite index with real part > 0 and imaginary part >= 0, got {}", l.index),
            ));
        }
        if let Some((shape, ip)) = l.pillar {
            if !ok(ip) {
                return Err(bad(
                    &format!("layer {i} pillar index"),
                    format!("a finite index with real part > 0 and imaginary part >= 0, got {ip}"),
                ));
            }
            let (a, b) = shape.widths();
            let frac = if matches!(shape, Shape::Checkerboard { .. }) { 0.5 } else { 1.0 };
            if !(a.is_finite() && b.is_finite() && a >= 0.0 && b >= 0.0 && a <= frac * lx && b <= frac * ly) {
                return Err(bad(
                    &format!("layer {i} pillar width"),
                    format!(
                        "widths within {} the period ({:.4e} x {:.4e} m), got {a:.4e} x {b:.4e} m",
                        if frac < 1.0 { "half" } else { "" },
                        frac * lx,
                        frac * ly
                    ),
                ));
            }
        }
    }
    Ok(())
}

fn diag(v: &[c64]) -> Mat<c64> {
    Mat::from_fn(v.len(), v.len(), |i, j| if i == j { v[i] } else { c64::new(0.0, 0.0) })
}

pub(super) fn scaled(a: &Mat<c64>, k: f64) -> Mat<c64> {
    Mat::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)] * k)
}

/// A scattering matrix.
struct SMatrix {
    s11: Mat<c64>,
    s12: Mat<c64>,
    s21: Mat<c64>,
    s22: Mat<c64>,
}

impl SMatrix {
    /// The Redheffer star product `self (x) b` (Rumpf's eq. 22).
    fn star(&self, b: &SMatrix, la: &Dense) -> SMatrix {
        let n = self.s11.nrows();
        let i = Mat::<c64>::identity(n, n);
        let d = la.mul(&self.s12, &la.inv(&(&i - la.mul(&b.s11, &self.s22))));
        let f = la.mul(&b.s21, &la.inv(&(&i - la.mul(&self.s22, &b.s11))));
        SMatrix {
            s11: &self.s11 + la.mul(&la.mul(&d, &b.s11), &self.s21),
            s12: la.mul(&d, &b.s12),
            s21: la.mul(&f, &self.s21),
            s22: &b.s22 + la.mul(&la.mul(&f, &self.s22), &b.s12),
        }
    }
}

/// Longitudinal wavenumbers `conj(sqrt(eps - kx^2 - ky^2))` (Rumpf's convention, `eps` in ours).
fn kz(eps: Complex64, kx: &[f64], ky: &[f64]) -> Vec<c64> {
    kx.iter().zip(ky).map(|(&a, &b)| (eps - a * a - b * b).sqrt().conj()).collect()
}

/// `V = Q LAM^-1` of a uniform medium of permittivity `eps` (ours; conjugated for Rumpf's equations), with
/// its diagonal mode matrix `LAM = j Kz` (both polarisation blocks), in the full `2N` space. `V` is
/// block-diagonal per order (each `2 x 2` block couples an order's x and y components), so it is kept as those
/// blocks and read entry by entry ([`UniformV::project`]) when projected onto a sector.
fn v_uniform(eps: Complex64, kx: &[f64], ky: &[f64]) -> (UniformV, Vec<c64>) {
    let e = eps.conj();
    let kzs = kz(eps, kx, ky);
    let lam: Vec<c64> = kzs.iter().chain(&kzs).map(|k| c64::new(0.0, 1.0) * k).collect();
    let blocks = (0..kx.len())
        .map(|i| {
            let q = [c64::new(kx[i] * ky[i], 0.0), e - kx[i] * kx[i], ky[i] * ky[i] - e, c64::new(-kx[i] * ky[i], 0.0)];
            q.map(|q| q / lam[i])
        })
        .collect();
    (UniformV { blocks }, lam)
}

/// A uniform medium's `V`: per order `i`, the entries `(i, i)`, `(i, N + i)`, `(N + i, i)`, `(N + i, N + i)`.
struct UniformV {
    blocks: Vec<[c64; 4]>,
}

impl UniformV {
    /// `rows^T V cols`, visiting only `V`'s nonzero entries: row `i` of `V` has its entries in columns `i mod N`
    /// and `N + i mod N`, and each full-space index belongs to at most one column of a basis.
    fn project(&self, rows: &Basis, cols: &Basis) -> Mat<c64> {
        let n = self.blocks.len();
        let mut column = vec![None; 2 * n];
        for (c, members) in cols.cols.iter().enumerate() {
            for &(j, v) in members {
                column[j] = Some((c, v));
            }
        }
        let mut out = Mat::<c64>::zeros(rows.len(), cols.len());
        for (r, members) in rows.cols.iter().enumerate() {
            for &(i, u) in members {
                let (order, upper) = if i >= n { (i - n, 2) } else { (i, 0) };
                for (j, part) in [(order, 0), (order + n, 1)] {
                    if let Some((c, v)) = column[j] {
                        out[(r, c)] += self.blocks[order][upper + part] * (u * v);
                    }
                }
            }
        }
        out
    }
}

/// The gap medium's modes in one sector (`W0 = I`).
struct Gap {
    v0: Mat<c64>,
}

/// The S-matrix of one layer referred to the gap (Rumpf's eqs. 40-41), from its modes `W`, `V` and
/// eigenvalues `lam` (forward branch: positive real part, or positive imaginary part when propagating).
fn layer_s(gap: &Gap, w: &Mat<c64>, v: &Mat<c64>, lam: &[c64], k0l: f64, la: &Dense) -> SMatrix {
    let wi_w0 = la.inv(w);
    let vi_v0 = la.solve(v, &gap.v0);
    let a = &wi_w0 + &vi_v0;
    let b = &wi_w0 - &vi_v0;
    let x = diag(&lam.iter().map(|l| (-l * k0l).exp()).collect::<Vec<_>>());
    let ai = la.inv(&a);
    let m = |p: &Mat<c64>, q: &Mat<c64>| la.mul(p, q);
    let xbai = m(&m(&x, &b), &ai);
    let xbaixb = m(&m(&xbai, &x), &b);
    let lhs = &a - &xbaixb;
    let s11 = la.solve(&lhs, &(m(&m(&xbai, &x), &a) - &b));
    let s12 = la.solve(&lhs, &m(&x, &(&a - m(&m(&b, &ai), &b))));
    SMatrix { s11: s11.clone(), s12: s12.clone(), s21: s12, s22: s11 }
}

/// One layer's mode problem in the full `2N` space, shared by the sectors.
enum LayerModes {
    /// Analytic modes: `W = I`, `V`, eigenvalues per row.
    Uniform { v: UniformV, lam: Vec<c64> },
    /// The permittivity tensor, from which `P` and `Q` (`dE/dz = P H`, `dH/dz = Q E`) are projected.
    Patterned(fourier::EpsTensor<c64>),
    /// The same for a lossless layer, in real arithmetic.
    Real(fourier::EpsTensor<f64>),
}

fn layer_modes(
    layer: &Layer,
    period: (f64, f64),
    ords: &[(i32, i32)],
    kx: &[f64],
    ky: &[f64],
    settings: &Settings,
    solver: &Solver,
) -> LayerModes {
    let zero_area = layer.pillar.is_some_and(|(shape, _)| shape.widths().0 == 0.0 || shape.widths().1 == 0.0);
    if layer.pillar.is_none() || ords.len() == 1 || zero_area {
        // Uniform (a pillar of zero area, or a single order, where only the mean permittivity enters):
        // analytic modes, not an eigenproblem whose spectrum is exactly degenerate.
        let eps = if layer.pillar.is_some() { eps_coefficient(layer, period, 0, 0) } else { layer.index * layer.index };
        let (v, lam) = v_uniform(eps, kx, ky);
        return LayerModes::Uniform { v, lam };
    }
    let (la, rule) = (solver.dense(), settings.factorization);
    if settings.real && fourier::is_real(layer) {
        LayerModes::Real(fourier::tensor(layer, period, ords, rule, &la, &solver.normals))
    } else {
        LayerModes::Patterned(fourier::tensor(layer, period, ords, rule, &la, &solver.normals))
    }
}

/// Entry `(r, c)` of `P` (`dE/dz = P H`, Rumpf's eq. 11, normalised wavevectors) in the full `2N` space.
fn p_entry<T: Scalar>(t: &fourier::EpsTensor<T>, kx: &[f64], ky: &[f64], r: usize, c: usize) -> T {
    let n = kx.len();
    let (i, j) = (if r >= n { r - n } else { r }, if c >= n { c - n } else { c });
    let (ei, d) = (t.zz_inv[(i, j)], T::of(c64::new(if i == j { 1.0 } else { 0.0 }, 0.0)));
    match (r >= n, c >= n) {
        (false, false) => ei * (kx[i] * ky[j]),
        (false, true) => d - ei * (kx[i] * kx[j]),
        (true, false) => ei * (ky[i] * ky[j]) - d,
        (true, true) => -(ei * (ky[i] * kx[j])),
    }
}

/// Entry `(r, c)` of `Q` (`dH/dz = Q E`, Rumpf's eq. 12).
fn q_entry<T: Scalar>(t: &fourier::EpsTensor<T>, kx: &[f64], ky: &[f64], r: usize, c: usize) -> T {
    let n = kx.len();
    let (i, j) = (if r >= n { r - n } else { r }, if c >= n { c - n } else { c });
    let d = T::of(c64::new(if i == j { 1.0 } else { 0.0 }, 0.0));
    let off = |m: &Option<Mat<T>>| m.as_ref().map_or(T::of(c64::new(0.0, 0.0)), |m| m[(i, j)]);
    match (r >= n, c >= n) {
        (false, false) => d * (kx[i] * ky[i]) + off(&t.yx),
        (false, true) => t.yy[(i, j)] - d * (kx[i] * kx[i]),
        (true, false) => d * (ky[i] * ky[i]) - t.xx[(i, j)],
        (true, true) => -(d * (kx[i] * ky[i])) - off(&t.xy),
    }
}

/// `P` and `Q` of a patterned layer in one sector, projected entry by entry (never formed in the `2N` space).
fn sector_p_q<T: Scalar>(t: &fourier::EpsTensor<T>, kx: &[f64], ky: &[f64], e: &Basis, h: &Basis) -> (Mat<T>, Mat<T>) {
    (
        Basis::project_invariant_with(e, h, |r, c| p_entry(t, kx, ky, r, c)),
        Basis::project_invariant_with(h, e, |r, c| q_entry(t, kx, ky, r, c)),
    )
}

/// One layer's modes in one sector: `W` (`None` for the identity of a uniform layer), `V = Q W LAM^-1` and
/// the forward eigenvalues `LAM`.
struct Modes {
    w: Option<Mat<c64>>,
    v: Mat<c64>,
    lam: Vec<c64>,
}

/// The forward branch of `sqrt(l2)`: decaying (Re > 0) or, for a propagating mode, Im > 0. The tolerance
/// allows for the non-Hermitian eigensolver's rounding on lossless modes.
fn forward_root(l2: c64) -> c64 {
    let l = l2.sqrt();
    if l.re < -1e-8 * l.norm() || (l.re.abs() <= 1e-8 * l.norm() && l.im < 0.0) { -l } else { l }
}

/// Whether two eigenvalues coincide to `1e-8` of the largest one. The real Schur path's eigenvectors of a
/// repeated eigenvalue are not independent (the x and y modes of a cell with a square's symmetry, in the
/// whole space, lost 5e-6 of the energy at 49 orders in a trial), where the complex path's are; such a layer
/// is solved again by the complex path (`real_path_falls_back_on_repeated_eigenvalues`). Measured against
/// the largest eigenvalue, the test also catches a cluster near zero (modes near cut-off) and a conjugate
/// pair whose imaginary part is rounding, which `forward_root` could split across branches.
fn repeated(s: &[c64]) -> bool {
    let tol = 1e-8 * s.iter().map(|v| v.norm()).fold(0.0, f64::max);
    (0..s.len()).any(|i| (i + 1..s.len()).any(|j| (s[i] - s[j]).norm() <= tol))
}

/// The layer's modes in one sector.
fn sector_modes(modes: &LayerModes, kx: &[f64], ky: &[f64], e: &Basis, h: &Basis, la: &Dense) -> Result<Modes, Error> {
    let failed = |e| bad("rcwa", format!("a converged eigendecomposition of the layer's mode matrix ({e:?})"));
    let scale_columns = |qw: Mat<c64>, lam: &[c64]| Mat::from_fn(qw.nrows(), qw.ncols(), |i, j| qw[(i, j)] / lam[j]);
    match modes {
        LayerModes::Uniform { v, lam } => {
            let lam: Vec<c64> = e.cols.iter().map(|c| lam[c[0].0]).collect();
            Ok(Modes { w: None, v: v.project(h, e), lam })
        }
        LayerModes::Patterned(t) => {
            let (p, q) = sector_p_q(t, kx, ky, e, h);
            let (w, s) = la.eigen(&la.mul(&p, &q)).map_err(failed)?;
            let lam: Vec<c64> = s.into_iter().map(forward_root).collect();
            let v = scale_columns(la.mul(&q, &w), &lam);
            Ok(Modes { w: Some(w), v, lam })
        }
        LayerModes::Real(t) => {
            let (p, q) = sector_p_q(t, kx, ky, e, h);
            let omega2 = la.mul(&p, &q);
            let (w, s) = match la.eigen_real(&omega2) {
                Ok((w, s)) if !repeated(&s) => (w, s),
                _ => la.eigen(&Mat::from_fn(omega2.nrows(), omega2.ncols(), |i, j| c64::new(omega2[(i, j)], 0.0))).map_err(failed)?,
            };
            let lam: Vec<c64> = s.into_iter().map(forward_root).collect();
            // Q W in real products: of W's real part, and of its imaginary part when a complex pair is present.
            let part = |f: fn(c64) -> f64| Mat::from_fn(w.nrows(), w.ncols(), |i, j| f(w[(i, j)]));
            let re = la.mul(&q, &part(|c| c.re));
            let qw = if w.col_iter().flat_map(|c| c.iter()).any(|c| c.im != 0.0) {
                let im = la.mul(&q, &part(|c| c.im));
                Mat::from_fn(re.nrows(), re.ncols(), |i, j| c64::new(re[(i, j)], im[(i, j)]))
            } else {
                Mat::from_fn(re.nrows(), re.ncols(), |i, j| c64::new(re[(i, j)], 0.0))
            };
            let v = scale_columns(qw, &lam);
            Ok(Modes { w: Some(w), v, lam })
        }
    }
}

/// The layer's S-matrix in one sector.
fn sector_layer_s(gap: &Gap, modes: &Modes, k0l: f64, la: &Dense) -> SMatrix {
    match &modes.w {
        Some(w) => layer_s(gap, w, &modes.v, &modes.lam, k0l, la),
        None => {
            let r = modes.lam.len();
            layer_s(gap, &Mat::identity(r, r), &modes.v, &modes.lam, k0l, la)
        }
    }
}

/// `a b` for an `a` that is mostly zeros (a uniform medium's `V` in a sector: at most two entries per row),
/// skipping its zero entries.
fn sparse_mul(a: &Mat<c64>, b: &Mat<c64>) -> Mat<c64> {
    let mut out = Mat::<c64>::zeros(a.nrows(), b.ncols());
    for i in 0..a.nrows() {
        for k in 0..a.ncols() {
            let v = a[(i, k)];
            if v != c64::new(0.0, 0.0) {
                for j in 0..b.ncols() {
                    out[(i, j)] += v * b[(k, j)];
                }
            }
        }
    }
    out
}

/// A one-layer stack solved for the source `s` alone (the reflected and transmitted amplitudes): Rumpf's
/// fields `psi = [W W; -V V] [c+; c-]` in every region, the layer's `c-` referred to its far side so that only
/// decaying factors `X = exp(-LAM k0 L)` appear, and the half-spaces' `W = I`. Continuity of `E` and `H` at
/// the two interfaces, with `r = W (c+ + X c-) - s` and `t = W (X c+ + c-)` substituted, leaves
/// `[[Vr W + V, (Vr W - V) X], [(Vt W - V) X, Vt W + V]] [c+; c-] = [2 Vr s; 0]`.
fn direct(modes: &Modes, v_ref: &Mat<c64>, v_trn: &Mat<c64>, k0l: f64, s: &Mat<c64>, la: &Dense) -> (Mat<c64>, Mat<c64>) {
    let r = modes.lam.len();
    let x: Vec<c64> = modes.lam.iter().map(|l| (-l * k0l).exp()).collect();
    let (vr_w, vt_w) = match &modes.w {
        Some(w) => (sparse_mul(v_ref, w), sparse_mul(v_trn, w)),
        None => (v_ref.clone(), v_trn.clone()),
    };
    let v = &modes.v;
    let m = Mat::from_fn(2 * r, 2 * r, |i, j| {
        let (ii, jj) = (i % r, j % r);
        match ((i >= r) as usize, (j >= r) as usize) {
            (0, 0) => vr_w[(ii, jj)] + v[(ii, jj)],
            (0, _) => (vr_w[(ii, jj)] - v[(ii, jj)]) * x[jj],
            (_, 0) => (vt_w[(ii, jj)] - v[(ii, jj)]) * x[jj],
            _ => vt_w[(ii, jj)] + v[(ii, jj)],
        }
    });
    let vr_s = sparse_mul(v_ref, s);
    let rhs = Mat::from_fn(2 * r, 1, |i, _| if i < r { vr_s[(i, 0)] * 2.0 } else { c64::new(0.0, 0.0) });
    let c = la.solve(&m, &rhs);
    let near = Mat::from_fn(r, 1, |i, _| c[(i, 0)] + x[i] * c[(r + i, 0)]);
    let far = Mat::from_fn(r, 1, |i, _| x[i] * c[(i, 0)] + c[(r + i, 0)]);
    let (near, t) = match &modes.w {
        Some(w) => (la.mul(w, &near), la.mul(w, &far)),
        None => (near, far),
    };
    (Mat::from_fn(r, 1, |i, _| near[(i, 0)] - s[(i, 0)]), t)
}

/// The RCWA solver the caller holds: how its dense linear algebra uses threads, and the cache of the
/// normal-vector fields that Li's rule for ellipses needs (one per pillar aspect and truncation; every circle
/// on a square lattice shares one), bounded in size. Share one solver across the solves of a sweep (it is
/// `Sync`); results do not depend on the cache's state or on the parallelism chosen (tested).
///
/// The parity-reduced matrices are small (about 100 x 100 at 200 orders), where threads cost more than they
/// give: sequential algebra (the default) solves one cell about 2x faster on two cores, and a sweep is
/// parallel over its points anyway ([`crate::library::sweep_with`]).
pub struct Solver {
    dense: Parallelism,
    normals: fourier::NormalCache,
}

impl Solver {
    /// The default bound of the normal-field cache (entries; one is about 50 kB at 200 orders).
    pub const CACHE_CAPACITY: usize = 64;

    /// Sequential dense algebra, a cache of [`Solver::CACHE_CAPACITY`] normal fields.
    pub fn new() -> Self {
        Solver { dense: Parallelism::Sequential, normals: fourier::NormalCache::new(Self::CACHE_CAPACITY) }
    }

    /// The same solver with the dense algebra inside each solve run by `p` (`Rayon`: faer's kernels on the
    /// current rayon pool).
    pub fn with_dense_parallelism(mut self, p: Parallelism) -> Self {
        self.dense = p;
        self
    }

    /// The same solver keeping at most `entries` normal fields (the least recently used is evicted when full;
    /// 0 keeps none).
    pub fn with_cache_capacity(self, entries: usize) -> Self {
        Solver { normals: fourier::NormalCache::new(entries), ..self }
    }

    /// The parallelism of the dense algebra.
    pub fn dense_parallelism(&self) -> Parallelism {
        self.dense
    }

    /// Normal fields held in the cache now (at most the capacity).
    pub fn cached_normal_fields(&self) -> usize {
        self.normals.len()
    }

    fn dense(&self) -> Dense {
        Dense::new(self.dense)
    }

    /// Solve the stack for one incident wave.
    pub fn solve(&self, stack: &Stack, inc: &Incidence, settings: &Settings) -> Result<Solution, Error> {
        solve_on(self, stack, inc, settings)
    }
}

impl Default for Solver {
    fn default() -> Self {
        Self::new()
    }
}

impl std::fmt::Debug for Solver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Solver")
            .field("dense", &self.dense)
            .field("cached_normal_fields", &self.normals.len())
            .field("cache_capacity", &self.normals.capacity())
            .finish()
    }
}

/// Solve the stack for one incident wave with a fresh [`Solver::new`] (sequential dense algebra; nothing is
/// cached across calls: hold a [`Solver`] for a sweep).
pub fn solve(stack: &Stack, inc: &Incidence, settings: &Settings) -> Result<Solution, Error> {
    Solver::new().solve(stack, inc, settings)
}

fn solve_on(solver: &Solver, stack: &Stack, inc: &Incidence, settings: &Settings) -> Result<Solution, Error> {
    let la = solver.dense();
    check(stack, inc, settings.harmonics)?;
    let ords = orders(stack.period, settings.harmonics);
    let nh = ords.len();
    let lambda = inc.wavelength;
    let k0 = 2.0 * std::f64::consts::PI / lambda;
    let n1 = stack.incident_index;
    let normal = inc.theta == 0.0;
    let (st, ct) = inc.theta.sin_cos();
    let (sp, cp) = inc.phi.sin_cos();
    let (kix, kiy, kiz) = (n1 * st * cp, n1 * st * sp, n1 * ct);
    let kx: Vec<f64> = ords.iter().map(|&(m, _)| kix - m as f64 * lambda / stack.period.0).collect();
    let ky: Vec<f64> = ords.iter().map(|&(_, n)| kiy - n as f64 * lambda / stack.period.1).collect();
    // Wood anomaly: an order grazing in a half-space or the gap (kz = 0) makes the mode matrices singular;
    // scale the in-plane wavevectors by 1 + 1e-10 (far below any physical significance, and mirror-symmetric).
    let graze = |eps: f64| kx.iter().zip(&ky).any(|(a, b)| ((eps - a * a - b * b) / eps).abs() < 1e-12);
    // Lossless uniform layers have analytic modes too: an order grazing in one is as singular.
    let uniform_graze = stack.layers.iter().any(|l| l.pillar.is_none() && l.index.im == 0.0 && graze(l.index.re * l.index.re));
    let (kx, ky) = if graze(1.0) || graze(n1 * n1) || graze(stack.exit_index * stack.exit_index) || uniform_graze {
        (kx.iter().map(|k| k * (1.0 + 1e-10)).collect::<Vec<_>>(), ky.iter().map(|k| k * (1.0 + 1e-10)).collect::<Vec<_>>())
    } else {
        (kx, ky)
    };
    let one = Complex64::new(1.0, 0.0);
    let (v0, _) = v_uniform(one, &kx, &ky);
    let eps1 = Complex64::new(n1 * n1, 0.0);
    let (v_ref, _) = v_uniform(eps1, &kx, &ky);
    // The reflection side's modes are written with the forward kz; the reflected waves travel with -kz,
    // which enters their z components and power flux (Rumpf's convention).
    let kz_ref: Vec<c64> = kz(eps1, &kx, &ky).iter().map(|k| -k).collect();
    let eps2 = Complex64::new(stack.exit_index.powi(2), 0.0);
    let (v_trn, _) = v_uniform(eps2, &kx, &ky);
    let kz_trn = kz(eps2, &kx, &ky);
    let layers: Vec<LayerModes> = stack.layers.iter().map(|l| layer_modes(l, stack.period, &ords, &kx, &ky, settings, solver)).collect();
    // Source: the incident polarisation in the zero order.
    let (ate, atm) = if inc.theta.abs() < 1e-12 {
        ([-sp, cp, 0.0], [cp, sp, 0.0])
    } else {
        // TE along z x k, continuous with the normal-incidence choice as theta -> 0.
        let k = [st * cp, st * sp, ct];
        let te = [-k[1], k[0], 0.0];
        let nte = (te[0] * te[0] + te[1] * te[1]).sqrt();
        let te = [te[0] / nte, te[1] / nte, 0.0];
        let tm = [te[1] * k[2] - te[2] * k[1], te[2] * k[0] - te[0] * k[2], te[0] * k[1] - te[1] * k[0]];
        (te, tm)
    };
    // Conjugate the amplitudes into Rumpf's convention.
    let (te, tm) = (inc.te.conj(), inc.tm.conj());
    let px = te * ate[0] + tm * atm[0];
    let py = te * ate[1] + tm * atm[1];
    let i0 = ords.iter().position(|&o| o == (0, 0)).expect("the zero order is always retained");
    let source = |x: c64, y: c64| {
        let mut s = Mat::<c64>::zeros(2 * nh, 1);
        s[(i0, 0)] = x;
        s[(nh + i0, 0)] = y;
        s
    };
    // Sectors: at normal incidence the x- and y-polarised parts separately in their parity sectors;
    // otherwise the whole space at once.
    let zero = c64::new(0.0, 0.0);
    let mut sectors = Vec::new();
    if settings.symmetry && normal {
        if px != zero {
            let (e, h) = Basis::sector(&ords, true);
            sectors.push((e, h, source(px, zero)));
        }
        if py != zero {
            let (e, h) = Basis::sector(&ords, false);
            sectors.push((e, h, source(zero, py)));
        }
    } else {
        sectors.push((Basis::identity(2 * nh), Basis::identity(2 * nh), source(px, py)));
    }
    let mut c_ref = Mat::<c64>::zeros(2 * nh, 1);
    let mut c_trn = Mat::<c64>::zeros(2 * nh, 1);
    for (e, h, src) in &sectors {
        let s = e.restrict(src);
        if settings.direct && stack.layers.len() == 1 {
            let modes = sector_modes(&layers[0], &kx, &ky, e, h, &la)?;
            let (r, t) = direct(&modes, &v_ref.project(h, e), &v_trn.project(h, e), k0 * stack.layers[0].thickness, &s, &la);
            c_ref += e.expand(&r, 2 * nh);
            c_trn += e.expand(&t, 2 * nh);
            continue;
        }
        let r = e.len();
        let gap = Gap { v0: v0.project(h, e) };
        let id = Mat::<c64>::identity(r, r);
        let half_space = |v: &UniformV| {
            let vi = la.solve(&gap.v0, &v.project(h, e));
            let (a, b) = (&id + &vi, &id - &vi);
            let ai = la.inv(&a);
            let mid = scaled(&(&a - la.mul(&la.mul(&b, &ai), &b)), 0.5);
            (ai, b, mid)
        };
        let (ai, b, mid) = half_space(&v_ref);
        let mut global = SMatrix { s11: -la.mul(&ai, &b), s12: scaled(&ai, 2.0), s21: mid, s22: la.mul(&b, &ai) };
        for (layer, modes) in stack.layers.iter().zip(&layers) {
            global = global.star(&sector_layer_s(&gap, &sector_modes(modes, &kx, &ky, e, h, &la)?, k0 * layer.thickness, &la), &la);
        }
        let (ai, b, mid) = half_space(&v_trn);
        let global = global.star(&SMatrix { s11: la.mul(&b, &ai), s12: mid, s21: scaled(&ai, 2.0), s22: -la.mul(&ai, &b) }, &la);
        c_ref += e.expand(&la.mul(&global.s11, &s), 2 * nh);
        c_trn += e.expand(&la.mul(&global.s21, &s), 2 * nh);
    }
    let field = |c: &Mat<c64>, kz: &[c64], i: usize| -> [Complex64; 3] {
        let (x, y) = (c[(i, 0)], c[(nh + i, 0)]);
        let z = -(x * kx[i] + y * ky[i]) / kz[i];
        [x, y, z]
    };
    let inc_power = (px.norm_sqr() + py.norm_sqr() + ((px * kix + py * kiy) / kiz).norm_sqr()).max(f64::MIN_POSITIVE);
    let mut r_total = 0.0;
    let mut t_total = 0.0;
    let mut t_orders = Vec::with_capacity(nh);
    for i in 0..nh {
        let r = field(&c_ref, &kz_ref, i);
        let t = field(&c_trn, &kz_trn, i);
        let pr: f64 = r.iter().map(|v| v.norm_sqr()).sum();
        let pt: f64 = t.iter().map(|v| v.norm_sqr()).sum();
        r_total += (-kz_ref[i]).re / kiz * pr / inc_power;
        let ti = kz_trn[i].re / kiz * pt / inc_power;
        t_total += ti;
        t_orders.push(ti);
    }
    let conj3 = |v: [Complex64; 3]| v.map(|c| c.conj());
    let t00 = conj3(field(&c_trn, &kz_trn, i0));
    let r00 = conj3(field(&c_ref, &kz_ref, i0));
    let all_finite = t00.iter().chain(&r00).all(|c| c.re.is_finite() && c.im.is_finite()) && r_total.is_finite() && t_total.is_finite();
    if !all_finite {
        return Err(bad("rcwa", "a finite solution; the mode matrices were singular (a degenerate case not handled)".into()));
    }
    Ok(Solution { orders: ords, t00, r00, t00_power: t_orders[i0], r_total, t_total, t_orders })
}

/// A converged value estimated from a truncation sequence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Extrapolation {
    /// The estimated limit.
    pub limit: f64,
    /// The fitted convergence order `p` of `v(N) = limit + b N^-p`.
    pub order: f64,
}

/// Estimate the limit of a truncation sequence `(N, value)` (increasing `N`) from its last three points by
/// fitting `v(N) = a + b N^-p` exactly (Richardson extrapolation with a fitted order `p` in `(0.2, 8)`).
/// `None` when the sequence is not monotone in its last three points or implies no such order (an
/// oscillating or diverging sequence has no honest limit to report).
pub fn extrapolate(points: &[(f64, f64)]) -> Option<Extrapolation> {
    let [(n1, v1), (n2, v2), (n3, v3)] = *points.get(points.len().checked_sub(3)?..)? else { return None };
    let (d1, d2) = (v1 - v2, v2 - v3);
    if !(n1 < n2 && n2 < n3) || d1 == 0.0 || d2 == 0.0 || d1.signum() != d2.signum() {
        return None;
    }
    let ratio = d1 / d2;
    let f = |p: f64| (n1.powf(-p) - n2.powf(-p)) / (n2.powf(-p) - n3.powf(-p)) - ratio;
    let (mut lo, mut hi) = (0.2, 8.0);
    if f(lo).signum() == f(hi).signum() {
        return None;
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if f(mid).signum() == f(lo).signum() { lo = mid } else { hi = mid }
    }
    let p = 0.5 * (lo + hi);
    let b = d2 / (n2.powf(-p) - n3.powf(-p));
    Some(Extrapolation { limit: v3 - b * n3.powf(-p), order: p })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Transmission amplitude of a slab (index n, thickness h) between half-spaces n1 and n3 at normal
    /// incidence, `exp(-i omega t)` convention: Airy's formula with Fresnel coefficients.
    fn fabry_perot(n1: f64, n: Complex64, n3: f64, h: f64, lambda: f64) -> (Complex64, f64) {
        let k = 2.0 * std::f64::consts::PI / lambda;
        let t12 = 2.0 * n1 / (n1 + n);
        let t23 = 2.0 * n / (n + n3);
        let r12 = (n1 - n) / (n1 + n);
        let r23 = (n - n3) / (n + n3);
        let ph = Complex64::new(0.0, 1.0) * k * n * h;
        let t = t12 * t23 * ph.exp() / (1.0 + r12 * r23 * (2.0 * ph).exp());
        let power = t.norm_sqr() * n3 / n1;
        (t, power)
    }

    #[test]
    fn uniform_slab_is_fabry_perot() {
        for &lambda in &[460e-9, 547e-9, 630e-9, 1e-6] {
            for &n in &[Complex64::new(1.9, 0.0), Complex64::new(2.4, 0.05)] {
                let stack =
                    Stack { period: (416e-9, 416e-9), incident_index: 1.46, exit_index: 1.0, layers: vec![Layer::uniform(500e-9, n)] };
                let s = solve(&stack, &Incidence::normal_x(lambda), &Settings::new(21)).unwrap();
                let (t, p) = fabry_perot(1.46, n, 1.0, 500e-9, lambda);
                assert!((s.t00[0] - t).norm() < 1e-9, "{lambda} {n}: t {} vs {t}", s.t00[0]);
                assert!((s.t00_power - p).abs() < 1e-9, "{lambda} {n}: T {} vs {p}", s.t00_power);
            }
        }
    }

    /// The eigen-solver path with no contrast (pillar index = background) gives the analytic slab.
    #[test]
    fn zero_contrast_pattern_is_the_slab() {
        let n = Complex64::new(1.9, 0.0);
        let uni = Stack { period: (416e-9, 416e-9), incident_index: 1.46, exit_index: 1.0, layers: vec![Layer::uniform(500e-9, n)] };
        let pat = Stack { layers: vec![Layer::patterned(500e-9, n, Shape::Rectangle { wx: 200e-9, wy: 200e-9 }, n)], ..uni.clone() };
        let (a, b) = (
            solve(&uni, &Incidence::normal_x(547e-9), &Settings::new(21)).unwrap(),
            solve(&pat, &Incidence::normal_x(547e-9), &Settings::new(21)).unwrap(),
        );
        assert!((a.t00[0] - b.t00[0]).norm() < 1e-9, "{} vs {}", a.t00[0], b.t00[0]);
    }

    #[test]
    fn lossless_gratings_conserve_energy_and_are_reciprocal() {
        for shape in [
            Shape::Rectangle { wx: 250e-9, wy: 180e-9 },
            Shape::Ellipse { dx: 300e-9, dy: 300e-9 },
            Shape::Checkerboard { wx: 200e-9, wy: 150e-9 },
        ] {
            let stack = Stack {
                period: (416e-9, 416e-9),
                incident_index: 1.46,
                exit_index: 1.0,
                layers: vec![Layer::patterned(500e-9, Complex64::new(1.0, 0.0), shape, Complex64::new(1.9, 0.0))],
            };
            for inc in [
                Incidence::normal_x(547e-9),
                Incidence {
                    theta: 0.3,
                    phi: 0.4,
                    te: Complex64::new(0.6, 0.0),
                    tm: Complex64::new(0.0, 0.8),
                    ..Incidence::normal_x(547e-9)
                },
            ] {
                let s = solve(&stack, &inc, &Settings::new(41)).unwrap();
                assert!((s.r_total + s.t_total - 1.0).abs() < 1e-9, "{shape:?}: R + T = {}", s.r_total + s.t_total);
            }
            // Reciprocity: the zero-order transmitted power is the same lit from either side.
            let flipped = Stack { incident_index: 1.0, exit_index: 1.46, ..stack.clone() };
            let (a, b) = (
                solve(&stack, &Incidence::normal_x(547e-9), &Settings::new(41)).unwrap(),
                solve(&flipped, &Incidence::normal_x(547e-9), &Settings::new(41)).unwrap(),
            );
            assert!((a.t00_power - b.t00_power).abs() < 1e-9, "{shape:?}: {} vs {}", a.t00_power, b.t00_power);
        }
    }

    /// A deep-subwavelength lamellar grating is an anisotropic slab (Rytov's effective-medium limit, e.g.
    /// Born & Wolf sec. 15.5.2): E along the lines sees `eps_par = f eps_p + (1 - f) eps_b`, E across them
    /// `1 / eps_perp = f / eps_p + (1 - f) / eps_b`. Returns the solved and the effective-slab `t`.
    fn lamellar(pol_x: bool, harmonics: usize, rule: Factorization) -> (Complex64, Complex64) {
        let (period, f, h, lambda) = (50e-9, 0.5, 500e-9, 1e-6);
        let (ep, eb) = (1.9f64 * 1.9, 1.0);
        let stack = Stack {
            period: (period, period),
            incident_index: 1.46,
            exit_index: 1.0,
            // Lines along y: a rectangle the full period tall.
            layers: vec![Layer::patterned(
                h,
                Complex64::new(1.0, 0.0),
                Shape::Rectangle { wx: f * period, wy: period },
                Complex64::new(1.9, 0.0),
            )],
        };
        let inc = if pol_x {
            Incidence::normal_x(lambda)
        } else {
            Incidence { te: Complex64::new(1.0, 0.0), tm: Complex64::new(0.0, 0.0), ..Incidence::normal_x(lambda) }
        };
        let s = solve(&stack, &inc, &Settings::new(harmonics).with(rule)).unwrap();
        let t = if pol_x { s.t00[0] } else { s.t00[1] };
        let eps = if pol_x { 1.0 / (f / ep + (1.0 - f) / eb) } else { f * ep + (1.0 - f) * eb };
        let (want, _) = fabry_perot(1.46, Complex64::new(eps.sqrt(), 0.0), 1.0, h, lambda);
        (t, want)
    }

    #[test]
    fn subwavelength_lamellar_grating_is_the_effective_medium() {
        // E along the lines: both rules are exact in this limit (the field is continuous across the
        // interfaces); the residual is the second-order effective-medium correction, (pi L / lambda)^2
        // f^2 (1 - f)^2 (eps_p - eps_b)^2 / 3 = 3.5e-3 in eps, a few 1e-3 in t.
        for rule in [Factorization::Laurent, Factorization::Li] {
            let (t, want) = lamellar(false, 49, rule);
            assert!((t - want).norm() < 1e-2, "{rule:?}, E along the lines: {t} vs {want}");
        }
        // E across the lines: Laurent's rule converges slowly (the normal D, not E, is continuous); Li's
        // inverse rule is converged at 9 orders, within the effective-medium model's own second-order
        // residual (larger across the lines, where it scales with eps_perp^3).
        let t = |n: usize, rule| lamellar(true, n, rule);
        let (li9, li81) = (t(9, Factorization::Li), t(81, Factorization::Li));
        let (la9, la81) = (t(9, Factorization::Laurent), t(81, Factorization::Laurent));
        assert!((li9.0 - li81.0).norm() < 2e-3, "Li moves from {} to {}", li9.0, li81.0);
        assert!((la9.0 - la81.0).norm() > 20.0 * (li9.0 - li81.0).norm(), "Laurent {} -> {}, Li {} -> {}", la9.0, la81.0, li9.0, li81.0);
        assert!((li81.0 - li81.1).norm() < 2e-2, "Li {} against the effective medium {}", li81.0, li81.1);
    }

    fn paper_cell(shape: Shape) -> Stack {
        Stack {
            period: (416e-9, 416e-9),
            incident_index: 1.46,
            exit_index: 1.0,
            layers: vec![Layer::patterned(500e-9, Complex64::new(1.0, 0.0), shape, Complex64::new(1.9, 0.0))],
        }
    }

    /// Orders, `kx`, `ky` and a layer's real tensor.
    type RealSetup = (Vec<(i32, i32)>, Vec<f64>, Vec<f64>, fourier::EpsTensor<f64>);

    /// A cell's normal-incidence orders, wavevectors at 547 nm and real Li-rule tensor at `harmonics`.
    fn real_tensor(cell: &Stack, harmonics: usize) -> RealSetup {
        let ords = orders(cell.period, harmonics);
        let kx: Vec<f64> = ords.iter().map(|&(m, _)| -(m as f64) * 547e-9 / cell.period.0).collect();
        let ky: Vec<f64> = ords.iter().map(|&(_, n)| -(n as f64) * 547e-9 / cell.period.1).collect();
        let la = Solver::new().dense();
        let t = fourier::tensor(&cell.layers[0], cell.period, &ords, Factorization::Li, &la, &fourier::NormalCache::new(0));
        (ords, kx, ky, t)
    }

    /// The real arithmetic and the direct one-layer solve, alone and together, give the reference solver's
    /// answer (complex arithmetic, S-matrices composed by star products) to 1e-12: every shape and rule, both
    /// polarisations and their mixture, normal and oblique incidence, lossless and lossy pillars, a uniform
    /// layer, and a two-layer stack (where only the real arithmetic applies).
    #[test]
    fn real_and_direct_paths_match_the_reference() {
        let oblique = Incidence { theta: 0.2, phi: 0.7, te: Complex64::new(0.6, 0.1), ..Incidence::normal_x(547e-9) };
        let y_pol = Incidence { te: Complex64::new(1.0, 0.0), tm: Complex64::new(0.0, 0.0), ..Incidence::normal_x(460e-9) };
        let mixed = Incidence { te: Complex64::new(0.3, -0.4), ..Incidence::normal_x(630e-9) };
        let lossy = |shape| {
            let mut c = paper_cell(shape);
            c.layers[0].pillar = Some((shape, Complex64::new(1.9, 0.05)));
            c
        };
        let two = |shape| {
            let mut c = paper_cell(shape);
            c.layers.push(Layer::patterned(
                200e-9,
                Complex64::new(1.46, 0.0),
                Shape::Rectangle { wx: 150e-9, wy: 250e-9 },
                Complex64::new(2.0, 0.0),
            ));
            c
        };
        let uniform =
            Stack { layers: vec![Layer::uniform(500e-9, Complex64::new(1.9, 0.0))], ..paper_cell(Shape::Ellipse { dx: 0.0, dy: 0.0 }) };
        let mut worst: f64 = 0.0;
        for shape in [
            Shape::Rectangle { wx: 300e-9, wy: 300e-9 },
            Shape::Ellipse { dx: 300e-9, dy: 300e-9 },
            Shape::Rectangle { wx: 250e-9, wy: 180e-9 },
            Shape::Ellipse { dx: 300e-9, dy: 220e-9 },
            Shape::Checkerboard { wx: 150e-9, wy: 200e-9 },
        ] {
            for rule in [Factorization::Laurent, Factorization::Li] {
                for stack in [paper_cell(shape), lossy(shape), two(shape), uniform.clone()] {
                    for inc in [Incidence::normal_x(547e-9), y_pol, mixed, oblique] {
                        let fast = Settings::new(49).with(rule);
                        let reference = solve(&stack, &inc, &fast.reference()).unwrap();
                        for settings in [fast, Settings { direct: false, ..fast }, Settings { real: false, ..fast }] {
                            let d = solve(&stack, &inc, &settings).unwrap().max_difference(&reference);
                            assert!(d < 1e-12, "{shape:?} {rule:?} {inc:?} {settings:?} layers {}: {d:e}", stack.layers.len());
                            worst = worst.max(d);
                        }
                    }
                }
            }
        }
        assert!(worst > 0.0, "the paths are different arithmetic: some rounding must differ");
    }

    /// The one-row projection of `P` and `Q` onto a sector equals the full double sum over the basis
    /// members, for a rectangle (Li's zigzag rule) and an ellipse (the normal-vector rule, with off-diagonal
    /// terms), in both sectors.
    #[test]
    fn invariant_projection_equals_the_full_sum() {
        for shape in [Shape::Rectangle { wx: 250e-9, wy: 180e-9 }, Shape::Ellipse { dx: 300e-9, dy: 220e-9 }] {
            let cell = paper_cell(shape);
            let (ords, kx, ky, t) = real_tensor(&cell, 49);
            for x_even in [true, false] {
                let (e, h) = Basis::sector(&ords, x_even);
                let (p, q) = sector_p_q(&t, &kx, &ky, &e, &h);
                let p_full = Basis::project_with(&e, &h, |r, c| p_entry(&t, &kx, &ky, r, c));
                let q_full = Basis::project_with(&h, &e, |r, c| q_entry(&t, &kx, &ky, r, c));
                let scale = p_full.norm_max().max(q_full.norm_max());
                let diff = (&p - &p_full).norm_max().max((&q - &q_full).norm_max());
                assert!(diff < 1e-13 * scale, "{shape:?} x_even {x_even}: {diff:e} of {scale:e}");
            }
        }
    }

    /// A square or circular pillar solved in the whole space (no symmetry reduction) has doubly repeated
    /// mode eigenvalues (its x and y modes): the real path detects them and solves that layer by the complex
    /// eigendecomposition, so the answer still equals the reference to 1e-12 and conserves energy. Without the
    /// fallback it lost 5e-6 of the energy at 49 orders.
    #[test]
    fn real_path_falls_back_on_repeated_eigenvalues() {
        for shape in [Shape::Rectangle { wx: 300e-9, wy: 300e-9 }, Shape::Ellipse { dx: 300e-9, dy: 300e-9 }] {
            let cell = paper_cell(shape);
            let inc = Incidence::normal_x(547e-9);
            let whole = Settings { symmetry: false, ..Settings::new(49) };
            let (fast, reference) = (solve(&cell, &inc, &whole).unwrap(), solve(&cell, &inc, &whole.reference()).unwrap());
            assert!(fast.max_difference(&reference) < 1e-12, "{shape:?}: {:e}", fast.max_difference(&reference));
            assert!((fast.r_total + fast.t_total - 1.0).abs() < 1e-12, "{shape:?}: R + T = {}", fast.r_total + fast.t_total);
            // The whole-space mode matrix really has repeated eigenvalues, and the sector's does not.
            let (ords, kx, ky, t) = real_tensor(&cell, 49);
            let la = Solver::new().dense();
            let eigenvalues = |e: &Basis, h: &Basis| {
                let (p, q) = sector_p_q(&t, &kx, &ky, e, h);
                la.eigen_real(&la.mul(&p, &q)).unwrap().1
            };
            let id = Basis::identity(2 * ords.len());
            assert!(repeated(&eigenvalues(&id, &id)), "{shape:?}: the whole space");
            let (e, h) = Basis::sector(&ords, true);
            assert!(!repeated(&eigenvalues(&e, &h)), "{shape:?}: the x-polarised sector");
        }
    }

    /// The real path is taken exactly where the layer is lossless: a lossy pillar or background keeps the
    /// complex one; off, every patterned layer is complex.
    #[test]
    fn real_arithmetic_only_where_the_problem_is_real() {
        let cell = paper_cell(Shape::Rectangle { wx: 300e-9, wy: 300e-9 });
        let ords = orders(cell.period, 21);
        let k = vec![0.0; ords.len()];
        let kind = |layer: &Layer, settings: &Settings| match layer_modes(layer, cell.period, &ords, &k, &k, settings, &Solver::new()) {
            LayerModes::Uniform { .. } => "uniform",
            LayerModes::Patterned(_) => "complex",
            LayerModes::Real(_) => "real",
        };
        let fast = Settings::new(21);
        assert_eq!(kind(&cell.layers[0], &fast), "real");
        assert_eq!(kind(&cell.layers[0], &fast.reference()), "complex");
        let mut lossy = cell.layers[0];
        lossy.pillar = Some((Shape::Rectangle { wx: 300e-9, wy: 300e-9 }, Complex64::new(1.9, 1e-3)));
        assert_eq!(kind(&lossy, &fast), "complex");
        let lossy_background = Layer { index: Complex64::new(1.0, 1e-3), ..cell.layers[0] };
        assert_eq!(kind(&lossy_background, &fast), "complex");
        assert_eq!(kind(&Layer::uniform(1e-7, Complex64::new(1.5, 0.0)), &fast), "uniform");
    }

    /// The parity-sector reduction is exact: it gives the whole-space solve's fields and powers to rounding,
    /// for both polarisations and their mixture, both rules, rectangles and ellipses.
    #[test]
    fn symmetry_reduction_is_the_whole_space_solve() {
        let mixed = Incidence { phi: 0.3, te: Complex64::new(0.6, 0.0), tm: Complex64::new(0.0, 0.8), ..Incidence::normal_x(547e-9) };
        let y_pol = Incidence { te: Complex64::new(1.0, 0.0), tm: Complex64::new(0.0, 0.0), ..Incidence::normal_x(630e-9) };
        for shape in [
            Shape::Rectangle { wx: 250e-9, wy: 180e-9 },
            Shape::Ellipse { dx: 300e-9, dy: 220e-9 },
            Shape::Checkerboard { wx: 150e-9, wy: 200e-9 },
        ] {
            for rule in [Factorization::Laurent, Factorization::Li] {
                for inc in [Incidence::normal_x(460e-9), y_pol, mixed] {
                    let fast = Settings::new(49).with(rule);
                    let a = solve(&paper_cell(shape), &inc, &fast).unwrap();
                    let b = solve(&paper_cell(shape), &inc, &Settings { symmetry: false, ..fast }).unwrap();
                    let tol = f64::EPSILON * 8.0 * (2 * a.orders.len()) as f64 * 100.0;
                    for k in 0..3 {
                        assert!((a.t00[k] - b.t00[k]).norm() < tol, "{shape:?} {rule:?} t00[{k}]: {} vs {}", a.t00[k], b.t00[k]);
                        assert!((a.r00[k] - b.r00[k]).norm() < tol, "{shape:?} {rule:?} r00[{k}]");
                    }
                    assert!((a.t_total - b.t_total).abs() < tol && (a.r_total - b.r_total).abs() < tol, "{shape:?} {rule:?}");
                }
            }
        }
    }

    /// Both rules converge to the same cell; Li's gets there with fewer orders.
    #[test]
    fn both_rules_converge_to_the_same_pillar() {
        for shape in [Shape::Rectangle { wx: 300e-9, wy: 300e-9 }, Shape::Ellipse { dx: 300e-9, dy: 300e-9 }] {
            let t = |n: usize, rule| solve(&paper_cell(shape), &Incidence::normal_x(547e-9), &Settings::new(n).with(rule)).unwrap().t00[0];
            let reference = t(441, Factorization::Li);
            let laurent_far = t(441, Factorization::Laurent);
            let (li, laurent) = (t(97, Factorization::Li), t(97, Factorization::Laurent));
            assert!((laurent_far - reference).norm() < 2e-2, "{shape:?}: rules disagree at 441 orders: {laurent_far} vs {reference}");
            assert!(
                (li - reference).norm() < (laurent - reference).norm(),
                "{shape:?}: at 97 orders Li {li}, Laurent {laurent}, reference {reference}"
            );
        }
    }

    /// A lamellar grating as a 2-D stack: lines along y, the y period far below the wavelength so only x
    /// orders take part.
    fn lines(period: f64, fill: f64, depth: f64, ridge: Complex64) -> Layer {
        Layer::patterned(depth, Complex64::new(1.0, 0.0), Shape::Rectangle { wx: fill * period, wy: period / 1000.0 }, ridge)
    }

    fn tm_at(theta: f64, lambda: f64) -> Incidence {
        Incidence { theta, phi: 0.0, te: Complex64::new(0.0, 0.0), tm: Complex64::new(1.0, 0.0), wavelength: lambda }
    }

    /// Lalanne and Hugonin, "Numerical performance of finite-difference modal methods for the
    /// electromagnetic analysis of one-dimensional lamellar gratings", JOSA A 17, 1033 (2000), Fig. 6:
    /// ridges n = 2.3 (fill 0.234) in air on n = 1.5, period 2 um, depth 1 um, lambda 1 um, TM at 30 deg from
    /// air; the transmitted order diffracted further along the incidence's tilt (k_x = sin 30 + lambda / d,
    /// our order (-1, 0)) carries 0.51062. Li's rule is within 1e-4 at 121 orders and its sequence
    /// extrapolates to the published value; Laurent's rule is still 2e-3 low at 241.
    #[test]
    fn lalanne_hugonin_dielectric_grating() {
        let d = 2e-6;
        let stack = Stack {
            period: (d, d / 1000.0),
            incident_index: 1.0,
            exit_index: 1.5,
            layers: vec![lines(d, 0.234, 1e-6, Complex64::new(2.3, 0.0))],
        };
        let run = |rule| -> Vec<(f64, f64)> {
            [61usize, 121, 241]
                .iter()
                .map(|&n| {
                    let s = solve(&stack, &tm_at(30f64.to_radians(), 1e-6), &Settings::new(n).with(rule)).unwrap();
                    let i = s.orders.iter().position(|&o| o == (-1, 0)).unwrap();
                    (s.orders.len() as f64, s.t_orders[i])
                })
                .collect()
        };
        let (li, laurent) = (run(Factorization::Li), run(Factorization::Laurent));
        let x = extrapolate(&li).expect("Li's sequence converges monotonically");
        assert!((x.limit - 0.51062).abs() < 1e-4, "Li {li:?} extrapolates to {x:?}, not 0.51062");
        assert!((li[1].1 - 0.51062).abs() < 1e-4 && (li[2].1 - 0.51062).abs() < 5e-5, "Li: {li:?}");
        assert!((laurent[2].1 - 0.51062).abs() > 1e-3, "Laurent {laurent:?}");
    }

    /// The metallic lamellar grating of Li's 1996 paper and Granet's reference: period = depth = lambda =
    /// 1 um, fill 0.5, ridges and substrate n = 0.22 + 6.71i, TM at 30 deg from air: R0 = 0.8484781 (Granet,
    /// JOSA A 16, 2510, 1999; Lalanne and Hugonin 2000 give 84.848 %). The substrate is a 0.5 um metal layer
    /// over air (the field decays by e^-21 across it). Li's rule converges algebraically (the metal corners'
    /// strong singularity: 6e-4 low at 161 orders, as gratinglab's RCWA is at M = 80) and extrapolates to the
    /// reference; Laurent's rule does not converge in this range at all.
    #[test]
    fn li_metallic_grating() {
        let metal = Complex64::new(0.22, 6.71);
        let stack = Stack {
            period: (1e-6, 1e-9),
            incident_index: 1.0,
            exit_index: 1.0,
            layers: vec![lines(1e-6, 0.5, 1e-6, metal), Layer::uniform(0.5e-6, metal)],
        };
        let r0 = |n: usize, rule| {
            let s = solve(&stack, &tm_at(30f64.to_radians(), 1e-6), &Settings::new(n).with(rule)).unwrap();
            (s.orders.len() as f64, s.r00.iter().map(|c| c.norm_sqr()).sum::<f64>())
        };
        let li: Vec<(f64, f64)> = [101, 201, 301].iter().map(|&n| r0(n, Factorization::Li)).collect();
        let x = extrapolate(&li).expect("Li's sequence converges monotonically");
        assert!((x.limit - 0.8484781).abs() < 5e-4, "Li {li:?} extrapolates to {x:?}, not 0.8484781");
        let laurent = r0(301, Factorization::Laurent).1;
        assert!((laurent - 0.8484781).abs() > 0.05, "Laurent {laurent}");
    }

    /// Li's crossed-grating example (L. Li, JOSA A 14, 2758, 1997, Example 1, the checkerboard; the geometry of
    /// S4's examples/Li_JOSA_14_2758_1997): blocks 1.25 x 1.25 of eps = 2.25 in air, 1 deep, lambda = 1, normal
    /// incidence from the eps = 2.25 side into air. In the 2.5-period square cell (two blocks; the primitive cell
    /// is this one turned 45 deg) only orders with m + n even are lit. With E along the cell's x axis (45 deg in
    /// the primitive cell) the reference efficiencies are T(0,0) = 0.17486, each T(+-1,+-1) = 0.12860,
    /// T(+-2,0) = 0.06196 and T(0,+-2) = 0.04308 (the FMM values as tabulated in gyptis's checkerboard example
    /// after Demesy et al. 2010; their finite-element solution gives 0.17577, 0.1284, 0.0618, 0.0433 and
    /// sum R = 0.10040, so the references themselves agree to about 1e-3).
    #[test]
    fn li_1997_checkerboard() {
        let stack = Stack {
            period: (2.5e-6, 2.5e-6),
            incident_index: 1.5,
            exit_index: 1.0,
            layers: vec![Layer::patterned(
                1e-6,
                Complex64::new(1.0, 0.0),
                Shape::Checkerboard { wx: 1.25e-6, wy: 1.25e-6 },
                Complex64::new(1.5, 0.0),
            )],
        };
        let run = |rule| solve(&stack, &Incidence::normal_x(1e-6), &Settings::new(401).with(rule)).unwrap();
        let (li, laurent) = (run(Factorization::Li), run(Factorization::Laurent));
        let t = |s: &Solution, o: (i32, i32)| s.t_orders[s.orders.iter().position(|&p| p == o).unwrap()];
        assert!((li.r_total + li.t_total - 1.0).abs() < 1e-9);
        assert!(t(&li, (1, 0)) < 1e-20, "m + n odd orders are dark: {}", t(&li, (1, 0)));
        let want = [
            ((0, 0), 0.17486, 1.5e-3),
            ((1, 1), 0.12860, 5e-4),
            ((-1, 1), 0.12860, 5e-4),
            ((2, 0), 0.06196, 5e-4),
            ((0, 2), 0.04308, 5e-4),
        ];
        for (o, v, tol) in want {
            assert!((t(&li, o) - v).abs() < tol, "T{o:?} = {} against {v}", t(&li, o));
        }
        assert!((li.r_total - 0.10040).abs() < 1e-3, "R = {}", li.r_total);
        assert!((t(&laurent, (0, 0)) - 0.17486).abs() > 3.0 * (t(&li, (0, 0)) - 0.17486).abs(), "Laurent T00 {}", t(&laurent, (0, 0)));
    }

    /// The cached normal field depends only on its key: a circle solved before and after another circle (which
    /// shares the field) gives the same bits as a solver that caches nothing; an ellipse on a stretched lattice
    /// conserves energy.
    #[test]
    fn normal_field_cache_is_deterministic() {
        let inc = Incidence::normal_x(547e-9);
        let solver = Solver::new();
        let circle = |d: f64| solver.solve(&paper_cell(Shape::Ellipse { dx: d, dy: d }), &inc, &Settings::new(49)).unwrap();
        let a = circle(210e-9);
        let _ = circle(330e-9);
        assert_eq!(solver.cached_normal_fields(), 1, "every circle on a square lattice shares one field");
        assert_eq!(a.t00, circle(210e-9).t00);
        let uncached = Solver::new().with_cache_capacity(0);
        assert_eq!(a.t00, uncached.solve(&paper_cell(Shape::Ellipse { dx: 210e-9, dy: 210e-9 }), &inc, &Settings::new(49)).unwrap().t00);
        assert_eq!(uncached.cached_normal_fields(), 0);
        let stretched = Stack { period: (416e-9, 300e-9), ..paper_cell(Shape::Ellipse { dx: 300e-9, dy: 200e-9 }) };
        let s = solve(&stretched, &inc, &Settings::new(49)).unwrap();
        assert!((s.r_total + s.t_total - 1.0).abs() < 1e-9, "R + T = {}", s.r_total + s.t_total);
    }

    /// The cache is bounded: ellipses of four aspects through a two-entry cache leave two entries, the least
    /// recently used evicted, and the answers are those of a fresh solver.
    #[test]
    fn normal_field_cache_is_bounded() {
        let inc = Incidence::normal_x(547e-9);
        let solver = Solver::new().with_cache_capacity(2);
        let cell = |dy: f64| paper_cell(Shape::Ellipse { dx: 300e-9, dy });
        for dy in [150e-9, 200e-9, 250e-9, 300e-9, 150e-9] {
            let s = solver.solve(&cell(dy), &inc, &Settings::new(21)).unwrap();
            assert!(solver.cached_normal_fields() <= 2);
            assert_eq!(s.t00, solve(&cell(dy), &inc, &Settings::new(21)).unwrap().t00);
        }
        assert_eq!(solver.cached_normal_fields(), 2);
    }

    /// The dense algebra's parallelism is the solver's, not a process-wide setting: faer's kernels on a
    /// two-thread pool give the sequential answer (to rounding), and sequential algebra gives the same bits
    /// on any pool.
    #[test]
    fn dense_parallelism_is_a_solver_setting() {
        use optics_core::fft::Parallelism;
        let inc = Incidence::normal_x(547e-9);
        let cell = paper_cell(Shape::Ellipse { dx: 260e-9, dy: 260e-9 });
        let seq = Solver::new().solve(&cell, &inc, &Settings::new(97)).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let (par, seq2) = pool.install(|| {
            let par = Solver::new().with_dense_parallelism(Parallelism::Rayon).solve(&cell, &inc, &Settings::new(97)).unwrap();
            (par, Solver::new().solve(&cell, &inc, &Settings::new(97)).unwrap())
        });
        assert_eq!(seq, seq2);
        assert!((par.t00[0] - seq.t00[0]).norm() < 1e-12 && (par.r_total - seq.r_total).abs() < 1e-12, "{:?} vs {:?}", par.t00, seq.t00);
        assert_eq!(Solver::new().with_dense_parallelism(Parallelism::Rayon).dense_parallelism(), Parallelism::Rayon);
    }

    /// Bad input is refused by name, before any allocation.
    #[test]
    fn bad_input_is_named() {
        let cell = paper_cell(Shape::Rectangle { wx: 200e-9, wy: 200e-9 });
        let inc = Incidence::normal_x(547e-9);
        let err = |stack: &Stack, inc: &Incidence, h: usize| solve(stack, inc, &Settings::new(h)).unwrap_err().to_string();
        let wide = paper_cell(Shape::Rectangle { wx: 500e-9, wy: 200e-9 });
        assert!(err(&wide, &inc, 9).starts_with("layer 0 pillar width"), "{}", err(&wide, &inc, 9));
        let checker = paper_cell(Shape::Checkerboard { wx: 300e-9, wy: 100e-9 });
        assert!(err(&checker, &inc, 9).contains("half the period"), "{}", err(&checker, &inc, 9));
        let mut nan = cell.clone();
        nan.layers[0].pillar = Some((Shape::Rectangle { wx: 200e-9, wy: 200e-9 }, Complex64::new(f64::NAN, 0.0)));
        assert!(err(&nan, &inc, 9).starts_with("layer 0 pillar index"));
        let neg = Stack { layers: vec![Layer::uniform(500e-9, Complex64::new(-1.9, 0.0))], ..cell.clone() };
        assert!(err(&neg, &inc, 9).starts_with("layer 0 index"));
        assert!(err(&Stack { exit_index: f64::NAN, ..cell.clone() }, &inc, 9).starts_with("exit index"));
        assert!(err(&cell, &Incidence { wavelength: 0.0, ..inc }, 9).starts_with("wavelength"));
        assert!(err(&cell, &inc, 0).starts_with("harmonics"));
        let huge = err(&cell, &inc, 200_000);
        assert!(huge.starts_with("harmonics") && huge.contains("GB"), "{huge}");
    }

    /// The Wood anomaly at normal incidence (lambda = period: the first orders graze the air side) gives a
    /// finite, energy-conserving answer continuous with its neighbours.
    #[test]
    fn wood_anomaly_is_finite() {
        let cell = paper_cell(Shape::Ellipse { dx: 250e-9, dy: 250e-9 });
        let at = |l: f64| solve(&cell, &Incidence::normal_x(l), &Settings::new(49)).unwrap();
        let (s, near) = (at(416e-9), at(416e-9 * (1.0 + 1e-7)));
        assert!((s.r_total + s.t_total - 1.0).abs() < 1e-6, "R + T = {}", s.r_total + s.t_total);
        assert!((s.t00[0] - near.t00[0]).norm() < 1e-3, "{} vs {}", s.t00[0], near.t00[0]);
    }

    #[test]
    fn truncation_keeps_whole_shells() {
        let o = orders((1.0, 1.0), 10);
        assert_eq!(o.len(), 9, "{o:?}"); // 1 + 4 + 4; the next shell (4 orders at |G| = 2) does not fit
        // A stretched lattice: the orders are the smallest |G| whatever the aspect (here all along x).
        let o = orders((1.0, 1e-3), 301);
        assert_eq!(o.len(), 301);
        assert!(o.iter().all(|&(_, n)| n == 0) && o.iter().map(|o| o.0).max() == Some(150), "{:?}", &o[o.len() - 4..]);
        let o = orders((3.0, 1.0), 201);
        let g = |&(m, n): &(i32, i32)| (m as f64 / 3.0).powi(2) + (n as f64).powi(2);
        let kept = o.iter().map(g).fold(0.0, f64::max);
        assert!(
            (-40..=40).flat_map(|m| (-40..=40).map(move |n| (m, n))).filter(|p| g(p) < kept).all(|p| o.contains(&p)),
            "an order of smaller |G| was left out"
        );
        assert_eq!(orders((1.0, 1.0), 1), vec![(0, 0)]);
        assert!(
            solve(
                &Stack { period: (1e-6, 1e-6), incident_index: 1.0, exit_index: 1.0, layers: vec![] },
                &Incidence::normal_x(5e-7),
                &Settings::new(0)
            )
            .is_err()
        );
    }
}
