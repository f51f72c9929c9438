//! `metaii rcwa` and `metaii library`: flags to [`metaii_api::rcwa::Request`] and
//! [`metaii_api::library::Request`], the reports printed (and the library's files written under `--out`).

use crate::inputs::{finish, quantity};
use anyhow::Result;
use metaii_api::library::Config;
use metaii_api::material::IndexSpec;
use metaii_api::{library, rcwa};
use optics_core::units::Dimension;
use std::path::PathBuf;

/// Pillar cross-section.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PillarShape {
    /// A square pillar of side `--width`.
    Square,
    /// A circular pillar of diameter `--width`.
    Circle,
}

impl PillarShape {
    fn api(self) -> rcwa::PillarShape {
        match self {
            PillarShape::Square => rcwa::PillarShape::Square,
            PillarShape::Circle => rcwa::PillarShape::Circle,
        }
    }
}

/// How each level of the discrete pillar set gets its pillar.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PillarRule {
    /// The width whose delay is nearest the level's (the paper's rule).
    NearestPhase,
    /// The width with the largest transmission along the level's phasor, Re(t exp(-i phi)).
    InPhase,
}

impl PillarRule {
    fn api(self) -> library::PillarRule {
        match self {
            PillarRule::NearestPhase => library::PillarRule::NearestPhase,
            PillarRule::InPhase => library::PillarRule::InPhase,
        }
    }
}

/// Fourier factorisation rule.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Factorization {
    /// Laurent's rule (the permittivity's convolution matrix; slow for the field normal to a side wall).
    Laurent,
    /// Li's rules: the zigzag rule for squares, the normal-vector formulation for circles.
    Li,
}

impl Factorization {
    fn api(self) -> rcwa::Factorization {
        match self {
            Factorization::Laurent => rcwa::Factorization::Laurent,
            Factorization::Li => rcwa::Factorization::Li,
        }
    }
}

/// Arguments of `metaii rcwa`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Lattice period (square lattice).
    #[arg(long, default_value = "416nm", allow_hyphen_values = true)]
    pub period: String,
    /// Pillar height.
    #[arg(long, default_value = "500nm", allow_hyphen_values = true)]
    pub height: String,
    /// Pillar width (side or diameter).
    #[arg(long, allow_hyphen_values = true)]
    pub width: String,
    /// Pillar cross-section.
    #[arg(long, value_enum, default_value_t = PillarShape::Square)]
    pub shape: PillarShape,
    /// Pillar refractive index: a number, a material (fused-silica, n-bk7, sio2, tio2, tio2-rutile-o, sin, air,
    /// imprint-resin) or a refractiveindex.info YAML file.
    #[arg(long, default_value = "1.9", allow_hyphen_values = true)]
    pub n_pillar: IndexSpec,
    /// Substrate refractive index (light comes from it): a number, a material or a YAML file.
    #[arg(long, default_value = "1.46", allow_hyphen_values = true)]
    pub n_substrate: IndexSpec,
    /// Vacuum wavelength.
    #[arg(long, default_value = "547nm", allow_hyphen_values = true)]
    pub wavelength: String,
    /// Total retained orders (circular truncation, as S4's NumG).
    #[arg(long, default_value_t = 97)]
    pub harmonics: usize,
    /// Fourier factorisation rule.
    #[arg(long, value_enum, default_value_t = Factorization::Li)]
    pub factorization: Factorization,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// The library request these flags ask for.
    pub fn request(&self) -> Result<rcwa::Request> {
        let len = |flag: &str, t: &str| quantity(flag, t, Dimension::Length);
        Ok(rcwa::Request {
            period: len("--period", &self.period)?,
            height: len("--height", &self.height)?,
            width: len("--width", &self.width)?,
            shape: self.shape.api(),
            n_pillar: self.n_pillar.clone(),
            n_substrate: self.n_substrate.clone(),
            wavelength: len("--wavelength", &self.wavelength)?,
            harmonics: self.harmonics,
            factorization: self.factorization.api(),
        })
    }
}

/// Run `metaii rcwa`.
pub fn run(a: Args) -> Result<()> {
    let report = rcwa::run(&a.request()?, &crate::context(&metaii_api::Silent))?;
    finish(a.json, &report, &[], || report.text())
}

