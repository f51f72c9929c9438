//! `metaii fig2`: the metalens array simulated end to end (the paper's Fig. 2e-h): focal length, depth of
//! focus, y-z maps of every lens, the focal plane, the x cross-section with its Airy fit, the MTF with both
//! diffraction limits, and the same at the display's three colours (the dispersion `f lambda_d / lambda` of
//! a diffractive lens, docs/fig2.md).
//!
//! Identical lenses are simulated once (every lens of a nominal array has the same design); with a
//! fabrication variation each lens is simulated. Every propagation goes through one
//! [`metalens_sim::propagation::Plans`], so the FFT plans are made once per grid shape for the whole run.

use crate::context::Context;
use crate::error::{Result, bad_input};
use crate::input::{lens_of, load_system};
use crate::output::{write_csv, write_json};
use ii_render::system::System;
use metalens_sim::analysis::lens::{LensReport, Settings, characterise};
use metalens_sim::design::{ApertureShape, ArrayDesign, PhaseModel, PillarSet, Variation};
use metalens_sim::propagation::Plans;
use ndarray::Array3;
use num_complex::Complex64;
use optics_core::fft::Parallelism;
use optics_core::plot::{Colormap, Heatmap, HeatmapGrid, LineChart, Origin, Series};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The lens model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum LensKind {
    /// The continuous hyperbolic phase.
    #[default]
    Ideal,
    /// The wrapped phase quantised to `levels` values per 416 nm cell.
    Quantized,
    /// Realised per 416 nm cell by the `levels` pillars of the RCWA library (or `library`), each
    /// transmitting its own amplitude and phase at each wavelength.
    Library,
}

/// What to simulate (SI units; `Default` is the command's defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// System file (TOML) or built-in name (`paper-real`, `paper-ar`); `None` is `paper-real`. Only the lens
    /// array is used.
    pub system: Option<String>,
    /// Lens model.
    pub lens: LensKind,
    /// Phase levels of the quantised and library models.
    pub levels: usize,
    /// A pillar library CSV (width, wavelength, amplitude, phase columns; `metaii library` writes one) for
    /// [`LensKind::Library`]; `None`: the paper's cell solved by RCWA at the wavelengths asked.
    pub library: Option<PathBuf>,
    /// A pillar library already in memory (a [`crate::library::Report`]'s `library`, with a description of
    /// its source) for [`LensKind::Library`], used instead of `library` and the RCWA default. Not serialised.
    #[serde(skip)]
    pub library_curves: Option<std::sync::Arc<(Vec<metalens_sim::library::Curve>, String)>>,
    /// Pillar index of the RCWA library (a number or a material), over the system's `[metasurface]` one;
    /// `None` keeps the system's. Not with `library`.
    pub n_pillar: Option<crate::material::IndexSpec>,
    /// Substrate index of the RCWA library, over the system's; not with `library`.
    pub n_substrate: Option<crate::material::IndexSpec>,
    /// Wavelengths of the dispersion study, metres (the design wavelength is always included).
    pub wavelengths: Vec<f64>,
    /// Fabrication variation: standard deviation of each lens's focal length, relative (0.005 = 0.5 %).
    pub focal_sigma: f64,
    /// Fabrication variation: standard deviation of each 416 nm cell's delay, radians.
    pub phase_sigma: f64,
    /// Seed of the fabrication variation.
    pub seed: u64,
    /// Start of the axial range, metres (`None`: first-order focus minus twice the paraxial depth of focus).
    pub z_min: Option<f64>,
    /// End of the axial range, metres (give both ends or neither).
    pub z_max: Option<f64>,
    /// Samples along z of the on-axis scan and the y-z maps (>= 3).
    pub z_samples: usize,
    /// Accurate settings (half the planner's pitch, four times its window; ~10x the time): docs/fig2.md.
    pub fine: bool,
    /// The field point: the angle in air between the lens axis and the incident plane wave (its chief ray),
    /// radians in `[0, 60 deg]`; 0 is on axis. Off axis every lens and wavelength is lit by that wave, and
    /// the scan, the y-z maps, the focal plane and the energy measures follow the chief ray
    /// ([`metalens_sim::analysis::lens::Settings::field`]).
    pub field_angle: f64,
    /// The field point's azimuth, radians from the x axis (0: the chief ray tilts along x).
    pub field_azimuth: f64,
}

impl Default for Request {
    fn default() -> Self {
        Request {
            system: None,
            lens: LensKind::Ideal,
            levels: 8,
            library: None,
            library_curves: None,
            n_pillar: None,
            n_substrate: None,
            wavelengths: vec![460e-9, 547e-9, 630e-9],
            focal_sigma: 0.0,
            phase_sigma: 0.0,
            seed: 1,
            z_min: None,
            z_max: None,
            z_samples: 401,
            fine: false,
            field_angle: 0.0,
            field_azimuth: 0.0,
        }
    }
}

/// The paper's measured focal length (Fig. 2 and its text).
pub const PAPER_F: f64 = ii_render::system::paper::MEASURED_FOCAL_LENGTH;
/// The paper's measured focal-spot FWHM (Airy fit, Fig. 2g).
pub const PAPER_FWHM: f64 = ii_render::system::paper::MEASURED_FWHM;
/// The paper's measured depth of focus (Fig. 2e).
pub const PAPER_DOF: f64 = ii_render::system::paper::MEASURED_DOF;
/// Transmission a pillar must keep at the design wavelength to be chosen (zero-order power).
pub const MIN_PILLAR_POWER: f64 = 0.3;

/// The efficiency keys of the report and what each means.
pub fn efficiency_definitions() -> BTreeMap<String, String> {
    [
        ("efficiency", "3 FWHM circle: the focal-plane power within a circle of radius 3 FWHM, over the power incident on the aperture"),
        (
            "efficiency_iris",
            "3 FWHM iris: the focal-plane power through an iris of diameter 3 FWHM, over the power incident on the aperture (Khorasaninejad et al., Science 352, 1190 (2016))",
        ),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect()
}

/// The pillar set of [`LensKind::Library`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pillars {
    /// Where the library came from (the CSV's path or the RCWA sweep).
    pub source: String,
    /// Phase levels.
    pub levels: usize,
    /// How each level got its pillar (`[metasurface] pillar_rule`: `nearest-phase` or `in-phase`).
    pub rule: String,
    /// Smallest zero-order power a chosen pillar keeps.
    pub min_t00_power: f64,
    /// Narrowest pillar a level may take, none besides (`[metasurface] min_feature`; 0 for no floor).
    pub min_width_m: f64,
    /// Width of each level's pillar.
    pub width_m: Vec<f64>,
    /// Each level's phase error at the design wavelength.
    pub phase_error_rad: Vec<f64>,
    /// Each level's zero-order power at the design wavelength.
    pub t00_power: Vec<f64>,
    /// Off axis (`field_angle` > 0): the pillars' transmissions at the field angle against the normal-incidence
    /// ones the lens uses.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub oblique: Option<ObliqueCheck>,
}

/// The local periodic approximation at normal incidence, checked at the field point: each level's pillar solved
/// by RCWA lit from the field's direction (`metalens_sim::library::oblique_transmissions`: from the substrate,
/// p-polarised, the zero order leaving into air along the chief ray), against the normal-incidence transmission
/// the lens is simulated with. A phase change common to every level is a piston and changes nothing, so the
/// phase changes are taken about their mean.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObliqueCheck {
    /// What was solved, or why nothing was (a library read from a file has no cell to solve).
    pub method: String,
    /// Per wavelength of the run.
    pub wavelengths: Vec<ObliqueAt>,
    /// The largest phase change of a level about the levels' mean, over the wavelengths, rad.
    pub max_phase_change_rad: Option<f64>,
    /// The largest change of a level's amplitude, relative, over the wavelengths.
    pub max_amplitude_change: Option<f64>,
}

/// [`ObliqueCheck`] at one wavelength.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObliqueAt {
    /// Wavelength.
    pub wavelength_m: f64,
    /// Each level's `|t(theta)| / |t(0)|`.
    pub amplitude_ratio: Vec<f64>,
    /// Each level's `arg(t(theta) / t(0))` about the levels' mean, rad.
    pub phase_change_rad: Vec<f64>,
}

