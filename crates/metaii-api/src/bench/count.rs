//! `metaii bench count CASE --reps N`: one hot path, set up once, then run `N` times on the calling thread,
//! for counting instructions under valgrind (`scripts/bench_counts.py`; docs/benchmarks.md). Counts do not
//! move with the machine's load as timings do, so a change's cost shows as a ratio of counts. The script
//! runs each case with `N = 0` and `N = 2` and takes half the difference: the set-up cancels.
//!
//! Every case runs on one thread (`Parallelism::Sequential`), whatever the context asks, and does the same
//! work on every run (no cache is hit the second time): see [`CASES`].

use crate::context::Context;
use crate::error::{Result, bad_input, failed};
use crate::timing::cpu_model;
use optics_core::fft::Parallelism;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The cases, with what one run does.
pub const CASES: &[(&str, &str)] = &[
    ("fft", "forward 2-D complex FFT of 512 x 512 f64, in place (plan made in the set-up)"),
    ("propagation", "the paper's lens sampled at the planner's pitch, one angular spectrum and its focal-plane x cut (201 points)"),
    ("rcwa", "one solve of the paper's cell, 300 nm square pillar, 547 nm, 197 orders, Li's rule (no solver cache)"),
    (
        "rcwa-circle",
        "the same with a 300 nm circular pillar, Li's normal-vector rule (the normal field cached by the solver in the set-up, as a sweep has it)",
    ),
    ("rcwa-reference", "the square pillar's solve by the reference path: complex arithmetic, S-matrices and star products"),
    ("render", "one 400 x 400 x 8 frame of the bench scene by the separable plan, portable kernel"),
    ("render-composite", "the same frame by the composite plan, portable build (the composite kernel)"),
    ("render-lit-copy", "the same frame by the separable plan, copying each voxel row's lit runs (the lit-copy kernel)"),
    ("view", "one 512 x 512 retinal image of the paper's focus-cue scene through a prepared eye"),
    ("objective", "a point objective of a 100 um lens on 256 x 256 cells lit at 10 deg: one shifted angular spectrum, padded 2x"),
    ("gradient", "the same objective and its derivative for every cell's phase: one forward and one backward propagation"),
];

/// What to run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// One of [`CASES`].
    pub case: String,
    /// Runs after the set-up (0 runs the set-up alone).
    pub reps: usize,
}

impl Default for Request {
    fn default() -> Self {
        Request { case: "fft".into(), reps: 1 }
    }
}

/// What ran; serialises to the JSON of `metaii bench count --json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The case.
    pub case: String,
    /// What one run does.
    pub description: String,
    /// Runs after the set-up.
    pub reps: usize,
    /// Seconds of the set-up.
    pub setup_s: f64,
    /// Seconds of the runs (all of them).
    pub runs_s: f64,
    /// The CPU model.
    pub cpu: String,
}

/// The set-up's seconds (since `t`) and the seconds of `reps` runs of `body`.
fn repeat(t: Instant, reps: usize, mut body: impl FnMut() -> Result<()>) -> Result<(f64, f64)> {
    let setup_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    for _ in 0..reps {
        body()?;
    }
    Ok((setup_s, t.elapsed().as_secs_f64()))
}

