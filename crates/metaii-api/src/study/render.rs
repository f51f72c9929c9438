//! `metaii study render`: EIA rendering of continuous-depth (RGB-D) scenes, scored against the ray-traced
//! reference (PSNR, SSIM after Wang et al. 2004) and timed, for 1-64 layers by the look-up table and the
//! viewpoint method; the thin-lens mapping against its ray-sampled reference; and what the eye sees of the
//! thin-lens prefilter (docs/render.md holds the committed charts).

use crate::context::Context;
use crate::error::{Result, bad_input, failed};
use crate::input::{builtin_scene, load_system};
use crate::output::{out_dir, write_json};
use crate::timing::median_seconds;
use ii_render::lut::{Calibration, Parallelism, SeparableLut, render_viewpoint};
use ii_render::metrics::{psnr, ssim};
use ii_render::raytrace::render_rgbd;
use ii_render::scene::{Layer, Scene, synthetic};
use ii_render::system::{DepthPlane, System};
use ii_render::thinlens::{ThinLensLut, render_rays_with};
use ndarray::Array2;
use optics_core::plot::{Colormap, HeatmapGrid, LineChart, Origin, Series};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The study's settings (the defaults are the committed study's; smaller ones make a quick run).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// Layer counts each RGB-D scene is resampled into (1 to 64 each).
    pub layer_counts: Vec<usize>,
    /// The layer count of the patches scene the thin-lens section studies (one of `layer_counts`).
    pub thin_lens_layers: usize,
    /// Rays per axis of the thin-lens reference the section scores against (`rays^4` per pixel).
    pub reference_rays: usize,
    /// Rays per axis of the ray-sampled renders scored against that reference.
    pub ray_counts: Vec<usize>,
    /// Timed frames of the look-up table per layer count (after as many warm-up frames as `timing_runs`).
    pub lut_frames: usize,
    /// Warm-up and timed runs of the slow renderers (ray tracing, the viewpoint method).
    pub timing_runs: usize,
    /// Depths of the prefilter experiment's "D" relative to the central depth plane, metres.
    pub prefilter_offsets: Vec<f64>,
}

impl Default for Request {
    fn default() -> Self {
        Request {
            layer_counts: vec![1, 2, 4, 8, 16, 32, 64],
            thin_lens_layers: 8,
            reference_rays: 8,
            ray_counts: vec![1, 2, 4],
            lut_frames: 50,
            timing_runs: 3,
            prefilter_offsets: vec![0.0, -10e-3, -40e-3, -100e-3],
        }
    }
}

/// A renderer of the layer sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The exact reference: each pixel's chief ray traced to the continuous RGB-D surface.
    RayTracing,
    /// The separable look-up table on the resampled layers.
    Lut,
    /// The viewpoint method on the same layers (identical pixels, geometry every frame).
    Viewpoint,
}

/// One point of the layer sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// `patches` or `tilted` (`ii_render::scene::synthetic`).
    pub scene: String,
    /// The renderer.
    pub method: Method,
    /// Layers (`None` for ray tracing).
    pub layers: Option<usize>,
    /// PSNR against ray tracing, dB (`None` for ray tracing itself).
    pub psnr_db: Option<f64>,
    /// SSIM against ray tracing (`None` for ray tracing itself).
    pub ssim: Option<f64>,
    /// Median seconds per frame.
    pub frame_s: f64,
    /// Seconds to resample the layers and build the table.
    pub prepare_s: f64,
}

/// One renderer of the thin-lens section, scored against the ray-sampled reference.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "kebab-case")]
pub enum ThinLensRow {
    /// The ray-sampled reference at fewer rays.
    ThinLensRays {
        /// Rays per axis.
        rays_per_axis: usize,
        /// PSNR against the reference, dB.
        psnr_db: f64,
        /// SSIM against the reference.
        ssim: f64,
        /// Seconds of the frame.
        frame_s: f64,
    },
    /// The thin-lens table (beam footprints, front-to-back compositing).
    ThinLens {
        /// PSNR against the reference, dB.
        psnr_db: f64,
        /// SSIM against the reference.
        ssim: f64,
        /// Median seconds per frame.
        frame_s: f64,
        /// Bytes of the table.
        table_bytes: usize,
        /// Share of pixels under the uncorrelated-coverage assumption (flagged).
        mixed_fraction: f64,
        /// PSNR on the unflagged pixels (`None` when there are none).
        psnr_unflagged_db: Option<f64>,
        /// PSNR on the flagged pixels (`None` when there are none).
        psnr_flagged_db: Option<f64>,
    },
    /// The pinhole table (chief rays), the layer sweep's render of the same scene.
    PinholeLut {
        /// PSNR against the reference, dB.
        psnr_db: f64,
        /// SSIM against the reference.
        ssim: f64,
        /// Median seconds per frame.
        frame_s: f64,
    },
}

