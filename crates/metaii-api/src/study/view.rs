//! `metaii study view`: the fast retinal image's accuracy against time beside the ray-sampled eye at several
//! ray counts (against a many-ray eye as the truth), and the fast method's failure regions: the view angle
//! (beams far off their lens's axis) and the pupil (beams clipped by it when defocused). The committed charts
//! and their discussion are in docs/view/.

use crate::context::Context;
use crate::error::{Error, Result, failed};
use crate::input::{builtin_scene, load_system};
use crate::timing::median_seconds;
use ii_render::scene::Layer;
use ii_render::system::{DepthPlane, System};
use ii_view::eye::{Eye, Retina};
use ii_view::focus::render_eia;
use ii_view::image::{PsfModel, ViewOptions, retinal_image};
use ii_view::metrics::relative_l2;
use ii_view::reference::ray_sampled;
use optics_core::plot::{LineChart, Series};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The paper's real-mode system, its scene's layers and its central depth plane.
pub(crate) fn paper() -> Result<(System, Vec<Layer>, f64)> {
    let (sys, _) = load_system(Some("paper-real"), "paper-real")?;
    let layers = builtin_scene("paper-real", &sys)?.layers;
    let DepthPlane::Finite { z } = sys.central_depth_plane() else {
        return Err(failed("the paper's system has a finite central depth plane"));
    };
    Ok((sys, layers, z))
}

/// The study's settings; `Default` is the command's (the committed charts).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// Retinal samples per side.
    pub retina: usize,
    /// Ray counts of the ray-sampled eye in the accuracy-against-time sweep.
    pub rays: Vec<usize>,
    /// Rays of the eye taken as the truth of that sweep.
    pub truth_rays: usize,
    /// Rays of the reference in the failure-region sweeps (view angle, pupil).
    pub check_rays: usize,
    /// View angles of the failure-region sweep (rad).
    pub view_angles: Vec<f64>,
}

impl Default for Request {
    fn default() -> Self {
        Request {
            retina: 192,
            rays: vec![25, 50, 100, 200, 400, 800],
            truth_rays: 3200,
            check_rays: 800,
            view_angles: [0.0f64, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 16.0].iter().map(|d| d.to_radians()).collect(),
        }
    }
}

/// One method at one accommodation: its error against the truth and its time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Which accommodation (`on the CDP (3)`, `10 mm behind (D)`).
    pub case: String,
    /// The accommodated plane.
    pub accommodation_z_m: f64,
    /// `reference`, `fast (wave kernel)` or `fast (geometric kernel)`.
    pub method: String,
    /// Rays of the reference (`None` for the fast method).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rays: Option<usize>,
    /// Relative L2 error of the luminance against the truth.
    pub rel_error: f64,
    /// Seconds per image (the fast method's: a median of 3).
    pub seconds: f64,
    /// The fast method's warnings (`None` for the reference).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warnings: Option<Vec<String>>,
}

/// The fast method at one view angle, in focus.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AngleRow {
    /// The view angle.
    pub view_angle_rad: f64,
    /// Relative L2 error against the reference.
    pub rel_error: f64,
    /// The green channel's share of off-axis light.
    pub off_axis_energy_fraction: f64,
    /// Whether the fast method warned.
    pub warned: bool,
    /// Its warnings.
    pub warnings: Vec<String>,
}

/// The fast method at one pupil and accommodation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PupilRow {
    /// Pupil diameter.
    pub pupil_diameter_m: f64,
    /// The accommodated plane.
    pub accommodation_z_m: f64,
    /// Relative L2 error against the reference.
    pub rel_error: f64,
    /// The green channel's share of light in beams the pupil clips.
    pub clipped_energy_fraction: f64,
    /// The largest centroid error of a clipped beam.
    pub clipped_centroid_error_rad: f64,
    /// Whether the fast method warned.
    pub warned: bool,
    /// Its warnings.
    pub warnings: Vec<String>,
}

/// The retina's sampling.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RetinaSampling {
    /// Samples per side.
    pub samples: usize,
    /// Angular pitch (rad).
    pub pitch_rad: f64,
}

/// The study's rows; serialises to the JSON of `metaii study view --json` (and its `study-view.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The retina's sampling.
    pub retina: RetinaSampling,
    /// Rays of the truth.
    pub truth_rays: usize,
    /// Accuracy against time, per accommodation and method.
    pub rows: Vec<Row>,
    /// The view-angle sweep.
    pub by_view_angle: Vec<AngleRow>,
    /// The pupil sweep.
    pub by_pupil: Vec<PupilRow>,
    /// Seconds of the whole run.
    pub seconds: f64,
    /// The charts written by [`Report::write`] (without `study-view.json`).
    pub files: Vec<PathBuf>,
    /// The CPU model the times were measured on.
    pub cpu: String,
}

