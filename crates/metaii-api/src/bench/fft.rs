//! `metaii bench fft`: the forward 2-D complex FFT of a `size x size` array, in place, plan made once (its
//! time reported apart), the input restored between runs.

use crate::context::Context;
use crate::error::{Result, bad_input};
use crate::timing::{cpu_model, median};
use ndarray::Array2;
use num_complex::Complex;
use optics_core::fft::{Direction, Fft2Planner, Float, Parallelism};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Floating-point precision of the transform.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// Single precision.
    F32,
    /// Double precision.
    #[default]
    F64,
}

impl Precision {
    /// `f32` or `f64`.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
}

/// What to time (`Default` is the command's defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// Array edge (2 to 8192): the transform is `size x size`.
    pub size: usize,
    /// Precision.
    pub precision: Precision,
    /// Timed runs (1 to 10000) after one warm-up run; `None`: as many as fit in about 3 s, at least 5.
    pub runs: Option<usize>,
}

impl Default for Request {
    fn default() -> Self {
        Request { size: 2048, precision: Precision::F64, runs: None }
    }
}

/// The timing; serialises to the JSON `metaii bench fft --json` prints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Array edge.
    pub size: usize,
    /// `f32` or `f64`.
    pub precision: String,
    /// Median seconds per transform.
    pub median_s: f64,
    /// Fastest run.
    pub min_s: f64,
    /// Timed runs.
    pub runs: usize,
    /// Seconds to make the plan.
    pub plan_s: f64,
    /// Threads the transform ran on.
    pub threads: usize,
    /// `5 N log2 N / median` for `N = size^2` points, in GFLOP/s (the conventional FFT operation count).
    pub gflops: f64,
    /// Always `forward`.
    pub direction: String,
    /// The CPU model.
    pub cpu: String,
}

/// Threads a parallelism runs on.
pub fn threads(p: Parallelism) -> usize {
    match p {
        Parallelism::Sequential => 1,
        Parallelism::Rayon => rayon::current_num_threads(),
    }
}

/// Time the transform.
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    // 8192^2 complex f64 is 1 GiB per array and the benchmark holds two.
    if req.size < 2 || req.size > 8192 {
        return Err(bad_input(format!("--size: expected 2 to 8192, got {}", req.size)));
    }
    if let Some(r) = req.runs.filter(|r| !(1..=10_000).contains(r)) {
        return Err(bad_input(format!("--runs: expected 1 to 10000, got {r}")));
    }
    let t = match req.precision {
        Precision::F32 => time_fft::<f32>(req.size, req.runs, ctx)?,
        Precision::F64 => time_fft::<f64>(req.size, req.runs, ctx)?,
    };
    let n = (req.size * req.size) as f64;
    Ok(Report {
        size: req.size,
        precision: req.precision.name().into(),
        median_s: t.median,
        min_s: t.min,
        runs: t.runs,
        plan_s: t.plan,
        threads: threads(ctx.parallelism),
        gflops: 5.0 * n * n.log2() / t.median / 1e9,
        direction: "forward".into(),
        cpu: cpu_model(),
    })
}

impl Report {
    /// The line `metaii bench fft` prints.
    pub fn text(&self) -> String {
        format!(
            "fft {0}x{0} {1}: median {2:.2} ms, min {3:.2} ms over {4} runs, {5:.1} GFLOP/s, {6} threads ({7})",
            self.size,
            self.precision,
            self.median_s * 1e3,
            self.min_s * 1e3,
            self.runs,
            self.gflops,
            self.threads,
            self.cpu
        )
    }
}

struct Timing {
    median: f64,
    min: f64,
    runs: usize,
    plan: f64,
}

fn time_fft<T: Float>(n: usize, runs: Option<usize>, ctx: &Context) -> Result<Timing> {
    let t0 = Instant::now();
    let plan = Fft2Planner::<T>::new().plan(n, n);
    let plan_s = t0.elapsed().as_secs_f64();
    // A deterministic, non-trivial input (no zeros, all phases).
    let input = Array2::from_shape_fn((n, n), |(r, c)| {
        let t = (r * 7919 + c * 104_729) as f64 * 1e-3;
        Complex::new(T::from_f64(t.sin()).unwrap_or_else(T::zero), T::from_f64((1.3 * t).cos()).unwrap_or_else(T::zero))
    });
    let mut data = input.clone();
    let warm = Instant::now();
    plan.process(&mut data, Direction::Forward, ctx.parallelism)?;
    let one = warm.elapsed().as_secs_f64().max(1e-6);
    let runs = runs.unwrap_or(((3.0 / one) as usize).clamp(5, 200));
    let shown = one * runs as f64 > 1.0;
    if shown {
        ctx.progress.begin(&format!("fft {n}x{n}"), runs as u64);
    }
    let mut times = Vec::with_capacity(runs);
    for _ in 0..runs {
        data.assign(&input);
        let t = Instant::now();
        plan.process(&mut data, Direction::Forward, ctx.parallelism)?;
        times.push(t.elapsed().as_secs_f64());
        ctx.progress.advance(1);
    }
    if shown {
        ctx.progress.end();
    }
    let min = times.iter().copied().fold(f64::INFINITY, f64::min);
    Ok(Timing { median: median(times), min, runs, plan: plan_s })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_transform_is_timed_and_reported() {
        let r = run(&Request { size: 64, precision: Precision::F32, runs: Some(3) }, &Context::sequential()).unwrap();
        assert_eq!((r.size, r.runs, r.threads, r.precision.as_str()), (64, 3, 1, "f32"));
        assert!(r.min_s <= r.median_s && r.gflops > 0.0 && !r.cpu.is_empty());
        let back: Report = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(back, r);
    }

    #[test]
    fn bad_sizes_and_run_counts_are_refused_as_input() {
        let e = run(&Request { size: 1, ..Request::default() }, &Context::sequential()).unwrap_err();
        assert!(e.is_input() && e.to_string() == "--size: expected 2 to 8192, got 1", "{e}");
        let e = run(&Request { size: 8, runs: Some(0), ..Request::default() }, &Context::sequential()).unwrap_err();
        assert!(e.is_input() && e.to_string() == "--runs: expected 1 to 10000, got 0", "{e}");
    }
}
