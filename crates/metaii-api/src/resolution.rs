//! `metaii resolution`: resolution as the eye sees it, on the paper's AR system by default: the ring target
//! and its PPD (Fig. 5a: 33 voxels resolved, 14.4 PPD), through-focus modulation of gratings at the AR depths,
//! and the eyebox against the lens F-number with the central depth plane held (Sec. S6). The models are
//! ii-view's [`ii_view::resolution`].

use crate::context::Context;
use crate::error::{Result, bad_input, failed};
use crate::input::load_system;
use ii_render::system::DepthPlane;
use ii_view::eye::Retina;
use ii_view::image::ViewOptions;
use ii_view::resolution::{MAX_CROSSTALK, RESOLVED_MODULATION, eyebox_scan, eyebox_width, rings, through_focus};
use ndarray::Array2;
use optics_core::plot::{Colormap, Heatmap, LineChart, Origin, Series};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to measure, in SI units; `Default` is the command's defaults (the paper's ring target).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// System file or built-in name; `None` is `paper-ar`, where the paper measured its resolution.
    pub system: Option<String>,
    /// Signed depth of the ring target (m; the paper: 355 mm in front of the array, -0.355).
    pub ring_z: f64,
    /// Ring width (m; the paper: 14.2 mm / 33 voxels at 355 mm, 0.4303 mm on the display's scale).
    pub ring_width: f64,
    /// Angular frequency of the through-focus grating (cycles per degree).
    pub cycles_per_degree: f64,
}

impl Default for Request {
    fn default() -> Self {
        Request { system: None, ring_z: -355e-3, ring_width: 0.4303e-3, cycles_per_degree: 3.0 }
    }
}

/// One ring width of the sweep for the resolution limit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RingWidth {
    /// Ring width.
    pub ring_width_m: f64,
    /// Its angle from the pupil centre.
    pub ring_rad: f64,
    /// Pairs resolved from the centre out.
    pub resolved_pairs: usize,
    /// Michelson modulation of each pair.
    pub modulation: Vec<f64>,
}

/// The paper's measurement (Fig. 5a).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PaperRings {
    /// Voxels across the resolved rings.
    pub resolved_voxels: usize,
    /// Pixels per degree.
    pub ppd: f64,
}

/// The ring target.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Rings {
    /// Its depth.
    pub z_m: f64,
    /// Ring width.
    pub ring_width_m: f64,
    /// One ring's angle from the pupil centre.
    pub ring_rad: f64,
    /// Michelson modulation of each of the 8 pairs, from the centre out.
    pub modulation: Vec<f64>,
    /// Pairs resolved (modulation at least `threshold_modulation`) from the centre out.
    pub resolved_pairs: usize,
    /// Voxels across the resolved part, `1 + 4 k`.
    pub resolved_voxels: usize,
    /// Resolved voxels per degree.
    pub ppd: f64,
    /// The modulation a resolved pair needs.
    pub threshold_modulation: f64,
    /// Ring widths from half to 2 times the target's.
    pub sweep: Vec<RingWidth>,
    /// PPD of the finest width with all 8 pairs resolved (`None` when none is).
    pub limit_ppd: Option<f64>,
    /// The paper's figures.
    pub paper: PaperRings,
    /// The ring target's retinal luminance, row 0 at the top (not in the JSON).
    #[serde(skip)]
    pub image: Array2<f64>,
}

/// Through-focus modulation of one grating.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GratingLayer {
    /// The grating's depth.
    pub layer_z_m: f64,
    /// The accommodation that focuses it, `1 / (d - z)`.
    pub intended_vergence_per_m: f64,
    /// The accommodation of the highest modulation.
    pub peak_vergence_per_m: f64,
    /// The highest modulation.
    pub peak_modulation: f64,
    /// Retinal modulation over grating modulation at each of `vergences_per_m`.
    pub modulation: Vec<f64>,
}

/// The through-focus study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThroughFocus {
    /// The gratings' angular frequency.
    pub cycles_per_degree: f64,
    /// The accommodations, dioptres from the eye.
    pub vergences_per_m: Vec<f64>,
    /// Gratings at 80 mm, 300 mm and the central depth plane when it is virtual.
    pub layers: Vec<GratingLayer>,
}

