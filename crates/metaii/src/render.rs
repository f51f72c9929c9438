//! `metaii render` and `metaii bench render`: flags to [`metaii_api::render`] and
//! [`metaii_api::bench::render`] requests, the reports written and printed.

use crate::inputs::{finish, quantity};
use crate::progress::Bar;
use anyhow::Result;
use metaii_api::render;
use metaii_api::render::{Calibration, Request, SequenceRequest};
use optics_core::units::Dimension;
use std::path::PathBuf;
use std::time::Instant;

/// The renderer.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// The compact separable table when the array is not rotated, else the full table.
    Auto,
    /// The full look-up table (one index per pixel per layer).
    Lut,
    /// The compact separable table (unrotated arrays only).
    Separable,
    /// The viewpoint-based reference (one pinhole camera per lens, geometry every frame).
    Viewpoint,
    /// The thin-lens mapping: each pixel shows the mean of its beam's footprint through its lens on the
    /// layers, composited front to back (square apertures, unrotated arrays; see docs/render.md).
    ThinLens,
    /// The thin-lens reference: `--rays` squared points on each pixel times as many on its aperture, per-ray
    /// occlusion (slow).
    ThinLensRays,
}

impl From<Method> for render::Method {
    fn from(m: Method) -> Self {
        match m {
            Method::Auto => render::Method::Auto,
            Method::Lut => render::Method::Lut,
            Method::Separable => render::Method::Separable,
            Method::Viewpoint => render::Method::Viewpoint,
            Method::ThinLens => render::Method::ThinLens,
            Method::ThinLensRays => render::Method::ThinLensRays,
        }
    }
}

/// Calibration flags shared by both commands.
#[derive(clap::Args, Debug, Clone)]
pub struct CalArgs {
    /// Shift of the lens array against the panel along x, e.g. `2um`.
    #[arg(long, allow_hyphen_values = true)]
    pub shift_x: Option<String>,
    /// Shift along y.
    #[arg(long, allow_hyphen_values = true)]
    pub shift_y: Option<String>,
    /// Rotation of the array about its centre, e.g. `0.1deg`.
    #[arg(long, allow_hyphen_values = true)]
    pub rotation: Option<String>,
}

impl CalArgs {
    fn calibration(&self) -> Result<Calibration> {
        let q = |flag: &str, v: &Option<String>, dim| v.as_deref().map(|t| quantity(flag, t, dim)).transpose().map(|v| v.unwrap_or(0.0));
        Ok(Calibration {
            shift: [q("--shift-x", &self.shift_x, Dimension::Length)?, q("--shift-y", &self.shift_y, Dimension::Length)?],
            rotation: q("--rotation", &self.rotation, Dimension::Angle)?,
        })
    }
}

/// Arguments of `metaii render`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// System file (TOML), or a built-in name (paper-real, paper-ar).
    #[arg(long)]
    pub system: String,
    /// Scene file (TOML with [[layer]] or [rgbd] entries), a built-in scene (paper-real, paper-ar, bench8), or
    /// a folder of scene files: a sequence, rendered in name order into the folder `--out`, with the throughput
    /// reported.
    #[arg(long)]
    pub scene: PathBuf,
    /// Output PNG (the elemental image array, panel resolution), or a folder for a sequence.
    #[arg(long)]
    pub out: PathBuf,
    /// Renderer.
    #[arg(long, value_enum, default_value_t = Method::Auto)]
    pub method: Method,
    /// Rays per axis of the pixel and of the aperture for `--method thin-lens-rays` (rays^4 per pixel).
    #[arg(long, default_value_t = 4)]
    pub rays: usize,
    #[command(flatten)]
    pub cal: CalArgs,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// The library request of one frame.
    pub fn request(&self) -> Result<Request> {
        Ok(Request {
            system: Some(self.system.clone()),
            scene: Some(self.scene.clone()),
            method: self.method.into(),
            rays: self.rays,
            calibration: self.cal.calibration()?,
        })
    }

    /// The library request of a sequence (`--scene DIR`).
    pub fn sequence_request(&self) -> Result<SequenceRequest> {
        Ok(SequenceRequest {
            system: Some(self.system.clone()),
            scenes: self.scene.clone(),
            method: self.method.into(),
            calibration: self.cal.calibration()?,
        })
    }
}

/// Arguments of `metaii bench render`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// System file (TOML), or a built-in name (default paper-real).
    #[arg(long)]
    pub system: Option<String>,
    /// Scene file or built-in name (default: the built-in 8-layer bench scene, bench8).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Timed frames per renderer (the viewpoint reference runs at most 20).
    #[arg(long, default_value_t = 200)]
    pub frames: usize,
    #[command(flatten)]
    pub cal: CalArgs,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

impl BenchArgs {
    /// The library request these flags ask for.
    pub fn request(&self) -> Result<metaii_api::bench::render::Request> {
        Ok(metaii_api::bench::render::Request {
            system: self.system.clone(),
            scene: self.scene.clone(),
            frames: self.frames,
            calibration: self.cal.calibration()?,
        })
    }
}

/// Run `metaii render`.
pub fn run(a: Args) -> Result<()> {
    let bar = Bar::new(!a.json);
    let ctx = crate::context(&bar);
    if a.scene.is_dir() {
        let mut report = render::run_sequence(&a.sequence_request()?, &ctx)?;
        report.write(&a.out)?;
        return finish(a.json, &report, &[], || report.text());
    }
    let t0 = Instant::now();
    render::check_out(&a.out)?;
    let mut report = render::run(&a.request()?, &ctx)?;
    report.write(&a.out)?;
    report.seconds = t0.elapsed().as_secs_f64();
    finish(a.json, &report, &report.warnings, || report.text())
}

/// Run `metaii bench render`.
pub fn bench(a: BenchArgs) -> Result<()> {
    let report = metaii_api::bench::render::run(&a.request()?, &crate::context(&metaii_api::Silent))?;
    finish(a.json, &report, &[], || report.text())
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

    #[derive(Parser)]
    struct BenchCli {
        #[command(flatten)]
        args: BenchArgs,
    }

    #[test]
    fn the_flag_defaults_are_the_request_defaults() {
        let a = Cli::parse_from(["render", "--system", "paper-real", "--scene", "s.toml", "--out", "o.png"]).args;
        assert_eq!(a.request().unwrap(), Request { system: Some("paper-real".into()), scene: Some("s.toml".into()), ..Request::default() });
        assert_eq!(
            a.sequence_request().unwrap(),
            SequenceRequest { system: Some("paper-real".into()), scenes: "s.toml".into(), ..SequenceRequest::default() }
        );
        assert_eq!(BenchCli::parse_from(["bench"]).args.request().unwrap(), metaii_api::bench::render::Request::default());
        let r = Cli::parse_from(["render", "--system", "s", "--scene", "s", "--out", "o", "--rotation", "0.5deg", "--shift-x", "2um"]).args;
        let cal = r.request().unwrap().calibration;
        assert!((cal.rotation - 0.5f64.to_radians()).abs() < 1e-15 && (cal.shift[0] - 2e-6).abs() < 1e-18 && cal.shift[1] == 0.0);
    }
}
