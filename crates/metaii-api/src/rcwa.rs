//! `metaii rcwa`: one nanopillar cell solved by RCWA (the Fourier modal method of `metalens_sim::rcwa`: Rumpf's
//! scattering matrices, Li's factorisation rules; docs/rcwa.md).
//!
//! Light comes from the substrate at normal incidence, x-polarised, through one pillar layer into air. The
//! phase is `arg(t00)` against the cell without the pillar, positive = more delay in the `exp(-i omega t)`
//! convention. A single solve knows the phase only modulo `2 pi`, so it is unwrapped along widths from the empty
//! cell up to the one asked (8 steps, 64 when a resonance turns it by more than `pi / 2` between steps).

use crate::context::Context;
use crate::error::{Result, bad_input};
use crate::material::IndexSpec;
use metalens_sim::library::{Curve, Index, LibrarySpec, sweep_with, wrap};
use metalens_sim::rcwa::Solver;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Pillar cross-section.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PillarShape {
    /// A square pillar of side `width`.
    #[default]
    Square,
    /// A circular pillar of diameter `width`.
    Circle,
}

impl PillarShape {
    /// `square` or `circle`, as on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            PillarShape::Square => "square",
            PillarShape::Circle => "circle",
        }
    }
}

/// Fourier factorisation rule.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Factorization {
    /// Laurent's rule (the permittivity's convolution matrix; slow for the field normal to a side wall).
    Laurent,
    /// Li's rules: the zigzag rule for squares, the normal-vector formulation for circles (Li, JOSA A 14, 2758,
    /// 1997; Schuster et al., JOSA A 24, 2880, 2007).
    #[default]
    Li,
}

impl Factorization {
    /// The solver's rule.
    pub fn rule(self) -> metalens_sim::rcwa::Factorization {
        match self {
            Factorization::Laurent => metalens_sim::rcwa::Factorization::Laurent,
            Factorization::Li => metalens_sim::rcwa::Factorization::Li,
        }
    }

    /// `li` or `laurent`.
    pub fn name(self) -> &'static str {
        self.rule().name()
    }
}

/// One cell to solve, SI units. `Default` is the command's defaults (the paper's cell: 416 nm lattice, 500 nm of
/// n = 1.9 resin on glass, 547 nm, 97 orders, Li's rule) with a 200 nm square pillar (the CLI requires `--width`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// Lattice period (square lattice), m.
    pub period: f64,
    /// Pillar height, m.
    pub height: f64,
    /// Pillar width (side or diameter), m, from 0 to the period.
    pub width: f64,
    /// Pillar cross-section.
    pub shape: PillarShape,
    /// Pillar refractive index (resin): a number or a material, taken at the wavelength.
    pub n_pillar: IndexSpec,
    /// Substrate refractive index (glass; light comes from it): a number or a material.
    pub n_substrate: IndexSpec,
    /// Vacuum wavelength, m.
    pub wavelength: f64,
    /// Total retained orders (circular truncation, as S4's NumG).
    pub harmonics: usize,
    /// Fourier factorisation rule.
    pub factorization: Factorization,
}

impl Default for Request {
    fn default() -> Self {
        Request {
            period: ii_render::system::paper::LATTICE,
            height: ii_render::system::paper::PILLAR_HEIGHT,
            width: 200e-9,
            shape: PillarShape::Square,
            n_pillar: ii_render::system::paper::PILLAR_INDEX.into(),
            n_substrate: ii_render::system::paper::SUBSTRATE_INDEX.into(),
            wavelength: ii_render::system::paper::DESIGN_WAVELENGTH,
            harmonics: 97,
            factorization: Factorization::Li,
        }
    }
}

/// The convention line of the report.
pub const CONVENTION: &str = "light from the substrate at normal incidence, x-polarised, into air; phase_rad = arg(t00) against the cell without the pillar, positive = more delay (exp(-i omega t)), unwrapped along widths from 0";

/// The solved cell; serialises to the JSON of `metaii rcwa --json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// Real part of the zero-order transmitted x field per unit incident field.
    pub t00_re: f64,
    /// Imaginary part of it.
    pub t00_im: f64,
    /// Zero-order transmitted power fraction.
    pub t00_power: f64,
    /// Phase against the empty cell, unwrapped along widths from 0 (rad).
    pub phase_rad: f64,
    /// The phase wrapped to `(-pi, pi]`.
    pub phase_wrapped_rad: f64,
    /// Total reflected power fraction.
    pub r_total: f64,
    /// Total transmitted power fraction.
    pub t_total: f64,
    /// Orders retained (whole `|G|` shells of at most `harmonics`).
    pub orders: usize,
    /// The rule used (`li` or `laurent`).
    pub factorization: Factorization,
    /// The pillar's `(n, k)` at the wavelength (a material's value there).
    pub pillar_nk: [f64; 2],
    /// The substrate's index at the wavelength (its real part).
    pub substrate_n: f64,
    /// Wall-clock seconds of the solves.
    pub seconds: f64,
    /// What the numbers mean ([`CONVENTION`]).
    pub convention: String,
    /// The request solved (for the text summary).
    #[serde(skip)]
    pub request: Request,
    /// The widths solved on the way, with their unwrapped phases (the last is the asked width).
    #[serde(skip)]
    pub curve: Option<Curve>,
}