/// The eyebox at one F-number.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EyeboxAt {
    /// `f / p`.
    pub f_number: f64,
    /// The lens's focal length.
    pub focal_length_m: f64,
    /// The gap that holds the central depth plane.
    pub gap_m: f64,
    /// First order, `p d / g - (M - 1) p`.
    pub eyebox_first_order_m: f64,
    /// Simulated: pupil-centre positions with under 5 % of the light lost or crossed (0.2 mm pupil).
    pub eyebox_simulated_m: f64,
}

/// The first-order model's values for comparison.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    /// Pixels per degree at the limiting angular resolution.
    pub pixels_per_degree: f64,
    /// Eyebox width.
    pub eyebox_m: f64,
}

/// What the figures need besides the JSON's values (not in the JSON).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Figures {
    /// Half the retina's field (rad).
    pub half_field_rad: f64,
    /// The central depth plane held in the eyebox study.
    pub cdp_z_m: f64,
    /// Eye relief.
    pub eye_relief_m: f64,
}

/// The study's figures; serialises to the JSON of `metaii resolution --json` (and its `resolution.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// The system's source.
    pub system: String,
    /// The ring target.
    pub rings: Rings,
    /// Through-focus modulation.
    pub through_focus: ThroughFocus,
    /// The eyebox against F-number.
    pub eyebox: Vec<EyeboxAt>,
    /// The first-order model's values.
    pub system_prediction: Prediction,
    /// Seconds of the whole run.
    pub seconds: f64,
    /// Files written by [`Report::write`] (empty before).
    pub files: Vec<PathBuf>,
    /// What the figures need (not in the JSON).
    #[serde(skip)]
    pub figures: Figures,
}

/// Run the study (writes nothing).
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let t0 = Instant::now();
    let (sys, source) = load_system(req.system.as_deref(), "paper-ar")?;
    let (ring_z, width) = (req.ring_z, req.ring_width);
    if !(req.cycles_per_degree.is_finite() && req.cycles_per_degree > 0.0) {
        return Err(bad_input("--cycles-per-degree: expected a frequency > 0"));
    }
    let mut opts = ViewOptions::default_for(&sys).map_err(failed)?;
    opts.parallelism = ctx.parallelism;
    ctx.progress.begin("resolution", 4);
    // The ring target at the paper's size, then ring widths from fine to coarse for the limit.
    let paper = rings(&sys, ring_z, width, 8, &opts).map_err(bad_input)?;
    let mut sweep = Vec::new();
    for i in 0..=12 {
        let w = width * (0.5 + 0.125 * i as f64);
        let r = rings(&sys, ring_z, w, 8, &opts).map_err(failed)?;
        sweep.push(RingWidth { ring_width_m: w, ring_rad: r.ring_rad, resolved_pairs: r.resolved_pairs, modulation: r.modulation });
    }
    let limit_ppd = sweep.iter().find(|r| r.resolved_pairs == 8).map(|r| 1.0 / r.ring_rad.to_degrees());
    ctx.progress.advance(1);
    // Through focus: gratings at the paper's AR depths and at the central depth plane.
    let freq = req.cycles_per_degree * 180.0 / std::f64::consts::PI;
    let vergences: Vec<f64> = (0..=28).map(|i| 0.5 * i as f64).collect();
    let mut depths = vec![-80e-3, -300e-3];
    if let DepthPlane::Finite { z } = sys.central_depth_plane()
        && z < 0.0
    {
        depths.push(z);
    }
    let mut layers = Vec::new();
    for &z in &depths {
        let m = through_focus(&sys, z, freq, &vergences, &opts).map_err(failed)?;
        let (ipk, _) = m.iter().enumerate().fold((0, f64::NEG_INFINITY), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
        layers.push(GratingLayer {
            layer_z_m: z,
            intended_vergence_per_m: 1.0 / (sys.eye_relief - z),
            peak_vergence_per_m: vergences[ipk],
            peak_modulation: m[ipk],
            modulation: m,
        });
    }
    ctx.progress.advance(1);
    // Eyebox against F-number, the central depth plane held where the system has it.
    let DepthPlane::Finite { z: zc } = sys.central_depth_plane() else {
        return Err(bad_input("--system: the eyebox study needs a finite central depth plane"));
    };
    let mut wide = opts.clone();
    wide.retina = Retina::spanning(128, 3.0 * sys.field_of_view().x_rad).map_err(failed)?;
    let small = sys.clone().with_pupil(0.2e-3).map_err(failed)?;
    let positions: Vec<f64> = (-50..=50).map(|i| i as f64 * 0.08e-3).collect();
    let mut eyebox = Vec::new();
    for fnum in [4.0, 6.0, 8.0, 12.6, 16.0, 20.0] {
        let f = fnum * sys.lens_pitch;
        let g = f * zc.abs() / (f + zc.abs());
        let mut s = small.clone();
        s.focal_length = f;
        let s = s.with_gap(g).map_err(failed)?;
        let scan = eyebox_scan(&s, &positions, &wide).map_err(failed)?;
        eyebox.push(EyeboxAt {
            f_number: fnum,
            focal_length_m: f,
            gap_m: g,
            eyebox_first_order_m: s.eyebox(),
            eyebox_simulated_m: eyebox_width(&positions, &scan, MAX_CROSSTALK),
        });
    }
    ctx.progress.advance(1);
    ctx.progress.end();
    Ok(Report {
        system: source,
        rings: Rings {
            z_m: ring_z,
            ring_width_m: width,
            ring_rad: paper.ring_rad,
            modulation: paper.modulation,
            resolved_pairs: paper.resolved_pairs,
            resolved_voxels: paper.resolved_voxels,
            ppd: paper.ppd,
            threshold_modulation: RESOLVED_MODULATION,
            sweep,
            limit_ppd,
            paper: PaperRings { resolved_voxels: 33, ppd: 14.4 },
            image: paper.image,
        },
        through_focus: ThroughFocus { cycles_per_degree: req.cycles_per_degree, vergences_per_m: vergences, layers },
        eyebox,
        system_prediction: Prediction { pixels_per_degree: sys.angular_resolution().pixels_per_degree, eyebox_m: sys.eyebox() },
        seconds: t0.elapsed().as_secs_f64(),
        files: Vec::new(),
        figures: Figures { half_field_rad: opts.retina.half_field(), cdp_z_m: zc, eye_relief_m: sys.eye_relief },
    })
}

