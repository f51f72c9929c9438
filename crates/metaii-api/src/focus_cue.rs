//! `metaii focus-cue`: the paper's focus-cue and motion-parallax experiment (Sec. 3.1, Fig. 3b-g in real mode;
//! Fig. 4's set-up in AR mode): two glyphs at two depths, the eye accommodated on each and viewed from
//! several angles, then the parallax against the pupil diameter (ii-view's [`ii_view::focus::focus_cue`]).

use crate::context::Context;
use crate::error::{Result, bad_input};
use crate::input::{builtin_scene, load_system};
use crate::view::{Diagnostics, Optics, finite, write_retina};
use ii_render::scene::{Layer, Scene};
use ii_render::system::System;
use ii_view::focus::{FocusCue, focus_cue};
use ndarray::Array3;
use optics_core::plot::{Colormap, HeatmapGrid, LineChart, Origin, Series};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The paper's experiment set-up.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Real mode (Fig. 3): gap 5 mm, "3" on the CDP (-36.25 mm), "D" 10 mm behind.
    #[default]
    Real,
    /// AR mode (Fig. 4): gap 5.74 mm, "3" at 80 mm, "D" at 300 mm.
    Ar,
}

impl Mode {
    /// The mode's built-in system and scene name (`paper-real` or `paper-ar`).
    pub fn builtin(self) -> &'static str {
        match self {
            Mode::Real => "paper-real",
            Mode::Ar => "paper-ar",
        }
    }
}

/// What to run, in SI units; `Default` is the command's defaults (real mode, views at -1, 0 and 1 deg, pupils
/// from 0.5 to 4 mm).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// Which of the paper's set-ups: its built-in system and scene are the defaults.
    pub mode: Mode,
    /// System file or built-in name; `None` is the mode's.
    pub system: Option<String>,
    /// Scene file with the two glyph layers, near first; `None` is the mode's built-in scene.
    pub scene: Option<PathBuf>,
    /// View angles (rad), at least two: the parallax is between the first and the last.
    pub angles: Vec<f64>,
    /// Pupil diameters of the parallax-against-pupil sweep (m).
    pub pupils: Vec<f64>,
    /// Retina and kernel.
    pub optics: Optics,
}

impl Default for Request {
    fn default() -> Self {
        Request {
            mode: Mode::Real,
            system: None,
            scene: None,
            angles: vec![-1f64.to_radians(), 0.0, 1f64.to_radians()],
            pupils: [0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0, 4.0].iter().map(|d| d * 1e-3).collect(),
            optics: Optics::default(),
        }
    }
}

/// One glyph in one case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Glyph {
    /// The glyph's name (its image's file stem).
    pub name: String,
    /// Its layer's depth.
    pub z_m: f64,
    /// Normalised gradient energy relative to its ideal (pinhole-eye) image.
    pub sharpness: f64,
    /// Normalised gradient energy of the simulated image.
    pub gradient_energy_per_rad2: f64,
    /// Simulated centroid `(psi_x, psi_y)`.
    pub centroid_rad: [f64; 2],
    /// Where a pinhole eye sees its light-weighted centre, `psi_x`.
    pub predicted_x_rad: f64,
}

/// One accommodation and view.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Case {
    /// The accommodated plane.
    pub accommodation_z_m: f64,
    /// The view angle.
    pub view_angle_rad: f64,
    /// Per glyph, near first.
    pub glyphs: Vec<Glyph>,
    /// The green channel's diagnostics (the glyphs are white; green carries the fewest approximations).
    pub diagnostics: Diagnostics,
    /// The image's warnings.
    pub warnings: Vec<String>,
    /// The whole scene's retinal irradiance `(3, n, n)` (not in the JSON).
    #[serde(skip)]
    pub image: Array3<f64>,
}

/// The simulated parallax at one accommodation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParallaxAt {
    /// The accommodated plane.
    pub accommodation_z_m: f64,
    /// Simulated relative shift (near against far) between the first and the last view.
    pub parallax_simulated_rad: Option<f64>,
}