/// Widths solved on the way to the asked one, so its phase can be unwrapped from the empty cell.
const UNWRAP_STEPS: usize = 8;

/// The pillar and substrate indices, each defined at every wavelength (shared with `metaii library`).
pub(crate) fn indices(n_pillar: &IndexSpec, n_substrate: &IndexSpec, wavelengths: &[f64]) -> Result<(Index, Index)> {
    Ok((n_pillar.resolve("--n-pillar", wavelengths)?, n_substrate.resolve("--n-substrate", wavelengths)?))
}

/// Solve the cell: the sweep of widths from 0 on one solver (sequential dense algebra), widths in parallel
/// under `ctx.parallelism`.
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let t0 = Instant::now();
    if !(req.wavelength.is_finite() && req.wavelength > 0.0) {
        return Err(bad_input(format!("--wavelength: expected a length > 0, got {:e} m", req.wavelength)));
    }
    let (n_pillar, n_substrate) = indices(&req.n_pillar, &req.n_substrate, &[req.wavelength])?;
    let pillar_nk = crate::material::nk_at(&n_pillar, &[req.wavelength])[0];
    let substrate_n = crate::material::nk_at(&n_substrate, &[req.wavelength])[0][0];
    let (width, period) = (req.width, req.period);
    if !(width.is_finite() && width >= 0.0 && width <= period) {
        return Err(bad_input(format!("--width: expected a width between 0 and the period ({period:.4e} m), got {width:.4e} m")));
    }
    crate::work::check_rcwa("rcwa", UNWRAP_STEPS, req.harmonics, ctx)?;
    let spec = LibrarySpec {
        period,
        height: req.height,
        n_pillar,
        n_substrate,
        circular: req.shape == PillarShape::Circle,
        // The phase is unwrapped along widths from the empty cell up to this one (a single solve only
        // knows it modulo 2 pi).
        widths: if width > 0.0 { (0..=UNWRAP_STEPS).map(|i| width * i as f64 / UNWRAP_STEPS as f64).collect() } else { vec![0.0] },
        wavelengths: vec![req.wavelength],
        harmonics: req.harmonics,
        factorization: req.factorization.rule(),
    };
    let solver = Solver::new();
    let mut curves = sweep_with(&spec, &solver, ctx.parallelism).map_err(bad_input)?;
    // A resonance can turn the phase by more than pi between steps, which unwrapping cannot follow: refine.
    let jumpy = |c: &Curve| c.points.windows(2).any(|w| (w[1].phase - w[0].phase).abs() > std::f64::consts::FRAC_PI_2);
    if jumpy(&curves[0]) && width > 0.0 {
        let fine = UNWRAP_STEPS * 8;
        let spec = LibrarySpec { widths: (0..=fine).map(|i| width * i as f64 / fine as f64).collect(), ..spec };
        curves = sweep_with(&spec, &solver, ctx.parallelism).map_err(bad_input)?;
    }
    let curve = curves.swap_remove(0);
    let s = *curve.points.last().expect("one width at least");
    Ok(Report {
        t00_re: s.t00.re,
        t00_im: s.t00.im,
        t00_power: s.t00_power,
        phase_rad: s.phase,
        phase_wrapped_rad: wrap(s.phase),
        r_total: s.r_total,
        t_total: s.t_total,
        orders: metalens_sim::rcwa::orders((period, period), req.harmonics).len(),
        factorization: req.factorization,
        pillar_nk,
        substrate_n,
        seconds: t0.elapsed().as_secs_f64(),
        convention: CONVENTION.into(),
        request: req.clone(),
        curve: Some(curve),
    })
}

impl Report {
    /// The line `metaii rcwa` prints.
    pub fn text(&self) -> String {
        let r = &self.request;
        format!(
            "{:?} pillar {:.1} nm wide, {:.1} nm tall, {} on {}, period {:.1} nm, {:.1} nm, {} orders ({}): T00 {:.4}, phase {:+.4} rad, R {:.4}, T {:.4} ({:.3} s)",
            r.shape,
            r.width * 1e9,
            r.height * 1e9,
            crate::material::describe(&r.n_pillar, self.pillar_nk),
            crate::material::describe(&r.n_substrate, [self.substrate_n, 0.0]),
            r.period * 1e9,
            r.wavelength * 1e9,
            self.orders,
            self.factorization.name(),
            self.t00_power,
            self.phase_rad,
            self.r_total,
            self.t_total,
            self.seconds
        )
    }
}

