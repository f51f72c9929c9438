//! `metaii render` and `metaii bench render`: elemental image arrays by the voxel-pixel look-up table.

use crate::bad_input;
use crate::inputs::{load_system, print_json, quantity};
use anyhow::Result;
use ii_render::lut::{Calibration, Kernel, Lut, Parallelism, SeparableLut, render_viewpoint};
use ii_render::scene::Scene;
use ii_render::system::System;
use ii_render::thinlens::{self, ThinLensLut, ThinLensStats};
use optics_core::units::Dimension;
use serde_json::json;
use std::path::{Path, PathBuf};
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
        let len = |flag: &str, v: &Option<String>| {
            v.as_deref().map(|t| quantity(flag, t, Dimension::Length)).transpose().map(|v| v.unwrap_or(0.0))
        };
        Ok(Calibration {
            shift: (len("--shift-x", &self.shift_x)?, len("--shift-y", &self.shift_y)?),
            rotation: self.rotation.as_deref().map(|t| quantity("--rotation", t, Dimension::Angle)).transpose()?.unwrap_or(0.0),
            lens_offsets: Vec::new(),
        })
    }
}

/// Arguments of `metaii render`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// System file (TOML), or a built-in name (paper-real, paper-ar).
    #[arg(long)]
    pub system: String,
    /// Scene file (TOML with [[layer]] or [rgbd] entries), or a folder of them: a sequence, rendered in name
    /// order into the folder `--out`, with the throughput reported.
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

/// Arguments of `metaii bench render`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// System file (TOML), or a built-in name.
    #[arg(long, default_value = "paper-real")]
    pub system: String,
    /// Scene file.
    #[arg(long, default_value = "data/scenes/bench8.toml")]
    pub scene: PathBuf,
    /// Timed frames per renderer (the viewpoint reference runs at most 20).
    #[arg(long, default_value_t = 200)]
    pub frames: usize,
    #[command(flatten)]
    pub cal: CalArgs,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

fn load(system: &str, scene: &Path) -> Result<(System, Scene)> {
    let (sys, _) = load_system(Some(system), "paper-real")?;
    let sc = Scene::from_file(scene, &sys).map_err(bad_input)?;
    Ok((sys, sc))
}

/// The share of thin-lens pixels under the compositing assumption above which `metaii render` warns.
const MIXED_WARNING: f64 = 0.05;

/// What one render reports.
struct Rendered {
    method: &'static str,
    bytes: usize,
    build_s: f64,
    /// The thin-lens renderer's count of pixels under its compositing assumption.
    thin_lens: Option<ThinLensStats>,
}

/// Render once with the chosen method.
fn render_with(method: Method, rays: usize, sys: &System, sc: &Scene, cal: &Calibration, out: &mut [u8]) -> Result<Rendered> {
    let t = Instant::now();
    let (method, bytes, build_s) = match method {
        Method::Auto if cal.rotation == 0.0 => return render_with(Method::Separable, rays, sys, sc, cal, out),
        Method::ThinLens => {
            let lut = ThinLensLut::build(sys, &sc.layers, cal).map_err(bad_input)?;
            let build_s = t.elapsed().as_secs_f64();
            let stats = lut.render(sc, out)?;
            return Ok(Rendered { method: "thin-lens", bytes: lut.bytes(), build_s, thin_lens: Some(stats) });
        }
        Method::ThinLensRays => {
            if !(1..=32).contains(&rays) {
                return Err(bad_input(format!("--rays: expected 1 to 32 rays per axis, got {rays}")));
            }
            thinlens::render_rays(sys, sc, cal, rays, out).map_err(bad_input)?;
            ("thin-lens-rays", 0, 0.0)
        }
        Method::Auto | Method::Lut => {
            let lut = Lut::build(sys, &sc.layers, cal).map_err(bad_input)?;
            let build = t.elapsed().as_secs_f64();
            lut.render(sc, out)?;
            ("lut", lut.bytes(), build)
        }
        Method::Separable => {
            let lut = SeparableLut::build(sys, &sc.layers, cal).map_err(bad_input)?;
            let build = t.elapsed().as_secs_f64();
            lut.render(sc, out)?;
            ("separable", lut.bytes(), build)
        }
        Method::Viewpoint => {
            render_viewpoint(sys, sc, cal, out).map_err(bad_input)?;
            ("viewpoint", 0, 0.0)
        }
    };
    Ok(Rendered { method, bytes, build_s, thin_lens: None })
}

