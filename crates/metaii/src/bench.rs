//! `metaii bench ...`: timings measured by the program itself, for docs/benchmarks.md.

use crate::inputs::print_json;
use anyhow::Result;
use metaii_api::bad_input;
use metaii_api::bench::{count, fft, propagation};

/// What to benchmark.
#[derive(clap::Subcommand, Debug)]
pub enum What {
    /// Forward 2-D complex FFT of a size x size array (in place, plan cached, input restored between runs).
    Fft(FftArgs),
    /// The paper's lens, focal-plane x cut: planner-sampled spectrum cut against lattice-sampled
    /// band-limited ASM, with the FWHM of each against the Rayleigh-Sommerfeld reference.
    Propagation(PropArgs),
    /// Elemental-image-array rendering: the look-up tables against the viewpoint reference, same run.
    Render(crate::render::BenchArgs),
    /// Retinal images: the fast method (from nothing and with a prepared eye), the focus-cue set, and the
    /// ray-sampled reference on the same scene.
    View(crate::view_study::BenchArgs),
    /// RCWA: one pillar solve (Li and Laurent), the same without the parity-sector reduction, and the
    /// default library.
    Rcwa(crate::rcwa_study::BenchArgs),
    /// One hot path (the FFT, a propagation, RCWA solves, render frames, a retinal image, the design objective and
    /// its gradient) set up, then run `--reps` times on one thread: for instruction counts under valgrind
    /// (scripts/bench_counts.py).
    Count(CountArgs),
}

/// Arguments of `metaii bench count`.
#[derive(clap::Args, Debug)]
pub struct CountArgs {
    /// The case: fft, propagation, rcwa, rcwa-circle, rcwa-reference, render, render-composite, render-lit-copy,
    /// view, objective or gradient.
    pub case: String,
    /// Runs after the set-up (0: the set-up alone).
    #[arg(long, default_value_t = 1)]
    pub reps: usize,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `metaii bench propagation`.
#[derive(clap::Args, Debug)]
pub struct PropArgs {
    /// Timed runs of the fast method (the lattice baseline runs 3 times).
    #[arg(long, default_value_t = 20)]
    pub runs: usize,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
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
        What::Propagation(a) => propagation(a),
        What::Render(a) => crate::render::bench(a),
        What::View(a) => crate::view_study::bench(a),
        What::Rcwa(a) => crate::rcwa_study::bench(a),
        What::Count(a) => {
            let r = count::run(&count::Request { case: a.case.clone(), reps: a.reps }, &crate::context(&metaii_api::Silent))?;
            crate::inputs::finish(a.json, &r, &[], || r.text())
        }
    }
}

impl PropArgs {
    /// The library request these flags ask for.
    pub fn request(&self) -> propagation::Request {
        propagation::Request { runs: self.runs }
    }
}

impl FftArgs {
    /// The library request these flags ask for.
    pub fn request(&self) -> Result<fft::Request> {
        let precision = match self.precision.as_str() {
            "f32" => fft::Precision::F32,
            "f64" => fft::Precision::F64,
            other => return Err(bad_input(format!("--precision: expected f32 or f64, got `{other}`")).into()),
        };
        Ok(fft::Request { size: self.size, precision, runs: self.runs })
    }
}

fn propagation(a: PropArgs) -> Result<()> {
    let r = propagation::run(&a.request(), &crate::context(&metaii_api::Silent))?;
    if a.json {
        print_json(&r)
    } else {
        println!("{}", r.text());
        Ok(())
    }
}

fn fft(a: FftArgs) -> Result<()> {
    let bar = crate::progress::Bar::new(!a.json);
    let r = fft::run(&a.request()?, &crate::context(&bar))?;
    if a.json {
        print_json(&r)
    } else {
        println!("{}", r.text());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(subcommand)]
        what: What,
    }

    #[test]
    fn the_flag_defaults_are_the_request_defaults() {
        let What::Fft(a) = Cli::parse_from(["bench", "fft"]).what else { panic!("fft") };
        assert_eq!(a.request().unwrap(), fft::Request::default());
        let What::Propagation(a) = Cli::parse_from(["bench", "propagation"]).what else { panic!("propagation") };
        assert_eq!(a.request(), propagation::Request::default());
    }
}
