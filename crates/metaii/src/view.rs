//! `metaii view` and `metaii focus-cue`: what an eye or camera sees through the display.

use crate::bad_input;
use crate::inputs::{load_system, out_dir, print_json, quantity, write_json};
use anyhow::Result;
use ii_render::scene::{Layer, Scene};
use ii_render::system::System;
use ii_view::eye::{Eye, Retina};
use ii_view::focus::{FocusCue, focus_cue, render_eia};
use ii_view::image::{Diagnostics, PsfModel, RetinalImage, ViewOptions, retinal_image};
use ii_view::psf::FocalPsf;
use ii_view::reference::ray_sampled;
use ndarray::{Array2, Array3};
use optics_core::io::BitDepth;
use optics_core::plot::{Colormap, HeatmapGrid, LineChart, Origin, Series};
use optics_core::units::Dimension;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    /// ideal lens's), `geometric`, or a measured focal-plane PSF image (.npy or grey .png, collimated light
    /// at the design wavelength) with `--psf-pitch`.
    #[arg(long, default_value = "wave")]
    pub psf: String,
    /// Phase levels of `--psf quantized`.
    #[arg(long, default_value_t = 8)]
    pub levels: usize,
    /// Sample pitch of the measured PSF image in the focal plane, e.g. `0.1um`.
    #[arg(long)]
    pub psf_pitch: Option<String>,
}

impl Optics {
    /// The system with the pupil flag applied, and the view options.
    pub fn apply(&self, sys: System) -> Result<(System, ViewOptions)> {
        let sys = match &self.pupil {
            Some(p) => sys.with_pupil(quantity("--pupil", p, Dimension::Length)?).map_err(|e| bad_input(format!("--pupil: {e}")))?,
            None => sys,
        };
        let mut o = ViewOptions::default_for(&sys).map_err(bad_input)?;
        let field = match &self.field {
            Some(f) => quantity("--field", f, Dimension::Angle)?,
            None => o.retina.pitch * o.retina.n as f64,
        };
        o.retina = Retina::spanning(self.retina, field).map_err(|e| bad_input(format!("--retina/--field: {e}")))?;
        o.psf = match self.psf.as_str() {
            "wave" => PsfModel::Wave,
            "geometric" => PsfModel::Geometric,
            "quantized" => PsfModel::Measured(quantized_psf(&sys, self.levels)?),
            file => PsfModel::Measured(read_psf(Path::new(file), self.psf_pitch.as_deref())?),
        };
        Ok((sys, o))
    }
}

/// The focal-plane PSF of the system's lens with a quantised phase, from metalens-sim's lens
/// characterisation (lattice-sampled), with its power relative to the ideal lens's focusing efficiency.
fn quantized_psf(sys: &System, levels: usize) -> Result<FocalPsf> {
    use metalens_sim::analysis::lens::{Settings, characterise};
    use metalens_sim::design::PhaseModel;
    let lens = |model| crate::inputs::lens_of(sys, model);
    let settings = Settings::default();
    let plans = metalens_sim::propagation::Plans::new(optics_core::fft::Parallelism::Rayon);
    let q = characterise(&lens(PhaseModel::Quantized { levels }), sys.design_wavelength, None, &settings, &plans)
        .map_err(|e| crate::bad_input(format!("--levels: {e}")))?;
    let ideal = characterise(&lens(PhaseModel::Ideal), sys.design_wavelength, None, &settings, &plans)?;
    let pitch = q.window[1] - q.window[0];
    // The report's rows run up in y; a FocalPsf is in image order.
    let data = q.focal_plane.slice(ndarray::s![..;-1, ..]).to_owned();
    let power = match (q.efficiency, ideal.efficiency) {
        (Some(a), Some(b)) if b > 0.0 => Some(a / b),
        _ => None,
    };
    Ok(FocalPsf { data, pitch, source: format!("metalens-sim, {levels}-level quantised lens"), power })
}