/// Phase changes above this (rad, about the levels' mean) make the normal-incidence pillars doubtful: a change
/// of this size spread over the levels costs up to about `1 - exp(-0.2^2)`, 4 %, of the Strehl ratio.
pub const OBLIQUE_PHASE_WARNING: f64 = 0.2;

/// Amplitude changes above this (relative) make the normal-incidence pillars doubtful too.
pub const OBLIQUE_AMPLITUDE_WARNING: f64 = 0.2;

/// The direction sines of `req`'s field point; exactly `(0, 0)` for a zero angle, whatever the azimuth (so that
/// the report is the on-axis one, bit for bit).
fn field_sines(req: &Request) -> (f64, f64) {
    let (theta, phi) = (req.field_angle, req.field_azimuth);
    if theta == 0.0 { (0.0, 0.0) } else { (theta.sin() * phi.cos(), theta.sin() * phi.sin()) }
}

/// Solve `set`'s pillars at `req`'s field point (see [`ObliqueCheck`]).
fn oblique_check(set: &PillarSet, spec: Option<&metalens_sim::library::LibrarySpec>, req: &Request, ctx: &Context) -> Result<ObliqueCheck> {
    let Some(spec) = spec else {
        return Ok(ObliqueCheck {
            method: "not checked: the library came from a file or memory, with no cell to solve at the field angle; the lens uses its normal-incidence transmissions".into(),
            wavelengths: Vec::new(),
            max_phase_change_rad: None,
            max_amplitude_change: None,
        });
    };
    let s = field_sines(req);
    let solver = metalens_sim::rcwa::Solver::new();
    let mut out = Vec::new();
    let (mut max_phase, mut max_amp) = (0.0f64, 0.0f64);
    for (w, normal) in &set.transmissions {
        let oblique =
            metalens_sim::library::oblique_transmissions(spec, &set.widths, *w, s, &solver, ctx.parallelism).map_err(bad_input)?;
        let ratio: Vec<Complex64> = oblique.iter().zip(normal).map(|(o, n)| o / n).collect();
        let mean = ratio.iter().sum::<Complex64>().arg();
        let phase: Vec<f64> = ratio.iter().map(|r| metalens_sim::library::wrap(r.arg() - mean)).collect();
        let amplitude: Vec<f64> = ratio.iter().map(|r| r.norm()).collect();
        max_phase = phase.iter().fold(max_phase, |m, p| m.max(p.abs()));
        max_amp = amplitude.iter().fold(max_amp, |m, a| m.max((a - 1.0).abs()));
        out.push(ObliqueAt { wavelength_m: *w, amplitude_ratio: amplitude, phase_change_rad: phase });
    }
    Ok(ObliqueCheck {
        method: format!(
            "each level's pillar by RCWA ({} orders, whole space) lit from the substrate, p-polarised, its zero order leaving into air at {:.2} deg (azimuth {:.1} deg), against normal incidence",
            spec.harmonics,
            req.field_angle.to_degrees(),
            req.field_azimuth.to_degrees()
        ),
        wavelengths: out,
        max_phase_change_rad: Some(max_phase),
        max_amplitude_change: Some(max_amp),
    })
}

/// One lens at one wavelength.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LensSummary {
    /// Wavelength.
    pub wavelength_m: f64,
    /// First-order focal length at this wavelength, `f lambda_d / lambda`.
    pub design_focal_length_m: f64,
    /// Distance of the on-axis intensity peak.
    pub focal_length_m: f64,
    /// `focal_length_m - design_focal_length_m`.
    pub focal_shift_m: f64,
    /// Axial FWHM of the on-axis intensity.
    pub dof_m: f64,
    /// Half-maximum width of the focal x cross-section.
    pub fwhm_x_m: f64,
    /// FWHM of the Airy fit.
    pub fwhm_airy_m: f64,
    /// Focusing efficiency, "3 FWHM circle": the incident power's fraction within a circle of radius 3 FWHM
    /// (`None` when the window is smaller).
    pub efficiency: Option<f64>,
    /// Focusing efficiency, "3 FWHM iris": the fraction through an iris of diameter 3 FWHM, the usual
    /// definition of metalens papers (Khorasaninejad et al., Science 2016).
    pub efficiency_iris: Option<f64>,
    /// Strehl ratio.
    pub strehl: f64,
}

impl LensSummary {
    fn of(r: &LensReport) -> Self {
        LensSummary {
            wavelength_m: r.wavelength,
            design_focal_length_m: r.design_focal_length,
            focal_length_m: r.focal_length,
            focal_shift_m: r.focal_length - r.design_focal_length,
            dof_m: r.dof,
            fwhm_x_m: r.fwhm_x,
            fwhm_airy_m: r.airy.fwhm,
            efficiency: r.efficiency,
            efficiency_iris: r.efficiency_iris,
            strehl: r.strehl,
        }
    }
}

/// One simulated lens of the array at the design wavelength.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PerLens {
    /// Its values.
    #[serde(flatten)]
    pub lens: LensSummary,
    /// Its `(column, row)` in the array.
    pub index: [usize; 2],
    /// Its centre.
    pub centre_m: [f64; 2],
}

/// The Airy fit of the first lens's x cross-section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AiryFitSummary {
    /// Peak of the fit (of the normalised cross-section).
    pub amplitude: f64,
    /// Its centre.
    pub centre_m: f64,
    /// RMS of the fit's residuals.
    pub rms_residual: f64,
    /// Samples fitted.
    pub points: usize,
}

/// The first lens's MTF along x and the diffraction limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mtf {
    /// Frequencies, cycles per metre.
    pub freq_per_m: Vec<f64>,
    /// Simulated MTF.
    pub mtf_x: Vec<f64>,
    /// Limit of the modelled aperture (square: the triangle).
    pub limit_square: Vec<f64>,
    /// The paper's convention: the circle of the square's diagonal.
    pub limit_diagonal: Vec<f64>,
}

/// The first lens's encircled-energy curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EncircledEnergy {
    /// Radii.
    pub radius_m: Vec<f64>,
    /// Fraction of the transmitted power within each.
    pub fraction: Vec<f64>,
}

/// The fabrication variation simulated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VariationSummary {
    /// Relative focal-length spread.
    pub focal_sigma: f64,
    /// Per-cell delay spread.
    pub phase_sigma_rad: f64,
    /// Seed.
    pub seed: u64,
}

/// How the first lens was sampled.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SamplingSummary {
    /// Input pitch.
    pub pitch_m: f64,
    /// Grid edge.
    pub n: usize,
    /// Sampled at the metasurface lattice.
    pub lattice: bool,
    /// Power in directions that miss the output region.
    pub dropped_power: f64,
    /// The planner's reasons.
    pub explanation: Vec<String>,
    /// Samples along z.
    pub z_samples: usize,
    /// Samples along y of the y-z maps.
    pub y_samples: usize,
    /// Samples per side of the focal-plane window.
    pub window_samples: usize,
    /// The fine settings were used.
    pub fine: bool,
}

/// One point of the reference check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferencePoint {
    /// Distance.
    pub z_m: f64,
    /// The fast on-axis intensity.
    pub fast: f64,
    /// The Rayleigh-Sommerfeld intensity.
    pub reference: f64,
}

/// The on-axis check against the direct Rayleigh-Sommerfeld sum.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceCheck {
    /// The reference method.
    pub method: String,
    /// The points checked.
    pub points: Vec<ReferencePoint>,
    /// Largest relative error, each point against its own reference.
    pub max_rel_error: f64,
    /// Largest error relative to the on-axis peak.
    pub max_error_of_peak: f64,
}

/// The paper's measured values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PaperValues {
    /// Focal length.
    pub focal_length_m: f64,
    /// Airy-fit FWHM.
    pub fwhm_airy_m: f64,
    /// Depth of focus.
    pub dof_m: f64,
}

