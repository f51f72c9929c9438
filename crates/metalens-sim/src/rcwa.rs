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
//! **Factorisation.** This release uses Laurent's rule (the permittivity's convolution matrix directly); the
//! fast-converging inverse rule of Li (JOSA A 13, 1870, 1996; 14, 2758, 1997) is not yet implemented.
//!
//! ```
//! use metalens_sim::rcwa::{Layer, Stack, Incidence, solve};
//! use num_complex::Complex64;
//! // A lossless 500 nm slab of n = 1.9 between glass and air: R + T = 1.
//! let stack = Stack {
//!     period: (416e-9, 416e-9),
//!     incident_index: 1.46,
//!     exit_index: 1.0,
//!     layers: vec![Layer::uniform(500e-9, Complex64::new(1.9, 0.0))],
//! };
//! let s = solve(&stack, &Incidence::normal_x(547e-9), 9).unwrap();
//! assert!((s.r_total + s.t_total - 1.0).abs() < 1e-12);
//! ```

use crate::Error;
use faer::linalg::solvers::{DenseSolveCore, Solve};
use faer::{Mat, c64};
use num_complex::Complex64;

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

fn bad(field: &str, expected: String) -> Error {
    Error::Invalid { field: field.into(), expected }
}

/// The retained orders: sorted by `|G|`, the largest tie-closed set of at most `n`.
pub fn orders(period: (f64, f64), n: usize) -> Vec<(i32, i32)> {
    let r = ((n as f64).sqrt().ceil() as i32) + 2;
    let mut all: Vec<((i32, i32), f64)> = (-r..=r)
        .flat_map(|m| (-r..=r).map(move |k| (m, k)))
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

/// Fourier coefficient `(m, n)` of the layer's permittivity, `eps(x, y) = sum eps_mn exp(2 pi i (m x / Lx + n y / Ly))`,
/// in closed form (sinc products for a rectangle, the Airy form `2 J1(rho) / rho` for an ellipse).
pub fn eps_coefficient(layer: &Layer, period: (f64, f64), m: i32, n: i32) -> Complex64 {
    let eb = layer.index * layer.index;
    let base = if m == 0 && n == 0 { eb } else { Complex64::new(0.0, 0.0) };
    let Some((shape, ip)) = layer.pillar else { return base };
    let de = ip * ip - eb;
    let (lx, ly) = period;
    let sinc = |x: f64| if x.abs() < 1e-12 { 1.0 } else { x.sin() / x };
    let pi = std::f64::consts::PI;
    let f = match shape {
        Shape::Rectangle { wx, wy } => wx * wy / (lx * ly) * sinc(pi * m as f64 * wx / lx) * sinc(pi * n as f64 * wy / ly),
        Shape::Ellipse { dx, dy } => {
            let area = pi * dx * dy / 4.0 / (lx * ly);
            let rho = pi * ((m as f64 * dx / lx).powi(2) + (n as f64 * dy / ly).powi(2)).sqrt();
            if rho < 1e-12 { area } else { area * 2.0 * libm::j1(rho) / rho }
        }
    };
    base + de * f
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
    // Four 2N x 2N complex matrices per layer dominate memory; refuse what will not fit comfortably.
    let bytes = 16.0 * (2.0 * harmonics as f64).powi(2) * 12.0;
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
            let (a, b) = match shape {
                Shape::Rectangle { wx, wy } => (wx, wy),
                Shape::Ellipse { dx, dy } => (dx, dy),
            };
            if !(a.is_finite() && b.is_finite() && a >= 0.0 && b >= 0.0 && a <= lx && b <= ly) {
                return Err(bad(
                    &format!("layer {i} pillar width"),
                    format!("widths within the period ({lx:.4e} x {ly:.4e} m), got {a:.4e} x {b:.4e} m"),
                ));
            }
        }
    }
    Ok(())
}

