//! `metaii bench render`: the look-up tables against the viewpoint reference in the same run, the separable
//! plan timed three ways (from a pool thread, from outside the pool, on one thread by every paint kernel the
//! CPU runs), and the floor of writing the output once (docs/benchmarks.md).

use crate::context::Context;
use crate::error::{Result, bad_input, failed};
use crate::input::{builtin_scene, load_system};
use crate::render::Calibration;
use crate::timing::{cpu_model, median_seconds};
use ii_render::lut::{Kernel, Lut, Parallelism, SeparableLut, render_viewpoint};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Instant;

/// What to time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// System file (TOML), or a built-in name; `None` is `paper-real`.
    pub system: Option<String>,
    /// Scene file; `None` is the built-in 8-layer bench scene (`data/scenes/bench8.toml`).
    pub scene: Option<std::path::PathBuf>,
    /// Timed frames per renderer (the viewpoint reference runs at most 20); at least 1.
    pub frames: usize,
    /// Array position against the panel.
    pub calibration: Calibration,
}

impl Default for Request {
    fn default() -> Self {
        Request { system: None, scene: None, frames: 200, calibration: Calibration::default() }
    }
}

/// The timings; serialises to the JSON of `metaii bench render --json` (with `cpu` added).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The system as given (`paper-real` by default).
    pub system: String,
    /// The scene file, or `built-in:bench8`.
    pub scene: String,
    /// Panel pixels.
    pub pixels: usize,
    /// Panel pixels `[x, y]`.
    pub resolution: [usize; 2],
    /// Depth layers.
    pub layers: usize,
    /// Timed frames per renderer.
    pub frames: usize,
    /// The headline: the separable plan's median frame from a pool thread (the full table's when the array
    /// is rotated).
    pub median_frame_s: f64,
    /// `separable` or `lut`: what the headline timed.
    pub method: String,
    /// The full table's median frame.
    pub lut_median_frame_s: f64,
    /// The separable plan's median frame from a pool thread (`None` for a rotated array).
    pub separable_median_frame_s: Option<f64>,
    /// The same from outside the pool (each frame waits on pool wake-ups).
    pub separable_outside_pool_median_frame_s: Option<f64>,
    /// The same on one thread with the kernel in use after the timed frames (`kernel_in_use`).
    pub separable_sequential_median_frame_s: Option<f64>,
    /// The paint kernel the plan chose by timing on its first frame (ii_render's `SeparableLut::choose_kernel`).
    pub kernel: String,
    /// The first frame's timing that chose it: each kernel's median one-thread frame, by name.
    pub kernel_choice_frame_s: BTreeMap<String, f64>,
    /// The kernel the plan renders by after the run's frames from a pool thread and from outside it: the first
    /// choice, or the one its re-checks at frames 64, 128, 256, ... found faster (ii_render's
    /// `SeparableLut::render_with`).
    pub kernel_in_use: String,
    /// The re-checks run in those frames.
    pub kernel_rechecks: usize,
    /// One-thread median frame of every kernel this CPU runs, by name.
    pub kernel_sequential_median_frame_s: BTreeMap<String, f64>,
    /// Seconds to build the full table.
    pub lut_build_s: f64,
    /// Bytes of the full table.
    pub lut_bytes: usize,
    /// Seconds to build the separable plan.
    pub separable_build_s: Option<f64>,
    /// Bytes of the separable plan.
    pub separable_bytes: Option<usize>,
    /// The viewpoint reference's median frame.
    pub reference_median_frame_s: f64,
    /// Frames the reference was timed over.
    pub reference_frames: usize,
    /// Reference time over the headline.
    pub speedup_vs_reference: f64,
    /// Reference time over the one-thread separable time.
    pub speedup_vs_reference_one_thread: Option<f64>,
    /// Median seconds to copy the output once (the floor).
    pub output_copy_s: f64,
    /// Bytes of the output.
    pub output_bytes: usize,
    /// Median seconds to make the scene's layers from their RGB voxels (`Layer::new`: the packing, each
    /// row's lit span and lit runs). Outside the frame times above, it is a cost per frame only where the
    /// layers' content changes every frame.
    pub layer_prepare_s: f64,
    /// Whether every renderer gave the reference's bytes (a run where they do not fails).
    pub identical_to_reference: bool,
    /// Threads of the pool the parallel figures used (1 for a sequential context).
    pub threads: usize,
    /// The CPU model.
    pub cpu: String,
}