impl ThinLensRow {
    /// `(PSNR dB, SSIM, frame seconds)` of any row.
    pub fn scores(&self) -> (f64, f64, f64) {
        match *self {
            ThinLensRow::ThinLensRays { psnr_db, ssim, frame_s, .. }
            | ThinLensRow::ThinLens { psnr_db, ssim, frame_s, .. }
            | ThinLensRow::PinholeLut { psnr_db, ssim, frame_s } => (psnr_db, ssim, frame_s),
        }
    }
}

/// The "D" at one depth, seen by an eye accommodated on it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RetinaRow {
    /// Depth of the layer.
    pub z_m: f64,
    /// How far behind the central depth plane (positive behind).
    pub behind_cdp_m: f64,
    /// Shape error of the pinhole table's retinal image against the ideal (relative L2 after the best scale).
    pub pinhole_shape_error: f64,
    /// Sharpness of the pinhole table's retinal image (gradient energy over the ideal's).
    pub pinhole_sharpness: f64,
    /// Shape error of the thin-lens table's retinal image.
    pub thin_lens_shape_error: f64,
    /// Sharpness of the thin-lens table's retinal image.
    pub thin_lens_sharpness: f64,
}

/// The thin-lens section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThinLens {
    /// The scene (`patches`).
    pub scene: String,
    /// Its layer count.
    pub layers: usize,
    /// Rays per axis of the reference.
    pub reference_rays_per_axis: usize,
    /// Seconds of the reference render.
    pub reference_s: f64,
    /// The renderers scored against it.
    pub rows: Vec<ThinLensRow>,
    /// The prefilter experiment on the retina.
    pub retina: Vec<RetinaRow>,
}

/// A labelled retinal image (rows from the top, channels summed).
pub type Panel = (String, Array2<f64>);

/// The study's results; serialises to the JSON of `metaii study render --json` (also `study-render.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// The system studied (`paper-real`).
    pub system: String,
    /// Panel pixels.
    pub pixels: usize,
    /// The layer sweep.
    pub rows: Vec<Row>,
    /// The thin-lens section.
    pub thin_lens: ThinLens,
    /// The charts written ([`Report::write`]).
    pub files: Vec<PathBuf>,
    /// Seconds of the study.
    pub seconds: f64,
    /// The retinal images of the prefilter experiment, labelled (not in the JSON).
    #[serde(skip)]
    pub retina_images: Vec<Panel>,
    /// Title of the retinal-image sheet.
    #[serde(skip)]
    pub retina_title: String,
    /// Half field of the retinal images, degrees.
    #[serde(skip)]
    pub retina_half_field_deg: f64,
    /// The system's panel `[x, y]` (for the chart titles).
    #[serde(skip)]
    pub resolution: [usize; 2],
}

/// `f` on a pool thread (as `metaii bench render` times its headline) for `Rayon`, else on the caller's.
fn on_pool<R: Send>(par: Parallelism, f: impl FnOnce() -> R + Send) -> R {
    match par {
        Parallelism::Rayon => rayon::scope(|_| f()),
        Parallelism::Sequential => f(),
    }
}

fn ssim_of(a: &[u8], b: &[u8], nx: usize, ny: usize) -> Result<f64> {
    ssim(a, b, nx, ny).ok_or_else(|| failed("SSIM needs at least 11 x 11 pixels"))
}

/// The pinhole table's render of the thin-lens section's scene, from the layer sweep: the scene, the image
/// and its frame time.
type PinholeRender = (Scene, Vec<u8>, f64);

