//! `metaii design bifocal`: a polarisation-multiplexed bifocal lens array for an extended depth of field, the
//! paper's closing proposal, chosen by optimisation over the two focal lengths and realised with rectangular
//! pillars (docs/design.md).
//!
//! Each lens focuses x-polarised light at `f_x` and y-polarised light at `f_y`, so the display has two central
//! depth planes. Unpolarised display light sends half its power through each ([`ii_view::multiplex`]): the
//! retinal image is the incoherent sum of the two polarisations' images.
//!
//! **The depth of field.** A 3 cycles/deg sinusoidal grating at depth `z`, seen on axis by the eye accommodated
//! on it. Its retinal modulation, over the grating's own, is scanned over depth, and the depth of field is the
//! widest range of vergences (dioptres from the eye) over which that modulation stays at or above 0.3
//! ([`ii_view::resolution::depth_range`]). The single array and the bifocal one are measured the same way.
//!
//! **The optimisation.** The candidates are focal lengths whose central depth plane lies at a list of
//! vergences, plus the paper's own. Each candidate's scan is made once. Because the scan keeps each image's
//! fundamental, which is linear in the image, every pair's unpolarised scan follows exactly from its two
//! polarisations' scans. The search is therefore exhaustive over the pairs. The objective is the depth of field
//! in dioptres, subject to the focus cue: in the paper's experiment (the "3" and the "D" of the paper-real scene,
//! the eye on each in turn), each glyph must stay at least `min_cue_ratio` times as sharp as the other when the
//! eye is on it. The pairs are taken in decreasing depth of field until one keeps both ratios.
//!
//! **The realisation.** Every cell of the chosen lens takes the rectangular pillar `(wx, wy)` that best
//! realises its two hyperbolic phases ([`metalens_sim::birefringent::choose`], from a library solved by RCWA
//! at the design wavelength with the system's materials). Each polarisation's cell map is then simulated by
//! fig2's lens characterisation, and its focal-plane PSF, dimmed by its efficiency against the ideal lens's,
//! becomes that polarisation's kernel for the same depth scan.

use crate::Context;
use crate::error::{Result, bad_input, failed};
use crate::input::{builtin_scene, lens_of, load_system};
use ii_render::scene::Layer;
use ii_render::system::System;
use ii_view::eye::{Eye, Retina};
use ii_view::focus::{glyph_metrics_of, render_eia};
use ii_view::image::{PsfModel, RetinalImage, ViewOptions, Viewer};
use ii_view::multiplex::{Part, mixture};
use ii_view::psf::FocalPsf;
use ii_view::resolution::{DepthRange, Fundamental, GRATING_MODULATION, depth_range, in_focus_scan};
use metalens_sim::birefringent::{Library, choose};
use metalens_sim::design::{CellMap, LensDesign, PhaseModel};
use ndarray::Array2;
use num_complex::Complex64;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// What `metaii design bifocal` is asked for (SI units; vergences in dioptres).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BifocalRequest {
    /// System file or built-in name (`None`: paper-real).
    pub system: Option<String>,
    /// The candidates' central-depth-plane vergences, dioptres from the eye (the paper's own focal length is
    /// always a candidate besides).
    pub candidates: Vec<f64>,
    /// The focal lengths `(f_x, f_y)` to evaluate instead of searching (`None`: search).
    pub focal_lengths: Option<(f64, f64)>,
    /// The vergences of the depth scan, dioptres, increasing (the paper's central depth plane is added).
    pub scan: Vec<f64>,
    /// The grating's frequency at the eye, cycles/rad.
    pub frequency: f64,
    /// The modulation the depth of field keeps.
    pub threshold: f64,
    /// The focus-cue ratio each end of the paper's experiment keeps.
    pub min_cue_ratio: f64,
    /// Retinal samples per side.
    pub retina: usize,
    /// Widths per axis of the rectangular pillar library (`widths x widths` rectangles).
    pub widths: usize,
}

impl Default for BifocalRequest {
    fn default() -> Self {
        BifocalRequest {
            system: None,
            candidates: (0..18).map(|k| 4.0 + 2.0 * k as f64).collect(),
            focal_lengths: None,
            scan: (0..45).map(|k| 2.0 + k as f64).collect(),
            frequency: 3.0 * 180.0 / std::f64::consts::PI,
            threshold: 0.3,
            min_cue_ratio: 1.2,
            retina: 256,
            widths: 16,
        }
    }
}

/// A depth of field, in vergence and in depth.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dof {
    /// The far end, dioptres from the eye.
    pub far_vergence_per_m: f64,
    /// The near end, dioptres.
    pub near_vergence_per_m: f64,
    /// The width, dioptres (0 when nothing reaches the threshold).
    pub width_per_m: f64,
    /// The far end's depth (signed z, behind the array < 0), m.
    pub far_z_m: f64,
    /// The near end's depth, m.
    pub near_z_m: f64,
    /// Whether the range reaches the scan's end, so it may be wider.
    pub clipped: bool,
}

impl Dof {
    fn of(r: Option<DepthRange>, relief: f64) -> Dof {
        let z = |a: f64| relief - 1.0 / a;
        match r {
            Some(r) => Dof {
                far_vergence_per_m: r.far_vergence,
                near_vergence_per_m: r.near_vergence,
                width_per_m: r.width(),
                far_z_m: z(r.far_vergence),
                near_z_m: z(r.near_vergence),
                clipped: r.clipped,
            },
            None => Dof {
                far_vergence_per_m: f64::NAN,
                near_vergence_per_m: f64::NAN,
                width_per_m: 0.0,
                far_z_m: f64::NAN,
                near_z_m: f64::NAN,
                clipped: false,
            },
        }
    }
}

/// One array's figures: the single array (`f_x = f_y`) or a bifocal one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArrayFigures {
    /// `f_x`, m.
    pub focal_length_x_m: f64,
    /// `f_y`, m.
    pub focal_length_y_m: f64,
    /// The central depth planes' vergences, dioptres from the eye (x, y).
    pub cdp_vergence_per_m: [f64; 2],
    /// The depth of field by the module's measure.
    pub dof: Dof,
    /// The modulation at the paper's central depth plane.
    pub modulation_at_paper_cdp: f64,
    /// The highest modulation of the scan.
    pub peak_modulation: f64,
    /// The sharpness ratios of the paper's experiment: eye on the near glyph (near over far), eye on the far
    /// one (far over near).
    pub cue_ratio_near: f64,
    /// See `cue_ratio_near`.
    pub cue_ratio_far: f64,
    /// The modulation at each scan vergence.
    pub modulation: Vec<f64>,
}

/// The search over the pairs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Search {
    /// Pairs `f_x <= f_y` of candidates.
    pub pairs: usize,
    /// Pairs whose focus cue was checked, in decreasing depth of field.
    pub cue_checked: usize,
    /// Of those, refused by the focus cue.
    pub cue_refused: usize,
    /// Why it stopped.
    pub stopped: String,
}

/// The modulation thresholds of [`BifocalReport::by_threshold`].
pub const THRESHOLDS: [f64; 4] = [0.1, 0.2, 0.3, 0.4];

/// The best pair at one modulation threshold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThresholdRow {
    /// The modulation the depth of field keeps.
    pub threshold: f64,
    /// The single array's depth of field there, dioptres.
    pub single_dof_per_m: f64,
    /// The best bifocal pair's that keeps the cue, dioptres.
    pub bifocal_dof_per_m: f64,
    /// Their ratio.
    pub dof_ratio: f64,
    /// The one focal length whose depth of field is the widest that keeps the cue, m.
    pub best_single_focal_length_m: f64,
    /// Its depth of field, dioptres.
    pub best_single_dof_per_m: f64,
    /// `bifocal_dof_per_m / best_single_dof_per_m`: what the second focal length adds.
    pub gain_over_best_single: f64,
    /// The pair, m.
    pub focal_lengths_m: [f64; 2],
    /// Its central depth planes, dioptres.
    pub cdp_vergence_per_m: [f64; 2],
}

/// The depth of field at one threshold near the requested one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sensitivity {
    /// The modulation kept.
    pub threshold: f64,
    /// The paper's single array, dioptres.
    pub single_dof_per_m: f64,
    /// The chosen bifocal pair, dioptres.
    pub bifocal_dof_per_m: f64,
}

