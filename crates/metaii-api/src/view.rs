//! `metaii view`: the retinal image of a scene shown on the display, for an eye at an accommodation and view
//! angle (ii-view's fast method, or its ray-sampled reference; the paper's Fig. 3b-g images come from this).
//!
//! Also the retina and kernel options shared with [`crate::focus_cue`] ([`Optics`], [`Kernel`]), the
//! per-channel diagnostics as printed ([`Diagnostics`]) and the retinal-image PNG writer.

use crate::context::Context;
use crate::error::{Error, Result, bad_input};
use crate::input::{lens_of, load_system};
use ii_render::system::System;
use ii_view::eye::{Eye, Retina};
use ii_view::focus::render_eia;
use ii_view::image::{ChannelPsf, PsfModel, RetinalImage, ViewOptions, retinal_image};
use ii_view::psf::FocalPsf;
use ii_view::reference::ray_sampled;
use ndarray::{Array2, Array3};
use optics_core::io::BitDepth;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The beam kernel that spreads each lens's beams on the retina (`--psf`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kernel {
    /// Wave optics from the ideal lens design (defocus and diffraction together).
    Wave,
    /// The footprint's geometric defocus blur only.
    Geometric,
    /// The focal-plane PSF metalens-sim computes for the system's lens with `levels` phase levels per 416 nm
    /// cell, dimmed by its focusing efficiency against the ideal lens's.
    Quantized {
        /// Phase levels (`--levels`).
        levels: usize,
    },
    /// The focal-plane PSF of the pillar-realised lens (fig2's `library` model: `levels` pillars solved by
    /// RCWA for the system's `[metasurface]`) computed at each channel's wavelength, each index taken there,
    /// and dimmed by its efficiency against the ideal lens's at that wavelength.
    Pillars {
        /// Pillar levels (`--levels`).
        levels: usize,
    },
    /// A measured focal-plane PSF image (a 2-D .npy array or a grey .png; collimated light at the design
    /// wavelength) with its sample pitch in the focal plane (`--psf-pitch`, metres; required).
    Measured {
        /// The image file.
        path: PathBuf,
        /// Sample pitch in the focal plane, metres.
        pitch: Option<f64>,
    },
}

/// Retina and kernel options shared by `view` and `focus-cue` (SI units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Optics {
    /// Pupil diameter override (m); `None` keeps the system file's.
    pub pupil: Option<f64>,
    /// Retinal samples per side.
    pub retina: usize,
    /// Angular field the retina spans (rad); `None` is 1.4 times the system's field of view.
    pub field: Option<f64>,
    /// The beam kernel.
    pub psf: Kernel,
}

impl Default for Optics {
    fn default() -> Self {
        Optics { pupil: None, retina: 512, field: None, psf: Kernel::Wave }
    }
}

impl Optics {
    /// The system with the pupil override applied, and the view options (parallelism from `ctx`; results do
    /// not depend on it).
    pub fn apply(&self, sys: System, ctx: &Context) -> Result<(System, ViewOptions)> {
        let sys = match self.pupil {
            Some(p) => sys.with_pupil(p).map_err(|e| bad_input(format!("--pupil: {e}")))?,
            None => sys,
        };
        let mut o = ViewOptions::default_for(&sys).map_err(bad_input)?;
        o.parallelism = ctx.parallelism;
        let field = self.field.unwrap_or(o.retina.pitch * o.retina.n as f64);
        o.retina = Retina::spanning(self.retina, field).map_err(|e| bad_input(format!("--retina/--field: {e}")))?;
        o.psf = match &self.psf {
            Kernel::Wave => PsfModel::Wave,
            Kernel::Geometric => PsfModel::Geometric,
            Kernel::Quantized { levels } => PsfModel::Measured(quantized_psf(&sys, *levels, ctx)?),
            Kernel::Pillars { levels } => PsfModel::PerChannel(pillar_psfs(&sys, *levels, &o.wavelengths, ctx)?),
            Kernel::Measured { path, pitch } => PsfModel::Measured(read_psf(path, *pitch)?),
        };
        Ok((sys, o))
    }
}

