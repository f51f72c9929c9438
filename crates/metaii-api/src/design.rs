//! `metaii design field|pillars`: the paper's next designs by optimisation, with the adjoint gradient of
//! [`metalens_sim::gradient`] (docs/design.md).
//!
//! [`field`]: a field-corrected lens, its phase optimised for the directions the eye sees it from.
//! [`pillars`]: every cell's pillar chosen for the mean focal efficiency at 460, 547 and 630 nm.
//!
//! A lens at the array's edge is seen through an oblique chief ray: the display pixel whose light reaches the
//! pupil centre lies `f tan(theta)` off the lens axis, and the hyperbolic phase, aberration-free on axis, has
//! coma, astigmatism and field curvature there. Reversing the light, a plane wave arriving from a pupil point
//! should focus on the flat display plane at the point the chief ray reaches. This module models exactly that:
//! one lens, sampled at its lattice (one sample per cell, the phase of every cell free), lit by the plane
//! waves from the pupil centre and four points on the pupil's rim, each propagated by the
//! [shifted angular spectrum](metalens_sim::propagation::ShiftedAngularSpectrum) to a window around its
//! chief-ray point in the focal plane `z = f`.
//!
//! The objective is the mean, over those pupil points, of the Strehl ratio at the chief-ray point:
//! `S = |y_t|^2 / (sum_j |A_tj| a_j)^2`, the intensity there over the largest any phase can give it (all
//! contributions in phase, the triangle inequality's bound; `A_tj` is one backward propagation of a point).
//! For one pupil point its optimum is the phase conjugate of the point's back-propagated wave; for five the
//! lens trades between them, which is what the L-BFGS ascent ([`metalens_sim::gradient::ascend`]) is for.
//! Reported besides, for the paper's hyperbolic lens and the optimised one: the peak Strehl ratio (the PSF's
//! peak, wherever it is, over the same bound there) at each pupil point, the same across the field of view,
//! and both lenses realised with `levels` phase levels.

use crate::Context;
use crate::error::{Result, bad_input, failed};
use crate::input::{lens_of, load_system};
use metalens_sim::analysis::lens::LensReport;
use metalens_sim::design::{LensDesign, PhaseModel};
use metalens_sim::gradient::{AscentSettings, FocalObjective, ascend};
use metalens_sim::propagation::{Plans, ShiftedAngularSpectrum};
use ndarray::Array2;
use num_complex::Complex64;
use optics_core::{Field, Grid};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What `metaii design field` is asked for (SI units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FieldRequest {
    /// System file or built-in name (`None`: paper-real).
    pub system: Option<String>,
    /// The lens's chief-ray angle, radians, along x: a lens placed where the pupil centre sees it at that angle
    /// (`None`: the array's corner lens, the one farthest from the axis).
    pub angle: Option<f64>,
    /// Pupil points the lens is corrected for: 1 (the centre) or 5 (the centre and four points on the rim,
    /// along and across the radial direction).
    pub pupil_points: usize,
    /// Largest number of accepted ascent steps.
    pub iterations: usize,
    /// Phase levels of the realised lenses (the pillar set's count).
    pub levels: usize,
    /// Field angles of the sweep across the field of view (>= 2).
    pub sweep: usize,
}

impl Default for FieldRequest {
    fn default() -> Self {
        FieldRequest { system: None, angle: None, pupil_points: 5, iterations: 40, levels: 8, sweep: 9 }
    }
}

/// One accepted step of the ascent.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// The objective after the step.
    pub value: f64,
    /// The step's largest phase change, rad.
    pub step_rad: f64,
    /// Evaluations of the objective and its gradient so far.
    pub evaluations: usize,
}

/// One pupil point the lens is designed for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PupilPoint {
    /// The point in the pupil plane, m.
    pub pupil_m: [f64; 2],
    /// The angle between the lens axis and the ray from the point to the lens centre, rad.
    pub angle_rad: f64,
    /// Strehl ratio at the chief-ray point, the paper's hyperbolic lens.
    pub strehl_before: f64,
    /// The same, the optimised lens.
    pub strehl_after: f64,
    /// Peak Strehl ratio (at the PSF's peak), hyperbolic lens.
    pub peak_strehl_before: f64,
    /// Peak Strehl ratio, optimised lens.
    pub peak_strehl_after: f64,
    /// MTF at the panel's Nyquist frequency, `[radial, tangential]`, hyperbolic lens (as the sweep's).
    pub mtf_before: [f64; 2],
    /// The same, optimised lens.
    pub mtf_after: [f64; 2],
}

/// One field angle of the sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    /// Field angle along the lens's radial direction, rad.
    pub angle_rad: f64,
    /// Peak Strehl ratio of the hyperbolic lens.
    pub strehl_before: f64,
    /// Peak Strehl ratio of the optimised lens.
    pub strehl_after: f64,
    /// MTF of the hyperbolic lens's PSF at the panel's Nyquist frequency, `[radial, tangential]`
    /// ([`FieldReport::mtf_frequency_per_m`]).
    pub mtf_before: [f64; 2],
    /// The same, the optimised lens.
    pub mtf_after: [f64; 2],
}

/// What `metaii design field` computed.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FieldReport {
    /// The system file or built-in name.
    pub system: String,
    /// The lens centre in the array plane, relative to the axis, m.
    pub lens_centre_m: [f64; 2],
    /// The chief ray's angle (pupil centre to lens centre) against the lens axis, rad.
    pub chief_angle_rad: f64,
    /// Wavelength, m (the design wavelength).
    pub wavelength_m: f64,
    /// The focal plane the PSFs are evaluated in, m from the lens.
    pub focal_plane_m: f64,
    /// Lattice cells per side of the lens (the phases optimised: their square).
    pub cells: usize,
    /// The lattice constant (the cell's side), m.
    pub lattice_m: f64,
    /// Samples per side of the grid (one per cell; twice that padded).
    pub grid: usize,
    /// The objective, defined.
    pub objective: String,
    /// The objective for the hyperbolic lens.
    pub objective_before: f64,
    /// The objective for the optimised lens.
    pub objective_after: f64,
    /// Every accepted step.
    pub history: Vec<Step>,
    /// Why the ascent stopped.
    pub stopped: String,
    /// The pupil points.
    pub points: Vec<PupilPoint>,
    /// Peak Strehl ratio at the chief ray: hyperbolic lens, optimised lens, each with continuous phase.
    pub chief_strehl: [f64; 2],
    /// The same for both lenses realised with `levels` phase levels.
    pub chief_strehl_quantised: [f64; 2],
    /// The chief-ray Strehl ratio realised with pillars, `[hyperbolic, optimised]`: each cell's level (as
    /// `chief_strehl_quantised` takes it) given that level's pillar, with its transmission at the design
    /// wavelength (fig2's set of the system's cell by its `pillar_rule`, RCWA), amplitude included.
    pub chief_strehl_pillars: [f64; 2],
    /// The pillar widths of the levels, m.
    pub width_m: Vec<f64>,
    /// The corrected lens's layout alone (`design.gds`), as `metaii gds` lays out a lens.
    pub gds: crate::bifocal::Gds,
    /// The layout behind `gds` (not in the JSON).
    #[serde(skip)]
    pub layout: Option<std::sync::Arc<metalens_layout::layout::Layout>>,
    /// The optimised lens's level per cell, 255 outside the aperture, row 0 at the bottom (not in the JSON).
    #[serde(skip)]
    pub pillar_levels: Array2<u8>,
    /// The hyperbolic lens's level per cell (not in the JSON).
    #[serde(skip)]
    pub levels_before: Array2<u8>,
    /// Phase levels of the realised lenses.
    pub levels: usize,
    /// Peak Strehl ratio and the MTF at the panel's Nyquist frequency across the field of view.
    pub sweep: Vec<SweepPoint>,
    /// The sweep's MTF frequency in the focal plane, cycles per metre: the panel's Nyquist frequency
    /// `1 / (2 pixel pitch)`, the finest grating the panel shows.
    pub mtf_frequency_per_m: f64,
    /// The same seen from the lens on axis, cycles per degree (`nu f pi / 180`).
    pub mtf_cycles_per_deg: f64,
    /// The diffraction limit there, `[radial, tangential]`: the MTF of the aberration-free aperture, for a square of
    /// side `D` `(1 - |nu ux| lambda f / D) (1 - |nu uy| lambda f / D)` along the unit direction `u`, for a circle
    /// of diameter `D` the circular pupil's (the same in every direction).
    pub mtf_limit: [f64; 2],
    /// What the sweep's MTF is, defined.
    pub sharpness: String,
    /// The goal (Strehl >= 0.8 at the field angle) and whether it is met, or why not.
    pub goal: String,
    /// The array's corner lens through the view chain (the default lens only; empty for `--angle`): the paper's
    /// glyphs with every lens's on-axis wave kernel; then with the four corner lenses given, by the same
    /// propagation as the design, the hyperbolic lens's on-axis PSF, its chief-ray PSF, and the optimised lens's
    /// chief-ray PSF (mirrored to each corner). The kernel powers are 1 (no efficiency is modelled) and only
    /// the green channel is lit.
    pub view: Vec<ViewRow>,
    /// Seconds of the view chain.
    pub view_s: f64,
    /// The lens on axis by fig2's characterisation at the design wavelength (what `metaii fig2` measures of a
    /// lens lit along its axis): `hyperbolic` and `optimised` (the continuous phases, one per cell), then
    /// `hyperbolic-pillars` and `optimised-pillars` (their `levels` levels realised by the pillars of
    /// `width_m`). The cost of the field correction on axis, in fig2's terms. A lens whose focus on the axis the
    /// scan does not find (one corrected for a wide angle) has no row, and a warning says why.
    pub fig2: Vec<Fig2Row>,
    /// The same four lenses by fig2's characterisation at the chief ray's field (`metaii fig2 --field-angle`):
    /// lit by the plane wave from the pupil centre, the focus found along the chief ray (where field curvature
    /// puts it, not at the display plane `z = f` the objective holds), the spot, Strehl ratio (over the oblique
    /// Fraunhofer peak) and efficiencies there. The lens's own quality at its field angle, in fig2's terms.
    pub fig2_chief: Vec<Fig2Row>,
    /// Seconds of the fig2 characterisations.
    pub fig2_s: f64,
    /// Seconds of the ascent (all its evaluations).
    pub ascent_s: f64,
    /// Seconds per objective evaluation (value and gradient, all pupil points).
    pub evaluation_s: f64,
    /// Seconds of the whole run.
    pub total_s: f64,
    /// Conditions that make the result doubtful.
    pub warnings: Vec<String>,
    /// Files written by [`FieldReport::write`].
    pub files: Vec<PathBuf>,
    /// The optimised phase per cell, rad in `[0, 2 pi)`, row 0 at the bottom (not in the JSON).
    #[serde(skip)]
    pub phase: Array2<f64>,
    /// The hyperbolic lens's phase per cell (not in the JSON).
    #[serde(skip)]
    pub phase_before: Array2<f64>,
}

/// The lens on its grid: one sample per lattice cell.
struct Lens {
    grid: Grid,
    /// 1 where a cell's centre is inside the aperture.
    amplitude: Array2<f64>,
    /// Where the lens centre lies in grid coordinates (the grid's samples sit on whole cells, the cells'
    /// centres half a cell off).
    centre: (f64, f64),
    /// The lens's cells: the first row/column of the grid that holds one, and their count per side.
    first: usize,
    cells: usize,
    /// The index `i` (and `j`) of the first cell (cell `(i, j)` centred at `((i + 1/2) a, (j + 1/2) a)`).
    i0: i64,
    wavelength: f64,
}

impl Lens {
    fn field(&self, phase: &Array2<f64>) -> Result<Field> {
        let data = ndarray::Zip::from(&self.amplitude).and(phase).map_collect(|&a, &p| Complex64::from_polar(a, p));
        Field::new(data, self.grid, self.wavelength).map_err(failed)
    }

    /// The cells' block of a per-sample array.
    fn cells_of<T: Clone>(&self, a: &Array2<T>) -> Array2<T> {
        a.slice(ndarray::s![self.first..self.first + self.cells, self.first..self.first + self.cells]).to_owned()
    }
}

