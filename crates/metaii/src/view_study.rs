//! `metaii bench view`, `metaii study view` and `metaii resolution`: flags to the library's requests
//! ([`metaii_api::bench::view`], [`metaii_api::study::view`], [`metaii_api::resolution`]), the reports written
//! and printed.

use crate::inputs::{print_json, quantity};
use crate::progress::Bar;
use anyhow::Result;
use metaii_api::bench::view as bench_view;
use metaii_api::resolution;
use metaii_api::study::view as study_view;
use optics_core::units::Dimension;
use std::path::PathBuf;

/// Arguments of `metaii bench view`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Timed runs of the fast method (the reference runs twice).
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Pupil rays per retinal sample of the reference.
    #[arg(long, default_value_t = 400)]
    pub rays: usize,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

impl BenchArgs {
    /// The library request these flags ask for.
    pub fn request(&self) -> bench_view::Request {
        bench_view::Request { runs: self.runs, rays: self.rays, ..bench_view::Request::default() }
    }
}

/// Arguments of `metaii study view`.
#[derive(clap::Args, Debug)]
pub struct StudyArgs {
    /// Output directory (the committed charts live in docs/view/).
    #[arg(long, default_value = "out/study-view")]
    pub out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Run `metaii bench view`.
pub fn bench(a: BenchArgs) -> Result<()> {
    let bar = Bar::new(!a.json);
    let report = bench_view::run(&a.request(), &crate::context(&bar))?;
    if a.json {
        print_json(&report)
    } else {
        println!("{}", report.text());
        Ok(())
    }
}

/// Run `metaii study view`.
pub fn study(a: StudyArgs) -> Result<()> {
    let bar = Bar::new(!a.json);
    let mut report = study_view::run(&study_view::Request::default(), &crate::context(&bar))?;
    let files = report.write(&a.out)?;
    if a.json {
        print_json(&report)
    } else {
        print!("{}", report.text());
        println!("wrote {} files to {}", files.len(), a.out.display());
        Ok(())
    }
}

/// Arguments of `metaii resolution`.
#[derive(clap::Args, Debug)]
pub struct ResolutionArgs {
    /// Output directory.
    #[arg(long, default_value = "out/resolution")]
    pub out: PathBuf,
    /// System file (default: the paper's AR system, where the paper measured its resolution).
    #[arg(long)]
    pub system: Option<String>,
    /// Depth of the ring target (the paper: 355 mm from the array).
    #[arg(long, default_value = "-355mm", allow_hyphen_values = true)]
    pub ring_z: String,
    /// Ring width (the paper: 14.2 mm / 33 voxels).
    #[arg(long, default_value = "0.4303mm")]
    pub ring_width: String,
    /// Angular frequency of the through-focus grating, in cycles per degree.
    #[arg(long, default_value_t = 3.0)]
    pub cycles_per_degree: f64,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

impl ResolutionArgs {
    /// The library request these flags ask for.
    pub fn request(&self) -> Result<resolution::Request> {
        Ok(resolution::Request {
            system: self.system.clone(),
            ring_z: quantity("--ring-z", &self.ring_z, Dimension::Length)?,
            ring_width: quantity("--ring-width", &self.ring_width, Dimension::Length)?,
            cycles_per_degree: self.cycles_per_degree,
        })
    }
}

/// Run `metaii resolution`.
pub fn resolution(a: ResolutionArgs) -> Result<()> {
    let bar = Bar::new(!a.json);
    let mut report = resolution::run(&a.request()?, &crate::context(&bar))?;
    report.write(&a.out)?;
    if a.json {
        print_json(&report)
    } else {
        print!("{}", report.text());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct BenchCli {
        #[command(flatten)]
        args: BenchArgs,
    }

    #[derive(Parser)]
    struct ResolutionCli {
        #[command(flatten)]
        args: ResolutionArgs,
    }

    #[test]
    fn the_flag_defaults_are_the_request_defaults() {
        assert_eq!(BenchCli::parse_from(["bench"]).args.request(), bench_view::Request::default());
        assert_eq!(ResolutionCli::parse_from(["resolution"]).args.request().unwrap(), resolution::Request::default());
    }
}