/// The focal-plane PSF of the system's lens with a quantised phase, from metalens-sim's lens
/// characterisation (lattice-sampled), with its power relative to the ideal lens's focusing efficiency.
pub fn quantized_psf(sys: &System, levels: usize, ctx: &Context) -> Result<FocalPsf> {
    use metalens_sim::analysis::lens::{Settings, characterise};
    use metalens_sim::design::PhaseModel;
    let settings = Settings::default();
    let plans = metalens_sim::propagation::Plans::new(ctx.parallelism);
    let q = characterise(&lens_of(sys, PhaseModel::Quantized { levels }), sys.design_wavelength, None, &settings, &plans)
        .map_err(|e| bad_input(format!("--levels: {e}")))?;
    let ideal = characterise(&lens_of(sys, PhaseModel::Ideal), sys.design_wavelength, None, &settings, &plans).map_err(crate::failed)?;
    let pitch = q.window[1] - q.window[0];
    // The report's rows run up in y; a FocalPsf is in image order.
    let data = q.focal_plane.slice(ndarray::s![..;-1, ..]).to_owned();
    let power = match (q.efficiency, ideal.efficiency) {
        (Some(a), Some(b)) if b > 0.0 => Some(a / b),
        _ => None,
    };
    Ok(FocalPsf { data, pitch, source: format!("metalens-sim, {levels}-level quantised lens"), power })
}

/// The focal-plane PSF of the pillar-realised lens at each of `wavelengths` (the pillar set chosen at the
/// design wavelength, its cells solved by RCWA at every wavelength with the system's materials; fig2's
/// dispersion settings), each with its power relative to the ideal lens's focusing efficiency at that
/// wavelength, and the focal length it was found at.
pub fn pillar_psfs(sys: &System, levels: usize, wavelengths: &[f64], ctx: &Context) -> Result<Vec<ChannelPsf>> {
    use metalens_sim::analysis::lens::{Settings, characterise};
    use metalens_sim::design::PhaseModel;
    let mut all: Vec<f64> = wavelengths.iter().copied().chain([sys.design_wavelength]).collect();
    all.sort_by(f64::total_cmp);
    all.dedup_by(|a, b| (*a / *b - 1.0).abs() < 1e-9);
    let req = crate::fig2::Request { levels, lens: crate::fig2::LensKind::Library, ..Default::default() };
    let (set, _) = crate::fig2::pillar_set(&req, sys, &all, ctx).map_err(|e| bad_input(format!("--psf pillars: {e}")))?;
    let pillars = lens_of(sys, PhaseModel::Pillars(std::sync::Arc::new(set)));
    let ideal = lens_of(sys, PhaseModel::Ideal);
    // fig2's dispersion settings: the on-axis scan at half the samples and the focal plane are what is used.
    let s = Settings::default();
    let settings = Settings { ny: 3, y_half: s.window_half, nz: s.nz.div_ceil(2).max(3), reference_points: 1, ..s };
    let plans = metalens_sim::propagation::Plans::new(ctx.parallelism);
    wavelengths
        .iter()
        .map(|&l| {
            let p = characterise(&pillars, l, None, &settings, &plans).map_err(|e| bad_input(format!("--psf pillars: {e}")))?;
            let i = characterise(&ideal, l, None, &settings, &plans).map_err(crate::failed)?;
            let power = match (p.efficiency, i.efficiency) {
                (Some(a), Some(b)) if b > 0.0 => Some(a / b),
                _ => None,
            };
            let pitch = p.window[1] - p.window[0];
            // The report's rows run up in y; a FocalPsf is in image order.
            let data = p.focal_plane.slice(ndarray::s![..;-1, ..]).to_owned();
            let source = format!("metalens-sim, {levels}-level pillar lens at {:.0} nm", l * 1e9);
            Ok(ChannelPsf { wavelength: l, focal: FocalPsf { data, pitch, source, power }, focal_length: p.focal_length })
        })
        .collect()
}

/// A measured PSF image: a 2-D .npy array or a grey PNG, with its focal-plane sample pitch (metres).
pub fn read_psf(path: &Path, pitch: Option<f64>) -> Result<FocalPsf> {
    let pitch = pitch.ok_or_else(|| {
        bad_input(format!("--psf {}: a measured PSF needs --psf-pitch (its sample pitch in the focal plane)", path.display()))
    })?;
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let data: Array2<f64> = match ext.as_deref() {
        Some("npy") => {
            let a = optics_core::io::read_npy_f64(path).map_err(bad_input)?;
            a.into_dimensionality::<ndarray::Ix2>().map_err(|_| bad_input(format!("--psf {}: expected a 2-D array", path.display())))?
        }
        Some("png") => {
            let img = optics_core::io::read_png(path).map_err(bad_input)?;
            img.data.mean_axis(ndarray::Axis(2)).ok_or_else(|| bad_input(format!("--psf {}: empty image", path.display())))?
        }
        _ => return Err(bad_input(format!("--psf {}: expected `wave`, `geometric`, or a .npy or .png file", path.display()))),
    };
    let psf = FocalPsf { data, pitch, source: path.display().to_string(), power: None };
    psf.validate().map_err(bad_input)?;
    Ok(psf)
}

