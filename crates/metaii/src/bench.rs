//! `metaii bench ...`: timings measured by the program itself, for docs/benchmarks.md.

use crate::inputs::print_json;
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use ndarray::Array2;
use num_complex::Complex;
use optics_core::fft::{Direction, Fft2Planner, Float, Parallelism};
use serde_json::json;
use std::time::{Duration, Instant};

/// What to benchmark.
#[derive(clap::Subcommand, Debug)]
pub enum What {
    /// Forward 2-D complex FFT of a size x size array (in place, plan cached, input restored between runs).
    Fft(FftArgs),
}

/// Arguments of `metaii bench fft`.
#[derive(clap::Args, Debug)]
pub struct FftArgs {
    /// Array edge: the transform is size x size.
    #[arg(long, default_value_t = 2048)]
    pub size: usize,
    /// Precision: f32 or f64.
    #[arg(long, default_value = "f64")]
    pub precision: String,
    /// Timed runs (after one warm-up run); default: as many as fit in about 3 s, at least 5.
    #[arg(long)]
    pub runs: Option<usize>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Run a benchmark.
pub fn run(w: What) -> Result<()> {
    match w {
        What::Fft(a) => fft(a),
    }
}

fn fft(a: FftArgs) -> Result<()> {
    // 8192^2 complex f64 is 1 GiB per array and the benchmark holds two.
    if a.size < 2 || a.size > 8192 {
        return Err(crate::bad_input(format!("--size: expected 2 to 8192, got {}", a.size)));
    }
    if let Some(r) = a.runs.filter(|r| !(1..=10_000).contains(r)) {
        return Err(crate::bad_input(format!("--runs: expected 1 to 10000, got {r}")));
    }
    let r = match a.precision.as_str() {
        "f32" => time_fft::<f32>(a.size, a.runs),
        "f64" => time_fft::<f64>(a.size, a.runs),
        other => return Err(crate::bad_input(format!("--precision: expected f32 or f64, got `{other}`"))),
    };
    let n = (a.size * a.size) as f64;
    // The conventional FFT operation count, 5 N log2 N, for N = size^2 points.
    let gflops = 5.0 * n * n.log2() / r.median / 1e9;
    let out = json!({
        "size": a.size,
        "precision": a.precision,
        "median_s": r.median,
        "min_s": r.min,
        "runs": r.runs,
        "plan_s": r.plan,
        "threads": rayon::current_num_threads(),
        "gflops": gflops,
        "direction": "forward",
    });
    if a.json {
        print_json(&out)
    } else {
        println!(
            "fft {0}x{0} {1}: median {2:.2} ms, min {3:.2} ms over {4} runs, {5:.1} GFLOP/s, {6} threads",
            a.size,
            a.precision,
            r.median * 1e3,
            r.min * 1e3,
            r.runs,
            gflops,
            rayon::current_num_threads()
        );
        Ok(())
    }
}

struct Timing {
    median: f64,
    min: f64,
    runs: usize,
    plan: f64,
}

fn time_fft<T: Float>(n: usize, runs: Option<usize>) -> Timing {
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
    // Cannot fail: the array was made with the plan's shape and standard layout.
    plan.process(&mut data, Direction::Forward, Parallelism::Rayon).expect("planned shape");
    let one = warm.elapsed().as_secs_f64().max(1e-6);
    let runs = runs.unwrap_or(((3.0 / one) as usize).clamp(5, 200));
    let bar = if one * runs as f64 > 1.0 { ProgressBar::new(runs as u64) } else { ProgressBar::hidden() };
    bar.set_style(ProgressStyle::with_template("{msg} {bar:30} {pos}/{len} {elapsed}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    bar.set_message(format!("fft {n}x{n}"));
    let mut times = Vec::with_capacity(runs);
    for _ in 0..runs {
        data.assign(&input);
        let t = Instant::now();
        plan.process(&mut data, Direction::Forward, Parallelism::Rayon).expect("planned shape");
        times.push(t.elapsed());
        bar.inc(1);
    }
    bar.finish_and_clear();
    times.sort();
    let median = median(&times);
    Timing { median, min: times[0].as_secs_f64(), runs, plan: plan_s }
}

fn median(sorted: &[Duration]) -> f64 {
    let n = sorted.len();
    if n % 2 == 1 { sorted[n / 2].as_secs_f64() } else { (sorted[n / 2 - 1] + sorted[n / 2]).as_secs_f64() / 2.0 }
}
