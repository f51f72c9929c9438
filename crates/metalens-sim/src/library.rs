//! The nanopillar phase/amplitude library: a width sweep of one pillar cell by [`crate::rcwa`] at each
//! wavelength, the phase each width gives against the empty cell (unwrapped along the width), and the
//! discrete pillar set a metasurface is built from.
//!
//! **The discrete set.** For `levels` target delays `2 pi k / levels`, one width per target among the
//! [`Eligible`] widths (a zero-order power floor, and optionally a smallest feature), by a [`Rule`]: the
//! paper's nearest phase (modulo 2 pi), or the largest in-phase transmission. A target no width reaches within the library's coverage is
//! reported with its error, not hidden.

use crate::Error;
use crate::design::PillarSet;
use crate::rcwa::{Factorization, Incidence, Layer, Settings, Shape, Solver, Stack};
use num_complex::Complex64;
use optics_core::fft::Parallelism;
pub use optics_materials::Index;
use rayon::prelude::*;

/// What to sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct LibrarySpec {
    /// Lattice period (square lattice), metres.
    pub period: f64,
    /// Pillar height, metres.
    pub height: f64,
    /// Pillar index: a constant, or a dispersive material (with its absorption) taken at each wavelength.
    pub n_pillar: Index,
    /// Substrate index (light comes from it, into air): its real part at each wavelength (the incident medium
    /// of the scattering matrices is lossless).
    pub n_substrate: Index,
    /// Square pillars when false, circular when true.
    pub circular: bool,
    /// Widths to solve, metres (increasing).
    pub widths: Vec<f64>,
    /// Wavelengths, metres.
    pub wavelengths: Vec<f64>,
    /// Retained orders.
    pub harmonics: usize,
    /// Fourier factorisation rule.
    pub factorization: Factorization,
}

/// One solved width.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    /// Pillar width, metres.
    pub width: f64,
    /// Zero-order transmitted x field per unit incident field.
    pub t00: Complex64,
    /// Zero-order transmission relative to the empty cell's (amplitude and phase).
    pub t_rel: Complex64,
    /// Phase against the empty cell, unwrapped along the width (positive = more delay), radians.
    pub phase: f64,
    /// Zero-order transmitted power fraction.
    pub t00_power: f64,
    /// Total transmitted power fraction.
    pub t_total: f64,
    /// Total reflected power fraction.
    pub r_total: f64,
}

/// The sweep at one wavelength.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    /// Wavelength, metres.
    pub wavelength: f64,
    /// The widths, in order.
    pub points: Vec<Point>,
}

impl Curve {
    /// Largest minus smallest unwrapped phase, radians.
    pub fn phase_coverage(&self) -> f64 {
        let (lo, hi) = self.points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| (l.min(p.phase), h.max(p.phase)));
        if hi >= lo { hi - lo } else { 0.0 }
    }
}

/// One chosen pillar of the discrete set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Choice {
    /// Target delay, radians in `[0, 2 pi)`.
    pub target: f64,
    /// Chosen width, metres.
    pub width: f64,
    /// Its phase minus the target, wrapped to `(-pi, pi]`.
    pub error: f64,
    /// Its zero-order power.
    pub t00_power: f64,
}

/// How each target delay of the discrete set gets its pillar, among the [`Eligible`] widths.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Rule {
    /// The width whose phase is nearest the target, modulo 2 pi (the paper's rule): amplitude is ignored.
    #[default]
    NearestPhase,
    /// The width whose transmission `t` (relative to the empty cell) has the largest component along the
    /// target phasor, `Re(t exp(-i target))`. A lens's focal field on axis is the sum of its cells' `t` times
    /// the conjugate of the design phasor (each cell's path to the focus carries that conjugate), so this
    /// choice maximises every level's contribution to it: it trades phase error against amplitude, where
    /// nearest phase can take a dim pillar for a small phase gain. Widths within [`IN_PHASE_TIE`] of the
    /// largest component are tied, and the nearest phase among them decides: so the empty cell keeps level 0
    /// against a thin pillar that transmits 1e-5 more. With lossless pillars (`|t| = 1`) it is the nearest
    /// phase.
    InPhase,
}

/// Which widths a pillar set may use: those transmitting at least `min_power` in the zero order that are, but
/// for the empty cell (width 0), at least `min_width` wide: a fabrication floor on the smallest feature.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eligible {
    /// Smallest zero-order power.
    pub min_power: f64,
    /// Smallest pillar width other than none, metres.
    pub min_width: f64,
}

impl Eligible {
    /// A power floor alone.
    pub fn power(min_power: f64) -> Self {
        Eligible { min_power, min_width: 0.0 }
    }

    /// Whether a pillar `width` wide (its narrowest side) transmitting `power` may be used.
    pub fn admits(&self, width: f64, power: f64) -> bool {
        power >= self.min_power && (width == 0.0 || width >= self.min_width)
    }
}

