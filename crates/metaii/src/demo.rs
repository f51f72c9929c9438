//! `metaii demo`: the toolkit's main job on the built-in paper systems.

use crate::inputs::{BUILTIN, load_system, out_dir, write_json};
use anyhow::Result;
use ii_render::system::DepthPlane;
use metaii_api::system::summary;
use ndarray::Array2;
use optics_core::plot::{Colormap, Heatmap, LineChart, Series};
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `metaii demo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output directory.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Pixels per degree at the limiting resolution over a grid of lens and pixel pitches (gap, eye and focal
/// length of `base`): where the diagonal ridge of the map lies, pixel and diffraction limits are equal.
fn resolution_map(base: &ii_render::system::System) -> Result<Heatmap> {
    let (nx, ny) = (160, 120);
    let (p0, p1) = (100e-6f64, 1000e-6f64); // lens pitch
    let (d0, d1) = (1e-6f64, 12e-6f64); // pixel pitch
    let mut map = Array2::zeros((ny, nx));
    for r in 0..ny {
        let d = d0 + (d1 - d0) * (r as f64 + 0.5) / ny as f64;
        for c in 0..nx {
            let p = p0 + (p1 - p0) * (c as f64 + 0.5) / nx as f64;
            let mut s = base.clone();
            s.lens_pitch = p;
            s.pixel_pitch = d;
            map[[r, c]] = s.angular_resolution().pixels_per_degree;
        }
    }
    let mut h =
        Heatmap::new("Limiting angular resolution (gap 5.74 mm, f 5.8 mm, 547 nm)", map, (p0 * 1e6, p1 * 1e6), (d0 * 1e6, d1 * 1e6))
            .labels("lens pitch (um)", "pixel pitch (um)", "pixels per degree");
    h.colormap = Colormap::Viridis;
    Ok(h)
}

/// Run the demo.
pub fn run(a: Args) -> Result<()> {
    let t0 = Instant::now();
    let dir = out_dir(&a.out)?;
    let mut files = Vec::new();
    let mut systems = Vec::new();
    // The paper's gaps, marked on the chart below: the central depth plane of each built-in system.
    let mut marks = Vec::new();
    let mut report = String::from(
        "# metaii demo: the paper's systems\n\nWritten by `metaii demo`.\n\n## First-order system model (`metaii system`)\n\n```\n",
    );
    for (name, _) in BUILTIN {
        let (sys, source) = load_system(Some(name), name)?;
        let s = summary(&sys, &source, 8);
        let path = dir.join(format!("system-{name}.json"));
        write_json(&path, &s)?;
        files.push(path);
        report += &s.text();
        systems.push(s);
        if let DepthPlane::Finite { z } = sys.central_depth_plane() {
            marks.push((sys.gap * 1e3, 1.0 / -z));
        }
    }
    report += "```\n";
    // The central depth plane and depth of field against the gap: how sharply the paper's AR set-up
    // depends on g - f.
    let (base, _) = load_system(Some("paper-ar"), "paper-ar")?;
    let f = base.focal_length;
    let (mut cdp, mut near, mut far) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..=400 {
        let g = f * (0.80 + 0.195 * i as f64 / 400.0);
        let s = base.clone().with_gap(g)?;
        if let DepthPlane::Finite { z } = s.central_depth_plane() {
            let (gmm, d) = (g * 1e3, 1.0 / -z);
            cdp.push((gmm, d));
            if let Some(dof) = s.depth_of_field() {
                near.push((gmm, 1.0 / -dof.z_near));
                far.push((gmm, if dof.z_far.is_finite() { 1.0 / -dof.z_far } else { 0.0 }));
            }
        }
    }
    let chart = LineChart::new(
        "Central depth plane and depth of field against gap (f = 5.8 mm, eye at 20 mm)",
        "display-to-array gap g (mm)",
        "image vergence from the array (diopters, 1/m)",
    )
    .with(Series::line("central depth plane", cdp))
    .with(Series::dashed("depth of field, near edge", near))
    .with(Series::dashed("depth of field, far edge", far))
    .with(Series::points("paper's gaps (5 mm, 5.74 mm)", marks));
    files.extend(chart.save(&dir.join("cdp-vs-gap"))?);
    files.extend(resolution_map(&base)?.save(&dir.join("resolution-map"))?);
    report += "\n## Figures\n\n- `cdp-vs-gap.png`: central depth plane and depth of field against the gap.\n";
    report += "- `resolution-map.png`: limiting angular resolution (PPD) against lens pitch and pixel pitch, AR gap; \
               the paper's design (460 um, 4.6 um) sits where diffraction, not the pixel, limits.\n";
    // The paper's Fig. 2: the metalens array simulated end to end.
    let fig2_args = crate::fig2::Args {
        system: None,
        lens: crate::fig2::LensKind::Ideal,
        levels: 8,
        library: None,
        wavelengths: "460nm,547nm,630nm".into(),
        focal_sigma: None,
        phase_sigma: None,
        seed: 1,
        z_min: None,
        z_max: None,
        z_samples: 401,
        fine: false,
        out: dir.join("fig2"),
        json: true,
    };
    let fig2 = crate::fig2::compute(&fig2_args)?;
    files.extend(fig2.files.iter().cloned());
    report += "\n## The metalens array (`metaii fig2`, the paper's Fig. 2e-h)\n\n```\n";
    report += &fig2.text();
    report += "```\n\nFigures in `fig2/`: `fig2e_yz_maps.png` (y-z intensity of all 16 lenses), `fig2f_focal_plane.png`, \
               `fig2g_x_section.png` (with the Airy fit), `fig2h_mtf.png` (with both diffraction limits), \
               `fig2_dispersion.png` (460, 547, 630 nm).\n";
    // The paper's real-mode scene as an elemental image array.
    let eia = dir.join("eia-paper-real.png");
    let (real, _) = load_system(Some("paper-real"), "paper-real")?;
    let scene_path = crate::inputs::data_path("scenes/paper-real.toml");
    let scene = ii_render::scene::Scene::from_file(&scene_path, &real)?;
    let table = ii_render::lut::SeparableLut::build(&real, &scene.layers, &Default::default())?;
    let [nx, ny] = real.resolution;
    let mut pixels = vec![0u8; nx * ny * 3];
    let t = Instant::now();
    table.render(&scene, &mut pixels)?;
    let render_ms = t.elapsed().as_secs_f64() * 1e3;
    optics_core::io::write_png_rgb8_bytes(&eia, nx as u32, ny as u32, pixels)?;
    files.push(eia);
    report += &format!(
        "\n## Elemental image array (`metaii render`)\n\n`eia-paper-real.png`: the paper's real-mode scene (\"3\" on the central depth plane, \"D\" 10 mm behind) rendered by the look-up table in {render_ms:.3} ms.\n"
    );
    // What an eye sees: the paper's focus-cue and parallax experiment, real mode (Fig. 3) and AR mode (Fig. 4).
    let mut cues = serde_json::Map::new();
    let ctx = metaii_api::Context::new();
    for (mode, label) in [(metaii_api::focus_cue::Mode::Real, "real"), (metaii_api::focus_cue::Mode::Ar, "ar")] {
        let req = metaii_api::focus_cue::Request { mode, ..Default::default() };
        let mut v = metaii_api::focus_cue::run(&req, &ctx)?;
        files.extend(v.write(&dir.join(format!("focus-cue-{label}")))?);
        report += &format!(
            "\n## What the eye sees, {label} mode (`metaii focus-cue --mode {label}`)\n\n```\n{}```\n\n`focus-cue-{label}/contact-sheet.png`: the retinal images (rows: accommodated on each glyph; columns: views), `parallax-vs-pupil.png`: the simulated relative shift against the pinhole prediction for pupils from 0.5 to 4 mm.\n",
            v.text()
        );
        cues.insert(label.into(), serde_json::to_value(&v)?);
    }
    // Resolution as the eye sees it (Fig. 5a and Sec. S6).
    let mut res = metaii_api::resolution::run(&Default::default(), &ctx)?;
    files.extend(res.write(&dir.join("resolution"))?);
    report += &format!(
        "\n## Resolution (`metaii resolution`, AR system)\n\n```\n{}```\n\nFigures in `resolution/`: `rings.png` (the ring target's retinal image), `ring-modulation.png`, `through-focus.png`, `eyebox-vs-fnumber.png`.\n",
        res.text()
    );
    // The nanopillar library by RCWA (the paper's Fig. S1).
    let lib_report = crate::rcwa::library_compute(&crate::rcwa::LibraryArgs {
        out: dir.join("library"),
        config: None,
        period: None,
        height: None,
        n_pillar: None,
        n_substrate: None,
        shape: None,
        gap: None,
        widths: None,
        wavelengths: None,
        harmonics: None,
        levels: None,
        factorization: None,
        json: true,
    })?;
    let (lib, lib_text) = (metaii_api::output::to_value(&lib_report)?, lib_report.text());
    for f in lib["files"].as_array().into_iter().flatten() {
        files.push(PathBuf::from(f.as_str().unwrap_or_default()));
    }
    report += &format!(
        "\n## Nanopillar library (`metaii library`, RCWA with Li's rule, 197 orders)\n\n```\n{lib_text}\n```\n\n`library/library-phase.png` and `library-t00.png`: phase and zero-order transmission against width at 460, 547 and 630 nm.\n"
    );
    // The lens realised by that library's 8 pillars, next to the ideal lens above.
    let pillar_args = crate::fig2::Args {
        lens: crate::fig2::LensKind::Library,
        library: Some(dir.join("library").join("library.csv")),
        out: dir.join("fig2-library"),
        ..fig2_args
    };
    let fig2_lib = crate::fig2::compute(&pillar_args)?;
    files.extend(fig2_lib.files.iter().cloned());
    report += "\n## The pillar-realised lens (`metaii fig2 --lens library`)\n\nEach 416 nm cell holds the pillar of the 8-level set \
               whose delay is nearest the hyperbolic phase, transmitting its own RCWA amplitude and phase at each wavelength; \
               compare the efficiency and Strehl ratio with the ideal lens above.\n\n```\n";
    report += &fig2_lib.text();
    report += "```\n\nFigures in `fig2-library/`.\n";
    let rpath = dir.join("summary.md");
    optics_core::io::write_bytes(&rpath, report.as_bytes())?;
    files.push(rpath);
    let secs = t0.elapsed().as_secs_f64();
    if a.json {
        crate::inputs::print_json(
            &json!({ "systems": systems, "fig2": fig2, "focus_cue": cues, "resolution": res, "library": lib, "fig2_library": fig2_lib, "files": files, "seconds": secs }),
        )
    } else {
        print!("{report}");
        println!("\nwrote {} files to {} in {:.2} s", files.len(), dir.display(), secs);
        Ok(())
    }
}
