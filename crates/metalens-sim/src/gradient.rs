//! Adjoint gradients of focal-plane objectives, and the gradient ascent that uses them.
//!
//! A lens transmits `x_j = a_j exp(i phi_j)` at sample `j` (one sample per lattice cell when sampled at the
//! lattice). The focal-plane field is `y = A x`, with `A` the linear [`ShiftedAngularSpectrum`] to distance
//! `z`. A [`FocalObjective`] is the weighted focal-plane power `J = sum_k w_k |y_k|^2 dA`, with `dA` the
//! sample area: the power through an iris for a 0/1 mask, the intensity at one point for a single weight.
//! With `b = A^H (w y)`, one backward propagation of the weighted focal field,
//!
//! - `dJ = 2 Re sum_j conj(b_j) dx_j dA` for any small change `dx` of the transmission, and
//! - `dJ / dphi_j = -2 Im(x_j conj(b_j)) dA` for the phase of each sample
//!
//! (the adjoint method in Wirtinger form: Lalau-Keraly et al., "Adjoint shape optimization applied to
//! electromagnetic design", Opt. Express 21, 21693 (2013); for scalar propagation, Fienup, "Phase-retrieval
//! algorithms for a complicated optical system", Appl. Opt. 32, 1737 (1993)). The value and every sample's
//! derivative cost one forward and one backward propagation: four FFTs of the padded grid.
//! [`finite_difference`] is the slow, obviously-correct reference the gradient is tested against.
//!
//! ```
//! use metalens_sim::gradient::FocalObjective;
//! use metalens_sim::propagation::{Plans, ShiftedAngularSpectrum};
//! use num_complex::Complex64;
//! use optics_core::{Field, Grid, fft::Parallelism};
//!
//! let grid = Grid::square(64, 0.5e-6).unwrap();
//! let lens = Field::from_fn(grid, 0.5e-6, |x, y| if x.abs() < 12e-6 && y.abs() < 12e-6 { Complex64::new(1.0, 0.0) } else { Complex64::new(0.0, 0.0) }).unwrap();
//! let objective = FocalObjective::point(ShiftedAngularSpectrum::new(2, (0.0, 0.0), (0.0, 0.0)), 40e-6, grid, (32, 32)).unwrap();
//! let plans = Plans::new(Parallelism::Rayon);
//! let (j, grad) = objective.phase_gradient(&lens, &plans).unwrap();
//! assert!(j > 0.0 && grad.dim() == (64, 64));
//! ```

use crate::Error;
use crate::propagation::{Plans, ShiftedAngularSpectrum};
use ndarray::Array2;
use num_complex::Complex64;
use optics_core::{Field, Grid};

/// A weighted focal-plane power `J = sum_k w_k |(A x)_k|^2 dA` (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct FocalObjective {
    /// The propagation `A` from the lens to the focal window.
    pub propagator: ShiftedAngularSpectrum,
    /// Distance to the focal plane, metres.
    pub z: f64,
    /// The grid of the lens and of the focal window (the propagation keeps it).
    pub grid: Grid,
    /// Weight of each focal-window sample (`grid`'s shape; row `r`, column `c`), dimensionless.
    pub weights: Array2<f64>,
}

impl FocalObjective {
    /// The intensity at sample `(row, col)` of the focal window on `grid`, times the sample area (a sample
    /// outside the grid is refused).
    pub fn point(propagator: ShiftedAngularSpectrum, z: f64, grid: Grid, (row, col): (usize, usize)) -> Result<Self, Error> {
        let mut weights = Array2::zeros(grid.shape());
        let w = weights
            .get_mut((row, col))
            .ok_or_else(|| Error::invalid("point", format!("a sample of the {:?} window", grid.shape()), format!("({row}, {col})")))?;
        *w = 1.0;
        Ok(FocalObjective { propagator, z, grid, weights })
    }

    /// The power through a circular iris of `radius` (metres) centred at `centre` of the focal window on `grid`
    /// (window coordinates, metres).
    pub fn iris(propagator: ShiftedAngularSpectrum, z: f64, grid: Grid, centre: (f64, f64), radius: f64) -> Self {
        let (ny, nx) = grid.shape();
        let weights = Array2::from_shape_fn((ny, nx), |(r, c)| {
            let (x, y) = (grid.x(c) - centre.0, grid.y(r) - centre.1);
            if x * x + y * y <= radius * radius { 1.0 } else { 0.0 }
        });
        FocalObjective { propagator, z, grid, weights }
    }

