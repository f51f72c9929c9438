//! `metaii demo`: the toolkit's main job on the built-in paper systems: the first-order model of both systems,
//! the central depth plane against the gap, the resolution map, the paper's Fig. 2, the EIA of the real-mode
//! scene, the focus-cue experiment in both modes, the resolution study, the nanopillar library and the lens its
//! pillars realise. Every part is the report of its own experiment, run with that experiment's defaults.

use crate::context::Context;
use crate::error::Result;
use crate::input::{BUILTIN, load_system};
use crate::output::{out_dir, write_json};
use crate::{fig2, focus_cue, library, render, resolution, system};
use ii_render::system::{DepthPlane, System};
use ndarray::Array2;
use optics_core::plot::{Colormap, Heatmap, LineChart, Series};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The demo has no knobs: every part runs with its experiment's defaults.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Request {}

/// The central depth plane and the depth of field's edges against the gap (AR system), as image vergence from
/// the array (diopters) against the gap (mm).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GapSweep {
    /// `(gap mm, 1/m)` of the central depth plane.
    pub cdp: Vec<(f64, f64)>,
    /// `(gap mm, 1/m)` of the depth of field's near edge.
    pub near: Vec<(f64, f64)>,
    /// `(gap mm, 1/m)` of the far edge (0 at infinity).
    pub far: Vec<(f64, f64)>,
    /// `(gap mm, 1/m)` of the built-in systems' central depth planes.
    pub paper: Vec<(f64, f64)>,
}

/// Limiting pixels per degree over a grid of lens pitches (columns) and pixel pitches (rows).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ResolutionMap {
    /// Lens-pitch range, metres (cell edges).
    pub lens_pitch_m: (f64, f64),
    /// Pixel-pitch range, metres (cell edges).
    pub pixel_pitch_m: (f64, f64),
    /// PPD, `[pixel pitch, lens pitch]`, row 0 the smallest pixel pitch.
    #[serde(skip)]
    pub ppd: Array2<f64>,
}

/// Everything the demo computed; its JSON is what `metaii demo --json` prints.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// The first-order model of each built-in system.
    pub systems: Vec<system::Report>,
    /// The paper's Fig. 2 (ideal lens).
    pub fig2: fig2::Report,
    /// The elemental image array of the paper's real-mode scene.
    pub render: render::Report,
    /// The focus-cue experiment, by mode (`real`, `ar`).
    pub focus_cue: BTreeMap<String, focus_cue::Report>,
    /// Resolution as the eye sees it (AR system).
    pub resolution: resolution::Report,
    /// The nanopillar library by RCWA.
    pub library: library::Report,
    /// The lens realised by that library's pillars.
    pub fig2_library: fig2::Report,
    /// The central depth plane against the gap.
    #[serde(skip)]
    pub gap_sweep: GapSweep,
    /// The resolution map.
    #[serde(skip)]
    pub resolution_map: ResolutionMap,
    /// Files written ([`Report::write`]).
    pub files: Vec<PathBuf>,
    /// Seconds of the computation (the writing not included).
    pub seconds: f64,
}

fn gap_sweep(base: &System, systems: &[System]) -> Result<GapSweep> {
    let f = base.focal_length;
    let mut s = GapSweep::default();
    for i in 0..=400 {
        let g = f * (0.80 + 0.195 * i as f64 / 400.0);
        let sys = base.clone().with_gap(g).map_err(crate::failed)?;
        if let DepthPlane::Finite { z } = sys.central_depth_plane() {
            let gmm = g * 1e3;
            s.cdp.push((gmm, 1.0 / -z));
            if let Some(dof) = sys.depth_of_field() {
                s.near.push((gmm, 1.0 / -dof.z_near));
                s.far.push((gmm, if dof.z_far.is_finite() { 1.0 / -dof.z_far } else { 0.0 }));
            }
        }
    }
    for sys in systems {
        if let DepthPlane::Finite { z } = sys.central_depth_plane() {
            s.paper.push((sys.gap * 1e3, 1.0 / -z));
        }
    }
    Ok(s)
}

/// Pixels per degree at the limiting resolution over lens and pixel pitches (gap, eye and focal length of
/// `base`): where the diagonal ridge of the map lies, pixel and diffraction limits are equal.
fn resolution_map(base: &System) -> ResolutionMap {
    let (nx, ny) = (160, 120);
    let (p0, p1) = (100e-6f64, 1000e-6f64);
    let (d0, d1) = (1e-6f64, 12e-6f64);
    let mut ppd = Array2::zeros((ny, nx));
    for r in 0..ny {
        let d = d0 + (d1 - d0) * (r as f64 + 0.5) / ny as f64;
        for c in 0..nx {
            let mut s = base.clone();
            s.lens_pitch = p0 + (p1 - p0) * (c as f64 + 0.5) / nx as f64;
            // The aperture fills the cell, as in the paper: a larger lens diffracts less.
            s.aperture_width = s.lens_pitch;
            s.pixel_pitch = d;
            ppd[[r, c]] = s.angular_resolution().pixels_per_degree;
        }
    }
    ResolutionMap { lens_pitch_m: (p0, p1), pixel_pitch_m: (d0, d1), ppd }
}