/// What the figures and data files are made of (not in the JSON).
#[derive(Clone, Debug, Default)]
pub struct Arrays {
    /// The distinct lenses simulated at the design wavelength (one for a nominal array).
    pub lenses: Vec<LensReport>,
    /// The nominal lens at each wavelength of the dispersion study, increasing (the design wavelength's is
    /// the first lens's when the array is nominal).
    pub dispersion: Vec<LensReport>,
    /// Every lens's normalised y-z intensity map, `(lens, z, y)`, lenses row by row from `(0, 0)`.
    pub yz_maps: Array3<f64>,
    /// Lenses per row and per column of the array.
    pub count: (usize, usize),
    /// The aperture shape.
    pub square: bool,
}

/// The result of `metaii fig2`; serialises to the JSON it prints (`fig2.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// The system's source (`built-in:NAME` or its path).
    pub system: String,
    /// The lens model, described.
    pub lens_model: String,
    /// The pillar set (library model only).
    pub pillars: Option<Pillars>,
    /// Design wavelength.
    pub wavelength_m: f64,
    /// The field point's angle from the lens axis in air (0: on axis, the paper's Fig. 2). Off axis the focal
    /// length, depth of focus and scan are along the chief ray, the focal plane and the energy measures centred
    /// on its point, and a metasurface lens keeps its normal-incidence transmission per cell.
    pub field_angle_rad: f64,
    /// The field point's azimuth from the x axis.
    pub field_azimuth_rad: f64,
    /// First lens: the chief-ray point in its focal plane, from the lens axis (`[0, 0]` on axis).
    pub chief_ray_point_m: [f64; 2],
    /// First lens: where its focal-plane PSF peaks, from the chief-ray point (to the window's sample).
    pub peak_offset_m: [f64; 2],
    /// The design's focal length.
    pub design_focal_length_m: f64,
    /// Mean simulated focal length over the lenses.
    pub focal_length_m: f64,
    /// `focal_length_m - design_focal_length_m`.
    pub focal_shift_m: f64,
    /// First lens: half-maximum width of the x cross-section.
    pub fwhm_x_m: f64,
    /// First lens: FWHM of the Airy fit.
    pub fwhm_airy_m: f64,
    /// The aperture's diffraction-limited FWHM along x (0.886 or 1.029 `lambda f / D`; off axis 0.886 or 1.029
    /// over the spatial frequencies the aperture spans along x seen from the chief-ray point,
    /// `metalens_sim::analysis::lens::aperture_span_x`).
    pub fwhm_theory_m: f64,
    /// Mean depth of focus over the lenses.
    pub dof_m: f64,
    /// First lens: the Airy fit.
    pub airy_fit: AiryFitSummary,
    /// First lens: MTF along x.
    pub mtf: Mtf,
    /// First lens: focusing efficiency, "3 FWHM circle" (the power within a circle of radius 3 FWHM, over the
    /// incident power).
    pub efficiency: Option<f64>,
    /// First lens: focusing efficiency, "3 FWHM iris" (the power through an iris of diameter 3 FWHM, over the
    /// incident power): the definition most metalens papers use.
    pub efficiency_iris: Option<f64>,
    /// The two efficiencies' names and definitions.
    pub efficiency_definitions: BTreeMap<String, String>,
    /// First lens: Strehl ratio.
    pub strehl: f64,
    /// First lens: encircled energy.
    pub encircled_energy: EncircledEnergy,
    /// Lenses in the array.
    pub lens_count: usize,
    /// Lenses simulated (1 for a nominal array).
    pub lenses_simulated: usize,
    /// The fabrication variation.
    pub variation: VariationSummary,
    /// Each simulated lens.
    pub per_lens: Vec<PerLens>,
    /// The nominal lens at each wavelength.
    pub dispersion: Vec<LensSummary>,
    /// First lens: its sampling.
    pub sampling: SamplingSummary,
    /// First lens: the on-axis reference check.
    pub reference_check: ReferenceCheck,
    /// The paper's values.
    pub paper: PaperValues,
    /// Conditions that make a result doubtful (sorted, distinct).
    pub warnings: Vec<String>,
    /// Seconds of the whole command (computing and, after [`Report::write`], writing).
    pub seconds: f64,
    /// Seconds per stage.
    pub stages_s: BTreeMap<String, f64>,
    /// First lens: seconds per stage of its characterisation.
    pub first_lens_stages_s: BTreeMap<String, f64>,
    /// Dispersion lenses: seconds per stage, by wavelength (`460nm`).
    pub dispersion_stages_s: BTreeMap<String, BTreeMap<String, f64>>,
    /// Files written by [`Report::write`] (empty before).
    pub files: Vec<PathBuf>,
    /// The arrays behind the figures.
    #[serde(skip)]
    pub arrays: Arrays,
}

/// The `levels` pillar set for [`LensKind::Library`]: from `req.library`, or the system's cell (its lattice and
/// `[metasurface]`: by default the paper's 500 nm of n = 1.9 on n = 1.46; square pillars from 0 to the lattice
/// minus 30 nm, 64 widths, 197 orders, Li's rule) solved at every wavelength of the run, each index taken at
/// that wavelength.
pub(crate) fn pillar_set(req: &Request, sys: &System, wavelengths: &[f64], ctx: &Context) -> Result<(PillarSet, Pillars)> {
    let (curves, from, spec) = library_curves(req, sys, wavelengths, ctx)?;
    let (set, mut info) = set_of(&curves, from, sys, req.levels, wavelengths)?;
    if req.field_angle != 0.0 {
        info.oblique = Some(oblique_check(&set, spec.as_ref(), req, ctx)?);
    }
    Ok((set, info))
}

/// The library behind [`pillar_set`]: its curves (width against transmission, per wavelength) and where they
/// came from.
/// The curves of `req`'s pillar library, where they came from, and the RCWA spec that solved them (`None` for a
/// library from a file or from memory).
pub(crate) fn library_curves(
    req: &Request,
    sys: &System,
    wavelengths: &[f64],
    ctx: &Context,
) -> Result<(Vec<metalens_sim::library::Curve>, String, Option<metalens_sim::library::LibrarySpec>)> {
    use metalens_sim::library::{LibrarySpec, import_csv, sweep_with};
    let overrides = req.n_pillar.is_some() || req.n_substrate.is_some();
    let (curves, from, spec) = match (&req.library_curves, &req.library) {
        (Some(_), _) | (None, Some(_)) if overrides => {
            return Err(bad_input(
                "--n-pillar/--n-substrate: expected no --library (the indices are those of the RCWA library, not of a library file)",
            ));
        }
        (Some(c), _) => (c.0.clone(), c.1.clone(), None),
        (None, Some(path)) => {
            let text = optics_core::io::read_text_bounded(path, optics_core::io::MAX_TEXT_FILE)
                .map_err(|e| bad_input(format!("--library {}: {e}", path.display())))?;
            (import_csv(&text, &format!("--library {}", path.display())).map_err(bad_input)?, path.display().to_string(), None)
        }
        (None, None) => {
            let index = |given: &Option<crate::material::IndexSpec>, flag: &str, own: &metalens_sim::library::Index, key: &str| match given
            {
                Some(spec) => spec.resolve(flag, wavelengths),
                None => crate::material::check_range(own, key, wavelengths).map(|_| own.clone()),
            };
            let n_pillar = index(&req.n_pillar, "--n-pillar", &sys.pillar_index, "metasurface.pillar_index")?;
            let n_substrate = index(&req.n_substrate, "--n-substrate", &sys.substrate_index, "metasurface.substrate_index")?;
            let widest = sys.lattice - 30e-9;
            if widest <= 0.0 {
                return Err(bad_input(format!(
                    "lens_array.lattice: expected more than the 30 nm fabrication gap, got {:.4e} m",
                    sys.lattice
                )));
            }
            let from = format!(
                "RCWA: {:.0} nm of {} on {}, {:.0} nm lattice, square pillars, 64 widths, 197 orders, Li's rule",
                sys.pillar_height * 1e9,
                n_pillar.describe(),
                n_substrate.describe(),
                sys.lattice * 1e9
            );
            let spec = LibrarySpec {
                period: sys.lattice,
                height: sys.pillar_height,
                n_pillar,
                n_substrate,
                widths: (0..64).map(|i| widest * i as f64 / 63.0).collect(),
                wavelengths: wavelengths.to_vec(),
                ..LibrarySpec::paper()
            };
            (sweep_with(&spec, &metalens_sim::rcwa::Solver::new(), ctx.parallelism).map_err(bad_input)?, from, Some(spec))
        }
    };
    Ok((curves, from, spec))
}

