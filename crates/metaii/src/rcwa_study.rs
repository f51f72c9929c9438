//! `metaii study rcwa` and `metaii bench rcwa`: flags to [`metaii_api::study::rcwa::Request`] and
//! [`metaii_api::bench::rcwa::Request`], the reports printed (the study's charts written under `--out`).

use crate::inputs::{out_dir, print_json};
use crate::progress::Bar;
use anyhow::Result;
use metaii_api::bench::rcwa as bench_rcwa;
use metaii_api::study::rcwa as study_rcwa;
use std::path::PathBuf;

/// Arguments of `metaii study rcwa`.
#[derive(clap::Args, Debug)]
pub struct StudyArgs {
    /// Output directory (the committed charts live in docs/rcwa/).
    #[arg(long, default_value = "out/study-rcwa")]
    pub out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `metaii bench rcwa`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Retained orders of the single-solve timing.
    #[arg(long, default_value_t = 197)]
    pub harmonics: usize,
    /// Timed runs of each single solve.
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

impl BenchArgs {
    /// The library request these flags ask for.
    pub fn request(&self) -> bench_rcwa::Request {
        bench_rcwa::Request { harmonics: self.harmonics, runs: self.runs, ..bench_rcwa::Request::default() }
    }
}

/// Run `metaii study rcwa`.
pub fn study(a: StudyArgs) -> Result<()> {
    let dir = out_dir(&a.out)?;
    let bar = Bar::new(!a.json);
    let mut report = study_rcwa::run(&study_rcwa::Request::default(), &crate::context(&bar))?;
    report.write(&dir)?;
    if a.json {
        print_json(&report)
    } else {
        print!("{}", report.text());
        println!("-> {}", dir.display());
        Ok(())
    }
}

/// Run `metaii bench rcwa`.
pub fn bench(a: BenchArgs) -> Result<()> {
    let bar = Bar::new(!a.json);
    let report = bench_rcwa::run(&a.request(), &crate::context(&bar))?;
    if a.json {
        print_json(&report)
    } else {
        println!("{}", report.text());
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

    #[test]
    fn the_flag_defaults_are_the_request_defaults() {
        assert_eq!(BenchCli::parse_from(["bench"]).args.request(), bench_rcwa::Request::default());
    }
}
