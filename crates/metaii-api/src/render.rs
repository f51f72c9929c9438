//! `metaii render`: the elemental image array (EIA) of a scene by the voxel-pixel look-up table (the paper's
//! rendering method), the viewpoint-based reference it replaces, or the thin-lens mapping (docs/render.md);
//! and a sequence of scenes rendered with one table while the layer geometry stays the same.
//!
//! ```no_run
//! use metaii_api::{Context, render};
//! // The paper's real-mode scene ("3" on the central depth plane, "D" 10 mm behind) by the separable table.
//! let report = render::run(&render::Request::default(), &Context::new()).unwrap();
//! assert_eq!(report.image.dim(), (400, 400, 3));
//! ```

use crate::context::Context;
use crate::error::{Result, bad_input, failed};
use crate::input::{builtin_scene, load_system};
use crate::output::out_dir;
use crate::timing::median;
use ii_render::lut::{self, Lut, Parallelism, SeparableLut, render_viewpoint};
use ii_render::scene::{Layer, Scene};
use ii_render::system::System;
use ii_render::thinlens::{self, ThinLensLut, ThinLensStats};
use ndarray::Array3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The renderer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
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
    /// The thin-lens reference: `rays` squared points on each pixel times as many on its aperture, per-ray
    /// occlusion (slow).
    ThinLensRays,
}

impl Method {
    /// The method's name as the CLI spells it (`thin-lens`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Method::Auto => "auto",
            Method::Lut => "lut",
            Method::Separable => "separable",
            Method::Viewpoint => "viewpoint",
            Method::ThinLens => "thin-lens",
            Method::ThinLensRays => "thin-lens-rays",
        }
    }
}

/// Where the lens array sits against the panel (real hardware is never aligned exactly), in SI units.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Calibration {
    /// Shift of the array against the panel `[x, y]`, metres.
    pub shift: [f64; 2],
    /// Rotation of the array about its centre, radians (counter-clockwise).
    pub rotation: f64,
}

impl Calibration {
    /// The renderer's calibration (no per-lens offsets).
    pub fn lut(&self) -> lut::Calibration {
        lut::Calibration { shift: (self.shift[0], self.shift[1]), rotation: self.rotation, lens_offsets: Vec::new() }
    }
}

/// What to render: a system, a scene, the method and the calibration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// System file (TOML), or a built-in name (`paper-real`, `paper-ar`); `None` is `paper-real`.
    pub system: Option<String>,
    /// Scene file (TOML with `[[layer]]`, `[rgbd]` or `[points]` entries); `None` is the built-in scene of the
    /// paper's real mode. (A folder of scene files is a sequence: [`SequenceRequest`].)
    pub scene: Option<PathBuf>,
    /// Renderer.
    pub method: Method,
    /// Rays per axis of the pixel and of the aperture for [`Method::ThinLensRays`] (rays^4 per pixel; 1 to 32).
    pub rays: usize,
    /// Array position against the panel.
    pub calibration: Calibration,
}

impl Default for Request {
    fn default() -> Self {
        Request { system: None, scene: None, method: Method::Auto, rays: 4, calibration: Calibration::default() }
    }
}

/// One rendered EIA; serialises to the JSON of `metaii render --json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// The method that rendered (`auto` resolved to `separable` or `lut`).
    pub method: Method,
    /// Panel pixels.
    pub pixels: usize,
    /// Depth layers of the scene.
    pub layers: usize,
    /// Bytes of the table (0 for the table-free methods).
    pub lut_bytes: usize,
    /// Seconds to build the table.
    pub lut_build_s: f64,
    /// Seconds to render with the table built.
    pub render_s: f64,
    /// Seconds of the whole run (with the PNG once written).
    pub seconds: f64,
    /// The scene's and the system's warnings, and the thin-lens mapping's when many pixels rely on its
    /// compositing assumption.
    pub warnings: Vec<String>,
    /// Files written ([`Report::write`]).
    pub files: Vec<PathBuf>,
    /// The thin-lens renderer's share of pixels under its uncorrelated-coverage assumption (`None` for the
    /// other methods).
    pub thin_lens_mixed_fraction: Option<f64>,
    /// The EIA, `(row, column, RGB)` from the panel's top row (not in the JSON).
    #[serde(skip)]
    pub image: Array3<u8>,
}

