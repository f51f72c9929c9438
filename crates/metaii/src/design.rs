//! `metaii design field|pillars`: flags to [`metaii_api::design::FieldRequest`] and
//! [`metaii_api::design::PillarsRequest`]; the design's files written under `--out`, the report printed.

use crate::inputs::{finish, quantity};
use anyhow::Result;
use metaii_api::design;
use optics_core::units::Dimension;
use std::path::PathBuf;

/// The designs.
#[derive(clap::Subcommand, Debug)]
pub enum What {
    /// A lens at the array's edge with its phase optimised, by the adjoint gradient, for the directions the
    /// pupil sees it from; Strehl ratios before and after, across the field of view.
    Field(FieldArgs),
    /// Every cell's pillar chosen for the mean focal efficiency at 460, 547 and 630 nm, warm-started from the
    /// nearest-phase rule; both compared at the three wavelengths.
    Pillars(PillarsArgs),
}

/// Arguments of `metaii design pillars`.
#[derive(clap::Args, Debug)]
pub struct PillarsArgs {
    /// System file (TOML), or a built-in name (default paper-real).
    #[arg(long)]
    pub system: Option<String>,
    /// Pillar library CSV (default: the paper's cell by RCWA at the three wavelengths, as fig2's).
    #[arg(long)]
    pub library: Option<PathBuf>,
    /// Pillar levels: the set each cell chooses from.
    #[arg(long, default_value_t = 8)]
    pub levels: usize,
    /// Largest number of assignment steps.
    #[arg(long, default_value_t = 30)]
    pub iterations: usize,
    /// Directory for design.json, the level maps, the history and the figure (nothing is written without it).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

impl PillarsArgs {
    /// The library request these flags ask for.
    pub fn request(&self) -> design::PillarsRequest {
        design::PillarsRequest {
            system: self.system.clone(),
            library: self.library.clone(),
            levels: self.levels,
            iterations: self.iterations,
        }
    }
}

/// Arguments of `metaii design field`.
#[derive(clap::Args, Debug)]
pub struct FieldArgs {
    /// System file (TOML), or a built-in name (default paper-real).
    #[arg(long)]
    pub system: Option<String>,
    /// The lens's chief-ray angle along x, e.g. `10deg` (default: the array's corner lens).
    #[arg(long, allow_hyphen_values = true)]
    pub angle: Option<String>,
    /// Pupil points the lens is corrected for: 1 (the centre) or 5 (the centre and four on the rim).
    #[arg(long, default_value_t = 5)]
    pub pupil_points: usize,
    /// Largest number of gradient-ascent steps.
    #[arg(long, default_value_t = 40)]
    pub iterations: usize,
    /// Phase levels of the realised lenses.
    #[arg(long, default_value_t = 8)]
    pub levels: usize,
    /// Field angles of the sweep across the field of view.
    #[arg(long, default_value_t = 9)]
    pub sweep: usize,
    /// Directory for design.json, the phase maps, the history and the figures (nothing is written without it).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

impl FieldArgs {
    /// The library request these flags ask for.
    pub fn request(&self) -> Result<design::FieldRequest> {
        Ok(design::FieldRequest {
            system: self.system.clone(),
            angle: self.angle.as_deref().map(|a| quantity("--angle", a, Dimension::Angle)).transpose()?,
            pupil_points: self.pupil_points,
            iterations: self.iterations,
            levels: self.levels,
            sweep: self.sweep,
        })
    }
}

/// Run `metaii design ...`.
pub fn run(what: What) -> Result<()> {
    match what {
        What::Field(a) => {
            let req = a.request()?;
            let bar = crate::progress::Bar::new(!a.json);
            let mut report = design::field(&req, &crate::context(&bar))?;
            if let Some(dir) = &a.out {
                report.write(dir)?;
            }
            let warnings = report.warnings.clone();
            finish(a.json, &report, &warnings, || report.text())
        }
        What::Pillars(a) => {
            let bar = crate::progress::Bar::new(!a.json);
            let mut report = design::pillars(&a.request(), &crate::context(&bar))?;
            if let Some(dir) = &a.out {
                report.write(dir)?;
            }
            let warnings = report.warnings.clone();
            finish(a.json, &report, &warnings, || report.text())
        }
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
        let Cli { what: What::Field(a) } = Cli::parse_from(["design", "field"]) else { panic!("field") };
        assert_eq!(a.request().unwrap(), design::FieldRequest::default());
        let Cli { what: What::Pillars(a) } = Cli::parse_from(["design", "pillars"]) else { panic!("pillars") };
        assert_eq!(a.request(), design::PillarsRequest::default());
        let Cli { what: What::Field(a) } = Cli::parse_from(["design", "field", "--angle", "10deg"]) else { panic!("field") };
        assert!((a.request().unwrap().angle.unwrap() - 10f64.to_radians()).abs() < 1e-15);
    }
}
