//! `metaii view` and `metaii focus-cue`: flags to [`metaii_api::view::Request`] and
//! [`metaii_api::focus_cue::Request`], the reports written and printed.

use crate::inputs::{print_json, quantity};
use crate::progress::Bar;
use anyhow::Result;
use metaii_api::view::{Kernel, Optics as ApiOptics};
use metaii_api::{focus_cue, view};
use optics_core::units::Dimension;
use std::path::PathBuf;

/// The image-formation method.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Per-lens mapping, pupil weighting and beam kernels (fast).
    Fast,
    /// The ray-sampled eye with diffraction added (slow, the reference).
    Reference,
}

/// Retina and kernel flags shared by `view` and `focus-cue`.
#[derive(clap::Args, Debug, Clone)]
pub struct Optics {
    /// Pupil diameter (default: the system file's), e.g. `2mm`.
    #[arg(long, allow_hyphen_values = true)]
    pub pupil: Option<String>,
    /// Retinal samples per side.
    #[arg(long, default_value_t = 512)]
    pub retina: usize,
    /// Angular field the retina spans (default: 1.4 times the system's field of view), e.g. `7deg`.
    #[arg(long)]
    pub field: Option<String>,
    /// Beam kernel: `wave` (from the ideal lens design), `quantized` (the focal-plane PSF metalens-sim
    /// computes for the lens with `--levels` phase levels per 416 nm cell, dimmed by its efficiency against the
    /// ideal lens's), `pillars` (the focal-plane PSF of the `--levels`-pillar lens computed at each colour's
    /// wavelength with the system's `[metasurface]` materials, each dimmed by its efficiency against the ideal
    /// lens's there), `geometric`, or a measured focal-plane PSF image (.npy or grey .png, collimated light
    /// at the design wavelength) with `--psf-pitch`.
    #[arg(long, default_value = "wave")]
    pub psf: String,
    /// Phase levels of `--psf quantized` and pillars of `--psf pillars`.
    #[arg(long, default_value_t = 8)]
    pub levels: usize,
    /// Sample pitch of the measured PSF image in the focal plane, e.g. `0.1um`.
    #[arg(long)]
    pub psf_pitch: Option<String>,
}

impl Optics {
    /// The library's options these flags ask for.
    pub fn options(&self) -> Result<ApiOptics> {
        let pupil = self.pupil.as_deref().map(|p| quantity("--pupil", p, Dimension::Length)).transpose()?;
        let field = self.field.as_deref().map(|f| quantity("--field", f, Dimension::Angle)).transpose()?;
        let psf = match self.psf.as_str() {
            "wave" => Kernel::Wave,
            "geometric" => Kernel::Geometric,
            "quantized" => Kernel::Quantized { levels: self.levels },
            "pillars" => Kernel::Pillars { levels: self.levels },
            file => Kernel::Measured {
                path: PathBuf::from(file),
                pitch: self.psf_pitch.as_deref().map(|p| quantity("--psf-pitch", p, Dimension::Length)).transpose()?,
            },
        };
        Ok(ApiOptics { pupil, retina: self.retina, field, psf })
    }
}

/// `inf` (a relaxed eye) or a signed length.
fn focus(text: &str) -> Result<Option<f64>> {
    if matches!(text.trim(), "inf" | "-inf" | "infinity") {
        return Ok(None);
    }
    Ok(Some(quantity("--focus", text, Dimension::Length)?))
}

/// Arguments of `metaii view`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// System file (TOML), or a built-in name: paper-real (default), paper-ar.
    #[arg(long)]
    pub system: Option<String>,
    /// Scene file (TOML), or a built-in scene: paper-real, paper-ar, bench8.
    #[arg(long)]
    pub scene: PathBuf,
    /// Signed z of the plane the eye accommodates to (same z as scene layers), e.g. `-36.25mm`, or `inf`.
    #[arg(long, allow_hyphen_values = true)]
    pub focus: String,
    /// View angle: rotation of the eye about the y axis through the array centre, e.g. `-1deg`.
    #[arg(long, default_value = "0deg", allow_hyphen_values = true)]
    pub angle: String,
    /// Output PNG: the retinal irradiance, linear, 16-bit RGB.
    #[arg(long)]
    pub out: PathBuf,
    /// Image-formation method.
    #[arg(long, value_enum, default_value_t = Method::Fast)]
    pub method: Method,
    /// Pupil rays per retinal sample of the reference method.
    #[arg(long, default_value_t = 400)]
    pub rays: usize,
    #[command(flatten)]
    pub optics: Optics,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// The library request these flags ask for.
    pub fn request(&self) -> Result<view::Request> {
        Ok(view::Request {
            system: self.system.clone(),
            scene: self.scene.clone(),
            focus: focus(&self.focus)?,
            angle: quantity("--angle", &self.angle, Dimension::Angle)?,
            method: match self.method {
                Method::Fast => view::Method::Fast,
                Method::Reference => view::Method::Reference,
            },
            rays: self.rays,
            optics: self.optics.options()?,
        })
    }
}