/// A measured PSF image: a 2-D .npy array or a grey PNG, with its pitch from `--psf-pitch`.
fn read_psf(path: &Path, pitch: Option<&str>) -> Result<FocalPsf> {
    let pitch = pitch.ok_or_else(|| {
        bad_input(format!("--psf {}: a measured PSF needs --psf-pitch (its sample pitch in the focal plane)", path.display()))
    })?;
    let pitch = quantity("--psf-pitch", pitch, Dimension::Length)?;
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

/// `inf` (a relaxed eye) or a signed length.
fn focus(text: &str) -> Result<f64> {
    if matches!(text.trim(), "inf" | "-inf" | "infinity") {
        return Ok(f64::NEG_INFINITY);
    }
    quantity("--focus", text, Dimension::Length)
}

/// Arguments of `metaii view`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// System file (TOML), or a built-in name (paper-real, paper-ar).
    #[arg(long, default_value = "paper-real")]
    pub system: String,
    /// Scene file (TOML).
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

pub(crate) fn diagnostics_json(d: &Diagnostics) -> Value {
    json!({
        "clipped_energy_fraction": d.clipped_energy_fraction, "clipped_centroid_error_rad": d.clipped_centroid_error_rad,
        "off_axis_energy_fraction": d.off_axis_energy_fraction, "max_field_angle_rad": d.max_field_angle_rad,
        "beam_blur_rad": d.beam_blur_rad, "psf_window_fraction": d.psf_window_fraction, "lenses": d.lenses,
        "crosstalk_energy_fraction": d.crosstalk_energy_fraction,
    })
}

/// Write a retinal image as linear 16-bit RGB.
fn write_retina(path: &Path, img: &RetinalImage) -> Result<()> {
    let n = img.retina.n;
    let rgb = Array3::from_shape_fn((n, n, 3), |(r, c, ch)| img.data[[ch, r, c]]);
    optics_core::io::write_png_rgb(path, &rgb, BitDepth::Sixteen)?;
    Ok(())
}

fn check_png(out: &Path) -> Result<()> {
    if out.extension().is_none_or(|e| !e.eq_ignore_ascii_case("png")) {
        return Err(bad_input(format!("--out {}: expected a .png file", out.display())));
    }
    Ok(())
}

/// Run `metaii view`.
pub fn run(a: Args) -> Result<()> {
    let t0 = Instant::now();
    check_png(&a.out)?;
    let (sys, _) = load_system(Some(&a.system), "paper-real")?;
    let (sys, opts) = a.optics.apply(sys)?;
    let scene = Scene::from_file(&a.scene, &sys).map_err(bad_input)?;
    let angle = quantity("--angle", &a.angle, Dimension::Angle)?;
    let eye = Eye::of_system(&sys, focus(&a.focus)?).at_angle(angle);
    eye.validate().map_err(|e| bad_input(format!("--focus/--angle/--pupil: {e}")))?;
    let mut warnings = scene.warnings.clone();
    warnings.extend(sys.warnings());
    let fov = sys.field_of_view().x_rad;
    if angle.abs() > fov / 2.0 {
        warnings.push(format!(
            "--angle {:.2} deg lies outside the field of view (+-{:.2} deg): the eye sees mostly repeated images through neighbouring lenses",
            angle.to_degrees(),
            fov.to_degrees() / 2.0
        ));
    }
    let eia = render_eia(&sys, scene.layers.clone()).map_err(bad_input)?;
    let t = Instant::now();
    let img = match a.method {
        Method::Fast => retinal_image(&sys, &eye, &eia, &opts).map_err(bad_input)?,
        Method::Reference => ray_sampled(&sys, &eye, &eia, &opts, a.rays, true).map_err(bad_input)?,
    };
    let image_s = t.elapsed().as_secs_f64();
    warnings.extend(img.warnings());
    crate::inputs::out_parent(&a.out)?;
    write_retina(&a.out, &img)?;
    let peak = img.data.iter().fold(0.0f64, |m, &v| m.max(v));
    let v = json!({
        "method": match a.method { Method::Fast => "fast", Method::Reference => "reference" },
        "focus_z_m": eye.accommodation_z, "vergence_per_m": eye.vergence(), "view_angle_rad": angle,
        "pupil_centre_m": <[f64; 3]>::from(eye.pupil_centre()), "pupil_diameter_m": eye.pupil_diameter,
        "retina": { "samples": opts.retina.n, "pitch_rad": opts.retina.pitch, "field_rad": opts.retina.pitch * opts.retina.n as f64 },
        "peak": peak, "white_peak": img.white_peak, "models": img.models,
        "diagnostics": img.diagnostics.iter().map(diagnostics_json).collect::<Vec<_>>(),
        "image_s": image_s, "seconds": t0.elapsed().as_secs_f64(), "warnings": warnings, "files": [a.out],
    });
    crate::inputs::finish(a.json, &v, &warnings, || {
        format!(
            "retinal image {n} x {n} over {:.2} deg, accommodated at {}, view {:.2} deg, in {:.3} s (peak {peak:.3}) -> {}",
            (opts.retina.pitch * opts.retina.n as f64).to_degrees(),
            a.focus,
            angle.to_degrees(),
            image_s,
            a.out.display(),
            n = opts.retina.n
        )
    })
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
    /// Scene file with the two glyph layers, near first (default: the mode's scene in data/scenes).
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
    let v: Vec<f64> = text.split(',').map(|t| quantity(flag, t.trim(), dim)).collect::<Result<_>>()?;
    if v.is_empty() {
        return Err(bad_input(format!("{flag}: expected at least one value")));
    }
    Ok(v)
}

/// The mode's built-in system and scene file.
fn mode_inputs(mode: Mode) -> (&'static str, PathBuf) {
    let scenes = crate::inputs::data_path("scenes");
    match mode {
        Mode::Real => ("paper-real", scenes.join("paper-real.toml")),
        Mode::Ar => ("paper-ar", scenes.join("paper-ar.toml")),
    }
}

fn glyph_name(l: &Layer) -> String {
    Path::new(&l.source).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| l.source.clone())
}