/// The parallax at one pupil diameter (eye accommodated on the near glyph).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParallaxByPupil {
    /// Pupil diameter.
    pub pupil_diameter_m: f64,
    /// The pinhole prediction.
    pub parallax_predicted_rad: f64,
    /// The fast method's.
    pub parallax_simulated_rad: Option<f64>,
}

/// What the report's figures mean, in words (printed with the figures).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Definitions {
    /// The view angle.
    pub view_angle: String,
    /// The sharpness.
    pub sharpness: String,
    /// The centroid.
    pub centroid: String,
    /// The parallax.
    pub parallax: String,
}

impl Default for Definitions {
    fn default() -> Self {
        Definitions {
            view_angle: "rotation of the eye about the y axis through the array centre: pupil centre at (d sin a, 0, d cos a), looking at the array centre; positive moves the eye to +x".into(),
            sharpness: "normalised gradient energy sum|grad I|^2 / sum I^2 over the glyph's window, relative to the glyph's ideal (pinhole-eye) image on the same retina".into(),
            centroid: "intensity-weighted centroid of the glyph imaged alone, in camera angles, over its ideal bounding box grown by 10 % of its size".into(),
            parallax: "change of (near glyph - far glyph) centroid x between the first and the last view; predicted from the glyphs' light-weighted centres seen from the pupil centre".into(),
        }
    }
}

/// The retina's sampling as printed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RetinaSampling {
    /// Samples per side.
    pub samples: usize,
    /// Angular pitch (rad).
    pub pitch_rad: f64,
}

/// The experiment's figures; serialises to the JSON of `metaii focus-cue --json` (and its `focus-cue.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// `real` or `ar`.
    pub mode: Mode,
    /// The system's source (`built-in:NAME` or the path).
    pub system: String,
    /// The scene file, or `built-in:NAME`.
    pub scene: PathBuf,
    /// Every case, accommodation-major (near glyph first), then by view.
    pub cases: Vec<Case>,
    /// Predicted relative shift of the near glyph against the far one between the first and last views.
    pub parallax_predicted_rad: f64,
    /// Simulated relative shift with the eye on the near glyph.
    pub parallax_simulated_rad: Option<f64>,
    /// Simulated relative shift per accommodation.
    pub parallax_simulated_by_accommodation: Vec<ParallaxAt>,
    /// The pupil diameter of the cases.
    pub pupil_diameter_m: f64,
    /// How far the pupil centre moves between the first and the last view, `d (sin a_last - sin a_first)`.
    pub eye_travel_m: f64,
    /// The parallax against the pupil diameter.
    pub parallax_by_pupil: Vec<ParallaxByPupil>,
    /// What the figures mean.
    pub definitions: Definitions,
    /// The retina's sampling.
    pub retina: RetinaSampling,
    /// Seconds of the focus-cue cases.
    pub cue_s: f64,
    /// Seconds of the pupil sweep.
    pub sweep_s: f64,
    /// Seconds of the whole run.
    pub seconds: f64,
    /// Every warning of the scene, the system and the images, sorted, once each.
    pub warnings: Vec<String>,
    /// Files written by [`Report::write`] (empty before).
    pub files: Vec<PathBuf>,
    /// The system's name, for the figures' titles (not in the JSON).
    #[serde(skip)]
    pub system_name: String,
}

fn glyph_name(l: &Layer) -> String {
    Path::new(&l.source).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| l.source.clone())
}

fn cases(fc: &FocusCue, glyphs: &[Layer]) -> Vec<Case> {
    fc.cases
        .iter()
        .map(|c| Case {
            accommodation_z_m: c.accommodation_z,
            view_angle_rad: c.view_angle,
            glyphs: c
                .glyphs
                .iter()
                .zip(glyphs)
                .map(|(g, l)| Glyph {
                    name: glyph_name(l),
                    z_m: g.z,
                    sharpness: g.sharpness,
                    gradient_energy_per_rad2: g.gradient_energy,
                    centroid_rad: [g.centroid.0, g.centroid.1],
                    predicted_x_rad: g.predicted_x,
                })
                .collect(),
            diagnostics: Diagnostics::from(&c.image.diagnostics[1]),
            warnings: c.image.warnings(),
            image: c.image.data.clone(),
        })
        .collect()
}