/// The lens of `design` on a grid of one sample per lattice cell (an even fast FFT length), with every cell's
/// ideal delay at its centre and its nearest of `levels` levels (255 outside the aperture). A cell belongs to
/// the lens when its centre is inside the aperture, as [`LensDesign::cell_level`] counts it (1106 cells across
/// the paper's lens, 0.1 um more than its 460 um pitch; `metaii gds` draws whole cells only).
fn lattice_lens(design: &LensDesign, levels: usize, what: &str, ctx: &Context) -> Result<(Lens, Array2<f64>, Array2<u8>)> {
    let a = design.lattice;
    let range = design.cell_range();
    let inside = |i: i64, j: i64| design.cell_level(i, j, 2).is_some();
    let cells = range.clone().filter(|&i| inside(i, 0)).count();
    if cells < 4 {
        return Err(bad_input(format!("system: expected a lens of at least 4 lattice cells across, got {cells}")));
    }
    let mut n = optics_core::conv::next_fast_len(cells);
    while n % 2 == 1 {
        n = optics_core::conv::next_fast_len(n + 1);
    }
    // Memory: about ten padded complex arrays live at once per propagation's evaluation.
    crate::memory::check(what, (4 * n * n) as u64 * 16 * 10, ctx.max_memory)?;
    let grid = Grid::square(n, a).map_err(failed)?;
    let first = (n - cells) / 2;
    let i0 = range.clone().find(|&i| inside(i, 0)).unwrap_or(range.start);
    // Sample column c holds cell i0 + (c - first), whose centre is (i + 1/2) a from the lens centre.
    let centre_x = grid.x(first) - (i0 as f64 + 0.5) * a;
    let mut amplitude = Array2::zeros((n, n));
    let mut phase0 = Array2::zeros((n, n));
    let mut level0 = Array2::from_elem((n, n), OUTSIDE);
    for r in 0..cells {
        for c in 0..cells {
            let (i, j) = (i0 + c as i64, i0 + r as i64);
            if let Some(l) = design.cell_level(i, j, levels) {
                amplitude[[first + r, first + c]] = 1.0;
                phase0[[first + r, first + c]] = design.delay((i as f64 + 0.5) * a, (j as f64 + 0.5) * a);
                level0[[first + r, first + c]] = l as u8;
            }
        }
    }
    let lens = Lens { grid, amplitude, centre: (centre_x, centre_x), first, cells, i0, wavelength: design.design_wavelength };
    Ok((lens, phase0, level0))
}

/// The level of a cell outside the aperture.
const OUTSIDE: u8 = 255;

/// One plane wave from a pupil point, focused at its chief-ray point: the propagation to a window centred
/// there and the point's aberration-free bound.
struct Direction {
    objective: FocalObjective,
    /// `(sum_j |A_tj| a_j)^2 dA`: the largest value the point objective can take.
    bound: f64,
}

/// The shifted angular spectrum of plane waves of direction sines `sines` to a window centred on their chief-ray
/// point at distance `z`.
fn shifted(lens: &Lens, sines: (f64, f64), z: f64) -> ShiftedAngularSpectrum {
    let c = (1.0 - sines.0 * sines.0 - sines.1 * sines.1).sqrt();
    ShiftedAngularSpectrum::new(2, sines, (lens.centre.0 + z * sines.0 / c, lens.centre.1 + z * sines.1 / c))
}

fn direction(lens: &Lens, sines: (f64, f64), z: f64, plans: &Plans) -> Result<Direction> {
    let p = shifted(lens, sines, z);
    let (n, _) = lens.grid.shape();
    let objective = FocalObjective::point(p, z, lens.grid, (n / 2, n / 2)).map_err(failed)?;
    let bound = bound_at(lens, &p, z, (n / 2, n / 2), plans)?;
    Ok(Direction { objective, bound })
}

/// `(sum_j |A_tj| a_j)^2 dA` for output sample `t`: one backward propagation of a point.
fn bound_at(lens: &Lens, p: &ShiftedAngularSpectrum, z: f64, t: (usize, usize), plans: &Plans) -> Result<f64> {
    let mut delta = Field::new(Array2::zeros(lens.grid.shape()), lens.grid, lens.wavelength).map_err(failed)?;
    delta.data[t] = Complex64::new(1.0, 0.0);
    let row = p.adjoint(&delta, z, plans).map_err(failed)?;
    let s: f64 = row.data.iter().zip(&lens.amplitude).map(|(g, a)| g.norm() * a).sum();
    Ok(s * s * lens.grid.dx * lens.grid.dy)
}

/// The focal-window field of `phase` through `p`, and its peak Strehl ratio: the PSF's peak over the bound at
/// that sample (one forward and one backward propagation).
fn peak_strehl(lens: &Lens, phase: &Array2<f64>, p: &ShiftedAngularSpectrum, z: f64, plans: &Plans) -> Result<(Field, f64)> {
    peak_strehl_of(lens, &lens.field(phase)?, p, z, plans)
}

/// [`peak_strehl`] of a given lens field (a pillar-realised lens's transmissions).
fn peak_strehl_of(lens: &Lens, field: &Field, p: &ShiftedAngularSpectrum, z: f64, plans: &Plans) -> Result<(Field, f64)> {
    let y = p.propagate(field, z, plans).map_err(failed)?;
    let (t, v) =
        y.data.indexed_iter().map(|(i, v)| (i, v.norm_sqr())).max_by(|a, b| a.1.total_cmp(&b.1)).ok_or_else(|| failed("empty PSF"))?;
    let strehl = v * lens.grid.dx * lens.grid.dy / bound_at(lens, p, z, t, plans)?;
    Ok((y, strehl))
}

/// Seconds of one FFT of the `2n x 2n` padded grid by the estimate's rate (5 N log2 N flops at 1.5 GFLOP/s per
/// thread), for the run-time checks.
fn padded_fft_s(n: usize, ctx: &Context) -> f64 {
    let points = (4 * n * n) as f64;
    5.0 * points * points.log2() / 1.5e9 / crate::work::threads(ctx.parallelism)
}

fn check(req: &FieldRequest) -> Result<()> {
    if req.pupil_points != 1 && req.pupil_points != 5 {
        return Err(bad_input(format!("--pupil-points: expected 1 or 5, got {}", req.pupil_points)));
    }
    if !(2..=254).contains(&req.levels) {
        return Err(bad_input(format!("--levels: expected 2 to 254, got {}", req.levels)));
    }
    if !(2..=64).contains(&req.sweep) {
        return Err(bad_input(format!("--sweep: expected 2 to 64 field angles, got {}", req.sweep)));
    }
    if let Some(a) = req.angle
        && !(a.is_finite() && a.abs() < 60f64.to_radians())
    {
        return Err(bad_input(format!("--angle: expected a field angle within +-60 deg, got {:.4} deg", a.to_degrees())));
    }
    Ok(())
}

/// Direction sines of the ray from pupil point `p` to the lens centre `l` (the eye at `relief`), in the frame
/// where light travels from the eye to the display.
fn sines(l: (f64, f64), p: (f64, f64), relief: f64) -> (f64, f64) {
    let v = (l.0 - p.0, l.1 - p.1, relief);
    let r = (v.0 * v.0 + v.1 * v.1 + v.2 * v.2).sqrt();
    (v.0 / r, v.1 / r)
}