/// A 2x2 block matrix of N x N blocks.
fn blocks(a: &Mat<c64>, b: &Mat<c64>, c: &Mat<c64>, d: &Mat<c64>) -> Mat<c64> {
    let n = a.nrows();
    Mat::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
        (true, true) => a[(i, j)],
        (true, false) => b[(i, j - n)],
        (false, true) => c[(i - n, j)],
        (false, false) => d[(i - n, j - n)],
    })
}

fn diag(v: &[c64]) -> Mat<c64> {
    Mat::from_fn(v.len(), v.len(), |i, j| if i == j { v[i] } else { c64::new(0.0, 0.0) })
}

fn scaled(a: &Mat<c64>, k: f64) -> Mat<c64> {
    Mat::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)] * k)
}

fn inv(a: &Mat<c64>) -> Mat<c64> {
    a.partial_piv_lu().inverse()
}

/// `a^-1 b`.
fn solve_with(a: &Mat<c64>, b: &Mat<c64>) -> Mat<c64> {
    a.partial_piv_lu().solve(b)
}

/// A scattering matrix.
struct SMatrix {
    s11: Mat<c64>,
    s12: Mat<c64>,
    s21: Mat<c64>,
    s22: Mat<c64>,
}

impl SMatrix {
    fn identity(n: usize) -> Self {
        SMatrix { s11: Mat::zeros(n, n), s12: Mat::identity(n, n), s21: Mat::identity(n, n), s22: Mat::zeros(n, n) }
    }

    /// The Redheffer star product `self (x) b` (Rumpf's eq. 22).
    fn star(&self, b: &SMatrix) -> SMatrix {
        let n = self.s11.nrows();
        let i = Mat::<c64>::identity(n, n);
        let d = &self.s12 * inv(&(&i - &b.s11 * &self.s22));
        let f = &b.s21 * inv(&(&i - &self.s22 * &b.s11));
        SMatrix { s11: &self.s11 + &d * &b.s11 * &self.s21, s12: &d * &b.s12, s21: &f * &self.s21, s22: &b.s22 + &f * &self.s22 * &b.s12 }
    }
}

/// In-plane wavevectors and the gap medium's modes.
struct Modes {
    kx: Vec<f64>,
    ky: Vec<f64>,
    w0: Mat<c64>,
    v0: Mat<c64>,
}

/// Longitudinal wavenumbers `conj(sqrt(eps - kx^2 - ky^2))` (Rumpf's convention, `eps` in ours).
fn kz(eps: Complex64, kx: &[f64], ky: &[f64]) -> Vec<c64> {
    kx.iter().zip(ky).map(|(&a, &b)| (eps - a * a - b * b).sqrt().conj()).collect()
}

/// `Q` of a uniform medium of permittivity `eps` (ours; conjugated for Rumpf's equations).
fn q_uniform(eps: Complex64, kx: &[f64], ky: &[f64]) -> Mat<c64> {
    let e = eps.conj();
    let n = kx.len();
    let d = |f: &dyn Fn(usize) -> c64| Mat::from_fn(n, n, |i, j| if i == j { f(i) } else { c64::new(0.0, 0.0) });
    blocks(
        &d(&|i| c64::new(kx[i] * ky[i], 0.0)),
        &d(&|i| e - kx[i] * kx[i]),
        &d(&|i| ky[i] * ky[i] - e),
        &d(&|i| c64::new(-kx[i] * ky[i], 0.0)),
    )
}

/// `V = Q LAM^-1` for the diagonal mode matrix `LAM = j Kz` (both polarisation blocks).
fn v_uniform(q: &Mat<c64>, kz: &[c64]) -> Mat<c64> {
    let lam: Vec<c64> = kz.iter().chain(kz).map(|k| c64::new(0.0, 1.0) * k).collect();
    let n = lam.len();
    Mat::from_fn(n, n, |i, j| q[(i, j)] / lam[j])
}