/// In-phase components closer than this are tied under [`Rule::InPhase`]: the default RCWA truncation gives
/// T00 to about 1e-3 (docs/rcwa.md, convergence).
pub const IN_PHASE_TIE: f64 = 1e-3;

/// A phase wrapped to `(-pi, pi]`.
pub fn wrap(x: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let y = (x + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI;
    if y <= -std::f64::consts::PI { y + t } else { y }
}

/// Unwrap the phases of points sorted by width, starting from the narrowest.
fn unwrap_along_width(points: &mut [Point]) {
    for i in 1..points.len() {
        let prev = points[i - 1].phase;
        points[i].phase = prev + wrap(points[i].phase - prev);
    }
}

impl LibrarySpec {
    /// The paper's library: square pillars of n = 1.9 resin, 500 nm tall, on a 416 nm lattice on glass
    /// (n = 1.46); 64 widths from 0 to the period minus a 30 nm fabrication gap; 460, 547 and 630 nm;
    /// 197 orders; Li's rule.
    pub fn paper() -> Self {
        let period = crate::design::PAPER_LATTICE;
        LibrarySpec {
            period,
            height: ii_system::paper::PILLAR_HEIGHT,
            n_pillar: Index::Constant(ii_system::paper::PILLAR_INDEX),
            n_substrate: Index::Constant(ii_system::paper::SUBSTRATE_INDEX),
            circular: false,
            widths: (0..64).map(|i| (period - 30e-9) * i as f64 / 63.0).collect(),
            wavelengths: ii_system::paper::WAVELENGTHS.to_vec(),
            harmonics: 197,
            factorization: Factorization::Li,
        }
    }

    /// The unit cell at `wavelength` (metres): light from the substrate through a pillar layer (air around the
    /// pillar of `width`, or air alone for `None`) into air, each index taken at that wavelength. A wavelength
    /// outside a material's data is refused with its range.
    pub fn cell(&self, width: Option<f64>, wavelength: f64) -> Result<Stack, Error> {
        let air = Complex64::new(1.0, 0.0);
        let (n_sub, _) = self.n_substrate.nk(wavelength)?;
        let layer = match width {
            None => Layer::uniform(self.height, air),
            Some(w) => {
                let (n, k) = self.n_pillar.nk(wavelength)?;
                let shape = if self.circular { Shape::Ellipse { dx: w, dy: w } } else { Shape::Rectangle { wx: w, wy: w } };
                Layer::patterned(self.height, air, shape, Complex64::new(n, k))
            }
        };
        Ok(Stack { period: (self.period, self.period), incident_index: n_sub, exit_index: 1.0, layers: vec![layer] })
    }
}

/// Solve every width at every wavelength: widths in parallel on the current rayon pool, one [`Solver`] with
/// sequential dense algebra shared by all solves ([`sweep_with`] with those choices).
pub fn sweep(spec: &LibrarySpec) -> Result<Vec<Curve>, Error> {
    sweep_with(spec, &Solver::new(), Parallelism::Rayon)
}

/// Solve every width at every wavelength with the caller's `solver` (its dense parallelism and its cache),
/// the widths of each wavelength run under `par`. The curves do not depend on `par` (each width is solved
/// alone; tested for 1 and 2 threads).
pub fn sweep_with(spec: &LibrarySpec, solver: &Solver, par: Parallelism) -> Result<Vec<Curve>, Error> {
    if spec.widths.is_empty() || spec.wavelengths.is_empty() {
        return Err(Error::invalid("library", "at least one width and one wavelength", ""));
    }
    if spec.widths.windows(2).any(|w| w[1] <= w[0]) {
        return Err(Error::invalid("library widths", "strictly increasing widths", ""));
    }
    spec.wavelengths
        .iter()
        .map(|&lambda| {
            let inc = Incidence::normal_x(lambda);
            let settings = Settings::new(spec.harmonics).with(spec.factorization);
            let empty = solver.solve(&spec.cell(None, lambda)?, &inc, &settings)?;
            let point = |&w: &f64| {
                let s = solver.solve(&spec.cell(Some(w), lambda)?, &inc, &settings)?;
                let t_rel = s.t00[0] / empty.t00[0];
                Ok(Point {
                    width: w,
                    t00: s.t00[0],
                    t_rel,
                    phase: t_rel.arg(),
                    t00_power: s.t00_power,
                    t_total: s.t_total,
                    r_total: s.r_total,
                })
            };
            let mut points: Vec<Point> = match par {
                Parallelism::Sequential => spec.widths.iter().map(point).collect::<Result<_, Error>>()?,
                Parallelism::Rayon => spec.widths.par_iter().map(point).collect::<Result<_, Error>>()?,
            };
            unwrap_along_width(&mut points);
            Ok(Curve { wavelength: lambda, points })
        })
        .collect()
}

/// The p-polarised plane wave from `spec`'s substrate whose zero order leaves into air with direction sines
/// `exit`: polar angle `asin(|exit| / n_substrate)` in the substrate (the tangential wavevector conserved),
/// azimuth `atan2(exit_y, exit_x)`, TM amplitude 1 (x at normal incidence).
pub fn oblique_incidence(spec: &LibrarySpec, wavelength: f64, exit: (f64, f64)) -> Result<Incidence, Error> {
    let s = (exit.0 * exit.0 + exit.1 * exit.1).sqrt();
    let (n_sub, _) = spec.n_substrate.nk(wavelength)?;
    if !(s.is_finite() && s < n_sub.min(1.0)) {
        return Err(Error::invalid(
            "exit direction",
            format!("direction sines below 1 (and below the substrate's {n_sub})"),
            format!("{s}"),
        ));
    }
    let phi = if s > 0.0 { exit.1.atan2(exit.0) } else { 0.0 };
    Ok(Incidence { wavelength, theta: (s / n_sub).asin(), phi, te: Complex64::new(0.0, 0.0), tm: Complex64::new(1.0, 0.0) })
}

/// Each of `widths` solved lit obliquely, relative to the empty cell at the same incidence: the plane wave
/// from the substrate whose transmitted zero order leaves into air with direction sines `exit` (its polar
/// angle in the substrate `asin(|exit| / n_substrate)`, the tangential wavevector conserved), p-polarised
/// (TM: in the plane of incidence, x at normal incidence for a field along x), the transmission taken along
/// that azimuth. What the local periodic approximation at normal incidence leaves out for a lens lit off axis
/// (`crate::analysis::lens::Settings::field`): compare with the normal-incidence curve. The solves cover the
/// whole space (the parity sectors need normal incidence), about 25x the cost of a normal-incidence width.
pub fn oblique_transmissions(
    spec: &LibrarySpec,
    widths: &[f64],
    wavelength: f64,
    exit: (f64, f64),
    solver: &Solver,
    par: Parallelism,
) -> Result<Vec<Complex64>, Error> {
    let inc = oblique_incidence(spec, wavelength, exit)?;
    let phi = inc.phi;
    let settings = Settings::new(spec.harmonics).with(spec.factorization);
    let along = |t: &[Complex64; 3]| t[0] * phi.cos() + t[1] * phi.sin();
    let empty = along(&solver.solve(&spec.cell(None, wavelength)?, &inc, &settings)?.t00);
    let one = |&w: &f64| -> Result<Complex64, Error> {
        let cell = if w > 0.0 { spec.cell(Some(w), wavelength)? } else { spec.cell(None, wavelength)? };
        Ok(along(&solver.solve(&cell, &inc, &settings)?.t00) / empty)
    };
    match par {
        Parallelism::Sequential => widths.iter().map(one).collect(),
        Parallelism::Rayon => widths.par_iter().map(one).collect(),
    }
}

/// The discrete set for `levels` target delays from one curve by `rule`, among its `eligible` widths (see the
/// module docs). Delays count from the curve's first (narrowest) width, eligible or not.
pub fn choose(curve: &Curve, levels: usize, eligible: Eligible, rule: Rule) -> Vec<Choice> {
    let p0 = curve.points.first().map_or(0.0, |p| p.phase);
    (0..levels)
        .filter_map(|k| {
            let target = std::f64::consts::TAU * k as f64 / levels as f64;
            let candidates =
                || curve.points.iter().filter(|p| eligible.admits(p.width, p.t00_power)).map(|p| (p, wrap(p.phase - p0 - target)));
            // |t| cos(phase error) is Re(t exp(-i target)), the first point's phase taken as zero.
            let along = |(p, e): &(&Point, f64)| p.t_rel.norm() * e.cos();
            let floor = match rule {
                Rule::NearestPhase => f64::NEG_INFINITY,
                Rule::InPhase => candidates().map(|c| along(&c)).fold(f64::NEG_INFINITY, f64::max) - IN_PHASE_TIE,
            };
            candidates().filter(|c| along(c) >= floor).min_by(|a, b| a.1.abs().total_cmp(&b.1.abs())).map(|(p, e)| Choice {
                target,
                width: p.width,
                error: e,
                t00_power: p.t00_power,
            })
        })
        .collect()
}

/// The pillar set a metalens is built from: the discrete set of `eligible` widths chosen at `design_wavelength`
/// by `rule` (see [`choose`]), with each chosen pillar's transmission relative to the empty cell at every
/// wavelength of `curves` (which must share the design curve's widths). Also returns the choices (targets and
/// errors).
pub fn pillar_set(
    curves: &[Curve],
    design_wavelength: f64,
    levels: usize,
    eligible: Eligible,
    rule: Rule,
) -> Result<(PillarSet, Vec<Choice>), Error> {
    let bad = |field: &str, expected: String| Error::invalid(field, expected, "");
    let design = curves
        .iter()
        .find(|c| (c.wavelength / design_wavelength - 1.0).abs() < 1e-9)
        .ok_or_else(|| bad("pillar library", format!("a curve at the design wavelength {:.1} nm", design_wavelength * 1e9)))?;
    let set = choose(design, levels, eligible, rule);
    // One width for every level is a flat plate, not a set (a single level is refused by the set's own check).
    if set.len() != levels || (levels > 1 && set.iter().all(|c| c.width == set[0].width)) {
        let wide =
            if eligible.min_width > 0.0 { format!(" and none or at least {:.1} nm wide", eligible.min_width * 1e9) } else { String::new() };
        return Err(bad(
            "pillar library",
            format!("two or more widths transmitting T00 >= {}{wide} at the design wavelength", eligible.min_power),
        ));
    }
    let mut transmissions = Vec::with_capacity(curves.len());
    for c in curves {
        let t = set
            .iter()
            .map(|ch| {
                c.points.iter().find(|p| (p.width - ch.width).abs() <= 1e-12 * ch.width.max(1e-9)).map(|p| p.t_rel).ok_or_else(|| {
                    bad(
                        "pillar library",
                        format!("the width {:.2} nm at {:.1} nm as at the design wavelength", ch.width * 1e9, c.wavelength * 1e9),
                    )
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        transmissions.push((c.wavelength, t));
    }
    let ps = PillarSet { widths: set.iter().map(|c| c.width).collect(), transmissions };
    ps.validate()?;
    Ok((ps, set))
}

/// Read a library made elsewhere (Lumerical, S4, grcwa, or `metaii library`'s own `library.csv`): a CSV with a
/// header naming at least a width column (`width_m` or `width_nm`), a wavelength column (`wavelength_m` or
/// `wavelength_nm`), `amplitude` (transmission amplitude relative to the bare substrate) and a phase column
/// (`phase_rad` or `phase_deg`: the delay against the bare substrate, positive = more delay, as this toolkit
/// reports it); optional `t00_power` (else `amplitude^2`, the power relative to the bare substrate, which the
/// pillar choice's minimum-power test then reads as absolute: about 4 % lenient on glass), `t_total` and
/// `r_total` (else NaN). A UTF-8 byte-order mark is skipped. Rows may come
/// in any order; each wavelength's widths are sorted and its phase unwrapped along them. `source` names the
/// file in errors.
pub fn import_csv(text: &str, source: &str) -> Result<Vec<Curve>, Error> {
    let bad = |expected: String| Error::invalid(source, expected, "");
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (_, header) = lines.next().ok_or_else(|| bad("a CSV header line".into()))?;
    let names: Vec<String> = header.split(',').map(|h| h.trim().to_ascii_lowercase()).collect();
    let col = |alts: &[(&str, f64)]| alts.iter().find_map(|&(n, scale)| names.iter().position(|h| h == n).map(|i| (i, scale)));
    let need = |alts: &[(&str, f64)], what: &str| col(alts).ok_or_else(|| bad(format!("a `{what}` column in the header")));
    let width = need(&[("width_m", 1.0), ("width_nm", 1e-9)], "width_m")?;
    let lambda = need(&[("wavelength_m", 1.0), ("wavelength_nm", 1e-9)], "wavelength_m")?;
    let amp = need(&[("amplitude", 1.0)], "amplitude")?;
    let phase = need(&[("phase_rad", 1.0), ("phase_deg", std::f64::consts::PI / 180.0)], "phase_rad")?;
    let (power, tt, rt) = (col(&[("t00_power", 1.0)]), col(&[("t_total", 1.0)]), col(&[("r_total", 1.0)]));
    let mut curves: Vec<Curve> = Vec::new();
    for (i, line) in lines {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let get = |(c, scale): (usize, f64), name: &str| -> Result<f64, Error> {
            let v: f64 =
                cells.get(c).and_then(|t| t.parse().ok()).ok_or_else(|| bad(format!("a number in column `{}` on line {}", name, i + 1)))?;
            if v.is_finite() { Ok(v * scale) } else { Err(bad(format!("a finite `{name}` on line {}, got {v}", i + 1))) }
        };
        let (w, l, a, ph) = (get(width, "width")?, get(lambda, "wavelength")?, get(amp, "amplitude")?, get(phase, "phase")?);
        if w < 0.0 || l <= 0.0 || a < 0.0 {
            return Err(bad(format!("width >= 0, wavelength > 0 and amplitude >= 0 on line {}", i + 1)));
        }
        let opt = |c: Option<(usize, f64)>, name: &str| c.map(|c| get(c, name)).transpose();
        let t_rel = Complex64::from_polar(a, ph);
        let point = Point {
            width: w,
            t00: t_rel,
            t_rel,
            phase: ph,
            t00_power: opt(power, "t00_power")?.unwrap_or(a * a),
            t_total: opt(tt, "t_total")?.unwrap_or(f64::NAN),
            r_total: opt(rt, "r_total")?.unwrap_or(f64::NAN),
        };
        match curves.iter_mut().find(|c| (c.wavelength / l - 1.0).abs() < 1e-9) {
            Some(c) => c.points.push(point),
            None => curves.push(Curve { wavelength: l, points: vec![point] }),
        }
    }
    if curves.is_empty() {
        return Err(bad("at least one data row".into()));
    }
    for c in &mut curves {
        c.points.sort_by(|a, b| a.width.total_cmp(&b.width));
        if c.points.windows(2).any(|w| w[1].width == w[0].width) {
            return Err(bad(format!("each width once per wavelength (a repeat at {:.1} nm)", c.wavelength * 1e9)));
        }
        unwrap_along_width(&mut c.points);
    }
    curves.sort_by(|a, b| a.wavelength.total_cmp(&b.wavelength));
    Ok(curves)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_is_into_minus_pi_pi() {
        for x in [-7.0, -3.2, -1.0, 0.0, 3.1, 3.2, 10.0] {
            let y = wrap(x);
            assert!(
                y > -std::f64::consts::PI && y <= std::f64::consts::PI && ((x - y) / std::f64::consts::TAU).fract().abs() < 1e-12,
                "{x} -> {y}"
            );
        }
    }

    /// The library's phase grows with the width from zero (the empty cell), is continuous once unwrapped,
    /// and every solve conserves energy.
    #[test]
    fn the_papers_library_is_monotone_and_lossless() {
        let spec = LibrarySpec {
            period: 416e-9,
            height: 500e-9,
            n_pillar: Index::Constant(1.9),
            n_substrate: Index::Constant(1.46),
            circular: false,
            widths: (0..=12).map(|i| i as f64 * 30e-9).collect(),
            wavelengths: vec![547e-9],
            harmonics: 25,
            factorization: Factorization::Li,
        };
        let c = &sweep(&spec).unwrap()[0];
        assert!(c.points[0].phase.abs() < 1e-12, "no pillar, no delay: {}", c.points[0].phase);
        for w in c.points.windows(2) {
            assert!(w[1].phase > w[0].phase - 0.2, "phase falls from {} to {} at {} m", w[0].phase, w[1].phase, w[1].width);
            assert!((w[1].r_total + w[1].t_total - 1.0).abs() < 1e-9);
        }
        let cov = c.phase_coverage();
        assert!(cov > 3.0 && cov < std::f64::consts::TAU, "coverage {cov}");
        let set = choose(c, 8, Eligible::power(0.3), Rule::NearestPhase);
        assert_eq!(set.len(), 8);
        assert!(set[0].width == 0.0 && set[0].error.abs() < 1e-12);
    }

    /// Materials: a dispersionless material file gives today's constant-index library bit for bit; a dispersive
    /// one gives, at each wavelength, the library of the constant index it has there (absorption included); a
    /// wavelength outside its data is refused with the range.
    #[test]
    fn materials_enter_the_library_at_each_wavelength() {
        use optics_materials::Material;
        use std::sync::Arc;
        let spec = LibrarySpec {
            widths: (0..=5).map(|i| i as f64 * 70e-9).collect(),
            wavelengths: vec![460e-9, 547e-9, 630e-9],
            harmonics: 21,
            ..LibrarySpec::paper()
        };
        let flat = |n: f64, k: f64| {
            let yaml = format!("DATA:\n  - type: tabulated nk\n    data: |\n        0.3 {n} {k}\n        1.0 {n} {k}\n");
            Index::Material(Arc::new(Material::from_yaml(&yaml, "flat").unwrap()))
        };
        let constant = sweep(&spec).unwrap();
        let as_material = sweep(&LibrarySpec { n_pillar: flat(1.9, 0.0), n_substrate: flat(1.46, 0.0), ..spec.clone() }).unwrap();
        assert_eq!(as_material, constant);

        let resin = Index::parse("imprint-resin", ".".as_ref()).unwrap();
        let silica = Index::parse("fused-silica", ".".as_ref()).unwrap();
        let dispersive = sweep(&LibrarySpec { n_pillar: resin.clone(), n_substrate: silica.clone(), ..spec.clone() }).unwrap();
        for (c, &l) in dispersive.iter().zip(&spec.wavelengths) {
            let (n, k) = resin.nk(l).unwrap();
            let at_l = LibrarySpec {
                n_pillar: Index::Constant(n),
                n_substrate: Index::Constant(silica.nk(l).unwrap().0),
                wavelengths: vec![l],
                ..spec.clone()
            };
            assert_eq!(k, 0.0);
            assert_eq!(c, &sweep(&at_l).unwrap()[0], "{l:e}");
        }
        // The resin's index falls with the wavelength, so the dispersive library's blue phases exceed the
        // constant one's and its red phases fall short.
        let last = |cs: &[Curve], i: usize| cs[i].points.last().unwrap().phase;
        assert!(last(&dispersive, 0) > last(&constant, 0) && last(&dispersive, 2) < last(&constant, 2));
        // Absorption lowers the power, and energy no longer balances: what is missing is absorbed.
        let lossy = sweep(&LibrarySpec { n_pillar: flat(1.9, 0.05), ..spec.clone() }).unwrap();
        for (a, b) in lossy[1].points.iter().zip(&constant[1].points).skip(1) {
            assert!(a.t_total + a.r_total < 1.0 - 1e-3 && a.t00_power < b.t00_power, "{} m", a.width);
        }
        let e = sweep(&LibrarySpec { n_pillar: resin, wavelengths: vec![1.2e-6], ..spec }).unwrap_err().to_string();
        assert!(e.contains("imprint-resin") && e.contains("0.38 to 1 um") && e.contains("1200.0 nm"), "{e}");
    }

    /// The sweep's curves are the same bits on one thread and on a two-thread pool.
    #[test]
    fn the_sweep_is_the_same_on_one_and_two_threads() {
        let spec = LibrarySpec {
            circular: true,
            widths: (0..=6).map(|i| i as f64 * 60e-9).collect(),
            wavelengths: vec![547e-9, 630e-9],
            harmonics: 21,
            ..LibrarySpec::paper()
        };
        let one = sweep_with(&spec, &Solver::new(), Parallelism::Sequential).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let two = pool.install(|| sweep_with(&spec, &Solver::new(), Parallelism::Rayon).unwrap());
        assert_eq!(one, two);
        assert_eq!(one, sweep(&spec).unwrap());
    }

    /// Oblique transmissions: at normal exit the sweep's own (the same solve through the incidence's plumbing);
    /// the field along y gives a field along x's values by the square's symmetry; small angles move them
    /// smoothly (1 deg: under 2e-2), larger ones more (a real change, reported by fig2); the transmitted wave
    /// leaves along the exit direction asked; an exit the substrate cannot send is refused.
    #[test]
    fn oblique_transmissions_start_from_the_normal_incidence_library() {
        let spec = LibrarySpec { widths: vec![0.0, 150e-9, 300e-9], wavelengths: vec![547e-9], harmonics: 49, ..LibrarySpec::paper() };
        let curve = &sweep(&spec).unwrap()[0];
        let solver = Solver::new();
        let at = |s: (f64, f64)| oblique_transmissions(&spec, &spec.widths, 547e-9, s, &solver, Parallelism::Rayon).unwrap();
        let normal = at((0.0, 0.0));
        for (p, t) in curve.points.iter().zip(&normal) {
            assert!((p.t_rel - t).norm() < 1e-10, "{} against {t}", p.t_rel);
        }
        let (x1, y1) = (at((1f64.to_radians().sin(), 0.0)), at((0.0, 1f64.to_radians().sin())));
        let x15 = at((15f64.to_radians().sin(), 0.0));
        for i in 0..3 {
            assert!((x1[i] - y1[i]).norm() < 1e-9, "{} against {}", x1[i], y1[i]);
            assert!((x1[i] - normal[i]).norm() < 2e-2, "1 deg, width {}: {}", spec.widths[i], (x1[i] - normal[i]).norm());
            eprintln!("width {:.0} nm: normal {:.4}, 1 deg {:.4}, 15 deg {:.4}", spec.widths[i] * 1e9, normal[i], x1[i], x15[i]);
        }
        // The wave leaves the empty cell along `exit`: a p-polarised plane wave in air of direction (sx, 0, cz)
        // has E_z / E_x = -sx / cz (a substrate angle of asin(sx) instead would leave at n_sub sx).
        let sx = 15f64.to_radians().sin();
        let inc = oblique_incidence(&spec, 547e-9, (sx, 0.0)).unwrap();
        let t = solver.solve(&spec.cell(None, 547e-9).unwrap(), &inc, &Settings::new(49)).unwrap().t00;
        let want = -sx / (1.0 - sx * sx).sqrt();
        assert!((t[2] / t[0] - want).norm() < 1e-9 && t[1].norm() < 1e-12, "{} against {want}", t[2] / t[0]);
        assert!(oblique_transmissions(&spec, &spec.widths, 547e-9, (1.0, 0.0), &solver, Parallelism::Rayon).is_err());
    }

    /// A library written as CSV (this toolkit's columns, in nm and degrees, rows shuffled) reads back as the
    /// same curves; the pillar set drawn from it matches the one drawn from the sweep.
    #[test]
    fn an_exported_library_imports_back() {
        let spec = LibrarySpec {
            period: 416e-9,
            height: 500e-9,
            n_pillar: Index::Constant(1.9),
            n_substrate: Index::Constant(1.46),
            circular: true,
            widths: (0..=10).map(|i| i as f64 * 38e-9).collect(),
            wavelengths: vec![460e-9, 547e-9],
            harmonics: 21,
            factorization: Factorization::Li,
        };
        let curves = sweep(&spec).unwrap();
        let mut rows: Vec<String> = curves
            .iter()
            .flat_map(|c| {
                c.points.iter().map(move |p| {
                    format!("{:.6},{:.3},{:.12},{:.12}", c.wavelength * 1e9, p.width * 1e9, p.t_rel.norm(), p.t_rel.arg().to_degrees())
                })
            })
            .collect();
        rows.reverse();
        let text = format!("# from elsewhere\nwavelength_nm, width_nm, amplitude, phase_deg\n{}\n", rows.join("\n"));
        let back = import_csv(&text, "lib.csv").unwrap();
        assert_eq!(back.len(), 2);
        for (a, b) in curves.iter().zip(&back) {
            assert!((a.wavelength - b.wavelength).abs() < 1e-15);
            for (p, q) in a.points.iter().zip(&b.points) {
                assert!((p.width - q.width).abs() < 1e-12 && (p.t_rel - q.t_rel).norm() < 1e-9, "{p:?} vs {q:?}");
                assert!((p.phase - q.phase).abs() < 1e-9, "unwrapped phase {} vs {}", p.phase, q.phase);
            }
        }
        let (a, _) = pillar_set(&curves, 547e-9, 4, Eligible::power(0.3), Rule::NearestPhase).unwrap();
        let (b, _) = pillar_set(&back, 547e-9, 4, Eligible::power(0.3), Rule::NearestPhase).unwrap();
        assert_eq!(a.widths.len(), 4);
        for (wa, wb) in a.widths.iter().zip(&b.widths) {
            assert!((wa - wb).abs() < 1e-12);
        }
        // Bad files: named, with the line or column.
        for (bad, want) in [
            ("width_m,amplitude,phase_rad\n1e-7,1,0\n", "wavelength_m"),
            ("width_m,wavelength_m,amplitude,phase_rad\n1e-7,5.47e-7,abc,0\n", "line 2"),
            ("width_m,wavelength_m,amplitude,phase_rad\n1e-7,5.47e-7,1,NaN\n", "finite"),
            ("width_m,wavelength_m,amplitude,phase_rad\n", "data row"),
            ("width_m,wavelength_m,amplitude,phase_rad\n1e-7,5.47e-7,1,0\n1e-7,5.47e-7,1,0\n", "once"),
        ] {
            let e = import_csv(bad, "lib.csv").unwrap_err().to_string();
            assert!(e.starts_with("lib.csv: expected") && e.contains(want), "{e}");
        }
        assert!(
            pillar_set(&back, 630e-9, 4, Eligible::power(0.3), Rule::NearestPhase).unwrap_err().to_string().contains("design wavelength")
        );
    }

    /// A made-up curve: `(amplitude, phase)` per width, the first width's phase `p0` (delays count from it).
    fn curve_of(points: &[(f64, f64)]) -> Curve {
        let points = points
            .iter()
            .enumerate()
            .map(|(i, &(a, phase))| Point {
                width: i as f64 * 10e-9,
                t00: Complex64::from_polar(a, phase),
                t_rel: Complex64::from_polar(a, phase),
                phase,
                t00_power: a * a,
                t_total: a * a,
                r_total: 1.0 - a * a,
            })
            .collect();
        Curve { wavelength: 547e-9, points }
    }

    /// The in-phase rule against a brute-force search of `Re(t exp(-i (target + p0)))` over the eligible widths,
    /// in complex arithmetic (to the tie); it is the nearest phase for lossless pillars, it passes over a dim
    /// pillar for a bright one a little farther in phase, where the nearest phase does not, and a tie goes to
    /// the nearer phase.
    #[test]
    fn the_in_phase_rule_maximises_the_in_phase_transmission() {
        let tau = std::f64::consts::TAU;
        // 40 widths with phases 0.3 + 0.17 i (beyond 2 pi) and amplitudes 0.35-1.
        let pts: Vec<(f64, f64)> = (0..40).map(|i| (0.675 + 0.325 * (0.9 * i as f64).cos(), 0.3 + 0.17 * i as f64)).collect();
        let c = curve_of(&pts);
        for levels in [2, 5, 8, 16] {
            let set = choose(&c, levels, Eligible::power(0.2), Rule::InPhase);
            assert_eq!(set.len(), levels);
            for ch in &set {
                let along = |p: &Point| (p.t_rel * Complex64::from_polar(1.0, -(ch.target + c.points[0].phase))).re;
                let best = c.points.iter().filter(|p| p.t00_power >= 0.2).map(along).fold(f64::NEG_INFINITY, f64::max);
                let chosen = c.points.iter().find(|p| p.width == ch.width).unwrap();
                assert!(
                    along(chosen) >= best - IN_PHASE_TIE && chosen.t00_power >= 0.2,
                    "target {}: {} < {best}",
                    ch.target,
                    along(chosen)
                );
            }
        }
        // Lossless: the same widths as the nearest phase.
        let lossless = curve_of(&pts.iter().map(|&(_, p)| (1.0, p)).collect::<Vec<_>>());
        assert_eq!(
            choose(&lossless, 8, Eligible::power(0.3), Rule::InPhase),
            choose(&lossless, 8, Eligible::power(0.3), Rule::NearestPhase)
        );
        // Target pi: a pillar 0.05 rad off at amplitude 0.6 against one 0.3 rad off at 0.95.
        let c = curve_of(&[(1.0, 0.0), (0.6, 0.5 * tau - 0.05), (0.95, 0.5 * tau + 0.3)]);
        let width = |rule| choose(&c, 2, Eligible::power(0.3), rule)[1].width;
        assert_eq!((width(Rule::NearestPhase), width(Rule::InPhase)), (10e-9, 20e-9));
        // The empty cell against a thin pillar 5e-4 brighter and 0.01 rad off.
        let c = curve_of(&[(1.0, 0.0), (1.0005 / 0.01f64.cos(), 0.01), (0.5, 3.0)]);
        assert_eq!(choose(&c, 2, Eligible::power(0.2), Rule::InPhase)[0].width, 0.0);
    }

    /// Through the lens model, not the rule's own formula: a lens built by `LensDesign::field` from the in-phase
    /// set of a lossy library focuses more light on axis (a Rayleigh-Sommerfeld sum at the focus) than one from
    /// the nearest-phase set of the same library.
    #[test]
    fn the_in_phase_set_focuses_more_light_on_axis() {
        use crate::design::{LensDesign, PhaseModel};
        use crate::propagation::RayleighSommerfeld;
        // Delay 0.15 rad per width, the amplitude dipping to 0.6 every five widths or so, as the RCWA's
        // resonances do.
        let c = curve_of(&(0..48).map(|i| (0.8 + 0.2 * (1.3 * i as f64).cos(), 0.15 * i as f64)).collect::<Vec<_>>());
        let d = LensDesign { width: 40e-6, focal_length: 60e-6, ..LensDesign::paper() };
        let peak = |rule| {
            let (set, _) = pillar_set(std::slice::from_ref(&c), 547e-9, 8, Eligible::power(0.3), rule).unwrap();
            let lens = LensDesign { model: PhaseModel::Pillars(std::sync::Arc::new(set)), ..d.clone() };
            let f = lens.field(547e-9, 128, 0.35e-6, None).unwrap();
            RayleighSommerfeld.on_axis(&f, &[d.focal_length], Parallelism::Sequential).unwrap()[0].norm_sqr()
        };
        let (nearest, in_phase) = (peak(Rule::NearestPhase), peak(Rule::InPhase));
        assert!(in_phase > 1.02 * nearest, "in-phase {in_phase} against nearest phase {nearest}");
    }

    /// A smallest feature keeps every chosen width at zero or at least that wide, under both rules; a level
    /// that only narrower widths reach moves to a wider one; a floor nothing passes is refused by name.
    #[test]
    fn a_smallest_feature_excludes_the_narrow_pillars() {
        // Delay 0.4 rad per 10 nm: 8 levels of pi/4 pick 20 nm for pi/4 without a floor.
        let c = curve_of(&(0..20).map(|i| (1.0, 0.4 * i as f64)).collect::<Vec<_>>());
        for rule in [Rule::NearestPhase, Rule::InPhase] {
            let free = choose(&c, 8, Eligible::power(0.3), rule);
            assert!(free.iter().any(|ch| ch.width > 0.0 && ch.width < 45e-9), "{free:?}");
            let floor = Eligible { min_power: 0.3, min_width: 45e-9 };
            let set = choose(&c, 8, floor, rule);
            assert_eq!(set.len(), 8);
            assert!(set.iter().all(|ch| ch.width == 0.0 || ch.width >= 45e-9), "{set:?}");
            assert_eq!(set[0].width, 0.0);
        }
        let e = pillar_set(&[c], 547e-9, 8, Eligible { min_power: 0.3, min_width: 1e-6 }, Rule::NearestPhase).unwrap_err().to_string();
        assert!(e.contains("none or at least 1000.0 nm wide"), "{e}");
    }
}
