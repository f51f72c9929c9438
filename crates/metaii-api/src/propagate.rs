//! `metaii propagate`: one lens of a system propagated to a distance by the planner's method, with the
//! planner's reasoning, an accuracy target met by self-convergence, and an optional check against the direct
//! Rayleigh-Sommerfeld sum.
//!
//! **The accuracy target.** The planner's sampling criteria (the field's bandwidth, the transfer function's
//! alias-free window, wrap-around) are necessary, not sufficient: a hard-edged aperture has a spectrum that
//! never ends, and its folded tail costs about 1e-2 far from focus at the planner's pitch (docs/fig2.md). So
//! the experiment measures its own error by the planner's refinement study ([`planner::refine`]): it solves at
//! the plan, then at pitches 1.5x finer (the planner re-deriving the window each time), and takes the
//! relative L2 change of the output cut as the error estimate. The target is met when the last two changes
//! are below it and the last has at most halved (then it bounds the finest solve's error); otherwise it stops
//! at the planner's grid limit or after [`MAX_STEPS`] refinements and warns that the estimate is not a bound
//! (`accuracy_met: false`). It reports the finest solve. The transfer function is band-limited (Matsushima &
//! Shimobaba 2009), so a finer pitch's wider spectrum does not alias back into the window.

use crate::context::Context;
use crate::error::{Error, Result, bad_input, failed};
use crate::input::{lens_of, load_system};
use crate::output::write_json;
use metalens_sim::design::{LensDesign, PhaseModel};
use metalens_sim::propagation::planner::{self, Method, REFINE, Refusal};
use metalens_sim::propagation::{AngularSpectrumPlane, FresnelImpulse, Plans, Propagator, RayleighSommerfeld, relative_l2};
use ndarray::Array2;
use num_complex::Complex64;
use optics_core::Field;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Lens model of `metaii propagate`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Model {
    /// The continuous hyperbolic phase.
    #[default]
    Ideal,
    /// The wrapped phase quantised to `levels` values per 416 nm cell.
    Quantized,
}

/// What to propagate (SI units; `Default` is the command's defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// System file (TOML) or built-in name; its lens is propagated. `None` is `paper-real`.
    pub system: Option<String>,
    /// Lens model.
    pub lens: Model,
    /// Phase levels of the quantised model.
    pub levels: usize,
    /// Distance behind the lens (`None`: the focal length at the wavelength).
    pub z: Option<f64>,
    /// Vacuum wavelength (`None`: the design wavelength).
    pub wavelength: Option<f64>,
    /// Half width of the square output window.
    pub window: f64,
    /// Output samples across the window, each axis (3 to 2001).
    pub samples: usize,
    /// Input pitch forced instead of the planner's (the 416 nm lattice, say).
    pub pitch: Option<f64>,
    /// Relative L2 error wanted on the output x cut, met by refinement; `None`: the plan alone.
    pub accuracy: Option<f64>,
    /// Also compute the x cut by the direct Rayleigh-Sommerfeld sum and report the error against it.
    pub reference: bool,
}

impl Default for Request {
    fn default() -> Self {
        Request {
            system: None,
            lens: Model::Ideal,
            levels: 8,
            z: None,
            wavelength: None,
            window: 25e-6,
            samples: 101,
            pitch: None,
            accuracy: None,
            reference: false,
        }
    }
}

/// Refinement steps at most.
pub const MAX_STEPS: usize = 6;
/// Source points the reference's direct sum may use.
pub const MAX_REFERENCE_SOURCES: f64 = 4e6;

/// The planner's plan of the reported solve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanSummary {
    /// `AngularSpectrum` or `FresnelImpulse`.
    pub method: String,
    /// Input pitch.
    pub pitch_m: f64,
    /// Samples across the aperture.
    pub n: usize,
    /// Zero-padding factor.
    pub pad: usize,
    /// Padded grid edge, `n * pad`.
    pub grid: usize,
    /// The smallest window meeting the method's criteria.
    pub window_needed_m: f64,
    /// The planner's reasons.
    pub explanation: Vec<String>,
    /// The planner's warnings.
    pub warnings: Vec<String>,
}