/// One polarisation of the pillar-realised lens, by fig2's characterisation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Polarisation {
    /// `x` or `y`.
    pub name: String,
    /// Its design focal length, m.
    pub design_focal_length_m: f64,
    /// The focal length found (on-axis peak), m.
    pub focal_length_m: f64,
    /// FWHM of the focal spot's x cut, m.
    pub fwhm_m: f64,
    /// Power through an iris of diameter 3 FWHM over the incident power (the usual definition).
    pub efficiency_iris: Option<f64>,
    /// Power inside a circle of radius 3 FWHM over the incident power ("3 FWHM circle").
    pub efficiency_circle: Option<f64>,
    /// The same two for the ideal lens of that focal length.
    pub ideal_efficiency_iris: Option<f64>,
    /// See `ideal_efficiency_iris`.
    pub ideal_efficiency_circle: Option<f64>,
    /// Strehl ratio of the focal spot.
    pub strehl: f64,
    /// RMS of the cells' phase errors for this polarisation, rad.
    pub rms_phase_error_rad: f64,
    /// Mean zero-order power of the chosen pillars for this polarisation.
    pub mean_power: f64,
}

/// The pillar-realised designs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Realised {
    /// The library's rectangles.
    pub rectangles: usize,
    /// Their widths per axis, m.
    pub widths_m: Vec<f64>,
    /// The lens's cells.
    pub cells: usize,
    /// Per polarisation.
    pub polarisations: Vec<Polarisation>,
    /// The paper's 8-level pillar lens's efficiency (iris of diameter 3 FWHM).
    pub single_efficiency_iris: Option<f64>,
    /// The single pillar array through the same scan.
    pub single: ArrayFigures,
    /// The bifocal pillar array through the same scan.
    pub bifocal: ArrayFigures,
}

/// A design's layout (`design.gds`): every lens of the array holding the design's pillars.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Gds {
    /// Pillars drawn, all lenses.
    pub pillars: u64,
    /// Distinct pillars drawn (rectangles, or widths; one GDSII cell each).
    pub rectangles: usize,
    /// The smallest edge-to-edge gap between neighbouring pillars, m.
    pub min_gap_m: f64,
    /// Neighbouring pairs closer than 30 nm, inside lenses and across seams.
    pub gap_violations: [u64; 2],
    /// The narrowest drawn pillar, m.
    pub min_feature_m: f64,
}

/// What `metaii design bifocal` computed.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BifocalReport {
    /// The system file or built-in name.
    pub system: String,
    /// The depth of field's definition.
    pub measure: String,
    /// The objective and its constraint.
    pub objective: String,
    /// The grating's frequency, cycles/deg.
    pub cycles_per_degree: f64,
    /// The modulation threshold.
    pub threshold: f64,
    /// The focus-cue floor.
    pub min_cue_ratio: f64,
    /// The scan's vergences, dioptres.
    pub scan_per_m: Vec<f64>,
    /// The candidates' focal lengths, m.
    pub candidates_m: Vec<f64>,
    /// Their central depth planes' vergences, dioptres.
    pub candidates_per_m: Vec<f64>,
    /// The depth of field of every pair `[i][j]` (dioptres; symmetric).
    pub dof_pairs_per_m: Vec<Vec<f64>>,
    /// The paper's single array (ideal lenses).
    pub single: ArrayFigures,
    /// The chosen bifocal array (ideal lenses).
    pub bifocal: ArrayFigures,
    /// `bifocal.dof.width_per_m / single.dof.width_per_m`.
    pub dof_ratio: f64,
    /// `1 - bifocal / single` modulation at the paper's central depth plane: the contrast the extension costs.
    pub contrast_cost: f64,
    /// The search.
    pub search: Search,
    /// The same search at the thresholds [`THRESHOLDS`] (empty for a requested pair).
    pub by_threshold: Vec<ThresholdRow>,
    /// The chosen pair's and the single array's depth of field at thresholds near the requested one.
    pub sensitivity: Vec<Sensitivity>,
    /// The goal (a depth of field at least 2x the single array's, cue ratios >= 1.2 at both ends) and whether it
    /// is met.
    pub goal: String,
    /// The pillar realisation.
    pub realised: Realised,
    /// Its layout, written as `design.gds` by [`BifocalReport::write`].
    pub gds: Gds,
    /// Seconds of the ideal-lens scans.
    pub scan_s: f64,
    /// Seconds of the realisation (library, cell choice, characterisation, scans).
    pub realise_s: f64,
    /// Seconds of the whole run.
    pub total_s: f64,
    /// Conditions that make the result doubtful.
    pub warnings: Vec<String>,
    /// Files written by [`BifocalReport::write`].
    pub files: Vec<PathBuf>,
    /// The chosen rectangle's widths per cell (`[wx, wy]`, m; NaN outside), row 0 at the bottom (not in JSON).
    #[serde(skip)]
    pub pillar_widths: Vec<Array2<f64>>,
    /// Each polarisation's focal plane (image order) and its half-width, m (not in JSON).
    #[serde(skip)]
    pub focal_planes: Vec<(Array2<f64>, f64)>,
    /// Retinal images of the paper's scene, eye on the near and the far glyph: single, bifocal (not in JSON).
    #[serde(skip)]
    pub pictures: Vec<(String, Array2<f64>)>,
    /// The retina's half field, rad (not in JSON).
    #[serde(skip)]
    pub half_field: f64,
    /// The candidates on the requested grid of vergences, for the map of pairs (not in JSON).
    #[serde(skip)]
    pub regular: Vec<usize>,
    /// The layout behind `gds` (not in JSON).
    #[serde(skip)]
    pub layout: Option<Arc<metalens_layout::layout::Layout>>,
}

/// The focal length whose central depth plane lies at vergence `a` (dioptres from the eye at `relief`), by the
/// lens equation `1/g - 1/L = 1/f` for the virtual image `L = 1/a - relief` behind the array.
pub fn focal_length_for(sys: &System, a: f64) -> Option<f64> {
    let l = 1.0 / a - sys.eye_relief;
    let inv = 1.0 / sys.gap - 1.0 / l;
    (a.is_finite() && a > 0.0 && l > sys.gap && inv > 0.0).then(|| 1.0 / inv)
}

/// The vergence of the central depth plane of focal length `f` (`None` unless `f > g`: a virtual image).
pub fn cdp_vergence(sys: &System, f: f64) -> Option<f64> {
    let inv = 1.0 / sys.gap - 1.0 / f;
    (f.is_finite() && f > sys.gap && inv > 0.0).then(|| 1.0 / (sys.eye_relief + 1.0 / inv))
}

/// Refuse a focal length the array cannot have: not a virtual central depth plane (`f <= g`), or a lens whose
/// marginal ray bends more than the lattice can (the local period of its phase below two cells).
fn reachable(sys: &System, f: f64, what: &str) -> Result<()> {
    if !(f.is_finite() && f > sys.gap) {
        return Err(bad_input(format!(
            "{what}: expected a focal length longer than the {:.3} mm gap (a virtual central depth plane behind the array), got {:.4} mm",
            sys.gap * 1e3,
            f * 1e3
        )));
    }
    // The aperture's farthest point from the centre: the half-diagonal of a square, the radius of a circle.
    let h = match sys.aperture {
        metalens_sim::design::ApertureShape::Square => sys.aperture_width / std::f64::consts::SQRT_2,
        metalens_sim::design::ApertureShape::Circle => sys.aperture_width / 2.0,
    };
    let sine = h / (h * h + f * f).sqrt();
    let limit = sys.design_wavelength / (2.0 * sys.lattice);
    if sine > limit {
        return Err(bad_input(format!(
            "{what}: expected a focal length the {:.0} nm lattice can realise (marginal sine <= lambda / 2a = {limit:.3}), got {:.4} mm (sine {sine:.3})",
            sys.lattice * 1e9,
            f * 1e3
        )));
    }
    Ok(())
}

fn check(req: &BifocalRequest) -> Result<()> {
    let increasing = |v: &[f64]| v.windows(2).all(|w| w[1] > w[0]) && v.iter().all(|a| a.is_finite() && *a > 0.0);
    if req.scan.len() < 3 || !increasing(&req.scan) {
        return Err(bad_input("--scan: expected at least 3 increasing vergences > 0 (dioptres)"));
    }
    if req.scan[0] < 0.1 {
        return Err(bad_input(format!("--scan: expected vergences of at least 0.1 D (depths within 10 m), got {} D", req.scan[0])));
    }
    if req.focal_lengths.is_none() && (req.candidates.is_empty() || !increasing(&req.candidates)) {
        return Err(bad_input("--candidates: expected at least one increasing vergence > 0 (dioptres)"));
    }
    if !(req.frequency.is_finite() && req.frequency > 0.0) {
        return Err(bad_input(format!(
            "--cycles-per-degree: expected a grating frequency > 0, got {}",
            req.frequency * std::f64::consts::PI / 180.0
        )));
    }
    if !(req.threshold > 0.0 && req.threshold < 1.0) {
        return Err(bad_input(format!("--threshold: expected a modulation between 0 and 1, got {}", req.threshold)));
    }
    if !(req.min_cue_ratio.is_finite() && req.min_cue_ratio >= 1.0) {
        return Err(bad_input(format!("--min-cue-ratio: expected a ratio >= 1, got {}", req.min_cue_ratio)));
    }
    if !(32..=1024).contains(&req.retina) {
        return Err(bad_input(format!("--retina: expected 32 to 1024 samples, got {}", req.retina)));
    }
    if !(2..=64).contains(&req.widths) {
        return Err(bad_input(format!("--widths: expected a library of 2 to 64 widths per axis, got {}", req.widths)));
    }
    Ok(())
}