/// Run every part of the demo (nothing is written: [`Report::write`]).
pub fn run(_req: &Request, ctx: &Context) -> Result<Report> {
    let t0 = Instant::now();
    let mut systems = Vec::new();
    let mut loaded = Vec::new();
    for (name, _) in BUILTIN {
        let (sys, source) = load_system(Some(name), name)?;
        systems.push(system::summary(&sys, &source, 8));
        loaded.push(sys);
    }
    let (base, _) = load_system(Some("paper-ar"), "paper-ar")?;
    let gap_sweep = gap_sweep(&base, &loaded)?;
    let resolution_map = resolution_map(&base);
    let fig2 = fig2::run(&fig2::Request::default(), ctx)?;
    let render = render::run(&render::Request::default(), ctx)?;
    let mut focus_cue = BTreeMap::new();
    for mode in [focus_cue::Mode::Real, focus_cue::Mode::Ar] {
        let r = focus_cue::run(&focus_cue::Request { mode, ..Default::default() }, ctx)?;
        focus_cue.insert(mode_name(mode).to_string(), r);
    }
    let resolution = resolution::run(&resolution::Request::default(), ctx)?;
    let library = library::run(&library::Request::default(), ctx)?;
    // The lens realised by that library's pillars, from the library in memory.
    let curves = std::sync::Arc::new((library.library.clone(), "metaii library (this demo's, the paper's cell)".to_string()));
    let fig2_library =
        fig2::run(&fig2::Request { lens: fig2::LensKind::Library, library_curves: Some(curves), ..fig2::Request::default() }, ctx)?;
    Ok(Report {
        systems,
        fig2,
        render,
        focus_cue,
        resolution,
        library,
        fig2_library,
        gap_sweep,
        resolution_map,
        files: Vec::new(),
        seconds: t0.elapsed().as_secs_f64(),
    })
}

fn mode_name(m: focus_cue::Mode) -> &'static str {
    match m {
        focus_cue::Mode::Real => "real",
        focus_cue::Mode::Ar => "ar",
    }
}

impl Report {
    /// Write every part into `dir` (`fig2/`, `focus-cue-real/`, ..., the charts and `summary.md`); returns the
    /// files written and records them in `files`.
    pub fn write(&mut self, dir: &Path) -> Result<Vec<PathBuf>> {
        let dir = out_dir(dir)?;
        let mut files = Vec::new();
        for ((name, _), s) in BUILTIN.iter().zip(&self.systems) {
            let path = dir.join(format!("system-{name}.json"));
            write_json(&path, s)?;
            files.push(path);
        }
        let g = &self.gap_sweep;
        let chart = LineChart::new(
            "Central depth plane and depth of field against gap (f = 5.8 mm, eye at 20 mm)",
            "display-to-array gap g (mm)",
            "image vergence from the array (diopters, 1/m)",
        )
        .with(Series::line("central depth plane", g.cdp.clone()))
        .with(Series::dashed("depth of field, near edge", g.near.clone()))
        .with(Series::dashed("depth of field, far edge", g.far.clone()))
        .with(Series::points("paper's gaps (5 mm, 5.74 mm)", g.paper.clone()));
        files.extend(chart.save(&dir.join("cdp-vs-gap"))?);
        let m = &self.resolution_map;
        let um = |(a, b): (f64, f64)| (a * 1e6, b * 1e6);
        let mut h = Heatmap::new(
            "Limiting angular resolution (gap 5.74 mm, f 5.8 mm, 547 nm)",
            m.ppd.clone(),
            um(m.lens_pitch_m),
            um(m.pixel_pitch_m),
        )
        .labels("lens pitch (um)", "pixel pitch (um)", "pixels per degree");
        h.colormap = Colormap::Viridis;
        files.extend(h.save(&dir.join("resolution-map"))?);
        // Each part into its own folder, created first (a report's write fills a folder it is given).
        let sub = |name: &str| out_dir(&dir.join(name));
        files.extend(self.fig2.write(&sub("fig2")?)?);
        files.extend(self.render.write(&dir.join("eia-paper-real.png"))?);
        for (mode, r) in self.focus_cue.iter_mut() {
            files.extend(r.write(&sub(&format!("focus-cue-{mode}"))?)?);
        }
        files.extend(self.resolution.write(&sub("resolution")?)?);
        files.extend(self.library.write(&sub("library")?)?);
        files.extend(self.fig2_library.write(&sub("fig2-library")?)?);
        let summary = dir.join("summary.md");
        optics_core::io::write_bytes(&summary, self.text().as_bytes())?;
        files.push(summary);
        self.files = files.clone();
        Ok(files)
    }