/// Time the renderers on one scene.
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    if req.frames == 0 {
        return Err(bad_input("--frames: expected at least 1"));
    }
    let (sys, _) = load_system(req.system.as_deref(), "paper-real")?;
    let (sc, scene) = match &req.scene {
        Some(p) => crate::input::load_scene(p, &sys, ctx.max_memory)?,
        None => (builtin_scene("bench8", &sys)?, "built-in:bench8".to_string()),
    };
    let cal = req.calibration.lut();
    let par = ctx.parallelism;
    let [nx, ny] = sys.resolution;
    // Every renderer and kernel is timed over the frames: about six frames' work per frame asked for.
    let frame_s = nx as f64 * ny as f64 * sc.layers.len() as f64 * crate::work::RENDER_PIXEL_LAYER_S;
    crate::work::check(&format!("bench render ({} frames)", req.frames), 6.0 * req.frames as f64 * frame_s, ctx.max_time)?;
    let n = nx * ny * 3;
    let t = Instant::now();
    let lut = Lut::build_with(&sys, &sc.layers, &cal, par).map_err(bad_input)?;
    let lut_build_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let sep = (cal.rotation == 0.0).then(|| SeparableLut::build(&sys, &sc.layers, &cal)).transpose().map_err(bad_input)?;
    let sep_build_s = t.elapsed().as_secs_f64();
    let mut out = vec![0u8; n];
    let lut_s = median_seconds(1, req.frames, || lut.render_with(&sc, &mut out, par).map_err(failed))?;
    let lut_img = out.clone();
    // The separable plan three ways: from a pool thread (a render loop run inside the pool, where the
    // calling thread works while the other wakes: the headline), from outside the pool (each frame waits on
    // pool wake-ups), and on one thread, by every paint kernel this CPU runs (there the kernel, not waking
    // threads, is the cost); the one-thread figure is the default kernel's.
    let mut sep_equal = true;
    let mut kernels = BTreeMap::new();
    let mut choice = None;
    let (mut in_use, mut rechecks) = (None, 0);
    let (sep_s, outside_s, sequential_s) = match &sep {
        Some(s) => {
            let c = s.choose_kernel(&sc, &mut out).map_err(failed)?.clone();
            sep_equal &= out == lut_img;
            let inside = rayon::scope(|_| median_seconds(1, req.frames, || s.render_with(&sc, &mut out, par).map_err(failed)))?;
            sep_equal &= out == lut_img;
            let outside = median_seconds(1, req.frames, || s.render_with(&sc, &mut out, par).map_err(failed))?;
            sep_equal &= out == lut_img;
            (in_use, rechecks) = (s.kernel_in_use(), s.rechecks());
            let mut seq = None;
            for k in Kernel::available() {
                let t = median_seconds(1, req.frames, || s.render_kernel(&sc, &mut out, Parallelism::Sequential, k).map_err(failed))?;
                sep_equal &= out == lut_img;
                kernels.insert(k.name().to_string(), t);
                if Some(k) == in_use {
                    seq = Some(t);
                }
            }
            choice = Some(c);
            (Some(inside), Some(outside), seq)
        }
        None => (None, None, None),
    };
    let ref_frames = req.frames.clamp(1, 20);
    let reference_s = median_seconds(1, ref_frames, || render_viewpoint(&sys, &sc, &cal, &mut out).map_err(failed))?;
    let ref_equal = out == lut_img;
    // The floor: writing the output once (a memcpy of its size), in the same run.
    let src = vec![1u8; n];
    let copy_s = median_seconds(1, req.frames, || {
        out.copy_from_slice(&src);
        std::hint::black_box(&out);
        Ok(())
    })?;
    // Making the layers again from copies of their RGB (the copies made outside the timing).
    let mut prepare = Vec::new();
    for _ in 0..req.frames.clamp(1, 20) {
        let rgb: Vec<_> = sc.layers.iter().map(|l| l.rgb.clone()).collect();
        let t = Instant::now();
        for (l, rgb) in sc.layers.iter().zip(rgb) {
            std::hint::black_box(ii_render::scene::Layer::new(l.z, l.pitch, l.width, l.height, rgb, l.source.clone()).map_err(failed)?);
        }
        prepare.push(t.elapsed().as_secs_f64());
    }
    let prepare_s = crate::timing::median(prepare);
    if !(ref_equal && sep_equal) {
        return Err(failed("renderers disagree with the viewpoint reference on this scene (a bug: please report it)"));
    }
    let best = sep_s.unwrap_or(lut_s);
    Ok(Report {
        system: req.system.clone().unwrap_or_else(|| "paper-real".into()),
        scene,
        pixels: nx * ny,
        resolution: sys.resolution,
        layers: sc.layers.len(),
        frames: req.frames,
        median_frame_s: best,
        method: if sep_s.is_some() { "separable" } else { "lut" }.into(),
        lut_median_frame_s: lut_s,
        separable_median_frame_s: sep_s,
        separable_outside_pool_median_frame_s: outside_s,
        separable_sequential_median_frame_s: sequential_s,
        kernel: choice.as_ref().map_or("none (the full table)".into(), |c| c.kernel.name().to_string()),
        kernel_choice_frame_s: choice.iter().flat_map(|c| c.frame_s.iter().map(|(k, t)| (k.name().to_string(), *t))).collect(),
        kernel_in_use: in_use.map_or("none (the full table)".into(), |k| k.name().to_string()),
        kernel_rechecks: rechecks,
        kernel_sequential_median_frame_s: kernels,
        lut_build_s,
        lut_bytes: lut.bytes(),
        separable_build_s: sep.as_ref().map(|_| sep_build_s),
        separable_bytes: sep.as_ref().map(|s| s.bytes()),
        reference_median_frame_s: reference_s,
        reference_frames: ref_frames,
        speedup_vs_reference: reference_s / best,
        speedup_vs_reference_one_thread: sequential_s.map(|t| reference_s / t),
        output_copy_s: copy_s,
        output_bytes: n,
        layer_prepare_s: prepare_s,
        identical_to_reference: ref_equal && sep_equal,
        threads: match par {
            Parallelism::Rayon => rayon::current_num_threads(),
            Parallelism::Sequential => 1,
        },
        cpu: cpu_model(),
    })
}