/// The paper's focus-cue glyph images of one part: `[eye on glyph e][glyph g]`, each imaged alone.
pub(crate) type GlyphImages = [[RetinalImage; 2]; 2];

pub(crate) struct Experiment<'a> {
    pub(crate) glyphs: &'a [Layer],
    pub(crate) single_eias: &'a [Vec<u8>; 2],
    pub(crate) base: &'a System,
}

impl Experiment<'_> {
    pub(crate) fn images(&self, part: &Part) -> Result<GlyphImages> {
        let one = |e: usize| -> Result<[RetinalImage; 2]> {
            let eye = Eye::of_system(self.base, self.glyphs[e].z);
            let mut v = Viewer::new(&part.system, &eye, &part.options).map_err(bad_input)?;
            Ok([v.image(&self.single_eias[0]).map_err(bad_input)?, v.image(&self.single_eias[1]).map_err(bad_input)?])
        };
        Ok([one(0)?, one(1)?])
    }

    /// The cue ratios (near, far) of an equal mixture of `a` and `b`.
    pub(crate) fn ratios(&self, a: &GlyphImages, b: &GlyphImages, retina: &Retina) -> Result<(f64, f64)> {
        let sharp = |e: usize, g: usize| -> Result<f64> {
            let img = mixture(&[(a[e][g].clone(), 0.5), (b[e][g].clone(), 0.5)]).map_err(failed)?.luminance();
            let eye = Eye::of_system(self.base, self.glyphs[e].z);
            Ok(glyph_metrics_of(&img, &self.glyphs[g], &eye, retina).sharpness)
        };
        Ok((sharp(0, 0)? / sharp(0, 1)?, sharp(1, 1)? / sharp(1, 0)?))
    }
}

/// The modulation curve of an equal mixture of two scans, over the grating's own: signed, so that a contrast
/// reversed image (a blur's negative lobe) counts as below any threshold, not as resolved.
fn curve(a: &[Fundamental], b: &[Fundamental]) -> Vec<f64> {
    a.iter()
        .zip(b)
        .map(|(x, y)| Fundamental::mix(&[(*x, 0.5), (*y, 0.5)]).map_or(f64::NAN, |f| f.signed_modulation() / GRATING_MODULATION))
        .collect()
}

/// The figures of the pair `(fa, fb)` from their scans and glyph images.
#[allow(clippy::too_many_arguments)]
fn figures(
    sys: &System,
    f: (f64, f64),
    scans: (&[Fundamental], &[Fundamental]),
    scan: &[f64],
    threshold: f64,
    paper_cdp: usize,
    cue: (f64, f64),
) -> ArrayFigures {
    let modulation = curve(scans.0, scans.1);
    let dof = Dof::of(depth_range(scan, &modulation, threshold), sys.eye_relief);
    ArrayFigures {
        focal_length_x_m: f.0,
        focal_length_y_m: f.1,
        cdp_vergence_per_m: [cdp_vergence(sys, f.0).unwrap_or(f64::NAN), cdp_vergence(sys, f.1).unwrap_or(f64::NAN)],
        dof,
        modulation_at_paper_cdp: modulation[paper_cdp],
        peak_modulation: modulation.iter().copied().fold(0.0, f64::max),
        cue_ratio_near: cue.0,
        cue_ratio_far: cue.1,
        modulation,
    }
}

