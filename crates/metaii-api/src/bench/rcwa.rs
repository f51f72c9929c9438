//! `metaii bench rcwa`: one solve of the paper's cell (300 nm square and circle, 547 nm) under Li's and
//! Laurent's rules, by the default path and the reference one (complex arithmetic, S-matrices), the same without the parity-sector reduction and with the dense algebra on the rayon pool,
//! and the default library of `metaii library` end to end (docs/benchmarks.md).

use crate::context::Context;
use crate::error::{Result, bad_input};
use crate::rcwa::PillarShape;
use crate::timing::{cpu_model, median};
use metalens_sim::library::{LibrarySpec, sweep_with};
use metalens_sim::rcwa::{Factorization, Incidence, Settings, Solution, Solver, orders};
use optics_core::fft::Parallelism;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// What to time; `Default` is the command's defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// Retained orders of the single-solve timing.
    pub harmonics: usize,
    /// Timed runs of each single solve.
    pub runs: usize,
    /// Also time the default library (64 widths x 3 wavelengths) at 197 and at 49 orders.
    pub library: bool,
}

impl Default for Request {
    fn default() -> Self {
        Request { harmonics: 197, runs: 10, library: true }
    }
}

/// One pillar's timings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Case {
    /// Cross-section.
    pub shape: PillarShape,
    /// Width, m.
    pub width_m: f64,
    /// Median solve time, Li's rule, parity sectors, real arithmetic and the direct one-layer solve,
    /// sequential dense algebra (the default), s.
    pub solve_median_s: f64,
    /// The reference path (`Settings::reference`: complex arithmetic, S-matrices and star products), s.
    pub reference_median_s: f64,
    /// Real arithmetic with the S-matrices composed (the direct solve off), s.
    pub real_smatrix_median_s: f64,
    /// The direct solve in complex arithmetic (the real path off), s.
    pub complex_direct_median_s: f64,
    /// `reference / solve`.
    pub reference_speedup: f64,
    /// Largest difference between the default and the reference solve: zero-order fields, total and
    /// per-order powers.
    pub reference_max_difference: f64,
    /// The same under Laurent's rule, s.
    pub laurent_median_s: f64,
    /// The same as the default with the dense algebra on the rayon pool, s.
    pub dense_parallel_median_s: f64,
    /// The whole `2N` space without the symmetry reduction, s.
    pub full_space_median_s: f64,
    /// `full_space / solve`.
    pub symmetry_speedup: f64,
    /// Largest difference of the zero-order field between the reduced and the whole-space solve.
    pub symmetry_max_t00_difference: f64,
}

/// The timings; serialises to the JSON of `metaii bench rcwa --json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// Orders asked.
    pub harmonics: usize,
    /// Orders retained.
    pub orders: usize,
    /// Timed runs per solve.
    pub runs: usize,
    /// Wavelength, m.
    pub wavelength_m: f64,
    /// Square, then circle.
    pub cases: Vec<Case>,
    /// The default library at 197 orders, s (`None` when not asked).
    pub library_s: Option<f64>,
    /// The default library at 49 orders, s.
    pub library_49_s: Option<f64>,
    /// What the library timings are.
    pub library: String,
    /// Threads of the sweep.
    pub threads: usize,
    /// The CPU model.
    pub cpu: String,
}

const LAMBDA: f64 = ii_render::system::paper::DESIGN_WAVELENGTH;