/// Run the experiment (writes nothing).
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let t0 = Instant::now();
    let (sys, source) = load_system(req.system.as_deref(), req.mode.builtin())?;
    run_since(req, sys, source, ctx, t0)
}

/// The experiment on a system the caller has built (overrides applied, say); `source` names it in the report.
/// The request's `system` is not read; its `mode` still picks the built-in scene when `scene` is `None`.
pub fn run_on(req: &Request, sys: System, source: String, ctx: &Context) -> Result<Report> {
    run_since(req, sys, source, ctx, Instant::now())
}

fn run_since(req: &Request, sys: System, source: String, ctx: &Context, t0: Instant) -> Result<Report> {
    let name = req.mode.builtin();
    let (sys, opts) = req.optics.apply(sys, ctx)?;
    let (scene, scene_path) = match &req.scene {
        Some(p) => (Scene::from_file(p, &sys, ctx.max_memory).map_err(bad_input)?, p.clone()),
        None => (builtin_scene(name, &sys)?, PathBuf::from(format!("built-in:{name}"))),
    };
    let glyphs = scene.layers.clone();
    if glyphs.len() != 2 {
        return Err(bad_input(format!("{}: expected two glyph layers (near and far), got {}", scene_path.display(), glyphs.len())));
    }
    let angles = &req.angles;
    if angles.len() < 2 {
        return Err(bad_input("--angles: expected at least two views (the parallax is between the first and the last)"));
    }
    if req.pupils.is_empty() {
        return Err(bad_input("--pupils: expected at least one value"));
    }
    let accommodations = [glyphs[0].z, glyphs[1].z];
    let mut warnings = scene.warnings.clone();
    warnings.extend(sys.warnings());
    ctx.progress.begin("focus-cue", 1 + req.pupils.len() as u64);
    let t = Instant::now();
    let fc = focus_cue(&sys, &glyphs, &accommodations, angles, &opts).map_err(bad_input)?;
    let cue_s = t.elapsed().as_secs_f64();
    ctx.progress.advance(1);
    // Parallax against pupil: the pinhole prediction holds for pupils smaller than the eye's travel.
    let t = Instant::now();
    let (first, last) = (angles[0], angles[angles.len() - 1]);
    let mut sweep = Vec::new();
    for &d in &req.pupils {
        let s = sys.clone().with_pupil(d).map_err(|e| bad_input(format!("--pupils: {e}")))?;
        let r = focus_cue(&s, &glyphs, &accommodations[..1], &[first, last], &opts).map_err(bad_input)?;
        sweep.push(ParallaxByPupil {
            pupil_diameter_m: d,
            parallax_predicted_rad: r.parallax_predicted,
            parallax_simulated_rad: finite(r.parallax_simulated[0]),
        });
        ctx.progress.advance(1);
    }
    ctx.progress.end();
    let sweep_s = t.elapsed().as_secs_f64();
    for c in &fc.cases {
        warnings.extend(c.image.warnings());
    }
    warnings.sort();
    warnings.dedup();
    Ok(Report {
        mode: req.mode,
        system: source,
        scene: scene_path,
        cases: cases(&fc, &glyphs),
        parallax_predicted_rad: fc.parallax_predicted,
        parallax_simulated_rad: finite(fc.parallax_simulated[0]),
        parallax_simulated_by_accommodation: fc
            .accommodations
            .iter()
            .zip(&fc.parallax_simulated)
            .map(|(&z, &p)| ParallaxAt { accommodation_z_m: z, parallax_simulated_rad: finite(p) })
            .collect(),
        pupil_diameter_m: sys.pupil_diameter,
        eye_travel_m: sys.eye_relief * (last.sin() - first.sin()),
        parallax_by_pupil: sweep,
        definitions: Definitions::default(),
        retina: RetinaSampling { samples: opts.retina.n, pitch_rad: opts.retina.pitch },
        cue_s,
        sweep_s,
        seconds: t0.elapsed().as_secs_f64(),
        warnings,
        files: Vec::new(),
        system_name: sys.name.clone(),
    })
}