/// Design, search and realise the bifocal array (writes nothing; [`BifocalReport::write`] does).
pub fn bifocal(req: &BifocalRequest, ctx: &Context) -> Result<BifocalReport> {
    let t0 = Instant::now();
    check(req)?;
    let (sys, source) = load_system(req.system.as_deref(), "paper-real")?;
    reachable(&sys, sys.focal_length, "lens_array.focal_length")?;
    let paper_a =
        cdp_vergence(&sys, sys.focal_length).ok_or_else(|| bad_input("lens_array.focal_length: expected a virtual central depth plane"))?;
    // The candidates: the requested pair, or every listed vergence's focal length and the paper's.
    let mut candidates: Vec<f64> = match req.focal_lengths {
        Some((fx, fy)) => {
            reachable(&sys, fx, "--focal-lengths (x)")?;
            reachable(&sys, fy, "--focal-lengths (y)")?;
            vec![fx, fy]
        }
        None => req
            .candidates
            .iter()
            .map(|&a| {
                let f = focal_length_for(&sys, a).ok_or_else(|| {
                    bad_input(format!(
                        "--candidates: expected vergences whose central depth plane lies behind the array beyond the gap (below {:.2} D), got {a} D",
                        1.0 / (sys.eye_relief + sys.gap)
                    ))
                })?;
                reachable(&sys, f, &format!("--candidates ({a} D)"))?;
                Ok(f)
            })
            .collect::<Result<_>>()?,
    };
    candidates.push(sys.focal_length);
    candidates.sort_by(f64::total_cmp);
    candidates.dedup_by(|a, b| (*a / *b - 1.0).abs() < 1e-12);
    let mut scan = req.scan.clone();
    if !scan.iter().any(|&a| (a / paper_a - 1.0).abs() < 1e-12) {
        scan.push(paper_a);
        scan.sort_by(f64::total_cmp);
    }
    let paper_cdp = scan.iter().position(|&a| (a / paper_a - 1.0).abs() < 1e-12).expect("added above");
    let max_a = 1.0 / (sys.eye_relief * 1.001);
    if let Some(a) = scan.iter().find(|&&a| a >= max_a) {
        return Err(bad_input(format!("--scan: expected vergences of depths behind the array (below {max_a:.1} D), got {a} D")));
    }

    let mut opts = ViewOptions::default_for(&sys).map_err(bad_input)?;
    opts.retina = Retina::spanning(req.retina, Retina::default_for(&sys).map_err(bad_input)?.half_field() * 2.0).map_err(bad_input)?;
    opts.parallelism = ctx.parallelism;
    // Measured on the paper's system (AMD EPYC, 2 threads): about 0.12 thread-seconds per retinal image of
    // 256 x 256 (fewer samples cost less, down to about a quarter), and 12 s for the realisation's six lens
    // characterisations and the 8-level library. The images: every candidate's scan, the three realised scans,
    // four glyph images per candidate and per realised lens, and the pictures. The rectangular library's RCWA
    // has its own estimate.
    let images = ((candidates.len() + 3) * scan.len() + 4 * candidates.len() + 18) as f64;
    let per_image = 0.12 * (req.retina as f64 / 256.0).powi(2).max(0.25);
    crate::work::check("design bifocal", 12.0 + images * per_image / crate::work::threads(ctx.parallelism), ctx.max_time)?;
    // The rectangular library first: an empty one is refused before any scan.
    let lib = rectangles(&sys, req, ctx)?;
    let part = |f: f64, psf: PsfModel, weight: f64| Part {
        system: System { focal_length: f, ..sys.clone() },
        options: ViewOptions { psf, ..opts.clone() },
        weight,
    };

    // Each candidate's depth scan (one polarisation alone carries all the light: weight 1).
    let ts = Instant::now();
    ctx.progress.begin("design bifocal: depth scans", candidates.len() as u64);
    let scans: Vec<Vec<Fundamental>> = candidates
        .iter()
        .map(|&f| {
            let s = in_focus_scan(&[part(f, PsfModel::Wave, 1.0)], req.frequency, &scan).map_err(bad_input);
            ctx.progress.advance(1);
            s
        })
        .collect::<Result<_>>()?;
    ctx.progress.end();

    // The paper's focus-cue experiment.
    let scene = builtin_scene("paper-real", &sys)?;
    let glyphs = scene.layers.clone();
    if glyphs.len() != 2 {
        return Err(failed("the paper-real scene should hold two glyphs"));
    }
    let single_eias =
        [render_eia(&sys, vec![glyphs[0].clone()]).map_err(failed)?, render_eia(&sys, vec![glyphs[1].clone()]).map_err(failed)?];
    let exp = Experiment { glyphs: &glyphs, single_eias: &single_eias, base: &sys };
    let mut cache: HashMap<usize, GlyphImages> = HashMap::new();
    let mut glyph_images = |k: usize| -> Result<GlyphImages> {
        if let Some(g) = cache.get(&k) {
            return Ok(g.clone());
        }
        let g = exp.images(&part(candidates[k], PsfModel::Wave, 1.0))?;
        cache.insert(k, g.clone());
        Ok(g)
    };

    // Every pair's depth of field, then the widest that keeps the focus cue.
    let nc = candidates.len();
    let pair_dof = |i: usize, j: usize, t: f64| Dof::of(depth_range(&scan, &curve(&scans[i], &scans[j]), t), sys.eye_relief).width_per_m;
    let dof_pairs: Vec<Vec<f64>> = (0..nc).map(|i| (0..nc).map(|j| pair_dof(i.min(j), i.max(j), req.threshold)).collect()).collect();
    let at = |f: f64| candidates.iter().position(|&c| (c / f - 1.0).abs() < 1e-12).expect("every requested focal length is a candidate");
    let i0 = at(sys.focal_length);
    // The candidates on the requested grid (the paper's own may sit between them), for the map of pairs.
    let regular: Vec<usize> = match req.focal_lengths {
        Some(_) => Vec::new(),
        None => (0..nc)
            .filter(|&k| req.candidates.iter().any(|&a| cdp_vergence(&sys, candidates[k]).is_some_and(|c| (c / a - 1.0).abs() < 1e-9)))
            .collect(),
    };
    let mut cues: HashMap<(usize, usize), (f64, f64)> = HashMap::new();
    let mut cue_of = |i: usize, j: usize| -> Result<(f64, f64)> {
        if let Some(c) = cues.get(&(i, j)) {
            return Ok(*c);
        }
        let (a, b) = (glyph_images(i)?, glyph_images(j)?);
        let c = exp.ratios(&a, &b, &opts.retina)?;
        cues.insert((i, j), c);
        Ok(c)
    };
    // The widest pair at threshold `t` that keeps the cue: pairs in decreasing depth of field, the first that
    // keeps both ratios. Returns it (if any), the pairs checked and the pairs refused.
    const MAX_CHECKS: usize = 60;
    type Cue<'c> = &'c mut dyn FnMut(usize, usize) -> Result<(f64, f64)>;
    type Found = (Option<(usize, usize, (f64, f64))>, usize, usize);
    let search = |t: f64, among: &[(usize, usize)], cue_of: Cue| -> Result<Found> {
        let mut order: Vec<(f64, usize, usize)> = among.iter().map(|&(i, j)| (pair_dof(i, j, t), i, j)).collect();
        order.sort_by(|a, b| b.0.total_cmp(&a.0));
        let (mut checked, mut refused) = (0, 0);
        for &(_, i, j) in order.iter().take(MAX_CHECKS) {
            let cue = cue_of(i, j)?;
            checked += 1;
            if cue.0 >= req.min_cue_ratio && cue.1 >= req.min_cue_ratio {
                return Ok((Some((i, j, cue)), checked, refused));
            }
            refused += 1;
        }
        Ok((None, checked, refused))
    };
    let pairs = nc * (nc + 1) / 2;
    let all_pairs: Vec<(usize, usize)> = (0..nc).flat_map(|i| (i..nc).map(move |j| (i, j))).collect();
    let diagonal: Vec<(usize, usize)> = (0..nc).map(|k| (k, k)).collect();
    let (chosen, checked, refused, stopped, pairs) = if let Some((fx, fy)) = req.focal_lengths {
        // The requested order: x at f_x, y at f_y.
        let (i, j) = (at(fx), at(fy));
        (Some((i, j, cue_of(i.min(j), i.max(j))?)), 1, 0, "the requested pair (no search)".to_string(), 1)
    } else {
        let (chosen, checked, refused) = search(req.threshold, &all_pairs, &mut cue_of)?;
        let stopped = match chosen {
            Some(_) => format!(
                "exhaustive: the widest of {pairs} pairs that keeps both cue ratios >= {} ({refused} wider pairs refused by the cue)",
                req.min_cue_ratio
            ),
            None => format!("no pair among the {checked} widest keeps both cue ratios >= {}: the single array is kept", req.min_cue_ratio),
        };
        (chosen, checked, refused, stopped, pairs)
    };
    // The same search at other thresholds: how the gain depends on the modulation asked for.
    let mut by_threshold = Vec::new();
    if req.focal_lengths.is_none() {
        for t in THRESHOLDS {
            let (best, _, _) = search(t, &all_pairs, &mut cue_of)?;
            let (one, _, _) = search(t, &diagonal, &mut cue_of)?;
            let single_d = pair_dof(i0, i0, t);
            let (i, j) = best.map_or((i0, i0), |(i, j, _)| (i, j));
            let k = one.map_or(i0, |(k, _, _)| k);
            let bifocal_d = pair_dof(i, j, t);
            by_threshold.push(ThresholdRow {
                threshold: t,
                single_dof_per_m: single_d,
                bifocal_dof_per_m: bifocal_d,
                dof_ratio: bifocal_d / single_d,
                best_single_focal_length_m: candidates[k],
                best_single_dof_per_m: pair_dof(k, k, t),
                gain_over_best_single: bifocal_d / pair_dof(k, k, t),
                focal_lengths_m: [candidates[i], candidates[j]],
                cdp_vergence_per_m: [
                    cdp_vergence(&sys, candidates[i]).unwrap_or(f64::NAN),
                    cdp_vergence(&sys, candidates[j]).unwrap_or(f64::NAN),
                ],
            });
        }
    }
    let single_cue = cue_of(i0, i0)?;
    let (ci, cj, cue) = chosen.unwrap_or((i0, i0, single_cue));
    let single = figures(&sys, (sys.focal_length, sys.focal_length), (&scans[i0], &scans[i0]), &scan, req.threshold, paper_cdp, single_cue);
    let bif = figures(&sys, (candidates[ci], candidates[cj]), (&scans[ci], &scans[cj]), &scan, req.threshold, paper_cdp, cue);
    let sensitivity: Vec<Sensitivity> = [-0.02, -0.01, 0.0, 0.01, 0.02]
        .iter()
        .map(|d| req.threshold + d)
        .filter(|t| *t > 0.0 && *t < 1.0)
        .map(|t| Sensitivity { threshold: t, single_dof_per_m: pair_dof(i0, i0, t), bifocal_dof_per_m: pair_dof(ci, cj, t) })
        .collect();
    let scan_s = ts.elapsed().as_secs_f64();

    // Pictures of the paper's scene through both arrays, the eye on each glyph.
    let both = render_eia(&sys, glyphs.clone()).map_err(failed)?;
    let mut pictures = Vec::new();
    for (e, g) in glyphs.iter().enumerate() {
        let eye = Eye::of_system(&sys, g.z);
        // The single array as one part carrying all the light; the bifocal one as two halves.
        let single_parts = vec![part(sys.focal_length, PsfModel::Wave, 1.0)];
        let bifocal_parts = vec![part(candidates[ci], PsfModel::Wave, 0.5), part(candidates[cj], PsfModel::Wave, 0.5)];
        for (name, parts) in [("single", single_parts), ("bifocal", bifocal_parts)] {
            let img = ii_view::multiplex::Multiplexed::new(&parts, &eye).map_err(failed)?.image(&both).map_err(bad_input)?.luminance();
            pictures.push((format!("{name}, eye on {} ({:.2} mm)", ["near", "far"][e], g.z * 1e3), img));
        }
    }

    let tr = Instant::now();
    let (realised, pillar_widths, focal_planes) =
        realise(&sys, req, &lib, (candidates[ci], candidates[cj]), &scan, paper_cdp, &exp, &part, ctx)?;
    let (layout, gds) = layout_of(&sys, &pillar_widths, ctx)?;
    let realise_s = tr.elapsed().as_secs_f64();

    let dof_ratio = bif.dof.width_per_m / single.dof.width_per_m;
    let contrast_cost = 1.0 - bif.modulation_at_paper_cdp / single.modulation_at_paper_cdp;
    let cue_ok = bif.cue_ratio_near >= 1.2 && bif.cue_ratio_far >= 1.2;
    let goal = if dof_ratio >= 2.0 && cue_ok {
        format!(
            "met: a depth of field {dof_ratio:.2}x the single array's (>= 2x), cue ratios {:.2} and {:.2} (>= 1.2)",
            bif.cue_ratio_near, bif.cue_ratio_far
        )
    } else {
        format!(
            "not met: a depth of field {dof_ratio:.2}x the single array's (goal >= 2x), cue ratios {:.2} and {:.2} (goal >= 1.2)",
            bif.cue_ratio_near, bif.cue_ratio_far
        )
    };
    let mut warnings = Vec::new();
    for (name, f) in [("single", &single), ("bifocal", &bif)] {
        if f.dof.clipped {
            warnings.push(format!("{name}: the depth of field reaches the end of the scan, so it may be wider than reported"));
        }
    }
    Ok(BifocalReport {
        system: source,
        measure: format!(
            "the widest range of vergences (dioptres from the eye) over which a {:.1} cycles/deg grating, seen on axis by the eye accommodated on it, keeps a retinal modulation (over the grating's own) of at least {}",
            req.frequency * std::f64::consts::PI / 180.0,
            req.threshold
        ),
        objective: format!(
            "maximise that depth of field over pairs (f_x, f_y) of candidate focal lengths, unpolarised light (half the power in each polarisation), subject to the paper's focus-cue ratios (eye on the \"3\" and on the \"D\") >= {}",
            req.min_cue_ratio
        ),
        cycles_per_degree: req.frequency * std::f64::consts::PI / 180.0,
        threshold: req.threshold,
        min_cue_ratio: req.min_cue_ratio,
        candidates_per_m: candidates.iter().map(|&f| cdp_vergence(&sys, f).unwrap_or(f64::NAN)).collect(),
        candidates_m: candidates,
        scan_per_m: scan,
        dof_pairs_per_m: dof_pairs,
        single,
        bifocal: bif,
        dof_ratio,
        contrast_cost,
        search: Search { pairs, cue_checked: checked, cue_refused: refused, stopped },
        by_threshold,
        sensitivity,
        goal,
        realised,
        gds,
        scan_s,
        realise_s,
        total_s: t0.elapsed().as_secs_f64(),
        warnings,
        files: Vec::new(),
        pillar_widths,
        focal_planes,
        pictures,
        half_field: opts.retina.half_field(),
        regular,
        layout: Some(Arc::new(layout)),
    })
}