/// The `levels` pillar set of a library's curves (from `from`), checked to hold every wavelength.
pub(crate) fn set_of(
    curves: &[metalens_sim::library::Curve],
    from: String,
    sys: &System,
    levels: usize,
    wavelengths: &[f64],
) -> Result<(PillarSet, Pillars)> {
    use metalens_sim::library::Eligible;
    let rule = crate::library::rule(sys.pillar_rule);
    let of = |eligible| metalens_sim::library::pillar_set(curves, sys.design_wavelength, levels, eligible, rule);
    let (set, choices) = of(Eligible { min_power: MIN_PILLAR_POWER, min_width: sys.min_feature }).map_err(|e| {
        // Blame the floor only where the library passes without it.
        if sys.min_feature > 0.0 && of(Eligible::power(MIN_PILLAR_POWER)).is_ok() {
            bad_input(format!("metasurface.min_feature: {e}"))
        } else {
            bad_input(e)
        }
    })?;
    for &w in wavelengths {
        set.at(w).map_err(bad_input)?;
    }
    let info = Pillars {
        source: from,
        levels,
        rule: sys.pillar_rule.name().to_string(),
        min_t00_power: MIN_PILLAR_POWER,
        min_width_m: sys.min_feature,
        width_m: set.widths.clone(),
        phase_error_rad: choices.iter().map(|c| c.error).collect(),
        t00_power: choices.iter().map(|c| c.t00_power).collect(),
        oblique: None,
    };
    Ok((set, info))
}

fn settings(req: &Request) -> Result<Settings> {
    let mut s = if req.fine { Settings::fine() } else { Settings::default() };
    if req.z_samples < 3 {
        return Err(bad_input(format!("--z-samples: expected at least 3, got {}", req.z_samples)));
    }
    s.nz = req.z_samples;
    s.z_range = match (req.z_min, req.z_max) {
        (None, None) => None,
        (Some(lo), Some(hi)) => {
            if !(lo > 0.0 && hi > lo) {
                return Err(bad_input(format!("--z-min/--z-max: expected 0 < z-min < z-max, got {lo:e} and {hi:e} m")));
            }
            Some((lo, hi))
        }
        _ => return Err(bad_input("--z-min/--z-max: give both ends of the axial range, or neither")),
    };
    let (theta, phi) = (req.field_angle, req.field_azimuth);
    if !(theta.is_finite() && (0.0..=60f64.to_radians()).contains(&theta)) {
        return Err(bad_input(format!("--field-angle: expected an angle from 0 to 60 deg, got {:.4} deg", theta.to_degrees())));
    }
    if !phi.is_finite() {
        return Err(bad_input(format!("--field-azimuth: expected a finite angle, got {phi}")));
    }
    if theta == 0.0 && phi != 0.0 {
        return Err(bad_input("--field-azimuth: expected a --field-angle too (on axis an azimuth means nothing)"));
    }
    s.field = field_sines(req);
    Ok(s)
}

fn stage_map(st: &[(&str, f64)]) -> BTreeMap<String, f64> {
    st.iter().map(|(k, v)| (k.to_string(), *v)).collect()
}