/// Run the study on the paper's real mode.
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let t0 = Instant::now();
    if req.layer_counts.is_empty() || req.layer_counts.iter().any(|&k| k == 0 || k > 64) {
        return Err(bad_input(format!("layer_counts: expected counts of 1 to 64, got {:?}", req.layer_counts)));
    }
    if !req.layer_counts.contains(&req.thin_lens_layers) {
        return Err(bad_input(format!(
            "thin_lens_layers: expected one of layer_counts {:?}, got {}",
            req.layer_counts, req.thin_lens_layers
        )));
    }
    if !(1..=32).contains(&req.reference_rays) || req.ray_counts.iter().any(|&s| s == 0 || s > 32) {
        return Err(bad_input("reference_rays, ray_counts: expected 1 to 32 rays per axis"));
    }
    if req.lut_frames == 0 || req.timing_runs == 0 {
        return Err(bad_input("lut_frames, timing_runs: expected at least 1"));
    }
    let par = ctx.parallelism;
    let (sys, _) = load_system(Some("paper-real"), "paper-real")?;
    let [nx, ny] = sys.resolution;
    let n = nx * ny * 3;
    let runs = req.timing_runs;
    let mut rows = Vec::new();
    let mut pinhole: Option<PinholeRender> = None;
    ctx.progress.begin("study render", 2 * req.layer_counts.len() as u64);
    for (name, scene) in [("patches", synthetic::patches(&sys)), ("tilted", synthetic::tilted(&sys))] {
        let mut exact = vec![0u8; n];
        let rt = median_seconds(runs, runs, || render_rgbd(&sys, &scene, &mut exact).map_err(failed))?;
        rows.push(Row {
            scene: name.into(),
            method: Method::RayTracing,
            layers: None,
            psnr_db: None,
            ssim: None,
            frame_s: rt,
            prepare_s: 0.0,
        });
        for &k in &req.layer_counts {
            let tp = Instant::now();
            let sc = Scene::new(scene.to_layers(k, &sys, u64::MAX).map_err(failed)?, &sys).map_err(failed)?;
            let table = SeparableLut::build(&sys, &sc.layers, &Calibration::default()).map_err(failed)?;
            let prepare = tp.elapsed().as_secs_f64();
            let mut out = vec![0u8; n];
            let lut_s = on_pool(par, || median_seconds(runs, req.lut_frames, || table.render_with(&sc, &mut out, par).map_err(failed)))?;
            let q = psnr(&out, &exact);
            let sq = ssim_of(&out, &exact, nx, ny)?;
            let mut view = vec![0u8; n];
            let view_s = median_seconds(runs, runs, || render_viewpoint(&sys, &sc, &Calibration::default(), &mut view).map_err(failed))?;
            if view != out {
                return Err(failed(format!("the viewpoint and look-up-table renders differ on {name} with {k} layers (a bug)")));
            }
            let row = |method, frame_s, prepare_s| Row {
                scene: name.into(),
                method,
                layers: Some(k),
                psnr_db: Some(q),
                ssim: Some(sq),
                frame_s,
                prepare_s,
            };
            rows.push(row(Method::Lut, lut_s, prepare));
            rows.push(row(Method::Viewpoint, view_s, 0.0));
            if name == "patches" && k == req.thin_lens_layers {
                pinhole = Some((sc, out, lut_s));
            }
            ctx.progress.advance(1);
        }
    }
    ctx.progress.end();
    let pinhole = pinhole.ok_or_else(|| failed(format!("the layer sweep has no {}-layer patches render", req.thin_lens_layers)))?;
    let mut thin_lens = thin_lens_study(req, &sys, &pinhole, par)?;
    let (retina, retina_images) = prefilter_on_the_retina(&sys, &req.prefilter_offsets, par)?;
    thin_lens.retina = retina;
    let opts = ii_view::image::ViewOptions::default_for(&sys).map_err(failed)?;
    Ok(Report {
        system: "paper-real".into(),
        pixels: nx * ny,
        rows,
        thin_lens,
        files: Vec::new(),
        seconds: t0.elapsed().as_secs_f64(),
        retina_images,
        retina_title: format!(
            "Retinal images of the \"D\", eye accommodated on it ({}, pupil {:.1} mm)",
            sys.name,
            sys.pupil_diameter * 1e3
        ),
        retina_half_field_deg: opts.retina.half_field().to_degrees(),
        resolution: sys.resolution,
    })
}