impl Report {
    /// Write the ring target's image, the ring modulation, the through-focus and the eyebox charts (PNG and
    /// SVG each) and `resolution.json` (this report, its `files` included) into `dir`.
    pub fn write(&mut self, dir: &Path) -> Result<Vec<PathBuf>> {
        let dir = crate::output::out_dir(dir)?;
        let r = &self.rings;
        let half = self.figures.half_field_rad.to_degrees();
        let mut heat = Heatmap::new(
            format!("Ring target at {:.0} mm, accommodated there: {} of 8 pairs resolved", -r.z_m * 1e3, r.resolved_pairs),
            r.image.clone(),
            (-half, half),
            (-half, half),
        )
        .labels("camera angle x (deg)", "camera angle y (deg)", "retinal irradiance (white layer in focus = 1)");
        heat.origin = Origin::Upper;
        heat.colormap = Colormap::Gray;
        let mut files = heat.save(&dir.join("rings"))?;
        let mod_chart = LineChart::new("Ring modulation from the centre out", "ring pair (from the centre)", "Michelson modulation")
            .with(Series::line_points("paper's target", r.modulation.iter().enumerate().map(|(k, &m)| ((k + 1) as f64, m)).collect()))
            .with(Series::dashed("resolved threshold", vec![(1.0, r.threshold_modulation), (8.0, r.threshold_modulation)]));
        files.extend(mod_chart.save(&dir.join("ring-modulation"))?);
        let tf = &self.through_focus;
        let mut tf_chart = LineChart::new(
            format!("Through-focus modulation at {:.1} cycles/deg", tf.cycles_per_degree),
            "accommodation (dioptres from the eye)",
            "retinal modulation / grating modulation",
        );
        for l in &tf.layers {
            tf_chart = tf_chart.with(Series::line(
                format!("layer at {:.0} mm ({:.2} D)", -l.layer_z_m * 1e3, l.intended_vergence_per_m),
                tf.vergences_per_m.iter().copied().zip(l.modulation.iter().copied()).collect(),
            ));
        }
        files.extend(tf_chart.save(&dir.join("through-focus"))?);
        let eb_chart = LineChart::new(
            format!(
                "Eyebox against F-number (CDP held at {:.0} mm, eye at {:.0} mm)",
                -self.figures.cdp_z_m * 1e3,
                self.figures.eye_relief_m * 1e3
            ),
            "F-number f / p",
            "eyebox (mm)",
        )
        .with(Series::line(
            "first order, p d / g - (M - 1) p",
            self.eyebox.iter().map(|e| (e.f_number, e.eyebox_first_order_m * 1e3)).collect(),
        ))
        .with(Series::points(
            format!("simulated: under {:.0} % lost or crossed (0.2 mm pupil)", MAX_CROSSTALK * 100.0),
            self.eyebox.iter().map(|e| (e.f_number, e.eyebox_simulated_m * 1e3)).collect(),
        ));
        files.extend(eb_chart.save(&dir.join("eyebox-vs-fnumber"))?);
        let path = dir.join("resolution.json");
        files.push(path.clone());
        self.files = files;
        crate::output::write_json(&path, self)?;
        Ok(self.files.clone())
    }

