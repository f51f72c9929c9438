//! `metaii design field|pillars|bifocal`: flags to [`metaii_api::design::FieldRequest`],
//! [`metaii_api::design::PillarsRequest`] and [`metaii_api::bifocal::BifocalRequest`]; the design's files written
//! under `--out`, the report printed.

use crate::inputs::{finish, quantity};
use anyhow::Result;
use metaii_api::{bifocal, design};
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
    /// A polarisation-multiplexed bifocal array (a focal length per linear polarisation) for an extended depth
    /// of field: the pair chosen by its depth of field under the focus-cue constraint, realised with
    /// rectangular pillars; both arrays compared through the same depth scan.
    Bifocal(BifocalArgs),
}

/// Arguments of `metaii design bifocal`.
#[derive(clap::Args, Debug)]
pub struct BifocalArgs {
    /// System file (TOML), or a built-in name (default paper-real).
    #[arg(long)]
    pub system: Option<String>,
    /// Candidate central-depth-plane vergences, dioptres from the eye, comma-separated (default 4 to 38 in
    /// steps of 2; the system's own focal length is always a candidate).
    #[arg(long, value_delimiter = ',')]
    pub candidates: Option<Vec<f64>>,
    /// Evaluate this pair `FX,FY` (e.g. `5.6mm,6.1mm`) instead of searching.
    #[arg(long, value_delimiter = ',')]
    pub focal_lengths: Option<Vec<String>>,
    /// Vergences of the depth scan, dioptres, comma-separated (default 2 to 46 in steps of 1).
    #[arg(long, value_delimiter = ',')]
    pub scan: Option<Vec<f64>>,
    /// The grating's frequency at the eye, cycles/deg.
    #[arg(long, default_value_t = 3.0)]
    pub cycles_per_degree: f64,
    /// The modulation the depth of field keeps.
    #[arg(long, default_value_t = 0.3)]
    pub threshold: f64,
    /// The focus-cue ratio both ends of the paper's experiment keep.
    #[arg(long, default_value_t = 1.2)]
    pub min_cue_ratio: f64,
    /// Retinal samples per side.
    #[arg(long, default_value_t = 256)]
    pub retina: usize,
    /// Widths per axis of the rectangular pillar library.
    #[arg(long, default_value_t = 16)]
    pub widths: usize,
    /// Directory for design.json, the pillar maps and the figures (nothing is written without it).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

impl BifocalArgs {
    /// The request these flags ask for.
    pub fn request(&self) -> Result<bifocal::BifocalRequest> {
        let d = bifocal::BifocalRequest::default();
        let focal_lengths = match self.focal_lengths.as_deref() {
            None => None,
            Some([x, y]) => Some((quantity("--focal-lengths", x, Dimension::Length)?, quantity("--focal-lengths", y, Dimension::Length)?)),
            Some(v) => anyhow::bail!(metaii_api::error::bad_input(format!("--focal-lengths: expected two lengths FX,FY, got {}", v.len()))),
        };
        Ok(bifocal::BifocalRequest {
            system: self.system.clone(),
            candidates: self.candidates.clone().unwrap_or(d.candidates),
            focal_lengths,
            scan: self.scan.clone().unwrap_or(d.scan),
            frequency: self.cycles_per_degree * 180.0 / std::f64::consts::PI,
            threshold: self.threshold,
            min_cue_ratio: self.min_cue_ratio,
            retina: self.retina,
            widths: self.widths,
        })
    }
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
    /// Pillar levels: the set each cell chooses from, picked from the library by the nearest-phase rule (the
    /// paper's design, which the goal is judged against, has 8).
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
        What::Bifocal(a) => {
            let req = a.request()?;
            let bar = crate::progress::Bar::new(!a.json);
            let mut report = bifocal::bifocal(&req, &crate::context(&bar))?;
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
        let Cli { what: What::Bifocal(a) } = Cli::parse_from(["design", "bifocal"]) else { panic!("bifocal") };
        let r = a.request().unwrap();
        assert!((r.frequency / bifocal::BifocalRequest::default().frequency - 1.0).abs() < 1e-12);
        assert_eq!(
            bifocal::BifocalRequest { frequency: bifocal::BifocalRequest::default().frequency, ..r },
            bifocal::BifocalRequest::default()
        );
        let Cli { what: What::Bifocal(a) } = Cli::parse_from(["design", "bifocal", "--focal-lengths", "5.6mm,6.1mm"]) else {
            panic!("bifocal")
        };
        let (x, y) = a.request().unwrap().focal_lengths.unwrap();
        assert!((x - 5.6e-3).abs() < 1e-15 && (y - 6.1e-3).abs() < 1e-15);
        let Cli { what: What::Field(a) } = Cli::parse_from(["design", "field", "--angle", "10deg"]) else { panic!("field") };
        assert!((a.request().unwrap().angle.unwrap() - 10f64.to_radians()).abs() < 1e-15);
    }
}
