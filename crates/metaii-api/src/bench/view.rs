//! `metaii bench view`: the retinal-image simulator's speed on the paper's real-mode scene (an image from
//! nothing, an image through a prepared eye, the focus-cue set) against the ray-sampled reference, with the
//! fast method's difference from it.

use crate::context::Context;
use crate::error::{Result, bad_input, failed};
use crate::study::view::paper;
use crate::timing::{cpu_model, median_seconds};
use ii_view::eye::Eye;
use ii_view::focus::{focus_cue, render_eia};
use ii_view::image::{RetinalImage, ViewOptions, Viewer, retinal_image};
use ii_view::metrics::relative_l2;
use ii_view::reference::ray_sampled;
use optics_core::fft::Parallelism;
use serde::{Deserialize, Serialize};

/// What to time; `Default` is the command's defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// Timed runs of the fast method (the reference runs twice).
    pub runs: usize,
    /// Pupil rays per retinal sample of the reference.
    pub rays: usize,
    /// Retinal samples per side (the default retina: 512).
    pub retina: usize,
}

impl Default for Request {
    fn default() -> Self {
        Request { runs: 10, rays: 400, retina: 512 }
    }
}

/// The timings; serialises to the JSON of `metaii bench view --json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Retinal samples per side.
    pub samples: usize,
    /// Median seconds of one image from nothing (kernel, mapping and white peak included).
    pub median_image_s: f64,
    /// Median seconds of one more image seen by a prepared eye (the cost per frame of a sequence).
    pub median_prepared_image_s: f64,
    /// Seconds of the focus-cue set (two accommodations, three views, two glyphs and the scene).
    pub focus_cue_set_s: f64,
    /// Images in the focus-cue set.
    pub focus_cue_images: usize,
    /// Median seconds of the ray-sampled reference.
    pub reference_median_image_s: f64,
    /// Its pupil rays per sample.
    pub reference_rays: usize,
    /// `reference_median_image_s / median_image_s`.
    pub speedup_vs_reference: f64,
    /// Relative L2 difference of the fast image from the reference's (luminance).
    pub rel_l2_fast_vs_reference: f64,
    /// Threads of the run (1 for a sequential context).
    pub threads: usize,
    /// The CPU model.
    pub cpu: String,
}

/// Time the simulator (writes nothing).
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    if req.runs == 0 || req.rays == 0 {
        return Err(bad_input("--runs/--rays: expected at least 1"));
    }
    let (sys, layers, cdp) = paper()?;
    let eia = render_eia(&sys, layers.clone()).map_err(failed)?;
    let mut opts = ViewOptions::default_for(&sys).map_err(failed)?;
    opts.parallelism = ctx.parallelism;
    opts.retina = ii_view::eye::Retina::spanning(req.retina, opts.retina.pitch * opts.retina.n as f64).map_err(bad_input)?;
    let eye = Eye::of_system(&sys, cdp);
    let fresh = median_seconds(1, req.runs, || retinal_image(&sys, &eye, &eia, &opts).map(|_| ()).map_err(failed))?;
    let mut viewer = Viewer::new(&sys, &eye, &opts).map_err(failed)?;
    let cached = median_seconds(1, req.runs, || viewer.image(&eia).map(|_| ()).map_err(failed))?;
    let angles = [-1f64.to_radians(), 0.0, 1f64.to_radians()];
    let set = median_seconds(0, req.runs.min(3), || {
        focus_cue(&sys, &layers, &[layers[0].z, layers[1].z], &angles, &opts).map(|_| ()).map_err(failed)
    })?;
    ctx.progress.begin("reference", 2);
    let mut reference: Option<RetinalImage> = None;
    let reference_s = median_seconds(0, 2, || {
        reference = Some(ray_sampled(&sys, &eye, &eia, &opts, req.rays, true).map_err(failed)?);
        ctx.progress.advance(1);
        Ok(())
    })?;
    ctx.progress.end();
    let fast = retinal_image(&sys, &eye, &eia, &opts).map_err(failed)?;
    let err = reference.map(|r| relative_l2(&fast.luminance(), &r.luminance())).unwrap_or(f64::NAN);
    Ok(Report {
        samples: opts.retina.n,
        median_image_s: fresh,
        median_prepared_image_s: cached,
        focus_cue_set_s: set,
        focus_cue_images: 3 * angles.len() * 2,
        reference_median_image_s: reference_s,
        reference_rays: req.rays,
        speedup_vs_reference: reference_s / fresh,
        rel_l2_fast_vs_reference: err,
        threads: match ctx.parallelism {
            Parallelism::Sequential => 1,
            _ => rayon::current_num_threads(),
        },
        cpu: cpu_model(),
    })
}

impl Report {
    /// What `metaii bench view` prints.
    pub fn text(&self) -> String {
        format!(
            "retinal image {n} x {n}: {:.1} ms from nothing, {:.1} ms with a prepared eye; focus-cue set ({} images) {:.2} s\nray-sampled reference ({} rays): {:.2} s ({:.0}x slower); relative L2 difference {:.4}\nCPU: {}",
            self.median_image_s * 1e3,
            self.median_prepared_image_s * 1e3,
            self.focus_cue_images,
            self.focus_cue_set_s,
            self.reference_rays,
            self.reference_median_image_s,
            self.speedup_vs_reference,
            self.rel_l2_fast_vs_reference,
            self.cpu,
            n = self.samples
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bench_reports_its_figures_and_refuses_zero_runs() {
        let r = run(&Request { runs: 1, rays: 20, retina: 64 }, &Context::sequential()).unwrap();
        assert_eq!((r.samples, r.threads, r.focus_cue_images), (64, 1, 18));
        assert!(r.median_image_s > 0.0 && r.reference_median_image_s > 0.0 && r.rel_l2_fast_vs_reference < 0.5, "{r:?}");
        assert!(!r.cpu.is_empty());
        let back = crate::view::assert_round_trip(&r);
        assert_eq!((back.samples, back.cpu), (r.samples, r.cpu.clone()));
        let e = run(&Request { runs: 0, ..Request::default() }, &Context::sequential()).unwrap_err();
        assert!(e.is_input() && e.to_string() == "--runs/--rays: expected at least 1", "{e}");
    }
}
