//! `metaii propagate`: flags to [`metaii_api::propagate::Request`], the report written and printed (the
//! accuracy target and the planner are explained in the library module).

use crate::inputs::{finish, out_dir, quantity};
use anyhow::Result;
use metaii_api::propagate;
use metaii_api::propagate::{Model as LensModel, Report, Request};
use optics_core::units::Dimension;
use std::path::PathBuf;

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

impl Args {
    /// The library request these flags ask for.
    pub fn request(&self) -> Result<Request> {
        let len = |flag: &str, v: Option<&str>| v.map(|t| quantity(flag, t, Dimension::Length)).transpose();
        Ok(Request {
            system: self.system.clone(),
            lens: match self.lens {
                Model::Ideal => LensModel::Ideal,
                Model::Quantized => LensModel::Quantized,
            },
            levels: self.levels,
            z: len("--z", self.z.as_deref())?,
            wavelength: len("--wavelength", self.wavelength.as_deref())?,
            window: quantity("--window", &self.window, Dimension::Length)?,
            samples: self.samples,
            pitch: len("--pitch", self.pitch.as_deref())?,
            accuracy: self.accuracy,
            reference: self.reference,
        })
    }
}

/// Run `metaii propagate`.
pub fn run(a: Args) -> Result<()> {
    let req = a.request()?;
    let mut report: Report = propagate::run(&req, &crate::context(&metaii_api::Silent))?;
    report.write(&out_dir(&a.out)?)?;
    finish(a.json, &report, &report.warnings, || report.text_explained(a.explain))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    #[test]
    fn the_flag_defaults_are_the_request_defaults() {
        assert_eq!(Cli::parse_from(["propagate"]).args.request().unwrap(), Request::default());
    }
}