/// Run `metaii render`.
pub fn run(a: Args) -> Result<()> {
    if a.scene.is_dir() {
        return sequence(a);
    }
    let t0 = Instant::now();
    if a.out.extension().is_none_or(|e| !e.eq_ignore_ascii_case("png")) {
        return Err(bad_input(format!("--out {}: expected a .png file", a.out.display())));
    }
    let (sys, sc) = load(&a.system, &a.scene)?;
    let cal = a.cal.calibration()?;
    let [nx, ny] = sys.resolution;
    let mut out = vec![0u8; nx * ny * 3];
    let t = Instant::now();
    let Rendered { method, bytes, build_s: build, thin_lens } = render_with(a.method, a.rays, &sys, &sc, &cal, &mut out)?;
    let render_s = t.elapsed().as_secs_f64() - build;
    crate::inputs::out_parent(&a.out)?;
    optics_core::io::write_png_rgb8_bytes(&a.out, nx as u32, ny as u32, out)?;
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
    let v = json!({
        "method": method, "pixels": nx * ny, "layers": sc.layers.len(), "lut_bytes": bytes, "lut_build_s": build,
        "render_s": render_s, "seconds": t0.elapsed().as_secs_f64(), "warnings": warnings, "files": [a.out],
        "thin_lens_mixed_fraction": thin_lens.map(|s| s.mixed_fraction),
    });
    crate::inputs::finish(a.json, &v, &warnings, || {
        format!(
            "rendered {nx} x {ny} pixels, {} layers, by the {method} method in {:.3} ms (table {:.2} MB built in {:.3} ms) -> {}",
            sc.layers.len(),
            render_s * 1e3,
            bytes as f64 / 1e6,
            build * 1e3,
            a.out.display()
        )
    })
}

/// Median of seconds (the middle value, or the mean of the two middle ones).
pub(crate) fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { (v[n / 2 - 1] + v[n / 2]) / 2.0 }
}

/// Median seconds of `n` timed calls of `f`, after `warmup` untimed ones.
pub(crate) fn median_seconds(warmup: usize, n: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    for _ in 0..warmup {
        f()?;
    }
    let mut t = Vec::with_capacity(n);
    for _ in 0..n {
        let s = Instant::now();
        f()?;
        t.push(s.elapsed().as_secs_f64());
    }
    Ok(median(t))
}

/// Run `metaii bench render`.
pub fn bench(a: BenchArgs) -> Result<()> {
    if a.frames == 0 {
        return Err(bad_input("--frames: expected at least 1"));
    }
    let (sys, sc) = load(&a.system, &a.scene)?;
    let cal = a.cal.calibration()?;
    let [nx, ny] = sys.resolution;
    let n = nx * ny * 3;
    let t = Instant::now();
    let lut = Lut::build(&sys, &sc.layers, &cal).map_err(bad_input)?;
    let lut_build_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let sep = (cal.rotation == 0.0).then(|| SeparableLut::build(&sys, &sc.layers, &cal)).transpose().map_err(bad_input)?;
    let sep_build_s = t.elapsed().as_secs_f64();
    let mut out = vec![0u8; n];
    let lut_s = median_seconds(1, a.frames, || Ok(lut.render(&sc, &mut out)?))?;
    let lut_img = out.clone();
    // The separable plan three ways: from a pool thread (a render loop run inside the pool, where the
    // calling thread works while the other wakes: the headline), from outside the pool (each frame waits on
    // pool wake-ups), and on one thread, by every paint kernel this CPU runs (there the kernel, not waking
    // threads, is the cost); the one-thread figure is the default kernel's.
    let mut sep_equal = true;
    let mut kernels = serde_json::Map::new();
    let (sep_s, outside_s, sequential_s) = match &sep {
        Some(s) => {
            let inside = rayon::scope(|_| median_seconds(1, a.frames, || Ok(s.render(&sc, &mut out)?)))?;
            sep_equal &= out == lut_img;
            let outside = median_seconds(1, a.frames, || Ok(s.render(&sc, &mut out)?))?;
            sep_equal &= out == lut_img;
            let mut seq = None;
            for k in Kernel::available() {
                let t = median_seconds(1, a.frames, || Ok(s.render_kernel(&sc, &mut out, Parallelism::Sequential, k)?))?;
                sep_equal &= out == lut_img;
                kernels.insert(k.name().into(), json!(t));
                if k == SeparableLut::kernel() {
                    seq = Some(t);
                }
            }
            (Some(inside), Some(outside), seq)
        }
        None => (None, None, None),
    };
    let ref_frames = a.frames.clamp(1, 20);
    let reference_s = median_seconds(1, ref_frames, || Ok(render_viewpoint(&sys, &sc, &cal, &mut out)?))?;
    let ref_equal = out == lut_img;
    // The floor: writing the output once (a memcpy of its size), in the same run.
    let src = vec![1u8; n];
    let copy_s = median_seconds(1, a.frames, || {
        out.copy_from_slice(&src);
        std::hint::black_box(&out);
        Ok(())
    })?;
    let best = sep_s.unwrap_or(lut_s);
    let v = json!({
        "system": a.system, "scene": a.scene, "pixels": nx * ny, "layers": sc.layers.len(), "frames": a.frames,
        "median_frame_s": best,
        "method": if sep_s.is_some() { "separable" } else { "lut" },
        "lut_median_frame_s": lut_s, "separable_median_frame_s": sep_s,
        "separable_outside_pool_median_frame_s": outside_s, "separable_sequential_median_frame_s": sequential_s,
        "kernel": SeparableLut::kernel().name(), "kernel_sequential_median_frame_s": kernels,
        "lut_build_s": lut_build_s, "lut_bytes": lut.bytes(),
        "separable_build_s": sep.as_ref().map(|_| sep_build_s), "separable_bytes": sep.as_ref().map(|s| s.bytes()),
        "reference_median_frame_s": reference_s, "reference_frames": ref_frames,
        "speedup_vs_reference": reference_s / best,
        "speedup_vs_reference_one_thread": sequential_s.map(|t| reference_s / t),
        "output_copy_s": copy_s, "output_bytes": n,
        "identical_to_reference": ref_equal && sep_equal,
        "threads": rayon::current_num_threads(),
    });
    if !(ref_equal && sep_equal) {
        return Err(anyhow::anyhow!("renderers disagree with the viewpoint reference on this scene (a bug: please report it)"));
    }
    if a.json {
        print_json(&v)
    } else {
        println!(
            "{nx} x {ny} pixels, {} layers: {:.4} ms/frame ({}, {} kernel; {:.4} ms from outside the pool, {:.4} ms on one thread), full LUT {:.4} ms, viewpoint reference {:.3} ms ({:.0}x); output copy floor {:.4} ms",
            sc.layers.len(),
            best * 1e3,
            v["method"].as_str().unwrap_or(""),
            SeparableLut::kernel().name(),
            outside_s.unwrap_or(f64::NAN) * 1e3,
            sequential_s.unwrap_or(f64::NAN) * 1e3,
            lut_s * 1e3,
            reference_s * 1e3,
            reference_s / best,
            copy_s * 1e3
        );
        Ok(())
    }
}