/// Design the field-corrected lens of `req` (writes nothing; [`FieldReport::write`] writes the files).
pub fn field(req: &FieldRequest, ctx: &Context) -> Result<FieldReport> {
    let t0 = Instant::now();
    check(req)?;
    let (sys, source) = load_system(req.system.as_deref(), "paper-real")?;
    let design = lens_of(&sys, PhaseModel::Ideal);
    design.validate().map_err(bad_input)?;
    let (a, lambda, f, d) = (sys.lattice, sys.design_wavelength, sys.focal_length, sys.eye_relief);
    let (lens, phase0, _) = lattice_lens(&design, req.levels, "design field", ctx)?;
    let n = lens.grid.nx;

    // The lens and the pupil points.
    let centre = match req.angle {
        Some(theta) => (d * theta.tan(), 0.0),
        None => ((sys.lens_count[0] as f64 - 1.0) / 2.0 * sys.lens_pitch, (sys.lens_count[1] as f64 - 1.0) / 2.0 * sys.lens_pitch),
    };
    let rho = (centre.0 * centre.0 + centre.1 * centre.1).sqrt();
    let radial = if rho > 0.0 { (centre.0 / rho, centre.1 / rho) } else { (1.0, 0.0) };
    let tangential = (-radial.1, radial.0);
    let r = sys.pupil_diameter / 2.0;
    let mut pupil = vec![(0.0, 0.0)];
    if req.pupil_points == 5 {
        pupil.extend([
            (r * radial.0, r * radial.1),
            (-r * radial.0, -r * radial.1),
            (r * tangential.0, r * tangential.1),
            (-r * tangential.0, -r * tangential.1),
        ]);
    }
    // The estimate: each evaluation is a forward and a backward propagation per pupil point, four padded FFTs.
    let fft_s = padded_fft_s(n, ctx);
    let evals = (req.iterations as f64 * 1.3 + 2.0) * pupil.len() as f64 + (2 * req.sweep + 2 * pupil.len() + 4) as f64;
    // Plus the pillar library's RCWA at the design wavelength and fig2's eight characterisations (four lenses, on
    // axis and at the chief ray's field), about two thread-seconds and one each.
    crate::work::check("design field", evals * 4.0 * fft_s + 10.0 / crate::work::threads(ctx.parallelism), ctx.max_time)?;
    let plans = Plans::new(ctx.parallelism);
    let dirs: Vec<Direction> = pupil.iter().map(|&p| direction(&lens, sines(centre, p, d), f, &plans)).collect::<Result<_>>()?;

    let objective = |phase: &Array2<f64>| -> std::result::Result<(f64, Array2<f64>), metalens_sim::Error> {
        let field = lens.field(phase).map_err(|e| metalens_sim::Error::invalid("lens", e.to_string(), ""))?;
        let mut total = 0.0;
        let mut grad = Array2::zeros(phase.dim());
        for d in &dirs {
            let (j, g) = d.objective.phase_gradient(&field, &plans)?;
            total += j / d.bound;
            grad.scaled_add(1.0 / d.bound, &g);
        }
        let m = dirs.len() as f64;
        ctx.progress.advance(1);
        Ok((total / m, grad / m))
    };
    let settings = AscentSettings { iterations: req.iterations, ..AscentSettings::default() };
    let t = Instant::now();
    ctx.progress.begin("design field: L-BFGS ascent (evaluations)", req.iterations as u64 + 1);
    let run = ascend(objective, phase0.clone(), &settings).map_err(failed)?;
    ctx.progress.end();
    let ascent_s = t.elapsed().as_secs_f64();
    let evaluations = run.evaluations;
    let phase = run.phase.mapv(|p| p.rem_euclid(TAU)) * &lens.amplitude;
    // Every cell's level of its phase by LensDesign::cell_level's rule, the one the pillar design and `metaii gds`
    // use (255 outside the aperture), and the phase of that level.
    let levels = req.levels;
    let step = TAU / levels as f64;
    let level_of = |p: &Array2<f64>| -> Array2<u8> {
        ndarray::Zip::from(p)
            .and(&lens.amplitude)
            .map_collect(|&v, &a| if a > 0.0 { ((v.rem_euclid(TAU) / step).round() as usize % levels) as u8 } else { OUTSIDE })
    };
    let quantise = |p: &Array2<f64>| level_of(p).mapv(|l| if l == OUTSIDE { 0.0 } else { l as f64 * step });

    // The sharpness the eye sees of the lens in a direction: the MTF of its PSF at the panel's Nyquist
    // frequency, along the radial and tangential directions of the focal plane.
    let nyquist = 1.0 / (2.0 * sys.pixel_pitch);
    let mtf = |y: &Field| -> [f64; 2] {
        let (psf, xs, ys) = (y.intensity(), y.grid.xs(), y.grid.ys());
        let along = |u: (f64, f64)| metalens_sim::analysis::mtf_from_psf_along(psf.view(), &xs, &ys, u, nyquist);
        [along(radial), along(tangential)]
    };
    // The point and the peak Strehl ratio, and the MTF, from one focal field each (kept for the chief ray,
    // the first pupil point, whose fields the view chain takes as the corner lens's PSFs).
    let strehls = |phase: &Array2<f64>, d: &Direction| -> Result<(f64, f64, [f64; 2], Field)> {
        let (y, peak) = peak_strehl(&lens, phase, &d.objective.propagator, f, &plans)?;
        Ok((d.objective.value_of(&y) / d.bound, peak, mtf(&y), y))
    };
    let mut points = Vec::new();
    let mut chief_fields = None;
    for (&p, dir) in pupil.iter().zip(&dirs) {
        let s = sines(centre, p, d);
        let ((strehl_before, peak_strehl_before, mtf_before, y_before), (strehl_after, peak_strehl_after, mtf_after, y_after)) =
            (strehls(&phase0, dir)?, strehls(&phase, dir)?);
        chief_fields.get_or_insert((y_before, y_after));
        points.push(PupilPoint {
            pupil_m: [p.0, p.1],
            angle_rad: (s.0 * s.0 + s.1 * s.1).sqrt().asin(),
            strehl_before,
            strehl_after,
            peak_strehl_before,
            peak_strehl_after,
            mtf_before,
            mtf_after,
        });
    }
    let chief = sines(centre, (0.0, 0.0), d);
    let chief_strehl = [points[0].peak_strehl_before, points[0].peak_strehl_after];
    // The focal field of a phase lit from direction sines `s`, and its peak Strehl ratio.
    let focal = |phase: &Array2<f64>, s: (f64, f64)| peak_strehl(&lens, phase, &shifted(&lens, s, f), f, &plans);
    let chief_strehl_quantised = [focal(&quantise(&phase0), chief)?.1, focal(&quantise(&phase), chief)?.1];
    // The realisation: every cell's level (as `quantise` takes it) given that level's pillar (fig2's set of
    // the system's cell by its rule, at the design wavelength), the chief-ray Strehl ratio with the
    // pillars' transmissions, and the lens's layout.
    let f2 = crate::fig2::Request { system: req.system.clone(), levels: req.levels, ..Default::default() };
    let (set, _) = crate::fig2::pillar_set(&f2, &sys, &[lambda], ctx)?;
    let t = set.at(lambda).map_err(bad_input)?.to_vec();
    let pillar_field = |l: &Array2<u8>| -> Result<Field> {
        let data = l.mapv(|k| if k == OUTSIDE { Complex64::new(0.0, 0.0) } else { t[k as usize] });
        Field::new(data, lens.grid, lens.wavelength).map_err(failed)
    };
    let (levels_before, levels_after) = (level_of(&phase0), level_of(&phase));
    let chief_p = shifted(&lens, chief, f);
    let (pillars_before, pillars_after) = (pillar_field(&levels_before)?, pillar_field(&levels_after)?);
    let chief_strehl_pillars =
        [peak_strehl_of(&lens, &pillars_before, &chief_p, f, &plans)?.1, peak_strehl_of(&lens, &pillars_after, &chief_p, f, &plans)?.1];
    let pillar_levels = lens.cells_of(&levels_after);
    let map = metalens_layout::layout::LensCells { i0: lens.i0, n: lens.cells, levels: pillar_levels.iter().copied().collect() };
    let one = ii_render::system::System { lens_count: [1, 1], ..sys.clone() };
    let (layout, gds) = crate::bifocal::lay_out(&one, set.widths.clone(), None, map)?;
    let widest = points.iter().map(|p| p.angle_rad).fold(0.0, f64::max);
    let sharp = |phase: &Array2<f64>, s: (f64, f64)| -> Result<(f64, [f64; 2])> { focal(phase, s).map(|(y, strehl)| (strehl, mtf(&y))) };
    let mut sweep = Vec::new();
    for k in 0..req.sweep {
        let theta = 1.25 * widest * k as f64 / (req.sweep - 1) as f64;
        let s = (theta.sin() * radial.0, theta.sin() * radial.1);
        let ((strehl_before, mtf_before), (strehl_after, mtf_after)) = (sharp(&phase0, s)?, sharp(&phase, s)?);
        sweep.push(SweepPoint { angle_rad: theta, strehl_before, strehl_after, mtf_before, mtf_after });
    }
    // The aberration-free aperture's MTF at the frequency vector nyquist u: a square's is separable, a
    // circle's isotropic.
    let cutoff = design.width / (lambda * f);
    let limit = |u: (f64, f64)| match design.shape {
        metalens_sim::design::ApertureShape::Square => {
            metalens_sim::analysis::mtf_square(nyquist * u.0, cutoff) * metalens_sim::analysis::mtf_square(nyquist * u.1, cutoff)
        }
        metalens_sim::design::ApertureShape::Circle => metalens_sim::analysis::mtf_circle(nyquist, cutoff),
    };
    let chief_angle = (chief.0 * chief.0 + chief.1 * chief.1).sqrt().asin();
    let goal = if chief_strehl[1] >= 0.8 {
        format!(
            "met: Strehl {:.3} >= 0.8 at the chief ray's {:.2} deg (hyperbolic lens {:.3})",
            chief_strehl[1],
            chief_angle.to_degrees(),
            chief_strehl[0]
        )
    } else {
        format!(
            "not met: Strehl {:.3} < 0.8 at {:.2} deg after {} steps ({}); the lens trades its pupil points against each other",
            chief_strehl[1],
            chief_angle.to_degrees(),
            run.history.len(),
            run.stopped
        )
    };
    let mut warnings = Vec::new();
    if run.history.is_empty() {
        warnings.push(format!("the ascent took no step: {}", run.stopped));
    }
    // The array's own corner lens through the view chain, once with the hyperbolic lens's and once with the
    // optimised lens's chief-ray PSF at the four corners.
    let t = Instant::now();
    let view = match req.angle {
        Some(_) => Vec::new(),
        None => (|| -> Result<Vec<ViewRow>> {
            let psf = |y: &Field, name: &str| ii_view::psf::FocalPsf {
                // The field's row 0 is at the bottom, the PSF's at the top.
                data: y.intensity().slice(ndarray::s![..;-1, ..]).to_owned(),
                pitch: lens.grid.dx,
                source: format!("design field, {name}"),
                power: None,
            };
            let on_axis = shifted(&lens, (0.0, 0.0), f).propagate(&lens.field(&phase0)?, f, &plans).map_err(failed)?;
            let (before, after) = chief_fields.as_ref().ok_or_else(|| failed("no pupil point"))?;
            let cases = [
                ("on-axis PSF at the corners", psf(&on_axis, "hyperbolic lens on axis")),
                ("hyperbolic corners", psf(before, "hyperbolic corner lens at the chief ray")),
                ("optimised corners", psf(after, "optimised corner lens at the chief ray")),
            ];
            field_view(&sys, &cases)
        })()
        .unwrap_or_else(|e| {
            warnings.push(format!("the view chain was skipped: {e}"));
            Vec::new()
        }),
    };
    let view_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    // Each lens field's cells: the continuous phases and the pillar fields the chief-ray Strehl ratios used. A
    // lens corrected for a wide angle may have no focus on its axis that the scan finds: its row is then left
    // out with a warning.
    // Then the same lenses lit from the chief ray's direction, as `metaii fig2 --field-angle` measures a lens: the
    // focus found along the chief ray (field curvature moves it off the display plane z = f), its spot there.
    let (mut fig2, mut fig2_chief) = (Vec::new(), Vec::new());
    for (name, y) in [
        ("hyperbolic", &lens.field(&phase0)?),
        ("optimised", &lens.field(&phase)?),
        ("hyperbolic-pillars", &pillars_before),
        ("optimised-pillars", &pillars_after),
    ] {
        for (rows, field, where_) in [(&mut fig2, (0.0, 0.0), "on axis"), (&mut fig2_chief, chief, "at the chief ray's field")] {
            match characterised_cells(name, &design, &lens, Some(lens.cells_of(&y.data)), lambda, field, &plans) {
                Ok((row, _)) => rows.push(row),
                Err(e) => warnings.push(format!("fig2's characterisation of the {name} lens {where_} failed: {e}")),
            }
        }
    }
    let fig2_s = t.elapsed().as_secs_f64();
    Ok(FieldReport {
        system: source,
        lens_centre_m: [centre.0, centre.1],
        chief_angle_rad: chief_angle,
        wavelength_m: lambda,
        focal_plane_m: f,
        cells: lens.cells,
        lattice_m: a,
        grid: n,
        objective: format!(
            "mean over {} pupil point(s) of the Strehl ratio at the chief-ray point of the focal plane z = f: |y_t|^2 / (sum_j |A_tj| a_j)^2",
            dirs.len()
        ),
        objective_before: run.initial,
        objective_after: run.history.last().map_or(run.initial, |s| s.value),
        history: run.history.iter().map(|s| Step { value: s.value, step_rad: s.step_rad, evaluations: s.evaluations }).collect(),
        stopped: run.stopped,
        points,
        chief_strehl,
        chief_strehl_quantised,
        chief_strehl_pillars,
        width_m: set.widths.clone(),
        gds,
        layout: Some(std::sync::Arc::new(layout)),
        pillar_levels,
        levels_before: lens.cells_of(&levels_before),
        levels: req.levels,
        sweep,
        mtf_frequency_per_m: nyquist,
        mtf_cycles_per_deg: nyquist * f * std::f64::consts::PI / 180.0,
        mtf_limit: [limit(radial), limit(tangential)],
        sharpness: format!(
            "MTF of the lens's focal-plane PSF for the plane wave from each field angle (what the eye, aberration-free and focused at infinity, would see of a panel at the focal plane) at the panel's Nyquist frequency 1 / (2 x {:.2} um), along the lens's radial and tangential directions; a direct transform of the PSF over the focal window",
            sys.pixel_pitch * 1e6
        ),
        goal,
        view,
        view_s,
        fig2,
        fig2_chief,
        fig2_s,
        ascent_s,
        evaluation_s: ascent_s / evaluations.max(1) as f64,
        total_s: t0.elapsed().as_secs_f64(),
        warnings,
        files: Vec::new(),
        phase: lens.cells_of(&phase),
        phase_before: lens.cells_of(&phase0),
    })
}

impl FieldReport {
    /// What `metaii design field` prints.
    pub fn text(&self) -> String {
        let mut s = format!(
            "field-corrected lens at ({:.3}, {:.3}) mm, chief ray {:.2} deg, {} x {} cells\n",
            self.lens_centre_m[0] * 1e3,
            self.lens_centre_m[1] * 1e3,
            self.chief_angle_rad.to_degrees(),
            self.cells,
            self.cells
        );
        s += &format!(
            "objective {:.4} -> {:.4} in {} steps ({:.1} s, {:.2} s per evaluation): {}\n",
            self.objective_before,
            self.objective_after,
            self.history.len(),
            self.ascent_s,
            self.evaluation_s,
            self.stopped
        );
        for p in &self.points {
            s += &format!(
                "  pupil ({:+.2}, {:+.2}) mm, {:.2} deg: Strehl {:.3} -> {:.3} (peak {:.3} -> {:.3}); MTF radial {:.3} -> {:.3}, tangential {:.3} -> {:.3}\n",
                p.pupil_m[0] * 1e3,
                p.pupil_m[1] * 1e3,
                p.angle_rad.to_degrees(),
                p.strehl_before,
                p.strehl_after,
                p.peak_strehl_before,
                p.peak_strehl_after,
                p.mtf_before[0],
                p.mtf_after[0],
                p.mtf_before[1],
                p.mtf_after[1]
            );
        }
        s += &format!(
            "{} phase levels: Strehl {:.3} (hyperbolic) and {:.3} (optimised) at the chief ray\n",
            self.levels, self.chief_strehl_quantised[0], self.chief_strehl_quantised[1]
        );
        s += &format!(
            "{} pillars: Strehl {:.3} (hyperbolic) and {:.3} (optimised) at the chief ray; design.gds {} pillars of {} widths, smallest gap {:.0} nm\n",
            self.levels,
            self.chief_strehl_pillars[0],
            self.chief_strehl_pillars[1],
            self.gds.pillars,
            self.gds.rectangles,
            self.gds.min_gap_m * 1e9
        );
        if let (Some(first), Some(last)) = (self.sweep.first(), self.sweep.last()) {
            s += &format!(
                "MTF at {:.1} cycles/mm ({:.1} cycles/deg; limit {:.3} radial, {:.3} tangential), radial and tangential: {:.3}, {:.3} -> {:.3}, {:.3} at {:.2} deg; {:.3}, {:.3} -> {:.3}, {:.3} at {:.2} deg\n",
                self.mtf_frequency_per_m * 1e-3,
                self.mtf_cycles_per_deg,
                self.mtf_limit[0],
                self.mtf_limit[1],
                first.mtf_before[0],
                first.mtf_before[1],
                first.mtf_after[0],
                first.mtf_after[1],
                first.angle_rad.to_degrees(),
                last.mtf_before[0],
                last.mtf_before[1],
                last.mtf_after[0],
                last.mtf_after[1],
                last.angle_rad.to_degrees()
            );
        }
        for v in &self.view {
            s += &format!(
                "view, {}: near glyph sharpness {:.4}, cue ratios {:.3} and {:.3}\n",
                v.lens, v.sharpness_near, v.cue_ratio_near, v.cue_ratio_far
            );
        }
        s += "on axis, by fig2's characterisation (focus found, FWHM, Strehl ratio, efficiency through the iris of diameter 3 FWHM):\n";
        for r in &self.fig2 {
            s += &format!("  {:18} {}\n", r.lens, r.measures());
        }
        s += &format!(
            "at the chief ray's field, {:.2} deg, by fig2's characterisation (focus along the chief ray):\n",
            self.chief_angle_rad.to_degrees()
        );
        for r in &self.fig2_chief {
            s += &format!("  {:18} {}\n", r.lens, r.measures());
        }
        s += &format!("goal {}", self.goal);
        s
    }