/// What the fast method knows about its own validity for one channel (ii-view's
/// [`ii_view::image::Diagnostics`] without the energy and the warnings, which the report lists once).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Fraction of the image's energy carried by beams the pupil clips partly.
    pub clipped_energy_fraction: f64,
    /// Largest centroid error a clipped beam can have, `h |beta|` (rad).
    pub clipped_centroid_error_rad: f64,
    /// Fraction of the energy from beams more than 0.1 rad off their lens's axis.
    pub off_axis_energy_fraction: f64,
    /// Largest field angle of a contributing beam (rad).
    pub max_field_angle_rad: f64,
    /// Geometric blur of one beam (rad).
    pub beam_blur_rad: f64,
    /// The kernel's share of the beam power inside its window.
    pub psf_window_fraction: f64,
    /// Lenses that contributed.
    pub lenses: usize,
    /// Fraction of the energy from pixels outside the lens's own cell (the repeated images).
    pub crosstalk_energy_fraction: f64,
}

impl From<&ii_view::image::Diagnostics> for Diagnostics {
    fn from(d: &ii_view::image::Diagnostics) -> Self {
        Diagnostics {
            clipped_energy_fraction: d.clipped_energy_fraction,
            clipped_centroid_error_rad: d.clipped_centroid_error_rad,
            off_axis_energy_fraction: d.off_axis_energy_fraction,
            max_field_angle_rad: d.max_field_angle_rad,
            beam_blur_rad: d.beam_blur_rad,
            psf_window_fraction: d.psf_window_fraction,
            lenses: d.lenses,
            crosstalk_energy_fraction: d.crosstalk_energy_fraction,
        }
    }
}

/// Write a retinal image `(3, n, n)` as linear 16-bit RGB.
pub fn write_retina(path: &Path, data: &Array3<f64>) -> Result<()> {
    let (_, h, w) = data.dim();
    let rgb = Array3::from_shape_fn((h, w, 3), |(r, c, ch)| data[[ch, r, c]]);
    optics_core::io::write_png_rgb(path, &rgb, BitDepth::Sixteen)?;
    Ok(())
}

/// Refuse an output file that is not a `.png` (checked before the work, and again by [`Report::write`]).
pub fn check_png(out: &Path) -> Result<()> {
    if out.extension().is_none_or(|e| !e.eq_ignore_ascii_case("png")) {
        return Err(bad_input(format!("--out {}: expected a .png file", out.display())));
    }
    Ok(())
}

/// `Some(v)` for a finite value, `None` (JSON `null`) otherwise.
pub(crate) fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// Serialise a report to JSON text and back, and check that every value survives: the report read back
/// serialises to the same JSON value as the text parsed directly (both through serde_json's number parser),
/// and to the original's keys and values (numbers to 1e-15: serde_json's default parser may miss the last bit).
#[cfg(test)]
pub(crate) fn assert_round_trip<T: Serialize + serde::de::DeserializeOwned>(report: &T) -> T {
    fn close(a: &serde_json::Value, b: &serde_json::Value, at: &str) {
        use serde_json::Value as V;
        match (a, b) {
            (V::Object(x), V::Object(y)) => {
                assert_eq!(x.keys().collect::<Vec<_>>(), y.keys().collect::<Vec<_>>(), "{at}");
                x.iter().for_each(|(k, v)| close(v, &y[k], &format!("{at}.{k}")));
            }
            (V::Array(x), V::Array(y)) => {
                assert_eq!(x.len(), y.len(), "{at}");
                x.iter().zip(y).enumerate().for_each(|(i, (u, v))| close(u, v, &format!("{at}[{i}]")));
            }
            (V::Number(x), V::Number(y)) => {
                let (u, v) = (x.as_f64().unwrap(), y.as_f64().unwrap());
                assert!((u - v).abs() <= 1e-15 * u.abs().max(v.abs()), "{at}: {u} against {v}");
            }
            _ => assert_eq!(a, b, "{at}"),
        }
    }
    let text = serde_json::to_string(report).unwrap();
    let back: T = serde_json::from_str(&text).unwrap();
    assert_eq!(serde_json::to_value(&back).unwrap(), serde_json::from_str::<serde_json::Value>(&text).unwrap());
    close(&serde_json::to_value(report).unwrap(), &serde_json::to_value(&back).unwrap(), "report");
    back
}