impl Report {
    /// The line `metaii bench render` prints.
    pub fn text(&self) -> String {
        let ms = |v: Option<f64>| v.unwrap_or(f64::NAN) * 1e3;
        format!(
            "{} x {} pixels, {} layers: {:.4} ms/frame ({}, {} kernel, {} in use after its frames; {:.4} ms from outside the pool, {:.4} ms on one thread), full LUT {:.4} ms, viewpoint reference {:.3} ms ({:.0}x); output copy floor {:.4} ms",
            self.resolution[0],
            self.resolution[1],
            self.layers,
            self.median_frame_s * 1e3,
            self.method,
            self.kernel,
            self.kernel_in_use,
            ms(self.separable_outside_pool_median_frame_s),
            ms(self.separable_sequential_median_frame_s),
            self.lut_median_frame_s * 1e3,
            self.reference_median_frame_s * 1e3,
            self.speedup_vs_reference,
            self.output_copy_s * 1e3
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bench_times_every_renderer_and_they_agree() {
        let r = run(&Request { frames: 1, ..Request::default() }, &Context::new()).unwrap();
        assert!(r.identical_to_reference && r.median_frame_s > 0.0 && r.reference_median_frame_s > 0.0);
        // The bench scene has 8 layers; the full table one u32 per pixel per layer.
        assert_eq!((r.pixels, r.layers, r.lut_bytes, r.scene.as_str()), (160_000, 8, 400 * 400 * 8 * 4, "built-in:bench8"));
        assert!(r.kernel_sequential_median_frame_s.contains_key("portable") && r.kernel_sequential_median_frame_s.contains_key(&r.kernel));
        crate::render::assert_round_trip(&r);
        assert!(r.text().starts_with("400 x 400 pixels, 8 layers"), "{}", r.text());
        let e = run(&Request { frames: 0, ..Request::default() }, &Context::new()).unwrap_err();
        assert!(e.is_input() && e.to_string() == "--frames: expected at least 1", "{e}");
    }
}
