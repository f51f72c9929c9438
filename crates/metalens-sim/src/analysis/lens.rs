//! One metalens characterised end to end, as the paper's Fig. 2 does for its lenses: the on-axis intensity
//! and the focal length at its peak, the depth of focus, the y-z intensity map, the focal-plane PSF, the
//! x cross-section with its half-maximum width and Airy fit, the MTF along x with both diffraction limits,
//! focusing efficiency, Strehl ratio and encircled energy.
//!
//! Sampling is chosen by the propagation planner from what the answer needs: the lens's own bandwidth for a
//! smooth (ideal, design-wavelength) phase; the metasurface lattice when the lattice matters (a quantised
//! phase, or the wrapped phase away from its design wavelength), with the angular spectrum then cropped to
//! the directions that can reach the output region. Everything is evaluated from one angular spectrum.

use super::{AiryFit, fit_airy, fwhm, mtf_circle, mtf_square, mtf_x_from_spectrum, parabolic_peak};
use crate::Error;
use crate::design::{ApertureShape, CellPhaseError, LensDesign, PhaseModel};
use crate::propagation::planner::{self, Method, Request};
use crate::propagation::{AngularSpectrumPlane, Plans, chief_slopes};
use ndarray::Array2;
use num_complex::Complex64;
use std::time::Instant;

/// What to compute and how finely (the defaults are the paper's Fig. 2 views).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// Axial range `(z_min, z_max)` of the on-axis scan and the y-z map, metres; `None`: the first-order
    /// focus `f lambda_d / lambda` plus and minus twice the paraxial depth-of-focus estimate.
    pub z_range: Option<(f64, f64)>,
    /// Samples along z (>= 3).
    pub nz: usize,
    /// Half height of the y-z map, metres.
    pub y_half: f64,
    /// Samples along y in the y-z map (odd, so y = 0 is one of them).
    pub ny: usize,
    /// Half width of the focal-plane window, metres (at least 3 FWHM for the focusing efficiency).
    pub window_half: f64,
    /// Samples per side of the focal-plane window (odd).
    pub window_n: usize,
    /// Axial step of the refinement around the coarse peak, metres (the issue asks for 1 um).
    pub refine_step: f64,
    /// Factor (>= 1) on the window the planner asks for: more room for the edge-diffracted light before the
    /// periodic copies of the lens reach the output.
    pub window_factor: f64,
    /// Input pitch forced by the caller (metres); `None` lets the planner choose (the lattice when it matters).
    pub pitch: Option<f64>,
    /// Factor (>= 1) on the planner's sampling density when it chooses the pitch (2 halves the pitch).
    pub oversampling: f64,
    /// Check the on-axis intensity against the direct Rayleigh-Sommerfeld sum at this many distances spread
    /// over the scan (0: no check). Cheap (one sum per point) and reported, so every run says how far its
    /// fast answer is from the reference.
    pub reference_points: usize,
    /// Off its design wavelength, expand the ideal lens in diffraction orders sampled at the pitch they need
    /// ([`LensDesign::field_orders`]) instead of sampling its wrapped phase at the lattice (`false`: the
    /// lattice, the reference the expansion is tested against).
    pub orders: bool,
    /// The field point: direction sines `(sx, sy)` in air of the incident plane wave, which is the chief ray
    /// through the lens centre (`(0, 0)`: on axis). Off axis the lens is lit by `exp(i k (sx x + sy y))`, and
    /// every output follows the chief ray `(tx z, ty z)` with `t = s / sqrt(1 - |s|^2)`: the scan and the y-z map
    /// along it, the focal plane and the energy measures centred on its point. A metasurface lens keeps its
    /// normal-incidence transmission per cell (the local periodic approximation, named in the report).
    pub field: (f64, f64),
}

impl Settings {
    /// The accurate preset: half the planner's pitch and four times its window. The planner's choice resolves
    /// the lens's phase, but a hard aperture edge has unbounded bandwidth: its tail folds back at a coarse
    /// pitch and its transfer function aliases in a small window, which costs about 1e-2 of the on-axis
    /// intensity far from the focus (docs/fig2.md); this preset brings that to about 2e-3 for ~10x the time.
    pub fn fine() -> Self {
        Settings { window_factor: 4.0, oversampling: 2.0, ..Settings::default() }
    }
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            z_range: None,
            nz: 401,
            y_half: 30e-6,
            ny: 121,
            window_half: 24e-6,
            window_n: 193,
            refine_step: 1e-6,
            window_factor: 1.0,
            pitch: None,
            oversampling: 1.0,
            reference_points: 3,
            orders: true,
            field: (0.0, 0.0),
        }
    }
}

/// How the lens was sampled.
#[derive(Clone, Debug, PartialEq)]
pub struct Sampling {
    /// Input pitch, metres.
    pub pitch: f64,
    /// Samples per side of the computation grid (aperture plus padding).
    pub n: usize,
    /// True when sampled at the metasurface lattice.
    pub lattice: bool,
    /// The diffraction orders `-m..=m` the ideal lens was expanded in off its design wavelength (`None`:
    /// sampled as it is).
    pub orders: Option<usize>,
    /// Fraction of the transmitted power in plane waves that cannot reach the output region (dropped).
    pub dropped_power: f64,
    /// The planner's and this module's reasons, one line each.
    pub explanation: Vec<String>,
    /// Conditions that make the result doubtful.
    pub warnings: Vec<String>,
}

