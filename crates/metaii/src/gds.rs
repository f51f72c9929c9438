//! `metaii gds`: flags to [`metaii_api::gds::Request`]; the GDSII file, `pillar_map.npy` and `preview.png`
//! written, the report printed.

use crate::inputs::{finish, quantity};
use anyhow::Result;
use metaii_api::gds;
use optics_core::units::Dimension;
use std::path::PathBuf;

/// Pillar cross-section.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PillarShape {
    /// Squares of side the pillar width.
    Square,
    /// Circles of diameter the pillar width, as polygons of `--vertices` with the circle's area.
    Circle,
}

/// Arguments of `metaii gds`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// System file (TOML), or a built-in name (default paper-real).
    #[arg(long)]
    pub system: Option<String>,
    /// Pillar library CSV (default: the paper's cell by RCWA at the design wavelength, as fig2's).
    #[arg(long)]
    pub library: Option<PathBuf>,
    /// Pillar levels.
    #[arg(long, default_value_t = 8)]
    pub levels: usize,
    /// The GDSII file to write (`pillar_map.npy` and `preview.png` go beside it).
    #[arg(long)]
    pub out: PathBuf,
    /// GDSII layer of the pillars.
    #[arg(long, default_value_t = 1)]
    pub layer: i16,
    /// GDSII datatype of the pillars.
    #[arg(long, default_value_t = 0)]
    pub datatype: i16,
    /// Pillar cross-section.
    #[arg(long, value_enum, default_value_t = PillarShape::Square)]
    pub pillar: PillarShape,
    /// Vertices of a circular pillar's polygon.
    #[arg(long, default_value_t = 32)]
    pub vertices: usize,
    /// Database unit.
    #[arg(long, default_value = "1nm", allow_hyphen_values = true)]
    pub db_unit: String,
    /// Every pillar its own polygon in one cell (for fracturing tools that want it), instead of the hierarchy.
    #[arg(long)]
    pub flat: bool,
    /// The smallest allowed gap between neighbouring pillars.
    #[arg(long, default_value = "30nm", allow_hyphen_values = true)]
    pub min_gap: String,
    /// The smallest allowed pillar.
    #[arg(long, default_value = "50nm", allow_hyphen_values = true)]
    pub min_feature: String,
    /// Refuse a layout that fails a check (exit 2, no file), instead of warning.
    #[arg(long)]
    pub strict: bool,
    /// Relative spread of each lens's focal length (fabrication variation): distinct lens cells.
    #[arg(long, default_value_t = 0.0)]
    pub focal_sigma: f64,
    /// Seed of the variation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// The library request these flags ask for.
    pub fn request(&self) -> Result<gds::Request> {
        Ok(gds::Request {
            system: self.system.clone(),
            library: self.library.clone(),
            levels: self.levels,
            pillar: match self.pillar {
                PillarShape::Square => gds::PillarShape::Square,
                PillarShape::Circle => gds::PillarShape::Circle,
            },
            vertices: self.vertices,
            layer: self.layer,
            datatype: self.datatype,
            db_unit: quantity("--db-unit", &self.db_unit, Dimension::Length)?,
            flat: self.flat,
            min_gap: quantity("--min-gap", &self.min_gap, Dimension::Length)?,
            min_feature: quantity("--min-feature", &self.min_feature, Dimension::Length)?,
            strict: self.strict,
            focal_sigma: self.focal_sigma,
            seed: self.seed,
        })
    }
}

/// Run `metaii gds`.
pub fn run(a: Args) -> Result<()> {
    let req = a.request()?;
    gds::check_out(&a.out)?;
    let mut report = gds::run(&req, &crate::context(&metaii_api::Silent))?;
    report.write(&a.out)?;
    let warnings = report.warnings.clone();
    finish(a.json, &report, &warnings, || report.text())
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
        assert_eq!(Cli::parse_from(["gds", "--out", "a.gds"]).args.request().unwrap(), gds::Request::default());
    }
}