/// Run the study (writes nothing).
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let t_all = Instant::now();
    if req.rays.is_empty() || req.rays.contains(&0) || req.truth_rays == 0 || req.check_rays == 0 {
        return Err(Error::Input("rays: expected at least one count, each at least 1".into()));
    }
    let (sys, layers, cdp) = paper()?;
    let eia = render_eia(&sys, layers.clone()).map_err(failed)?;
    let mut opts = ViewOptions::default_for(&sys).map_err(failed)?;
    opts.parallelism = ctx.parallelism;
    opts.retina = Retina::spanning(req.retina, opts.retina.pitch * opts.retina.n as f64).map_err(crate::bad_input)?;
    let ray_img = |s: &System, eye: &Eye, o: &ViewOptions, n: usize| ray_sampled(s, eye, &eia, o, n, true).map_err(failed);
    let fast_img = |s: &System, eye: &Eye, o: &ViewOptions| retinal_image(s, eye, &eia, o).map_err(failed);
    ctx.progress.begin("study view", 2 * (req.rays.len() as u64 + 3) + (req.view_angles.len() + 6) as u64);
    let mut rows = Vec::new();
    for (label, z) in [("on the CDP (3)", cdp), ("10 mm behind (D)", cdp - 10e-3)] {
        let eye = Eye::of_system(&sys, z);
        let truth = ray_img(&sys, &eye, &opts, req.truth_rays)?.luminance();
        ctx.progress.advance(1);
        for &n in &req.rays {
            let t = Instant::now();
            let img = ray_img(&sys, &eye, &opts, n)?.luminance();
            let s = t.elapsed().as_secs_f64();
            let e = relative_l2(&img, &truth);
            let method = "reference".to_string();
            rows.push(Row { case: label.into(), accommodation_z_m: z, method, rays: Some(n), rel_error: e, seconds: s, warnings: None });
            ctx.progress.advance(1);
        }
        for (name, psf) in [("fast (wave kernel)", PsfModel::Wave), ("fast (geometric kernel)", PsfModel::Geometric)] {
            let o = ViewOptions { psf, ..opts.clone() };
            let s = median_seconds(1, 3, || fast_img(&sys, &eye, &o).map(|_| ()))?;
            let img = fast_img(&sys, &eye, &o)?;
            let e = relative_l2(&img.luminance(), &truth);
            let warnings = Some(img.warnings());
            rows.push(Row {
                case: label.into(),
                accommodation_z_m: z,
                method: name.into(),
                rays: None,
                rel_error: e,
                seconds: s,
                warnings,
            });
            ctx.progress.advance(1);
        }
    }
    // The failure regions: the view angle (field angle of the beams) and the pupil (clipping, defocused).
    let mut by_view_angle = Vec::new();
    for &a in &req.view_angles {
        let eye = Eye::of_system(&sys, cdp).at_angle(a);
        let fast = fast_img(&sys, &eye, &opts)?;
        let e = relative_l2(&fast.luminance(), &ray_img(&sys, &eye, &opts, req.check_rays)?.luminance());
        let d = &fast.diagnostics[1];
        let warnings = fast.warnings();
        by_view_angle.push(AngleRow {
            view_angle_rad: a,
            rel_error: e,
            off_axis_energy_fraction: d.off_axis_energy_fraction,
            warned: !warnings.is_empty(),
            warnings,
        });
        ctx.progress.advance(1);
    }
    let mut by_pupil = Vec::new();
    for (pupil, z) in [(4e-3, cdp - 10e-3), (2e-3, cdp - 10e-3), (1e-3, cdp - 10e-3), (1e-3, -0.1), (0.6e-3, -0.2), (1e-3, cdp)] {
        let s = sys.clone().with_pupil(pupil).map_err(failed)?;
        let eye = Eye::of_system(&s, z);
        let fast = fast_img(&s, &eye, &opts)?;
        let e = relative_l2(&fast.luminance(), &ray_img(&s, &eye, &opts, req.check_rays)?.luminance());
        let d = &fast.diagnostics[1];
        let warnings = fast.warnings();
        by_pupil.push(PupilRow {
            pupil_diameter_m: pupil,
            accommodation_z_m: z,
            rel_error: e,
            clipped_energy_fraction: d.clipped_energy_fraction,
            clipped_centroid_error_rad: d.clipped_centroid_error_rad,
            warned: !warnings.is_empty(),
            warnings,
        });
        ctx.progress.advance(1);
    }
    ctx.progress.end();
    Ok(Report {
        retina: RetinaSampling { samples: opts.retina.n, pitch_rad: opts.retina.pitch },
        truth_rays: req.truth_rays,
        rows,
        by_view_angle,
        by_pupil,
        seconds: t_all.elapsed().as_secs_f64(),
        files: Vec::new(),
        cpu: crate::timing::cpu_model(),
    })
}