/// The share of thin-lens pixels under the compositing assumption above which a render warns.
pub const MIXED_WARNING: f64 = 0.05;

/// The system and the scene of a request.
fn load(system: Option<&str>, scene: Option<&Path>, max_bytes: u64) -> Result<(System, Scene)> {
    let (sys, _) = load_system(system, "paper-real")?;
    let sc = match scene {
        Some(p) => crate::input::load_scene(p, &sys, max_bytes)?.0,
        None => builtin_scene("paper-real", &sys)?,
    };
    Ok((sys, sc))
}

/// What one render gives besides the pixels.
struct Rendered {
    method: Method,
    bytes: usize,
    build_s: f64,
    thin_lens: Option<ThinLensStats>,
}

/// Render once with `method` into `out` (`3 Nx Ny` bytes).
fn render_once(
    method: Method,
    rays: usize,
    sys: &System,
    sc: &Scene,
    cal: &lut::Calibration,
    out: &mut [u8],
    par: Parallelism,
) -> Result<Rendered> {
    let t = Instant::now();
    let (method, bytes, build_s) = match method {
        Method::Auto if cal.rotation == 0.0 => return render_once(Method::Separable, rays, sys, sc, cal, out, par),
        Method::ThinLens => {
            let lut = ThinLensLut::build(sys, &sc.layers, cal).map_err(bad_input)?;
            let build_s = t.elapsed().as_secs_f64();
            let stats = lut.render_with(sc, out, par).map_err(failed)?;
            return Ok(Rendered { method, bytes: lut.bytes(), build_s, thin_lens: Some(stats) });
        }
        Method::ThinLensRays => {
            if !(1..=32).contains(&rays) {
                return Err(bad_input(format!("--rays: expected 1 to 32 rays per axis, got {rays}")));
            }
            thinlens::render_rays_with(sys, sc, cal, rays, out, par).map_err(bad_input)?;
            (method, 0, 0.0)
        }
        Method::Auto | Method::Lut => {
            let lut = Lut::build_with(sys, &sc.layers, cal, par).map_err(bad_input)?;
            let build = t.elapsed().as_secs_f64();
            lut.render_with(sc, out, par).map_err(failed)?;
            (Method::Lut, lut.bytes(), build)
        }
        Method::Separable => {
            let lut = SeparableLut::build(sys, &sc.layers, cal).map_err(bad_input)?;
            let build = t.elapsed().as_secs_f64();
            lut.render_with(sc, out, par).map_err(failed)?;
            (method, lut.bytes(), build)
        }
        Method::Viewpoint => {
            render_viewpoint(sys, sc, cal, out).map_err(bad_input)?;
            (method, 0, 0.0)
        }
    };
    Ok(Rendered { method, bytes, build_s, thin_lens: None })
}

/// Pixels `(Nx, Ny)` as an image array `(Ny, Nx, 3)`.
fn image(nx: usize, ny: usize, pixels: Vec<u8>) -> Result<Array3<u8>> {
    Array3::from_shape_vec((ny, nx, 3), pixels).map_err(failed)
}

/// `--out` of a render must name a `.png` file (checked before any work by the CLI, and by [`Report::write`]).
pub fn check_out(out: &Path) -> Result<()> {
    if out.extension().is_none_or(|e| !e.eq_ignore_ascii_case("png")) {
        return Err(bad_input(format!("--out {}: expected a .png file", out.display())));
    }
    Ok(())
}

/// Render the request's scene once.
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let t0 = Instant::now();
    let (sys, sc) = load(req.system.as_deref(), req.scene.as_deref(), ctx.max_memory)?;
    run_scene_since(req, &sys, &sc, ctx, t0)
}

/// Render a scene built by the caller (from layer arrays, say) on `sys` once; the request's `system` and
/// `scene` are not read. [`run`] is this after loading the request's system and scene.
pub fn run_scene(req: &Request, sys: &System, sc: &Scene, ctx: &Context) -> Result<Report> {
    run_scene_since(req, sys, sc, ctx, Instant::now())
}

