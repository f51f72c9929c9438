//! `metaii study ...`: accuracy-against-time studies that write tables and charts into docs/.

use crate::inputs::{out_dir, print_json, write_json};
use anyhow::Result;
use metaii_api::Context;
use metaii_api::study::propagation as prop_study;
use optics_core::plot::{LineChart, Series};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::time::Instant;

/// What to study.
#[derive(clap::Subcommand, Debug)]
pub enum What {
    /// Propagation methods on the paper's lens: error of the x cut against Rayleigh-Sommerfeld, and time.
    Propagation(PropArgs),
    /// EIA rendering of continuous-depth (RGB-D) scenes: PSNR against the ray-traced reference, and frame
    /// time, for 1-64 layers by the look-up table and the viewpoint method, and for ray tracing itself.
    Render(RenderArgs),
    /// Retinal images: error against a converged ray-sampled eye and time, for the fast method and the
    /// reference at several ray counts, and the fast method's failure regions (view angle, pupil clipping).
    View(crate::view_study::StudyArgs),
    /// RCWA on the paper's cell: phase and T00 error against retained orders and solve time for Laurent's
    /// and Li's rules, against the converged value extrapolated from Li's sequence.
    Rcwa(crate::rcwa_study::StudyArgs),
}

/// Arguments of `metaii study render`.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Output directory (the committed charts live in docs/render/).
    #[arg(long, default_value = "out/study-render")]
    pub out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `metaii study propagation`.
#[derive(clap::Args, Debug)]
pub struct PropArgs {
    /// Output directory (the committed charts live in docs/propagation/).
    #[arg(long, default_value = "out/study-propagation")]
    pub out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Print the planner's reasoning for each distance (always in the JSON as `plans`).
    #[arg(long)]
    pub explain: bool,
}

/// Run a study.
pub fn run(w: What) -> Result<()> {
    match w {
        What::Propagation(a) => propagation(a),
        What::Render(a) => render(a),
        What::View(a) => crate::view_study::study(a),
        What::Rcwa(a) => crate::rcwa_study::study(a),
    }
}

impl PropArgs {
    /// The library request these flags ask for (the paper's seven distances).
    pub fn request(&self) -> prop_study::Request {
        prop_study::Request::default()
    }
}

fn propagation(a: PropArgs) -> Result<()> {
    let dir = out_dir(&a.out)?;
    let bar = crate::progress::Bar::new(!a.json);
    let mut r = prop_study::run(&a.request(), &Context { parallelism: optics_core::fft::Parallelism::Rayon, progress: &bar })?;
    r.write(&dir)?;
    if a.json {
        print_json(&r)
    } else {
        print!("{}", r.text_explained(a.explain));
        Ok(())
    }
}

/// Rays per axis of the thin-lens reference the study scores against (8^4 = 4096 rays per pixel).
const THIN_LENS_REFERENCE_RAYS: usize = 8;

/// Layers of the patches scene the thin-lens section studies.
const THIN_LENS_LAYERS: usize = 8;

/// The pinhole table's render of the patches scene at [`THIN_LENS_LAYERS`] layers, from the layer sweep: the
/// scene, the image and its frame time.
type PinholeRender = (ii_render::scene::Scene, Vec<u8>, f64);