impl Report {
    /// Write the retinal image of every case (linear 16-bit RGB), the contact sheet of them all, the
    /// parallax-against-pupil chart and `focus-cue.json` (this report, its `files` included) into `dir`.
    pub fn write(&mut self, dir: &Path) -> Result<Vec<PathBuf>> {
        let dir = crate::output::out_dir(dir)?;
        let views = (self.cases.len() / 2).max(1);
        let mut files = Vec::new();
        let mut panels = Vec::new();
        for (i, c) in self.cases.iter().enumerate() {
            let path = dir.join(format!("retina-acc{}-view{:+.1}deg.png", i / views, c.view_angle_rad.to_degrees()));
            write_retina(&path, &c.image)?;
            files.push(path);
            let which = c.glyphs.get(i / views).map_or("?", |g| g.name.as_str());
            panels.push((
                format!("on {} ({:.2} mm), {:+.1} deg", which, c.accommodation_z_m * 1e3, c.view_angle_rad.to_degrees()),
                c.image.sum_axis(ndarray::Axis(0)),
            ));
        }
        let half = (self.retina.samples as f64 * self.retina.pitch_rad / 2.0).to_degrees();
        let max = panels.iter().flat_map(|(_, p)| p.iter()).fold(0.0f64, |m, &v| m.max(v)).max(1e-12);
        let sheet = HeatmapGrid {
            title: format!(
                "Retinal images: accommodation (rows) and view (columns); {} pupil {:.1} mm",
                self.system_name,
                self.pupil_diameter_m * 1e3
            ),
            panels,
            columns: views,
            x_extent: (-half, half),
            y_extent: (-half, half),
            origin: Origin::Upper,
            x_label: "camera angle x (deg)".into(),
            y_label: "camera angle y (deg)".into(),
            value_label: "retinal irradiance (white layer in focus = 1)".into(),
            colormap: Colormap::Gray,
            value_range: (0.0, max),
            size: (540 * views as u32 + 200, 500 * 2 + 120),
        };
        files.extend(sheet.save(&dir.join("contact-sheet"))?);
        let (first, last) = match (self.cases.first(), self.cases.get(views - 1)) {
            (Some(a), Some(b)) => (a.view_angle_rad, b.view_angle_rad),
            _ => (0.0, 0.0),
        };
        let sweep = &self.parallax_by_pupil;
        let nan = f64::NAN;
        let chart = LineChart::new(
            format!(
                "Motion parallax of the near glyph against the far one, {:+.1} to {:+.1} deg views",
                first.to_degrees(),
                last.to_degrees()
            ),
            "pupil diameter (mm)",
            "relative shift (mrad)",
        )
        .with(Series::line_points(
            "simulated (fast method)",
            sweep.iter().map(|p| (p.pupil_diameter_m * 1e3, p.parallax_simulated_rad.unwrap_or(nan) * 1e3)).collect(),
        ))
        .with(Series::dashed(
            "pinhole prediction",
            sweep.iter().map(|p| (p.pupil_diameter_m * 1e3, p.parallax_predicted_rad * 1e3)).collect(),
        ))
        .with(Series::points(
            format!("eye travel {:.2} mm", self.eye_travel_m * 1e3),
            vec![(self.eye_travel_m * 1e3, sweep.first().map_or(nan, |p| p.parallax_predicted_rad) * 1e3)],
        ));
        files.extend(chart.save(&dir.join("parallax-vs-pupil"))?);
        let path = dir.join("focus-cue.json");
        files.push(path.clone());
        self.files = files;
        crate::output::write_json(&path, self)?;
        Ok(self.files.clone())
    }