    /// Lines for people (what `metaii resolution` prints).
    pub fn text(&self) -> String {
        let r = &self.rings;
        let mut s = format!(
            "rings at {:.0} mm, {:.3} mm wide ({:.3} mrad): {} of 8 pairs resolved, {} voxels, {:.1} PPD (paper: 33 voxels, 14.4 PPD); finest fully resolved ring: {}\n",
            -r.z_m * 1e3,
            r.ring_width_m * 1e3,
            r.ring_rad * 1e3,
            r.resolved_pairs,
            r.resolved_voxels,
            r.ppd,
            r.limit_ppd.map_or("none in the sweep".into(), |p| format!("{p:.1} PPD"))
        );
        for t in &self.through_focus.layers {
            s += &format!(
                "grating at {:.0} mm ({:.2} D): modulation peaks at {:.1} D ({:.3})\n",
                -t.layer_z_m * 1e3,
                t.intended_vergence_per_m,
                t.peak_vergence_per_m,
                t.peak_modulation
            );
        }
        for e in &self.eyebox {
            s += &format!(
                "F/{:.1}: eyebox first order {:.3} mm, simulated {:.3} mm\n",
                e.f_number,
                e.eyebox_first_order_m * 1e3,
                e.eyebox_simulated_m * 1e3
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_input_is_refused_as_input() {
        let ctx = Context::sequential();
        let e = run(&Request { cycles_per_degree: 0.0, ..Request::default() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string() == "--cycles-per-degree: expected a frequency > 0", "{e}");
        let e = run(&Request { ring_width: -1e-3, ..Request::default() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().contains("ring width > 0"), "{e}");
        let e = run(&Request { system: Some("nonsense".into()), ..Request::default() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().contains("neither a file nor a built-in system"), "{e}");
    }

    // The full study on the paper's AR system: the ring target as in Fig. 5a, the through-focus peaks at the
    // gratings' own accommodation, the eyebox growing with the F-number's inverse; then the JSON round trip
    // and the written files.
    #[test]
    fn the_paper_ring_target_resolves_33_voxels() {
        let mut r = run(&Request::default(), &Context::new()).unwrap();
        assert_eq!(r.rings.resolved_voxels, 33, "Fig. 5a: 33 voxels");
        assert!((r.rings.ppd - 14.4).abs() < 1.5, "Fig. 5a: 14.4 PPD, got {}", r.rings.ppd);
        let near = &r.through_focus.layers[0];
        assert!((near.peak_vergence_per_m - near.intended_vergence_per_m).abs() <= 1.0, "{near:?}");
        assert!(r.eyebox[0].eyebox_first_order_m > r.eyebox[5].eyebox_first_order_m);
        let dir = tempfile::tempdir().unwrap();
        let files = r.write(dir.path()).unwrap();
        assert_eq!(files.len(), 9);
        assert!(files.iter().all(|f| f.is_file()));
        let back = crate::view::assert_round_trip(&r);
        assert_eq!(back.rings.resolved_voxels, 33);
        assert!(r.text().contains("33 voxels"));
    }
}