    /// Write `design.json`, `design.gds` (the optimised lens alone, its pillars by level), `phase.npy` and
    /// `phase_before.npy` (rad per cell, row 0 at the bottom), `pillar_levels.npy` and `pillar_levels_before.npy`
    /// (uint8 per cell, 255 outside), `history.csv`, and the figures `strehl_field.png` (Strehl ratio across the field of view),
    /// `mtf_field.png` (the MTF at the panel's Nyquist frequency across it) and
    /// `phase_change.png` (the optimised phase less the hyperbolic one), each with its SVG, into `dir`.
    pub fn write(&mut self, dir: &Path) -> Result<()> {
        use optics_core::plot::{Heatmap, LineChart, Series};
        crate::output::out_dir(dir)?;
        let mut files = Vec::new();
        if let Some(layout) = &self.layout {
            files.push(crate::bifocal::write_gds(layout, &dir.join("design.gds"))?);
        }
        for (name, a) in [("phase.npy", &self.phase), ("phase_before.npy", &self.phase_before)] {
            let p = dir.join(name);
            optics_core::io::write_npy(&p, a)?;
            files.push(p);
        }
        for (name, a) in [("pillar_levels.npy", &self.pillar_levels), ("pillar_levels_before.npy", &self.levels_before)] {
            let p = dir.join(name);
            optics_core::io::write_npy(&p, a)?;
            files.push(p);
        }
        files.push(crate::output::write_csv(
            &dir.join("history.csv"),
            "step,objective,step_rad,evaluations",
            std::iter::once(vec![0.0, self.objective_before, 0.0, 1.0])
                .chain(self.history.iter().enumerate().map(|(k, h)| vec![(k + 1) as f64, h.value, h.step_rad, h.evaluations as f64])),
        )?);
        let deg =
            |v: &[SweepPoint], pick: fn(&SweepPoint) -> f64| v.iter().map(|p| (p.angle_rad.to_degrees(), pick(p))).collect::<Vec<_>>();
        let chart = LineChart::new(
            format!("Strehl ratio across the field, lens at ({:.2}, {:.2}) mm", self.lens_centre_m[0] * 1e3, self.lens_centre_m[1] * 1e3),
            "field angle along the lens's radial direction (deg)",
            "peak Strehl ratio",
        )
        .with(Series::line_points("hyperbolic (paper)", deg(&self.sweep, |p| p.strehl_before)))
        .with(Series::line_points("optimised", deg(&self.sweep, |p| p.strehl_after)))
        .with(Series::dashed("goal 0.8", vec![(0.0, 0.8), (self.sweep.last().map_or(1.0, |p| p.angle_rad.to_degrees()), 0.8)]))
        .ranges(None, Some((0.0, 1.05)));
        files.extend(chart.save(&dir.join("strehl_field"))?);
        let end = self.sweep.last().map_or(1.0, |p| p.angle_rad.to_degrees());
        let chart = LineChart::new(
            format!("MTF at the panel's Nyquist frequency ({:.1} cycles/mm) across the field", self.mtf_frequency_per_m * 1e-3),
            "field angle along the lens's radial direction (deg)",
            "MTF",
        )
        .with(Series::line_points("hyperbolic, radial", deg(&self.sweep, |p| p.mtf_before[0])))
        .with(Series::line_points("hyperbolic, tangential", deg(&self.sweep, |p| p.mtf_before[1])))
        .with(Series::line_points("optimised, radial", deg(&self.sweep, |p| p.mtf_after[0])))
        .with(Series::line_points("optimised, tangential", deg(&self.sweep, |p| p.mtf_after[1])))
        .with(Series::dashed("diffraction limit, radial", vec![(0.0, self.mtf_limit[0]), (end, self.mtf_limit[0])]))
        .ranges(
            None,
            Some((
                0.0,
                (1.25
                    * self
                        .sweep
                        .iter()
                        .flat_map(|p| p.mtf_before.iter().chain(&p.mtf_after))
                        .chain(&self.mtf_limit)
                        .fold(0.05, |a: f64, &b| a.max(b)))
                .min(1.05),
            )),
        );
        files.extend(chart.save(&dir.join("mtf_field"))?);
        let half = self.cells as f64 * self.lattice_m / 2.0 * 1e6;
        let change = (&self.phase - &self.phase_before).mapv(|v| (v + std::f64::consts::PI).rem_euclid(TAU) - std::f64::consts::PI);
        let map = Heatmap::new("optimised phase less the hyperbolic phase", change, (-half, half), (-half, half)).labels(
            "x (um)",
            "y (um)",
            "phase change (rad)",
        );
        files.extend(map.save(&dir.join("phase_change"))?);
        self.files = files;
        let json = dir.join("design.json");
        crate::output::write_json(&json, self)?;
        self.files.push(json);
        Ok(())
    }
}

/// What `metaii design pillars` is asked for (SI units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PillarsRequest {
    /// System file or built-in name (`None`: paper-real).
    pub system: Option<String>,
    /// Pillar library CSV (`None`: the paper's cell by RCWA at the three wavelengths, as fig2's).
    pub library: Option<PathBuf>,
    /// Pillar levels: the set each cell chooses from, picked from the library by the nearest-phase rule (the
    /// paper's design, the goal's baseline, has [`PAPER_LEVELS`]).
    pub levels: usize,
    /// Largest number of accepted assignment steps.
    pub iterations: usize,
}

impl Default for PillarsRequest {
    fn default() -> Self {
        PillarsRequest { system: None, library: None, levels: 8, iterations: 30 }
    }
}

/// One accepted step of the pillar assignment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Switch {
    /// The mean efficiency after the step.
    pub value: f64,
    /// Cells switched by the step.
    pub switched: usize,
    /// Evaluations of the efficiencies so far.
    pub evaluations: usize,
}

/// One colour's focal efficiency before and after.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Colour {
    /// Wavelength, m.
    pub wavelength_m: f64,
    /// The focal plane, `f lambda_d / lambda`, m.
    pub focal_plane_m: f64,
    /// The iris radius, 1.5 times the paper's lens's FWHM there, m.
    pub iris_radius_m: f64,
    /// Power through the iris over the incident power, the paper's design (its 8 pillars by the nearest-phase
    /// rule).
    pub efficiency_paper: f64,
    /// The same, nearest-phase rule with the request's pillars (the assignment's start).
    pub efficiency_before: f64,
    /// The same, optimised assignment.
    pub efficiency_after: f64,
}

/// What `metaii design pillars` computed.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PillarsReport {
    /// The system file or built-in name.
    pub system: String,
    /// Where the pillar set came from.
    pub library: String,
    /// How each level got its pillar from the library (`[metasurface] pillar_rule`).
    pub rule: String,
    /// Pillar width per level, m.
    pub width_m: Vec<f64>,
    /// Lattice cells per side of the lens.
    pub cells: usize,
    /// The lattice constant, m.
    pub lattice_m: f64,
    /// The objective, defined.
    pub objective: String,
    /// Per colour.
    pub colours: Vec<Colour>,
    /// Levels of the paper's design (the goal's baseline).
    pub paper_levels: usize,
    /// Mean efficiency, the paper's design.
    pub mean_paper: f64,
    /// Mean efficiency, nearest-phase rule with the request's pillars.
    pub mean_before: f64,
    /// Mean efficiency, optimised.
    pub mean_after: f64,
    /// `mean_after / mean_before - 1`: the assignment's gain over its start.
    pub relative_gain: f64,
    /// `mean_after / mean_paper - 1`: the gain over the paper's design, which the goal is judged by.
    pub gain_over_paper: f64,
    /// How far any assignment from the same pillars could go, by the coherent on-axis proxy.
    pub bound: Bound,
    /// The goal (at least 10 % relative to the paper's design) and whether it is met.
    pub goal: String,
    /// Cells whose pillar changed.
    pub cells_changed: usize,
    /// Every accepted step.
    pub history: Vec<Switch>,
    /// Why the assignment stopped.
    pub stopped: String,
    /// The paper's design, the assignment's start and the optimised lens, each through fig2's characterisation
    /// at each colour.
    pub fig2: Vec<Fig2Row>,
    /// The ideal lens, the paper's design and the optimised lens in the view chain: the paper's focus-cue scene
    /// in white through the array (empty, with a warning, for a system with no virtual central depth plane).
    pub view: Vec<ViewRow>,
    /// Seconds of the pillar library (RCWA or the CSV).
    pub library_s: f64,
    /// Seconds of the assignment.
    pub ascent_s: f64,
    /// Seconds of the fig2 characterisations.
    pub fig2_s: f64,
    /// Seconds of the view chain.
    pub view_s: f64,
    /// Seconds of the whole run.
    pub total_s: f64,
    /// Conditions that make the result doubtful.
    pub warnings: Vec<String>,
    /// Files written by [`PillarsReport::write`].
    pub files: Vec<PathBuf>,
    /// The optimised lens's layout, written as `design.gds` by [`PillarsReport::write`].
    pub gds: crate::bifocal::Gds,
    /// The layout behind `gds` (not in the JSON).
    #[serde(skip)]
    pub layout: Option<std::sync::Arc<metalens_layout::layout::Layout>>,
    /// The view chain's retinal luminance of the whole scene per lens, the eye on the near and on the far glyph
    /// (not in the JSON).
    #[serde(skip)]
    pub pictures: Vec<(String, Array2<f64>)>,
    /// The retina's half field of `pictures`, rad (not in the JSON).
    #[serde(skip)]
    pub half_field: f64,
    /// The optimised level of every cell (255 outside the aperture), row 0 at the bottom (not in the JSON).
    #[serde(skip)]
    pub pillar_levels: Array2<u8>,
    /// The nearest-phase level of every cell (not in the JSON).
    #[serde(skip)]
    pub pillar_levels_before: Array2<u8>,
}

/// One lens of `metaii design pillars` at one colour, or of `metaii design field` at the design wavelength, by
/// fig2's characterisation
/// (`metalens_sim::analysis::lens::characterise`, its default settings but for the axial scan, one paraxial depth
/// of focus either side of the colour's first-order focus: the focus found on the axis, its spot and both
/// efficiency definitions of docs/fig2.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fig2Row {
    /// For `design pillars`: `paper` (the paper's design), `start` (the nearest-phase rule with the request's
    /// pillars) or `optimised`. For `design field`: `hyperbolic`, `optimised`, `hyperbolic-pillars` or
    /// `optimised-pillars` ([`FieldReport::fig2`]).
    pub lens: String,
    /// Wavelength, m.
    pub wavelength_m: f64,
    /// The focus found on the axis, m.
    pub focal_length_m: f64,
    /// The focal spot's FWHM along x, m.
    pub fwhm_m: f64,
    /// Strehl ratio against the ideal lens of the same aperture.
    pub strehl: f64,
    /// Power through an iris of diameter 3 FWHM over the incident power (fig2's `efficiency_iris`).
    pub efficiency_iris: Option<f64>,
    /// Power within a circle of radius 3 FWHM over the incident power (fig2's `efficiency`).
    pub efficiency_circle: Option<f64>,
}

impl Fig2Row {
    /// The row's measures for the designs' text output: focus, FWHM, Strehl ratio and the iris efficiency.
    fn measures(&self) -> String {
        format!(
            "f {:.4} mm, FWHM {:.2} um, Strehl {:.3}, efficiency {}",
            self.focal_length_m * 1e3,
            self.fwhm_m * 1e6,
            self.strehl,
            self.efficiency_iris.map_or("-".into(), |e| format!("{e:.4}"))
        )
    }
}

/// A level map of `lens` with `set`'s transmissions at `w`, as a per-cell lens through fig2's characterisation
/// (the ideal lens without one).
fn characterised(
    name: &str,
    design: &LensDesign,
    lens: &Lens,
    levels: Option<(&Array2<u8>, &metalens_sim::design::PillarSet)>,
    w: f64,
    plans: &Plans,
) -> Result<(Fig2Row, LensReport)> {
    let cells = match levels {
        Some((levels, set)) => {
            let t = set.at(w).map_err(bad_input)?;
            Some(lens.cells_of(levels).mapv(|l| if l == OUTSIDE { Complex64::new(0.0, 0.0) } else { t[l as usize] }))
        }
        None => None,
    };
    characterised_cells(name, design, lens, cells, w, (0.0, 0.0), plans)
}

/// A transmission per cell of `lens` (its `cells x cells` aperture square, zero outside the aperture) at `w`
/// through fig2's characterisation, or the ideal lens for `None`, lit from the field point of direction sines
/// `field` (`(0, 0)`: on axis; off axis measured along the chief ray, as `metaii fig2 --field-angle`).
#[allow(clippy::too_many_arguments)]
fn characterised_cells(
    name: &str,
    design: &LensDesign,
    lens: &Lens,
    cells: Option<Array2<Complex64>>,
    w: f64,
    field: (f64, f64),
    plans: &Plans,
) -> Result<(Fig2Row, LensReport)> {
    use metalens_sim::analysis::lens::{Settings, characterise};
    let model = match cells {
        Some(t) => {
            let map = metalens_sim::design::CellMap { wavelength: w, first: (lens.i0, lens.i0), t };
            LensDesign { model: PhaseModel::Cells(std::sync::Arc::new(map)), ..design.clone() }
        }
        None => LensDesign { model: PhaseModel::Ideal, ..design.clone() },
    };
    // The axial scan over one paraxial depth of focus either side of the colour's first-order focus (fig2's
    // default is two, with 401 samples): the half-maximum points are at about half a depth of focus, and the
    // narrower scan keeps the window the wrapped phase's wide orders need small for short-focus test lenses.
    let (f1, a) = (design.focal_length_at(w), design.width / 2.0);
    let dof = 1.77 * w * (f1 / a).powi(2);
    let settings = Settings { z_range: Some(((f1 - dof).max(0.1 * f1), f1 + dof)), nz: 201, field, ..Settings::default() };
    let r = characterise(&model, w, None, &settings, plans).map_err(failed)?;
    let row = Fig2Row {
        lens: name.into(),
        wavelength_m: w,
        focal_length_m: r.focal_length,
        fwhm_m: r.fwhm_x,
        strehl: r.strehl,
        efficiency_iris: r.efficiency_iris,
        efficiency_circle: r.efficiency,
    };
    Ok((row, r))
}