    fn check(&self, field: &Field) -> Result<(), Error> {
        if field.grid != self.grid {
            let g = |g: &Grid| format!("{} x {} at {:e} x {:e} m", g.nx, g.ny, g.dx, g.dy);
            return Err(Error::invalid("field", format!("the objective's grid, {}", g(&self.grid)), g(&field.grid)));
        }
        if self.weights.dim() != self.grid.shape() {
            return Err(Error::invalid(
                "weights",
                format!("one weight per focal-window sample, {:?}", field.grid.shape()),
                format!("{:?}", self.weights.dim()),
            ));
        }
        if self.weights.iter().any(|w| !w.is_finite()) {
            return Err(Error::invalid("weights", "finite weights", ""));
        }
        Ok(())
    }

    /// The focal-window field `A x`.
    pub fn focal_field(&self, field: &Field, plans: &Plans) -> Result<Field, Error> {
        self.check(field)?;
        self.propagator.propagate(field, self.z, plans)
    }

    /// `J` for the lens transmission `field`: one forward propagation.
    pub fn value(&self, field: &Field, plans: &Plans) -> Result<f64, Error> {
        Ok(self.value_of(&self.focal_field(field, plans)?))
    }

    /// `J` of a focal-window field `y = A x` already computed by [`FocalObjective::focal_field`].
    pub fn value_of(&self, y: &Field) -> f64 {
        weighted_power(y, &self.weights)
    }

    /// `J` and the adjoint field `b = A^H (w y)`, so that `dJ = 2 Re sum conj(b_j) dx_j dA` (what a discrete
    /// choice of transmission per sample needs): one forward and one backward propagation.
    pub fn adjoint_field(&self, field: &Field, plans: &Plans) -> Result<(f64, Field), Error> {
        let y = self.focal_field(field, plans)?;
        Ok((self.value_of(&y), self.adjoint_of(y, plans)?))
    }

    /// The adjoint field `b = A^H (w y)` of a focal-window field `y` already computed by
    /// [`FocalObjective::focal_field`]: the backward propagation alone.
    pub fn adjoint_of(&self, mut y: Field, plans: &Plans) -> Result<Field, Error> {
        if y.data.dim() != self.weights.dim() {
            return Err(Error::invalid(
                "focal field",
                format!("the objective's window, {:?}", self.weights.dim()),
                format!("{:?}", y.data.dim()),
            ));
        }
        y.data.zip_mut_with(&self.weights, |v, &w| *v *= w);
        self.propagator.adjoint(&y, self.z, plans)
    }

    /// `J` and `dJ / dphi_j = -2 Im(x_j conj(b_j)) dA` for every sample's phase (zero where the lens is opaque).
    pub fn phase_gradient(&self, field: &Field, plans: &Plans) -> Result<(f64, Array2<f64>), Error> {
        let (j, b) = self.adjoint_field(field, plans)?;
        let da = field.grid.dx * field.grid.dy;
        let mut grad = Array2::zeros(field.data.dim());
        ndarray::Zip::from(&mut grad).and(&field.data).and(&b.data).for_each(|g, x, b| *g = -2.0 * (x * b.conj()).im * da);
        Ok((j, grad))
    }
}

/// `sum_k w_k |y_k|^2 dA`.
fn weighted_power(y: &Field, w: &Array2<f64>) -> f64 {
    let da = y.grid.dx * y.grid.dy;
    y.data.iter().zip(w.iter()).filter(|(_, w)| **w != 0.0).map(|(v, w)| w * v.norm_sqr()).sum::<f64>() * da
}

/// The reference for [`FocalObjective::phase_gradient`]: the central difference `(J(phi + h) - J(phi - h)) / 2h`
/// of the phase of sample `(row, col)` alone, by two forward propagations.
pub fn finite_difference(
    objective: &FocalObjective,
    field: &Field,
    (row, col): (usize, usize),
    h: f64,
    plans: &Plans,
) -> Result<f64, Error> {
    let mut shifted = field.clone();
    let x = field.data[[row, col]];
    shifted.data[[row, col]] = x * Complex64::from_polar(1.0, h);
    let up = objective.value(&shifted, plans)?;
    shifted.data[[row, col]] = x * Complex64::from_polar(1.0, -h);
    let down = objective.value(&shifted, plans)?;
    Ok((up - down) / (2.0 * h))
}