type Realisation = (Realised, Vec<Array2<f64>>, Vec<(Array2<f64>, f64)>);

/// The rectangular library at the design wavelength with the system's materials (`widths x widths`
/// rectangles, from 0 to the lattice less 30 nm), refused when no rectangle passes the power floor.
fn rectangles(sys: &System, req: &BifocalRequest, ctx: &Context) -> Result<Library> {
    use metalens_sim::library::LibrarySpec;
    let lambda = sys.design_wavelength;
    let widest = sys.lattice - 30e-9;
    if widest <= 0.0 {
        return Err(bad_input(format!("lens_array.lattice: expected more than the 30 nm fabrication gap, got {:.4e} m", sys.lattice)));
    }
    let spec = LibrarySpec {
        period: sys.lattice,
        height: sys.pillar_height,
        n_pillar: sys.pillar_index.clone(),
        n_substrate: sys.substrate_index.clone(),
        widths: (0..req.widths).map(|i| widest * i as f64 / (req.widths - 1) as f64).collect(),
        wavelengths: vec![lambda],
        ..LibrarySpec::paper()
    };
    crate::work::check_rcwa("design bifocal: rectangular library", req.widths * req.widths, spec.harmonics, ctx)?;
    let lib = metalens_sim::birefringent::sweep(&spec, lambda, &metalens_sim::rcwa::Solver::new(), ctx.parallelism).map_err(bad_input)?;
    nonempty(&lib, eligible(sys))?;
    Ok(lib)
}

/// The rectangles a lens may use: the power floor in both polarisations, and the system's smallest feature.
fn eligible(sys: &System) -> metalens_sim::library::Eligible {
    metalens_sim::library::Eligible { min_power: crate::library::MIN_T00_POWER, min_width: sys.min_feature }
}

/// Refuse a library in which no rectangle passes the power floor in both polarisations, or in which the smallest
/// feature leaves no pillar at all.
fn nonempty(lib: &Library, e: metalens_sim::library::Eligible) -> Result<()> {
    if !lib.cells.iter().any(|c| c.is_eligible(metalens_sim::library::Eligible::power(e.min_power))) {
        return Err(bad_input(format!(
            "--widths: the rectangular library is empty: no rectangle transmits at least {} in both polarisations",
            e.min_power
        )));
    }
    if !lib.cells.iter().any(|c| c.narrower_side() > 0.0 && c.is_eligible(e)) {
        return Err(bad_input(format!(
            "metasurface.min_feature: expected rectangles at least {:.1} nm across that transmit at least {} in both polarisations, got none up to {:.1} nm",
            e.min_width * 1e9,
            e.min_power,
            lib.widths.last().copied().unwrap_or(0.0) * 1e9
        )));
    }
    Ok(())
}

/// A lens's characterisation turned into a kernel: its focal plane (image order) dimmed by its efficiency against
/// `ideal`'s; refused when it focuses inside the gap (no virtual central depth plane).
pub(crate) fn kernel(
    sys: &System,
    r: &metalens_sim::analysis::lens::LensReport,
    ideal: &metalens_sim::analysis::lens::LensReport,
    source: String,
) -> Result<FocalPsf> {
    if r.focal_length.is_nan() || r.focal_length <= sys.gap {
        return Err(failed(format!(
            "{source}: focuses at {:.4} mm, not beyond the {:.3} mm gap, so it has no virtual central depth plane",
            r.focal_length * 1e3,
            sys.gap * 1e3
        )));
    }
    let power = match (r.efficiency, ideal.efficiency) {
        (Some(a), Some(b)) if b > 0.0 => Some(a / b),
        _ => None,
    };
    let pitch = r.window[1] - r.window[0];
    // The report's rows run up in y; a FocalPsf is in image order.
    let data = r.focal_plane.slice(ndarray::s![..;-1, ..]).to_owned();
    Ok(FocalPsf { data, pitch, source, power })
}

/// The chosen pair realised with rectangular pillars, each polarisation characterised and scanned; the paper's
/// single array realised by its 8-level pillar lens through the same characterisation and scan.
#[allow(clippy::too_many_arguments)]
fn realise(
    sys: &System,
    req: &BifocalRequest,
    lib: &Library,
    f: (f64, f64),
    scan: &[f64],
    paper_cdp: usize,
    exp: &Experiment,
    part: &dyn Fn(f64, PsfModel, f64) -> Part,
    ctx: &Context,
) -> Result<Realisation> {
    use metalens_sim::analysis::lens::{Settings, characterise};
    let lambda = sys.design_wavelength;
    let (maps, widths, errors) = choose_cells(sys, lib, f)?;
    let plans = metalens_sim::propagation::Plans::new(ctx.parallelism);
    let settings = Settings::default();
    let mut pols = Vec::new();
    let mut focal_planes = Vec::new();
    let mut parts = Vec::new();
    for (k, (map, fk)) in maps.into_iter().zip([f.0, f.1]).enumerate() {
        let name = ["x", "y"][k].to_string();
        let ideal = LensDesign { focal_length: fk, ..lens_of(sys, PhaseModel::Ideal) };
        let lens = LensDesign { model: PhaseModel::Cells(Arc::new(map)), ..ideal.clone() };
        let r = characterise(&lens, lambda, None, &settings, &plans).map_err(failed)?;
        let ri = characterise(&ideal, lambda, None, &settings, &plans).map_err(failed)?;
        let psf = kernel(sys, &r, &ri, format!("bifocal pillar lens, {name} polarisation"))?;
        focal_planes.push((psf.data.clone(), r.window[r.window.len() - 1].abs().max(r.window[0].abs())));
        let (e, p) = &errors[k];
        pols.push(Polarisation {
            name,
            design_focal_length_m: fk,
            focal_length_m: r.focal_length,
            fwhm_m: r.fwhm_x,
            efficiency_iris: r.efficiency_iris,
            efficiency_circle: r.efficiency,
            ideal_efficiency_iris: ri.efficiency_iris,
            ideal_efficiency_circle: ri.efficiency,
            strehl: r.strehl,
            rms_phase_error_rad: *e,
            mean_power: *p,
        });
        // The kernel is the realised spot at the focal length found; the mapping uses the same.
        parts.push(part(r.focal_length, PsfModel::Measured(psf), 0.5));
    }
    let whole = |p: &Part| Part { weight: 1.0, ..p.clone() };
    let tx = in_focus_scan(&[whole(&parts[0])], req.frequency, scan).map_err(bad_input)?;
    let ty = in_focus_scan(&[whole(&parts[1])], req.frequency, scan).map_err(bad_input)?;
    let (gx, gy) = (exp.images(&whole(&parts[0]))?, exp.images(&whole(&parts[1]))?);
    let cue = exp.ratios(&gx, &gy, &parts[0].options.retina)?;
    let bifocal = figures(sys, (pols[0].focal_length_m, pols[1].focal_length_m), (&tx, &ty), scan, req.threshold, paper_cdp, cue);
    // The paper's single array: its 8-level pillar lens (fig2's library, the system's materials), characterised
    // with the same settings as the rectangles.
    let (set, _) = crate::fig2::pillar_set(&crate::fig2::Request::default(), sys, &[lambda], ctx)?;
    let single_lens = characterise(&lens_of(sys, PhaseModel::Pillars(Arc::new(set))), lambda, None, &settings, &plans).map_err(failed)?;
    let single_ideal = characterise(&lens_of(sys, PhaseModel::Ideal), lambda, None, &settings, &plans).map_err(failed)?;
    let psf = kernel(sys, &single_lens, &single_ideal, "the paper's 8-level pillar lens".into())?;
    let single_part = part(single_lens.focal_length, PsfModel::Measured(psf), 1.0);
    let ts = in_focus_scan(std::slice::from_ref(&single_part), req.frequency, scan).map_err(bad_input)?;
    let gs = exp.images(&single_part)?;
    let single_cue = exp.ratios(&gs, &gs, &single_part.options.retina)?;
    let single = figures(sys, (single_lens.focal_length, single_lens.focal_length), (&ts, &ts), scan, req.threshold, paper_cdp, single_cue);
    let cells = widths[0].iter().filter(|v| v.is_finite()).count();
    Ok((
        Realised {
            rectangles: lib.cells.len(),
            widths_m: lib.widths.clone(),
            cells,
            polarisations: pols,
            single_efficiency_iris: single_lens.efficiency_iris,
            single,
            bifocal,
        },
        widths,
        focal_planes,
    ))
}