/// Arguments of `metaii library`.
#[derive(clap::Args, Debug)]
pub struct LibraryArgs {
    /// Output directory.
    #[arg(long, default_value = "out/library")]
    pub out: PathBuf,
    /// A TOML file with any of the keys below (period, height, n_pillar, n_substrate, shape, gap, widths,
    /// wavelengths, harmonics, levels, rule); flags given on the command line win.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Lattice period.
    #[arg(long)]
    pub period: Option<String>,
    /// Pillar height.
    #[arg(long)]
    pub height: Option<String>,
    /// Pillar index: a number, a material or a YAML file (as `metaii rcwa --n-pillar`).
    #[arg(long, allow_hyphen_values = true)]
    pub n_pillar: Option<IndexSpec>,
    /// Substrate index: a number, a material or a YAML file.
    #[arg(long, allow_hyphen_values = true)]
    pub n_substrate: Option<IndexSpec>,
    /// Pillar cross-section.
    #[arg(long, value_enum)]
    pub shape: Option<PillarShape>,
    /// Fabrication gap: the widest pillar is the period minus this.
    #[arg(long)]
    pub gap: Option<String>,
    /// Widths swept from 0 to the widest.
    #[arg(long)]
    pub widths: Option<usize>,
    /// Wavelengths, comma-separated.
    #[arg(long)]
    pub wavelengths: Option<String>,
    /// Retained orders per solve.
    #[arg(long)]
    pub harmonics: Option<usize>,
    /// Phase levels of the discrete pillar set.
    #[arg(long)]
    pub levels: Option<usize>,
    /// How each level gets its pillar (default nearest-phase, the paper's).
    #[arg(long, value_enum)]
    pub rule: Option<PillarRule>,
    /// Fourier factorisation rule (default li).
    #[arg(long, value_enum)]
    pub factorization: Option<Factorization>,
    /// Rectangular pillars: every (wx, wy) of the widths at both linear polarisations, at the wavelength
    /// nearest 547 nm, with the coverage of the (phi_x, phi_y) plane (docs/rcwa.md).
    #[arg(long)]
    pub rectangular: bool,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

impl LibraryArgs {
    /// The library request: the flags given over the `--config` file's keys over the defaults.
    pub fn request(&self) -> Result<library::Request> {
        let file = match &self.config {
            Some(p) => Config::read(p)?,
            None => Config::default(),
        };
        let merged = Config {
            period: self.period.clone().or(file.period),
            height: self.height.clone().or(file.height),
            n_pillar: self.n_pillar.clone().or(file.n_pillar),
            n_substrate: self.n_substrate.clone().or(file.n_substrate),
            shape: self.shape.map(|s| s.api().name().to_string()).or(file.shape),
            gap: self.gap.clone().or(file.gap),
            widths: self.widths.or(file.widths),
            // The flag's list is parsed below, naming the flag.
            wavelengths: if self.wavelengths.is_some() { None } else { file.wavelengths },
            harmonics: self.harmonics.or(file.harmonics),
            levels: self.levels.or(file.levels),
            rule: self.rule.map(|r| r.api().name().to_string()).or(file.rule),
            factorization: self.factorization.map(|f| f.api().name().to_string()).or(file.factorization),
        };
        let mut req = merged.request()?;
        if let Some(s) = &self.wavelengths {
            req.wavelengths = s.split(',').map(|t| quantity("--wavelengths", t.trim(), Dimension::Length)).collect::<Result<_>>()?;
        }
        Ok(req)
    }
}

/// Run `metaii library` (or `metaii library --rectangular`).
pub fn library(a: LibraryArgs) -> Result<()> {
    if a.rectangular {
        let req = a.request()?;
        library::check(&req)?;
        let out = crate::inputs::OutDir::create(&a.out)?;
        let mut report = metaii_api::birefringent::run(&req, &crate::context(&metaii_api::Silent))?;
        report.write(out.path())?;
        out.keep();
        return finish(a.json, &report, &[], || report.text());
    }
    let report = library_compute(&a)?;
    finish(a.json, &report, &[], || report.text())
}

/// The library computed and its files written under `--out` (shared with the demo).
pub fn library_compute(a: &LibraryArgs) -> Result<library::Report> {
    let req = a.request()?;
    library::check(&req)?;
    // The folder is made before the sweep, so an unusable --out fails at once.
    let out = crate::inputs::OutDir::create(&a.out)?;
    let mut report = library::run(&req, &crate::context(&metaii_api::Silent))?;
    report.write(out.path())?;
    out.keep();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct RcwaCli {
        #[command(flatten)]
        args: Args,
    }

    #[derive(Parser)]
    struct LibraryCli {
        #[command(flatten)]
        args: LibraryArgs,
    }

    #[test]
    fn the_flag_defaults_are_the_request_defaults() {
        assert_eq!(RcwaCli::parse_from(["rcwa", "--width", "200nm"]).args.request().unwrap(), rcwa::Request::default());
        assert_eq!(LibraryCli::parse_from(["library"]).args.request().unwrap(), library::Request::default());
    }

    #[test]
    fn library_flags_win_over_the_config_file() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = dir.path().join("lib.toml");
        std::fs::write(
            &cfg,
            "widths = 5\nwavelengths = [\"547nm\"]\nshape = \"circle\"\nfactorization = \"laurent\"\nrule = \"in-phase\"\n",
        )
        .unwrap();
        let c = cfg.to_str().unwrap();
        let req = LibraryCli::parse_from(["library", "--config", c, "--widths", "7", "--wavelengths", "460nm, 630nm", "--shape", "square"])
            .args
            .request()
            .unwrap();
        assert_eq!(req.widths, 7);
        assert_eq!(req.wavelengths, vec![460e-9, 630e-9]);
        assert_eq!(req.shape, rcwa::PillarShape::Square);
        assert_eq!(req.factorization, rcwa::Factorization::Laurent);
        assert_eq!(req.rule, library::PillarRule::InPhase);
        let flag = LibraryCli::parse_from(["library", "--config", c, "--rule", "nearest-phase"]).args.request().unwrap();
        assert_eq!(flag.rule, library::PillarRule::NearestPhase);
        let e = LibraryCli::parse_from(["library", "--wavelengths", "5 parsecs"]).args.request().unwrap_err();
        assert!(e.to_string().starts_with("--wavelengths:"), "{e}");
    }
}