/// One solve of the refinement study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// Input pitch.
    pub pitch_m: f64,
    /// Padded grid edge.
    pub grid: usize,
    /// Seconds of the solve.
    pub seconds: f64,
    /// Relative L2 change of the x cut to the next solve (`None` for the last).
    pub change_to_next_rel_l2: Option<f64>,
}

/// The result of `metaii propagate`; serialises to the JSON it prints (`propagate.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// The system's source.
    pub system: String,
    /// The lens model, described.
    pub lens_model: String,
    /// Wavelength.
    pub wavelength_m: f64,
    /// Distance.
    pub z_m: f64,
    /// Half width of the output window.
    pub window_half_m: f64,
    /// Output samples per axis.
    pub samples: usize,
    /// The reported solve's plan.
    pub plan: PlanSummary,
    /// Every solve, coarsest first.
    pub refinements: Vec<Step>,
    /// The accuracy asked for.
    pub accuracy_target: Option<f64>,
    /// Whether it was met (`None` without a target).
    pub accuracy_met: Option<bool>,
    /// The last refinement's change (the error estimate).
    pub estimated_rel_error: Option<f64>,
    /// Relative L2 of the x cut against the Rayleigh-Sommerfeld sum (when asked for).
    pub reference_rel_l2: Option<f64>,
    /// Half-maximum width of the x cut's intensity.
    pub fwhm_x_m: Option<f64>,
    /// Peak intensity of the x cut (unit incident irradiance).
    pub peak_intensity: f64,
    /// Conditions that make the result doubtful.
    pub warnings: Vec<String>,
    /// Seconds of the whole command.
    pub seconds: f64,
    /// Files written by [`Report::write`].
    pub files: Vec<PathBuf>,
    /// Output x (and y) coordinates of the window.
    #[serde(skip)]
    pub xs: Vec<f64>,
    /// The complex field along the x cut at y = 0.
    #[serde(skip)]
    pub cut: Vec<Complex64>,
    /// Intensity on the `xs x xs` window, row i at y = `xs[i]`.
    #[serde(skip)]
    pub intensity: Array2<f64>,
    /// The folder [`Report::write`] wrote to.
    #[serde(skip)]
    pub out: PathBuf,
}

/// One solve: its plan, the x cut, and what the window plane is evaluated from afterwards (kept rather
/// than solved again).
struct Solve {
    plan: planner::Plan,
    cut: Vec<Complex64>,
    output: Output,
    seconds: f64,
}

enum Output {
    /// The angular spectrum, evaluated anywhere.
    Spectrum(AngularSpectrumPlane),
    /// The impulse response's output plane (the input's pitch), sampled at the nearest points.
    Plane(Field),
}

/// Index of the grid coordinate nearest `v`.
fn nearest(g: &[f64], v: f64) -> usize {
    g.iter().enumerate().min_by(|a, b| (a.1 - v).abs().total_cmp(&(b.1 - v).abs())).map_or(0, |p| p.0)
}

impl Solve {
    /// The complex field on the `xs x xs` window at distance `z`.
    fn plane(&self, z: f64, xs: &[f64]) -> Result<Array2<Complex64>> {
        match &self.output {
            Output::Spectrum(spec) => spec.window(z, xs, xs).map_err(bad_input),
            Output::Plane(out) => {
                let (gx, gy) = (out.grid.xs(), out.grid.ys());
                let ix: Vec<usize> = xs.iter().map(|&x| nearest(&gx, x)).collect();
                let iy: Vec<usize> = xs.iter().map(|&y| nearest(&gy, y)).collect();
                Ok(Array2::from_shape_fn((xs.len(), xs.len()), |(r, c)| out.data[[iy[r], ix[c]]]))
            }
        }
    }
}