/// Run `metaii view`.
pub fn run(a: Args) -> Result<()> {
    view::check_png(&a.out)?;
    let req = a.request()?;
    let bar = Bar::new(!a.json);
    let mut report = view::run(&req, &crate::context(&bar))?;
    report.write(&a.out)?;
    crate::inputs::finish(a.json, &report, &report.warnings, || report.text())
}

/// The paper's experiment mode.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Real mode (Fig. 3): gap 5 mm, "3" on the CDP (-36.25 mm), "D" 10 mm behind.
    Real,
    /// AR mode (Fig. 4): gap 5.74 mm, "3" at 80 mm, "D" at 300 mm.
    Ar,
}

/// Arguments of `metaii focus-cue`.
#[derive(clap::Args, Debug)]
pub struct FocusArgs {
    /// Output directory.
    #[arg(long, default_value = "out/focus-cue")]
    pub out: PathBuf,
    /// Which of the paper's set-ups.
    #[arg(long, value_enum, default_value_t = Mode::Real)]
    pub mode: Mode,
    /// System file (default: the mode's built-in system).
    #[arg(long)]
    pub system: Option<String>,
    /// Scene file with the two glyph layers, near first (default: the mode's built-in scene).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// View angles, comma-separated.
    #[arg(long, default_value = "-1deg,0deg,1deg", allow_hyphen_values = true)]
    pub angles: String,
    /// Pupil diameters for the parallax-against-pupil sweep, comma-separated.
    #[arg(long, default_value = "0.5mm,0.75mm,1mm,1.25mm,1.5mm,2mm,3mm,4mm")]
    pub pupils: String,
    #[command(flatten)]
    pub optics: Optics,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

fn list(flag: &str, text: &str, dim: Dimension) -> Result<Vec<f64>> {
    text.split(',').map(|t| quantity(flag, t.trim(), dim)).collect()
}

impl FocusArgs {
    /// The library request these flags ask for.
    pub fn request(&self) -> Result<focus_cue::Request> {
        Ok(focus_cue::Request {
            mode: match self.mode {
                Mode::Real => focus_cue::Mode::Real,
                Mode::Ar => focus_cue::Mode::Ar,
            },
            system: self.system.clone(),
            scene: self.scene.clone(),
            angles: list("--angles", &self.angles, Dimension::Angle)?,
            pupils: list("--pupils", &self.pupils, Dimension::Length)?,
            optics: self.optics.options()?,
        })
    }
}

/// Run `metaii focus-cue`.
pub fn focus_run(a: FocusArgs) -> Result<()> {
    let bar = Bar::new(!a.json);
    let mut report = focus_cue::run(&a.request()?, &crate::context(&bar))?;
    report.write(&a.out)?;
    if a.json {
        print_json(&report)
    } else {
        for w in &report.warnings {
            eprintln!("metaii: warning: {w}");
        }
        print!("{}", report.text());
        println!("wrote {} files to {}", report.files.len(), a.out.display());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct ViewCli {
        #[command(flatten)]
        args: Args,
    }

    #[derive(Parser)]
    struct FocusCli {
        #[command(flatten)]
        args: FocusArgs,
    }

    #[test]
    fn the_flag_defaults_are_the_request_defaults() {
        let v = ViewCli::parse_from(["view", "--scene", "paper-real", "--focus", "-36.25mm", "--out", "x.png"]);
        assert_eq!(v.args.request().unwrap(), view::Request::default());
        assert_eq!(FocusCli::parse_from(["focus-cue"]).args.request().unwrap(), focus_cue::Request::default());
    }

    #[test]
    fn the_kernel_flags_become_the_kernel() {
        let v =
            ViewCli::parse_from(["view", "--scene", "s.toml", "--focus", "inf", "--out", "x.png", "--psf", "quantized", "--levels", "4"]);
        let r = v.args.request().unwrap();
        assert_eq!((r.focus, r.optics.psf), (None, Kernel::Quantized { levels: 4 }));
    }
}