/// The thin-lens mapping on the patches scene at 8 layers: the fast renderer and the ray-sampled reference at
/// 1-4 rays per axis, scored against the reference at [`THIN_LENS_REFERENCE_RAYS`], with the pinhole table
/// (`pinhole`, the layer sweep's render of the same scene) beside them: how far the chief-ray picture is from
/// the beam the display really sends.
fn thin_lens_study(
    sys: &ii_render::system::System,
    pinhole: &PinholeRender,
    dir: &std::path::Path,
    files: &mut Vec<PathBuf>,
) -> Result<Value> {
    use crate::render::median_seconds;
    use ii_render::lut::Calibration;
    use ii_render::metrics::{psnr, ssim};
    use ii_render::thinlens::{ThinLensLut, render_rays};
    let [nx, ny] = sys.resolution;
    let n = nx * ny * 3;
    let cal = Calibration::default();
    let (sc, pin, pin_s) = (&pinhole.0, &pinhole.1, pinhole.2);
    let t = Instant::now();
    let mut truth = vec![0u8; n];
    render_rays(sys, sc, &cal, THIN_LENS_REFERENCE_RAYS, &mut truth)?;
    let truth_s = t.elapsed().as_secs_f64();
    let score = |img: &[u8]| -> Result<(f64, f64)> {
        Ok((psnr(img, &truth), ssim(img, &truth, nx, ny).ok_or_else(|| anyhow::anyhow!("SSIM needs at least 11 x 11 pixels"))?))
    };
    let mut rows = Vec::new();
    let mut ray_pts = Vec::new();
    for s in [1usize, 2, 4] {
        let mut out = vec![0u8; n];
        let t = Instant::now();
        render_rays(sys, sc, &cal, s, &mut out)?;
        let frame_s = t.elapsed().as_secs_f64();
        let (q, sq) = score(&out)?;
        ray_pts.push((frame_s, q));
        rows.push(json!({"method": "thin-lens-rays", "rays_per_axis": s, "psnr_db": q, "ssim": sq, "frame_s": frame_s}));
    }
    let table = ThinLensLut::build(sys, &sc.layers, &cal)?;
    let mut fast = vec![0u8; n];
    let mut mask = vec![false; nx * ny];
    let stats = table.render_with_mask(sc, &mut fast, &mut mask)?;
    let fast_s = median_seconds(1, 5, || Ok(table.render(sc, &mut fast).map(|_| ())?))?;
    let (q, sq) = score(&fast)?;
    // PSNR apart on the pixels under the compositing assumption and on the rest, which differ from the
    // reference only by its own sampling noise.
    let part = |flagged: bool| {
        let pick =
            |img: &[u8]| -> Vec<u8> { (0..nx * ny).filter(|&i| mask[i] == flagged).flat_map(|i| img[3 * i..3 * i + 3].to_vec()).collect() };
        let (a, b) = (pick(&fast), pick(&truth));
        (!a.is_empty()).then(|| psnr(&a, &b))
    };
    rows.push(json!({"method": "thin-lens", "psnr_db": q, "ssim": sq, "frame_s": fast_s, "table_bytes": table.bytes(),
        "mixed_fraction": stats.mixed_fraction, "psnr_unflagged_db": part(false), "psnr_flagged_db": part(true)}));
    let fast_pt = (fast_s, q);
    let (qp, sqp) = score(pin)?;
    rows.push(json!({"method": "pinhole-lut", "psnr_db": qp, "ssim": sqp, "frame_s": pin_s}));
    let chart = LineChart::new(
        format!("Thin-lens EIA against the {THIN_LENS_REFERENCE_RAYS}^4-ray reference (patches, {THIN_LENS_LAYERS} layers, 400 x 400)"),
        "frame time (s)",
        "PSNR against the ray-sampled thin-lens reference (dB)",
    )
    .log(true, false)
    .ranges(None, {
        let ys = ray_pts.iter().map(|p| p.1).chain([fast_pt.1, qp]);
        let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
        // Headroom above the data for the legend.
        Some((lo - 2.0, hi + 8.0))
    })
    .with(Series::line_points("ray-sampled reference, 1, 2, 4 rays per axis", ray_pts))
    .with(Series::points("thin-lens table (beam footprints, front-to-back)", vec![fast_pt]))
    .with(Series::points("pinhole table (chief rays)", vec![(pin_s, qp)]));
    files.extend(chart.save(&dir.join("thin-lens-psnr-vs-time"))?);
    let retina = prefilter_on_the_retina(sys, dir, files)?;
    Ok(
        json!({"scene": "patches", "layers": 8, "reference_rays_per_axis": THIN_LENS_REFERENCE_RAYS, "reference_s": truth_s, "rows": rows, "retina": retina}),
    )
}

/// Depths of the prefilter experiment, relative to the central depth plane.
const PREFILTER_OFFSETS: [f64; 4] = [0.0, -10e-3, -40e-3, -100e-3];