/// A sweep of one cell over widths and wavelengths, solved in parallel (the Python package's `rcwa.sweep`):
/// the cell of a [`Request`] with `widths` in place of its one width, and `wavelengths` in place of its one
/// wavelength.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SweepRequest {
    /// Lattice period (m).
    pub period: f64,
    /// Pillar height (m).
    pub height: f64,
    /// Pillar widths (m), strictly increasing, from 0 to the period.
    pub widths: Vec<f64>,
    /// Vacuum wavelengths (m).
    pub wavelengths: Vec<f64>,
    /// Cross-section.
    pub shape: PillarShape,
    /// Pillar index: a number or a material.
    pub n_pillar: IndexSpec,
    /// Substrate index: a number or a material.
    pub n_substrate: IndexSpec,
    /// Largest order index kept.
    pub harmonics: usize,
    /// Factorisation rule.
    pub factorization: Factorization,
}

impl Default for SweepRequest {
    fn default() -> Self {
        let r = Request::default();
        SweepRequest {
            period: r.period,
            height: r.height,
            widths: vec![r.width],
            wavelengths: vec![r.wavelength],
            shape: r.shape,
            n_pillar: r.n_pillar.clone(),
            n_substrate: r.n_substrate.clone(),
            harmonics: r.harmonics,
            factorization: r.factorization,
        }
    }
}

/// The sweep's solutions, each array `(wavelengths, widths)`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SweepReport {
    /// The widths solved.
    pub widths_m: Vec<f64>,
    /// The wavelengths solved.
    pub wavelengths_m: Vec<f64>,
    /// Orders retained.
    pub orders: usize,
    /// The rule used.
    pub factorization: Factorization,
    /// Wall-clock seconds of the solves.
    pub seconds: f64,
    /// What the numbers mean ([`CONVENTION`]; the phase is unwrapped along the widths asked).
    pub convention: String,
    /// Zero-order transmitted x field per unit incident field (not in the JSON).
    #[serde(skip)]
    pub t00: ndarray::Array2<num_complex::Complex64>,
    /// Zero-order transmitted power fraction (not in the JSON).
    #[serde(skip)]
    pub t00_power: ndarray::Array2<f64>,
    /// Phase against the empty cell, unwrapped along the widths asked (not in the JSON).
    #[serde(skip)]
    pub phase_rad: ndarray::Array2<f64>,
    /// Total reflected power fraction (not in the JSON).
    #[serde(skip)]
    pub r_total: ndarray::Array2<f64>,
    /// Total transmitted power fraction (not in the JSON).
    #[serde(skip)]
    pub t_total: ndarray::Array2<f64>,
}