/// How an [`ascend`] run is driven.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AscentSettings {
    /// Largest number of accepted steps.
    pub iterations: usize,
    /// The first step's largest phase change, radians (along the gradient, before any curvature is known).
    pub step: f64,
    /// Stop when three accepted steps in a row each raise the objective by less than this fraction of its value.
    pub tolerance: f64,
    /// Stop when the line search has shrunk the largest phase change below this many radians without finding
    /// an increase (along the quasi-Newton direction and then along the gradient).
    pub min_step: f64,
    /// Curvature pairs kept by the L-BFGS memory.
    pub memory: usize,
}

impl Default for AscentSettings {
    fn default() -> Self {
        AscentSettings { iterations: 60, step: 0.5, tolerance: 1e-5, min_step: 1e-4, memory: 8 }
    }
}

/// One accepted step of an ascent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AscentStep {
    /// Objective after the step.
    pub value: f64,
    /// The step's largest phase change, radians.
    pub step_rad: f64,
    /// Objective evaluations (value and gradient) so far.
    pub evaluations: usize,
}

/// The result of [`ascend`].
#[derive(Clone, Debug, PartialEq)]
pub struct Ascent {
    /// The phases reached.
    pub phase: Array2<f64>,
    /// The objective at the start.
    pub initial: f64,
    /// Every accepted step, in order: the values increase strictly.
    pub history: Vec<AscentStep>,
    /// Why it stopped, one line.
    pub stopped: String,
    /// Evaluations of `f` (value and gradient), the rejected line-search trials included.
    pub evaluations: usize,
}

fn dot(a: &Array2<f64>, b: &Array2<f64>) -> f64 {
    a.iter().zip(b.iter()).map(|(x, y)| x * y).sum()
}

fn max_abs(a: &Array2<f64>) -> f64 {
    a.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
}

/// Maximise `f` (returning a value and its gradient with respect to every phase) from `phase` by L-BFGS
/// (Nocedal, "Updating quasi-Newton matrices with limited storage", Math. Comp. 35, 773 (1980); the two-loop
/// recursion of Nocedal & Wright, *Numerical Optimization*, 2nd ed., Alg. 7.4) with a backtracking line search
/// on the Armijo condition (sufficient increase `c1 = 1e-4`). The first direction is the gradient, scaled so
/// that the largest phase moves by `step`; no later step moves a phase by more than twice the last accepted
/// step did, nor by more than pi. A step that fails the condition is halved, up to 12 times or down to
/// `min_step`; when the quasi-Newton direction fails, the memory is dropped and the gradient tried once more. Only steps that raise the value are accepted, so the history increases strictly.
/// The run stops at `iterations` steps, after three relative gains in a row below `tolerance`, or when no step
/// above `min_step` raises the value, and says which.
pub fn ascend(
    mut f: impl FnMut(&Array2<f64>) -> Result<(f64, Array2<f64>), Error>,
    phase: Array2<f64>,
    s: &AscentSettings,
) -> Result<Ascent, Error> {
    if !(s.step.is_finite() && s.step > 0.0 && s.min_step > 0.0 && s.min_step < s.step && s.tolerance >= 0.0) {
        return Err(Error::invalid("ascent settings", "0 < min_step < step and a tolerance >= 0", format!("{s:?}")));
    }
    const C1: f64 = 1e-4;
    // Halvings tried along one direction before it is given up.
    const TRIALS: usize = 12;
    let (mut value, mut grad) = f(&phase)?;
    let initial = value;
    let mut phase = phase;
    let (mut evaluations, mut small) = (1, 0);
    // The largest phase change the next step may make: twice the last accepted one (a trust region that keeps a
    // poor curvature estimate from throwing the phases about).
    let mut reach = s.step;
    let mut history = Vec::new();
    // Curvature pairs (s, y, 1 / y.s) of the negated objective, oldest first.
    let mut pairs: std::collections::VecDeque<(Array2<f64>, Array2<f64>, f64)> = std::collections::VecDeque::new();
    let stopped = 'run: loop {
        if history.len() >= s.iterations {
            break format!("{} steps taken (the limit)", s.iterations);
        }
        if max_abs(&grad) == 0.0 {
            break "the gradient vanishes".to_string();
        }
        loop {
            // The direction: the two-loop recursion for -f run on the ascent gradient g = -grad(-f), which
            // returns the ascent direction H g itself (the recursion is linear in its input).
            let direction = if pairs.is_empty() {
                let scale = reach / max_abs(&grad);
                grad.mapv(|g| g * scale)
            } else {
                let mut q = grad.clone();
                let mut alphas = Vec::with_capacity(pairs.len());
                for (si, yi, rho) in pairs.iter().rev() {
                    let a = rho * dot(si, &q);
                    q.scaled_add(-a, yi);
                    alphas.push(a);
                }
                let (sl, yl, _) = pairs.back().expect("pairs is not empty");
                q *= dot(sl, yl) / dot(yl, yl);
                for ((si, yi, rho), a) in pairs.iter().zip(alphas.iter().rev()) {
                    let b = rho * dot(yi, &q);
                    q.scaled_add(a - b, si);
                }
                q
            };
            let slope = dot(&grad, &direction);
            let dmax = max_abs(&direction);
            let mut t = (reach.min(std::f64::consts::PI) / dmax).min(1.0);
            if slope > 0.0 {
                for _ in 0..TRIALS {
                    if t * dmax < s.min_step {
                        break;
                    }
                    let trial = &phase + &direction.mapv(|d| t * d);
                    let (v, g) = f(&trial)?;
                    evaluations += 1;
                    if v > value && v >= value + C1 * t * slope {
                        let gain = (v - value) / value.abs().max(f64::MIN_POSITIVE);
                        let step = direction.mapv(|d| t * d);
                        // y for -f is -(g_new - g_old); keep the pair only where the curvature is positive.
                        let y = &grad - &g;
                        let ys = dot(&y, &step);
                        if ys > 1e-12 * dot(&y, &y).sqrt() * dot(&step, &step).sqrt() {
                            pairs.push_back((step.clone(), y, 1.0 / ys));
                            if pairs.len() > s.memory {
                                pairs.pop_front();
                            }
                        }
                        reach = 2.0 * t * dmax;
                        history.push(AscentStep { value: v, step_rad: t * dmax, evaluations });
                        (phase, value, grad) = (trial, v, g);
                        small = if gain < s.tolerance { small + 1 } else { 0 };
                        if small == 3 {
                            break 'run format!("three steps in a row raised the objective by less than {:.0e} of its value", s.tolerance);
                        }
                        continue 'run;
                    }
                    t /= 2.0;
                }
            }
            if pairs.is_empty() {
                break 'run format!(
                    "no step along the gradient raises the objective ({TRIALS} halvings from {:.1e} rad, or down to {:.0e} rad)",
                    reach, s.min_step
                );
            }
            pairs.clear();
        }
    };
    Ok(Ascent { phase, initial, history, stopped, evaluations })
}