fn cue_json(fc: &FocusCue, glyphs: &[Layer]) -> Value {
    let cases: Vec<Value> = fc
        .cases
        .iter()
        .map(|c| {
            json!({
                "accommodation_z_m": c.accommodation_z, "view_angle_rad": c.view_angle,
                "glyphs": c.glyphs.iter().zip(glyphs).map(|(g, l)| json!({
                    "name": glyph_name(l), "z_m": g.z, "sharpness": g.sharpness, "gradient_energy_per_rad2": g.gradient_energy,
                    "centroid_rad": [g.centroid.0, g.centroid.1], "predicted_x_rad": g.predicted_x,
                })).collect::<Vec<_>>(),
                "diagnostics": diagnostics_json(&c.image.diagnostics[1]), "warnings": c.image.warnings(),
            })
        })
        .collect();
    json!({
        "cases": cases,
        "parallax_predicted_rad": fc.parallax_predicted,
        "parallax_simulated_rad": fc.parallax_simulated[0],
        "parallax_simulated_by_accommodation": fc.accommodations.iter().zip(&fc.parallax_simulated).map(|(z, p)| json!({"accommodation_z_m": z, "parallax_simulated_rad": p})).collect::<Vec<_>>(),
    })
}

/// The focus-cue experiment: JSON and files. Shared with the demo.
pub fn focus_compute(a: &FocusArgs) -> Result<Value> {
    let t0 = Instant::now();
    let dir = out_dir(&a.out)?;
    let (default_system, default_scene) = mode_inputs(a.mode);
    let (sys, source) = load_system(a.system.as_deref(), default_system)?;
    let (sys, opts) = a.optics.apply(sys)?;
    let scene_path = a.scene.clone().unwrap_or(default_scene);
    let scene = Scene::from_file(&scene_path, &sys).map_err(bad_input)?;
    let glyphs = scene.layers.clone();
    if glyphs.len() != 2 {
        return Err(bad_input(format!("{}: expected two glyph layers (near and far), got {}", scene_path.display(), glyphs.len())));
    }
    let angles = list("--angles", &a.angles, Dimension::Angle)?;
    if angles.len() < 2 {
        return Err(bad_input("--angles: expected at least two views (the parallax is between the first and the last)"));
    }
    let pupils = list("--pupils", &a.pupils, Dimension::Length)?;
    let accommodations = [glyphs[0].z, glyphs[1].z];
    let mut warnings = scene.warnings.clone();
    warnings.extend(sys.warnings());
    let t = Instant::now();
    let fc = focus_cue(&sys, &glyphs, &accommodations, &angles, &opts).map_err(bad_input)?;
    let cue_s = t.elapsed().as_secs_f64();
    let mut files = Vec::new();
    // Per case: the retinal image (linear RGB) and a contact sheet of all of them with a colour bar.
    let mut panels = Vec::new();
    for (i, c) in fc.cases.iter().enumerate() {
        let name = format!("retina-acc{}-view{:+.1}deg.png", i / angles.len(), c.view_angle.to_degrees());
        let path = dir.join(name);
        write_retina(&path, &c.image)?;
        files.push(path);
        let which = if i / angles.len() == 0 { glyph_name(&glyphs[0]) } else { glyph_name(&glyphs[1]) };
        panels.push((
            format!("on {} ({:.2} mm), {:+.1} deg", which, c.accommodation_z * 1e3, c.view_angle.to_degrees()),
            c.image.luminance(),
        ));
    }
    let half = opts.retina.half_field().to_degrees();
    let max = panels.iter().flat_map(|(_, p)| p.iter()).fold(0.0f64, |m, &v| m.max(v)).max(1e-12);
    let sheet = HeatmapGrid {
        title: format!("Retinal images: accommodation (rows) and view (columns); {} pupil {:.1} mm", sys.name, sys.pupil_diameter * 1e3),
        panels,
        columns: angles.len(),
        x_extent: (-half, half),
        y_extent: (-half, half),
        origin: Origin::Upper,
        x_label: "camera angle x (deg)".into(),
        y_label: "camera angle y (deg)".into(),
        value_label: "retinal irradiance (white layer in focus = 1)".into(),
        colormap: Colormap::Gray,
        value_range: (0.0, max),
        size: (540 * angles.len() as u32 + 200, 500 * 2 + 120),
    };
    files.extend(sheet.save(&dir.join("contact-sheet"))?);
    // Parallax against pupil: the pinhole prediction holds for pupils smaller than the eye's travel.
    let t = Instant::now();
    let (first, last) = (angles[0], angles[angles.len() - 1]);
    let mut sweep = Vec::new();
    for &d in &pupils {
        let s = sys.clone().with_pupil(d).map_err(|e| bad_input(format!("--pupils: {e}")))?;
        let r = focus_cue(&s, &glyphs, &accommodations[..1], &[first, last], &opts).map_err(bad_input)?;
        sweep.push((d, r.parallax_predicted, r.parallax_simulated[0]));
    }
    let sweep_s = t.elapsed().as_secs_f64();
    let travel = sys.eye_relief * (last.sin() - first.sin());
    let chart = LineChart::new(
        format!("Motion parallax of the near glyph against the far one, {:+.1} to {:+.1} deg views", first.to_degrees(), last.to_degrees()),
        "pupil diameter (mm)",
        "relative shift (mrad)",
    )
    .with(Series::line_points("simulated (fast method)", sweep.iter().map(|&(d, _, s)| (d * 1e3, s * 1e3)).collect()))
    .with(Series::dashed("pinhole prediction", sweep.iter().map(|&(d, p, _)| (d * 1e3, p * 1e3)).collect()))
    .with(Series::points(format!("eye travel {:.2} mm", travel * 1e3), vec![(travel * 1e3, sweep[0].1 * 1e3)]));
    files.extend(chart.save(&dir.join("parallax-vs-pupil"))?);
    let mut v = cue_json(&fc, &glyphs);
    for c in &fc.cases {
        warnings.extend(c.image.warnings());
    }
    warnings.sort();
    warnings.dedup();
    let obj = v.as_object_mut().expect("an object");
    obj.insert("mode".into(), json!(format!("{:?}", a.mode).to_lowercase()));
    obj.insert("system".into(), json!(source));
    obj.insert("scene".into(), json!(scene_path));
    obj.insert("pupil_diameter_m".into(), json!(sys.pupil_diameter));
    obj.insert("eye_travel_m".into(), json!(travel));
    obj.insert(
        "parallax_by_pupil".into(),
        json!(
            sweep
                .iter()
                .map(|&(d, p, s)| json!({"pupil_diameter_m": d, "parallax_predicted_rad": p, "parallax_simulated_rad": s}))
                .collect::<Vec<_>>()
        ),
    );
    obj.insert(
        "definitions".into(),
        json!({
            "view_angle": "rotation of the eye about the y axis through the array centre: pupil centre at (d sin a, 0, d cos a), looking at the array centre; positive moves the eye to +x",
            "sharpness": "normalised gradient energy sum|grad I|^2 / sum I^2 over the glyph's window, relative to the glyph's ideal (pinhole-eye) image on the same retina",
            "centroid": "intensity-weighted centroid of the glyph imaged alone, in camera angles, over its ideal bounding box grown by 10 % of its size",
            "parallax": "change of (near glyph - far glyph) centroid x between the first and the last view; predicted from the glyphs' light-weighted centres seen from the pupil centre",
        }),
    );
    obj.insert("retina".into(), json!({ "samples": opts.retina.n, "pitch_rad": opts.retina.pitch }));
    obj.insert("cue_s".into(), json!(cue_s));
    obj.insert("sweep_s".into(), json!(sweep_s));
    obj.insert("seconds".into(), json!(t0.elapsed().as_secs_f64()));
    obj.insert("warnings".into(), json!(warnings));
    let path = dir.join("focus-cue.json");
    files.push(path.clone());
    obj.insert("files".into(), json!(files));
    write_json(&path, &v)?;
    Ok(v)
}