/// An error of the refinement: a planner refusal (of a later pitch; the first is checked before) or a solve's.
enum RefineError {
    Refused(Refusal),
    Solve(Error),
}
impl From<Refusal> for RefineError {
    fn from(r: Refusal) -> Self {
        RefineError::Refused(r)
    }
}

/// Solve at a plan: the x cut at y = 0, keeping the output for the window plane.
fn solve(lens: &LensDesign, lambda: f64, z: f64, xs: &[f64], req: &planner::Request, plans: &Plans) -> Result<Solve> {
    let t0 = Instant::now();
    let plan = planner::plan(req).map_err(|r| bad_input(format!("plan: {}", r.0)))?;
    // Two samples more than the plan's count: an FFT-aligned grid of n samples reaches only n/2 - 1 samples
    // right of the centre, so the aperture's right edge would otherwise lose up to half a sample (a 1e-3 error
    // that changes with every pitch).
    let field = lens.field(lambda, plan.n + 2, plan.pitch, None).map_err(bad_input)?;
    let (cut, output) = match plan.method {
        Method::AngularSpectrum => {
            // Band-limited (Matsushima & Shimobaba 2009): a finer pitch than the plan's samples more of the hard
            // edge's spectral tail, beyond the window's alias-free limit; those directions miss the output window
            // and would otherwise alias back into it.
            let spec = AngularSpectrumPlane::new(&field, plan.pad, true, plans).map_err(bad_input)?;
            (spec.line_x(z, 0.0, xs).map_err(bad_input)?, Output::Spectrum(spec))
        }
        Method::FresnelImpulse => {
            let out = FresnelImpulse::new(plan.pad).propagate(&field, z, plans).map_err(bad_input)?;
            let (gx, iy0) = (out.grid.xs(), nearest(&out.grid.ys(), 0.0));
            (xs.iter().map(|&x| out.data[[iy0, nearest(&gx, x)]]).collect(), Output::Plane(out))
        }
    };
    Ok(Solve { plan, cut, output, seconds: t0.elapsed().as_secs_f64() })
}