/// Simulate the array (see the module docs); writes no file.
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let t0 = Instant::now();
    let settings = settings(req)?;
    for (flag, v) in [("--focal-sigma", req.focal_sigma), ("--phase-sigma", req.phase_sigma)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(bad_input(format!("{flag}: expected a finite spread >= 0, got {v}")));
        }
    }
    if (req.n_pillar.is_some() || req.n_substrate.is_some()) && req.lens != LensKind::Library {
        return Err(bad_input("--n-pillar/--n-substrate: expected --lens library (the other lens models have no pillars)"));
    }
    let variation = Variation { focal_sigma: req.focal_sigma, phase_sigma: req.phase_sigma, seed: req.seed };
    let mut wavelengths = Vec::new();
    for &l in &req.wavelengths {
        if !(300e-9..=2e-6).contains(&l) {
            return Err(bad_input(format!("--wavelengths: expected optical wavelengths (300 nm to 2 um), got {l:e} m")));
        }
        wavelengths.push(l);
    }
    let (sys, source) = load_system(req.system.as_deref(), "paper-real")?;
    // Every lens's y-z map is kept: lenses x z samples x (at least 64) y samples of f64, before any lens runs.
    let lenses = sys.lens_count[0] as u64 * sys.lens_count[1] as u64;
    crate::memory::check(
        &format!("fig2 (the y-z maps of {lenses} lenses at {} z samples)", req.z_samples),
        lenses.saturating_mul(req.z_samples as u64).saturating_mul(64 * 8),
        ctx.max_memory,
    )?;
    let lambda = sys.design_wavelength;
    if !wavelengths.iter().any(|w| (w / lambda - 1.0).abs() < 1e-9) {
        wavelengths.push(lambda);
    }
    wavelengths.sort_by(f64::total_cmp);
    let mut pillars = None;
    let model = match req.lens {
        LensKind::Ideal => PhaseModel::Ideal,
        LensKind::Quantized => PhaseModel::Quantized { levels: req.levels },
        LensKind::Library => {
            let (set, info) = pillar_set(req, &sys, &wavelengths, ctx)?;
            pillars = Some(info);
            PhaseModel::Pillars(std::sync::Arc::new(set))
        }
    };
    let array = ArrayDesign { lens: lens_of(&sys, model), pitch: sys.lens_pitch, count: (sys.lens_count[0], sys.lens_count[1]) };
    array.validate().map_err(bad_input)?;
    let lenses = array.lenses(&variation).map_err(bad_input)?;
    let plans = Plans::new(ctx.parallelism);
    let mut stages: BTreeMap<String, f64> = BTreeMap::new();

    // The lenses: identical ones are simulated once.
    let distinct = if variation.is_some() { lenses.len() } else { 1 };
    let lens_stage = || -> Result<(Vec<LensReport>, f64)> {
        let t = Instant::now();
        ctx.progress.begin("fig2 lenses", distinct as u64);
        let mut reports = Vec::with_capacity(distinct);
        for l in &lenses[..distinct] {
            reports.push(characterise(&l.design, lambda, l.phase_error.as_ref(), &settings, &plans).map_err(bad_input)?);
            ctx.progress.advance(1);
        }
        ctx.progress.end();
        Ok((reports, t.elapsed().as_secs_f64()))
    };

    // Dispersion: the nominal lens at each wavelength (the design wavelength's result is the first lens's
    // when the lenses are nominal). Only the on-axis scan (at half the samples), the focal plane and a reference
    // check at the focus are needed.
    let disp_settings =
        Settings { ny: 3, y_half: settings.window_half, nz: settings.nz.div_ceil(2).max(3), reference_points: 1, ..settings };
    let one_wavelength = |w: f64| -> Result<Option<LensReport>> {
        if (w / lambda - 1.0).abs() < 1e-9 && !variation.is_some() {
            Ok(None)
        } else {
            Ok(Some(characterise(&array.lens, w, None, &disp_settings, &plans).map_err(bad_input)?))
        }
    };
    // The lenses and the wavelengths are independent. With a parallel context they run side by side (each
    // parallel inside as well), which fills both cores through the stretches one of them runs on one thread;
    // their stage times then overlap, and `total` is the wall time.
    let disp_stage = || -> Result<(Vec<Option<LensReport>>, f64)> {
        let t = Instant::now();
        let d: Result<Vec<_>> = match ctx.parallelism {
            Parallelism::Sequential => wavelengths.iter().map(|&w| one_wavelength(w)).collect(),
            Parallelism::Rayon => wavelengths.par_iter().map(|&w| one_wavelength(w)).collect(),
        };
        Ok((d?, t.elapsed().as_secs_f64()))
    };
    let (lens_out, disp_out) = match ctx.parallelism {
        Parallelism::Sequential => (lens_stage(), disp_stage()),
        Parallelism::Rayon => rayon::join(lens_stage, disp_stage),
    };
    let (reports, lens_s) = lens_out?;
    let (dispersion, disp_s) = disp_out?;
    stages.insert("lenses".into(), lens_s);
    stages.insert("dispersion".into(), disp_s);
    let report_of = |i: usize| &reports[if distinct == 1 { 0 } else { i }];
    // The paper reports one lens's focal plane, cross-section and MTF as representative: the first lens.
    let one = &reports[0];
    let disp: Vec<&LensReport> = dispersion.iter().map(|d| d.as_ref().unwrap_or(one)).collect();

    let (nz, ny) = one.yz.dim();
    let mut cube = Array3::<f64>::zeros((lenses.len(), nz, ny));
    for i in 0..lenses.len() {
        cube.index_axis_mut(ndarray::Axis(0), i).assign(&report_of(i).yz);
    }
    let n_l = lenses.len() as f64;
    let mean = |f: &dyn Fn(&LensReport) -> f64| (0..lenses.len()).map(|i| f(report_of(i))).sum::<f64>() / n_l;
    let focal_length = mean(&|r| r.focal_length);
    let dof = mean(&|r| r.dof);
    let per_lens = lenses
        .iter()
        .take(distinct)
        .zip(&reports)
        .map(|(l, r)| PerLens { lens: LensSummary::of(r), index: [l.index.0, l.index.1], centre_m: [l.centre.0, l.centre.1] })
        .collect();
    let mut warnings: Vec<String> = reports.iter().chain(dispersion.iter().flatten()).flat_map(|r| r.sampling.warnings.clone()).collect();
    if let Some(o) = pillars.as_ref().and_then(|p| p.oblique.as_ref()) {
        let (p, a) = (o.max_phase_change_rad.unwrap_or(0.0), o.max_amplitude_change.unwrap_or(0.0));
        if p > OBLIQUE_PHASE_WARNING || a > OBLIQUE_AMPLITUDE_WARNING {
            warnings.push(format!(
                "at {:.2} deg the pillars' transmissions change by up to {p:.3} rad in phase (about their mean) and {:.0} % in amplitude from the normal-incidence ones this lens is simulated with: the local periodic approximation is doubtful here",
                req.field_angle.to_degrees(),
                a * 100.0
            ));
        }
    }
    warnings.sort();
    warnings.dedup();
    let square = array.lens.shape == ApertureShape::Square;
    let fwhm_factor = if square { 0.886 } else { 1.029 };
    let seconds = t0.elapsed().as_secs_f64();
    stages.insert("total".into(), seconds);
    Ok(Report {
        system: source,
        lens_model: array.lens.model.describe(),
        pillars,
        wavelength_m: lambda,
        field_angle_rad: req.field_angle,
        field_azimuth_rad: req.field_azimuth,
        chief_ray_point_m: [one.chief_ray_point.0, one.chief_ray_point.1],
        peak_offset_m: [one.peak_offset.0, one.peak_offset.1],
        design_focal_length_m: array.lens.focal_length,
        focal_length_m: focal_length,
        focal_shift_m: focal_length - array.lens.focal_length,
        fwhm_x_m: one.fwhm_x,
        fwhm_airy_m: one.airy.fwhm,
        // The diffraction-limited FWHM of a square (sinc^2) or circular (Airy) aperture of width D.
        fwhm_theory_m: if one.field == (0.0, 0.0) {
            fwhm_factor * lambda * one.focal_length / array.lens.width
        } else {
            fwhm_factor / metalens_sim::analysis::lens::aperture_span_x(array.lens.width, lambda, one.focal_length, one.field)
        },
        dof_m: dof,
        airy_fit: AiryFitSummary {
            amplitude: one.airy.amplitude,
            centre_m: one.airy.centre,
            rms_residual: one.airy.rms_residual,
            points: one.airy.points,
        },
        mtf: Mtf {
            freq_per_m: one.mtf_freq.clone(),
            mtf_x: one.mtf_x.clone(),
            limit_square: one.limit_square.clone(),
            limit_diagonal: one.limit_diagonal.clone(),
        },
        efficiency: one.efficiency,
        efficiency_iris: one.efficiency_iris,
        efficiency_definitions: efficiency_definitions(),
        strehl: one.strehl,
        encircled_energy: EncircledEnergy { radius_m: one.ee_radius.clone(), fraction: one.encircled_energy.clone() },
        lens_count: lenses.len(),
        lenses_simulated: distinct,
        variation: VariationSummary { focal_sigma: variation.focal_sigma, phase_sigma_rad: variation.phase_sigma, seed: variation.seed },
        per_lens,
        dispersion: disp.iter().map(|r| LensSummary::of(r)).collect(),
        sampling: SamplingSummary {
            pitch_m: one.sampling.pitch,
            n: one.sampling.n,
            lattice: one.sampling.lattice,
            dropped_power: one.sampling.dropped_power,
            explanation: one.sampling.explanation.clone(),
            z_samples: one.zs.len(),
            y_samples: one.ys.len(),
            window_samples: one.window.len(),
            fine: req.fine,
        },
        reference_check: ReferenceCheck {
            method: if req.field_angle == 0.0 {
                "direct Rayleigh-Sommerfeld sum on axis"
            } else {
                "direct Rayleigh-Sommerfeld sum along the chief ray"
            }
            .into(),
            points: one.reference.iter().map(|&(z_m, fast, reference)| ReferencePoint { z_m, fast, reference }).collect(),
            max_rel_error: one.reference_error,
            max_error_of_peak: one.reference_error_peak,
        },
        paper: PaperValues { focal_length_m: PAPER_F, fwhm_airy_m: PAPER_FWHM, dof_m: PAPER_DOF },
        warnings,
        seconds,
        stages_s: stages,
        first_lens_stages_s: stage_map(&one.stages),
        dispersion_stages_s: dispersion.iter().flatten().map(|r| (format!("{:.0}nm", r.wavelength * 1e9), stage_map(&r.stages))).collect(),
        files: Vec::new(),
        arrays: Arrays { dispersion: disp.into_iter().cloned().collect(), lenses: reports, yz_maps: cube, count: array.count, square },
    })
}

