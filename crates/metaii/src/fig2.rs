//! `metaii fig2`: the metalens array simulated end to end (the paper's Fig. 2e-h): focal length, depth of
//! focus, y-z maps of every lens, the focal plane, the x cross-section with its Airy fit, the MTF with both
//! diffraction limits, and the same at the display's three colours.

use crate::bad_input;
use crate::inputs::{print_json, quantity};
use anyhow::Result;
use metaii_api::fig2;
use metaii_api::fig2::{Report, Request};
use optics_core::units::Dimension;
use std::path::PathBuf;

/// The lens model (the library's [`fig2::LensKind`] as a flag value).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum LensKind {
    /// The continuous hyperbolic phase.
    Ideal,
    /// The wrapped phase quantised to `--levels` values per 416 nm cell.
    Quantized,
    /// Realised per 416 nm cell by the `--levels` pillars of the RCWA library (or `--library FILE`), each
    /// transmitting its own amplitude and phase at each wavelength.
    Library,
}

/// Arguments of `metaii fig2`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// System file (TOML), or a built-in name: paper-real (default), paper-ar. Only the lens array is used.
    #[arg(long)]
    pub system: Option<String>,
    /// Lens model.
    #[arg(long, value_enum, default_value_t = LensKind::Ideal)]
    pub lens: LensKind,
    /// Phase levels of the quantised and library models.
    #[arg(long, default_value_t = 8)]
    pub levels: usize,
    /// A pillar library CSV (width, wavelength, amplitude, phase columns; `metaii library` writes one) for
    /// `--lens library`; default: the paper's cell solved by RCWA at the wavelengths asked.
    #[arg(long)]
    pub library: Option<PathBuf>,
    /// Pillar index of the RCWA library for `--lens library` (a number, a material such as imprint-resin, or a
    /// refractiveindex.info YAML file), taken at each wavelength; default: the system's `[metasurface]`.
    #[arg(long, allow_hyphen_values = true)]
    pub n_pillar: Option<metaii_api::material::IndexSpec>,
    /// Substrate index of the RCWA library (a number, a material such as fused-silica, or a YAML file).
    #[arg(long, allow_hyphen_values = true)]
    pub n_substrate: Option<metaii_api::material::IndexSpec>,
    /// Wavelengths of the dispersion study, comma-separated (the design wavelength is always included).
    #[arg(long, default_value = "460nm,547nm,630nm")]
    pub wavelengths: String,
    /// Fabrication variation: standard deviation of each lens's focal length, relative (`0.5%` or `0.005`).
    #[arg(long)]
    pub focal_sigma: Option<String>,
    /// Fabrication variation: standard deviation of each 416 nm cell's delay (`0.2rad`, `10deg`).
    #[arg(long)]
    pub phase_sigma: Option<String>,
    /// Seed of the fabrication variation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Start of the axial range (default: first-order focus minus twice the paraxial depth of focus).
    #[arg(long)]
    pub z_min: Option<String>,
    /// End of the axial range.
    #[arg(long)]
    pub z_max: Option<String>,
    /// Samples along z of the on-axis scan and the y-z maps.
    #[arg(long, default_value_t = 401)]
    pub z_samples: usize,
    /// Accurate settings (half the planner's pitch, four times its window; ~10x the time): see docs/fig2.md.
    #[arg(long)]
    pub fine: bool,
    /// The field point: the angle in air between the lens axis and the incident plane wave, e.g. `10deg` (0 to
    /// 60 deg; default on axis). Every lens and wavelength is then lit by that wave, and every output follows
    /// its chief ray; pillars keep their normal-incidence transmission (docs/fig2.md).
    #[arg(long, allow_hyphen_values = true)]
    pub field_angle: Option<String>,
    /// The field point's azimuth from the x axis, e.g. `45deg` for the array's diagonal.
    #[arg(long, allow_hyphen_values = true)]
    pub field_azimuth: Option<String>,
    /// Output directory.
    #[arg(long, default_value = "out/fig2")]
    pub out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