    /// A few lines for people (what `metaii focus-cue` prints).
    pub fn text(&self) -> String {
        let nan = f64::NAN;
        let mut s = String::new();
        for c in &self.cases {
            s += &format!(
                "accommodated at {:8.2} mm, view {:+.1} deg: {}\n",
                c.accommodation_z_m * 1e3,
                c.view_angle_rad.to_degrees(),
                c.glyphs
                    .iter()
                    .map(|g| format!("{} sharpness {:.3}, centroid x {:+.3} mrad", g.name, g.sharpness, g.centroid_rad[0] * 1e3))
                    .collect::<Vec<_>>()
                    .join("; ")
            );
        }
        s += &format!(
            "parallax (near against far, first to last view): predicted {:+.3} mrad, simulated {:+.3} mrad (pupil {:.1} mm)\n",
            self.parallax_predicted_rad * 1e3,
            self.parallax_simulated_rad.unwrap_or(nan) * 1e3,
            self.pupil_diameter_m * 1e3
        );
        for p in &self.parallax_by_pupil {
            s += &format!(
                "  pupil {:.2} mm: simulated {:+.3} mrad\n",
                p.pupil_diameter_m * 1e3,
                p.parallax_simulated_rad.unwrap_or(nan) * 1e3
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(mode: Mode) -> Request {
        Request { mode, pupils: vec![1e-3], optics: Optics { retina: 128, ..Optics::default() }, ..Request::default() }
    }

    #[test]
    fn the_focus_cue_and_the_parallax_have_the_papers_signs() {
        let r = run(&small(Mode::Real), &Context::new()).unwrap();
        assert_eq!(r.cases.len(), 6, "two accommodations x three views");
        let s = |i: usize, k: usize| r.cases[i].glyphs[k].sharpness;
        // Fig. 3: accommodated on the near "3" it is the sharper glyph, on the far "D" the reverse.
        assert!(s(1, 0) > s(1, 1) && s(4, 1) > s(4, 0), "{} {} {} {}", s(1, 0), s(1, 1), s(4, 0), s(4, 1));
        assert!(r.parallax_predicted_rad < 0.0);
        // The pupil centre's travel is d (sin 1 deg - sin -1 deg) at the 20 mm relief.
        assert!((r.eye_travel_m - 0.02 * 2.0 * 1f64.to_radians().sin()).abs() < 1e-12);
        assert_eq!(r.cases[0].glyphs[0].name, "three");
        assert_eq!(r.system, "built-in:paper-real");
    }

    #[test]
    fn bad_input_is_refused_as_input() {
        let ctx = Context::sequential();
        let e = run(&Request { angles: vec![0.0], ..small(Mode::Ar) }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--angles: expected at least two views"), "{e}");
        let e = run(&Request { pupils: vec![], ..small(Mode::Ar) }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--pupils:"), "{e}");
        let e = run(&Request { pupils: vec![-1e-3], ..small(Mode::Ar) }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--pupils:"), "{e}");
    }

    #[test]
    fn the_report_round_trips_through_json_and_writes_its_files() {
        let mut r = run(&Request { optics: Optics { retina: 64, ..Optics::default() }, ..small(Mode::Ar) }, &Context::new()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let files = r.write(dir.path()).unwrap();
        assert_eq!(files.len(), 6 + 2 + 2 + 1);
        assert!(files.iter().all(|f| f.starts_with(dir.path()) && f.is_file()));
        let saved: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("focus-cue.json")).unwrap()).unwrap();
        assert_eq!(saved, serde_json::from_str::<serde_json::Value>(&serde_json::to_string(&r).unwrap()).unwrap());
        let back = crate::view::assert_round_trip(&r);
        assert_eq!(back.cases.len(), r.cases.len());
        assert!(r.text().contains("parallax (near against far"));
    }
}
