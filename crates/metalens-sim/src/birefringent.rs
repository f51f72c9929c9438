//! Rectangular pillars as birefringent phase plates: the library of `(wx, wy)` at both linear polarisations,
//! the rule that picks a pillar for a target phase pair `(phi_x, phi_y)`, and the coverage of that plane.
//!
//! A centred rectangle on a square lattice keeps both mirror symmetries, so at normal incidence its zero order
//! has no cross-polarisation: the cell acts as the Jones matrix `diag(tx, ty)` (Arbabi, Horie, Bagheri and
//! Faraon, "Dielectric metasurfaces for complete control of phase and polarization with subwavelength spatial
//! resolution and high transmission", Nat. Nanotech. 10, 937, 2015). Turning the cell by 90 degrees maps
//! x-polarised light through `(wx, wy)` onto y-polarised light through `(wy, wx)`, so
//! `ty(wx, wy) = tx(wy, wx)`: one x-polarised solve per pair gives both (tested against the y-polarised
//! solve). Each solve is the normal-incidence parity sector, in real arithmetic when the pillar is lossless
//! ([`crate::rcwa`]; a zero width is the empty layer, solved analytically).
//!
//! **The selection rule.** For a target `(phi_x, phi_y)` the pillar minimising
//! `|tx - exp(i phi_x)|^2 + |ty - exp(i phi_y)|^2` among the [`Eligible`] ones, in both polarisations
//! (Arbabi et al.'s rule): the complex distance to a lossless element of the target phases, so
//! a pillar of smaller phase error and of higher transmission are both preferred, and neither is traded away
//! without the other. Transmissions are relative to the empty cell, so phases are delays against it.
//!
//! ```
//! use metalens_sim::birefringent::{sweep, choose};
//! use metalens_sim::library::{Eligible, LibrarySpec};
//! use metalens_sim::rcwa::Solver;
//! use optics_core::fft::Parallelism;
//! let spec = LibrarySpec { widths: vec![0.0, 150e-9, 300e-9], harmonics: 21, ..LibrarySpec::paper() };
//! let lib = sweep(&spec, 547e-9, &Solver::new(), Parallelism::Sequential).unwrap();
//! assert_eq!(lib.cells.len(), 9);
//! let c = choose(&lib, (0.0, 0.0), Eligible::power(0.3)).unwrap();
//! assert!(c.distance >= 0.0);
//! ```

use crate::Error;
pub use crate::library::Eligible;
use crate::library::{LibrarySpec, wrap};
use crate::rcwa::{Incidence, Settings, Shape, Solver};
use num_complex::Complex64;
use optics_core::fft::Parallelism;
use rayon::prelude::*;
use std::f64::consts::TAU;

/// One rectangle of the library.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    /// Width along x, metres.
    pub wx: f64,
    /// Width along y, metres.
    pub wy: f64,
    /// Zero-order transmission of x-polarised light relative to the empty cell (amplitude and phase).
    pub tx: Complex64,
    /// The same for y-polarised light.
    pub ty: Complex64,
    /// Zero-order transmitted power, x-polarised (absolute).
    pub tx_power: f64,
    /// The same, y-polarised.
    pub ty_power: f64,
}

impl Cell {
    /// The narrower side, metres (0: no pillar).
    pub fn narrower_side(&self) -> f64 {
        self.wx.min(self.wy)
    }

    /// Whether `e` admits this rectangle: its narrower side, and its power in both polarisations.
    pub fn is_eligible(&self, e: Eligible) -> bool {
        let w = self.narrower_side();
        e.admits(w, self.tx_power) && e.admits(w, self.ty_power)
    }

    /// Delays against the empty cell, `(phi_x, phi_y)` in `[0, 2 pi)`.
    pub fn phases(&self) -> (f64, f64) {
        (self.tx.arg().rem_euclid(TAU), self.ty.arg().rem_euclid(TAU))
    }
}

/// The library at one wavelength: every `(wx, wy)` of `widths` squared, row-major in `wy` (`cells[iy * n + ix]`).
#[derive(Clone, Debug, PartialEq)]
pub struct Library {
    /// Wavelength, metres.
    pub wavelength: f64,
    /// The widths along each axis, metres.
    pub widths: Vec<f64>,
    /// The cells.
    pub cells: Vec<Cell>,
}