/// One lens of `metaii design pillars` in the view chain: the paper's focus-cue scene with its two glyphs in
/// white, imaged by ii-view through the whole array with the lens's focal plane at each colour (fig2's
/// characterisation, [`Fig2Row`]) as that channel's kernel, dimmed by its efficiency against the ideal lens's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewRow {
    /// `ideal` (the ideal lens by the same route, the reference), `paper` or `optimised`.
    pub lens: String,
    /// Per channel (R, G, B): the kernel's power, the lens's efficiency within the 3 FWHM circle over the ideal
    /// lens's (1 for the ideal).
    pub kernel_power: [f64; 3],
    /// Per channel (R, G, B): the retinal light of the near glyph with the eye on it, over the ideal lens's.
    pub retinal_light: [f64; 3],
    /// The near glyph's sharpness with the eye on it (its gradient energy over its pinhole image's, as
    /// `metaii focus-cue` reports it).
    pub sharpness_near: f64,
    /// The focus-cue ratio with the eye on the near glyph: its sharpness over the far glyph's.
    pub cue_ratio_near: f64,
    /// The focus-cue ratio with the eye on the far glyph.
    pub cue_ratio_far: f64,
}

/// Retinal samples per side of [`ViewRow`]'s images, over 1.4 times the system's field of view.
pub const VIEW_RETINA: usize = 256;

/// The lenses in the view chain ([`ViewRow`]), the ideal first: `lenses` holds each lens's name and its
/// characterisation at each colour. Refused where a lens at a colour has no virtual central depth plane (it
/// focuses inside the gap, so that there is no display to view) or no measured efficiency; the caller turns a
/// refusal into a warning. Also returns the pictures (per lens, the whole scene's retinal luminance with the eye on each glyph) and the
/// retina's half field.
fn through_view(sys: &ii_render::system::System, lenses: &[(&str, Vec<LensReport>)]) -> Result<ViewChain> {
    use crate::bifocal::kernel;
    use ii_view::image::{ChannelPsf, PsfModel, ViewOptions};
    let ideal = &lenses[0].1;
    let mut opts = view_options(sys)?;
    let mut w: Vec<f64> = ideal.iter().map(|r| r.wavelength).collect();
    w.sort_by(|a, b| b.total_cmp(a));
    opts.wavelengths = w.try_into().map_err(|_| failed("the view chain needs three colours"))?;
    // The paper's glyphs in white: every colour's kernel is exercised (the paper's photographs are green).
    let glyphs = paper_glyphs(sys, true)?;
    let mut cases = Vec::new();
    for (name, reports) in lenses {
        let mut channels = Vec::new();
        let mut power = [1.0; 3];
        for (r, ri) in reports.iter().zip(ideal) {
            let psf = kernel(sys, r, ri, format!("design pillars, {name} lens at {:.0} nm", r.wavelength * 1e9))?;
            let ch = opts.wavelengths.iter().position(|&l| l == r.wavelength).expect("the channels are these wavelengths");
            power[ch] = psf.power.ok_or_else(|| {
                failed(format!(
                    "the {name} lens's efficiency at {:.0} nm is not measured (its 3 FWHM circle leaves the focal-plane window)",
                    r.wavelength * 1e9
                ))
            })?;
            channels.push(ChannelPsf { wavelength: r.wavelength, focal: psf, focal_length: r.focal_length });
        }
        cases.push((name.to_string(), ViewOptions { psf: PsfModel::PerChannel(channels), ..opts.clone() }, power));
    }
    view_cases(sys, &glyphs, &cases, true)
}

/// The view chain of a field-corrected corner lens: the paper's (green) glyphs seen with every lens's on-axis
/// wave kernel, then for each of `corners` (name, the lens's focal-plane PSF at its chief ray, designed for the
/// array's `(+x, +y)` corner) with that PSF at the four corner lenses, mirrored to each. Other lenses keep the
/// on-axis kernel. The PSF's x and y are taken as the retina's (a mirror image of the kernel changes the glyph
/// sharpness little: it is gradient energy).
fn field_view(sys: &ii_render::system::System, corners: &[(&str, ii_view::psf::FocalPsf)]) -> Result<Vec<ViewRow>> {
    use ii_view::image::{LensPsf, PsfModel, ViewOptions};
    let opts = view_options(sys)?;
    let [mx, my] = sys.lens_count;
    if mx == 1 || my == 1 {
        return Err(failed("the view chain needs an array with four distinct corner lenses"));
    }
    let mut cases = vec![("on-axis kernel, every lens".to_string(), opts.clone(), [1.0; 3])];
    for (name, psf) in corners {
        let mut lens_psfs = Vec::new();
        for (a, flip_x) in [(mx - 1, false), (0, true)] {
            for (b, flip_y) in [(my - 1, false), (0, true)] {
                let mut data = psf.data.clone();
                if flip_x {
                    data.invert_axis(ndarray::Axis(1));
                }
                if flip_y {
                    data.invert_axis(ndarray::Axis(0));
                }
                let focal = ii_view::psf::FocalPsf { data, ..psf.clone() };
                lens_psfs.push(LensPsf { lens: [a, b], psf: PsfModel::Measured(focal) });
            }
        }
        cases.push((name.to_string(), ViewOptions { lens_psfs, ..opts.clone() }, [1.0; 3]));
    }
    Ok(view_cases(sys, &paper_glyphs(sys, false)?, &cases, false)?.0)
}

/// The view chain's options: the default kernels and colours, [`VIEW_RETINA`] samples over the default field.
fn view_options(sys: &ii_render::system::System) -> Result<ii_view::image::ViewOptions> {
    let mut opts = ii_view::image::ViewOptions::default_for(sys).map_err(bad_input)?;
    opts.retina = ii_view::eye::Retina::spanning(VIEW_RETINA, opts.retina.half_field() * 2.0).map_err(bad_input)?;
    Ok(opts)
}

/// The paper's two focus-cue glyphs (near, far), in white if `white` (every colour's kernel counts), else as
/// the scene has them (green).
fn paper_glyphs(sys: &ii_render::system::System, white: bool) -> Result<Vec<ii_render::scene::Layer>> {
    let scene = crate::input::builtin_scene("paper-real", sys)?;
    let glyphs: Vec<ii_render::scene::Layer> = if white {
        scene
            .layers
            .iter()
            .map(|l| {
                let rgb = l.rgb.iter().map(|p| [p[0].max(p[1]).max(p[2]); 3]).collect();
                ii_render::scene::Layer::new(l.z, l.pitch, l.width, l.height, rgb, format!("{} in white", l.source)).map_err(failed)
            })
            .collect::<Result<_>>()?
    } else {
        scene.layers
    };
    if glyphs.len() != 2 {
        return Err(failed("the paper-real scene should hold two glyphs"));
    }
    Ok(glyphs)
}

/// The glyph experiment of [`through_view`] for each case (name, view options, kernel power per channel), the
/// first the reference of the retinal light; the whole scene's pictures too if `pictures_too`.
fn view_cases(
    sys: &ii_render::system::System,
    glyphs: &[ii_render::scene::Layer],
    cases: &[(String, ii_view::image::ViewOptions, [f64; 3])],
    pictures_too: bool,
) -> Result<ViewChain> {
    use crate::bifocal::Experiment;
    use ii_view::eye::Eye;
    use ii_view::focus::{glyph_metrics_of, render_eia};
    use ii_view::multiplex::Part;
    let eias = [render_eia(sys, vec![glyphs[0].clone()]).map_err(failed)?, render_eia(sys, vec![glyphs[1].clone()]).map_err(failed)?];
    let exp = Experiment { glyphs, single_eias: &eias, base: sys };
    let both = render_eia(sys, glyphs.to_vec()).map_err(failed)?;
    let mut rows = Vec::new();
    let mut pictures = Vec::new();
    let mut ideal_light = [0.0; 3];
    let retina = cases.first().map(|c| c.1.retina).ok_or_else(|| failed("the view chain needs a case"))?;
    for (name, options, power) in cases {
        let part = Part { system: sys.clone(), options: options.clone(), weight: 1.0 };
        let g = exp.images(&part)?;
        let (cue_near, cue_far) = exp.ratios(&g, &g, &retina)?;
        for (e, glyph) in glyphs.iter().enumerate().filter(|_| pictures_too) {
            let eye = Eye::of_system(sys, glyph.z);
            let img =
                ii_view::multiplex::Multiplexed::new(std::slice::from_ref(&part), &eye).map_err(failed)?.image(&both).map_err(bad_input)?;
            pictures.push((format!("{name}, eye on the {} glyph ({:.2} mm)", ["near", "far"][e], glyph.z * 1e3), img.luminance() / 3.0));
        }
        let near = &g[0][0];
        let light: [f64; 3] = std::array::from_fn(|ch| near.data.index_axis(ndarray::Axis(0), ch).sum());
        if rows.is_empty() {
            ideal_light = light;
        }
        let eye = Eye::of_system(sys, glyphs[0].z);
        rows.push(ViewRow {
            lens: name.to_string(),
            kernel_power: *power,
            // A channel the scene does not light stays 0 (not 0 / 0).
            retinal_light: std::array::from_fn(|ch| if ideal_light[ch] > 0.0 { light[ch] / ideal_light[ch] } else { 0.0 }),
            sharpness_near: glyph_metrics_of(&near.luminance(), &glyphs[0], &eye, &retina).sharpness,
            cue_ratio_near: cue_near,
            cue_ratio_far: cue_far,
        });
    }
    Ok((rows, pictures, retina.half_field()))
}

/// [`through_view`]'s rows, pictures and half field.
type ViewChain = (Vec<ViewRow>, Vec<(String, Array2<f64>)>, f64);

/// The levels of the paper's pillar set: the baseline of the RGB goal.
pub const PAPER_LEVELS: usize = 8;

/// Bins of the design delay (mod 2 pi) of the phase-bin proxy.
const PROXY_BINS: usize = 720;

/// The coherent on-axis proxy of a pillar assignment and its optimum over the same pillars.
///
/// The proxy of a lens at one colour is `|sum_j a_j t(p_j) e^{-i phi_j}|^2 / (sum_j a_j)^2`: the field at the
/// focus relative to the ideal lens's, with `phi_j` the design delay of cell `j`. A paraxial diffractive lens
/// wants the same wrapped delay at every colour, each colour's focus `f lambda_d / lambda` away, and a constant
/// phase per colour is free, so the proxy depends on the assignment only through the pillar chosen for each
/// delay. Over [`PROXY_BINS`] bins of the delay (weighted by the aperture) its maximum over all assignments is
/// found by alternating the per-bin choice with the colours' phases and weights (the sums' own), from 64
/// starts. That optimum bounds what any assignment of the same pillars reaches by this proxy; the iris
/// efficiency follows it closely (docs/design.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bound {
    /// The proxy's mean over the colours: the nearest-phase rule (the assignment's start).
    pub start: f64,
    /// The same, the optimised assignment.
    pub after: f64,
    /// The same, the best assignment of delay bins to the pillars.
    pub optimum: f64,
    /// `optimum / start - 1`.
    pub gain_bound: f64,
    /// Per colour, the optimum's proxy.
    pub optimum_per_colour: Vec<f64>,
}

/// The lens's cells binned by design delay mod 2 pi, weighted by their amplitude.
struct PhaseBins {
    weight: Vec<f64>,
}

impl PhaseBins {
    fn new(lens: &Lens, phase: &Array2<f64>, bins: usize) -> Self {
        let mut weight = vec![0.0; bins];
        for (&a, &p) in lens.amplitude.iter().zip(phase) {
            if a > 0.0 {
                weight[bin_of(p, bins)] += a;
            }
        }
        let total: f64 = weight.iter().sum();
        weight.iter_mut().for_each(|w| *w /= total);
        PhaseBins { weight }
    }

    /// The bin centres' `e^{-i phi}`.
    fn rotors(&self) -> Vec<Complex64> {
        let n = self.weight.len();
        (0..n).map(|b| Complex64::from_polar(1.0, -TAU * (b as f64 + 0.5) / n as f64)).collect()
    }

    /// Per colour, the bins' sum for a choice of pillar per bin.
    fn sums(&self, ts: &[&[Complex64]], choice: &[usize]) -> Vec<Complex64> {
        let e = self.rotors();
        ts.iter().map(|t| self.weight.iter().zip(&e).zip(choice).map(|((&w, &e), &p)| w * t[p] * e).sum()).collect()
    }

    /// The best choice of pillar per bin for the mean proxy, from 64 starts of the colours' phases.
    fn optimum(&self, ts: &[&[Complex64]]) -> Vec<f64> {
        let (e, levels) = (self.rotors(), ts[0].len());
        let mut best = vec![0.0; ts.len()];
        for start in 0..64 {
            // Colour k's starting phase: a lattice over the first two colours' phases relative to the last.
            let mut dir: Vec<Complex64> = (0..ts.len())
                .map(|k| match k {
                    0 => Complex64::from_polar(1.0, TAU * (start % 8) as f64 / 8.0),
                    1 => Complex64::from_polar(1.0, TAU * (start / 8) as f64 / 8.0),
                    _ => Complex64::new(1.0, 0.0),
                })
                .collect();
            let mut choice = vec![usize::MAX; self.weight.len()];
            for _ in 0..200 {
                let next: Vec<usize> = e
                    .iter()
                    .map(|&e| {
                        let score = |p: usize| ts.iter().zip(&dir).map(|(t, d)| (d.conj() * t[p] * e).re).sum::<f64>();
                        (0..levels).max_by(|&a, &b| score(a).total_cmp(&score(b))).expect("at least one level")
                    })
                    .collect();
                if next == choice {
                    break;
                }
                choice = next;
                // The colours' directions become their sums: each step raises sum |S_k|^2.
                dir = self.sums(ts, &choice);
            }
            let v: Vec<f64> = self.sums(ts, &choice).iter().map(|s| s.norm_sqr()).collect();
            if v.iter().sum::<f64>() > best.iter().sum::<f64>() {
                best = v;
            }
        }
        best
    }