/// The array with every lens holding the chosen rectangles (the widths maps of [`choose_cells`]), laid out by
/// `metalens_layout` as `metaii gds` lays out the paper's array: whole cells only, a 1 nm database grid, the
/// gaps checked against 30 nm.
fn layout_of(sys: &System, widths: &[Array2<f64>], ctx: &Context) -> Result<(metalens_layout::layout::Layout, Gds)> {
    use metalens_layout::layout::{LensCells, OUTSIDE};
    let lens = lens_of(sys, PhaseModel::Ideal);
    let range = lens.cell_range();
    let n = range.clone().count();
    let (wx, wy) = (&widths[0], &widths[1]);
    let mut kinds: Vec<(f64, f64)> = Vec::new();
    let mut levels = vec![OUTSIDE; n * n];
    for ((r, c), &x) in wx.indexed_iter() {
        if !x.is_finite() {
            continue;
        }
        let y = wy[[r, c]];
        let k = match kinds.iter().position(|&(a, b)| a == x && b == y) {
            Some(k) => k,
            None => {
                kinds.push((x, y));
                kinds.len() - 1
            }
        };
        if k >= OUTSIDE as usize {
            return Err(bad_input(format!("--widths: expected at most {} distinct rectangles in the design for its layout", OUTSIDE - 1)));
        }
        levels[r * n + c] = k as u8;
    }
    // A layout has at least two levels: an unused empty one makes up a design of one rectangle.
    if kinds.len() < 2 {
        kinds.push((0.0, 0.0));
    }
    crate::memory::check("design bifocal: layout", (n * n) as u64, ctx.max_memory)?;
    let cells = LensCells { i0: range.start, n, levels };
    lay_out(sys, kinds.iter().map(|k| k.0).collect(), Some(kinds.iter().map(|k| k.1).collect()), cells)
}

/// The system's array with every lens holding `cells` (levels of `widths`, and of `widths_y` for rectangles),
/// laid out as `metaii gds` lays out the paper's array (square pillars, whole cells only, a 1 nm database grid),
/// with its counts and its gaps checked against 30 nm.
pub(crate) fn lay_out(
    sys: &System,
    widths: Vec<f64>,
    widths_y: Option<Vec<f64>>,
    cells: metalens_layout::layout::LensCells,
) -> Result<(metalens_layout::layout::Layout, Gds)> {
    use metalens_layout::layout::{Layout, Pillar, Spec};
    use metalens_sim::design::{ArrayDesign, Variation};
    let levels = widths.len();
    let array = ArrayDesign { lens: lens_of(sys, PhaseModel::Ideal), pitch: sys.lens_pitch, count: (sys.lens_count[0], sys.lens_count[1]) };
    let spec = Spec {
        lenses: array.lenses(&Variation::none()).map_err(bad_input)?,
        widths,
        widths_y,
        pillar: Pillar::Square,
        layer: 1,
        datatype: 0,
        db_unit: 1e-9,
    };
    let layout = Layout::with_cells(spec, cells).map_err(bad_input)?;
    let stats = layout.stats(30e-9);
    let rectangles = (0..levels).filter(|&k| layout.drawn(k) && stats.per_level[k] > 0).count();
    let gds = Gds {
        pillars: stats.pillars,
        rectangles,
        min_gap_m: stats.min_gap,
        gap_violations: [stats.gap_violations.0, stats.gap_violations.1],
        min_feature_m: stats.min_feature,
    };
    Ok((layout, gds))
}

type Choices = (Vec<CellMap>, Vec<Array2<f64>>, Vec<(f64, f64)>);

/// Every cell's rectangle for its two hyperbolic phases: the x and y cell maps, the widths per cell (row 0 at
/// the bottom, NaN outside) and each polarisation's RMS phase error and mean power. `lib` has passed
/// [`nonempty`].
fn choose_cells(sys: &System, lib: &Library, f: (f64, f64)) -> Result<Choices> {
    use rayon::prelude::*;
    let lx = LensDesign { focal_length: f.0, ..lens_of(sys, PhaseModel::Ideal) };
    let ly = LensDesign { focal_length: f.1, ..lens_of(sys, PhaseModel::Ideal) };
    let range = lx.cell_range();
    let n = range.clone().count();
    let a = sys.lattice;
    let floor = eligible(sys);
    let rows: Vec<Vec<Option<metalens_sim::birefringent::Choice>>> = range
        .clone()
        .collect::<Vec<_>>()
        .par_iter()
        .map(|&j| {
            range
                .clone()
                .map(|i| {
                    lx.cell_level(i, j, 2)?;
                    let (x, y) = ((i as f64 + 0.5) * a, (j as f64 + 0.5) * a);
                    choose(lib, (lx.delay(x, y), ly.delay(x, y)), floor)
                })
                .collect()
        })
        .collect();
    let zero = Complex64::new(0.0, 0.0);
    let (mut tx, mut ty) = (Array2::from_elem((n, n), zero), Array2::from_elem((n, n), zero));
    let (mut wx, mut wy) = (Array2::from_elem((n, n), f64::NAN), Array2::from_elem((n, n), f64::NAN));
    let (mut ex, mut ey, mut px, mut py, mut count) = (0.0, 0.0, 0.0, 0.0, 0usize);
    for (r, row) in rows.iter().enumerate() {
        for (c, choice) in row.iter().enumerate() {
            let Some(ch) = choice else { continue };
            tx[[r, c]] = ch.cell.tx;
            ty[[r, c]] = ch.cell.ty;
            wx[[r, c]] = ch.cell.wx;
            wy[[r, c]] = ch.cell.wy;
            ex += ch.error.0 * ch.error.0;
            ey += ch.error.1 * ch.error.1;
            px += ch.cell.tx_power;
            py += ch.cell.ty_power;
            count += 1;
        }
    }
    let m = count.max(1) as f64;
    let first = (range.start, range.start);
    Ok((
        vec![CellMap { wavelength: sys.design_wavelength, first, t: tx }, CellMap { wavelength: sys.design_wavelength, first, t: ty }],
        vec![wx, wy],
        vec![((ex / m).sqrt(), px / m), ((ey / m).sqrt(), py / m)],
    ))
}

/// Write `layout` at `path` as hierarchical GDSII, atomically.
pub(crate) fn write_gds(layout: &metalens_layout::layout::Layout, path: &Path) -> Result<PathBuf> {
    optics_core::io::atomic_write(path, |w| {
        layout
            .write_hierarchical(w)
            .map(|_| ())
            .map_err(|e| optics_core::Error::Io { path: path.into(), source: std::io::Error::other(e.to_string()) })
    })?;
    Ok(path.to_path_buf())
}