/// Solve every rectangle `(wx, wy)` of `spec.widths` squared at `wavelength` (the cell of
/// [`LibrarySpec::cell`] with its pillar made rectangular; `spec.circular` is refused), the pairs under `par`.
pub fn sweep(spec: &LibrarySpec, wavelength: f64, solver: &Solver, par: Parallelism) -> Result<Library, Error> {
    if spec.circular {
        return Err(Error::invalid("birefringent library", "rectangular pillars (the spec asks for circles)", ""));
    }
    if spec.widths.is_empty() || spec.widths.windows(2).any(|w| w[1] <= w[0]) {
        return Err(Error::invalid("birefringent library widths", "at least one width, strictly increasing", ""));
    }
    let inc = Incidence::normal_x(wavelength);
    let settings = Settings::new(spec.harmonics).with(spec.factorization);
    let empty = solver.solve(&spec.cell(None, wavelength)?, &inc, &settings)?;
    let template = spec.cell(Some(spec.widths[0]), wavelength)?;
    let solve = |&(wx, wy): &(f64, f64)| -> Result<(Complex64, f64), Error> {
        let mut stack = template.clone();
        if let Some((_, index)) = stack.layers[0].pillar {
            stack.layers[0].pillar = Some((Shape::Rectangle { wx, wy }, index));
        }
        let s = solver.solve(&stack, &inc, &settings)?;
        Ok((s.t00[0] / empty.t00[0], s.t00_power))
    };
    let n = spec.widths.len();
    let pairs: Vec<(f64, f64)> = (0..n * n).map(|k| (spec.widths[k % n], spec.widths[k / n])).collect();
    let x: Vec<(Complex64, f64)> = match par {
        Parallelism::Sequential => pairs.iter().map(solve).collect::<Result<_, _>>()?,
        Parallelism::Rayon => pairs.par_iter().map(solve).collect::<Result<_, _>>()?,
    };
    // y-polarised light through (wx, wy) is x-polarised light through (wy, wx): the transposed entry.
    let cells = (0..n * n)
        .map(|k| {
            let (ix, iy) = (k % n, k / n);
            let (tx, tx_power) = x[k];
            let (ty, ty_power) = x[ix * n + iy];
            Cell { wx: pairs[k].0, wy: pairs[k].1, tx, ty, tx_power, ty_power }
        })
        .collect();
    Ok(Library { wavelength, widths: spec.widths.clone(), cells })
}

/// The pillar chosen for one target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Choice {
    /// The target `(phi_x, phi_y)`, radians.
    pub target: (f64, f64),
    /// The chosen cell.
    pub cell: Cell,
    /// Its phases minus the target, each wrapped to `(-pi, pi]`.
    pub error: (f64, f64),
    /// `|tx - exp(i phi_x)|^2 + |ty - exp(i phi_y)|^2`.
    pub distance: f64,
}

/// The pillar for `target` by the module's rule, among the `eligible` cells: transmitting at least its power
/// in both polarisations, their narrower side none or at least its width; `None` when no cell is.
pub fn choose(lib: &Library, target: (f64, f64), eligible: Eligible) -> Option<Choice> {
    let (ex, ey) = (Complex64::from_polar(1.0, target.0), Complex64::from_polar(1.0, target.1));
    lib.cells
        .iter()
        .filter(|c| c.is_eligible(eligible))
        .map(|c| (c, (c.tx - ex).norm_sqr() + (c.ty - ey).norm_sqr()))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(c, distance)| {
            let (px, py) = c.phases();
            Choice { target, cell: *c, error: (wrap(px - target.0), wrap(py - target.1)), distance }
        })
}

/// How well the library covers the `(phi_x, phi_y)` plane: the choice for each of `k x k` targets at the
/// centres of equal cells of `[0, 2 pi)^2`.
#[derive(Clone, Debug, PartialEq)]
pub struct Coverage {
    /// Targets per axis.
    pub k: usize,
    /// The choices, row-major in `phi_y` (`choices[iy * k + ix]`); `None` where no cell transmits enough.
    pub choices: Vec<Option<Choice>>,
}

impl Coverage {
    /// The fraction of targets realised with both phase errors within `tolerance` radians.
    pub fn fraction_within(&self, tolerance: f64) -> f64 {
        let ok = self.choices.iter().flatten().filter(|c| c.error.0.abs() <= tolerance && c.error.1.abs() <= tolerance).count();
        ok as f64 / self.choices.len().max(1) as f64
    }
}