impl Report {
    /// Write the error-against-time and error-against-view-angle charts (PNG and SVG) and `study-view.json`
    /// into `dir`; returns every file written.
    pub fn write(&mut self, dir: &Path) -> Result<Vec<PathBuf>> {
        let dir = crate::output::out_dir(dir)?;
        let mut chart = LineChart::new(
            format!("Retinal image ({0} x {0}): error against a {1}-ray eye", self.retina.samples, self.truth_rays),
            "time per image (s)",
            "relative L2 error",
        )
        .log(true, true);
        let mut cases: Vec<&str> = Vec::new();
        for r in &self.rows {
            if !cases.contains(&r.case.as_str()) {
                cases.push(&r.case);
            }
        }
        for label in cases {
            let of = |r: &&Row| r.case == label;
            let refs: Vec<(f64, f64)> =
                self.rows.iter().filter(of).filter(|r| r.rays.is_some()).map(|r| (r.seconds, r.rel_error)).collect();
            let (lo, hi) = self.rows.iter().filter(of).filter_map(|r| r.rays).fold((usize::MAX, 0), |(a, b), n| (a.min(n), b.max(n)));
            chart = chart.with(Series::line_points(format!("ray-sampled eye, {lo}-{hi} rays, {label}"), refs));
            for r in self.rows.iter().filter(of).filter(|r| r.rays.is_none()) {
                chart = chart.with(Series::points(format!("{}, {label}", r.method), vec![(r.seconds, r.rel_error)]));
            }
        }
        let mut files = chart.save(&dir.join("view-error-vs-time"))?;
        let pts = |warned: bool| -> Vec<(f64, f64)> {
            self.by_view_angle.iter().filter(|r| r.warned == warned).map(|r| (r.view_angle_rad.to_degrees(), r.rel_error)).collect()
        };
        let angle_chart =
            LineChart::new("Fast method against the ray-sampled eye, in focus, by view angle", "view angle (deg)", "relative L2 error")
                .with(Series::points("no warning", pts(false)))
                .with(Series::points("warned (field angle)", pts(true)));
        files.extend(angle_chart.save(&dir.join("view-error-vs-angle"))?);
        self.files = files;
        let path = dir.join("study-view.json");
        crate::output::write_json(&path, self)?;
        let mut all = self.files.clone();
        all.push(path);
        Ok(all)
    }

    /// The rows for people (what `metaii study view` prints, without the files line).
    pub fn text(&self) -> String {
        let mut s = String::new();
        for r in &self.rows {
            s += &format!(
                "{:>18} {:>24} {:>5} rays: error {:.4}, {:.3} s\n",
                r.case,
                r.method,
                r.rays.map(|n| n.to_string()).unwrap_or_default(),
                r.rel_error,
                r.seconds
            );
        }
        for r in &self.by_view_angle {
            s += &format!(
                "view {:5.1} deg: error {:.4}, off-axis light {:.2}, warned {}\n",
                r.view_angle_rad.to_degrees(),
                r.rel_error,
                r.off_axis_energy_fraction,
                r.warned
            );
        }
        for r in &self.by_pupil {
            s += &format!(
                "pupil {:.1} mm, accommodated at {:7.2} mm: error {:.4}, clipped light {:.2}, warned {}\n",
                r.pupil_diameter_m * 1e3,
                r.accommodation_z_m * 1e3,
                r.rel_error,
                r.clipped_energy_fraction,
                r.warned
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> Request {
        Request { retina: 48, rays: vec![10, 20], truth_rays: 80, check_rays: 40, view_angles: vec![0.0, 12f64.to_radians()] }
    }

    #[test]
    fn more_rays_approach_the_truth_and_a_wide_view_is_warned() {
        let r = run(&tiny(), &Context::new()).unwrap();
        assert_eq!(r.rows.len(), 2 * (2 + 2));
        assert_eq!((r.by_view_angle.len(), r.by_pupil.len()), (2, 6));
        // The fast method warns where the beams are far off axis (12 deg: all the light, MAX_OFF_AXIS_SHARE).
        assert!(!r.by_view_angle[0].warned && r.by_view_angle[1].warned, "{:?}", r.by_view_angle);
        assert!(r.rows.iter().all(|row| row.rel_error.is_finite() && row.rel_error < 1.0), "{:?}", r.rows);
        let dir = tempfile::tempdir().unwrap();
        let mut w = r.clone();
        let files = w.write(dir.path()).unwrap();
        assert_eq!(files.len(), 5);
        let back = crate::view::assert_round_trip(&w);
        assert_eq!(back.rows.len(), w.rows.len());
        assert!(w.text().contains("fast (wave kernel)"));
    }

    #[test]
    fn zero_rays_are_refused_as_input() {
        let e = run(&Request { rays: vec![0], ..tiny() }, &Context::sequential()).unwrap_err();
        assert!(e.is_input(), "{e}");
    }
}