/// The thin-lens mapping on the patches scene: the fast renderer and the ray-sampled reference at
/// `ray_counts` rays per axis, scored against the reference at `reference_rays`, with the pinhole table
/// (`pinhole`, the layer sweep's render of the same scene) beside them: how far the chief-ray picture is from
/// the beam the display really sends.
fn thin_lens_study(req: &Request, sys: &System, pinhole: &PinholeRender, par: Parallelism) -> Result<ThinLens> {
    let [nx, ny] = sys.resolution;
    let n = nx * ny * 3;
    let cal = Calibration::default();
    let (sc, pin, pin_s) = (&pinhole.0, &pinhole.1, pinhole.2);
    let t = Instant::now();
    let mut truth = vec![0u8; n];
    render_rays_with(sys, sc, &cal, req.reference_rays, &mut truth, par).map_err(failed)?;
    let truth_s = t.elapsed().as_secs_f64();
    let score = |img: &[u8]| -> Result<(f64, f64)> { Ok((psnr(img, &truth), ssim_of(img, &truth, nx, ny)?)) };
    let mut rows = Vec::new();
    for &s in &req.ray_counts {
        let mut out = vec![0u8; n];
        let t = Instant::now();
        render_rays_with(sys, sc, &cal, s, &mut out, par).map_err(failed)?;
        let frame_s = t.elapsed().as_secs_f64();
        let (q, sq) = score(&out)?;
        rows.push(ThinLensRow::ThinLensRays { rays_per_axis: s, psnr_db: q, ssim: sq, frame_s });
    }
    let table = ThinLensLut::build(sys, &sc.layers, &cal).map_err(failed)?;
    let mut fast = vec![0u8; n];
    let mut mask = vec![false; nx * ny];
    let stats = table.render_with_mask(sc, &mut fast, &mut mask, par).map_err(failed)?;
    let fast_s = median_seconds(1, 5, || table.render_with(sc, &mut fast, par).map(|_| ()).map_err(failed))?;
    let (q, sq) = score(&fast)?;
    // PSNR apart on the pixels under the compositing assumption and on the rest, which differ from the
    // reference only by its own sampling noise.
    let part = |flagged: bool| {
        let pick =
            |img: &[u8]| -> Vec<u8> { (0..nx * ny).filter(|&i| mask[i] == flagged).flat_map(|i| img[3 * i..3 * i + 3].to_vec()).collect() };
        let (a, b) = (pick(&fast), pick(&truth));
        (!a.is_empty()).then(|| psnr(&a, &b))
    };
    rows.push(ThinLensRow::ThinLens {
        psnr_db: q,
        ssim: sq,
        frame_s: fast_s,
        table_bytes: table.bytes(),
        mixed_fraction: stats.mixed_fraction,
        psnr_unflagged_db: part(false),
        psnr_flagged_db: part(true),
    });
    let (qp, sqp) = score(pin)?;
    rows.push(ThinLensRow::PinholeLut { psnr_db: qp, ssim: sqp, frame_s: pin_s });
    Ok(ThinLens {
        scene: "patches".into(),
        layers: req.thin_lens_layers,
        reference_rays_per_axis: req.reference_rays,
        reference_s: truth_s,
        rows,
        retina: Vec::new(),
    })
}