impl BifocalReport {
    /// What `metaii design bifocal` prints.
    pub fn text(&self) -> String {
        let line = |name: &str, a: &ArrayFigures| {
            format!(
                "  {name}: f = ({:.4}, {:.4}) mm, CDPs at ({:.2}, {:.2}) D; depth of field {:.2} D ({:.2} to {:.2} D); modulation at the paper's CDP {:.3}, peak {:.3}; cue ratios {:.2}, {:.2}\n",
                a.focal_length_x_m * 1e3,
                a.focal_length_y_m * 1e3,
                a.cdp_vergence_per_m[0],
                a.cdp_vergence_per_m[1],
                a.dof.width_per_m,
                a.dof.far_vergence_per_m,
                a.dof.near_vergence_per_m,
                a.modulation_at_paper_cdp,
                a.peak_modulation,
                a.cue_ratio_near,
                a.cue_ratio_far
            )
        };
        let mut s = format!("Bifocal array ({}), {} candidates, {} pairs\n", self.system, self.candidates_m.len(), self.search.pairs);
        s += "ideal lenses:\n";
        s += &line("single", &self.single);
        s += &line("bifocal", &self.bifocal);
        s += &format!(
            "  depth of field x{:.2}, contrast cost at the paper's CDP {:.1} %; {}\n",
            self.dof_ratio,
            self.contrast_cost * 100.0,
            self.search.stopped
        );
        for t in &self.by_threshold {
            s += &format!(
                "  at threshold {}: single {:.2} D, bifocal {:.2} D (x{:.2}), CDPs at ({:.2}, {:.2}) D; the best single focal length {:.4} mm, {:.2} D (bifocal x{:.2} of it)\n",
                t.threshold,
                t.single_dof_per_m,
                t.bifocal_dof_per_m,
                t.dof_ratio,
                t.cdp_vergence_per_m[0],
                t.cdp_vergence_per_m[1],
                t.best_single_focal_length_m * 1e3,
                t.best_single_dof_per_m,
                t.gain_over_best_single
            );
        }
        s += &format!("pillar-realised ({} rectangles, {} cells):\n", self.realised.rectangles, self.realised.cells);
        for p in &self.realised.polarisations {
            s += &format!(
                "  {} polarisation: f {:.4} mm found ({:.4} designed), efficiency {:.3} (iris of diameter 3 FWHM; ideal {:.3}), {:.3} (3 FWHM circle), RMS phase error {:.3} rad\n",
                p.name,
                p.focal_length_m * 1e3,
                p.design_focal_length_m * 1e3,
                p.efficiency_iris.unwrap_or(f64::NAN),
                p.ideal_efficiency_iris.unwrap_or(f64::NAN),
                p.efficiency_circle.unwrap_or(f64::NAN),
                p.rms_phase_error_rad
            );
        }
        s += &line("single (8 pillars)", &self.realised.single);
        s += &line("bifocal (rectangles)", &self.realised.bifocal);
        s += &format!(
            "layout: {} pillars of {} rectangles, smallest gap {:.1} nm, smallest pillar {:.1} nm\n",
            self.gds.pillars,
            self.gds.rectangles,
            self.gds.min_gap_m * 1e9,
            self.gds.min_feature_m * 1e9
        );
        s += &format!("goal {}", self.goal);
        s
    }

    /// Write `design.json`, `design.gds` (the array of realised lenses, hierarchical GDSII), `pillar_wx.npy` and
    /// `pillar_wy.npy` (m per cell, NaN outside, row 0 at the bottom), `modulation.png`, `dof_pairs.png`,
    /// `focal_planes.png` and `retina.png` (each with its SVG) into `dir`.
    pub fn write(&mut self, dir: &Path) -> Result<()> {
        use optics_core::plot::{Colormap, Heatmap, HeatmapGrid, LineChart, Origin, Series};
        crate::output::out_dir(dir)?;
        let mut files = Vec::new();
        if let Some(layout) = &self.layout {
            files.push(write_gds(layout, &dir.join("design.gds"))?);
        }
        for (name, a) in ["pillar_wx.npy", "pillar_wy.npy"].iter().zip(&self.pillar_widths) {
            let p = dir.join(name);
            optics_core::io::write_npy(&p, a)?;
            files.push(p);
        }
        let pts = |m: &[f64]| self.scan_per_m.iter().zip(m).filter(|(_, v)| v.is_finite()).map(|(&a, &v)| (a, v)).collect::<Vec<_>>();
        let (lo, hi) = (self.scan_per_m[0], self.scan_per_m[self.scan_per_m.len() - 1]);
        let chart = LineChart::new(
            format!("{:.0} cycles/deg grating, eye accommodated on it", self.cycles_per_degree),
            "grating vergence from the eye (D)",
            "retinal modulation in phase with the grating / the grating's own",
        )
        .with(Series::line("single array, ideal lenses", pts(&self.single.modulation)))
        .with(Series::line("bifocal array, ideal lenses (unpolarised)", pts(&self.bifocal.modulation)))
        .with(Series::dashed("single array, 8 pillars", pts(&self.realised.single.modulation)))
        .with(Series::dashed("bifocal array, rectangular pillars", pts(&self.realised.bifocal.modulation)))
        .with(Series::dashed(format!("threshold {}", self.threshold), vec![(lo, self.threshold), (hi, self.threshold)]))
        .ranges(Some((lo, hi)), Some((-0.3, 1.0)));
        files.extend(chart.save(&dir.join("modulation"))?);
        // The map of pairs over the requested candidates, by vergence, when they are evenly spaced.
        let mut idx = self.regular.clone();
        idx.sort_by(|&a, &b| self.candidates_per_m[a].total_cmp(&self.candidates_per_m[b]));
        let steps: Vec<f64> = idx.windows(2).map(|w| self.candidates_per_m[w[1]] - self.candidates_per_m[w[0]]).collect();
        let even = !steps.is_empty() && steps.iter().all(|s| (s / steps[0] - 1.0).abs() < 1e-6);
        if even {
            let nc = idx.len();
            let data = Array2::from_shape_fn((nc, nc), |(r, c)| self.dof_pairs_per_m[idx[c]][idx[r]]);
            let (a0, a1) = (self.candidates_per_m[idx[0]], self.candidates_per_m[idx[nc - 1]]);
            let half = 0.5 * steps[0];
            let map = Heatmap::new(
                "depth of field of each pair of central depth planes, ideal lenses",
                data,
                (a0 - half, a1 + half),
                (a0 - half, a1 + half),
            )
            .labels(
                "x polarisation's central depth plane (D from the eye)",
                "y polarisation's (D from the eye)",
                "depth of field (D)",
            );
            files.extend(map.save(&dir.join("dof_pairs"))?);
        }
        if let Some((_, h)) = self.focal_planes.first() {
            let h = h * 1e6;
            let peak = self.focal_planes.iter().map(|(d, _)| d.iter().copied().fold(0.0, f64::max)).fold(0.0, f64::max);
            let grid = HeatmapGrid {
                title: "focal planes of the rectangular-pillar lens, per polarisation".into(),
                panels: self
                    .focal_planes
                    .iter()
                    .zip(["x", "y"])
                    .map(|((d, _), n)| (format!("{n} polarisation"), d / peak.max(f64::MIN_POSITIVE)))
                    .collect(),
                columns: 2,
                x_extent: (-h, h),
                y_extent: (-h, h),
                origin: Origin::Upper,
                x_label: "x (um)".into(),
                y_label: "y (um)".into(),
                value_label: "intensity / brightest".into(),
                colormap: Colormap::Inferno,
                value_range: (0.0, 1.0),
                size: (1100, 560),
            };
            files.extend(grid.save(&dir.join("focal_planes"))?);
        }
        if !self.pictures.is_empty() {
            let hf = self.half_field.to_degrees();
            let peak = self.pictures.iter().map(|(_, d)| d.iter().copied().fold(0.0, f64::max)).fold(0.0, f64::max);
            let grid = HeatmapGrid {
                title: "the paper's scene, unpolarised light, ideal lenses".into(),
                panels: self.pictures.clone(),
                columns: 2,
                x_extent: (-hf, hf),
                y_extent: (-hf, hf),
                origin: Origin::Upper,
                x_label: "field angle x (deg)".into(),
                y_label: "field angle y (deg)".into(),
                value_label: "luminance (R + G + B, each 1 for in-focus white)".into(),
                colormap: Colormap::Gray,
                value_range: (0.0, peak.max(1e-9)),
                size: (1100, 1100),
            };
            files.extend(grid.save(&dir.join("retina"))?);
        }
        self.files = files;
        let json = dir.join("design.json");
        crate::output::write_json(&json, self)?;
        self.files.push(json);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lens_equation_round_trips_and_refuses_unreachable_focal_lengths() {
        let (sys, _) = load_system(None, "paper-real").unwrap();
        let a = cdp_vergence(&sys, sys.focal_length).unwrap();
        // The paper's CDP is 36.25 mm behind the array, 56.25 mm from the eye.
        assert!((1.0 / a - 56.25e-3).abs() < 1e-9, "{a}");
        assert!((focal_length_for(&sys, a).unwrap() / sys.focal_length - 1.0).abs() < 1e-12);
        assert!(focal_length_for(&sys, 45.0).is_none() && cdp_vergence(&sys, 4e-3).is_none());
        let ctx = Context::new();
        for (req, want) in [
            (
                BifocalRequest { focal_lengths: Some((4e-3, 6e-3)), ..BifocalRequest::default() },
                "--focal-lengths (x): expected a focal length longer than the 5.000 mm gap (a virtual central depth plane behind the array), got 4.0000 mm",
            ),
            (
                BifocalRequest { candidates: vec![10.0, 45.0], ..BifocalRequest::default() },
                "--candidates: expected vergences whose central depth plane lies behind the array beyond the gap (below 40.00 D), got 45 D",
            ),
            (BifocalRequest { widths: 1, ..BifocalRequest::default() }, "--widths: expected a library of 2 to 64 widths per axis, got 1"),
            (
                BifocalRequest { scan: vec![3.0, 2.0, 4.0], ..BifocalRequest::default() },
                "--scan: expected at least 3 increasing vergences > 0 (dioptres)",
            ),
        ] {
            let e = bifocal(&req, &ctx).unwrap_err();
            assert!(e.is_input() && e.to_string() == want, "{e}");
        }
        // The default search needs more than the default minute by its estimate on one thread: refused before it
        // starts.
        let e = bifocal(&BifocalRequest::default(), &Context::sequential()).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("design bifocal: would take about"), "{e}");
    }