impl Report {
    /// Write the figures (Fig. 2e-h and the dispersion chart, PNG and SVG), the data (CSV, NPY) and
    /// `fig2.json` into `dir`; the paths are added to `files` (`fig2.json` last) and returned.
    pub fn write(&mut self, dir: &Path) -> Result<Vec<PathBuf>> {
        let a = &self.arrays;
        let one = a.lenses.first().ok_or_else(|| crate::error::failed("fig2: the report holds no simulated lens"))?;
        let lambda = self.wavelength_m;
        let t = Instant::now();
        let mut files: Vec<PathBuf> = Vec::new();
        let um = 1e6;
        let mm = 1e3;
        let (zs, ys) = (&one.zs, &one.ys);
        // Off axis every figure follows the chief ray, and says so.
        let oblique = self.field_angle_rad != 0.0;
        // (Short: the titles are one line of a fixed size.)
        let field = match (oblique, self.field_azimuth_rad) {
            (false, _) => String::new(),
            (true, 0.0) => format!(", field {:.1} deg", self.field_angle_rad.to_degrees()),
            (true, az) => format!(", field {:.1} deg az. {:.0} deg", self.field_angle_rad.to_degrees(), az.to_degrees()),
        };
        let (cx, cy) = (one.chief_ray_point.0, one.chief_ray_point.1);
        let z_ext = (zs[0] * mm, zs[zs.len() - 1] * mm);
        let y_ext = (ys[0] * um, ys[ys.len() - 1] * um);
        let (mx, my) = a.count;
        let distinct = a.lenses.len();
        let report_of = |i: usize| &a.lenses[if distinct == 1 { 0 } else { i }];
        let mut panels = Vec::with_capacity(self.lens_count);
        // Top-left first: the top row of the array (largest b) first.
        for b in (0..my).rev() {
            for aa in 0..mx {
                let i = b * mx + aa;
                panels.push((
                    format!("lens ({aa},{b}): f {:.3} mm", report_of(i).focal_length * mm),
                    a.yz_maps.index_axis(ndarray::Axis(0), i).t().to_owned(),
                ));
            }
        }
        let title = if distinct == 1 {
            format!(
                "Fig. 2e: y-z intensity of all {} lenses (identical design, simulated once), {:.0} nm{field}",
                self.lens_count,
                lambda * 1e9
            )
        } else {
            format!(
                "Fig. 2e: y-z intensity of all {} lenses (seeded fabrication variation), {:.0} nm{field}",
                self.lens_count,
                lambda * 1e9
            )
        };
        let grid = HeatmapGrid {
            title,
            panels,
            columns: mx,
            x_extent: z_ext,
            y_extent: y_ext,
            origin: Origin::Lower,
            x_label: "z (mm)".into(),
            y_label: if oblique { "y - y_chief(z) (um)" } else { "y (um)" }.into(),
            value_label: "normalised intensity".into(),
            colormap: Colormap::Inferno,
            value_range: (0.0, 1.0),
            size: (1600, 1240),
        };
        files.extend(grid.save(&dir.join("fig2e_yz_maps"))?);
        let w = &one.window;
        let (wx_ext, wy_ext) = (((cx + w[0]) * um, (cx + w[w.len() - 1]) * um), ((cy + w[0]) * um, (cy + w[w.len() - 1]) * um));
        let mut fp = Heatmap::new(
            if oblique {
                format!("Fig. 2f: z = {:.4} mm, {:.0} nm{field}", one.focal_length * mm, lambda * 1e9)
            } else {
                format!("Fig. 2f: focal-plane intensity at z = {:.4} mm, {:.0} nm", one.focal_length * mm, lambda * 1e9)
            },
            one.focal_plane.clone(),
            wx_ext,
            wy_ext,
        )
        .labels("x (um)", "y (um)", "normalised intensity");
        fp.value_range = Some((0.0, 1.0));
        files.extend(fp.save(&dir.join("fig2f_focal_plane"))?);
        let samples: Vec<(f64, f64)> = w.iter().zip(&one.x_cut).step_by(2).map(|(x, v)| ((cx + x) * um, *v)).collect();
        let fit: Vec<(f64, f64)> = w.iter().map(|&x| ((cx + x) * um, one.airy.eval(x))).collect();
        let cut = LineChart::new(
            if oblique {
                format!("Fig. 2g: x cut at z = {:.4} mm, FWHM {:.2} um{field}", one.focal_length * mm, one.fwhm_x * um)
            } else {
                format!("Fig. 2g: x cross-section at z = {:.4} mm; FWHM {:.2} um (half maximum)", one.focal_length * mm, one.fwhm_x * um,)
            },
            "x (um)",
            "normalised intensity",
        )
        .with(Series::points("simulated (every 2nd sample)", samples))
        .with(Series::line(format!("Airy fit, FWHM {:.2} um (paper, measured: 6.6 um)", one.airy.fwhm * um), fit));
        files.extend(cut.save(&dir.join("fig2g_x_section"))?);
        let per_mm = |v: f64| v / 1e3;
        let curve = |ys: &[f64]| -> Vec<(f64, f64)> { one.mtf_freq.iter().zip(ys).map(|(f, v)| (per_mm(*f), *v)).collect() };
        let shape = if a.square { "square aperture (triangle)" } else { "circular aperture" };
        let mtf = LineChart::new(
            format!("Fig. 2h: MTF along x at the focal plane, {:.0} nm{field}", lambda * 1e9),
            "spatial frequency (cycles/mm)",
            "MTF",
        )
        .with(Series::line("simulated", curve(&one.mtf_x)))
        .with(Series::dashed(format!("diffraction limit, {shape}"), curve(&one.limit_square)))
        .with(Series::dashed("diffraction limit, circle of the diagonal (paper's convention)", curve(&one.limit_diagonal)))
        .ranges(None, Some((0.0, 1.02)));
        files.extend(mtf.save(&dir.join("fig2h_mtf"))?);
        let line = if oblique { "chief-ray" } else { "on-axis" };
        let mut chart = LineChart::new(
            if oblique {
                format!("Dispersion: chief-ray intensity, each normalised{field}")
            } else {
                "Dispersion: on-axis intensity of the nominal lens (each normalised to its peak)".to_string()
            },
            "z (mm)",
            format!("normalised {line} intensity"),
        );
        for r in &a.dispersion {
            let pts: Vec<(f64, f64)> = r.zs.iter().zip(&r.on_axis).map(|(z, v)| (z * mm, *v)).collect();
            chart = chart.with(Series::line(format!("{:.0} nm: focus {:.3} mm", r.wavelength * 1e9, r.focal_length * mm), pts));
        }
        files.extend(chart.save(&dir.join("fig2_dispersion"))?);
        self.stages_s.insert("figures".into(), t.elapsed().as_secs_f64());

        let t = Instant::now();
        files.push(write_csv(
            &dir.join("fig2_on_axis.csv"),
            "z_m,intensity_normalised",
            one.zs.iter().zip(&one.on_axis).map(|(z, v)| vec![*z, *v]),
        )?);
        files.push(write_csv(
            &dir.join("fig2_x_section.csv"),
            "x_m,intensity_normalised,airy_fit",
            w.iter().zip(&one.x_cut).map(|(x, v)| vec![*x, *v, one.airy.eval(*x)]),
        )?);
        files.push(write_csv(
            &dir.join("fig2_mtf.csv"),
            "freq_per_m,mtf_x,limit_square,limit_diagonal",
            (0..one.mtf_freq.len()).map(|i| vec![one.mtf_freq[i], one.mtf_x[i], one.limit_square[i], one.limit_diagonal[i]]),
        )?);
        files.push(write_csv(
            &dir.join("fig2_dispersion.csv"),
            "wavelength_m,design_focal_length_m,focal_length_m,dof_m,fwhm_x_m,fwhm_airy_m,strehl",
            a.dispersion.iter().map(|r| vec![r.wavelength, r.design_focal_length, r.focal_length, r.dof, r.fwhm_x, r.airy.fwhm, r.strehl]),
        )?);
        let p = dir.join("fig2_yz_maps.npy");
        optics_core::io::write_npy(&p, &a.yz_maps)?;
        files.push(p);
        let p = dir.join("fig2_focal_plane.npy");
        optics_core::io::write_npy(&p, &one.focal_plane)?;
        files.push(p);
        let written = t.elapsed().as_secs_f64();
        self.stages_s.insert("data files".into(), written);
        let writing: f64 = self.stages_s.get("figures").copied().unwrap_or(0.0) + written;
        self.seconds += writing;
        self.stages_s.insert("total".into(), self.seconds);
        let p = dir.join("fig2.json");
        files.push(p.clone());
        self.files = files.clone();
        write_json(&p, self)?;
        Ok(files)
    }