/// One layer's image as a caller holds it: `width x height` RGB voxels, row-major, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct LayerImage {
    /// Signed depth from the array (m; negative behind it, as in scene files).
    pub z: f64,
    /// Voxel pitch (m); `None` is the scene files' `auto`: the panel's pixel pitch magnified to the layer,
    /// `pixel_pitch |z| / gap`.
    pub pitch: Option<f64>,
    /// Voxels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// The voxels.
    pub rgb: Vec<[u8; 3]>,
}

/// Render layers the caller holds (from arrays, say) on the request's system (its `scene` is not read):
/// the layers and the scene are built and checked as a scene file's are, then rendered once. `seconds`
/// covers all of it, as [`run`]'s covers loading a scene file. Layer `i`'s errors name `layers[i]`.
pub fn run_layers(req: &Request, layers: Vec<LayerImage>, ctx: &Context) -> Result<Report> {
    let t0 = Instant::now();
    let (sys, _) = load_system(req.system.as_deref(), "paper-real")?;
    let layers = layers
        .into_iter()
        .enumerate()
        .map(|(i, l)| {
            let pitch = l.pitch.unwrap_or(sys.pixel_pitch * l.z.abs() / sys.gap);
            Layer::new(l.z, pitch, l.width, l.height, l.rgb, format!("layers[{i}]")).map_err(bad_input)
        })
        .collect::<Result<Vec<_>>>()?;
    let sc = Scene::new(layers, &sys).map_err(|e| bad_input(format!("layers: {e}")))?;
    run_scene_since(req, &sys, &sc, ctx, t0)
}

fn run_scene_since(req: &Request, sys: &System, sc: &Scene, ctx: &Context, t0: Instant) -> Result<Report> {
    let cal = req.calibration.lut();
    let [nx, ny] = sys.resolution;
    // The EIA and, at most, the full look-up table (the other methods' tables are smaller).
    crate::memory::check("render", nx as u64 * ny as u64 * 3 + sys.lut_bytes(sc.layers.len().max(1)), ctx.max_memory)?;
    let mut out = optics_core::memory::try_filled(nx * ny * 3, 0u8, "render: the frame")?;
    let t = Instant::now();
    let Rendered { method, bytes, build_s, thin_lens } = render_once(req.method, req.rays, sys, sc, &cal, &mut out, ctx.parallelism)?;
    let render_s = t.elapsed().as_secs_f64() - build_s;
    let mut warnings = sc.warnings.clone();
    warnings.extend(sys.warnings());
    if let Some(st) = thin_lens
        && st.mixed_fraction > MIXED_WARNING
    {
        warnings.push(format!(
            "thin-lens: {:.1} % of the pixels see a partly covered layer in front of other content, where compositing assumes uncorrelated coverage (per-ray occlusion: --method thin-lens-rays)",
            100.0 * st.mixed_fraction
        ));
    }
    Ok(Report {
        method,
        pixels: nx * ny,
        layers: sc.layers.len(),
        lut_bytes: bytes,
        lut_build_s: build_s,
        render_s,
        seconds: t0.elapsed().as_secs_f64(),
        warnings,
        files: Vec::new(),
        thin_lens_mixed_fraction: thin_lens.map(|s| s.mixed_fraction),
        image: image(nx, ny, out)?,
    })
}

/// PNG of an `(Ny, Nx, 3)` image.
fn write_png(path: &Path, img: &Array3<u8>) -> Result<()> {
    let (ny, nx, _) = img.dim();
    optics_core::io::write_png_rgb8_bytes(path, nx as u32, ny as u32, img.iter().copied().collect())?;
    Ok(())
}

impl Report {
    /// Write the EIA as the PNG `out` (a `.png` path, its folder created), adding it to `files`; the time
    /// taken is added to `seconds`.
    pub fn write(&mut self, out: &Path) -> Result<Vec<PathBuf>> {
        check_out(out)?;
        let t = Instant::now();
        crate::output::out_parent(out)?;
        write_png(out, &self.image)?;
        self.files = vec![out.to_path_buf()];
        self.seconds += t.elapsed().as_secs_f64();
        Ok(self.files.clone())
    }

    /// The line `metaii render` prints.
    pub fn text(&self) -> String {
        let (ny, nx, _) = self.image.dim();
        format!(
            "rendered {nx} x {ny} pixels, {} layers, by the {} method in {:.3} ms (table {:.2} MB built in {:.3} ms) -> {}",
            self.layers,
            self.method.name(),
            self.render_s * 1e3,
            self.lut_bytes as f64 / 1e6,
            self.lut_build_s * 1e3,
            self.files.first().map_or("(not written)".into(), |p| p.display().to_string())
        )
    }
}