/// A few lines for people.
pub fn focus_text(v: &Value) -> String {
    let mut s = String::new();
    for c in v["cases"].as_array().into_iter().flatten() {
        let g = c["glyphs"].as_array().cloned().unwrap_or_default();
        s += &format!(
            "accommodated at {:8.2} mm, view {:+.1} deg: {}\n",
            c["accommodation_z_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
            c["view_angle_rad"].as_f64().unwrap_or(f64::NAN).to_degrees(),
            g.iter()
                .map(|g| format!(
                    "{} sharpness {:.3}, centroid x {:+.3} mrad",
                    g["name"].as_str().unwrap_or("?"),
                    g["sharpness"].as_f64().unwrap_or(f64::NAN),
                    g["centroid_rad"][0].as_f64().unwrap_or(f64::NAN) * 1e3
                ))
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    s += &format!(
        "parallax (near against far, first to last view): predicted {:+.3} mrad, simulated {:+.3} mrad (pupil {:.1} mm)\n",
        v["parallax_predicted_rad"].as_f64().unwrap_or(f64::NAN) * 1e3,
        v["parallax_simulated_rad"].as_f64().unwrap_or(f64::NAN) * 1e3,
        v["pupil_diameter_m"].as_f64().unwrap_or(f64::NAN) * 1e3
    );
    for p in v["parallax_by_pupil"].as_array().into_iter().flatten() {
        s += &format!(
            "  pupil {:.2} mm: simulated {:+.3} mrad\n",
            p["pupil_diameter_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
            p["parallax_simulated_rad"].as_f64().unwrap_or(f64::NAN) * 1e3
        );
    }
    s
}

/// Run `metaii focus-cue`.
pub fn focus_run(a: FocusArgs) -> Result<()> {
    let v = focus_compute(&a)?;
    if a.json {
        print_json(&v)
    } else {
        for w in v["warnings"].as_array().into_iter().flatten() {
            eprintln!("metaii: warning: {}", w.as_str().unwrap_or_default());
        }
        print!("{}", focus_text(&v));
        println!("wrote {} files to {}", v["files"].as_array().map_or(0, Vec::len), a.out.display());
        Ok(())
    }
}