    /// The summary report (`summary.md`, also what `metaii demo` prints).
    pub fn text(&self) -> String {
        let mut s = String::from(
            "# metaii demo: the paper's systems\n\nWritten by `metaii demo`.\n\n## First-order system model (`metaii system`)\n\n```\n",
        );
        for sys in &self.systems {
            s += &sys.text();
        }
        s += "```\n";
        s += "\n## Figures\n\n- `cdp-vs-gap.png`: central depth plane and depth of field against the gap.\n";
        s += "- `resolution-map.png`: limiting angular resolution (PPD) against lens pitch and pixel pitch, AR gap; \
              the paper's design (460 um, 4.6 um) sits where diffraction, not the pixel, limits.\n";
        s += "\n## The metalens array (`metaii fig2`, the paper's Fig. 2e-h)\n\n```\n";
        s += &self.fig2.text();
        s += "```\n\nFigures in `fig2/`: `fig2e_yz_maps.png` (y-z intensity of all 16 lenses), `fig2f_focal_plane.png`, \
              `fig2g_x_section.png` (with the Airy fit), `fig2h_mtf.png` (with both diffraction limits), \
              `fig2_dispersion.png` (460, 547, 630 nm).\n";
        s += &format!(
            "\n## Elemental image array (`metaii render`)\n\n`eia-paper-real.png`: the paper's real-mode scene (\"3\" on the central depth plane, \"D\" 10 mm behind) rendered by the look-up table in {:.3} ms.\n",
            self.render.render_s * 1e3
        );
        for (mode, r) in &self.focus_cue {
            s += &format!(
                "\n## What the eye sees, {mode} mode (`metaii focus-cue --mode {mode}`)\n\n```\n{}```\n\n`focus-cue-{mode}/contact-sheet.png`: the retinal images (rows: accommodated on each glyph; columns: views), `parallax-vs-pupil.png`: the simulated relative shift against the pinhole prediction for pupils from 0.5 to 4 mm.\n",
                r.text()
            );
        }
        s += &format!(
            "\n## Resolution (`metaii resolution`, AR system)\n\n```\n{}```\n\nFigures in `resolution/`: `rings.png` (the ring target's retinal image), `ring-modulation.png`, `through-focus.png`, `eyebox-vs-fnumber.png`.\n",
            self.resolution.text()
        );
        s += &format!(
            "\n## Nanopillar library (`metaii library`, RCWA with Li's rule, 197 orders)\n\n```\n{}\n```\n\n`library/library-phase.png` and `library-t00.png`: phase and zero-order transmission against width at 460, 547 and 630 nm.\n",
            self.library.text()
        );
        s += "\n## The pillar-realised lens (`metaii fig2 --lens library`)\n\nEach 416 nm cell holds the pillar of the 8-level set \
              whose delay is nearest the hyperbolic phase, transmitting its own RCWA amplitude and phase at each wavelength; \
              compare the efficiency and Strehl ratio with the ideal lens above.\n\n```\n";
        s += &self.fig2_library.text();
        s += "```\n\nFigures in `fig2-library/`.\n";
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gap_sweep_passes_through_the_paper_systems_and_the_map_peaks_at_fine_pixels() {
        let (ar, _) = load_system(Some("paper-ar"), "paper-ar").unwrap();
        let (real, _) = load_system(Some("paper-real"), "paper-real").unwrap();
        let s = gap_sweep(&ar, &[real.clone(), ar.clone()]).unwrap();
        // The real mode's CDP at 36.25 mm: 27.6 diopters at the 5 mm gap.
        let (g, d) = s.paper[0];
        assert!((g - 5.0).abs() < 1e-12 && (d - 1.0 / 36.25e-3).abs() < 1e-9, "{:?}", s.paper);
        // The vergence falls monotonically towards g = f, where the plane goes to infinity.
        assert!(s.cdp.windows(2).all(|w| w[1].1 < w[0].1), "not monotonic");
        assert!(s.cdp.iter().all(|&(g, _)| g < ar.focal_length * 1e3));
        let m = resolution_map(&ar);
        assert_eq!(m.ppd.dim(), (120, 160));
        // At the largest lens pitch, a finer pixel never resolves less; with the finest pixel, diffraction
        // limits, so a larger lens (its aperture fills the cell) resolves more.
        let col = m.ppd.column(159);
        assert!(col.windows(2).into_iter().all(|w| w[0] >= w[1] - 1e-9), "{col:?}");
        let row = m.ppd.row(0);
        assert!(row.windows(2).into_iter().all(|w| w[1] > w[0]), "{row:?}");
    }
}