/// The image-formation method.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Per-lens mapping, pupil weighting and beam kernels (fast).
    #[default]
    Fast,
    /// The ray-sampled eye with diffraction added (slow, the reference).
    Reference,
}

/// What to view, in SI units. `Default` is the command's defaults, with the paper's real-mode scene and the
/// eye accommodated on its central depth plane (-36.25 mm) standing in for the required `--scene`/`--focus`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// System file (TOML), or a built-in name (`paper-real`, `paper-ar`); `None` is `paper-real`.
    pub system: Option<String>,
    /// Scene file (TOML).
    pub scene: PathBuf,
    /// Signed z of the plane the eye accommodates to (same z as the scene's layers, m); `None` is a relaxed
    /// eye (infinity).
    pub focus: Option<f64>,
    /// View angle: rotation of the eye about the y axis through the array centre (rad).
    pub angle: f64,
    /// Image-formation method.
    pub method: Method,
    /// Pupil rays per retinal sample of the reference method.
    pub rays: usize,
    /// Retina and kernel.
    pub optics: Optics,
}

impl Default for Request {
    fn default() -> Self {
        Request {
            system: None,
            scene: PathBuf::from("paper-real"),
            focus: Some(-36.25e-3),
            angle: 0.0,
            method: Method::Fast,
            rays: 400,
            optics: Optics::default(),
        }
    }
}

/// The retina's sampling as printed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RetinaSampling {
    /// Samples per side.
    pub samples: usize,
    /// Angular pitch (rad).
    pub pitch_rad: f64,
    /// The field spanned (rad).
    pub field_rad: f64,
}

/// The retinal image and its figures; serialises to the JSON of `metaii view --json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// `fast` or `reference`.
    pub method: Method,
    /// The accommodated plane (`null` for a relaxed eye).
    pub focus_z_m: Option<f64>,
    /// The eye's accommodation in dioptres from the pupil.
    pub vergence_per_m: f64,
    /// The view angle.
    pub view_angle_rad: f64,
    /// Pupil centre `(x, y, z)`.
    pub pupil_centre_m: [f64; 3],
    /// Pupil diameter.
    pub pupil_diameter_m: f64,
    /// The retina's sampling.
    pub retina: RetinaSampling,
    /// Brightest sample of the image (an in-focus white layer is 1).
    pub peak: f64,
    /// The normalisers: the unnormalised white-panel peak per channel (0 for a channel not simulated).
    pub white_peak: [f64; 3],
    /// The kernel model of each simulated channel.
    pub models: Vec<String>,
    /// Per channel (R, G, B).
    pub diagnostics: Vec<Diagnostics>,
    /// Seconds of the image formation.
    pub image_s: f64,
    /// Seconds of the whole run.
    pub seconds: f64,
    /// Where the scene, the system or the image leave the models' tested region.
    pub warnings: Vec<String>,
    /// Files written by [`Report::write`] (empty before).
    pub files: Vec<PathBuf>,
    /// The retinal irradiance `(3, n, n)`, channels R, G, B, row 0 at the top (not in the JSON).
    #[serde(skip)]
    pub image: Array3<f64>,
}

/// Form the retinal image (writes nothing).
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let t0 = Instant::now();
    let (sys, _) = load_system(req.system.as_deref(), "paper-real")?;
    let (sys, opts) = req.optics.apply(sys, ctx)?;
    let (scene, _) = crate::input::load_scene(&req.scene, &sys, ctx.max_memory)?;
    let [nx, ny] = sys.resolution;
    // The EIA, its separable table and the retinal image's channels.
    let eia_bytes = nx as u64 * ny as u64 * 3 + sys.lut_bytes(scene.layers.len().max(1));
    crate::memory::check("view", eia_bytes + 3 * 8 * (opts.retina.n as u64).pow(2), ctx.max_memory)?;
    let mut warnings = scene.warnings.clone();
    let (eye, more) = eye_of(req, &sys)?;
    warnings.extend(more);
    let eia = render_eia(&sys, scene.layers.clone()).map_err(bad_input)?;
    form(req, &sys, &opts, &eye, &eia, warnings, t0, ctx)
}