/// Run the benchmark (single solves on the caller's thread; the library's widths under `ctx.parallelism`).
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    if req.runs == 0 || req.harmonics == 0 {
        return Err(bad_input("--runs/--harmonics: expected at least 1"));
    }
    let inc = Incidence::normal_x(LAMBDA);
    let orders_kept = orders((416e-9, 416e-9), req.harmonics).len();
    let seq = Solver::new();
    let par = Solver::new().with_dense_parallelism(Parallelism::Rayon);
    ctx.progress.begin("bench rcwa", 4);
    let mut cases = Vec::new();
    for shape in [PillarShape::Square, PillarShape::Circle] {
        let sp =
            LibrarySpec { circular: shape == PillarShape::Circle, widths: vec![300e-9], wavelengths: vec![LAMBDA], ..LibrarySpec::paper() };
        let cell = sp.cell(Some(300e-9), LAMBDA).map_err(bad_input)?;
        let time = |solver: &Solver, settings: Settings, runs: usize| -> Result<(f64, Solution)> {
            let mut t = Vec::with_capacity(runs);
            let mut last = None;
            for _ in 0..runs {
                let t0 = Instant::now();
                last = Some(solver.solve(&cell, &inc, &settings).map_err(bad_input)?);
                t.push(t0.elapsed().as_secs_f64());
            }
            Ok((median(t), last.expect("runs >= 1")))
        };
        let fast = Settings::new(req.harmonics);
        let (li_s, li) = time(&seq, fast, req.runs)?;
        let (reference_s, reference) = time(&seq, fast.reference(), req.runs)?;
        let (real_s, _) = time(&seq, Settings { direct: false, ..fast }, req.runs)?;
        let (direct_s, _) = time(&seq, Settings { real: false, ..fast }, req.runs)?;
        let (laurent_s, _) = time(&seq, fast.with(Factorization::Laurent), req.runs)?;
        let (dense_par_s, _) = time(&par, fast, req.runs)?;
        ctx.progress.advance(1);
        let (full_s, full) = time(&seq, Settings { symmetry: false, ..fast }, req.runs.div_ceil(3))?;
        ctx.progress.advance(1);
        cases.push(Case {
            shape,
            width_m: 300e-9,
            solve_median_s: li_s,
            reference_median_s: reference_s,
            real_smatrix_median_s: real_s,
            complex_direct_median_s: direct_s,
            reference_speedup: reference_s / li_s,
            reference_max_difference: li.max_difference(&reference),
            laurent_median_s: laurent_s,
            dense_parallel_median_s: dense_par_s,
            full_space_median_s: full_s,
            symmetry_speedup: full_s / li_s,
            symmetry_max_t00_difference: (0..3).map(|k| (li.t00[k] - full.t00[k]).norm()).fold(0.0, f64::max),
        });
    }
    ctx.progress.end();
    // The default library of `metaii library`: 64 widths x 3 wavelengths at 197 orders; and at 49.
    let (mut library_s, mut library49_s) = (None, None);
    if req.library {
        let lib = LibrarySpec::paper();
        let t0 = Instant::now();
        sweep_with(&lib, &Solver::new(), ctx.parallelism).map_err(bad_input)?;
        library_s = Some(t0.elapsed().as_secs_f64());
        let lib49 = LibrarySpec { harmonics: 49, ..lib };
        let t0 = Instant::now();
        sweep_with(&lib49, &Solver::new(), ctx.parallelism).map_err(bad_input)?;
        library49_s = Some(t0.elapsed().as_secs_f64());
    }
    Ok(Report {
        harmonics: req.harmonics,
        orders: orders_kept,
        runs: req.runs,
        wavelength_m: LAMBDA,
        cases,
        library_s,
        library_49_s: library49_s,
        library: "64 widths x 3 wavelengths, square pillars, Li's rule; library_s at 197 orders (the default), library_49_s at 49".into(),
        threads: match ctx.parallelism {
            Parallelism::Sequential => 1,
            Parallelism::Rayon => rayon::current_num_threads(),
        },
        cpu: cpu_model(),
    })
}

impl Report {
    /// The lines `metaii bench rcwa` prints.
    pub fn text(&self) -> String {
        let mut s = String::new();
        for c in &self.cases {
            s += &format!(
                "{} 300 nm, {} orders: {:.4} s (Li), against {:.4} s by the reference path ({:.1}x, differing by {:.1e}); {:.4} s real with S-matrices, {:.4} s direct in complex\n",
                c.shape.name(),
                self.orders,
                c.solve_median_s,
                c.reference_median_s,
                c.reference_speedup,
                c.reference_max_difference,
                c.real_smatrix_median_s,
                c.complex_direct_median_s,
            );
            s += &format!(
                "  {:.4} s (Laurent), {:.4} s with parallel dense algebra, {:.4} s without the symmetry ({:.0}x)\n",
                c.laurent_median_s, c.dense_parallel_median_s, c.full_space_median_s, c.symmetry_speedup
            );
        }
        if let (Some(a), Some(b)) = (self.library_s, self.library_49_s) {
            s += &format!("library 64 x 3: {a:.2} s at 197 orders, {b:.2} s at 49\n");
        }
        s += &format!("({} threads, {})", self.threads, self.cpu);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small run: the symmetry reduction gives the whole-space answer and is faster; bad counts are refused.
    #[test]
    fn the_reduction_is_exact_and_faster() {
        let r = run(&Request { harmonics: 49, runs: 1, library: false }, &Context::sequential()).unwrap();
        assert_eq!(r.cases.len(), 2);
        assert_eq!(r.threads, 1);
        for c in &r.cases {
            assert!(c.symmetry_max_t00_difference < 1e-9, "{}", c.symmetry_max_t00_difference);
            assert!(c.symmetry_speedup > 1.0, "{}", c.symmetry_speedup);
            assert!(c.reference_max_difference < 1e-12 && c.reference_max_difference > 0.0, "{}", c.reference_max_difference);
        }
        assert!(r.library_s.is_none() && !r.cpu.is_empty());
        let back: Report = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(serde_json::to_value(&back).unwrap(), serde_json::to_value(&r).unwrap());
        let e = run(&Request { runs: 0, ..Request::default() }, &Context::sequential()).unwrap_err();
        assert!(e.is_input() && e.to_string() == "--runs/--harmonics: expected at least 1", "{e}");
    }
}
