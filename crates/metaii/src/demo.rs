//! `metaii demo`: [`metaii_api::demo`] run, written under `--out` and printed.

use crate::inputs::print_json;
use anyhow::Result;
use metaii_api::demo;
use std::path::PathBuf;

/// Arguments of `metaii demo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output directory.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Run the demo.
pub fn run(a: Args) -> Result<()> {
    // The folder first: a bad --out is refused before a minute of work.
    metaii_api::output::out_dir(&a.out)?;
    let bar = crate::progress::Bar::new(!a.json);
    let ctx = crate::context(&bar);
    let mut report = demo::run(&demo::Request::default(), &ctx)?;
    let files = report.write(&a.out)?;
    if a.json {
        print_json(&report)
    } else {
        print!("{}", report.text());
        println!("\nwrote {} files to {} in {:.2} s", files.len(), a.out.display(), report.seconds);
        Ok(())
    }
}