    /// The bound: the proxy of the start and the optimised level maps (cell by cell, exact) and the bins'
    /// optimum.
    fn bound(&self, ts: &[&[Complex64]], lens: &Lens, phase: &Array2<f64>, (start, after): (&Array2<u8>, &Array2<u8>)) -> Bound {
        let exact = |levels: &Array2<u8>| -> f64 {
            let mut sums = vec![Complex64::new(0.0, 0.0); ts.len()];
            let mut total = 0.0;
            for ((&a, &p), &l) in lens.amplitude.iter().zip(phase).zip(levels) {
                if a > 0.0 && l != OUTSIDE {
                    let e = Complex64::from_polar(a, -p);
                    for (s, t) in sums.iter_mut().zip(ts) {
                        *s += t[l as usize] * e;
                    }
                    total += a;
                }
            }
            sums.iter().map(|s| s.norm_sqr() / (total * total)).sum::<f64>() / ts.len() as f64
        };
        let optimum_per_colour = self.optimum(ts);
        let optimum = optimum_per_colour.iter().sum::<f64>() / ts.len() as f64;
        let start = exact(start);
        Bound { start, after: exact(after), optimum, gain_bound: optimum / start - 1.0, optimum_per_colour }
    }
}

/// The bin of a delay, mod 2 pi.
fn bin_of(phi: f64, bins: usize) -> usize {
    ((phi.rem_euclid(TAU) / TAU * bins as f64) as usize).min(bins - 1)
}

/// One colour's iris objective and the level transmissions there.
struct ColourModel {
    wavelength: f64,
    z: f64,
    objective: FocalObjective,
    t: Vec<Complex64>,
    radius: f64,
}

impl ColourModel {
    fn field(&self, lens: &Lens, levels: &Array2<u8>) -> Result<Field> {
        let data = ndarray::Zip::from(&lens.amplitude)
            .and(levels)
            .map_collect(|&a, &l| if l == OUTSIDE { Complex64::new(0.0, 0.0) } else { self.t[l as usize] * a });
        Field::new(data, lens.grid, self.wavelength).map_err(failed)
    }
}

/// Choose every cell's pillar for the mean RGB focal efficiency (writes nothing; [`PillarsReport::write`] does).
///
/// The objective is the mean over 460, 547 and 630 nm of the power through an iris of diameter 3 FWHM (the
/// nearest-phase lens's FWHM at each colour's focal plane `f lambda_d / lambda`) over the incident power. Each
/// step takes every cell's best switch by its first-order gain, `2 Re sum conj(b_j) dt_j dA` per colour from one
/// backward propagation each (`FocalObjective::adjoint_field`), and applies the largest gains: a fraction of the
/// cells with a positive gain, halved when the objective does not rise, grown by half when it does. Accepted
/// steps therefore raise the objective strictly.
pub fn pillars(req: &PillarsRequest, ctx: &Context) -> Result<PillarsReport> {
    let t0 = Instant::now();
    if !(2..=254).contains(&req.levels) {
        return Err(bad_input(format!("--levels: expected 2 to 254, got {}", req.levels)));
    }
    if req.iterations > 1000 {
        return Err(bad_input(format!("--iterations: expected at most 1000, got {}", req.iterations)));
    }
    let (sys, source) = load_system(req.system.as_deref(), "paper-real")?;
    let wavelengths = ii_render::system::paper::WAVELENGTHS.to_vec();
    let design = lens_of(&sys, PhaseModel::Ideal);
    design.validate().map_err(bad_input)?;
    let (lens, phase0, level0) = lattice_lens(&design, req.levels, "design pillars", ctx)?;
    let n = lens.grid.nx;
    let fft_s = padded_fft_s(n, ctx);
    // Plus the twelve characterisations of fig2's code and the view chain, about a thread-second each.
    let checks = 13.0 / crate::work::threads(ctx.parallelism);
    crate::work::check("design pillars", (req.iterations as f64 * 1.5 + 4.0) * 3.0 * 4.0 * fft_s + checks, ctx.max_time)?;
    let tl = Instant::now();
    let f2 = crate::fig2::Request { system: req.system.clone(), library: req.library.clone(), levels: req.levels, ..Default::default() };
    let (curves, from, _) = crate::fig2::library_curves(&f2, &sys, &wavelengths, ctx)?;
    let (set, info) = crate::fig2::set_of(&curves, from.clone(), &sys, req.levels, &wavelengths)?;
    // The paper's design, the goal's baseline: its 8 levels by the system's rule (the paper's: nearest phase),
    // from the same library.
    let (paper_set, _) = crate::fig2::set_of(&curves, from, &sys, PAPER_LEVELS, &wavelengths)?;
    let paper_level =
        if req.levels == PAPER_LEVELS { level0.clone() } else { lattice_lens(&design, PAPER_LEVELS, "design pillars", ctx)?.2 };
    let library_s = tl.elapsed().as_secs_f64();
    let plans = Plans::new(ctx.parallelism);
    let incident: f64 = lens.amplitude.sum() * lens.grid.dx * lens.grid.dy;

    // Each colour's iris: 1.5 FWHM of the paper's lens's x cut through the window's centre (the axis), so that
    // every lens compared is measured through the same irises.
    let mut colours = Vec::new();
    let mut paper = Vec::new();
    for &w in &wavelengths {
        let z = design.focal_length_at(w);
        let p = ShiftedAngularSpectrum::new(2, (0.0, 0.0), lens.centre);
        let t8 = paper_set.at(w).map_err(bad_input)?.to_vec();
        let mut model =
            ColourModel { wavelength: w, z, objective: FocalObjective::iris(p, z, lens.grid, (0.0, 0.0), 0.0), t: t8, radius: 0.0 };
        let y = p.propagate(&model.field(&lens, &paper_level)?, z, &plans).map_err(failed)?;
        let row: Vec<f64> = y.data.row(n / 2).iter().map(|v| v.norm_sqr()).collect();
        let xs = lens.grid.xs();
        let fwhm = metalens_sim::analysis::fwhm(&xs, &row)
            .ok_or_else(|| failed(format!("design pillars: no half-maximum width of the focal spot at {:.0} nm", w * 1e9)))?;
        model.radius = 1.5 * fwhm;
        model.objective = FocalObjective::iris(p, z, lens.grid, (0.0, 0.0), model.radius);
        paper.push(model.objective.value_of(&y) / incident);
        model.t = set.at(w).map_err(bad_input)?.to_vec();
        let y = if req.levels == PAPER_LEVELS { y } else { p.propagate(&model.field(&lens, &level0)?, z, &plans).map_err(failed)? };
        colours.push((model, y));
    }
    let (colours, focal): (Vec<ColourModel>, Vec<Field>) = colours.into_iter().unzip();
    let m = colours.len() as f64;
    // Each colour's focal field of an assignment (one forward propagation each), its efficiencies, and the
    // adjoint fields from focal fields already computed (one backward propagation each).
    let focal_fields = |levels: &Array2<u8>| -> Result<Vec<Field>> {
        colours.iter().map(|c| c.objective.focal_field(&c.field(&lens, levels)?, &plans).map_err(failed)).collect()
    };
    let efficiencies = |ys: &[Field]| -> Vec<f64> { colours.iter().zip(ys).map(|(c, y)| c.objective.value_of(y) / incident).collect() };
    let adjoints = |ys: Vec<Field>| -> Result<Vec<Field>> {
        colours.iter().zip(ys).map(|(c, y)| c.objective.adjoint_of(y, &plans).map_err(failed)).collect()
    };

    let ta = Instant::now();
    ctx.progress.begin("design pillars: assignment steps", req.iterations as u64);
    let before = efficiencies(&focal);
    let mut current = level0.clone();
    let mut effs = before.clone();
    let mut bs = adjoints(focal)?;
    let mut value = effs.iter().sum::<f64>() / m;
    let (mut fraction, mut evaluations, mut small) = (0.05_f64, 1, 0);
    let mut history = Vec::new();
    let da = lens.grid.dx * lens.grid.dy;
    let stopped = 'run: loop {
        if history.len() >= req.iterations {
            break format!("{} steps taken (the limit)", req.iterations);
        }
        // Every cell's best switch by its first-order gain, summed over the colours.
        let mut candidates: Vec<(f64, (usize, usize), u8)> = Vec::new();
        for ((r, c), &k) in current.indexed_iter() {
            if k == OUTSIDE {
                continue;
            }
            let mut best = (0.0, k);
            for l in 0..req.levels {
                if l == k as usize {
                    continue;
                }
                let g: f64 =
                    colours.iter().zip(&bs).map(|(col, b)| 2.0 * (b.data[[r, c]].conj() * (col.t[l] - col.t[k as usize])).re).sum::<f64>()
                        * da
                        / (incident * m);
                if g > best.0 {
                    best = (g, l as u8);
                }
            }
            if best.0 > 0.0 {
                candidates.push((best.0, (r, c), best.1));
            }
        }
        if candidates.is_empty() {
            break "no cell's switch has a positive first-order gain".to_string();
        }
        candidates.sort_by(|a, b| b.0.total_cmp(&a.0));
        loop {
            let take = ((candidates.len() as f64 * fraction).ceil() as usize).clamp(1, candidates.len());
            let mut trial = current.clone();
            for &(_, cell, l) in &candidates[..take] {
                trial[cell] = l;
            }
            let ys = focal_fields(&trial)?;
            let e = efficiencies(&ys);
            evaluations += 1;
            let v = e.iter().sum::<f64>() / m;
            if v > value {
                let gain = (v - value) / value;
                current = trial;
                effs = e;
                bs = adjoints(ys)?;
                value = v;
                history.push(Switch { value, switched: take, evaluations });
                ctx.progress.advance(1);
                fraction = (fraction * 1.5).min(1.0);
                small = if gain < 1e-5 { small + 1 } else { 0 };
                if small == 3 {
                    break 'run "three steps in a row raised the mean efficiency by less than 1e-5 of its value".to_string();
                }
                continue 'run;
            }
            if take == 1 {
                break 'run "not even the best single switch raises the mean efficiency".to_string();
            }
            fraction /= 2.0;
        }
    };
    ctx.progress.end();
    let ascent_s = ta.elapsed().as_secs_f64();
    let mean_before = before.iter().sum::<f64>() / m;
    let mean_after = effs.iter().sum::<f64>() / m;
    let mean_paper = paper.iter().sum::<f64>() / m;
    let relative_gain = mean_after / mean_before - 1.0;
    let gain_over_paper = mean_after / mean_paper - 1.0;
    let ts: Vec<&[Complex64]> = colours.iter().map(|c| c.t.as_slice()).collect();
    let bound = PhaseBins::new(&lens, &phase0, PROXY_BINS).bound(&ts, &lens, &phase0, (&level0, &current));
    let goal = if gain_over_paper >= 0.1 {
        format!(
            "met: the mean RGB efficiency is {:.1} % above the paper's design (>= 10 %), {:+.1} % over the {} rule with the same {} pillars",
            gain_over_paper * 100.0,
            relative_gain * 100.0,
            info.rule,
            req.levels
        )
    } else {
        format!(
            "not met: the mean RGB efficiency is {:.1} % above the paper's design (< 10 %) with {} pillars to choose from ({}); the phase-bin optimum of that set is {:+.1} % over its {} rule",
            gain_over_paper * 100.0,
            req.levels,
            stopped,
            info.rule,
            bound.gain_bound * 100.0
        )
    };
    let cells_changed = current.iter().zip(level0.iter()).filter(|(a, b)| a != b).count();
    // The three lenses through fig2's characterisation at each colour, the code `metaii fig2` runs.
    let tf = Instant::now();
    let mut fig2: Vec<Fig2Row> = Vec::new();
    let mut reports: Vec<(&str, Vec<LensReport>)> = Vec::new();
    let lenses = [
        ("ideal", None),
        ("paper", Some((&paper_level, &paper_set))),
        ("start", Some((&level0, &set))),
        ("optimised", Some((&current, &set))),
    ];
    for (name, levels) in lenses {
        // At the paper's levels the start is the paper's design: its rows are the paper's, renamed.
        if name == "start" && req.levels == PAPER_LEVELS {
            let paper: Vec<Fig2Row> =
                fig2.iter().filter(|r| r.lens == "paper").map(|r| Fig2Row { lens: name.into(), ..r.clone() }).collect();
            fig2.extend(paper);
            continue;
        }
        let mut per = Vec::new();
        for &w in &wavelengths {
            let (row, r) = characterised(name, &design, &lens, levels, w, &plans)?;
            // The ideal lens is the view chain's reference, not a design: its rows are not reported.
            if levels.is_some() {
                fig2.push(row);
            }
            per.push(r);
        }
        if name != "start" {
            reports.push((name, per));
        }
    }
    let fig2_s = tf.elapsed().as_secs_f64();
    // The ideal, the paper's and the optimised lens in the view chain.
    let tv = Instant::now();
    let mut warnings = Vec::new();
    // A system the view chain cannot image (a scene that does not fit it, say) loses the chain, not the design.
    let (view, pictures, half_field) = through_view(&sys, &reports).unwrap_or_else(|e| {
        warnings.push(format!("view chain skipped: {e}"));
        (Vec::new(), Vec::new(), 0.0)
    });
    let view_s = tv.elapsed().as_secs_f64();
    let pillar_levels = lens.cells_of(&current);
    let map = metalens_layout::layout::LensCells { i0: lens.i0, n: lens.cells, levels: pillar_levels.iter().copied().collect() };
    let (layout, gds) = crate::bifocal::lay_out(&sys, set.widths.clone(), None, map)?;
    Ok(PillarsReport {
        system: source,
        library: info.source,
        rule: info.rule,
        width_m: set.widths.clone(),
        cells: lens.cells,
        lattice_m: sys.lattice,
        objective: "mean over 460, 547 and 630 nm of the power through an iris of diameter 3 FWHM (the nearest-phase lens's, at f lambda_d / lambda) over the incident power".into(),
        colours: colours
            .iter()
            .zip(before.iter().zip(&effs).zip(&paper))
            .map(|(c, ((b, a), p))| Colour {
                wavelength_m: c.wavelength,
                focal_plane_m: c.z,
                iris_radius_m: c.radius,
                efficiency_paper: *p,
                efficiency_before: *b,
                efficiency_after: *a,
            })
            .collect(),
        paper_levels: PAPER_LEVELS,
        mean_paper,
        mean_before,
        mean_after,
        relative_gain,
        gain_over_paper,
        bound,
        goal,
        cells_changed,
        history,
        stopped,
        fig2,
        view,
        library_s,
        ascent_s,
        fig2_s,
        view_s,
        pictures,
        half_field,
        total_s: t0.elapsed().as_secs_f64(),
        warnings,
        files: Vec::new(),
        gds,
        layout: Some(std::sync::Arc::new(layout)),
        pillar_levels,
        pillar_levels_before: lens.cells_of(&level0),
    })
}

