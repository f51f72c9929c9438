//! `metaii study ...`: accuracy-against-time studies that write tables and charts into docs/.

use crate::inputs::{out_dir, print_json};
use anyhow::Result;
use metaii_api::study::propagation as prop_study;
use std::path::PathBuf;

/// What to study.
#[derive(clap::Subcommand, Debug)]
pub enum What {
    /// Propagation methods on the paper's lens: error of the x cut against Rayleigh-Sommerfeld, and time.
    Propagation(PropArgs),
    /// EIA rendering of continuous-depth (RGB-D) scenes: PSNR against the ray-traced reference, and frame
    /// time, for 1-64 layers by the look-up table and the viewpoint method, and for ray tracing itself.
    Render(RenderArgs),
    /// Retinal images: error against a converged ray-sampled eye and time, for the fast method and the
    /// reference at several ray counts, and the fast method's failure regions (view angle, pupil clipping).
    View(crate::view_study::StudyArgs),
    /// RCWA on the paper's cell: phase and T00 error against retained orders and solve time for Laurent's
    /// and Li's rules, against the converged value extrapolated from Li's sequence.
    Rcwa(crate::rcwa_study::StudyArgs),
}

/// Arguments of `metaii study render`.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Output directory (the committed charts live in docs/render/).
    #[arg(long, default_value = "out/study-render")]
    pub out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `metaii study propagation`.
#[derive(clap::Args, Debug)]
pub struct PropArgs {
    /// Output directory (the committed charts live in docs/propagation/).
    #[arg(long, default_value = "out/study-propagation")]
    pub out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Print the planner's reasoning for each distance (always in the JSON as `plans`).
    #[arg(long)]
    pub explain: bool,
}

/// Run a study.
pub fn run(w: What) -> Result<()> {
    match w {
        What::Propagation(a) => propagation(a),
        What::Render(a) => render(a),
        What::View(a) => crate::view_study::study(a),
        What::Rcwa(a) => crate::rcwa_study::study(a),
    }
}

impl PropArgs {
    /// The library request these flags ask for (the paper's seven distances).
    pub fn request(&self) -> prop_study::Request {
        prop_study::Request::default()
    }
}

fn propagation(a: PropArgs) -> Result<()> {
    let dir = out_dir(&a.out)?;
    let bar = crate::progress::Bar::new(!a.json);
    let mut r = prop_study::run(&a.request(), &crate::context(&bar))?;
    r.write(&dir)?;
    if a.json {
        print_json(&r)
    } else {
        print!("{}", r.text_explained(a.explain));
        Ok(())
    }
}

/// Run `metaii study render`.
fn render(a: RenderArgs) -> Result<()> {
    // The folder first: a bad --out is refused before minutes of work.
    out_dir(&a.out)?;
    let bar = crate::progress::Bar::new(!a.json);
    let ctx = crate::context(&bar);
    let mut report = metaii_api::study::render::run(&metaii_api::study::render::Request::default(), &ctx)?;
    report.write(&a.out)?;
    if a.json {
        print_json(&report)
    } else {
        print!("{}", report.text());
        println!("wrote {}", a.out.display());
        Ok(())
    }
}