/// Propagate the lens (see the module docs); writes no file.
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let t0 = Instant::now();
    let (sys, source) = load_system(req.system.as_deref(), "paper-real")?;
    let model = match req.lens {
        Model::Ideal => PhaseModel::Ideal,
        Model::Quantized => PhaseModel::Quantized { levels: req.levels },
    };
    let lens = lens_of(&sys, model);
    lens.validate().map_err(bad_input)?;
    let lambda = req.wavelength.unwrap_or(sys.design_wavelength);
    if !(lambda.is_finite() && lambda > 0.0) {
        return Err(bad_input(format!("--wavelength: expected a length > 0, got {lambda:e} m")));
    }
    let z = req.z.unwrap_or(lens.focal_length_at(lambda));
    if !(z.is_finite() && z > 0.0) {
        return Err(bad_input(format!("--z: expected a distance > 0 behind the lens, got {z:e} m")));
    }
    let half = req.window;
    if !(half.is_finite() && half > 0.0) {
        return Err(bad_input(format!("--window: expected a half width > 0, got {half:e} m")));
    }
    if !(3..=2001).contains(&req.samples) {
        return Err(bad_input(format!("--samples: expected 3 to 2001, got {}", req.samples)));
    }
    if let Some(t) = req.accuracy
        && !(t.is_finite() && t > 0.0 && t < 1.0)
    {
        return Err(bad_input(format!("--accuracy: expected a relative error in (0, 1), got {t}")));
    }
    let forced = req.pitch;
    if let Some(p) = forced
        && !(p.is_finite() && p > 0.0)
    {
        return Err(bad_input(format!("--pitch: expected a length > 0, got {p:e} m")));
    }
    let xs: Vec<f64> = (0..req.samples).map(|i| -half + 2.0 * half * i as f64 / (req.samples - 1) as f64).collect();
    let base =
        planner::Request { wavelength: lambda, aperture: lens.width, na: lens.na(lambda), z, output_half_width: half, pitch: forced };
    let mut warnings = Vec::new();
    if lens.needs_lattice(lambda) && forced.is_none() {
        warnings.push(format!(
            "the {} lens at {:.1} nm is constant per 416 nm cell (or wrapped off its design wavelength): its lattice matters, but the planner samples the bandwidth; pass --pitch 416nm to resolve the cells",
            lens.model.describe(),
            lambda * 1e9
        ));
    }
    // The direct sum's cost is known before any solve: refuse a reference that would not fit.
    let reference_grid = req.reference.then(|| {
        // Rayleigh-Sommerfeld's own sampling condition (dx <= 1 / (1 / lambda + B)), with the bandwidth the
        // planner uses (the field's na, or the direction the window sees the edge in), or the forced pitch if finer.
        let reach = lens.width / 2.0 + half;
        let na_eff = lens.na(lambda).max(reach / (reach * reach + z * z).sqrt());
        let dx = lambda / (1.0 + na_eff);
        let dx = forced.map_or(dx, |p| p.min(dx));
        let n = (lens.width / dx).ceil() + 2.0;
        (dx, n)
    });
    if let Some((dx, n)) = reference_grid
        && n * n > MAX_REFERENCE_SOURCES
    {
        return Err(bad_input(format!(
            "--reference: the direct sum would need {:.2e} source points at {dx:.3e} m (limit {MAX_REFERENCE_SOURCES:.0e}); drop --reference",
            n * n
        )));
    }
    // The plan, then (for an accuracy target) the planner's refinement study.
    planner::plan(&base).map_err(|r| bad_input(format!("plan: {}", r.0)))?;
    let plans = Plans::new(ctx.parallelism);
    // Every solve's pitch, grid and time.
    let mut log: Vec<(f64, usize, f64)> = Vec::new();
    let (s, changes, met) = match req.accuracy {
        None => {
            let s = solve(&lens, lambda, z, &xs, &base, &plans)?;
            log.push((s.plan.pitch, s.plan.n * s.plan.pad, s.seconds));
            (s, Vec::new(), false)
        }
        Some(target) => {
            let r = planner::refine(
                &base,
                target,
                MAX_STEPS,
                |p: &planner::Plan| -> std::result::Result<(Solve, Vec<Complex64>), RefineError> {
                    // The first plan is the caller's request (pitch forced or not); later ones force the finer pitch.
                    let req = if log.is_empty() { base } else { planner::Request { pitch: Some(p.pitch), ..base } };
                    let s = solve(&lens, lambda, z, &xs, &req, &plans).map_err(RefineError::Solve)?;
                    log.push((s.plan.pitch, s.plan.n * s.plan.pad, s.seconds));
                    let cut = s.cut.clone();
                    Ok((s, cut))
                },
            )
            .map_err(|e| match e {
                RefineError::Refused(r) => failed(r),
                RefineError::Solve(e) => e,
            })?;
            if let Some(why) = &r.stopped {
                warnings.push(format!(
                    "--accuracy {target:e}: {why} (changes {}); the estimate is not a bound",
                    r.changes.iter().map(|c| format!("{c:.2e}")).collect::<Vec<_>>().join(", ")
                ));
            }
            (r.result, r.changes, r.met)
        }
    };
    let estimate = changes.last().copied();
    warnings.extend(s.plan.warnings.iter().cloned());
    let reference = if let Some((dx, n)) = reference_grid {
        let n = n as usize;
        let field = lens.field(lambda, n + n % 2, dx, None).map_err(bad_input)?;
        let rs = RayleighSommerfeld.line_x(&field, z, 0.0, &xs, ctx.parallelism).map_err(bad_input)?;
        Some(relative_l2(&s.cut, &rs))
    } else {
        None
    };
    let intensity: Vec<f64> = s.cut.iter().map(|c| c.norm_sqr()).collect();
    let fwhm = metalens_sim::analysis::fwhm(&xs, &intensity);
    let plane = s.plane(z, &xs)?.mapv(|c| c.norm_sqr());
    let p = &s.plan;
    Ok(Report {
        system: source,
        lens_model: lens.model.describe(),
        wavelength_m: lambda,
        z_m: z,
        window_half_m: half,
        samples: req.samples,
        plan: PlanSummary::from(p),
        refinements: log
            .iter()
            .enumerate()
            .map(|(i, &(pitch_m, grid, seconds))| Step { pitch_m, grid, seconds, change_to_next_rel_l2: changes.get(i).copied() })
            .collect(),
        accuracy_target: req.accuracy,
        accuracy_met: req.accuracy.map(|_| met),
        estimated_rel_error: estimate,
        reference_rel_l2: reference,
        fwhm_x_m: fwhm,
        peak_intensity: intensity.iter().cloned().fold(0.0, f64::max),
        warnings,
        seconds: t0.elapsed().as_secs_f64(),
        files: Vec::new(),
        xs,
        cut: s.cut,
        intensity: plane,
        out: PathBuf::new(),
    })
}