impl PillarsReport {
    /// The assignment's start, by the set's rule: "nearest phase" (the paper's) or "in-phase rule".
    fn start(&self) -> &'static str {
        if self.rule == "in-phase" { "in-phase rule" } else { "nearest phase" }
    }

    /// What `metaii design pillars` prints.
    pub fn text(&self) -> String {
        let mut s = format!("RGB-aware pillars, {} x {} cells, {} levels ({})\n", self.cells, self.cells, self.width_m.len(), self.library);
        for c in &self.colours {
            s += &format!(
                "  {:.0} nm: efficiency (iris of diameter 3 FWHM) paper's {:.4}, {} {:.4} -> {:.4}\n",
                c.wavelength_m * 1e9,
                c.efficiency_paper,
                self.start(),
                c.efficiency_before,
                c.efficiency_after
            );
        }
        s += &format!(
            "mean {:.4} -> {:.4} ({:+.1} %; {:+.1} % over the paper's {} pillars, {:.4}), {} cells changed, {} steps in {:.1} s: {}\n",
            self.mean_before,
            self.mean_after,
            self.relative_gain * 100.0,
            self.gain_over_paper * 100.0,
            self.paper_levels,
            self.mean_paper,
            self.cells_changed,
            self.history.len(),
            self.ascent_s,
            self.stopped
        );
        s += &format!(
            "on-axis proxy: {} {:.4}, optimised {:.4}, phase-bin optimum {:.4} ({:+.1} %)\n",
            self.start(),
            self.bound.start,
            self.bound.after,
            self.bound.optimum,
            self.bound.gain_bound * 100.0
        );
        s += "fig2 (focus found, FWHM, Strehl ratio, efficiency through the iris of diameter 3 FWHM):\n";
        for r in &self.fig2 {
            s += &format!("  {:9} {:.0} nm: {}\n", r.lens, r.wavelength_m * 1e9, r.measures());
        }
        if !self.view.is_empty() {
            s += "view chain (the paper's focus-cue glyphs in white; R, G, B over the ideal lens's):\n";
        }
        for v in &self.view {
            let three = |a: [f64; 3]| a.map(|x| format!("{x:.3}")).join(", ");
            s += &format!(
                "  {:9} kernel power {}, retinal light {}, near glyph sharpness {:.3}, cue ratios {:.2}, {:.2}\n",
                v.lens,
                three(v.kernel_power),
                three(v.retinal_light),
                v.sharpness_near,
                v.cue_ratio_near,
                v.cue_ratio_far
            );
        }
        for w in &self.warnings {
            s += &format!("warning: {w}\n");
        }
        s += &format!("goal {}", self.goal);
        s
    }

    /// Write `design.json`, `design.gds` (the array of optimised lenses, hierarchical GDSII),
    /// `pillar_levels.npy` and `pillar_levels_before.npy` (uint8 per cell, 255 outside, row 0 at the bottom),
    /// `history.csv`, `efficiency.png` and `retina.png` (the view chain's pictures, when it ran; each with its SVG) into `dir`.
    pub fn write(&mut self, dir: &Path) -> Result<()> {
        use optics_core::plot::{LineChart, Series};
        crate::output::out_dir(dir)?;
        let mut files = Vec::new();
        if let Some(layout) = &self.layout {
            files.push(crate::bifocal::write_gds(layout, &dir.join("design.gds"))?);
        }
        for (name, a) in [("pillar_levels.npy", &self.pillar_levels), ("pillar_levels_before.npy", &self.pillar_levels_before)] {
            let p = dir.join(name);
            optics_core::io::write_npy(&p, a)?;
            files.push(p);
        }
        files.push(crate::output::write_csv(
            &dir.join("history.csv"),
            "step,mean_efficiency,cells_switched,evaluations",
            std::iter::once(vec![0.0, self.mean_before, 0.0, 1.0]).chain(
                self.history.iter().enumerate().map(|(k, h)| vec![(k + 1) as f64, h.value, h.switched as f64, h.evaluations as f64]),
            ),
        )?);
        let pts = |f: fn(&Colour) -> f64| self.colours.iter().map(|c| (c.wavelength_m * 1e9, f(c))).collect::<Vec<_>>();
        let mut chart = LineChart::new(
            "focal efficiency (iris of diameter 3 FWHM)",
            "wavelength (nm)",
            "efficiency (power through the iris / incident)",
        );
        if self.width_m.len() != self.paper_levels {
            chart = chart.with(Series::line_points(format!("paper's design (8 pillars, {})", self.start()), pts(|c| c.efficiency_paper)));
        }
        let chart = chart
            .with(Series::line_points(format!("{} rule, {} pillars", self.rule, self.width_m.len()), pts(|c| c.efficiency_before)))
            .with(Series::line_points(format!("RGB-aware assignment, {} pillars", self.width_m.len()), pts(|c| c.efficiency_after)))
            .ranges(Some((440.0, 650.0)), Some((0.0, 1.0)));
        files.extend(chart.save(&dir.join("efficiency"))?);
        if !self.pictures.is_empty() {
            let hf = self.half_field.to_degrees();
            let peak = self.pictures.iter().map(|(_, d)| d.iter().copied().fold(0.0, f64::max)).fold(0.0, f64::max);
            let grid = optics_core::plot::HeatmapGrid {
                title: "the paper's focus-cue glyphs in white, each lens's focal planes as the kernels".into(),
                panels: self.pictures.clone(),
                columns: 2,
                x_extent: (-hf, hf),
                y_extent: (-hf, hf),
                origin: optics_core::plot::Origin::Upper,
                x_label: "field angle x (deg)".into(),
                y_label: "field angle y (deg)".into(),
                value_label: "luminance (R + G + B) / 3: 1 for in-focus white at the ideal lens's efficiency".into(),
                colormap: optics_core::plot::Colormap::Gray,
                value_range: (0.0, peak.max(1e-9)),
                size: (1100, 1600),
            };
            files.extend(grid.save(&dir.join("retina"))?);
        }
        self.files = files;
        let json = dir.join("design.json");
        crate::output::write_json(&json, self)?;
        self.files.push(json);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small system: 4 x 4 lenses of 100 um, f = 1.2 mm at 547 nm, seen from 1 mm with a 0.5 mm pupil: the
    /// corner lens is seen at 12 deg from the pupil centre, far from the hyperbolic phase's on-axis optimum.
    fn small(dir: &Path) -> String {
        let text = std::fs::read_to_string(crate::input::test_data::data_path("systems/paper-real.toml")).unwrap();
        let text = text
            .replace("pitch = \"460um\"", "pitch = \"100um\"")
            .replace("focal_length = \"5.8mm\"", "focal_length = \"1.2mm\"")
            .replace("relief = \"20mm\"", "relief = \"1mm\"")
            .replace("pupil_diameter = \"4mm\"", "pupil_diameter = \"0.5mm\"");
        let p = dir.join("small.toml");
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    }

    #[test]
    fn the_field_corrected_lens_raises_its_strehl_ratios() {
        let dir = std::env::temp_dir().join(format!("metaii-design-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let req = FieldRequest { system: Some(small(&dir)), iterations: 15, sweep: 3, ..FieldRequest::default() };
        let mut r = field(&req, &Context::new()).unwrap();
        assert_eq!(r.cells, 240, "{}", r.cells);
        // The ascent is monotone and raised the objective.
        let mut last = r.objective_before;
        for h in &r.history {
            assert!(h.value > last);
            last = h.value;
        }
        assert!(r.objective_after > r.objective_before, "{}", r.text());
        for p in &r.points {
            assert!(p.strehl_before <= 1.0 + 1e-9 && p.strehl_after <= 1.0 + 1e-9 && p.peak_strehl_after <= 1.0 + 1e-9, "{p:?}");
        }
        assert!(r.chief_strehl[1] > r.chief_strehl[0], "{}", r.text());
        // No MTF beats the aberration-free aperture's (beyond the window's few per cent).
        for p in &r.sweep {
            for (m, lim) in p.mtf_before.iter().chain(&p.mtf_after).zip(r.mtf_limit.iter().cycle()) {
                assert!(*m >= 0.0 && *m <= lim + 0.02, "{p:?} against {:?}", r.mtf_limit);
            }
        }
        // The realisation: the hyperbolic lens's levels are the lattice lens's (the rule the pillar design and
        // `metaii gds` use), the pillars' Strehl ratios are Strehl ratios, and the lens alone is laid out with
        // one pillar per drawn cell.
        let (sys, _) = load_system(req.system.as_deref(), "paper-real").unwrap();
        let (lens, _, level0) = lattice_lens(&lens_of(&sys, PhaseModel::Ideal), req.levels, "test", &Context::new()).unwrap();
        assert_eq!(r.levels_before, lens.cells_of(&level0));
        // The pillars transmit 0.79-1.0 of the light, so the realised lenses fall below their ideal levels.
        for (p, q) in r.chief_strehl_pillars.iter().zip(&r.chief_strehl_quantised) {
            assert!(*p > 0.0 && p < q, "{:?} against {:?}", r.chief_strehl_pillars, r.chief_strehl_quantised);
        }
        // fig2 on axis: the continuous hyperbolic lens is near the diffraction limit, and each realised lens
        // loses Strehl ratio and efficiency against its continuous phase.
        let row = |name: &str| r.fig2.iter().find(|x| x.lens == name).unwrap_or_else(|| panic!("no fig2 row {name}: {:?}", r.fig2));
        assert_eq!(r.fig2.len(), 4, "{:?}", r.fig2);
        assert!(row("hyperbolic").strehl > 0.9, "{:?}", r.fig2);
        for (c, p) in [("hyperbolic", "hyperbolic-pillars"), ("optimised", "optimised-pillars")] {
            let (c, p) = (row(c), row(p));
            assert!(p.strehl < c.strehl && p.efficiency_iris.unwrap() < c.efficiency_iris.unwrap(), "{p:?} against {c:?}");
        }
        let drawn = r.pillar_levels.iter().filter(|&&l| l != OUTSIDE && r.width_m[l as usize] > 0.0).count() as u64;
        assert!(r.gds.pillars > 0 && r.gds.pillars <= drawn && r.gds.pillars >= drawn * 9 / 10, "{:?} of {drawn}", r.gds);
        assert_eq!(r.gds.gap_violations, [0, 0]);
        r.write(&dir).unwrap();
        for f in [
            "design.json",
            "design.gds",
            "phase.npy",
            "pillar_levels.npy",
            "history.csv",
            "strehl_field.png",
            "mtf_field.png",
            "phase_change.png",
        ] {
            assert!(dir.join(f).is_file(), "{f}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The corner lenses' own kernels reach the retina: blurring the four corner lenses (a Gaussian focal spot of
    /// 15 um sigma, about twice the paper lens's first zero lambda F / D = 6.9 um) lowers the near glyph's sharpness below the on-axis
    /// kernel's, and does not move the light; an array without four corners is refused.
    #[test]
    fn blurred_corner_lenses_blur_the_retinal_image() {
        let (sys, _) = load_system(None, "paper-real").unwrap();
        let n = 201;
        let data = Array2::from_shape_fn((n, n), |(i, j)| {
            let (x, y) = ((j as f64 - 100.0) * 0.5e-6, (i as f64 - 100.0) * 0.5e-6);
            (-(x * x + y * y) / (2.0 * 15e-6f64.powi(2))).exp()
        });
        let blur = ii_view::psf::FocalPsf { data, pitch: 0.5e-6, source: "test blur".into(), power: None };
        let rows = field_view(&sys, &[("blurred corners", blur.clone())]).unwrap();
        assert_eq!(rows.len(), 2);
        let (on_axis, blurred) = (&rows[0], &rows[1]);
        assert!(on_axis.sharpness_near > 0.0 && blurred.sharpness_near < 0.99 * on_axis.sharpness_near, "{rows:?}");
        assert!((blurred.retinal_light[1] - 1.0).abs() < 0.02 && blurred.retinal_light[0] == 0.0, "{rows:?}");
        let one = ii_render::system::System { lens_count: [1, 4], ..sys.clone() };
        assert!(field_view(&one, &[("blurred corners", blur)]).unwrap_err().to_string().contains("four distinct corner lenses"));
    }

    #[test]
    fn the_view_chain_keeps_the_papers_focus_cue() {
        // The ideal lens of the paper's system by fig2's characterisation at each colour, through the view chain
        // twice: the paper's focus cue (ratios >= 1.2, as the bifocal design requires), and the same rows again.
        let (sys, _) = load_system(None, "paper-real").unwrap();
        let design = lens_of(&sys, PhaseModel::Ideal);
        let (lens, _, _) = lattice_lens(&design, PAPER_LEVELS, "test", &Context::new()).unwrap();
        let plans = Plans::new(optics_core::fft::Parallelism::Rayon);
        let reports: Vec<LensReport> = ii_render::system::paper::WAVELENGTHS
            .iter()
            .map(|&w| characterised("ideal", &design, &lens, None, w, &plans).unwrap().1)
            .collect();
        let (rows, pictures, half_field) = through_view(&sys, &[("ideal", reports.clone()), ("again", reports)]).unwrap();
        assert!(rows.len() == 2 && pictures.len() == 4 && half_field > 0.0);
        let r = &rows[0];
        assert!(r.cue_ratio_near >= 1.2 && r.cue_ratio_far >= 1.2 && r.sharpness_near > 0.0, "{r:?}");
        assert_eq!(ViewRow { lens: "ideal".into(), ..rows[1].clone() }, rows[0]);
    }

    /// A toy library: 33 widths to 400 nm whose delay grows to 2.2 pi at 547 nm, scaling as 1 / lambda (a pillar's
    /// optical path), with the transmission falling towards the widest; written as a CSV of `library`'s kind.
    fn toy_library(dir: &Path) -> PathBuf {
        let mut text = String::from("width_nm,wavelength_nm,amplitude,phase_rad\n");
        for lambda in [460.0, 547.0, 630.0] {
            for k in 0..=32 {
                let w = 400.0 * k as f64 / 32.0;
                let phase = 2.2 * std::f64::consts::PI * (w / 400.0).powf(1.5) * 547.0 / lambda;
                text += &format!("{w},{lambda},{},{phase}\n", 1.0 - 0.2 * w / 400.0);
            }
        }
        let p = dir.join("toy.csv");
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn the_rgb_assignment_raises_the_mean_efficiency_monotonically() {
        let dir = std::env::temp_dir().join(format!("metaii-pillars-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // The small system with a 1 mm gap, inside its 1.2 mm focal length at every colour: a display to view.
        let system = std::fs::read_to_string(small(&dir)).unwrap().replace("gap = \"5mm\"", "gap = \"1mm\"");
        let system_path = dir.join("small-display.toml");
        std::fs::write(&system_path, system).unwrap();
        let req = PillarsRequest {
            system: Some(system_path.display().to_string()),
            library: Some(toy_library(&dir)),
            iterations: 8,
            ..PillarsRequest::default()
        };
        let mut r = pillars(&req, &Context::new()).unwrap();
        assert_eq!(r.cells, 240);
        assert!(r.mean_after > r.mean_before && r.cells_changed > 0, "{}", r.text());
        let mut last = r.mean_before;
        for h in &r.history {
            assert!(h.value > last && h.switched > 0);
            last = h.value;
        }
        assert!((r.mean_after - last).abs() < 1e-12 && r.colours.len() == 3);
        for c in &r.colours {
            assert!(c.efficiency_before > 0.0 && c.efficiency_before < 1.0 && c.efficiency_after < 1.0, "{c:?}");
            // At the paper's 8 levels the assignment starts from the paper's design.
            assert_eq!(c.efficiency_paper, c.efficiency_before);
        }
        assert_eq!((r.mean_paper, r.gain_over_paper), (r.mean_before, r.relative_gain));
        // The phase-bin optimum is at least every assignment's proxy (to the bins' width), and the optimised
        // assignment raised the proxy too.
        let b = &r.bound;
        assert!(b.optimum >= b.after - 1e-3 && b.after > b.start && b.gain_bound > 0.0, "{b:?}");
        // fig2's characterisation of the three lenses: the paper's design is the start at 8 levels, and fig2's
        // iris efficiency (its own focus and FWHM) follows the assignment's (the paper's focal planes and irises).
        assert_eq!(r.fig2.len(), 9);
        assert_eq!(r.fig2[..3].iter().map(|f| Fig2Row { lens: "start".into(), ..f.clone() }).collect::<Vec<_>>(), r.fig2[3..6]);
        for (f, c) in r.fig2[6..].iter().zip(&r.colours) {
            let e = f.efficiency_iris.expect("a spot inside the window");
            eprintln!("{} nm: fig2 {e:.4}, assignment {:.4}, Strehl {:.3}", c.wavelength_m * 1e9, c.efficiency_after, f.strehl);
            assert!(f.lens == "optimised" && (e - c.efficiency_after).abs() < 0.02 && f.strehl > 0.0 && f.strehl <= 1.0, "{f:?} {c:?}");
        }
        // The view chain: the ideal lens is the reference; each lens's retinal light follows its kernel's power
        // (the rest is how much of each kernel the retina's window and the pupil keep), and the cue holds.
        assert!(r.warnings.is_empty(), "{:?}", r.warnings);
        assert_eq!(r.view.iter().map(|v| v.lens.as_str()).collect::<Vec<_>>(), ["ideal", "paper", "optimised"]);
        assert_eq!((r.view[0].kernel_power, r.view[0].retinal_light), ([1.0; 3], [1.0; 3]));
        for v in &r.view {
            eprintln!("{v:?}");
            for ch in 0..3 {
                let follows = v.retinal_light[ch] / v.kernel_power[ch];
                assert!(v.kernel_power[ch] > 0.0 && (follows - 1.0).abs() < 0.05, "{v:?}");
            }
            // The toy display's central depth plane is 6 mm behind it and the paper's glyphs 36 and 46 mm: the far one
            // is blurred out (its cue ratios are 0 and infinite), so the cue is read on the paper's system (docs).
            assert!(v.sharpness_near > 0.0, "{v:?}");
        }
        // More levels: the same paper's design and irises beside another start. On the small system's own 5 mm
        // gap, beyond the 1.2 mm focal length, there is no display to view: the view chain is skipped and says so.
        let r16 =
            pillars(&PillarsRequest { levels: 16, iterations: 2, system: Some(small(&dir)), ..req.clone() }, &Context::new()).unwrap();
        assert!(r16.view.is_empty() && r16.warnings.len() == 1 && r16.warnings[0].starts_with("view chain skipped"), "{:?}", r16.warnings);
        for (c16, c8) in r16.colours.iter().zip(&r.colours) {
            assert_eq!((c16.efficiency_paper, c16.iris_radius_m), (c8.efficiency_paper, c8.iris_radius_m));
        }
        assert!(r16.width_m.len() == 16 && (r16.gain_over_paper - (r16.mean_after / r.mean_paper - 1.0)).abs() < 1e-15);
        // The layout: at most every drawn cell of the map in each of the 16 lenses (cells straddling the aperture's
        // edge are left out).
        let drawn = r.pillar_levels.iter().filter(|&&l| l != OUTSIDE && r.width_m[l as usize] > 0.0).count() as u64;
        assert!(r.gds.pillars > 0 && r.gds.pillars <= 16 * drawn && r.gds.pillars >= 16 * drawn * 9 / 10, "{:?} of {drawn}", r.gds);
        r.write(&dir).unwrap();
        assert!(std::fs::metadata(dir.join("design.gds")).unwrap().len() > 1000);
        for f in ["design.json", "design.gds", "pillar_levels.npy", "history.csv", "efficiency.png"] {
            assert!(dir.join(f).is_file(), "{f}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The phase-bin optimum of one colour whose pillars are the exact phasors `e^{2 pi i k / L}` is the
    /// nearest-phase rule's, `sinc^2(pi / L)`: no assignment of `L` equally spaced phases does better.
    #[test]
    fn the_phase_bin_optimum_of_exact_phasors_is_the_quantised_lens() {
        for levels in [2usize, 4, 8] {
            let n = 720;
            let bins = PhaseBins { weight: vec![1.0 / n as f64; n] };
            let t: Vec<Complex64> = (0..levels).map(|k| Complex64::from_polar(1.0, TAU * k as f64 / levels as f64)).collect();
            let got = bins.optimum(&[&t])[0];
            let x = std::f64::consts::PI / levels as f64;
            let want = (x.sin() / x).powi(2);
            assert!((got - want).abs() < 1e-4, "{levels} levels: {got} against {want}");
        }
    }

    /// The geometry: on axis the hyperbolic lens is aberration-free (Strehl near 1); at 5 deg its PSF peaks at the
    /// chief-ray point the window is centred on, so the point and the peak Strehl ratios agree. A wrong offset or
    /// direction would put the target off the peak and fail both.
    #[test]
    fn the_hyperbolic_lens_focuses_on_the_chief_ray_point() {
        let dir = std::env::temp_dir().join(format!("metaii-design-geometry-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let system = Some(small(&dir));
        let ctx = Context::new();
        let on_axis = field(
            &FieldRequest { system: system.clone(), angle: Some(0.0), pupil_points: 1, iterations: 0, sweep: 2, ..FieldRequest::default() },
            &ctx,
        )
        .unwrap();
        // 0.989, not 1: see docs/design.md (the bound is the band-limited propagator's own).
        assert!(on_axis.points[0].strehl_before > 0.98, "{:?}", on_axis.points[0]);
        // On axis the lens is aberration-free, so its MTF at the panel's Nyquist frequency is the square
        // aperture's triangle, 1 - nu lambda f / D = 0.2865 here (nu = 1 / (2 x 4.6 um), 547 nm, f = 1.2 mm,
        // D = 100 um), in both directions: the frequency's scale, the directions and the normalisation together
        // (the window and its sampling cost the rest).
        let s0 = &on_axis.sweep[0];
        let limit = 1.0 - 547e-9 * 1.2e-3 / (2.0 * 4.6e-6 * 100e-6);
        assert!((on_axis.mtf_limit[0] - limit).abs() < 1e-9 && on_axis.mtf_limit[0] == on_axis.mtf_limit[1], "{:?}", on_axis.mtf_limit);
        for k in 0..2 {
            assert!((s0.mtf_before[k] - on_axis.mtf_limit[k]).abs() < 0.02, "{s0:?} against {:?}", on_axis.mtf_limit);
        }
        let tilted = field(
            &FieldRequest { system, angle: Some(5f64.to_radians()), pupil_points: 1, iterations: 0, sweep: 2, ..FieldRequest::default() },
            &ctx,
        )
        .unwrap();
        let p = &tilted.points[0];
        assert!((p.angle_rad.to_degrees() - 5.0).abs() < 1e-9 && p.strehl_before > 0.9, "{p:?}");
        assert!((p.peak_strehl_before - p.strehl_before).abs() < 0.01, "{p:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_requests_are_refused_in_one_line() {
        let ctx = Context::new();
        for (req, want) in [
            (FieldRequest { pupil_points: 3, ..FieldRequest::default() }, "--pupil-points: expected 1 or 5, got 3"),
            (FieldRequest { levels: 1, ..FieldRequest::default() }, "--levels: expected 2 to 254, got 1"),
            (
                FieldRequest { angle: Some(1.2), ..FieldRequest::default() },
                "--angle: expected a field angle within +-60 deg, got 68.7549 deg",
            ),
        ] {
            let e = field(&req, &ctx).unwrap_err();
            assert!(e.is_input() && e.to_string() == want, "{e}");
        }
        let e = pillars(&PillarsRequest { levels: 300, ..PillarsRequest::default() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string() == "--levels: expected 2 to 254, got 300", "{e}");
        let e = pillars(
            &PillarsRequest { library: Some("/nonexistent/lib.csv".into()), ..PillarsRequest::default() },
            &Context::new().with_max_time(f64::INFINITY),
        )
        .unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--library /nonexistent/lib.csv"), "{e}");
        let dir = std::env::temp_dir().join(format!("metaii-empty-library-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let empty = dir.join("empty.csv");
        std::fs::write(&empty, "width_nm,wavelength_nm,amplitude,phase_rad\n").unwrap();
        let unlimited = Context::new().with_max_time(f64::INFINITY);
        let e = pillars(&PillarsRequest { library: Some(empty.clone()), ..PillarsRequest::default() }, &unlimited).unwrap_err();
        assert!(e.is_input() && e.to_string() == format!("--library {}: expected at least one data row", empty.display()), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