    /// One-screen summary (what `metaii fig2` prints).
    pub fn text(&self) -> String {
        let mut s =
            format!("fig2 ({}, {}): {} lenses, {} simulated\n", self.system, self.lens_model, self.lens_count, self.lenses_simulated);
        s += &format!(
            "  focal length   {:.4} mm (design {:.4} mm, shift {:+.1} um; paper 5.8 mm)\n",
            self.focal_length_m * 1e3,
            self.design_focal_length_m * 1e3,
            self.focal_shift_m * 1e6
        );
        if self.field_angle_rad != 0.0 {
            s += &format!(
                "  field          {:.2} deg at azimuth {:.1} deg: along the chief ray to ({:.4}, {:.4}) mm; PSF peak {:.2}, {:.2} um from it\n",
                self.field_angle_rad.to_degrees(),
                self.field_azimuth_rad.to_degrees(),
                self.chief_ray_point_m[0] * 1e3,
                self.chief_ray_point_m[1] * 1e3,
                self.peak_offset_m[0] * 1e6,
                self.peak_offset_m[1] * 1e6
            );
        }
        s += &format!("  depth of focus {:.1} um (axial FWHM; paper 392 um)\n", self.dof_m * 1e6);
        s += &format!(
            "  FWHM x         {:.3} um half-maximum, {:.3} um Airy fit (theory {:.3} um; paper 6.6 um)\n",
            self.fwhm_x_m * 1e6,
            self.fwhm_airy_m * 1e6,
            self.fwhm_theory_m * 1e6
        );
        s += &format!(
            "  efficiency     {:.3} (3 FWHM iris: diameter 3 FWHM), {:.3} (3 FWHM circle: radius 3 FWHM), Strehl {:.3}\n",
            self.efficiency_iris.unwrap_or(f64::NAN),
            self.efficiency.unwrap_or(f64::NAN),
            self.strehl
        );
        for d in &self.dispersion {
            s += &format!(
                "  {:.0} nm: focus {:.4} mm, DOF {:.1} um, FWHM {:.3} um\n",
                d.wavelength_m * 1e9,
                d.focal_length_m * 1e3,
                d.dof_m * 1e6,
                d.fwhm_x_m * 1e6
            );
        }
        s += &format!(
            "  reference check: {} intensity within {:.2e} (relative), {:.2e} of the peak, of the Rayleigh-Sommerfeld sum\n",
            if self.field_angle_rad != 0.0 { "chief-ray" } else { "on-axis" },
            self.reference_check.max_rel_error,
            self.reference_check.max_error_of_peak
        );
        for w in &self.warnings {
            s += &format!("  warning: {w}\n");
        }
        s += &format!("  {:.2} s\n", self.seconds);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Small settings: a short scan around the focus (the paper's lens, f = 5.8 mm at 547 nm).
    fn small() -> Request {
        Request { wavelengths: vec![547e-9], z_min: Some(5.5e-3), z_max: Some(6.1e-3), z_samples: 61, ..Request::default() }
    }

    #[test]
    fn the_paper_lens_focuses_near_its_design_focal_length_with_the_diffraction_limited_spot() {
        let r = run(&small(), &Context::new()).unwrap();
        assert_eq!(r.lenses_simulated, 1);
        assert_eq!(r.per_lens.len(), 1);
        assert_eq!(r.dispersion.len(), 1, "the design wavelength only");
        // The focal shift of a lens of Fresnel number ~17: in front of the design focus, by < 0.5 %.
        assert!(r.focal_length_m < PAPER_F && r.focal_length_m > 0.995 * PAPER_F, "{}", r.focal_length_m);
        // The square aperture's FWHM 0.886 lambda f / D = 6.1 um (the paper measured 6.6 um).
        assert!((r.fwhm_x_m / r.fwhm_theory_m - 1.0).abs() < 0.02, "{} vs {}", r.fwhm_x_m, r.fwhm_theory_m);
        assert!(r.strehl > 0.95 && r.strehl <= 1.01, "{}", r.strehl);
        assert_eq!(r.arrays.yz_maps.dim().0, r.lens_count);
        assert!(r.files.is_empty(), "run writes nothing");
    }

    /// `[metasurface] pillar_rule` chooses the set's rule and `min_feature` its floor: each set is
    /// `metalens_sim`'s choice from the same curves, the report names the rule and the floor, on this library the
    /// two rules differ, and the floor moves the narrow levels to wider pillars.
    #[test]
    fn the_system_chooses_the_pillar_rule() {
        use metalens_sim::library::{Eligible, Rule, choose};
        let lib = crate::library::Request { widths: 33, harmonics: 25, wavelengths: vec![547e-9], ..Default::default() };
        let curves = crate::library::run(&lib, &Context::new()).unwrap().library;
        let (paper, _) = load_system(None, "paper-real").unwrap();
        let in_phase = System { pillar_rule: ii_render::system::PillarRule::InPhase, ..paper.clone() };
        let floored = System { min_feature: 200e-9, ..paper.clone() };
        let mut sets = Vec::new();
        for (sys, rule, name) in [
            (&paper, Rule::NearestPhase, "nearest-phase"),
            (&in_phase, Rule::InPhase, "in-phase"),
            (&floored, Rule::NearestPhase, "nearest-phase"),
        ] {
            let (set, info) = set_of(&curves, "test".into(), sys, 8, &[547e-9]).unwrap();
            let eligible = Eligible { min_power: MIN_PILLAR_POWER, min_width: sys.min_feature };
            let want: Vec<f64> = choose(&curves[0], 8, eligible, rule).iter().map(|c| c.width).collect();
            assert_eq!((&set.widths, info.rule.as_str(), info.min_width_m), (&want, name, sys.min_feature));
            sets.push(set.widths);
        }
        assert_ne!(sets[0], sets[1]);
        assert!(sets[0].iter().any(|&w| w > 0.0 && w < 200e-9) && sets[2].iter().all(|&w| w == 0.0 || w >= 200e-9), "{sets:?}");
        let e = set_of(&curves, "test".into(), &System { min_feature: 400e-9, ..paper }, 8, &[547e-9]).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("metasurface.min_feature: pillar library: expected two or more widths"), "{e}");
    }

    /// The library's materials come from the system's `[metasurface]`, or from `--n-pillar`/`--n-substrate`
    /// over it: the two routes give the same pillar set. Out-of-range wavelengths, overrides without the RCWA
    /// library, and unknown materials are refused by name before any solve.
    #[test]
    fn the_library_takes_its_materials_from_the_system_or_the_flags() {
        let ctx = Context::new();
        let dir = tempfile::tempdir().unwrap();
        let text = std::fs::read_to_string(crate::input::test_data::data_path("systems/paper-real.toml")).unwrap();
        let path = dir.path().join("resin.toml");
        std::fs::write(&path, format!("{text}\n[metasurface]\npillar_index = \"imprint-resin\"\nsubstrate_index = \"fused-silica\"\n"))
            .unwrap();
        let (sys, _) = load_system(Some(path.to_str().unwrap()), "paper-real").unwrap();
        let (paper, _) = load_system(None, "paper-real").unwrap();
        let lib = Request { lens: LensKind::Library, ..small() };
        let flags =
            Request { n_pillar: Some("imprint-resin".parse().unwrap()), n_substrate: Some("fused-silica".parse().unwrap()), ..lib.clone() };
        let (from_system, info) = pillar_set(&lib, &sys, &[460e-9, 547e-9], &ctx).unwrap();
        let (from_flags, _) = pillar_set(&flags, &paper, &[460e-9, 547e-9], &ctx).unwrap();
        assert_eq!(from_system, from_flags);
        assert!(info.source.contains("imprint-resin on fused-silica"), "{}", info.source);
        let system = Request { system: Some(path.to_str().unwrap().into()), ..lib.clone() };
        for (req, want) in [
            (
                Request { wavelengths: vec![1.2e-6], ..system },
                "metasurface.pillar_index: imprint-resin: expected a wavelength within its data, 0.38 to 1 um, got 1200.0 nm",
            ),
            (Request { lens: LensKind::Ideal, ..flags.clone() }, "--n-pillar/--n-substrate: expected --lens library"),
            (Request { library: Some("lib.csv".into()), ..flags.clone() }, "expected no --library"),
            (Request { n_pillar: Some("unobtainium".parse().unwrap()), ..flags }, "--n-pillar: unobtainium: expected an index"),
        ] {
            let e = run(&req, &ctx).unwrap_err();
            assert!(e.is_input() && e.to_string().contains(want), "`{e}` lacks `{want}`");
        }
    }

    /// A parallel context runs the lens and the wavelengths side by side; a sequential one runs them in turn.
    /// Both give the same report.
    #[test]
    fn the_lens_and_the_wavelengths_give_the_same_report_side_by_side_or_in_turn() {
        let req = Request { wavelengths: vec![460e-9, 547e-9, 630e-9], z_min: None, z_max: None, z_samples: 41, ..small() };
        let (par, seq) = (run(&req, &Context::new()).unwrap(), run(&req, &Context::sequential()).unwrap());
        assert_eq!(par.dispersion.len(), 3);
        assert_eq!(par.arrays.yz_maps, seq.arrays.yz_maps);
        // The whole JSON report (shortest round-trip floats), but for its timings.
        let json = |r: &Report| {
            let mut v = serde_json::to_value(r).unwrap();
            for key in ["seconds", "stages_s", "first_lens_stages_s", "dispersion_stages_s"] {
                v.as_object_mut().unwrap().remove(key).unwrap_or_else(|| panic!("the report has `{key}`"));
            }
            v
        };
        assert_eq!(json(&par), json(&seq));
    }

    #[test]
    fn the_dispersion_follows_f_lambda_d_over_lambda() {
        let req = Request { wavelengths: vec![460e-9, 547e-9], z_min: None, z_max: None, z_samples: 41, ..small() };
        let r = run(&req, &Context::new()).unwrap();
        let blue = &r.dispersion[0];
        assert!((blue.wavelength_m - 460e-9).abs() < 1e-15);
        assert!((blue.design_focal_length_m - 5.8e-3 * 547.0 / 460.0).abs() < 1e-9, "{}", blue.design_focal_length_m);
        assert!((blue.focal_length_m / blue.design_focal_length_m - 1.0).abs() < 0.01, "{}", blue.focal_length_m);
    }

    #[test]
    fn bad_requests_are_refused_as_input_with_their_messages() {
        let ctx = Context::sequential();
        let e = run(&Request { z_samples: 2, ..Request::default() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string() == "--z-samples: expected at least 3, got 2", "{e}");
        let e = run(&Request { z_min: Some(5e-3), ..Request::default() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--z-min/--z-max: give both ends"), "{e}");
        let e = run(&Request { wavelengths: vec![10e-6], ..Request::default() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--wavelengths: expected optical wavelengths"), "{e}");
        let e = run(&Request { focal_sigma: -1.0, ..Request::default() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--focal-sigma:"), "{e}");
        for angle in [61f64.to_radians(), -0.1, f64::NAN] {
            let e = run(&Request { field_angle: angle, ..Request::default() }, &ctx).unwrap_err();
            assert!(e.is_input() && e.to_string().starts_with("--field-angle: expected an angle from 0 to 60 deg"), "{e}");
        }
        let e = run(&Request { field_angle: 0.1, field_azimuth: f64::INFINITY, ..Request::default() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--field-azimuth:"), "{e}");
        let e = run(&Request { field_azimuth: 0.5, ..Request::default() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--field-azimuth: expected a --field-angle too"), "{e}");
    }

    /// Pillars off axis: each level is solved at the field angle and compared; a small angle changes them
    /// little and raises no warning, 20 deg changes an amplitude by more than the warning's 20 % and says so;
    /// a library with no cell to solve says it was not checked.
    #[test]
    fn pillars_off_axis_are_checked_against_their_normal_incidence() {
        let ctx = Context::default();
        let lib = |deg: f64| Request {
            lens: LensKind::Library,
            field_angle: deg.to_radians(),
            z_min: None,
            z_max: None,
            z_samples: 101,
            ..small()
        };
        let warned = |r: &Report| r.warnings.iter().any(|w| w.contains("local periodic approximation is doubtful"));
        let small_angle = run(&lib(3.0), &ctx).unwrap();
        let o = small_angle.pillars.as_ref().unwrap().oblique.as_ref().unwrap();
        assert_eq!(o.wavelengths.len(), 1);
        assert_eq!(o.wavelengths[0].phase_change_rad.len(), 8);
        assert!(o.max_phase_change_rad.unwrap() < 0.05 && o.max_amplitude_change.unwrap() < 0.05, "{o:?}");
        assert!(!warned(&small_angle), "{:?}", small_angle.warnings);
        let wide = run(&lib(20.0), &ctx).unwrap();
        let o = wide.pillars.as_ref().unwrap().oblique.as_ref().unwrap();
        assert!(o.max_amplitude_change.unwrap() > OBLIQUE_AMPLITUDE_WARNING && warned(&wide), "{o:?}");
        // On axis nothing is solved; from memory nothing can be.
        assert!(run(&Request { lens: LensKind::Library, ..small() }, &ctx).unwrap().pillars.unwrap().oblique.is_none());
        let curves = std::sync::Arc::new((small_angle_curves(&ctx), "memory".to_string()));
        let from_memory = run(&Request { library_curves: Some(curves), ..lib(3.0) }, &ctx).unwrap();
        let o = from_memory.pillars.unwrap().oblique.unwrap();
        assert!(o.method.starts_with("not checked") && o.max_phase_change_rad.is_none());
    }

    fn small_angle_curves(ctx: &Context) -> Vec<metalens_sim::library::Curve> {
        let (sys, _) = load_system(None, "paper-real").unwrap();
        library_curves(&Request { lens: LensKind::Library, ..small() }, &sys, &[547e-9], ctx).unwrap().0
    }

    /// A field point: the report's chief-ray point lies on the chief ray at the focus, the azimuth turns it
    /// (x and y swap at 90 deg, with the same measures: the square lens is symmetric under that turn, so the
    /// FWHM along x becomes the sagittal one), and its figures say where they are.
    #[test]
    fn a_field_point_is_reported_along_its_chief_ray() {
        let ctx = Context::sequential();
        let theta = 8f64.to_radians();
        let along = run(&Request { field_angle: theta, z_min: Some(5.3e-3), ..small() }, &ctx).unwrap();
        let across =
            run(&Request { field_angle: theta, field_azimuth: std::f64::consts::FRAC_PI_2, z_min: Some(5.3e-3), ..small() }, &ctx).unwrap();
        let t = theta.tan() * along.focal_length_m;
        assert!((along.chief_ray_point_m[0] - t).abs() < 1e-12 && along.chief_ray_point_m[1] == 0.0, "{:?}", along.chief_ray_point_m);
        assert!(
            (across.chief_ray_point_m[1] - t).abs() < 1e-9 && across.chief_ray_point_m[0].abs() < 1e-15,
            "{:?}",
            across.chief_ray_point_m
        );
        assert!((along.focal_length_m - across.focal_length_m).abs() < 1e-7 && (along.strehl / across.strehl - 1.0).abs() < 1e-6);
        // The theory follows the aperture's span along x: tangential (cos^3) wider than sagittal (cos).
        let ratio = along.fwhm_theory_m / across.fwhm_theory_m;
        assert!((ratio * theta.cos().powi(2) - 1.0).abs() < 1e-2, "{ratio}");
        assert!(along.reference_check.method.contains("chief ray") && along.text().contains("field          8.00 deg"));
    }

    #[test]
    fn the_report_round_trips_through_json_and_is_the_same_on_one_thread() {
        let a = run(&small(), &Context::new()).unwrap();
        let b = run(&small(), &Context::sequential()).unwrap();
        let strip = |r: &Report| {
            let mut v = serde_json::to_value(r).unwrap();
            for k in ["seconds", "stages_s", "first_lens_stages_s", "dispersion_stages_s"] {
                v.as_object_mut().unwrap().remove(k);
            }
            v
        };
        assert_eq!(strip(&a), strip(&b));
        assert_eq!(a.arrays.yz_maps, b.arrays.yz_maps);
        let back: Report = serde_json::from_str(&serde_json::to_string(&a).unwrap()).unwrap();
        assert_eq!(serde_json::to_value(&back).unwrap(), serde_json::to_value(&a).unwrap());
    }

    #[test]
    fn write_puts_the_figures_data_and_json_in_the_folder() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = run(&Request { z_samples: 21, ..small() }, &Context::new()).unwrap();
        let files = r.write(dir.path()).unwrap();
        assert_eq!(files.last().unwrap(), &dir.path().join("fig2.json"));
        assert!(files.iter().all(|f| f.starts_with(dir.path()) && f.exists()), "{files:?}");
        assert_eq!(r.files, files);
        assert!(r.text().contains("focal length"));
    }
}