/// Does the thin-lens prefilter change what the eye sees? The paper's "D" alone at depths from the central
/// depth plane to 100 mm behind it, at the automatic pitch (the same angular size), rendered by the pinhole
/// and the thin-lens tables and seen by the system's eye accommodated on it (`ii_view`'s fast method with the
/// wave kernel). Each retinal image is scored against what a pinhole eye sees of the layer itself: the shape
/// error (relative L2 after the best brightness scale, so the display's efficiency does not count) and the
/// sharpness (gradient energy against the ideal's, as in the focus-cue experiment).
fn prefilter_on_the_retina(sys: &ii_render::system::System, dir: &std::path::Path, files: &mut Vec<PathBuf>) -> Result<Value> {
    use ii_render::lut::{Calibration, SeparableLut};
    use ii_render::scene::{Layer, Scene};
    use ii_render::system::DepthPlane;
    use ii_render::thinlens::ThinLensLut;
    use ii_view::eye::Eye;
    use ii_view::focus::GLYPH_MARGIN;
    use ii_view::image::{ViewOptions, Viewer};
    use ii_view::metrics::{Window, gradient_energy, ideal_image};
    use optics_core::plot::{Colormap, HeatmapGrid, Origin};
    let DepthPlane::Finite { z: cdp } = sys.central_depth_plane() else {
        anyhow::bail!("the prefilter study needs a finite central depth plane")
    };
    let glyphs = Scene::from_file(&crate::inputs::data_path("scenes/paper-real.toml"), sys)?.layers;
    let d = glyphs.last().ok_or_else(|| anyhow::anyhow!("the paper's scene has no layers"))?;
    let opts = ViewOptions::default_for(sys)?;
    let n = sys.resolution[0] * sys.resolution[1] * 3;
    // Relative L2 of `a` against `b` inside the glyph's window (the repeated images through neighbouring
    // lenses lie outside it), after scaling `a` by the least-squares factor.
    let shape_error = |a: &ndarray::Array2<f64>, b: &ndarray::Array2<f64>, w: Window| {
        let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
        for r in w.r0..w.r1 {
            for c in w.c0..w.c1 {
                let (p, q) = (a[[r, c]], b[[r, c]]);
                (ab, aa, bb) = (ab + p * q, aa + p * p, bb + q * q);
            }
        }
        if aa > 0.0 && bb > 0.0 { (1.0 - ab * ab / (aa * bb)).max(0.0).sqrt() } else { 1.0 }
    };
    let (mut rows, mut panels) = (Vec::new(), Vec::new());
    for dz in PREFILTER_OFFSETS {
        let z = cdp + dz;
        let layer = Layer::new(z, sys.pixel_pitch * z.abs() / sys.gap, d.width, d.height, d.rgb.clone(), "D")?;
        let sc = Scene::new(vec![layer.clone()], sys)?;
        let mut pin = vec![0u8; n];
        SeparableLut::build(sys, &sc.layers, &Calibration::default())?.render(&sc, &mut pin)?;
        let mut thin = vec![0u8; n];
        ThinLensLut::build(sys, &sc.layers, &Calibration::default())?.render(&sc, &mut thin)?;
        let eye = Eye::of_system(sys, z);
        let mut viewer = Viewer::new(sys, &eye, &opts)?;
        let ideal = ideal_image(&layer, &eye, &opts.retina);
        let win = Window::around(&ideal, 0.0, GLYPH_MARGIN).unwrap_or_else(|| Window::all(&ideal));
        let g_ideal = gradient_energy(&ideal, opts.retina.pitch, win);
        // `0.0 - dz`, not `-dz`: no "-0 mm" in labels.
        let behind = 0.0 - dz;
        let mut row = json!({"z_m": z, "behind_cdp_m": behind});
        for (name, eia) in [("pinhole", &pin), ("thin_lens", &thin)] {
            let img = viewer.image(eia)?.luminance();
            row[format!("{name}_shape_error")] = json!(shape_error(&img, &ideal, win));
            row[format!("{name}_sharpness")] = json!(gradient_energy(&img, opts.retina.pitch, win) / g_ideal);
            panels.push((format!("{} table, D {:.0} mm behind the CDP", name.replace('_', "-"), behind * 1e3), img));
        }
        rows.push(row);
    }
    let half = opts.retina.half_field().to_degrees();
    let max = panels.iter().flat_map(|(_, p)| p.iter()).fold(0.0f64, |m, &v| m.max(v)).max(1e-12);
    let sheet = HeatmapGrid {
        title: format!("Retinal images of the \"D\", eye accommodated on it ({}, pupil {:.1} mm)", sys.name, sys.pupil_diameter * 1e3),
        panels,
        columns: 2,
        x_extent: (-half, half),
        y_extent: (-half, half),
        origin: Origin::Upper,
        x_label: "camera angle x (deg)".into(),
        y_label: "camera angle y (deg)".into(),
        value_label: "retinal irradiance, channels summed (white layer in focus = 3)".into(),
        colormap: Colormap::Gray,
        value_range: (0.0, max),
        size: (1280, 500 * PREFILTER_OFFSETS.len() as u32 + 120),
    };
    files.extend(sheet.save(&dir.join("thin-lens-retina"))?);
    Ok(json!(rows))
}