/// The S-matrix of one layer referred to the gap (Rumpf's eqs. 40-41), from its modes `W`, `V` and
/// eigenvalues `lam` (forward branch: positive real part, or positive imaginary part when propagating).
fn layer_s(modes: &Modes, w: &Mat<c64>, v: &Mat<c64>, lam: &[c64], k0l: f64) -> SMatrix {
    let wi_w0 = solve_with(w, &modes.w0);
    let vi_v0 = solve_with(v, &modes.v0);
    let a = &wi_w0 + &vi_v0;
    let b = &wi_w0 - &vi_v0;
    let x = diag(&lam.iter().map(|l| (-l * k0l).exp()).collect::<Vec<_>>());
    let ai = inv(&a);
    let xbaixb = &x * &b * &ai * &x * &b;
    let lhs = &a - &xbaixb;
    let s11 = solve_with(&lhs, &(&x * &b * &ai * &x * &a - &b));
    let s12 = solve_with(&lhs, &(&x * (&a - &b * &ai * &b)));
    SMatrix { s11: s11.clone(), s12: s12.clone(), s21: s12, s22: s11 }
}

/// Solve the stack for one incident wave with `harmonics` retained orders.
pub fn solve(stack: &Stack, inc: &Incidence, harmonics: usize) -> Result<Solution, Error> {
    check(stack, inc, harmonics)?;
    let ords = orders(stack.period, harmonics);
    let nh = ords.len();
    let lambda = inc.wavelength;
    let k0 = 2.0 * std::f64::consts::PI / lambda;
    let n1 = stack.incident_index;
    let (st, ct) = inc.theta.sin_cos();
    let (sp, cp) = inc.phi.sin_cos();
    let (kix, kiy, kiz) = (n1 * st * cp, n1 * st * sp, n1 * ct);
    let kx: Vec<f64> = ords.iter().map(|&(m, _)| kix - m as f64 * lambda / stack.period.0).collect();
    let ky: Vec<f64> = ords.iter().map(|&(_, n)| kiy - n as f64 * lambda / stack.period.1).collect();
    // Wood anomaly: an order grazing in a half-space or the gap (kz = 0) makes the mode matrices singular;
    // nudge the in-plane wavevectors by a relative 1e-10 (far below any physical significance).
    let graze = |eps: f64| kx.iter().zip(&ky).any(|(a, b)| ((eps - a * a - b * b) / eps).abs() < 1e-12);
    let (kx, ky) = if graze(1.0) || graze(n1 * n1) || graze(stack.exit_index * stack.exit_index) {
        (
            kx.iter().map(|k| k + 1e-10 * (1.0 + k.abs())).collect::<Vec<_>>(),
            ky.iter().map(|k| k + 1e-10 * (1.0 + k.abs())).collect::<Vec<_>>(),
        )
    } else {
        (kx, ky)
    };
    let one = Complex64::new(1.0, 0.0);
    let kz0 = kz(one, &kx, &ky);
    let q0 = q_uniform(one, &kx, &ky);
    let modes = Modes { w0: Mat::identity(2 * nh, 2 * nh), v0: v_uniform(&q0, &kz0), kx: kx.clone(), ky: ky.clone() };
    // Reflection side: its modes are written with the forward kz; the reflected waves travel with -kz, which
    // enters their z components and power flux (Rumpf's convention).
    let eps1 = Complex64::new(n1 * n1, 0.0);
    let kz_fwd = kz(eps1, &kx, &ky);
    let v_ref = v_uniform(&q_uniform(eps1, &kx, &ky), &kz_fwd);
    let kz_ref: Vec<c64> = kz_fwd.iter().map(|k| -k).collect();
    let a = &modes.w0 + solve_with(&modes.v0, &v_ref);
    let b = &modes.w0 - solve_with(&modes.v0, &v_ref);
    let ai = inv(&a);
    let s_ref = SMatrix { s11: -(&ai * &b), s12: scaled(&ai, 2.0), s21: scaled(&(&a - &b * &ai * &b), 0.5), s22: &b * &ai };
    let eps2 = Complex64::new(stack.exit_index.powi(2), 0.0);
    let kz_trn = kz(eps2, &kx, &ky);
    let v_trn = v_uniform(&q_uniform(eps2, &kx, &ky), &kz_trn);
    let a = &modes.w0 + solve_with(&modes.v0, &v_trn);
    let b = &modes.w0 - solve_with(&modes.v0, &v_trn);
    let ai = inv(&a);
    let s_trn = SMatrix { s11: &b * &ai, s12: scaled(&(&a - &b * &ai * &b), 0.5), s21: scaled(&ai, 2.0), s22: -(&ai * &b) };
    let mut global = s_ref;
    for layer in &stack.layers {
        let s = layer_matrix(&modes, layer, stack.period, &ords, k0 * layer.thickness)?;
        global = global.star(&s);
    }
    let global = global.star(&s_trn);
    let _ = SMatrix::identity;
    // Source: the incident polarisation in the zero order.
    let (ate, atm) = if inc.theta.abs() < 1e-12 {
        ([-sp, cp, 0.0], [cp, sp, 0.0])
    } else {
        let k = [st * cp, st * sp, ct];
        let te = [k[1], -k[0], 0.0];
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
    let mut src = Mat::<c64>::zeros(2 * nh, 1);
    src[(i0, 0)] = px;
    src[(nh + i0, 0)] = py;
    let c_ref = &global.s11 * &src;
    let c_trn = &global.s21 * &src;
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

fn layer_matrix(modes: &Modes, layer: &Layer, period: (f64, f64), ords: &[(i32, i32)], k0l: f64) -> Result<SMatrix, Error> {
    let (kx, ky) = (&modes.kx, &modes.ky);
    let nh = ords.len();
    let eps = layer.index * layer.index;
    if layer.pillar.is_none() || nh == 1 {
        // Uniform (or a single order, where only the mean permittivity enters): analytic modes.
        let eps = if layer.pillar.is_some() { eps_coefficient(layer, period, 0, 0) } else { eps };
        let kzl = kz(eps, kx, ky);
        let lam: Vec<c64> = kzl.iter().chain(&kzl).map(|k| c64::new(0.0, 1.0) * k).collect();
        let v = v_uniform(&q_uniform(eps, kx, ky), &kzl);
        return Ok(layer_s(modes, &Mat::identity(2 * nh, 2 * nh), &v, &lam, k0l));
    }
    // The permittivity's convolution matrix (Laurent's rule), in Rumpf's convention.
    let e = Mat::from_fn(nh, nh, |i, j| eps_coefficient(layer, period, ords[i].0 - ords[j].0, ords[i].1 - ords[j].1).conj());
    let ei = inv(&e);
    let kxm = diag(&kx.iter().map(|&v| c64::new(v, 0.0)).collect::<Vec<_>>());
    let kym = diag(&ky.iter().map(|&v| c64::new(v, 0.0)).collect::<Vec<_>>());
    let id = Mat::<c64>::identity(nh, nh);
    let p = blocks(&(&kxm * &ei * &kym), &(&id - &kxm * &ei * &kxm), &(&kym * &ei * &kym - &id), &(-(&kym * &ei * &kxm)));
    let q = blocks(&(&kxm * &kym), &(&e - &kxm * &kxm), &(&kym * &kym - &e), &(-(&kym * &kxm)));
    let omega2 = &p * &q;
    let evd = omega2.eigen().map_err(|e| bad("rcwa", format!("a converged eigendecomposition of the layer's mode matrix ({e:?})")))?;
    let w = evd.U().to_owned();
    let lam: Vec<c64> = evd
        .S()
        .column_vector()
        .iter()
        .map(|&l2| {
            let l = l2.sqrt();
            // The forward branch: decaying (Re > 0) or, for a propagating mode, Im > 0.
            if l.re < -1e-12 * l.norm() || (l.re.abs() <= 1e-12 * l.norm() && l.im < 0.0) { -l } else { l }
        })
        .collect();
    let n2 = 2 * nh;
    let qw = &q * &w;
    let v = Mat::from_fn(n2, n2, |i, j| qw[(i, j)] / lam[j]);
    Ok(layer_s(modes, &w, &v, &lam, k0l))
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
                let s = solve(&stack, &Incidence::normal_x(lambda), 21).unwrap();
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
        let (a, b) = (solve(&uni, &Incidence::normal_x(547e-9), 21).unwrap(), solve(&pat, &Incidence::normal_x(547e-9), 21).unwrap());
        assert!((a.t00[0] - b.t00[0]).norm() < 1e-9, "{} vs {}", a.t00[0], b.t00[0]);
    }

    #[test]
    fn lossless_gratings_conserve_energy_and_are_reciprocal() {
        for shape in [Shape::Rectangle { wx: 250e-9, wy: 180e-9 }, Shape::Ellipse { dx: 300e-9, dy: 300e-9 }] {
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
                let s = solve(&stack, &inc, 41).unwrap();
                assert!((s.r_total + s.t_total - 1.0).abs() < 1e-9, "{shape:?}: R + T = {}", s.r_total + s.t_total);
            }
            // Reciprocity: the zero-order transmitted power is the same lit from either side.
            let flipped = Stack { incident_index: 1.0, exit_index: 1.46, ..stack.clone() };
            let (a, b) =
                (solve(&stack, &Incidence::normal_x(547e-9), 41).unwrap(), solve(&flipped, &Incidence::normal_x(547e-9), 41).unwrap());
            assert!((a.t00_power - b.t00_power).abs() < 1e-9, "{shape:?}: {} vs {}", a.t00_power, b.t00_power);
        }
    }

    /// A deep-subwavelength lamellar grating is an anisotropic slab (Rytov's effective-medium limit, e.g.
    /// Born & Wolf sec. 15.5.2): E along the lines sees `eps_par = f eps_p + (1 - f) eps_b`, E across them
    /// `1 / eps_perp = f / eps_p + (1 - f) / eps_b`. Returns the solved and the effective-slab `t`.
    fn lamellar(pol_x: bool, harmonics: usize) -> (Complex64, Complex64) {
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
        let s = solve(&stack, &inc, harmonics).unwrap();
        let t = if pol_x { s.t00[0] } else { s.t00[1] };
        let eps = if pol_x { 1.0 / (f / ep + (1.0 - f) / eb) } else { f * ep + (1.0 - f) * eb };
        let (want, _) = fabry_perot(1.46, Complex64::new(eps.sqrt(), 0.0), 1.0, h, lambda);
        (t, want)
    }

    #[test]
    fn subwavelength_lamellar_grating_is_the_effective_medium() {
        // E along the lines: Laurent's rule is exact in this limit (the field is continuous across the
        // interfaces); the residual is the second-order effective-medium correction, (pi L / lambda)^2
        // f^2 (1 - f)^2 (eps_p - eps_b)^2 / 3 = 3.5e-3 in eps, a few 1e-3 in t.
        let (t, want) = lamellar(false, 49);
        assert!((t - want).norm() < 1e-2, "E along the lines: {t} vs {want}");
        // E across the lines: Laurent's rule converges slowly (the normal D, not E, is continuous): the
        // error falls with the orders but stays larger; this is what Li's inverse rule fixes.
        let errs: Vec<f64> = [9usize, 25, 81]
            .iter()
            .map(|&n| {
                let (t, want) = lamellar(true, n);
                (t - want).norm()
            })
            .collect();
        assert!(errs[2] < errs[1] && errs[1] < errs[0], "E across the lines does not converge: {errs:?}");
        let (t_par, want_par) = lamellar(false, 81);
        assert!((t_par - want_par).norm() < errs[2], "{errs:?}");
    }

    #[test]
    fn truncation_keeps_whole_shells() {
        let o = orders((1.0, 1.0), 10);
        assert_eq!(o.len(), 9, "{o:?}"); // 1 + 4 + 4; the next shell (4 orders at |G| = 2) does not fit
        assert_eq!(orders((1.0, 1.0), 1), vec![(0, 0)]);
        assert!(
            solve(&Stack { period: (1e-6, 1e-6), incident_index: 1.0, exit_index: 1.0, layers: vec![] }, &Incidence::normal_x(5e-7), 0)
                .is_err()
        );
    }
}