/// The coverage of `k x k` targets (see [`Coverage`]).
pub fn coverage(lib: &Library, k: usize, eligible: Eligible) -> Coverage {
    let centre = |i: usize| TAU * (i as f64 + 0.5) / k as f64;
    Coverage { k, choices: (0..k * k).map(|t| choose(lib, (centre(t % k), centre(t / k)), eligible)).collect() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rcwa::solve;

    fn spec(widths: Vec<f64>) -> LibrarySpec {
        LibrarySpec { widths, harmonics: 49, ..LibrarySpec::paper() }
    }

    /// `ty(wx, wy) = tx(wy, wx)`: the transposed x-polarised solve equals a y-polarised solve of the same
    /// rectangle, and a square pillar is isotropic.
    #[test]
    fn y_polarisation_is_the_turned_cell() {
        let sp = spec(vec![80e-9, 200e-9, 330e-9]);
        let lib = sweep(&sp, 547e-9, &Solver::new(), Parallelism::Sequential).unwrap();
        let y = Incidence { te: Complex64::new(1.0, 0.0), tm: Complex64::new(0.0, 0.0), ..Incidence::normal_x(547e-9) };
        let settings = Settings::new(49);
        let empty = solve(&sp.cell(None, 547e-9).unwrap(), &y, &settings).unwrap();
        for c in &lib.cells {
            let mut stack = sp.cell(Some(c.wx), 547e-9).unwrap();
            stack.layers[0].pillar = Some((Shape::Rectangle { wx: c.wx, wy: c.wy }, stack.layers[0].pillar.unwrap().1));
            let s = solve(&stack, &y, &settings).unwrap();
            let ty = s.t00[1] / empty.t00[1];
            assert!((ty - c.ty).norm() < 1e-12, "({:e}, {:e}): {ty} against {}", c.wx, c.wy, c.ty);
            assert!((s.t00_power - c.ty_power).abs() < 1e-12);
        }
        // A rectangle is birefringent.
        let r = lib.cells.iter().find(|c| c.wx == 80e-9 && c.wy == 330e-9).unwrap();
        assert!(wrap(r.phases().0 - r.phases().1).abs() > 0.3, "{:?}", r.phases());
    }

    /// The rule picks the cell of least complex distance among those that transmit enough, its errors are
    /// its phases minus the target, and a target on a library cell's own phases is met by that cell or a
    /// closer one; nothing transmitting enough gives `None`.
    #[test]
    fn the_rule_minimises_the_distance() {
        let lib = sweep(&spec((0..8).map(|i| 40e-9 * i as f64).collect()), 547e-9, &Solver::new(), Parallelism::Rayon).unwrap();
        let target = (1.0, 2.5);
        let c = choose(&lib, target, Eligible::power(0.3)).unwrap();
        let d = |x: &Cell| (x.tx - Complex64::from_polar(1.0, 1.0)).norm_sqr() + (x.ty - Complex64::from_polar(1.0, 2.5)).norm_sqr();
        for x in lib.cells.iter().filter(|x| x.tx_power >= 0.3 && x.ty_power >= 0.3) {
            assert!(c.distance <= d(x));
        }
        let (px, py) = c.cell.phases();
        assert_eq!(c.error, (wrap(px - target.0), wrap(py - target.1)));
        // A stricter power floor is honoured.
        let strict = choose(&lib, target, Eligible::power(0.8)).unwrap();
        assert!(strict.cell.tx_power >= 0.8 && strict.cell.ty_power >= 0.8);
        assert!(choose(&lib, target, Eligible::power(1.1)).is_none(), "no cell transmits more than all the light");
        // A smallest feature: every choice's narrower side is none or at least 100 nm, and without the floor
        // some are narrower.
        let narrow = |e: Eligible| {
            coverage(&lib, 6, e)
                .choices
                .iter()
                .flatten()
                .map(|c| c.cell.wx.min(c.cell.wy))
                .filter(|&w| w > 0.0)
                .fold(f64::INFINITY, f64::min)
        };
        assert!(narrow(Eligible::power(0.3)) < 100e-9);
        assert!(narrow(Eligible { min_power: 0.3, min_width: 100e-9 }) >= 100e-9);
        // The coverage grid is the rule at the cells' centres of [0, 2 pi)^2, row-major in phi_y.
        let cov = coverage(&lib, 4, Eligible::power(0.3));
        assert_eq!(cov.choices.len(), 16);
        let centre = |i: usize| TAU * (i as f64 + 0.5) / 4.0;
        assert_eq!(cov.choices[6], choose(&lib, (centre(2), centre(1)), Eligible::power(0.3)));
        // The target at the origin's cell is realised (a near-empty cell has both delays near zero), and
        // one of opposite delays is not: these pillars cannot make phi_x - phi_y = pi.
        let origin = cov.choices[0].unwrap();
        assert!(origin.error.0.abs() < 0.8 && origin.error.1.abs() < 0.8, "{origin:?}");
        let opposite = choose(&lib, (0.0, std::f64::consts::PI), Eligible::power(0.3)).unwrap();
        assert!(opposite.error.0.abs().max(opposite.error.1.abs()) > 0.5, "{opposite:?}");
    }

    /// Circles and unordered widths are refused by name.
    #[test]
    fn bad_specs_are_refused() {
        let e = sweep(&LibrarySpec { circular: true, ..spec(vec![0.0]) }, 547e-9, &Solver::new(), Parallelism::Sequential).unwrap_err();
        assert!(e.to_string().starts_with("birefringent library"), "{e}");
        let e = sweep(&spec(vec![100e-9, 50e-9]), 547e-9, &Solver::new(), Parallelism::Sequential).unwrap_err();
        assert!(e.to_string().starts_with("birefringent library widths"), "{e}");
    }
}