/// Set up `case` and run it `reps` times: the seconds of each part.
fn case(case: &str, reps: usize) -> Result<(f64, f64)> {
    let seq = Parallelism::Sequential;
    let t = Instant::now();
    match case {
        "fft" => {
            use optics_core::fft::{Direction, Fft2Planner};
            let plan = Fft2Planner::<f64>::new().plan(512, 512);
            let mut data = ndarray::Array2::from_shape_fn((512, 512), |(r, c)| num_complex::Complex::new((r * 7 + c) as f64 % 13.0, 0.5));
            repeat(t, reps, || plan.process(&mut data, Direction::Forward, seq).map_err(failed))
        }
        "propagation" => {
            use crate::study::propagation::{APERTURE, F, HALF, LAMBDA, lens, lens_na};
            use metalens_sim::propagation::planner::{Request as PlanRequest, plan};
            use metalens_sim::propagation::{AngularSpectrumPlane, Plans};
            let plans = Plans::new(seq);
            let p =
                plan(&PlanRequest { wavelength: LAMBDA, aperture: APERTURE, na: lens_na(), z: F, output_half_width: HALF, pitch: None })
                    .map_err(|r| failed(r.0))?;
            let xs: Vec<f64> = (0..=200).map(|i| -HALF + 2.0 * HALF * i as f64 / 200.0).collect();
            // A first run plans the FFT, so that the counted runs reuse it as a caller's would.
            let field = lens(p.pitch)?;
            AngularSpectrumPlane::new(&field, p.pad, false, &plans).map_err(failed)?;
            repeat(t, reps, || {
                let field = lens(p.pitch)?;
                let plane = AngularSpectrumPlane::new(&field, p.pad, false, &plans).map_err(failed)?;
                std::hint::black_box(plane.line_x(F, 0.0, &xs).map_err(failed)?);
                Ok(())
            })
        }
        "rcwa" | "rcwa-circle" | "rcwa-reference" => {
            use metalens_sim::library::LibrarySpec;
            use metalens_sim::rcwa::{Incidence, Settings, solve};
            let lambda = ii_render::system::paper::DESIGN_WAVELENGTH;
            let spec = LibrarySpec { circular: case == "rcwa-circle", ..LibrarySpec::paper() };
            let cell = spec.cell(Some(300e-9), lambda).map_err(failed)?;
            let settings = if case == "rcwa-reference" { Settings::new(197).reference() } else { Settings::new(197) };
            let inc = Incidence::normal_x(lambda);
            if case == "rcwa-circle" {
                let solver = metalens_sim::rcwa::Solver::new();
                solver.solve(&cell, &inc, &settings).map_err(failed)?;
                return repeat(t, reps, || solver.solve(&cell, &inc, &settings).map(|s| drop(std::hint::black_box(s))).map_err(failed));
            }
            repeat(t, reps, || solve(&cell, &inc, &settings).map(|s| drop(std::hint::black_box(s))).map_err(failed))
        }
        "render" | "render-composite" | "render-lit-copy" => {
            use ii_render::lut::{Calibration, Kernel, SeparableLut};
            let (sys, _) = crate::input::load_system(None, "paper-real")?;
            let sc = crate::input::builtin_scene("bench8", &sys)?;
            let plan = SeparableLut::build(&sys, &sc.layers, &Calibration::default()).map_err(failed)?;
            let mut out = vec![0u8; sys.resolution[0] * sys.resolution[1] * 3];
            let kernel = match case {
                "render" => Kernel::Portable,
                "render-composite" => Kernel::Composite,
                _ => Kernel::LitCopy,
            };
            repeat(t, reps, || plan.render_kernel(&sc, &mut out, seq, kernel).map_err(failed))
        }
        "view" => {
            use ii_view::eye::Eye;
            use ii_view::focus::render_eia;
            use ii_view::image::{ViewOptions, Viewer};
            let (sys, layers, cdp) = crate::study::view::paper()?;
            let eia = render_eia(&sys, layers).map_err(failed)?;
            let mut opts = ViewOptions::default_for(&sys).map_err(failed)?;
            opts.parallelism = seq;
            let mut viewer = Viewer::new(&sys, &Eye::of_system(&sys, cdp), &opts).map_err(failed)?;
            repeat(t, reps, || viewer.image(&eia).map(|i| drop(std::hint::black_box(i))).map_err(failed))
        }
        "objective" | "gradient" => {
            use metalens_sim::gradient::FocalObjective;
            use metalens_sim::propagation::{Plans, ShiftedAngularSpectrum};
            // A 100 um lens of f = 1.2 mm at 547 nm on 256 x 256 cells of 0.416 um, lit at 10 deg.
            let (n, a, lambda, f) = (256, 0.416e-6, 547e-9, 1.2e-3);
            let grid = optics_core::Grid::square(n, a).map_err(failed)?;
            let k = std::f64::consts::TAU / lambda;
            let field = optics_core::Field::from_fn(grid, lambda, |x, y| {
                if x.abs() < 50e-6 && y.abs() < 50e-6 {
                    num_complex::Complex64::from_polar(1.0, -k * ((x * x + y * y + f * f).sqrt() - f))
                } else {
                    num_complex::Complex64::new(0.0, 0.0)
                }
            })
            .map_err(failed)?;
            let s = 10f64.to_radians().sin();
            let p = ShiftedAngularSpectrum::new(2, (s, 0.0), (f * s / (1.0 - s * s).sqrt(), 0.0));
            let objective = FocalObjective::point(p, f, grid, (n / 2, n / 2)).map_err(failed)?;
            let plans = Plans::new(seq);
            objective.value(&field, &plans).map_err(failed)?;
            if case == "objective" {
                repeat(t, reps, || {
                    objective
                        .value(&field, &plans)
                        .map(|v| {
                            std::hint::black_box(v);
                        })
                        .map_err(failed)
                })
            } else {
                repeat(t, reps, || objective.phase_gradient(&field, &plans).map(|v| drop(std::hint::black_box(v))).map_err(failed))
            }
        }
        other => {
            let names: Vec<&str> = CASES.iter().map(|c| c.0).collect();
            Err(bad_input(format!("case: expected one of {}, got `{other}`", names.join(", "))))
        }
    }
}

/// Set up `req.case`, then run it `req.reps` times (on one thread; `ctx` sets only the time limit).
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let description = CASES.iter().find(|c| c.0 == req.case).map_or("", |c| c.1).to_string();
    if req.reps > 1000 {
        return Err(bad_input(format!("--reps: expected at most 1000, got {}", req.reps)));
    }
    crate::work::check(&format!("bench count {} ({} runs)", req.case, req.reps), req.reps as f64 * 0.1, ctx.max_time)?;
    let (setup_s, runs_s) = case(&req.case, req.reps)?;
    Ok(Report { case: req.case.clone(), description, reps: req.reps, setup_s, runs_s, cpu: cpu_model() })
}

impl Report {
    /// What `metaii bench count` prints.
    pub fn text(&self) -> String {
        format!("{}: set-up {:.3} s, {} runs {:.3} s ({})", self.case, self.setup_s, self.reps, self.runs_s, self.description)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every case sets up and runs; an unknown case and too many runs are refused as input.
    #[test]
    fn every_case_runs_and_bad_cases_are_refused() {
        let ctx = Context::sequential();
        for (case, _) in CASES {
            let r = run(&Request { case: case.to_string(), reps: 1 }, &ctx).unwrap();
            assert!(r.reps == 1 && r.runs_s > 0.0 && !r.description.is_empty() && !r.cpu.is_empty(), "{r:?}");
        }
        let e = run(&Request { case: "fig3".into(), reps: 1 }, &ctx).unwrap_err();
        assert!(
            e.is_input()
                && e.to_string().starts_with(
                    "case: expected one of fft, propagation, rcwa, rcwa-circle, rcwa-reference, render, render-composite, render-lit-copy, view"
                ),
            "{e}"
        );
        let e = run(&Request { case: "fft".into(), reps: 5000 }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().contains("--reps"), "{e}");
    }
}