/// A sequence: every scene file of a folder, in name order, rendered by the separable table, rebuilt only when
/// the layer geometry (depths, pitches, sizes) changes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SequenceRequest {
    /// System file (TOML), or a built-in name; `None` is `paper-real`.
    pub system: Option<String>,
    /// The folder of scene files (`*.toml`).
    pub scenes: PathBuf,
    /// Renderer: only [`Method::Auto`] and [`Method::Separable`] (the separable table).
    pub method: Method,
    /// Array position against the panel (no rotation: the separable table).
    pub calibration: Calibration,
}

impl Default for SequenceRequest {
    fn default() -> Self {
        SequenceRequest { system: None, scenes: PathBuf::new(), method: Method::Auto, calibration: Calibration::default() }
    }
}

/// A rendered sequence; serialises to the JSON of `metaii render --scene DIR --json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SequenceReport {
    /// Frames rendered.
    pub frames: usize,
    /// Panel pixels.
    pub pixels: usize,
    /// How often the table was built.
    pub table_builds: usize,
    /// Median seconds of one frame's render.
    pub render_median_s: f64,
    /// Seconds end to end: reading scenes, rendering (and writing the PNGs, once written).
    pub seconds: f64,
    /// Frames per second end to end.
    pub frames_per_s: f64,
    /// The scenes' warnings.
    pub warnings: Vec<String>,
    /// Files written ([`SequenceReport::write`]).
    pub files: Vec<PathBuf>,
    /// Each frame's name (its scene file's stem) and EIA `(row, column, RGB)` (not in the JSON).
    #[serde(skip)]
    pub images: Vec<(String, Array3<u8>)>,
    /// The folder the frames were written to.
    #[serde(skip)]
    pub dir: Option<PathBuf>,
}