    /// An empty library (no rectangle passes the power floor) is refused in one line.
    #[test]
    fn an_empty_library_is_refused() {
        let lib = Library { wavelength: 547e-9, widths: vec![0.0, 1e-7], cells: Vec::new() };
        let e = nonempty(&lib, metalens_sim::library::Eligible::power(0.3)).err().unwrap();
        assert!(e.is_input() && e.to_string().starts_with("--widths: the rectangular library is empty"), "{e}");
        // A floor above every pillar leaves only the empty cell: refused naming the key.
        let cell = |w: f64| metalens_sim::birefringent::Cell {
            wx: w,
            wy: w,
            tx: Complex64::new(1.0, 0.0),
            ty: Complex64::new(1.0, 0.0),
            tx_power: 0.9,
            ty_power: 0.9,
        };
        let lib = Library { wavelength: 547e-9, widths: vec![0.0, 1e-7], cells: vec![cell(0.0), cell(1e-7)] };
        assert!(nonempty(&lib, metalens_sim::library::Eligible { min_power: 0.3, min_width: 1e-7 }).is_ok());
        let e = nonempty(&lib, metalens_sim::library::Eligible { min_power: 0.3, min_width: 2e-7 }).err().unwrap();
        assert!(e.is_input() && e.to_string().starts_with("metasurface.min_feature: expected rectangles at least 200.0 nm"), "{e}");
    }

    /// `[metasurface] min_feature` keeps every chosen rectangle's narrower side at none or at least the floor,
    /// where without it some are narrower.
    #[test]
    fn the_smallest_feature_bounds_the_rectangles() {
        let ctx = Context::new();
        let (sys, _) = load_system(None, "paper-real").unwrap();
        let req = BifocalRequest { widths: 6, ..Default::default() };
        let lib = rectangles(&sys, &req, &ctx).unwrap();
        let f = (sys.focal_length, 1.1 * sys.focal_length);
        let narrowest = |s: &System| {
            let (_, widths, _) = choose_cells(s, &lib, f).unwrap();
            widths[0]
                .iter()
                .zip(&widths[1])
                .filter(|(x, _)| x.is_finite())
                .map(|(x, y)| x.min(*y))
                .filter(|&w| w > 0.0)
                .fold(f64::INFINITY, f64::min)
        };
        let floor = 1.5 * lib.widths[1];
        assert!(narrowest(&sys) < floor);
        assert!(narrowest(&System { min_feature: floor, ..sys.clone() }) >= floor);
    }

    /// A small run end to end: the reported depth of field of the chosen pair is what imaging the two
    /// polarisations together gives (the linear shortcut checked against `Multiplexed`), the layout has no gap
    /// violation, and the files are written. Then f_x = f_y = f: two halves through `Multiplexed` reproduce the
    /// single array imaged alone, bit for bit, in the scan and in the pictures.
    #[test]
    fn the_bifocal_design_runs_and_equal_focal_lengths_are_the_single_array() {
        let ctx = Context::new().with_max_time(f64::INFINITY);
        let small = BifocalRequest {
            candidates: vec![10.0, 24.0],
            scan: vec![4.0, 8.0, 12.0, 16.0, 20.0, 24.0, 28.0, 32.0, 36.0],
            retina: 96,
            widths: 4,
            ..BifocalRequest::default()
        };
        let mut r = bifocal(&small, &ctx).unwrap();
        assert_eq!((r.candidates_m.len(), r.search.pairs), (3, 6));
        assert!(r.search.stopped.starts_with("exhaustive"), "{}", r.search.stopped);
        let (sys, _) = load_system(None, "paper-real").unwrap();
        let mut opts = ViewOptions::default_for(&sys).unwrap();
        opts.retina = Retina::spanning(96, Retina::default_for(&sys).unwrap().half_field() * 2.0).unwrap();
        let half = |f: f64| Part { system: System { focal_length: f, ..sys.clone() }, options: opts.clone(), weight: 0.5 };
        let b = &r.bifocal;
        let imaged = in_focus_scan(&[half(b.focal_length_x_m), half(b.focal_length_y_m)], small.frequency, &r.scan_per_m).unwrap();
        let m: Vec<f64> = imaged.iter().map(|f| f.signed_modulation() / GRATING_MODULATION).collect();
        for (a, c) in m.iter().zip(&b.modulation) {
            assert!((a - c).abs() < 1e-12, "{m:?} against {:?}", b.modulation);
        }
        let dof = depth_range(&r.scan_per_m, &m, small.threshold).unwrap();
        assert!((dof.width() - b.dof.width_per_m).abs() < 1e-9 && b.cue_ratio_near >= 1.2 && b.cue_ratio_far >= 1.2, "{}", r.text());
        assert_eq!(r.by_threshold.len(), THRESHOLDS.len());
        for p in &r.realised.polarisations {
            let e = p.efficiency_iris.unwrap();
            assert!(e > 0.0 && e < p.ideal_efficiency_iris.unwrap() && p.rms_phase_error_rad.is_finite(), "{p:?}");
        }
        let dir = std::env::temp_dir().join(format!("metaii-bifocal-{}", std::process::id()));
        r.write(&dir).unwrap();
        assert!(r.gds.pillars > 0 && r.gds.rectangles >= 2 && r.gds.gap_violations == [0, 0], "{:?}", r.gds);
        assert!(r.gds.min_gap_m >= 30e-9 - 1e-12, "{:?}", r.gds);
        for f in ["design.json", "design.gds", "pillar_wx.npy", "modulation.png", "dof_pairs.png", "focal_planes.png", "retina.png"] {
            assert!(dir.join(f).is_file(), "{f}");
        }
        std::fs::remove_dir_all(&dir).unwrap();

        let f = sys.focal_length;
        let same = bifocal(&BifocalRequest { focal_lengths: Some((f, f)), ..small.clone() }, &ctx).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let signed = |s: &[Fundamental]| s.iter().map(|f| f.signed_modulation() / GRATING_MODULATION).collect::<Vec<_>>();
        let alone = in_focus_scan(&[Part { weight: 1.0, ..half(f) }], small.frequency, &same.scan_per_m).unwrap();
        let halves = in_focus_scan(&[half(f), half(f)], small.frequency, &same.scan_per_m).unwrap();
        assert_eq!(bits(&signed(&halves)), bits(&signed(&alone)));
        assert_eq!(bits(&same.bifocal.modulation), bits(&signed(&alone)));
        for e in 0..2 {
            let (single, both) = (&same.pictures[2 * e].1, &same.pictures[2 * e + 1].1);
            assert!(single.iter().zip(both).all(|(a, b)| a.to_bits() == b.to_bits()) && single.iter().any(|&v| v > 0.1));
        }
        // The requested order is kept: x at the first focal length.
        let swapped = bifocal(&BifocalRequest { focal_lengths: Some((6.1e-3, 5.6e-3)), ..small.clone() }, &ctx).unwrap();
        assert_eq!((swapped.bifocal.focal_length_x_m, swapped.bifocal.focal_length_y_m), (6.1e-3, 5.6e-3));
        assert!(swapped.realised.polarisations[0].design_focal_length_m == 6.1e-3);
    }
}