/// Solve the cell at every width and wavelength: one solver, widths in parallel under `ctx.parallelism` (as
/// `metaii library` does). Each `t00` equals [`run`]'s at that width and wavelength.
pub fn sweep(req: &SweepRequest, ctx: &Context) -> Result<SweepReport> {
    let t0 = Instant::now();
    if req.widths.is_empty() || req.wavelengths.is_empty() {
        return Err(bad_input("widths/wavelengths: expected at least one of each"));
    }
    if let Some(w) = req.widths.iter().find(|w| !(w.is_finite() && **w >= 0.0 && **w <= req.period)) {
        return Err(bad_input(format!("widths: expected widths between 0 and the period ({:.4e} m), got {w:.4e} m", req.period)));
    }
    if req.widths.windows(2).any(|p| p[1] <= p[0]) {
        return Err(bad_input("widths: expected strictly increasing widths"));
    }
    if let Some(l) = req.wavelengths.iter().find(|l| !(l.is_finite() && **l > 0.0)) {
        return Err(bad_input(format!("wavelengths: expected lengths > 0, got {l:e} m")));
    }
    let (n_pillar, n_substrate) = indices(&req.n_pillar, &req.n_substrate, &req.wavelengths)?;
    crate::work::check_rcwa("rcwa sweep", req.widths.len().saturating_mul(req.wavelengths.len()), req.harmonics, ctx)?;
    let spec = LibrarySpec {
        period: req.period,
        height: req.height,
        n_pillar,
        n_substrate,
        circular: req.shape == PillarShape::Circle,
        widths: req.widths.clone(),
        wavelengths: req.wavelengths.clone(),
        harmonics: req.harmonics,
        factorization: req.factorization.rule(),
    };
    let curves = sweep_with(&spec, &Solver::new(), ctx.parallelism).map_err(bad_input)?;
    let shape = (curves.len(), req.widths.len());
    let of = |f: &dyn Fn(&metalens_sim::library::Point) -> f64| ndarray::Array2::from_shape_fn(shape, |(i, j)| f(&curves[i].points[j]));
    Ok(SweepReport {
        widths_m: req.widths.clone(),
        wavelengths_m: req.wavelengths.clone(),
        orders: metalens_sim::rcwa::orders((req.period, req.period), req.harmonics).len(),
        factorization: req.factorization,
        seconds: t0.elapsed().as_secs_f64(),
        convention: CONVENTION.into(),
        t00: ndarray::Array2::from_shape_fn(shape, |(i, j)| curves[i].points[j].t00),
        t00_power: of(&|p| p.t00_power),
        phase_rad: of(&|p| p.phase),
        r_total: of(&|p| p.r_total),
        t_total: of(&|p| p.t_total),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sweep_equals_single_solves_and_refuses_unordered_widths() {
        let req = SweepRequest { widths: vec![80e-9, 200e-9], wavelengths: vec![460e-9, 630e-9], harmonics: 25, ..SweepRequest::default() };
        let s = sweep(&req, &Context::new()).unwrap();
        assert_eq!(s.t00.dim(), (2, 2));
        for (i, &wavelength) in req.wavelengths.iter().enumerate() {
            for (j, &width) in req.widths.iter().enumerate() {
                let one = run(&Request { width, wavelength, harmonics: 25, ..Request::default() }, &Context::sequential()).unwrap();
                assert_eq!((s.t00[[i, j]].re, s.t00[[i, j]].im, s.t00_power[[i, j]]), (one.t00_re, one.t00_im, one.t00_power));
            }
        }
        let e = sweep(&SweepRequest { widths: vec![200e-9, 80e-9], ..req }, &Context::new()).unwrap_err();
        assert!(e.is_input() && e.to_string() == "widths: expected strictly increasing widths", "{e}");
    }

    fn small(width: f64) -> Request {
        Request { width, harmonics: 25, ..Request::default() }
    }

    /// Lossless: R + T = 1; no pillar, no delay; a 200 nm square delays by about 2 rad (the 97-order value of
    /// the saved CLI output is 2.074 rad).
    #[test]
    fn a_pillar_delays_and_conserves_energy() {
        let ctx = Context::sequential();
        let r = run(&small(200e-9), &ctx).unwrap();
        assert!((r.r_total + r.t_total - 1.0).abs() < 1e-9, "R + T = {}", r.r_total + r.t_total);
        assert!((r.phase_rad - 2.07).abs() < 0.15, "phase {}", r.phase_rad);
        assert_eq!(r.orders, 25, "25 orders: whole shells 1 + 4 + 4 + 4 + 8 + 4");
        let e = run(&Request { width: 0.0, harmonics: 9, ..Request::default() }, &ctx).unwrap();
        assert!(e.phase_rad.abs() < 1e-12, "{}", e.phase_rad);
        assert!(r.text().starts_with("Square pillar 200.0 nm wide"), "{}", r.text());
    }

    #[test]
    fn bad_input_is_refused_by_name() {
        let ctx = Context::sequential();
        let e = run(&small(500e-9), &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--width: expected a width between 0 and the period"), "{e}");
        let e = run(&Request { n_pillar: f64::NAN.into(), ..small(200e-9) }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--n-pillar: expected a finite index > 0"), "{e}");
        let e = run(&Request { harmonics: 0, ..small(200e-9) }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().contains("harmonics"), "{e}");
        let e = run(&Request { wavelength: -5e-9, ..small(200e-9) }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().contains("wavelength"), "{e}");
    }

    /// The same report on the caller's thread and on a two-thread pool; the JSON round trip keeps every value.
    #[test]
    fn sequential_and_parallel_agree_and_the_report_round_trips() {
        let req = Request { shape: PillarShape::Circle, ..small(250e-9) };
        let a = run(&req, &Context::sequential()).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let b = pool.install(|| run(&req, &Context::new())).unwrap();
        let strip = |r: &Report| {
            let mut v = serde_json::to_value(r).unwrap();
            v.as_object_mut().unwrap().remove("seconds");
            v
        };
        assert_eq!(strip(&a), strip(&b));
        assert_eq!(a.curve, b.curve);
        let back: Report = serde_json::from_str(&serde_json::to_string(&a).unwrap()).unwrap();
        assert_eq!(serde_json::to_value(&back).unwrap(), serde_json::to_value(&a).unwrap());
        assert_eq!(serde_json::to_value(&a).unwrap()["factorization"], "li");
        let req_back: Request = serde_json::from_str(&serde_json::to_string(&req).unwrap()).unwrap();
        assert_eq!(req_back, req);
    }
}