/// Does the thin-lens prefilter change what the eye sees? The paper's "D" alone at depths from the central
/// depth plane to 100 mm behind it, at the automatic pitch (the same angular size), rendered by the pinhole
/// and the thin-lens tables and seen by the system's eye accommodated on it (`ii_view`'s fast method with the
/// wave kernel). Each retinal image is scored against what a pinhole eye sees of the layer itself: the shape
/// error (relative L2 after the best brightness scale, so the display's efficiency does not count) and the
/// sharpness (gradient energy against the ideal's, as in the focus-cue experiment).
fn prefilter_on_the_retina(sys: &System, offsets: &[f64], par: Parallelism) -> Result<(Vec<RetinaRow>, Vec<Panel>)> {
    use ii_view::eye::Eye;
    use ii_view::focus::GLYPH_MARGIN;
    use ii_view::image::{ViewOptions, Viewer};
    use ii_view::metrics::{Window, gradient_energy, ideal_image};
    let DepthPlane::Finite { z: cdp } = sys.central_depth_plane() else {
        return Err(failed("the prefilter study needs a finite central depth plane"));
    };
    let glyphs = builtin_scene("paper-real", sys)?.layers;
    let d = glyphs.last().ok_or_else(|| failed("the paper's scene has no layers"))?;
    let mut opts = ViewOptions::default_for(sys).map_err(failed)?;
    opts.parallelism = par;
    let n = sys.resolution[0] * sys.resolution[1] * 3;
    // Relative L2 of `a` against `b` inside the glyph's window (the repeated images through neighbouring
    // lenses lie outside it), after scaling `a` by the least-squares factor.
    let shape_error = |a: &Array2<f64>, b: &Array2<f64>, w: Window| {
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
    for &dz in offsets {
        let z = cdp + dz;
        let layer = Layer::new(z, sys.pixel_pitch * z.abs() / sys.gap, d.width, d.height, d.rgb.clone(), "D").map_err(failed)?;
        let sc = Scene::new(vec![layer.clone()], sys).map_err(failed)?;
        let mut pin = vec![0u8; n];
        SeparableLut::build(sys, &sc.layers, &Calibration::default()).map_err(failed)?.render_with(&sc, &mut pin, par).map_err(failed)?;
        let mut thin = vec![0u8; n];
        ThinLensLut::build(sys, &sc.layers, &Calibration::default()).map_err(failed)?.render_with(&sc, &mut thin, par).map_err(failed)?;
        let eye = Eye::of_system(sys, z);
        let mut viewer = Viewer::new(sys, &eye, &opts).map_err(failed)?;
        let ideal = ideal_image(&layer, &eye, &opts.retina);
        let win = Window::around(&ideal, 0.0, GLYPH_MARGIN).unwrap_or_else(|| Window::all(&ideal));
        let g_ideal = gradient_energy(&ideal, opts.retina.pitch, win);
        // `0.0 - dz`, not `-dz`: no "-0 mm" in labels.
        let behind = 0.0 - dz;
        let mut scores = [(0.0, 0.0); 2];
        for (i, (name, eia)) in [("pinhole", &pin), ("thin-lens", &thin)].into_iter().enumerate() {
            let img = viewer.image(eia).map_err(failed)?.luminance();
            scores[i] = (shape_error(&img, &ideal, win), gradient_energy(&img, opts.retina.pitch, win) / g_ideal);
            panels.push((format!("{name} table, D {:.0} mm behind the CDP", behind * 1e3), img));
        }
        rows.push(RetinaRow {
            z_m: z,
            behind_cdp_m: behind,
            pinhole_shape_error: scores[0].0,
            pinhole_sharpness: scores[0].1,
            thin_lens_shape_error: scores[1].0,
            thin_lens_sharpness: scores[1].1,
        });
    }
    Ok((rows, panels))
}

impl Report {
    /// Draw the charts into `dir` (created): PSNR and SSIM against layers, PSNR against frame time, the
    /// thin-lens chart and the retinal-image sheet; list them in `files`; then write `study-render.json`.
    pub fn write(&mut self, dir: &Path) -> Result<Vec<PathBuf>> {
        let dir = out_dir(dir)?;
        let [nx, ny] = self.resolution;
        let mut files = Vec::new();
        let mut psnr_chart = LineChart::new(
            format!("EIA accuracy against layer count (paper real mode, {nx} x {ny})"),
            "depth layers",
            "PSNR against ray tracing (dB)",
        )
        .log(true, false);
        let mut time_chart = LineChart::new(
            format!("EIA accuracy against frame time (paper real mode, {nx} x {ny})"),
            "frame time (s)",
            "PSNR against ray tracing (dB)",
        )
        .log(true, false);
        let mut ssim_chart = LineChart::new(
            format!("EIA structural similarity against layer count (paper real mode, {nx} x {ny})"),
            "depth layers",
            "SSIM against ray tracing (Wang et al. 2004; 1 = identical)",
        )
        .log(true, false);
        for name in ["patches", "tilted"] {
            let of = |m: Method| self.rows.iter().filter(move |r| r.scene == name && r.method == m);
            let rt = of(Method::RayTracing).next().map_or(f64::NAN, |r| r.frame_s);
            let layers = |r: &Row| r.layers.unwrap_or(0) as f64;
            let q = |r: &Row| r.psnr_db.unwrap_or(f64::NAN);
            let by_layers: Vec<(f64, f64)> = of(Method::Lut).map(|r| (layers(r), q(r))).collect();
            let ssim_pts: Vec<(f64, f64)> = of(Method::Lut).map(|r| (layers(r), r.ssim.unwrap_or(f64::NAN))).collect();
            let lut_pts: Vec<(f64, f64)> = of(Method::Lut).map(|r| (r.frame_s, q(r))).collect();
            let view_pts: Vec<(f64, f64)> = of(Method::Viewpoint).map(|r| (r.frame_s, q(r))).collect();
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
        let tl = &self.thin_lens;
        let mut ray_pts = Vec::new();
        let mut ray_counts = Vec::new();
        let (mut fast_pt, mut pin_pt) = ((f64::NAN, f64::NAN), (f64::NAN, f64::NAN));
        for r in &tl.rows {
            let (q, _, t) = r.scores();
            match r {
                ThinLensRow::ThinLensRays { rays_per_axis, .. } => {
                    ray_pts.push((t, q));
                    ray_counts.push(rays_per_axis.to_string());
                }
                ThinLensRow::ThinLens { .. } => fast_pt = (t, q),
                ThinLensRow::PinholeLut { .. } => pin_pt = (t, q),
            }
        }
        let chart = LineChart::new(
            format!(
                "Thin-lens EIA against the {}^4-ray reference ({}, {} layers, {nx} x {ny})",
                tl.reference_rays_per_axis, tl.scene, tl.layers
            ),
            "frame time (s)",
            "PSNR against the ray-sampled thin-lens reference (dB)",
        )
        .log(true, false)
        .ranges(None, {
            let ys = ray_pts.iter().map(|p| p.1).chain([fast_pt.1, pin_pt.1]);
            let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
            // Headroom above the data for the legend.
            Some((lo - 2.0, hi + 8.0))
        })
        .with(Series::line_points(format!("ray-sampled reference, {} rays per axis", ray_counts.join(", ")), ray_pts))
        .with(Series::points("thin-lens table (beam footprints, front-to-back)", vec![fast_pt]))
        .with(Series::points("pinhole table (chief rays)", vec![pin_pt]));
        files.extend(chart.save(&dir.join("thin-lens-psnr-vs-time"))?);
        let half = self.retina_half_field_deg;
        let max = self.retina_images.iter().flat_map(|(_, p)| p.iter()).fold(0.0f64, |m, &v| m.max(v)).max(1e-12);
        let sheet = HeatmapGrid {
            title: self.retina_title.clone(),
            panels: self.retina_images.clone(),
            columns: 2,
            x_extent: (-half, half),
            y_extent: (-half, half),
            origin: Origin::Upper,
            x_label: "camera angle x (deg)".into(),
            y_label: "camera angle y (deg)".into(),
            value_label: "retinal irradiance, channels summed (white layer in focus = 3)".into(),
            colormap: Colormap::Gray,
            value_range: (0.0, max),
            size: (1280, 500 * self.retina_images.len().div_ceil(2) as u32 + 120),
        };
        files.extend(sheet.save(&dir.join("thin-lens-retina"))?);
        self.files = files;
        write_json(&dir.join("study-render.json"), self)?;
        Ok(self.files.clone())
    }

    /// The lines `metaii study render` prints (without the final `wrote DIR`).
    pub fn text(&self) -> String {
        let mut out = String::new();
        let opt = |v: Option<f64>, f: &dyn Fn(f64) -> String| v.map_or("exact".into(), f);
        for r in &self.rows {
            out += &format!(
                "{:8} {:12} layers {:>4}  PSNR {:>7}  SSIM {:>6}  frame {:.3e} s\n",
                r.scene,
                match r.method {
                    Method::RayTracing => "ray-tracing",
                    Method::Lut => "lut",
                    Method::Viewpoint => "viewpoint",
                },
                r.layers.map_or("-".into(), |k| k.to_string()),
                opt(r.psnr_db, &|p| format!("{p:.2}")),
                opt(r.ssim, &|p| format!("{p:.4}")),
                r.frame_s
            );
        }
        for r in &self.thin_lens.retina {
            out += &format!(
                "\"D\" {:5.1} mm behind the CDP, eye on it: shape error pinhole {:.4}, thin-lens {:.4}; sharpness pinhole {:.3}, thin-lens {:.3}\n",
                r.behind_cdp_m * 1e3,
                r.pinhole_shape_error,
                r.thin_lens_shape_error,
                r.pinhole_sharpness,
                r.thin_lens_sharpness
            );
        }
        let tl = &self.thin_lens;
        for r in &tl.rows {
            let (q, sq, t) = r.scores();
            let (method, rays, extra) = match r {
                ThinLensRow::ThinLensRays { rays_per_axis, .. } => ("thin-lens-rays", rays_per_axis.to_string(), String::new()),
                ThinLensRow::ThinLens { mixed_fraction, psnr_unflagged_db, psnr_flagged_db, .. } => (
                    "thin-lens",
                    "-".into(),
                    format!(
                        "  ({:.1} % flagged: PSNR {:.2} dB there, {:.2} dB elsewhere)",
                        100.0 * mixed_fraction,
                        psnr_flagged_db.unwrap_or(f64::NAN),
                        psnr_unflagged_db.unwrap_or(f64::NAN)
                    ),
                ),
                ThinLensRow::PinholeLut { .. } => ("pinhole-lut", "-".into(), String::new()),
            };
            out += &format!(
                "thin lens, {} x {} layers: {method:14} rays {rays:>2}  PSNR {q:>6.2}  SSIM {sq:.4}  frame {t:.3e} s{extra}\n",
                tl.scene, tl.layers
            );
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quick() -> Request {
        Request {
            layer_counts: vec![1, 8],
            thin_lens_layers: 8,
            reference_rays: 3,
            ray_counts: vec![1, 2],
            lut_frames: 1,
            timing_runs: 1,
            prefilter_offsets: vec![0.0, -40e-3],
        }
    }

    #[test]
    fn more_layers_score_higher_and_the_thin_lens_table_beats_few_rays() {
        let r = run(&quick(), &Context::new()).unwrap();
        // Two scenes x (ray tracing + 2 layer counts x 2 methods).
        assert_eq!(r.rows.len(), 2 * (1 + 2 * 2));
        for scene in ["patches", "tilted"] {
            let q: Vec<f64> = r.rows.iter().filter(|x| x.scene == scene && x.method == Method::Lut).map(|x| x.psnr_db.unwrap()).collect();
            // Resampling a continuous depth into more layers converges towards the ray-traced image.
            assert!(q[1] > q[0] && q[0] > 5.0, "{scene}: {q:?}");
        }
        let tl = &r.thin_lens.rows;
        assert_eq!(tl.len(), 2 + 2);
        let q = |i: usize| tl[i].scores().0;
        // More rays converge to the reference; the analytic footprints beat 2^4 rays per pixel.
        assert!(q(0) < q(1) && q(1) < q(2), "{tl:?}");
        // On the central depth plane both tables show the glyph about as sharp (pinhole and beam agree there).
        let at_cdp = &r.thin_lens.retina[0];
        assert!(at_cdp.behind_cdp_m == 0.0 && at_cdp.pinhole_shape_error < 0.5 && at_cdp.thin_lens_shape_error < 0.5, "{at_cdp:?}");
        assert_eq!(r.retina_images.len(), 4);
        crate::render::assert_round_trip(&r);
        let v = serde_json::to_value(&r).unwrap();
        assert_eq!(v["rows"][0]["method"], "ray-tracing");
        assert!(v["rows"][0]["layers"].is_null() && v["thin_lens"]["rows"][2]["method"] == "thin-lens");
        let mut r = r;
        let dir = tempfile::tempdir().unwrap();
        r.write(dir.path()).unwrap();
        assert!(dir.path().join("study-render.json").is_file() && dir.path().join("thin-lens-retina.png").is_file());
        assert!(r.text().lines().count() >= r.rows.len() + 4);
    }

    #[test]
    fn bad_settings_are_refused_as_input() {
        for req in [
            Request { layer_counts: vec![0], ..quick() },
            Request { thin_lens_layers: 4, ..quick() },
            Request { reference_rays: 0, ..quick() },
            Request { lut_frames: 0, ..quick() },
        ] {
            let e = run(&req, &Context::sequential()).unwrap_err();
            assert!(e.is_input(), "{e}");
        }
        let e = run(&Request { thin_lens_layers: 4, ..quick() }, &Context::sequential()).unwrap_err();
        assert!(e.to_string().starts_with("thin_lens_layers:"), "{e}");
    }
}