/// Render every scene file of a folder (name order) with one table while the layer geometry stays the same.
pub fn run_sequence(req: &SequenceRequest, ctx: &Context) -> Result<SequenceReport> {
    let t0 = Instant::now();
    let (sys, _) = load_system(req.system.as_deref(), "paper-real")?;
    let cal = req.calibration.lut();
    if cal.rotation != 0.0 || !matches!(req.method, Method::Auto | Method::Separable) {
        return Err(bad_input("--scene DIR: sequences use the separable table (--method auto, no --rotation)"));
    }
    let mut scenes: Vec<PathBuf> = std::fs::read_dir(&req.scenes)
        .map_err(|e| bad_input(format!("--scene {}: {e}", req.scenes.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    scenes.sort();
    if scenes.is_empty() {
        return Err(bad_input(format!("--scene {}: expected a folder with scene files (*.toml), found none", req.scenes.display())));
    }
    let [nx, ny] = sys.resolution;
    let mut pixels = optics_core::memory::try_filled(nx * ny * 3, 0u8, "render: the frame")?;
    let (mut table, mut builds, mut render_times, mut images, mut warnings) =
        (None::<SeparableLut>, 0usize, Vec::new(), Vec::new(), Vec::new());
    ctx.progress.begin("render sequence", scenes.len() as u64);
    for path in &scenes {
        let sc = Scene::from_file(path, &sys, ctx.max_memory).map_err(bad_input)?;
        warnings.extend(sc.warnings.iter().cloned());
        if !table.as_ref().is_some_and(|t| t.matches(&sc)) {
            table = Some(SeparableLut::build(&sys, &sc.layers, &cal).map_err(bad_input)?);
            builds += 1;
        }
        let t = Instant::now();
        if let Some(tab) = &table {
            tab.render_with(&sc, &mut pixels, ctx.parallelism).map_err(failed)?;
        }
        render_times.push(t.elapsed().as_secs_f64());
        let name = path.file_stem().map_or("frame".into(), |s| s.to_string_lossy().into_owned());
        images.push((name, image(nx, ny, pixels.clone())?));
        ctx.progress.advance(1);
    }
    ctx.progress.end();
    let seconds = t0.elapsed().as_secs_f64();
    Ok(SequenceReport {
        frames: scenes.len(),
        pixels: nx * ny,
        table_builds: builds,
        render_median_s: median(render_times),
        seconds,
        frames_per_s: scenes.len() as f64 / seconds,
        warnings,
        files: Vec::new(),
        images,
        dir: None,
    })
}

impl SequenceReport {
    /// Write each frame as `NAME.png` into `dir` (created), listing them in `files`; the time taken counts in
    /// `seconds` and `frames_per_s` (end to end).
    pub fn write(&mut self, dir: &Path) -> Result<Vec<PathBuf>> {
        let t = Instant::now();
        let dir = out_dir(dir)?;
        let mut files = Vec::with_capacity(self.images.len());
        for (name, img) in &self.images {
            let out = dir.join(format!("{name}.png"));
            write_png(&out, img)?;
            files.push(out);
        }
        self.files = files;
        self.seconds += t.elapsed().as_secs_f64();
        self.frames_per_s = self.frames as f64 / self.seconds;
        self.dir = Some(dir);
        Ok(self.files.clone())
    }

    /// The line `metaii render --scene DIR` prints.
    pub fn text(&self) -> String {
        format!(
            "rendered {} frames into {} ({} table builds): {:.1} frames/s end to end (reading scenes, rendering, writing PNGs), {:.3} ms median render",
            self.frames,
            self.dir.as_ref().map_or("(not written)".into(), |d| d.display().to_string()),
            self.table_builds,
            self.frames_per_s,
            self.render_median_s * 1e3
        )
    }
}

/// Whether two JSON values are equal, numbers within 1e-12 relative (serde_json's default float parser may
/// read a printed `f64` back one unit in the last place off).
#[cfg(test)]
pub(crate) fn json_close(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    use serde_json::Value::{Array, Number, Object};
    match (a, b) {
        (Number(x), Number(y)) => {
            let (x, y) = (x.as_f64().unwrap_or(f64::NAN), y.as_f64().unwrap_or(f64::NAN));
            x == y || (x - y).abs() <= 1e-12 * x.abs().max(y.abs())
        }
        (Array(x), Array(y)) => x.len() == y.len() && x.iter().zip(y).all(|(x, y)| json_close(x, y)),
        (Object(x), Object(y)) => x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| json_close(v, w))),
        _ => a == b,
    }
}

/// A report serialised, read back and serialised again gives the same JSON.
#[cfg(test)]
pub(crate) fn assert_round_trip<T: Serialize + serde::de::DeserializeOwned>(r: &T) {
    let v = serde_json::to_value(r).unwrap();
    let back: T = serde_json::from_str(&serde_json::to_string(r).unwrap()).unwrap();
    let w = serde_json::to_value(&back).unwrap();
    assert!(json_close(&v, &w), "the JSON round trip changed the report:\n{v}\n{w}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layers_held_in_memory_render_as_their_scene_file_does() {
        let sys = load_system(None, "paper-real").unwrap().0;
        let scene = builtin_scene("paper-real", &sys).unwrap();
        let images: Vec<LayerImage> =
            scene.layers.iter().map(|l| LayerImage { z: l.z, pitch: None, width: l.width, height: l.height, rgb: l.rgb.clone() }).collect();
        let from_file = run(&Request::default(), &Context::new()).unwrap();
        let held = run_layers(&Request::default(), images.clone(), &Context::sequential()).unwrap();
        assert_eq!(held.image, from_file.image);
        let mut bad = images;
        bad[1].z = 0.0;
        let e = run_layers(&Request::default(), bad, &Context::new()).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("layers[1]: z: expected a finite non-zero depth"), "{e}");
    }
    use crate::input::test_data::data_path;

    fn paper(method: Method) -> Request {
        Request { method, scene: Some(data_path("scenes/paper-real.toml")), ..Request::default() }
    }

    #[test]
    fn the_table_methods_equal_the_viewpoint_reference_on_the_paper_scene() {
        let ctx = Context::new();
        let sep = run(&paper(Method::Auto), &ctx).unwrap();
        assert_eq!((sep.method, sep.pixels, sep.layers, sep.lut_bytes), (Method::Separable, 160_000, 2, 106_368));
        let full = run(&paper(Method::Lut), &ctx).unwrap();
        let view = run(&paper(Method::Viewpoint), &ctx).unwrap();
        assert!(sep.image == full.image && full.image == view.image, "the renderers disagree");
        assert!(sep.image.iter().any(|&v| v != 0), "nothing lit");
        // The full table holds one u32 per pixel per layer (the system's LUT size, Sec. 3 of the paper).
        assert_eq!(full.lut_bytes, 400 * 400 * 2 * 4);
        // A rotated array needs the full table; `auto` takes it.
        let rot = Request { calibration: Calibration { rotation: 0.2f64.to_radians(), ..Calibration::default() }, ..paper(Method::Auto) };
        assert_eq!(run(&rot, &ctx).unwrap().method, Method::Lut);
        // The default request is the paper's built-in scene.
        assert_eq!(run(&Request::default(), &ctx).unwrap().image, sep.image);
    }

    #[test]
    fn one_thread_and_the_pool_give_the_same_report() {
        for method in [Method::Separable, Method::Lut, Method::ThinLens] {
            let a = run(&paper(method), &Context::sequential()).unwrap();
            let b = run(&paper(method), &Context::new()).unwrap();
            assert!(a.image == b.image, "{method:?}: the image depends on the parallelism");
            assert_eq!(
                (a.method, a.lut_bytes, a.thin_lens_mixed_fraction, &a.warnings),
                (b.method, b.lut_bytes, b.thin_lens_mixed_fraction, &b.warnings)
            );
        }
        let rays = Request { rays: 1, ..paper(Method::ThinLensRays) };
        assert_eq!(run(&rays, &Context::sequential()).unwrap().image, run(&rays, &Context::new()).unwrap().image);
    }

    #[test]
    fn bad_input_is_refused_as_input() {
        let ctx = Context::sequential();
        let e = run(&Request { rays: 0, ..paper(Method::ThinLensRays) }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string() == "--rays: expected 1 to 32 rays per axis, got 0", "{e}");
        let e = run(&Request { scene: Some("no/such.toml".into()), ..Request::default() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().contains("no/such.toml"), "{e}");
        let e = run(&Request { calibration: Calibration { rotation: 0.1, ..Calibration::default() }, ..paper(Method::Separable) }, &ctx)
            .unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("calibration.rotation:"), "{e}");
        let e = check_out(Path::new("eia.jpg")).unwrap_err();
        assert!(e.is_input() && e.to_string() == "--out eia.jpg: expected a .png file", "{e}");
        let e = run_sequence(&SequenceRequest { scenes: data_path("scenes"), method: Method::Lut, ..SequenceRequest::default() }, &ctx)
            .unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--scene DIR: sequences use the separable table"), "{e}");
    }

    #[test]
    fn the_reports_round_trip_through_json_and_write_their_files() {
        let mut r = run(&paper(Method::ThinLens), &Context::new()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("a/eia.png");
        assert_eq!(r.write(&out).unwrap(), vec![out.clone()]);
        assert!(out.is_file() && r.text().ends_with(&out.display().to_string()));
        let v = serde_json::to_value(&r).unwrap();
        assert_eq!(v["method"], "thin-lens");
        assert!(v["thin_lens_mixed_fraction"].as_f64().is_some() && v.get("image").is_none());
        assert_round_trip(&r);
        // A sequence of two frames of the same geometry builds one table.
        let frames = dir.path().join("frames");
        std::fs::create_dir(&frames).unwrap();
        let scene = std::fs::read_to_string(data_path("scenes/paper-real.toml")).unwrap();
        let base = data_path("scenes").canonicalize().unwrap();
        let scene = scene.replace("image = \"", &format!("image = \"{}/", base.display()));
        for name in ["f0", "f1"] {
            std::fs::write(frames.join(format!("{name}.toml")), &scene).unwrap();
        }
        let mut s = run_sequence(&SequenceRequest { scenes: frames, ..SequenceRequest::default() }, &Context::new()).unwrap();
        assert_eq!((s.frames, s.table_builds), (2, 1));
        let sep = run(&paper(Method::Separable), &Context::new()).unwrap();
        assert!(s.images.iter().all(|(_, img)| *img == sep.image), "a sequence frame differs from the single render");
        s.write(&dir.path().join("seq")).unwrap();
        assert!(dir.path().join("seq/f1.png").is_file() && s.files.len() == 2);
        assert_round_trip(&s);
    }
}