impl Report {
    /// Write `intensity.npy`, the intensity map (PNG, SVG), `x_cut.csv` and `propagate.json` into `dir`; the
    /// paths are added to `files` (`propagate.json` last) and returned.
    pub fn write(&mut self, dir: &Path) -> Result<Vec<PathBuf>> {
        let mut files = Vec::new();
        let img = &self.intensity;
        let peak = img.iter().cloned().fold(0.0, f64::max).max(f64::MIN_POSITIVE);
        let path = dir.join("intensity.npy");
        optics_core::io::write_npy(&path, img)?;
        files.push(path);
        let (um, half) = (1e6, self.window_half_m);
        let map = optics_core::plot::Heatmap::new(
            format!("Intensity {:.3} mm behind the lens, {:.0} nm ({})", self.z_m * 1e3, self.wavelength_m * 1e9, self.plan.method),
            img.mapv(|v| v / peak),
            (-half * um, half * um),
            (-half * um, half * um),
        )
        .labels("x (um)", "y (um)", "intensity / peak");
        files.extend(map.save(&dir.join("intensity"))?);
        let csv: String = std::iter::once("x_m,re,im,intensity\n".to_string())
            .chain(self.xs.iter().zip(&self.cut).map(|(x, c)| format!("{x:.6e},{:.9e},{:.9e},{:.9e}\n", c.re, c.im, c.norm_sqr())))
            .collect();
        let cut_path = dir.join("x_cut.csv");
        optics_core::io::write_bytes(&cut_path, csv.as_bytes())?;
        files.push(cut_path);
        let path = dir.join("propagate.json");
        files.push(path.clone());
        self.files = files.clone();
        self.out = dir.to_path_buf();
        write_json(&path, self)?;
        Ok(files)
    }

    /// The summary `metaii propagate` prints (without the planner's reasoning).
    pub fn text(&self) -> String {
        self.text_explained(false)
    }

    /// The summary, with the planner's reasoning when `explain` (`metaii propagate --explain`).
    pub fn text_explained(&self, explain: bool) -> String {
        let p = &self.plan;
        let mut t = format!(
            "{} lens, {:.1} nm, z = {:.4} mm: {} at pitch {:.3} um, grid {}{}",
            self.lens_model,
            self.wavelength_m * 1e9,
            self.z_m * 1e3,
            p.method,
            p.pitch_m * 1e6,
            p.grid,
            self.fwhm_x_m.map_or(String::new(), |f| format!(", FWHM x {:.3} um", f * 1e6))
        );
        if let Some(e) = self.estimated_rel_error {
            t += &format!("\nestimated error {e:.2e} (relative L2 change of the x cut over the last {REFINE}x pitch refinement)");
        }
        if let Some(r) = self.reference_rel_l2 {
            t += &format!("\nagainst the Rayleigh-Sommerfeld sum: {r:.2e} (relative L2 of the x cut)");
        }
        if explain {
            for line in &p.explanation {
                t += &format!("\n  plan: {line}");
            }
        }
        t + &format!("\n-> {}", self.out.display())
    }
}

