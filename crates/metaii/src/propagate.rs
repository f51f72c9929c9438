//! `metaii propagate`: one lens of a system propagated to a distance by the planner's method, with the
//! planner's reasoning (`--explain`), an accuracy target met by self-convergence (`--accuracy`), and an
//! optional check against the direct Rayleigh-Sommerfeld sum (`--reference`).
//!
//! **The accuracy target.** The planner's sampling criteria (the field's bandwidth, the transfer function's
//! alias-free window, wrap-around) are necessary, not sufficient: a hard-edged aperture has a spectrum that
//! never ends, and its folded tail costs about 1e-2 far from focus at the planner's pitch (docs/fig2.md). So
//! the command measures its own error by the planner's refinement study ([`planner::refine`]): it solves at
//! the plan, then at pitches 1.5x finer (the planner re-deriving the window each time), and takes the
//! relative L2 change of the output cut as the error estimate. The target is met when the last two changes
//! are below it and the last has at most halved (then it bounds the finest solve's error); otherwise it stops
//! at the planner's grid limit or after 6 refinements and warns that the estimate is not a bound
//! (`accuracy_met: false`). It reports the finest solve. The transfer function is band-limited (Matsushima & Shimobaba 2009), so a finer pitch's wider
//! spectrum does not alias back into the window.

use crate::bad_input;
use crate::inputs::{finish, load_system, out_dir, quantity, write_json};
use anyhow::Result;
use metalens_sim::design::{LensDesign, PhaseModel};
use metalens_sim::propagation::planner::{self, Method, Request};
use metalens_sim::propagation::{AngularSpectrumPlane, FresnelImpulse, Propagator, RayleighSommerfeld, relative_l2};
use num_complex::Complex64;
use optics_core::Field;
use optics_core::units::Dimension;
use serde_json::{Value, json};
use std::path::PathBuf;
use std::time::Instant;

/// Lens model of `metaii propagate`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Model {
    /// The continuous hyperbolic phase.
    Ideal,
    /// The wrapped phase quantised to `--levels` values per 416 nm cell.
    Quantized,
}

/// Arguments of `metaii propagate`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// System file (TOML) or built-in name (paper-real, paper-ar); its lens is propagated.
    #[arg(long)]
    pub system: Option<String>,
    /// Lens model.
    #[arg(long, value_enum, default_value_t = Model::Ideal)]
    pub lens: Model,
    /// Phase levels of the quantised model.
    #[arg(long, default_value_t = 8)]
    pub levels: usize,
    /// Distance behind the lens (default: the focal length at the wavelength).
    #[arg(long, allow_hyphen_values = true)]
    pub z: Option<String>,
    /// Vacuum wavelength (default: the design wavelength).
    #[arg(long, allow_hyphen_values = true)]
    pub wavelength: Option<String>,
    /// Half width of the square output window.
    #[arg(long, default_value = "25um", allow_hyphen_values = true)]
    pub window: String,
    /// Output samples across the window (each axis).
    #[arg(long, default_value_t = 101)]
    pub samples: usize,
    /// Force the input pitch (e.g. the 416 nm lattice) instead of the planner's.
    #[arg(long, allow_hyphen_values = true)]
    pub pitch: Option<String>,
    /// Relative L2 error wanted on the output x cut, met by refinement (e.g. 1e-3); none: the plan alone.
    #[arg(long, allow_hyphen_values = true)]
    pub accuracy: Option<f64>,
    /// Print the planner's reasoning (always in the JSON as `plan.explanation`).
    #[arg(long)]
    pub explain: bool,
    /// Also compute the x cut by the direct Rayleigh-Sommerfeld sum and report the error against it.
    #[arg(long)]
    pub reference: bool,
    /// Output directory.
    #[arg(long, default_value = "out/propagate")]
    pub out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

use metalens_sim::propagation::planner::REFINE;
/// Refinement steps at most.
const MAX_STEPS: usize = 6;
/// Source points the `--reference` direct sum may use.
const MAX_REFERENCE_SOURCES: f64 = 4e6;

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
    fn plane(&self, z: f64, xs: &[f64]) -> Result<ndarray::Array2<Complex64>> {
        match &self.output {
            Output::Spectrum(spec) => Ok(spec.window(z, xs, xs).map_err(bad_input)?),
            Output::Plane(out) => {
                let (gx, gy) = (out.grid.xs(), out.grid.ys());
                let ix: Vec<usize> = xs.iter().map(|&x| nearest(&gx, x)).collect();
                let iy: Vec<usize> = xs.iter().map(|&y| nearest(&gy, y)).collect();
                Ok(ndarray::Array2::from_shape_fn((xs.len(), xs.len()), |(r, c)| out.data[[iy[r], ix[c]]]))
            }
        }
    }
}