#[cfg(test)]
mod tests {
    use super::*;
    use optics_core::fft::Parallelism;

    /// A small lens of phase `phi` (a 20 um square of 0.5 um cells) on a 64 x 64 grid.
    fn lens(phi: &Array2<f64>) -> Field {
        let grid = Grid::square(64, 0.5e-6).unwrap();
        let mut f = Field::from_fn(grid, 0.55e-6, |_, _| Complex64::new(0.0, 0.0)).unwrap();
        for ((r, c), v) in f.data.indexed_iter_mut() {
            if (12..52).contains(&r) && (12..52).contains(&c) {
                *v = Complex64::from_polar(1.0, phi[[r, c]]);
            }
        }
        f
    }

    fn hyperbolic(f: f64, lambda: f64) -> Array2<f64> {
        let g = Grid::square(64, 0.5e-6).unwrap();
        let k = 2.0 * std::f64::consts::PI / lambda;
        Array2::from_shape_fn((64, 64), |(r, c)| {
            let (x, y) = (g.x(c), g.y(r));
            -k * ((x * x + y * y + f * f).sqrt() - f)
        })
    }

    #[test]
    fn the_adjoint_gradient_matches_finite_differences() {
        let plans = Plans::new(Parallelism::Rayon);
        // A tilted, defocused lens (so that no derivative vanishes by symmetry) and a 4 um iris off centre.
        let phi = hyperbolic(50e-6, 0.55e-6) + &Array2::from_shape_fn((64, 64), |(r, c)| 0.01 * (r * c % 7) as f64);
        let field = lens(&phi);
        let p = ShiftedAngularSpectrum::new(2, (0.1, 0.0), (4e-6, 0.0));
        let obj = FocalObjective::iris(p, 40e-6, field.grid, (0.5e-6, -1e-6), 4e-6);
        let (j, grad) = obj.phase_gradient(&field, &plans).unwrap();
        assert!(j > 0.0);
        let gmax = grad.iter().fold(0.0_f64, |m, g| m.max(g.abs()));
        for cell in [(32, 32), (14, 20), (40, 13), (51, 51), (25, 44)] {
            let fd = finite_difference(&obj, &field, cell, 1e-4, &plans).unwrap();
            let rel = (fd - grad[cell]).abs() / grad[cell].abs().max(1e-3 * gmax);
            assert!(rel < 1e-6, "cell {cell:?}: adjoint {:e}, finite difference {fd:e}, relative {rel:e}", grad[cell]);
        }
        // Outside the aperture nothing is transmitted, so nothing changes.
        assert_eq!(grad[[0, 0]], 0.0);
    }