fn relative(flag: &str, text: &str) -> Result<f64> {
    let t = text.trim();
    let (num, scale) = match t.strip_suffix('%') {
        Some(n) => (n.trim(), 0.01),
        None => (t, 1.0),
    };
    let v: f64 =
        num.parse().map_err(|_| bad_input(format!("{flag}: expected a relative spread such as `0.5%` or `0.005`, got `{text}`")))?;
    if !(v.is_finite() && v >= 0.0) {
        return Err(bad_input(format!("{flag}: expected a finite spread >= 0, got `{text}`")));
    }
    Ok(v * scale)
}

impl Args {
    /// The library request these flags ask for.
    pub fn request(&self) -> Result<Request> {
        let len = |flag: &str, v: &Option<String>| v.as_deref().map(|t| quantity(flag, t, Dimension::Length)).transpose();
        let mut wavelengths = Vec::new();
        for w in self.wavelengths.split(',') {
            if w.trim().is_empty() {
                return Err(crate::bad_input(format!(
                    "--wavelengths: expected comma-separated wavelengths such as 460nm,547nm, got `{}`",
                    self.wavelengths
                )));
            }
            wavelengths.push(quantity("--wavelengths", w.trim(), Dimension::Length)?);
        }
        Ok(Request {
            system: self.system.clone(),
            lens: match self.lens {
                LensKind::Ideal => fig2::LensKind::Ideal,
                LensKind::Quantized => fig2::LensKind::Quantized,
                LensKind::Library => fig2::LensKind::Library,
            },
            levels: self.levels,
            library: self.library.clone(),
            library_curves: None,
            n_pillar: self.n_pillar.clone(),
            n_substrate: self.n_substrate.clone(),
            wavelengths,
            focal_sigma: self.focal_sigma.as_deref().map(|t| relative("--focal-sigma", t)).transpose()?.unwrap_or(0.0),
            phase_sigma: self.phase_sigma.as_deref().map(|t| quantity("--phase-sigma", t, Dimension::Angle)).transpose()?.unwrap_or(0.0),
            seed: self.seed,
            z_min: len("--z-min", &self.z_min)?,
            z_max: len("--z-max", &self.z_max)?,
            z_samples: self.z_samples,
            fine: self.fine,
            field_angle: self.field_angle.as_deref().map(|t| quantity("--field-angle", t, Dimension::Angle)).transpose()?.unwrap_or(0.0),
            field_azimuth: self
                .field_azimuth
                .as_deref()
                .map(|t| quantity("--field-azimuth", t, Dimension::Angle))
                .transpose()?
                .unwrap_or(0.0),
        })
    }
}

/// Run `metaii fig2` and write its files (`fig2.json` among them) into `--out`.
pub fn compute(a: &Args) -> Result<Report> {
    let req = a.request()?;
    let out = crate::inputs::OutDir::create(&a.out)?;
    let bar = crate::progress::Bar::new(!a.json);
    let mut report = fig2::run(&req, &crate::context(&bar))?;
    report.write(out.path())?;
    out.keep();
    Ok(report)
}

/// Run the command.
pub fn run(a: Args) -> Result<()> {
    let r = compute(&a)?;
    if a.json {
        print_json(&r)
    } else {
        print!("{}", r.text());
        println!("wrote {} files to {}", r.files.len(), a.out.display());
        Ok(())
    }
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
        assert_eq!(Cli::parse_from(["fig2"]).args.request().unwrap(), Request::default());
    }

    #[test]
    fn relative_spreads_parse_with_and_without_percent() {
        assert_eq!(relative("--focal-sigma", "0.5%").unwrap(), 0.005);
        assert_eq!(relative("--focal-sigma", "0.01").unwrap(), 0.01);
        let e = relative("--focal-sigma", "lots").unwrap_err().to_string();
        assert!(e.starts_with("--focal-sigma:"), "{e}");
        assert!(relative("--focal-sigma", "-1%").is_err());
    }
}