fn render(a: RenderArgs) -> Result<()> {
    use crate::render::median_seconds;
    use ii_render::lut::{Calibration, SeparableLut, render_viewpoint};
    use ii_render::metrics::{psnr, ssim};
    use ii_render::raytrace::render_rgbd;
    use ii_render::scene::{Scene, synthetic};
    let t0 = Instant::now();
    let dir = out_dir(&a.out)?;
    let (sys, _) = crate::inputs::load_system(Some("paper-real"), "paper-real")?;
    let [nx, ny] = sys.resolution;
    let n = nx * ny * 3;
    let counts = [1usize, 2, 4, 8, 16, 32, 64];
    let mut rows = Vec::new();
    let mut files = Vec::new();
    let mut psnr_chart =
        LineChart::new("EIA accuracy against layer count (paper real mode, 400 x 400)", "depth layers", "PSNR against ray tracing (dB)")
            .log(true, false);
    let mut time_chart =
        LineChart::new("EIA accuracy against frame time (paper real mode, 400 x 400)", "frame time (s)", "PSNR against ray tracing (dB)")
            .log(true, false);
    let mut ssim_chart = LineChart::new(
        "EIA structural similarity against layer count (paper real mode, 400 x 400)",
        "depth layers",
        "SSIM against ray tracing (Wang et al. 2004; 1 = identical)",
    )
    .log(true, false);
    let mut pinhole: Option<PinholeRender> = None;
    for (name, scene) in [("patches", synthetic::patches(&sys)), ("tilted", synthetic::tilted(&sys))] {
        let mut exact = vec![0u8; n];
        let rt = median_seconds(3, 3, || Ok(render_rgbd(&sys, &scene, &mut exact)?))?;
        rows.push(
            json!({"scene": name, "method": "ray-tracing", "layers": Value::Null, "psnr_db": Value::Null, "ssim": Value::Null, "frame_s": rt, "prepare_s": 0.0}),
        );
        let (mut lut_pts, mut view_pts, mut by_layers, mut ssim_pts) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for &k in &counts {
            let tp = Instant::now();
            let sc = Scene::new(scene.to_layers(k, &sys)?, &sys)?;
            let table = SeparableLut::build(&sys, &sc.layers, &Calibration::default())?;
            let prepare = tp.elapsed().as_secs_f64();
            let mut out = vec![0u8; n];
            // From a pool thread, as `metaii bench render` times its headline.
            let lut_s = rayon::scope(|_| median_seconds(3, 50, || Ok(table.render(&sc, &mut out)?)))?;
            let q = psnr(&out, &exact);
            let sq = ssim(&out, &exact, nx, ny).ok_or_else(|| anyhow::anyhow!("SSIM needs at least 11 x 11 pixels"))?;
            let mut view = vec![0u8; n];
            let view_s = median_seconds(3, 3, || Ok(render_viewpoint(&sys, &sc, &Calibration::default(), &mut view)?))?;
            anyhow::ensure!(view == out, "the viewpoint and look-up-table renders differ on {name} with {k} layers (a bug)");
            rows.push(
                json!({"scene": name, "method": "lut", "layers": k, "psnr_db": q, "ssim": sq, "frame_s": lut_s, "prepare_s": prepare}),
            );
            rows.push(
                json!({"scene": name, "method": "viewpoint", "layers": k, "psnr_db": q, "ssim": sq, "frame_s": view_s, "prepare_s": 0.0}),
            );
            ssim_pts.push((k as f64, sq));
            lut_pts.push((lut_s, q));
            view_pts.push((view_s, q));
            by_layers.push((k as f64, q));
            if name == "patches" && k == THIN_LENS_LAYERS {
                pinhole = Some((sc, out, lut_s));
            }
        }
        psnr_chart = psnr_chart.with(Series::line_points(format!("{name} (LUT = viewpoint, identical pixels)"), by_layers));
        ssim_chart = ssim_chart.with(Series::line_points(format!("{name} (LUT = viewpoint, identical pixels)"), ssim_pts));
        time_chart = time_chart
            .with(Series::line_points(format!("{name}: look-up table, 1-64 layers"), lut_pts))
            .with(Series::line_points(format!("{name}: viewpoint method, 1-64 layers"), view_pts))
            .with(Series::dashed(format!("{name}: ray tracing's frame time (the exact reference)"), vec![(rt, 10.0), (rt, 25.0)]));
    }
    files.extend(psnr_chart.save(&dir.join("psnr-vs-layers"))?);
    files.extend(time_chart.save(&dir.join("psnr-vs-time"))?);
    files.extend(ssim_chart.save(&dir.join("ssim-vs-layers"))?);
    let pinhole = pinhole.ok_or_else(|| anyhow::anyhow!("the layer sweep has no {THIN_LENS_LAYERS}-layer patches render"))?;
    let thin_lens = thin_lens_study(&sys, &pinhole, &dir, &mut files)?;
    let v = json!({ "system": "paper-real", "pixels": nx * ny, "rows": rows, "thin_lens": thin_lens, "files": files, "seconds": t0.elapsed().as_secs_f64() });
    write_json(&dir.join("study-render.json"), &v)?;
    if a.json {
        print_json(&v)
    } else {
        for r in v["rows"].as_array().into_iter().flatten() {
            println!(
                "{:8} {:12} layers {:>4}  PSNR {:>7}  SSIM {:>6}  frame {:.3e} s",
                r["scene"].as_str().unwrap_or(""),
                r["method"].as_str().unwrap_or(""),
                r["layers"].as_u64().map_or("-".into(), |k| k.to_string()),
                r["psnr_db"].as_f64().map_or("exact".into(), |p| format!("{p:.2}")),
                r["ssim"].as_f64().map_or("exact".into(), |p| format!("{p:.4}")),
                r["frame_s"].as_f64().unwrap_or(f64::NAN)
            );
        }
        for r in v["thin_lens"]["retina"].as_array().into_iter().flatten() {
            println!(
                "\"D\" {:5.1} mm behind the CDP, eye on it: shape error pinhole {:.4}, thin-lens {:.4}; sharpness pinhole {:.3}, thin-lens {:.3}",
                r["behind_cdp_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
                r["pinhole_shape_error"].as_f64().unwrap_or(f64::NAN),
                r["thin_lens_shape_error"].as_f64().unwrap_or(f64::NAN),
                r["pinhole_sharpness"].as_f64().unwrap_or(f64::NAN),
                r["thin_lens_sharpness"].as_f64().unwrap_or(f64::NAN)
            );
        }
        for r in v["thin_lens"]["rows"].as_array().into_iter().flatten() {
            println!(
                "thin lens, patches x 8 layers: {:14} rays {:>2}  PSNR {:>6.2}  SSIM {:.4}  frame {:.3e} s{}",
                r["method"].as_str().unwrap_or(""),
                r["rays_per_axis"].as_u64().map_or("-".into(), |k| k.to_string()),
                r["psnr_db"].as_f64().unwrap_or(f64::NAN),
                r["ssim"].as_f64().unwrap_or(f64::NAN),
                r["frame_s"].as_f64().unwrap_or(f64::NAN),
                r["mixed_fraction"].as_f64().map_or(String::new(), |m| format!(
                    "  ({:.1} % flagged: PSNR {:.2} dB there, {:.2} dB elsewhere)",
                    100.0 * m,
                    r["psnr_flagged_db"].as_f64().unwrap_or(f64::NAN),
                    r["psnr_unflagged_db"].as_f64().unwrap_or(f64::NAN)
                ))
            );
        }
        println!("wrote {}", dir.display());
        Ok(())
    }
}