    #[test]
    fn the_ascent_raises_the_objective_monotonically_to_the_phase_conjugate() {
        // A flat plate focused by optimisation onto one point: the optimum is the phase conjugate of the point's
        // back-propagated wave, with the point's intensity the aberration-free peak (sum |A_tj| a_j)^2 dA.
        let plans = Plans::new(Parallelism::Rayon);
        let zero = Array2::zeros((64, 64));
        let grid = lens(&zero).grid;
        let p = ShiftedAngularSpectrum::new(2, (0.0, 0.0), (0.0, 0.0));
        let obj = FocalObjective::point(p, 30e-6, grid, (32, 32)).unwrap();
        let run = ascend(|phi| obj.phase_gradient(&lens(phi), &plans), zero.clone(), &AscentSettings::default()).unwrap();
        assert!(!run.history.is_empty(), "{}", run.stopped);
        let mut last = run.initial;
        for s in &run.history {
            assert!(s.value > last, "{} after {last}", s.value);
            last = s.value;
        }
        let mut delta = Field::from_fn(grid, 0.55e-6, |_, _| Complex64::new(0.0, 0.0)).unwrap();
        delta.data[[32, 32]] = Complex64::new(1.0, 0.0);
        let row = p.adjoint(&delta, 30e-6, &plans).unwrap();
        let aperture = lens(&zero);
        let best = (row.data.iter().zip(aperture.data.iter()).map(|(g, a)| g.norm() * a.norm()).sum::<f64>()).powi(2) * grid.dx * grid.dy;
        assert!(last > 0.99 * best && last <= best * (1.0 + 1e-12), "reached {last:e} of the optimum {best:e} ({})", run.stopped);
    }

    #[test]
    fn l_bfgs_solves_an_ill_conditioned_quadratic() {
        // J = 1 - sum c_i (x_i - t_i)^2 with curvatures spread over three decades: steepest ascent would need
        // thousands of steps (its rate is 1 - 1e-3 per step), L-BFGS fewer than a hundred.
        let c = [1.0, 10.0, 100.0, 1000.0, 3.0, 30.0];
        let t = [0.3, -0.2, 0.1, 0.05, -0.4, 0.25];
        let f = |x: &Array2<f64>| -> Result<(f64, Array2<f64>), Error> {
            let v = 1.0 - x.iter().zip(c.iter().zip(&t)).map(|(x, (c, t))| c * (x - t).powi(2)).sum::<f64>();
            let g = Array2::from_shape_fn((1, 6), |(_, i)| -2.0 * c[i] * (x[[0, i]] - t[i]));
            Ok((v, g))
        };
        let s = AscentSettings { iterations: 200, tolerance: 0.0, min_step: 1e-12, ..AscentSettings::default() };
        let run = ascend(f, Array2::zeros((1, 6)), &s).unwrap();
        let err = run.phase.iter().zip(&t).map(|(x, t)| (x - t).abs()).fold(0.0, f64::max);
        assert!(err < 1e-6 && run.history.len() < 100, "error {err:e} after {} steps: {}", run.history.len(), run.stopped);
        assert!(run.history.windows(2).all(|w| w[1].value > w[0].value));
    }

    #[test]
    fn mismatched_weights_are_refused() {
        let field = lens(&Array2::zeros((64, 64)));
        let obj =
            FocalObjective::point(ShiftedAngularSpectrum::new(2, (0.0, 0.0), (0.0, 0.0)), 30e-6, Grid::square(32, 0.5e-6).unwrap(), (0, 0))
                .unwrap();
        let e = obj.value(&field, &Plans::new(Parallelism::Sequential)).unwrap_err();
        assert_eq!(e.to_string(), "field: expected the objective's grid, 32 x 32 at 5e-7 x 5e-7 m, got 64 x 64 at 5e-7 x 5e-7 m");
        let e = FocalObjective::point(ShiftedAngularSpectrum::new(2, (0.0, 0.0), (0.0, 0.0)), 30e-6, field.grid, (64, 0)).unwrap_err();
        assert_eq!(e.to_string(), "point: expected a sample of the (64, 64) window, got (64, 0)");
    }
}