/// Form the retinal image of an elemental image array the caller has (`rows x cols` RGB pixels, row-major, as
/// `render` gives it; `dims` = `(rows, cols)`) on the request's system; the request's `scene` is not read.
pub fn run_eia(req: &Request, eia: &[u8], dims: (usize, usize), ctx: &Context) -> Result<Report> {
    let t0 = Instant::now();
    let (sys, _) = load_system(req.system.as_deref(), "paper-real")?;
    let [nx, ny] = sys.resolution;
    if dims != (ny, nx) || eia.len() != nx * ny * 3 {
        return Err(bad_input(format!(
            "eia: expected the panel's {ny} x {nx} x 3 array, got {} x {} x 3 ({} bytes)",
            dims.0,
            dims.1,
            eia.len()
        )));
    }
    let (sys, opts) = req.optics.apply(sys, ctx)?;
    let (eye, warnings) = eye_of(req, &sys)?;
    form(req, &sys, &opts, &eye, eia, warnings, t0, ctx)
}

/// The request's eye, checked, and its warnings (scene-independent).
pub(crate) fn eye_of(req: &Request, sys: &System) -> Result<(Eye, Vec<String>)> {
    let eye = Eye::of_system(sys, req.focus.unwrap_or(f64::NEG_INFINITY)).at_angle(req.angle);
    eye.validate().map_err(|e| bad_input(format!("--focus/--angle/--pupil: {e}")))?;
    let mut warnings = sys.warnings();
    let fov = sys.field_of_view().x_rad;
    if req.angle.abs() > fov / 2.0 {
        warnings.push(format!(
            "--angle {:.2} deg lies outside the field of view (+-{:.2} deg): the eye sees mostly repeated images through neighbouring lenses",
            req.angle.to_degrees(),
            fov.to_degrees() / 2.0
        ));
    }
    Ok((eye, warnings))
}

#[allow(clippy::too_many_arguments)]
fn form(
    req: &Request,
    sys: &System,
    opts: &ViewOptions,
    eye: &Eye,
    eia: &[u8],
    mut warnings: Vec<String>,
    t0: Instant,
    ctx: &Context,
) -> Result<Report> {
    if req.method == Method::Reference {
        let samples = (opts.retina.n as f64).powi(2);
        crate::work::check(
            &format!("view --method reference ({} rays per retinal sample, {} samples)", req.rays, samples),
            samples * req.rays as f64 * crate::work::REFERENCE_RAY_S / crate::work::threads(ctx.parallelism),
            ctx.max_time,
        )?;
    }
    let t = Instant::now();
    let img: RetinalImage = match req.method {
        Method::Fast => retinal_image(sys, eye, eia, opts).map_err(bad_input)?,
        Method::Reference => ray_sampled(sys, eye, eia, opts, req.rays, true).map_err(bad_input)?,
    };
    let image_s = t.elapsed().as_secs_f64();
    warnings.extend(img.warnings());
    let peak = img.data.iter().fold(0.0f64, |m, &v| m.max(v));
    Ok(Report {
        method: req.method,
        focus_z_m: finite(eye.accommodation_z),
        vergence_per_m: eye.vergence(),
        view_angle_rad: req.angle,
        pupil_centre_m: <[f64; 3]>::from(eye.pupil_centre()),
        pupil_diameter_m: eye.pupil_diameter,
        retina: RetinaSampling {
            samples: opts.retina.n,
            pitch_rad: opts.retina.pitch,
            field_rad: opts.retina.pitch * opts.retina.n as f64,
        },
        peak,
        white_peak: img.white_peak,
        models: img.models.clone(),
        diagnostics: img.diagnostics.iter().map(Diagnostics::from).collect(),
        image_s,
        seconds: t0.elapsed().as_secs_f64(),
        warnings,
        files: Vec::new(),
        image: img.data,
    })
}

impl Report {
    /// Write the retinal image to `out` (a `.png` file: linear 16-bit RGB) and list it in `files`.
    pub fn write(&mut self, out: &Path) -> Result<Vec<PathBuf>> {
        check_png(out)?;
        if self.image.is_empty() {
            return Err(Error::Failed("the report carries no image (read back from JSON?)".into()));
        }
        crate::output::out_parent(out)?;
        write_retina(out, &self.image)?;
        self.files = vec![out.to_path_buf()];
        Ok(self.files.clone())
    }