impl From<&planner::Plan> for PlanSummary {
    fn from(p: &planner::Plan) -> Self {
        PlanSummary {
            method: format!("{:?}", p.method),
            pitch_m: p.pitch,
            n: p.n,
            pad: p.pad,
            grid: p.n * p.pad,
            window_needed_m: p.window_needed,
            explanation: p.explanation.clone(),
            warnings: p.warnings.clone(),
        }
    }
}

/// How [`field`] propagates a caller's field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum FieldMethod {
    /// The planner's choice (band-limited angular spectrum when its padding fits, else the Fresnel impulse
    /// response, else a refusal).
    #[default]
    Auto,
    /// The band-limited angular spectrum at the planner's padding (Matsushima & Shimobaba 2009).
    AngularSpectrum,
    /// The Fresnel impulse response at the planner's padding (paraxial).
    Fresnel,
}

impl FieldMethod {
    /// Parse `auto`, `asm` / `angular-spectrum`, or `fresnel`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(FieldMethod::Auto),
            "asm" | "angular-spectrum" => Ok(FieldMethod::AngularSpectrum),
            "fresnel" => Ok(FieldMethod::Fresnel),
            _ => Err(bad_input(format!("method: expected `auto`, `asm` or `fresnel`, got `{s}`"))),
        }
    }
}

/// The result of [`field`]: the propagated field (on the input's grid) and the plan, with its reasoning.
#[derive(Clone, Debug, Serialize)]
pub struct FieldReport {
    /// The method used (`AngularSpectrum` or `FresnelImpulse`).
    pub method: String,
    /// Propagation distance.
    pub z_m: f64,
    /// Vacuum wavelength.
    pub wavelength_m: f64,
    /// The input's sampling pitch `[dx, dy]`.
    pub pitch_m: [f64; 2],
    /// The input's measured bandwidth (the highest frequency above 1e-10 of the peak spectral power).
    pub bandwidth_per_m: f64,
    /// The planner's plan for a field of this extent and bandwidth at this pitch.
    pub plan: PlanSummary,
    /// The method's own validity criterion at this field and distance.
    pub validity: String,
    /// Where the result is doubtful: the planner's warnings, a failed validity criterion, a forced method.
    pub warnings: Vec<String>,
    /// Seconds of the call.
    pub seconds: f64,
    /// The output field, on the input's grid (not in the JSON).
    #[serde(skip)]
    pub output: Field,
}