/// Solve at a plan: the x cut at y = 0, keeping the output for the window plane.
fn solve(lens: &LensDesign, lambda: f64, z: f64, xs: &[f64], req: &Request) -> Result<Solve> {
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
            let spec = AngularSpectrumPlane::new(&field, plan.pad, true).map_err(bad_input)?;
            (spec.line_x(z, 0.0, xs).map_err(bad_input)?, Output::Spectrum(spec))
        }
        Method::FresnelImpulse => {
            let out = FresnelImpulse::new(plan.pad).propagate(&field, z).map_err(bad_input)?;
            let (gx, iy0) = (out.grid.xs(), nearest(&out.grid.ys(), 0.0));
            (xs.iter().map(|&x| out.data[[iy0, nearest(&gx, x)]]).collect(), Output::Plane(out))
        }
    };
    Ok(Solve { plan, cut, output, seconds: t0.elapsed().as_secs_f64() })
}

/// Run `metaii propagate`.
pub fn run(a: Args) -> Result<()> {
    let t0 = Instant::now();
    let (sys, source) = load_system(a.system.as_deref(), "paper-real")?;
    let model = match a.lens {
        Model::Ideal => PhaseModel::Ideal,
        Model::Quantized => PhaseModel::Quantized { levels: a.levels },
    };
    let lens = crate::inputs::lens_of(&sys, model);
    lens.validate().map_err(bad_input)?;
    let lambda =
        a.wavelength.as_deref().map(|w| quantity("--wavelength", w, Dimension::Length)).transpose()?.unwrap_or(sys.design_wavelength);
    if !(lambda.is_finite() && lambda > 0.0) {
        return Err(bad_input(format!("--wavelength: expected a length > 0, got {lambda:e} m")));
    }
    let z = a.z.as_deref().map(|t| quantity("--z", t, Dimension::Length)).transpose()?.unwrap_or(lens.focal_length_at(lambda));
    if !(z.is_finite() && z > 0.0) {
        return Err(bad_input(format!("--z: expected a distance > 0 behind the lens, got {z:e} m")));
    }
    let half = quantity("--window", &a.window, Dimension::Length)?;
    if !(half.is_finite() && half > 0.0) {
        return Err(bad_input(format!("--window: expected a half width > 0, got {half:e} m")));
    }
    if !(3..=2001).contains(&a.samples) {
        return Err(bad_input(format!("--samples: expected 3 to 2001, got {}", a.samples)));
    }
    if let Some(t) = a.accuracy
        && !(t.is_finite() && t > 0.0 && t < 1.0)
    {
        return Err(bad_input(format!("--accuracy: expected a relative error in (0, 1), got {t}")));
    }
    let forced = a.pitch.as_deref().map(|p| quantity("--pitch", p, Dimension::Length)).transpose()?;
    if let Some(p) = forced
        && !(p.is_finite() && p > 0.0)
    {
        return Err(bad_input(format!("--pitch: expected a length > 0, got {p:e} m")));
    }
    let xs: Vec<f64> = (0..a.samples).map(|i| -half + 2.0 * half * i as f64 / (a.samples - 1) as f64).collect();
    let base = Request { wavelength: lambda, aperture: lens.width, na: lens.na(lambda), z, output_half_width: half, pitch: forced };
    let mut warnings = Vec::new();
    if lens.needs_lattice(lambda) && forced.is_none() {
        warnings.push(format!(
            "the {} lens at {:.1} nm is constant per 416 nm cell (or wrapped off its design wavelength): its lattice matters, but the planner samples the bandwidth; pass --pitch 416nm to resolve the cells",
            lens.model.describe(),
            lambda * 1e9
        ));
    }
    // The direct sum's cost is known before any solve: refuse a reference that would not fit.
    let reference_grid = a.reference.then(|| {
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
    // Every solve's pitch, grid and time, for the JSON.
    let mut log: Vec<(f64, usize, f64)> = Vec::new();
    let (s, changes, met) = match a.accuracy {
        None => {
            let s = solve(&lens, lambda, z, &xs, &base)?;
            log.push((s.plan.pitch, s.plan.n * s.plan.pad, s.seconds));
            (s, Vec::new(), false)
        }
        Some(target) => {
            let r = planner::refine(&base, target, MAX_STEPS, |p: &planner::Plan| -> Result<(Solve, Vec<Complex64>)> {
                // The first plan is the caller's request (pitch forced or not); later ones force the finer pitch.
                let req = if log.is_empty() { base } else { Request { pitch: Some(p.pitch), ..base } };
                let s = solve(&lens, lambda, z, &xs, &req)?;
                log.push((s.plan.pitch, s.plan.n * s.plan.pad, s.seconds));
                let cut = s.cut.clone();
                Ok((s, cut))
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
        let rs = RayleighSommerfeld.line_x(&field, z, 0.0, &xs).map_err(bad_input)?;
        Some(relative_l2(&s.cut, &rs))
    } else {
        None
    };
    let intensity: Vec<f64> = s.cut.iter().map(|c| c.norm_sqr()).collect();
    let fwhm = metalens_sim::analysis::fwhm(&xs, &intensity);
    let dir = out_dir(&a.out)?;
    let mut files = Vec::new();
    {
        let img = s.plane(z, &xs)?.mapv(|c| c.norm_sqr());
        let peak = img.iter().cloned().fold(0.0, f64::max).max(f64::MIN_POSITIVE);
        let path = dir.join("intensity.npy");
        optics_core::io::write_npy(&path, &img)?;
        files.push(path);
        let um = 1e6;
        let map = optics_core::plot::Heatmap::new(
            format!("Intensity {:.3} mm behind the lens, {:.0} nm ({:?})", z * 1e3, lambda * 1e9, s.plan.method),
            img.mapv(|v| v / peak),
            (-half * um, half * um),
            (-half * um, half * um),
        )
        .labels("x (um)", "y (um)", "intensity / peak");
        files.extend(map.save(&dir.join("intensity"))?);
    }
    let csv: String = std::iter::once("x_m,re,im,intensity\n".to_string())
        .chain(xs.iter().zip(&s.cut).map(|(x, c)| format!("{x:.6e},{:.9e},{:.9e},{:.9e}\n", c.re, c.im, c.norm_sqr())))
        .collect();
    let cut_path = dir.join("x_cut.csv");
    optics_core::io::write_bytes(&cut_path, csv.as_bytes())?;
    files.push(cut_path);
    let plan_json = |p: &planner::Plan| {
        json!({
            "method": format!("{:?}", p.method), "pitch_m": p.pitch, "n": p.n, "pad": p.pad,
            "grid": p.n * p.pad, "window_needed_m": p.window_needed, "explanation": p.explanation, "warnings": p.warnings,
        })
    };
    let steps: Vec<Value> = log
        .iter()
        .enumerate()
        .map(|(i, &(pitch, grid, seconds))| json!({ "pitch_m": pitch, "grid": grid, "seconds": seconds, "change_to_next_rel_l2": changes.get(i) }))
        .collect();
    let mut v = json!({
        "system": source, "lens_model": lens.model.describe(), "wavelength_m": lambda, "z_m": z,
        "window_half_m": half, "samples": a.samples,
        "plan": plan_json(&s.plan), "refinements": steps,
        "accuracy_target": a.accuracy, "accuracy_met": a.accuracy.map(|_| met), "estimated_rel_error": estimate, "reference_rel_l2": reference,
        "fwhm_x_m": fwhm, "peak_intensity": intensity.iter().cloned().fold(0.0, f64::max),
        "warnings": warnings, "seconds": t0.elapsed().as_secs_f64(),
    });
    let path = dir.join("propagate.json");
    files.push(path.clone());
    v["files"] = json!(files);
    write_json(&path, &v)?;
    let explain = a.explain;
    finish(a.json, &v, &warnings, || {
        let mut t = format!(
            "{} lens, {:.1} nm, z = {:.4} mm: {:?} at pitch {:.3} um, grid {}{}",
            lens.model.describe(),
            lambda * 1e9,
            z * 1e3,
            s.plan.method,
            s.plan.pitch * 1e6,
            s.plan.n * s.plan.pad,
            fwhm.map_or(String::new(), |f| format!(", FWHM x {:.3} um", f * 1e6))
        );
        if let Some(e) = estimate {
            t += &format!("\nestimated error {e:.2e} (relative L2 change of the x cut over the last {REFINE}x pitch refinement)");
        }
        if let Some(r) = reference {
            t += &format!("\nagainst the Rayleigh-Sommerfeld sum: {r:.2e} (relative L2 of the x cut)");
        }
        if explain {
            for line in &s.plan.explanation {
                t += &format!("\n  plan: {line}");
            }
        }
        t + &format!("\n-> {}", dir.display())
    })
}