    /// The summary line `metaii view` prints.
    pub fn text(&self) -> String {
        let focus = self.focus_z_m.map_or("infinity".into(), |z| format!("{:.2} mm", z * 1e3));
        format!(
            "retinal image {n} x {n} over {:.2} deg, accommodated at {focus}, view {:.2} deg, in {:.3} s (peak {:.3}) -> {}",
            self.retina.field_rad.to_degrees(),
            self.view_angle_rad.to_degrees(),
            self.image_s,
            self.peak,
            self.files.first().map_or("(not written)".into(), |f| f.display().to_string()),
            n = self.retina.samples
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> Request {
        Request { optics: Optics { retina: 96, ..Optics::default() }, ..Request::default() }
    }

    /// The pillar kernel: one focal-plane PSF per colour, computed at that colour's wavelength. The pillars'
    /// efficiency against the ideal lens's is lowest in the blue, each focus lies just in front of
    /// the diffractive lens's `f lambda_d / lambda`, and the dimmer kernel dims the image against the wave kernel's.
    #[test]
    fn the_pillar_kernel_is_computed_per_colour() {
        let ctx = Context::new();
        let (sys, _) = load_system(None, "paper-real").unwrap();
        let rgb = ii_view::image::RGB_WAVELENGTHS;
        let psfs = pillar_psfs(&sys, 8, &rgb, &ctx).unwrap();
        assert_eq!(psfs.iter().map(|c| c.wavelength).collect::<Vec<_>>(), rgb.to_vec());
        let power: Vec<f64> = psfs.iter().map(|c| c.focal.power.unwrap()).collect();
        assert!(power.iter().all(|p| (0.2..1.0).contains(p)), "{power:?}");
        // RGB_WAVELENGTHS run red, green, blue. Blue is where the pillars' phases stray furthest from their
        // targets (fig2 --lens library: efficiency 0.44 at 460 nm against 0.66 and 0.65).
        assert!(power[2] < power[0] && power[2] < power[1], "blue is the dimmest: {power:?}");
        for c in &psfs {
            let f = sys.focal_length_at(c.wavelength);
            // The intensity peak of a lens of Fresnel number ~17 lies in front of its geometric focus, by < 1 %.
            assert!(c.focal_length < f && c.focal_length > 0.99 * f, "{:e}: {} against {f}", c.wavelength, c.focal_length);
            c.focal.validate().unwrap();
        }
        let pillars = run(&Request { optics: Optics { psf: Kernel::Pillars { levels: 8 }, ..small().optics }, ..small() }, &ctx).unwrap();
        let wave = run(&small(), &ctx).unwrap();
        assert!(pillars.peak > 0.2 * wave.peak && pillars.peak < wave.peak, "{} against {}", pillars.peak, wave.peak);
    }

    #[test]
    fn an_in_focus_glyph_is_bright_and_the_same_on_one_thread() {
        let a = run(&small(), &Context::new()).unwrap();
        assert!(a.peak > 0.3 && a.peak < 1.2, "a glyph in focus is bright: {}", a.peak);
        // Eq. of the eye model: vergence 1 / (d - z) from the pupil at the 20 mm relief.
        assert!((a.vergence_per_m - 1.0 / (0.02 + 36.25e-3)).abs() < 1e-9, "{}", a.vergence_per_m);
        assert_eq!(a.diagnostics.len(), 3);
        let b = run(&small(), &Context::sequential()).unwrap();
        assert_eq!(a.image, b.image);
        assert_eq!(serde_json::to_value(&a.diagnostics).unwrap(), serde_json::to_value(&b.diagnostics).unwrap());
    }

    #[test]
    fn bad_input_is_refused_as_input() {
        let ctx = Context::sequential();
        let e = run(&Request { focus: Some(30e-3), ..small() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--focus/--angle/--pupil:"), "{e}");
        let e = run(&Request { optics: Optics { retina: 1, ..Optics::default() }, ..small() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--retina/--field:"), "{e}");
        let psf = Kernel::Measured { path: "spot.npy".into(), pitch: None };
        let e = run(&Request { optics: Optics { psf, ..small().optics }, ..small() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().contains("needs --psf-pitch"), "{e}");
        assert!(check_png(Path::new("x.jpg")).unwrap_err().is_input());
    }

    #[test]
    fn the_report_round_trips_through_json_and_writes_its_png() {
        let mut r = run(&small(), &Context::new()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let files = r.write(&dir.path().join("sub/retina.png")).unwrap();
        assert!(files[0].is_file());
        let back = assert_round_trip(&r);
        assert_eq!(back.files, r.files);
        assert!(r.text().contains("-> "), "{}", r.text());
    }
}