/// Propagate a caller's sampled field by `z` (> 0, metres) in vacuum, its output on the input's grid.
///
/// The planner ([`planner::plan`]) is asked about a field whose aperture is the grid's extent, whose
/// direction sine is `lambda` times its measured bandwidth ([`metalens_sim::propagation::bandwidth`]) and
/// whose pitch is the grid's; it picks the method and the zero-padding. `method` can force either method (at
/// the planner's padding); the method's validity criterion is then reported and warned about when it fails.
/// A non-finite sample, a non-positive distance or a plan the planner refuses is an [`Error::Input`].
pub fn field(input: &Field, z: f64, method: FieldMethod, ctx: &Context) -> Result<FieldReport> {
    let t0 = Instant::now();
    if let Some(((r, c), v)) = input.data.indexed_iter().find(|(_, v)| !(v.re.is_finite() && v.im.is_finite())) {
        return Err(bad_input(format!("field: expected finite complex samples, got {v} at row {r}, column {c}")));
    }
    if !(z.is_finite() && z > 0.0) {
        return Err(bad_input(format!("z: expected a distance > 0, got {z:e} m")));
    }
    let g = input.grid;
    let lambda = input.wavelength;
    let plans = Plans::new(ctx.parallelism);
    let bandwidth = metalens_sim::propagation::bandwidth(input, &plans);
    let mut warnings = Vec::new();
    let sine = bandwidth * lambda;
    if sine >= 1.0 {
        warnings.push(format!(
            "the field's bandwidth {bandwidth:.4e} /m reaches beyond 1 / lambda = {:.4e} /m: that part is evanescent and decays",
            1.0 / lambda
        ));
    }
    let aperture = (g.nx as f64 * g.dx).max(g.ny as f64 * g.dy);
    let req = planner::Request {
        wavelength: lambda,
        aperture,
        na: sine.clamp(1e-9, 1.0 - 1e-9),
        z,
        output_half_width: aperture / 2.0,
        pitch: Some(g.dx.max(g.dy)),
    };
    let plan = planner::plan(&req).map_err(|r| bad_input(format!("plan: {}", r.0)))?;
    warnings.extend(plan.warnings.iter().cloned());
    let chosen = match method {
        FieldMethod::Auto => plan.method,
        FieldMethod::AngularSpectrum => Method::AngularSpectrum,
        FieldMethod::Fresnel => Method::FresnelImpulse,
    };
    let propagator: Box<dyn Propagator> = match chosen {
        Method::AngularSpectrum => Box::new(metalens_sim::propagation::BandLimitedAngularSpectrum::new(plan.pad)),
        Method::FresnelImpulse => Box::new(FresnelImpulse::new(plan.pad)),
    };
    if chosen != plan.method {
        warnings.push(format!("method {chosen:?} forced where the planner chose {:?}", plan.method));
    }
    let validity = propagator.validity(input, z, &plans);
    if !validity.valid {
        warnings.push(validity.reason.clone());
    }
    let output = propagator.propagate(input, z, &plans).map_err(failed)?;
    Ok(FieldReport {
        method: format!("{chosen:?}"),
        z_m: z,
        wavelength_m: lambda,
        pitch_m: [g.dx, g.dy],
        bandwidth_per_m: bandwidth,
        plan: PlanSummary::from(&plan),
        validity: validity.reason,
        warnings,
        seconds: t0.elapsed().as_secs_f64(),
        output,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A Gaussian waist of `w0` on an `n x n` grid at pitch `dx`.
    fn gaussian(n: usize, dx: f64, w0: f64, lambda: f64) -> Field {
        let g = optics_core::Grid::square(n, dx).unwrap();
        let (xs, ys) = (g.xs(), g.ys());
        let data = Array2::from_shape_fn((n, n), |(r, c)| Complex64::new((-(xs[c].powi(2) + ys[r].powi(2)) / (w0 * w0)).exp(), 0.0));
        Field::new(data, g, lambda).unwrap()
    }

    #[test]
    fn a_callers_gaussian_beam_spreads_as_the_paraxial_beam_formula_says() {
        // w0 = 20 um at 500 nm: z_R = pi w0^2 / lambda = 2.51 mm; at z = 2 mm the waist is w0 sqrt(1 + (z/z_R)^2).
        let (lambda, w0, z) = (500e-9, 20e-6, 2e-3);
        let input = gaussian(256, 1e-6, w0, lambda);
        let r = field(&input, z, FieldMethod::Auto, &Context::new()).unwrap();
        assert_eq!(r.method, "AngularSpectrum");
        assert!(r.warnings.is_empty(), "{:?}", r.warnings);
        let zr = std::f64::consts::PI * w0 * w0 / lambda;
        let w = w0 * (1.0 + (z / zr).powi(2)).sqrt();
        let xs = r.output.grid.xs();
        let row = r.output.data.row(128);
        let (mut err, mut norm) = (0.0, 0.0);
        for (x, v) in xs.iter().zip(row.iter()) {
            let want = w0 / w * (-(x * x) / (w * w)).exp();
            err += (v.norm() - want).powi(2);
            norm += want * want;
        }
        // The paraxial formula itself is good to (lambda / (pi w0))^2 ~ 6e-5 here.
        assert!((err / norm).sqrt() < 1e-3, "{}", (err / norm).sqrt());
        let seq = field(&input, z, FieldMethod::Auto, &Context::sequential()).unwrap();
        assert_eq!(seq.output.data, r.output.data);
    }

    #[test]
    fn a_non_finite_sample_or_distance_is_refused_by_name() {
        let mut input = gaussian(16, 1e-6, 4e-6, 500e-9);
        let e = field(&input, 0.0, FieldMethod::Auto, &Context::new()).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("z: expected a distance > 0"), "{e}");
        input.data[[3, 5]].re = f64::NAN;
        let e = field(&input, 1e-3, FieldMethod::Auto, &Context::new()).unwrap_err();
        assert!(e.is_input() && e.to_string().contains("row 3, column 5"), "{e}");
        assert!(FieldMethod::parse("rs").unwrap_err().to_string().contains("`auto`, `asm` or `fresnel`"));
    }

    #[test]
    fn the_paper_lens_focal_cut_has_the_square_aperture_width_and_matches_rayleigh_sommerfeld() {
        let r = run(&Request { samples: 41, reference: true, ..Request::default() }, &Context::new()).unwrap();
        assert_eq!(r.plan.method, "AngularSpectrum");
        // At the design focus (z = f): the square aperture's 0.886 lambda f / D = 6.10 um.
        let theory = 0.886 * 547e-9 * 5.8e-3 / 460e-6;
        assert!((r.fwhm_x_m.unwrap() / theory - 1.0).abs() < 0.01, "{:?} vs {theory}", r.fwhm_x_m);
        assert!(r.reference_rel_l2.unwrap() < 1e-2, "{:?}", r.reference_rel_l2);
        // The Fraunhofer peak (area / (lambda f))^2 for unit irradiance.
        let peak = (460e-6f64.powi(2) / (547e-9 * 5.8e-3)).powi(2);
        assert!((r.peak_intensity / peak - 1.0).abs() < 0.01, "{} vs {peak}", r.peak_intensity);
        assert_eq!(r.intensity.dim(), (41, 41));
    }

    #[test]
    fn an_accuracy_target_refines_until_met_and_the_thread_count_changes_nothing() {
        let req = Request { samples: 21, accuracy: Some(1e-2), ..Request::default() };
        let a = run(&req, &Context::new()).unwrap();
        let b = run(&req, &Context::sequential()).unwrap();
        assert_eq!(a.accuracy_met, Some(true), "{:?}", a.warnings);
        assert!(a.refinements.len() >= 3 && a.estimated_rel_error.unwrap() < 1e-2);
        assert_eq!(a.cut, b.cut);
        assert_eq!(a.intensity, b.intensity);
    }

    #[test]
    fn bad_requests_are_refused_as_input() {
        let ctx = Context::sequential();
        let e = run(&Request { samples: 2, ..Request::default() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string() == "--samples: expected 3 to 2001, got 2", "{e}");
        let e = run(&Request { z: Some(-1e-3), ..Request::default() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--z: expected a distance > 0"), "{e}");
        let e = run(&Request { accuracy: Some(2.0), ..Request::default() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--accuracy:"), "{e}");
    }

    #[test]
    fn the_report_round_trips_through_json_and_write_lists_its_files() {
        let mut r = run(&Request { samples: 21, ..Request::default() }, &Context::new()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let files = r.write(dir.path()).unwrap();
        assert_eq!(files.last().unwrap(), &dir.path().join("propagate.json"));
        assert!(files.iter().all(|f| f.exists()));
        let back: Report = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(serde_json::to_value(&back).unwrap(), serde_json::to_value(&r).unwrap());
        assert!(r.text_explained(true).contains("plan: "));
    }
}