/// The characterisation of one lens at one wavelength. Lengths in metres, frequencies in cycles per metre.
#[derive(Clone, Debug)]
pub struct LensReport {
    /// Wavelength, metres.
    pub wavelength: f64,
    /// First-order focal length of the design at this wavelength, `f lambda_d / lambda`.
    pub design_focal_length: f64,
    /// Distance of the on-axis intensity peak (refined to `refine_step`, then by a parabola).
    pub focal_length: f64,
    /// Axial full width at half maximum of the on-axis intensity.
    pub dof: f64,
    /// Sampling used.
    pub sampling: Sampling,
    /// Axial samples of the scan.
    pub zs: Vec<f64>,
    /// On-axis intensity at `zs`, normalised to its peak.
    pub on_axis: Vec<f64>,
    /// y samples of the y-z map.
    pub ys: Vec<f64>,
    /// y-z intensity map at x = 0, row i at `zs[i]`, column j at `ys[j]`, normalised to its maximum.
    pub yz: Array2<f64>,
    /// Focal-plane window coordinates (both axes).
    pub window: Vec<f64>,
    /// Focal-plane intensity, row i at y = `window[i]`, column j at x = `window[j]`, normalised to its peak.
    pub focal_plane: Array2<f64>,
    /// The x cross-section through the peak (row y = 0 of `focal_plane` on axis, the peak's row off axis).
    pub x_cut: Vec<f64>,
    /// Half-maximum width of the x cross-section.
    pub fwhm_x: f64,
    /// Airy fit of the x cross-section (over +-2 FWHM).
    pub airy: AiryFit,
    /// MTF frequencies (multiples of the spectrum's spacing, up to the diagonal limit's cut-off).
    pub mtf_freq: Vec<f64>,
    /// MTF along x at the focal plane.
    pub mtf_x: Vec<f64>,
    /// Diffraction limit of the modelled aperture along x (square: triangle to `D / (lambda f)`; circle: its
    /// circular MTF).
    pub limit_square: Vec<f64>,
    /// The paper's convention: a circular pupil whose diameter is the square's diagonal.
    pub limit_diagonal: Vec<f64>,
    /// Fraction of the incident power (unit irradiance on the aperture) within a focal-plane circle of radius
    /// 3 FWHM (`None` if the window is smaller): this toolkit's first definition, "3 FWHM circle".
    pub efficiency: Option<f64>,
    /// Fraction of the incident power through a focal-plane iris of diameter 3 FWHM (radius 1.5 FWHM): the
    /// definition most metalens papers use (Khorasaninejad et al., Science 352, 1190 (2016), and after).
    pub efficiency_iris: Option<f64>,
    /// Peak intensity over the aberration-free Fraunhofer peak of the same aperture, `(area / (lambda z))^2` on
    /// axis and `(area cos^2(theta) / (lambda z))^2` at field angle theta (the aperture seen from the chief-ray
    /// point, `z / cos(theta)` away, with the obliquity factor `cos(theta)`).
    pub strehl: f64,
    /// The field point, direction sines in air ([`Settings::field`]).
    pub field: (f64, f64),
    /// The chief-ray point in the focal plane `(tx, ty) focal_length`, metres from the lens axis: the centre of
    /// `window` and of the energy measures.
    pub chief_ray_point: (f64, f64),
    /// Where the focal-plane PSF peaks, relative to `chief_ray_point` (the distortion and coma of the field
    /// point, to the window's sample).
    pub peak_offset: (f64, f64),
    /// Radii of the encircled-energy curve.
    pub ee_radius: Vec<f64>,
    /// Fraction of the transmitted power within each radius.
    pub encircled_energy: Vec<f64>,
    /// Peak on-axis intensity of the scan for unit incident irradiance (the scale of `on_axis`).
    pub on_axis_peak: f64,
    /// Reference check: `(z, fast intensity, Rayleigh-Sommerfeld intensity)` on axis.
    pub reference: Vec<(f64, f64, f64)>,
    /// Largest relative difference of the reference check, each point against its own reference value (0 when
    /// no check was asked for). Far from the focus the intensity is small, so this is the strict measure.
    pub reference_error: f64,
    /// Largest difference of the reference check relative to the on-axis peak (what a normalised map or
    /// the depth of focus sees).
    pub reference_error_peak: f64,
    /// Seconds per stage, in order.
    pub stages: Vec<(&'static str, f64)>,
}

/// Factor on the geometric reach band kept by the spectrum crop. Measured on the paper's lens against the
/// Rayleigh-Sommerfeld sum (docs/fig2.md): a margin of 1.1 costs 2e-2 of the on-axis intensity, 1.5 costs 6e-3,
/// 3 costs nothing measurable (3.5e-4, the same as no crop).
pub const CROP_MARGIN: f64 = 3.0;

/// The band a lens with phase jumps keeps (wrapped off design, quantised, pillars; order-expanded or
/// lattice-sampled), in units of the largest direction sine that reaches the output region geometrically.
pub const ORDER_MARGIN: f64 = 1.5;

/// The largest field direction sine [`characterise`] takes, `sin(60 deg)`.
pub const MAX_FIELD_SINE: f64 = 0.866_025_403_784_438_6;

/// The spatial frequencies along x that an aperture of `width` spans, seen from the chief-ray point of the
/// field `s` (direction sines) at distance `z`: the diffraction-limited MTF's cut-off along x, cycles per metre.
/// On axis the paraxial `width / (lambda z)`; off axis the difference of the direction cosines from the two
/// edges `x = -+width / 2` (on the line through the aperture's centre) to the point `(tx z, ty z, z)`, over
/// lambda, about `cos^3(theta)` times the on-axis value for a field along x and `cos(theta)` across it.
pub fn aperture_span_x(width: f64, wavelength: f64, z: f64, s: (f64, f64)) -> f64 {
    if s == (0.0, 0.0) {
        return width / (wavelength * z);
    }
    let (tx, ty) = chief_slopes(s);
    let (xc, yc) = (z * tx, z * ty);
    let u = |xe: f64| (xc - xe) / (wavelength * ((xc - xe).powi(2) + yc * yc + z * z).sqrt());
    u(-width / 2.0) - u(width / 2.0)
}

fn bad(field: &str, expected: String) -> Error {
    Error::invalid(field, expected, "")
}

/// Light `field` by the plane wave of direction sines `s`, `exp(i k (sx x + sy y))` (on axis, nothing).
fn tilt(field: &mut optics_core::Field, s: (f64, f64)) {
    if s == (0.0, 0.0) {
        return;
    }
    let k = field.k();
    let (xs, ys) = (field.grid.xs(), field.grid.ys());
    for ((r, c), v) in field.data.indexed_iter_mut() {
        *v *= Complex64::from_polar(1.0, k * (s.0 * xs[c] + s.1 * ys[r]));
    }
}

/// Characterise `lens` at `wavelength` (see the module docs). `phase_error` is the lens's per-cell
/// fabrication error, if any. The FFTs are planned by `plans` (reuse one across calls: lenses of one array
/// share their grid) and every sum runs with its parallelism; the report does not depend on it.
///
/// Errors, each naming the field: an invalid design or setting; an axial range that does not contain the
/// focus (the peak at its edge is not reported as a focus); a depth of focus whose half-maximum points lie
/// outside the range; a request no propagation method can serve; an Airy fit that does not converge.
pub fn characterise(
    lens: &LensDesign,
    wavelength: f64,
    phase_error: Option<&CellPhaseError>,
    s: &Settings,
    plans: &Plans,
) -> Result<LensReport, Error> {
    lens.validate()?;
    if !(wavelength.is_finite() && wavelength > 0.0) {
        return Err(bad("wavelength", format!("a finite value > 0 m, got {wavelength}")));
    }
    if s.nz < 3 || s.ny < 3 || s.ny.is_multiple_of(2) || s.window_n < 5 || s.window_n.is_multiple_of(2) {
        return Err(bad("settings", format!("nz >= 3, odd ny >= 3 and odd window_n >= 5, got {}, {}, {}", s.nz, s.ny, s.window_n)));
    }
    for (name, v) in [("y half", s.y_half), ("window half", s.window_half), ("refine step", s.refine_step)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(name, format!("a finite value > 0 m, got {v}")));
        }
    }
    let mut stages = Vec::new();
    let mut t = Instant::now();
    let mut lap = |name: &'static str, t: &mut Instant| {
        stages.push((name, t.elapsed().as_secs_f64()));
        *t = Instant::now();
    };
    let f1 = lens.focal_length_at(wavelength);
    let a = lens.width / 2.0;
    // Paraxial axial FWHM of a uniformly lit circular lens of radius a, 1.77 lambda (f / a)^2 (Born & Wolf
    // sec. 8.8): the scale of the default range only.
    let dof_estimate = 1.77 * wavelength * (f1 / a).powi(2);
    let (z_min, z_max) = s.z_range.unwrap_or(((f1 - 2.0 * dof_estimate).max(0.1 * f1), f1 + 2.0 * dof_estimate));
    if !(z_min.is_finite() && z_max.is_finite() && z_min > 0.0 && z_max > z_min) {
        return Err(bad("axial range", format!("0 < z_min < z_max, got [{z_min:e}, {z_max:e}] m")));
    }
    // The field point: the chief ray's slopes, along which every output is taken.
    let (sx, sy) = s.field;
    let s_field = (sx * sx + sy * sy).sqrt();
    if !(sx.is_finite() && sy.is_finite() && s_field <= MAX_FIELD_SINE + 1e-12) {
        return Err(bad("field", format!("direction sines of at most {MAX_FIELD_SINE} (60 deg), got ({sx}, {sy})")));
    }
    let cos_field = (1.0 - s_field * s_field).sqrt();
    let (tx, ty) = chief_slopes((sx, sy));
    let ohw = s.y_half.max(s.window_half);
    // Off axis everything is planned in the chief ray's frame: the tilt is a carrier on the spectrum
    // (`AngularSpectrumPlane::with_carrier`) and the periodic window travels with the chief ray. A bundle of
    // directions whose sines lie within `w` of the chief ray's (a square in sine space) lands spread as the
    // slopes `t = s / sqrt(1 - |s|^2)` of its corners, wider than on axis by about 1 / cos^3(theta) along the
    // field and more for a diagonal field (the cross terms of the mapping). `frame(w)` is the largest slope
    // change over the square's corners and edge midpoints, on either axis, as a sine (`w` itself on axis).
    let slope_of = |s: (f64, f64)| {
        let n = (s.0 * s.0 + s.1 * s.1).sqrt();
        let k = if n > 0.9999 { 0.9999 / n } else { 1.0 };
        chief_slopes((s.0 * k, s.1 * k))
    };
    let frame = |w: f64| -> f64 {
        let mut t = 0.0f64;
        for dx in [-w, 0.0, w] {
            for dy in [-w, 0.0, w] {
                let (u, v) = slope_of((sx + dx, sy + dy));
                t = t.max((u - tx).abs()).max((v - ty).abs());
            }
        }
        t / (1.0 + t * t).sqrt()
    };

    // Only directions that can reach the output region from the aperture matter (the planner's s_edge); the
    // rest (wide-angle orders of a quantised or wrapped phase) is dropped and counted. The margin is wide
    // because a hard edge's spectral tail just outside that band still shapes the field there. Off axis: the
    // sines, relative to the chief ray's, of the rays from the aperture's edge to the region's.
    let reach = a + ohw;
    let s_geo = if s_field == 0.0 {
        reach / (reach * reach + z_min * z_min).sqrt()
    } else {
        // The rays' slopes fill the square `t +- d` about the chief ray's; their sines `t / sqrt(1 + |t|^2)`
        // reach furthest from the chief ray's at the square's corners, or where the other slope is 0 (the crop
        // is a square too, so the larger of the two axes' bands).
        let d = reach / z_min;
        let candidates = |c: f64| [c - d, c + d, 0f64.clamp(c - d, c + d), c];
        let mut band = 0.0f64;
        for u in candidates(tx) {
            for v in candidates(ty) {
                let n = (1.0 + u * u + v * v).sqrt();
                band = band.max((u / n - sx).abs()).max((v / n - sy).abs());
            }
        }
        band
    };
    let mut s_reach = (s_geo * CROP_MARGIN).min(1.0);

    // Sampling: the planner at both ends of the range (the near end sets the bandwidth, the far end the window).
    // The ideal lens off design is expanded in the diffraction orders that reach that band, so it is sampled
    // for the highest of them rather than at the lattice.
    let needs_lattice = lens.needs_lattice(wavelength);
    let na1 = lens.na(wavelength);
    let orders = (needs_lattice && s.orders && s.pitch.is_none() && phase_error.is_none() && matches!(lens.model, PhaseModel::Ideal))
        .then(|| ((s_geo * ORDER_MARGIN / na1).ceil() as usize).max(1));
    // A phase with jumps (wrapped, quantised) keeps a band of 1.5 times the geometric reach; the window must
    // hold that band's transfer function without aliasing, so the planner is given it as the field's NA. (A
    // window sized for the lens's own NA let the kept wide-angle light alias back: 7-8 um of focus error off
    // design against the Rayleigh-Sommerfeld sum.)
    if needs_lattice {
        s_reach = (s_geo * ORDER_MARGIN).min(1.0);
    }
    let lattice = needs_lattice && orders.is_none();
    let mut na = na1.max(lens.na(lens.design_wavelength));
    if needs_lattice {
        // The expansion's highest order is sampled alias-free too (it reaches M times the first order's NA).
        na = na.max(s_reach.min(0.999)).max(orders.map_or(0.0, |m| (m as f64 * na1).min(0.999)));
    }
    // The window for the bundle's spread in the chief ray's frame (and a pitch finer than the untilted field
    // needs, by the same factor).
    let na = if s_field == 0.0 { na } else { frame(na).min(0.999) };
    let forced = s.pitch.or(lattice.then_some(lens.lattice));
    let req = |z: f64| Request { wavelength, aperture: lens.width, na, z, output_half_width: ohw, pitch: forced };
    let near = planner::plan(&req(z_min)).map_err(|r| bad("propagation", r.0))?;
    let far = planner::plan(&req(z_max)).map_err(|r| bad("propagation", r.0))?;
    if near.method != Method::AngularSpectrum || far.method != Method::AngularSpectrum {
        return Err(bad("axial range", format!("distances the angular spectrum can serve, got [{z_min:e}, {z_max:e}] m")));
    }
    let mut dx = near.pitch.min(far.pitch);
    if forced.is_none() {
        dx /= s.oversampling.max(1.0);
    }
    let window_len = near.window_needed.max(far.window_needed) * s.window_factor.max(1.0);
    let mut n = optics_core::conv::next_fast_len(((window_len / dx).ceil() as usize).max((lens.width / dx).ceil() as usize + 4));
    while n % 2 == 1 {
        n = optics_core::conv::next_fast_len(n + 1);
    }
    let mut explanation =
        vec![format!("axial range [{:.4}, {:.4}] mm around the first-order focus {:.4} mm", z_min * 1e3, z_max * 1e3, f1 * 1e3)];
    if s_field > 0.0 {
        explanation.push(format!(
            "field point at {:.3} deg (direction sines {sx:.5}, {sy:.5}): the lens lit by the tilted plane wave, every output taken along the chief ray (tx z, ty z) = ({tx:.5} z, {ty:.5} z), the tilt a carrier on the spectrum and the window planned in the chief ray's frame; a metasurface's cells keep their normal-incidence transmission (local periodic approximation)",
            s_field.asin().to_degrees()
        ));
    }
    if lattice {
        explanation.push(format!(
            "sampled at the {:.0} nm lattice: the realised phase is constant per cell (quantised, or wrapped away from the design wavelength)",
            lens.lattice * 1e9
        ));
    }
    if let Some(m) = orders {
        explanation.push(format!(
            "the wrapped phase expanded in diffraction orders -{m}..{m} (Sweeney & Sommargren 1995), which reach direction sines {:.4} >= {s_reach:.4}; they carry {:.5} of the transmitted power",
            m as f64 * na1,
            lens.order_power(wavelength, m)
        ));
    }
    explanation.extend(near.explanation.iter().map(|l| format!("near end: {l}")));
    explanation.extend(far.explanation.iter().map(|l| format!("far end: {l}")));
    explanation.push(format!("grid {n} x {n} at {dx:.4e} m (window {:.4e} m, a fast FFT length)", n as f64 * dx));
    let mut warnings: Vec<String> = near.warnings.iter().chain(&far.warnings).cloned().collect();
    warnings.dedup();

    let field = match orders {
        Some(m) => lens.field_orders(wavelength, n, dx, m)?,
        None => lens.field(wavelength, n, dx, phase_error)?,
    };
    lap("lens field", &mut t);
    let mut plane = AngularSpectrumPlane::new(&field, 1, false, plans)?;
    if s_field > 0.0 {
        plane = plane.with_carrier((sx, sy))?;
    }
    // The orders left out of an expansion were transmitted too.
    let transmitted = plane.power() / orders.map_or(1.0, |m| lens.order_power(wavelength, m));
    let dropped = plane.crop(s_reach / wavelength);
    explanation.push(if s_field == 0.0 {
        format!(
            "spectrum cropped to direction sines <= {s_reach:.4} (what reaches |y| <= {ohw:.2e} m from the aperture at z >= z_min): {:.3e} of the power dropped",
            dropped
        )
    } else {
        format!(
            "spectrum cropped to direction sines within {s_reach:.4} of the chief ray's, per axis (what reaches {ohw:.2e} m about the chief ray from the aperture at z >= z_min): {:.3e} of the power dropped",
            dropped
        )
    });
    // A quantised or pillar lens sends 5-10 % into its other diffraction orders, which miss the region by
    // design: that is its efficiency, not a doubtful result. A quarter means the output region is too small.
    if dropped > 0.25 {
        warnings.push(format!("{:.1} % of the transmitted light leaves at angles that miss the output region", dropped * 100.0));
    }
    lap("angular spectrum", &mut t);

    // The y-z map and the on-axis scan in one pass (y = 0 is the middle column).
    let dz = (z_max - z_min) / (s.nz - 1) as f64;
    let ys: Vec<f64> = (0..s.ny).map(|j| -s.y_half + 2.0 * s.y_half * j as f64 / (s.ny - 1) as f64).collect();
    let line = if s_field > 0.0 { "chief-ray" } else { "on-axis" };
    let yzf = plane.yz_field_along(z_min, dz, s.nz, 0.0, (tx, ty), &ys)?;
    let yz_raw = yzf.mapv(|v| v.norm_sqr());
    let zs: Vec<f64> = (0..s.nz).map(|i| z_min + dz * i as f64).collect();
    let axis: Vec<f64> = yz_raw.column(s.ny / 2).to_vec();
    lap("y-z map", &mut t);
    let (ipk, _) = axis.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).ok_or_else(|| bad("axial range", "samples".into()))?;
    if ipk == 0 || ipk == s.nz - 1 {
        return Err(bad(
            "axial range",
            format!(
                "a range containing the focus: the {line} intensity peaks at its edge z = {:.4} mm of [{:.4}, {:.4}] mm",
                zs[ipk] * 1e3,
                z_min * 1e3,
                z_max * 1e3
            ),
        ));
    }
    let dof = fwhm(&zs, &axis).ok_or_else(|| {
        bad(
            "axial range",
            format!("the {line} intensity to fall to half its peak inside [{:.4}, {:.4}] mm; widen it", z_min * 1e3, z_max * 1e3),
        )
    })?;
    // Refine the peak on a fine axial grid spanning the coarse neighbours.
    let nfine = ((2.0 * dz / s.refine_step).ceil() as usize).max(2) + 1;
    let zf0 = zs[ipk - 1];
    let fine_step = 2.0 * dz / (nfine - 1) as f64;
    let fine: Vec<f64> = plane.yz_field_along(zf0, fine_step, nfine, 0.0, (tx, ty), &[0.0])?.iter().map(|v| v.norm_sqr()).collect();
    let fzs: Vec<f64> = (0..nfine).map(|i| zf0 + fine_step * i as f64).collect();
    let (z_focus, _) = parabolic_peak(&fzs, &fine).unwrap_or((zs[ipk], axis[ipk]));
    lap("focus", &mut t);

    // The focal plane on a fine window, by the matrix-Fourier form.
    let window: Vec<f64> = (0..s.window_n).map(|j| -s.window_half + 2.0 * s.window_half * j as f64 / (s.window_n - 1) as f64).collect();
    let chief_ray_point = (tx * z_focus, ty * z_focus);
    let (wx, wy): (Vec<f64>, Vec<f64>) =
        (window.iter().map(|w| w + chief_ray_point.0).collect(), window.iter().map(|w| w + chief_ray_point.1).collect());
    let wf = plane.window(z_focus, &wx, &wy)?;
    let psf = wf.mapv(|v| v.norm_sqr());
    let ((pi, pj), &peak) = psf.indexed_iter().max_by(|a, b| a.1.total_cmp(b.1)).ok_or_else(|| bad("window", "samples".into()))?;
    let peak_offset = (window[pj], window[pi]);
    lap("focal plane", &mut t);
    // The cut through the peak: the middle row on axis (the peak's, by symmetry), the peak's row off axis.
    let x_cut: Vec<f64> = psf.row(if s_field == 0.0 { s.window_n / 2 } else { pi }).iter().map(|v| v / peak).collect();
    let fwhm_x = fwhm(&window, &x_cut)
        .ok_or_else(|| bad("window half", format!("a focal-plane window wider than the spot, got +-{:.3e} m", s.window_half)))?;
    if peak_offset.0.hypot(peak_offset.1) > fwhm_x {
        warnings.push(format!(
            "the PSF peaks {:.2} um from the chief-ray point, more than its FWHM ({:.2} um): the energy measures, centred on the chief-ray point, miss part of the spot",
            peak_offset.0.hypot(peak_offset.1) * 1e6,
            fwhm_x * 1e6
        ));
    }
    let airy = fit_airy(&window, &x_cut, 2.0 * fwhm_x)?;
    lap("airy fit", &mut t);

    // MTF along x from the spectrum at the focal plane, up to the diagonal limit's cut-off.
    let spec = plane.spectrum_at(z_focus)?;
    // On axis at the first-order focus (paraxial); off axis at the focus found, which field curvature moves.
    let cutoff = aperture_span_x(lens.width, wavelength, if s_field == 0.0 { f1 } else { z_focus }, (sx, sy));
    // The square's diagonal: sqrt(2) of the side on axis; off axis the hypotenuse of the spans along x and y
    // (the aperture seen from the chief-ray point is a rectangle of about cos^3 by cos).
    let cutoff_diag = match lens.shape {
        ApertureShape::Square if s_field == 0.0 => cutoff * std::f64::consts::SQRT_2,
        ApertureShape::Square => cutoff.hypot(aperture_span_x(lens.width, wavelength, z_focus, (sy, sx))),
        ApertureShape::Circle => cutoff,
    };
    let count = (cutoff_diag / spec.dfx).ceil() as usize + 2;
    let mtf_x = mtf_x_from_spectrum(&spec, count, plans.parallelism());
    let mtf_freq: Vec<f64> = (0..count).map(|m| m as f64 * spec.dfx).collect();
    let limit_square: Vec<f64> = mtf_freq
        .iter()
        .map(|&nu| match lens.shape {
            ApertureShape::Square => mtf_square(nu, cutoff),
            ApertureShape::Circle => mtf_circle(nu, cutoff),
        })
        .collect();
    let limit_diagonal: Vec<f64> = mtf_freq.iter().map(|&nu| mtf_circle(nu, cutoff_diag)).collect();
    lap("mtf", &mut t);

    // Energy measures on the focal window (pixel area dw^2).
    let dw = window[1] - window[0];
    let mut radial: Vec<(f64, f64)> = Vec::with_capacity(psf.len());
    for (i, &y) in window.iter().enumerate() {
        for (j, &x) in window.iter().enumerate() {
            radial.push(((x * x + y * y).sqrt(), psf[[i, j]] * dw * dw));
        }
    }
    radial.sort_by(|a, b| a.0.total_cmp(&b.0));
    let ee_radius: Vec<f64> = (1..=s.window_n / 2).map(|k| k as f64 * dw).collect();
    let mut encircled_energy = Vec::with_capacity(ee_radius.len());
    let (mut acc, mut it) = (0.0, radial.iter().peekable());
    for &r in &ee_radius {
        while let Some((_, p)) = it.next_if(|(rr, _)| *rr <= r) {
            acc += p;
        }
        encircled_energy.push(acc / transmitted);
    }
    let r3 = 3.0 * fwhm_x;
    let within = |r: f64| radial.iter().filter(|(rr, _)| *rr <= r).map(|(_, p)| p).sum::<f64>() / lens.area();
    let efficiency = (r3 <= s.window_half).then(|| within(r3));
    let efficiency_iris = (r3 / 2.0 <= s.window_half).then(|| within(r3 / 2.0));
    if efficiency.is_none() {
        warnings
            .push(format!("focusing efficiency not computed: the window half width {:.2e} m is below 3 FWHM = {r3:.2e} m", s.window_half));
    }
    let strehl = peak / (lens.area() * cos_field * cos_field / (wavelength * z_focus)).powi(2);
    lap("energy", &mut t);

    // The reference check: the direct Rayleigh-Sommerfeld sum on axis over the lens sampled at 0.5 um (or the
    // lattice, if finer), against the fast scan's samples.
    let mut reference = Vec::new();
    if s.reference_points > 0 {
        // The wrapped phase itself (not its order expansion): the check covers the expansion too.
        let rdx = if needs_lattice { lens.lattice.min(0.5e-6) } else { 0.5e-6 };
        let rn = (lens.width / rdx).ceil() as usize + 4;
        let mut rfield = lens.field(wavelength, rn + rn % 2, rdx, phase_error)?;
        let k = s.reference_points;
        let picks: Vec<usize> = if k == 1 { vec![ipk] } else { (0..k).map(|i| i * (s.nz - 1) / (k - 1)).collect() };
        let at: Vec<f64> = picks.iter().map(|&i| zs[i]).collect();
        let rs = crate::propagation::RayleighSommerfeld;
        let sums = if s_field == 0.0 {
            rs.on_axis(&rfield, &at, plans.parallelism())?
        } else {
            // Off axis the field has no mirror symmetry to fold: one direct sum per point of the chief ray.
            tilt(&mut rfield, (sx, sy));
            let mut v = Vec::with_capacity(at.len());
            for &z in &at {
                v.push(rs.at_points(&rfield, z, &[(tx * z, ty * z)], plans.parallelism())?[0]);
            }
            v
        };
        for (&i, v) in picks.iter().zip(&sums) {
            reference.push((zs[i], axis[i], v.norm_sqr()));
        }
        lap("reference check", &mut t);
    }
    let axis_max = axis.iter().copied().fold(0.0, f64::max);
    let reference_error = reference.iter().map(|(_, a, b)| (a / b - 1.0).abs()).fold(0.0, f64::max);
    let reference_error_peak = reference.iter().map(|(_, a, b)| (a - b).abs() / axis_max).fold(0.0, f64::max);
    if reference_error_peak > 1e-2 {
        warnings.push(format!(
            "the {line} intensity differs from the Rayleigh-Sommerfeld reference by {:.2} % of its peak; use the fine settings",
            reference_error_peak * 100.0
        ));
    }
    let yz_max = yz_raw.iter().copied().fold(0.0, f64::max);
    Ok(LensReport {
        wavelength,
        design_focal_length: f1,
        focal_length: z_focus,
        dof,
        sampling: Sampling { pitch: dx, n, lattice, orders, dropped_power: dropped, explanation, warnings },
        on_axis: axis.iter().map(|v| v / axis_max).collect(),
        zs,
        ys,
        yz: yz_raw.mapv(|v| v / yz_max),
        focal_plane: psf.mapv(|v| v / peak),
        window,
        x_cut,
        fwhm_x,
        airy,
        mtf_freq,
        mtf_x,
        limit_square,
        limit_diagonal,
        efficiency,
        efficiency_iris,
        strehl,
        ee_radius,
        encircled_energy,
        on_axis_peak: axis_max,
        field: (sx, sy),
        chief_ray_point,
        peak_offset,
        reference,
        reference_error,
        reference_error_peak,
        stages,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::propagation::RayleighSommerfeld;

    /// The fast path (planner-sampled angular spectrum, stepped y-z sums, matrix-Fourier focal window) against
    /// the direct Rayleigh-Sommerfeld sum over the lens sampled at 0.5 um (its floor at the focus is ~3e-6,
    /// docs/propagation.md).
    #[test]
    fn the_paper_lens_matches_the_rayleigh_sommerfeld_reference() {
        let lens = LensDesign::paper();
        let lambda = lens.design_wavelength;
        let r = characterise(&lens, lambda, None, &Settings::default(), &Plans::new(optics_core::fft::Parallelism::Rayon)).unwrap();
        let reference = lens.field(lambda, 924, 0.5e-6, None).unwrap();
        let rs = RayleighSommerfeld;
        // On-axis intensity over the scan, absolute. Within the depth of focus the planner's sampling is good to
        // 1e-3; at the ends of the scan (2 DOF away) the hard edge's aliased tail costs ~1.5e-2 (docs/fig2.md).
        let fast = |i: usize| r.on_axis[i] * r.on_axis_peak;
        let err = |i: usize| {
            (fast(i) / rs.at_points(&reference, r.zs[i], &[(0.0, 0.0)], optics_core::fft::Parallelism::Rayon).unwrap()[0].norm_sqr() - 1.0)
                .abs()
        };
        for i in [160, 180, 200, 220, 240] {
            assert!(err(i) < 1.5e-3, "z = {:.4e}: {:e}", r.zs[i], err(i));
        }
        for i in [0, 60, 340, 400] {
            assert!(err(i) < 2.5e-2, "z = {:.4e}: {:e}", r.zs[i], err(i));
        }
        // The run's own reference check saw the same.
        assert_eq!(r.reference.len(), 3);
        assert!(r.reference_error > 1e-3 && r.reference_error < 2.5e-2, "{}", r.reference_error);
        // The focal length: the vertex of the reference's parabola through z_f - 20 um, z_f, z_f + 20 um.
        let h = 20e-6;
        let zs = [r.focal_length - h, r.focal_length, r.focal_length + h];
        let is: Vec<f64> = zs
            .iter()
            .map(|&z| rs.at_points(&reference, z, &[(0.0, 0.0)], optics_core::fft::Parallelism::Rayon).unwrap()[0].norm_sqr())
            .collect();
        let (z_ref, _) = parabolic_peak(&zs, &is).unwrap();
        assert!((z_ref - r.focal_length).abs() < 1.5e-6, "focus {:.7e} vs reference {z_ref:.7e}", r.focal_length);
        // It lies in front of the design focus (the focal shift of a lens of Fresnel number ~17), by < 0.5 %.
        assert!(r.focal_length < r.design_focal_length && r.focal_length > 0.995 * r.design_focal_length, "{}", r.focal_length);
        // The focal-plane x cut, every 4th window sample.
        let xs: Vec<f64> = r.window.iter().step_by(4).copied().collect();
        let want: Vec<f64> = rs
            .line_x(&reference, r.focal_length, 0.0, &xs, optics_core::fft::Parallelism::Rayon)
            .unwrap()
            .iter()
            .map(|v| v.norm_sqr())
            .collect();
        let peak = want.iter().copied().fold(0.0, f64::max);
        let got: Vec<f64> = r.x_cut.iter().step_by(4).copied().collect();
        let num: f64 = got.iter().zip(&want).map(|(g, w)| (g - w / peak).powi(2)).sum();
        let den: f64 = want.iter().map(|w| (w / peak).powi(2)).sum();
        assert!((num / den).sqrt() < 3e-3, "x cut differs by {:e}", (num / den).sqrt());
    }

    /// Off design, the ideal lens expanded in diffraction orders against the same lens sampled at the 416 nm
    /// lattice, at 460 and 630 nm with fig2's dispersion settings. Both are checked against the focus of the
    /// Rayleigh-Sommerfeld sum over the wrapped phase. The two agree on the spot, efficiency, Strehl ratio and
    /// focal-plane image, and the expansion needs over 3x fewer samples per side.
    #[test]
    fn the_order_expansion_matches_the_lattice_sampled_lens() {
        let lens = LensDesign::paper();
        let plans = Plans::new(optics_core::fft::Parallelism::Rayon);
        let d = Settings::default();
        let s = Settings { ny: 3, y_half: d.window_half, nz: d.nz.div_ceil(2), reference_points: 1, ..d };
        for lambda in [460e-9, 630e-9] {
            let t = Instant::now();
            let fast = characterise(&lens, lambda, None, &s, &plans).unwrap();
            let t_fast = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let lattice = characterise(&lens, lambda, None, &Settings { orders: false, ..s }, &plans).unwrap();
            let t_lattice = t.elapsed().as_secs_f64();
            let m = fast.sampling.orders.expect("expanded off design");
            assert!(lattice.sampling.lattice && lattice.sampling.orders.is_none() && !fast.sampling.lattice);
            let num: f64 = fast.focal_plane.iter().zip(&lattice.focal_plane).map(|(a, b)| (a - b).powi(2)).sum();
            let den: f64 = lattice.focal_plane.iter().map(|b| b * b).sum();
            let (e, e_ref) = (fast.efficiency.unwrap(), lattice.efficiency.unwrap());
            eprintln!(
                "{:.0} nm: orders -{m}..{m}, n {} against {} ({:.3} s against {:.3} s); focus {:.4e} against {:.4e}; fwhm {:.5e} against {:.5e}; efficiency {e:.5} against {e_ref:.5}; strehl {:.5} against {:.5}; focal plane L2 {:.2e}; reference check {:.2e} and {:.2e}",
                lambda * 1e9,
                fast.sampling.n,
                lattice.sampling.n,
                t_fast,
                t_lattice,
                fast.focal_length,
                lattice.focal_length,
                fast.fwhm_x,
                lattice.fwhm_x,
                fast.strehl,
                lattice.strehl,
                (num / den).sqrt(),
                fast.reference_error,
                lattice.reference_error
            );
            // The focus of the Rayleigh-Sommerfeld sum over the wrapped phase itself at 416 nm.
            let reference = lens.field(lambda, 1112, 416e-9, None).unwrap();
            let h = 20e-6;
            let zs = [fast.focal_length - h, fast.focal_length, fast.focal_length + h];
            let is: Vec<f64> = zs
                .iter()
                .map(|&z| {
                    RayleighSommerfeld.at_points(&reference, z, &[(0.0, 0.0)], optics_core::fft::Parallelism::Rayon).unwrap()[0].norm_sqr()
                })
                .collect();
            let (z_ref, _) = parabolic_peak(&zs, &is).unwrap();
            eprintln!("RS focus {z_ref:.6e}: expansion {:+.2e}, lattice {:+.2e}", fast.focal_length - z_ref, lattice.focal_length - z_ref);
            // Both find the Rayleigh-Sommerfeld focus to under 1 % of the 0.5 mm depth of focus, and agree on
            // the spot and its image.
            for r in [&fast, &lattice] {
                assert!((r.focal_length - z_ref).abs() < 4e-6 && r.reference_error < 2e-3, "{:.0} nm", lambda * 1e9);
            }
            assert!((e / e_ref - 1.0).abs() < 2e-3 && (fast.fwhm_x / lattice.fwhm_x - 1.0).abs() < 5e-3, "{:.0} nm", lambda * 1e9);
            assert!((num / den).sqrt() < 2e-3 && (fast.strehl / lattice.strehl - 1.0).abs() < 5e-3, "{:.0} nm", lambda * 1e9);
            assert!(fast.sampling.n * 3 < lattice.sampling.n, "{} against {}", fast.sampling.n, lattice.sampling.n);
        }
        // At the design wavelength nothing is expanded.
        assert!(characterise(&lens, lens.design_wavelength, None, &s, &plans).unwrap().sampling.orders.is_none());
    }

    /// Off axis, against direct Rayleigh-Sommerfeld sums: the oblique Fraunhofer peak `(A cos^2(theta) / (lambda
    /// z))^2` the Strehl ratio divides by is the aberration-free converging wave's intensity at the chief-ray
    /// point (to 1 %, on a lens four times faster than the paper's, at 10 and 20 deg along x and 30 deg along the
    /// diagonal); the hyperbolic lens's peak over it is the reported Strehl ratio; the scan follows the chief ray
    /// (the run's own check along it); a small angle
    /// changes the on-axis report by its order only; a field beyond 60 deg is refused; a quantised lens on its
    /// lattice works off axis too.
    #[test]
    fn an_oblique_field_is_measured_along_its_chief_ray() {
        use optics_core::{Field, Grid};
        let (plans, par) = (Plans::new(optics_core::fft::Parallelism::Rayon), optics_core::fft::Parallelism::Rayon);
        let lens = LensDesign { width: 60e-6, focal_length: 300e-6, ..LensDesign::paper() };
        let (lambda, f) = (lens.design_wavelength, lens.focal_length);
        let k = 2.0 * std::f64::consts::PI / lambda;
        // One pitch for every run, so that the small angle below changes nothing but the field.
        let s = Settings {
            z_range: Some((0.55 * f, 1.15 * f)),
            nz: 181,
            window_half: 12e-6,
            window_n: 121,
            y_half: 12e-6,
            pitch: Some(0.5e-6),
            window_factor: 4.0,
            ..Settings::default()
        };
        let on_axis = characterise(&lens, lambda, None, &s, &plans).unwrap();
        let grid = Grid::square(600, 0.1e-6).unwrap();
        let rs = |u: &Field, p: (f64, f64), z: f64| RayleighSommerfeld.at_points(u, z, &[p], par).unwrap()[0].norm_sqr();
        // The aberration-free wave converging on (c, z) over the aperture, its intensity there over the
        // Fraunhofer peak.
        let ideal_ratio = |c: (f64, f64), z: f64, cos2: f64| {
            let ideal = Field::from_fn(grid, lambda, |x, y| {
                Complex64::from_polar(1.0, -k * ((x - c.0).powi(2) + (y - c.1).powi(2) + z * z).sqrt())
            })
            .unwrap();
            rs(&ideal, c, z) / (lens.area() * cos2 / (lambda * z)).powi(2)
        };
        // On axis the Fraunhofer peak is 1.3 % above the converging wave's at this Fresnel number (5.5).
        let axis_ratio = ideal_ratio((0.0, 0.0), on_axis.focal_length, 1.0);
        // Along x, and 30 deg along the diagonal (where the slopes' cross terms widen the window to plan).
        let diagonal = 30f64.to_radians().sin() / 2f64.sqrt();
        for (deg, (sx, sy)) in
            [(10.0f64, (10f64.to_radians().sin(), 0.0)), (20.0, (20f64.to_radians().sin(), 0.0)), (30.0, (diagonal, diagonal))]
        {
            let r = characterise(&lens, lambda, None, &Settings { field: (sx, sy), ..s }, &plans).unwrap();
            let z = r.focal_length;
            let c = (r.chief_ray_point.0, r.chief_ray_point.1);
            let cz = (1.0 - sx * sx - sy * sy).sqrt();
            assert!((c.0 - sx / cz * z).abs() < 1e-12 && (c.1 - sy / cz * z).abs() < 1e-12, "{c:?}");
            let mut hyperbolic = lens.field(lambda, 600, 0.1e-6, None).unwrap();
            tilt(&mut hyperbolic, (sx, sy));
            let fraunhofer = (lens.area() * cz * cz / (lambda * z)).powi(2);
            let ratio = ideal_ratio(c, z, cz * cz);
            let peak = rs(&hyperbolic, (c.0 + r.peak_offset.0, c.1 + r.peak_offset.1), z);
            eprintln!(
                "{deg} deg: ideal / Fraunhofer {ratio:.5} (on axis {axis_ratio:.5}), Strehl {:.4} against {:.4} (direct), peak offset {:.3} um, scan check {:.1e}, on axis {:.4}",
                r.strehl,
                peak / fraunhofer,
                r.peak_offset.0 * 1e6,
                r.reference_error_peak,
                on_axis.strehl
            );
            assert!((ratio / axis_ratio - 1.0).abs() < 1e-2, "{deg} deg: {ratio} against {axis_ratio} on axis");
            // The fast path against the direct sums.
            assert!((r.strehl / (peak / fraunhofer) - 1.0).abs() < 5e-3, "{deg} deg: {} against {}", r.strehl, peak / fraunhofer);
            assert!(r.reference.len() == 3 && r.reference_error_peak < 1e-2, "{deg} deg: {}", r.reference_error_peak);
            assert!(r.strehl < on_axis.strehl, "{deg} deg: the hyperbolic lens is aberrated off axis");
        }
        // A small angle: the same lens, to its order.
        let small = characterise(&lens, lambda, None, &Settings { field: (1e-3, 0.0), ..s }, &plans).unwrap();
        assert!((small.strehl / on_axis.strehl - 1.0).abs() < 1e-3 && (small.focal_length - on_axis.focal_length).abs() < 0.5e-6);
        assert!((small.fwhm_x / on_axis.fwhm_x - 1.0).abs() < 1e-3);
        // Refused beyond 60 deg.
        let e = characterise(&lens, lambda, None, &Settings { field: (0.9, 0.0), ..s }, &plans).unwrap_err().to_string();
        assert!(e.contains("field") && e.contains("60 deg"), "{e}");
        // The paper's lens on its 416 nm lattice, 8 levels, 15 deg off axis along the diagonal, off its design
        // wavelength: the lattice's band follows the carrier, the grid stays the on-axis one's size, and the scan
        // matches the direct sum along the chief ray.
        let quantised = LensDesign { model: PhaseModel::Quantized { levels: 8 }, ..LensDesign::paper() };
        let d = 15f64.to_radians().sin() / 2f64.sqrt();
        let axis = characterise(&quantised, 460e-9, None, &Settings::default(), &plans).unwrap();
        let r = characterise(&quantised, 460e-9, None, &Settings { field: (d, d), ..Settings::default() }, &plans).unwrap();
        eprintln!(
            "quantised at 15 deg: n {} (on axis {}), scan check {:.1e}, Strehl {:.3} (on axis {:.3}), dropped {:.3}",
            r.sampling.n, axis.sampling.n, r.reference_error_peak, r.strehl, axis.strehl, r.sampling.dropped_power
        );
        assert!(r.reference_error_peak < 1e-2 && r.sampling.n <= 2 * axis.sampling.n, "{} {}", r.reference_error_peak, r.sampling.n);
        assert!((r.chief_ray_point.0 - r.chief_ray_point.1).abs() < 1e-15 && r.chief_ray_point.0 > 0.0);
    }

    /// Both efficiencies against the encircled energy of the square aperture's far-field pattern
    /// `sinc^2(u) sinc^2(v)` (`u = x D / (lambda z)`), integrated here independently over the iris (diameter 3
    /// FWHM) and the circle (radius 3 FWHM) of the measured FWHM. A lens of Fresnel number 17 is close to that
    /// limit: agreement to 0.5 %.
    #[test]
    fn the_efficiencies_are_the_square_apertures_encircled_energy() {
        let lens = LensDesign::paper();
        let r = characterise(&lens, lens.design_wavelength, None, &Settings::default(), &Plans::new(optics_core::fft::Parallelism::Rayon))
            .unwrap();
        let scale = lens.width / (lens.design_wavelength * r.focal_length);
        let sinc2 = |u: f64| if u == 0.0 { 1.0 } else { ((std::f64::consts::PI * u).sin() / (std::f64::consts::PI * u)).powi(2) };
        let encircled = |radius: f64| {
            let (h, n) = (0.002, (radius / 0.002).ceil() as i64);
            let mut sum = 0.0;
            for i in -n..n {
                for j in -n..n {
                    let (u, v) = ((i as f64 + 0.5) * h, (j as f64 + 0.5) * h);
                    if u * u + v * v <= radius * radius {
                        sum += sinc2(u) * sinc2(v) * h * h;
                    }
                }
            }
            sum
        };
        let (iris, circle) = (encircled(1.5 * r.fwhm_x * scale), encircled(3.0 * r.fwhm_x * scale));
        let (got_iris, got_circle) = (r.efficiency_iris.unwrap(), r.efficiency.unwrap());
        eprintln!("iris {got_iris:.4} against {iris:.4}; circle {got_circle:.4} against {circle:.4}");
        assert!((got_iris / iris - 1.0).abs() < 5e-3 && (got_circle / circle - 1.0).abs() < 5e-3);
        assert!(got_iris < got_circle);
    }

    #[test]
    fn ranges_without_the_focus_and_windows_narrower_than_the_spot_are_refused() {
        let lens = LensDesign::paper();
        let lambda = lens.design_wavelength;
        let s = Settings { z_range: Some((4.0e-3, 5.0e-3)), nz: 51, ..Settings::default() };
        let e = characterise(&lens, lambda, None, &s, &Plans::new(optics_core::fft::Parallelism::Rayon)).unwrap_err().to_string();
        assert!(e.starts_with("axial range:") && e.contains("peaks at its edge"), "{e}");
        let s = Settings { window_half: 2e-6, window_n: 21, ..Settings::default() };
        let e = characterise(&lens, lambda, None, &s, &Plans::new(optics_core::fft::Parallelism::Rayon)).unwrap_err().to_string();
        assert!(e.starts_with("window half:"), "{e}");
        let e = characterise(&lens, -1.0, None, &Settings::default(), &Plans::new(optics_core::fft::Parallelism::Rayon))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("wavelength:"), "{e}");
        let s = Settings { ny: 120, ..Settings::default() };
        assert!(
            characterise(&lens, lambda, None, &s, &Plans::new(optics_core::fft::Parallelism::Rayon)).is_err(),
            "even ny has no y = 0 sample"
        );
    }
}