/// Render every scene file of a folder (name order) with one table while the layer geometry stays the same.
fn sequence(a: Args) -> Result<()> {
    let t0 = Instant::now();
    let (sys, _) = load_system(Some(&a.system), "paper-real")?;
    let cal = a.cal.calibration()?;
    if cal.rotation != 0.0 || !matches!(a.method, Method::Auto | Method::Separable) {
        return Err(bad_input("--scene DIR: sequences use the separable table (--method auto, no --rotation)"));
    }
    let mut scenes: Vec<PathBuf> = std::fs::read_dir(&a.scene)
        .map_err(|e| bad_input(format!("--scene {}: {e}", a.scene.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    scenes.sort();
    if scenes.is_empty() {
        return Err(bad_input(format!("--scene {}: expected a folder with scene files (*.toml), found none", a.scene.display())));
    }
    let dir = crate::inputs::out_dir(&a.out)?;
    let [nx, ny] = sys.resolution;
    let mut pixels = vec![0u8; nx * ny * 3];
    let (mut table, mut builds, mut render_times, mut files, mut warnings) =
        (None::<SeparableLut>, 0usize, Vec::new(), Vec::new(), Vec::new());
    for path in &scenes {
        let sc = Scene::from_file(path, &sys).map_err(bad_input)?;
        warnings.extend(sc.warnings.iter().cloned());
        if !table.as_ref().is_some_and(|t| t.matches(&sc)) {
            table = Some(SeparableLut::build(&sys, &sc.layers, &cal).map_err(bad_input)?);
            builds += 1;
        }
        let t = Instant::now();
        if let Some(tab) = &table {
            tab.render(&sc, &mut pixels)?;
        }
        render_times.push(t.elapsed().as_secs_f64());
        let out = dir.join(format!("{}.png", path.file_stem().map_or("frame".into(), |s| s.to_string_lossy().into_owned())));
        optics_core::io::write_png_rgb8_bytes(&out, nx as u32, ny as u32, pixels.clone())?;
        files.push(out);
    }
    let seconds = t0.elapsed().as_secs_f64();
    let v = json!({
        "frames": scenes.len(), "pixels": nx * ny, "table_builds": builds,
        "render_median_s": median(render_times), "seconds": seconds, "frames_per_s": scenes.len() as f64 / seconds,
        "warnings": warnings, "files": files,
    });
    if a.json {
        print_json(&v)
    } else {
        println!(
            "rendered {} frames into {} ({} table builds): {:.1} frames/s end to end (reading scenes, rendering, writing PNGs), {:.3} ms median render",
            scenes.len(),
            dir.display(),
            builds,
            scenes.len() as f64 / seconds,
            v["render_median_s"].as_f64().unwrap_or(0.0) * 1e3
        );
        Ok(())
    }
}
