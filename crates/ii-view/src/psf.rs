//! The retinal point-spread function of one lens's beam: by wave optics from the lens design, from a
//! measured focal-plane PSF, or geometric.
//!
//! **Wave** ([`wave_beam`]): a point source at the pixel, through the metalens (sampled by metalens-sim's
//! [`LensDesign::field`]), propagated to the pupil plane by the exact angular spectrum, multiplied by the
//! pupil (optional) and the eye's accommodation phase `exp(-i k A |u - E|^2 / 2)`, and Fourier transformed
//! to retinal angle: `R(q) = int V(u) exp(+i k q.u) du` (the Fraunhofer image of an ideal eye). Defocus and
//! diffraction are combined coherently; nothing is assumed about the aperture's Fresnel number.
//! The FFT grid is sized so that its angular pitch is the retina's (or an odd fraction of it, binned), its
//! window holds the aperture and the footprint with margin, and its pitch samples every ray slope present.
//!
//! **Measured** ([`measured_psf`]): a focal-plane intensity image for collimated light, with its pixel pitch.
//! Model: a ray leaving the lens at angle `theta` from the ideal lands `x = f theta` from the focus, and on
//! the retina `theta (1 - z_e A)` from the beam's centroid, so the in-focus kernel is the image resampled at
//! `x = f q / (1 - z_e A)`; the eye's defocus is added as the geometric blur of the beam footprint (a square
//! or disc of angular width `|m_f| w |beta|`) convolved with it. Diffraction of the defocused beam is thereby
//! approximated as the in-focus pattern convolved with the geometric blur; the energy is normalised to 1
//! (a measured image carries no efficiency).
//!
//! **Geometric** ([`geometric_psf`]): the footprint blur alone, no diffraction (to compare with the
//! ray-sampled eye before diffraction is added).

use crate::eye::{Beam, disc_rect_area};
use crate::{Error, Result};
use ii_render::system::Aperture;
use metalens_sim::design::{LensDesign, PhaseModel};
use metalens_sim::propagation::{AngularSpectrum, Plans, Propagator};
use ndarray::Array2;
use num_complex::Complex64;
use optics_core::Field;
use optics_core::conv::{ConvMode, convolve2d, next_fast_len};
use optics_core::fft::{Direction, Fft2Planner, Parallelism};

/// A retinal kernel: image order (row 0 at the top), odd size, the beam's centroid at the centre sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Psf {
    /// Kernel values (fractions of the beam's power per retinal sample).
    pub data: Array2<f64>,
    /// Angular pitch, radians (the retina's).
    pub pitch: f64,
    /// Sum of the kernel: the fraction of the aperture's power it carries.
    pub power: f64,
    /// Fraction of the beam power reaching the pupil plane that falls inside the kernel window.
    pub window_fraction: f64,
    /// What model produced it, one line.
    pub model: String,
}

/// Half-size (samples) of a kernel holding the geometric blur and `lobes` diffraction widths each side.
pub fn kernel_half(beam: &Beam, pitch: f64, lobes: f64) -> usize {
    let reach = beam.blur_width() / 2.0 * std::f64::consts::SQRT_2 + lobes * beam.diffraction_width();
    (reach / pitch).ceil() as usize + 2
}

/// Where the pupil is, for a clipped wave computation: its centre relative to the lens centre, and its radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PupilClip {
    /// Pupil centre minus lens centre, metres (x, y).
    pub centre: (f64, f64),
    /// Pupil radius, metres.
    pub radius: f64,
}

/// A point source behind a lens: its offset from the lens centre, and the pupil that may clip its beam.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointSource {
    /// Offset from the lens centre in the panel plane, metres (x, y).
    pub delta: (f64, f64),
    /// The pupil (None: unlimited, the fast method's shift-invariant kernel).
    pub pupil: Option<PupilClip>,
}

/// The retinal image, by wave optics, of a point source at offset `delta` from a lens centre, for `beam`'s
/// eye and wavelength. `centre` is the world retinal tangent at the output's centre sample (the eye's phase
/// is centred on the pupil, so the result is in absolute retinal tangents), rounded to the FFT's grid; the output is
/// `(2 half + 1)^2` samples, image order, in units of the aperture's transmitted power per sample.
/// `source.pupil` clips the beam (None: an unlimited pupil, the fast method's shift-invariant kernel).
/// Returns the image and the fraction of the aperture power that reached the pupil plane's window.
pub fn wave_beam(
    beam: &Beam,
    lattice: f64,
    pitch: f64,
    source: PointSource,
    centre: (f64, f64),
    half: usize,
    par: Parallelism,
) -> Result<(Array2<f64>, f64)> {
    let PointSource { delta, pupil } = source;
    let lambda = beam.wavelength;
    let k = 2.0 * std::f64::consts::PI / lambda;
    let w = beam.width;
    let g = beam.gap;
    // Ray slopes present at the lens and pupil planes, and the retinal angles wanted.
    let dmax = delta.0.abs().max(delta.1.abs());
    let slope = w / 2.0 * std::f64::consts::SQRT_2 * beam.w_c.abs() + dmax / g;
    let q_reach = centre.0.abs().max(centre.1.abs()) + (half as f64 + 1.0) * pitch;
    let s_max = slope.max(q_reach) + 6.0 * lambda / w;
    let dx_max = lambda / (2.0 * s_max);
    // Window: the aperture and the footprint (centred at -z_e delta / g), with margin for edge diffraction.
    let uc = (beam.z_e * delta.0 / g).abs().max((beam.z_e * delta.1 / g).abs());
    let margin = 0.1 * w + 4.0 * lambda * beam.z_e / w;
    let half_extent = (w / 2.0).max(uc + beam.footprint_width() / 2.0) + margin;
    let mut m = ((2.0 * half_extent * pitch / lambda).ceil() as usize).max(1);
    if m.is_multiple_of(2) {
        m += 1;
    }
    let window = m as f64 * lambda / pitch;
    let n = next_fast_len(((window / dx_max).ceil() as usize).max(32));
    let n = if n % 2 == 1 { next_fast_len(n + 1) } else { n };
    if n > 4096 {
        return Err(Error::invalid(
            "psf grid",
            format!(
                "at most 4096^2 samples; this beam needs {n}^2 (window {window:.3e} m at {dx_max:.3e} m); use a coarser retina or a smaller field"
            ),
            "",
        ));
    }
    let dx = window / n as f64;
    let field = source_field(beam, lattice, n, dx, delta)?;
    let grid = field.grid;
    let (xs, ys) = (grid.xs(), grid.ys());
    let p0 = field.power();
    let mut u = AngularSpectrum::new(1).propagate(&field, beam.z_e, &Plans::new(par))?;
    let a = beam.vergence;
    let (ex, ey) = pupil.map_or((0.0, 0.0), |p| p.centre);
    for (r, &y) in ys.iter().enumerate() {
        for (c, &x) in xs.iter().enumerate() {
            let (px, py) = (x - ex, y - ey);
            let inside = pupil.is_none_or(|p| px * px + py * py <= p.radius * p.radius);
            let v = &mut u.data[[r, c]];
            *v = if inside { *v * Complex64::from_polar(1.0, -0.5 * k * a * (px * px + py * py)) } else { Complex64::new(0.0, 0.0) };
        }
    }
    let p_pupil = u.power();
    let mut data = u.data;
    Fft2Planner::new().plan(n, n).process(&mut data, Direction::Inverse, par)?;
    let total: f64 = data.iter().map(|v| v.norm_sqr()).sum();
    if total.is_nan() || total <= 0.0 {
        return Ok((Array2::zeros((2 * half + 1, 2 * half + 1)), 0.0));
    }
    // Fine sample index (FFT order) of retinal tangent q: q = i lambda / (n dx) = i pitch / m.
    let scale = p_pupil / p0 / total;
    let fine = |q: f64| -> i64 { (q / pitch * m as f64).round() as i64 };
    let (cx, cy) = (fine(centre.0), fine(centre.1));
    let hm = (m / 2) as i64;
    let ni = n as i64;
    let side = 2 * half + 1;
    let mut out = Array2::zeros((side, side));
    for orow in 0..side {
        let b = half as i64 - orow as i64; // y steps, up positive
        for ocol in 0..side {
            let a_ = ocol as i64 - half as i64;
            let mut acc = 0.0;
            for ty in -hm..=hm {
                let iy = (cy + b * m as i64 + ty).rem_euclid(ni) as usize;
                for tx in -hm..=hm {
                    let ix = (cx + a_ * m as i64 + tx).rem_euclid(ni) as usize;
                    acc += data[[iy, ix]].norm_sqr();
                }
            }
            out[[orow, ocol]] = acc * scale;
        }
    }
    Ok((out, p_pupil / p0))
}

/// The field just after the lens: a unit point source at offset `delta` from the lens centre (at distance
/// `g` behind it) through the ideal lens of `beam`, on an `n x n` grid of pitch `dx` centred on the lens.
/// The source's phase is referred to the gap (`k (r - g)`), its 1/r fall-off over the aperture dropped
/// (under 0.2 % at the paper's F-number).
pub fn source_field(beam: &Beam, lattice: f64, n: usize, dx: f64, delta: (f64, f64)) -> Result<Field> {
    let k = 2.0 * std::f64::consts::PI / beam.wavelength;
    let g = beam.gap;
    let lens = LensDesign {
        width: beam.width,
        shape: beam.aperture,
        focal_length: beam.focal_length,
        design_wavelength: beam.wavelength,
        model: PhaseModel::Ideal,
        lattice,
    };
    let mut field = lens.field(beam.wavelength, n, dx, None)?;
    let grid = field.grid;
    let (xs, ys) = (grid.xs(), grid.ys());
    for (r, &y) in ys.iter().enumerate() {
        for (c, &x) in xs.iter().enumerate() {
            let v = &mut field.data[[r, c]];
            if v.norm_sqr() > 0.0 {
                let (ax, ay) = (x - delta.0, y - delta.1);
                // The source's spherical wave, phase referred to the gap (r - g keeps it well conditioned).
                let dr = (ax * ax + ay * ay) / ((ax * ax + ay * ay + g * g).sqrt() + g);
                *v *= Complex64::from_polar(1.0, k * dr);
            }
        }
    }
    Ok(field)
}

/// The fast method's kernel: the wave image of the beam from the lens's own centre pixel, unclipped,
/// centred on its centroid. The kernel is scaled to carry all the power that reached the pupil plane (the
/// small part beyond the window is put back in proportion, reported as `window_fraction`).
pub fn wave_psf(beam: &Beam, lattice: f64, pitch: f64, par: Parallelism) -> Result<Psf> {
    let half = kernel_half(beam, pitch, 12.0);
    let (mut data, reached) = wave_beam(beam, lattice, pitch, PointSource { delta: (0.0, 0.0), pupil: None }, (0.0, 0.0), half, par)?;
    let sum: f64 = data.sum();
    let window_fraction = if reached > 0.0 { sum / reached } else { 0.0 };
    if sum > 0.0 {
        data.mapv_inplace(|v| v * reached / sum);
    }
    Ok(Psf {
        power: data.sum(),
        data,
        pitch,
        window_fraction,
        model: format!(
            "wave: point source through the ideal lens (f = {:.4e} m at {:.1} nm), angular spectrum to the pupil, eye phase, Fraunhofer",
            beam.focal_length,
            beam.wavelength * 1e9
        ),
    })
}

/// The geometric footprint blur: a square (or disc) of angular width `|m_f| w |beta|`, by exact area per
/// sample, summing to 1. A blur narrower than a sample is a single sample.
pub fn geometric_psf(beam: &Beam, pitch: f64) -> Psf {
    let b = beam.blur_width() / pitch; // in samples
    let half = (b / 2.0 * std::f64::consts::SQRT_2).ceil() as usize + 1;
    let data = match beam.aperture {
        Aperture::Circle if b > 1e-9 => {
            let side = 2 * half + 1;
            let mut data = Array2::from_shape_fn((side, side), |(r, c)| {
                let (x, y) = (c as f64 - half as f64, half as f64 - r as f64);
                disc_rect_area(b / 2.0, x - 0.5, x + 0.5, y - 0.5, y + 0.5)
            });
            let s: f64 = data.sum();
            data.mapv_inplace(|v| v / s);
            data
        }
        _ => box_kernel(b, half),
    };
    Psf { data, pitch, power: 1.0, window_fraction: 1.0, model: "geometric: the beam footprint's defocus blur, no diffraction".into() }
}

/// A centred square box `width` samples wide on `(2 half + 1)^2` samples, by exact overlap per sample,
/// summing to 1 (a single sample when narrower than 1e-9 of one).
pub(crate) fn box_kernel(width: f64, half: usize) -> Array2<f64> {
    let side = 2 * half + 1;
    let one = |i: f64| -> f64 {
        if width <= 1e-9 {
            return if i == 0.0 { 1.0 } else { 0.0 };
        }
        ((i + 0.5).min(width / 2.0) - (i - 0.5).max(-width / 2.0)).max(0.0)
    };
    let mut k = Array2::from_shape_fn((side, side), |(r, c)| one(r as f64 - half as f64) * one(c as f64 - half as f64));
    let s = k.sum();
    k.mapv_inplace(|v| v / s);
    k
}

/// A measured focal-plane PSF: intensity for collimated light at the design wavelength, image order, with
/// its sample pitch in metres.
#[derive(Clone, Debug, PartialEq)]
pub struct FocalPsf {
    /// Intensity, row 0 at the top; any units.
    pub data: Array2<f64>,
    /// Sample pitch in the focal plane, metres.
    pub pitch: f64,
    /// Where it came from (a file name), for messages.
    pub source: String,
    /// The share of the beam's power the kernel carries (None: 1, a measured image carries no efficiency).
    pub power: Option<f64>,
}

impl FocalPsf {
    /// Check the image: finite, non-negative, not all zero, a positive pitch.
    pub fn validate(&self) -> Result<()> {
        if !(self.pitch.is_finite() && self.pitch > 0.0) {
            return Err(Error::invalid(format!("{}: pitch", self.source), "a finite pitch > 0", format!("{} m", self.pitch)));
        }
        if let Some(((r, c), v)) = self.data.indexed_iter().find(|(_, v)| !v.is_finite() || **v < 0.0) {
            return Err(Error::invalid(self.source.clone(), "finite non-negative intensities", format!("{v} at row {r}, column {c}")));
        }
        if self.data.is_empty() || self.data.sum() <= 0.0 {
            return Err(Error::invalid(self.source.clone(), "an image with some light in it", ""));
        }
        Ok(())
    }
}

/// The kernel from a measured focal-plane PSF (model in the module docs). `design_focal_length` is the
/// lens's focal length at the wavelength the PSF was measured at.
pub fn measured_psf(beam: &Beam, focal: &FocalPsf, design_focal_length: f64, pitch: f64) -> Result<Psf> {
    focal.validate()?;
    let (h, w) = focal.data.dim();
    let s = 1.0 - beam.z_e * beam.vergence;
    // Focal-plane metres per retinal radian (signed: an eye focused between the array and the pupil, s < 0,
    // sees the spot inverted).
    let scale = design_focal_length / s;
    // Centre the measured spot on its intensity centroid (the beam's centroid is where the fast method puts it).
    let total = focal.data.sum();
    let (mut mr, mut mc) = (0.0, 0.0);
    for ((r, c), v) in focal.data.indexed_iter() {
        mr += r as f64 * v;
        mc += c as f64 * v;
    }
    let (mr, mc) = (mr / total, mc / total);
    // The kernel reaches the image edge farthest from the centroid (at most 256 samples each side).
    let reach = mr.max(h as f64 - 1.0 - mr).max(mc).max(w as f64 - 1.0 - mc) + 1.0;
    let half = ((reach * focal.pitch / scale.abs() / pitch).ceil() as usize + 1).min(256);
    let side = 2 * half + 1;
    let sub = 8;
    let bilinear = |r: f64, c: f64| -> f64 {
        if r < 0.0 || c < 0.0 || r > (h - 1) as f64 || c > (w - 1) as f64 {
            return 0.0;
        }
        let (r0, c0) = (r.floor() as usize, c.floor() as usize);
        let (r1, c1) = ((r0 + 1).min(h - 1), (c0 + 1).min(w - 1));
        let (fr, fc) = (r - r0 as f64, c - c0 as f64);
        let d = &focal.data;
        (1.0 - fr) * ((1.0 - fc) * d[[r0, c0]] + fc * d[[r0, c1]]) + fr * ((1.0 - fc) * d[[r1, c0]] + fc * d[[r1, c1]])
    };
    let mut core = Array2::zeros((side, side));
    for orow in 0..side {
        for ocol in 0..side {
            let mut acc = 0.0;
            for sy in 0..sub {
                for sx in 0..sub {
                    let qx = (ocol as f64 - half as f64 + (sx as f64 + 0.5) / sub as f64 - 0.5) * pitch;
                    let qy = (half as f64 - orow as f64 + (sy as f64 + 0.5) / sub as f64 - 0.5) * pitch;
                    // A ray off by theta lands -theta s from the centroid: x = -f q / s.
                    let (x, y) = (-qx * scale, -qy * scale);
                    acc += bilinear(mr - y / focal.pitch, mc + x / focal.pitch);
                }
            }
            core[[orow, ocol]] = acc / (sub * sub) as f64;
        }
    }
    // The share of the measured light the kernel window holds (a retinal sample covers this many image pixels).
    let pixels_per_sample = (pitch * scale.abs() / focal.pitch).powi(2);
    let window_fraction = (core.sum() * pixels_per_sample / total).min(1.0);
    let sum = core.sum();
    if sum.is_nan() || sum <= 0.0 {
        return Err(Error::invalid(
            focal.source.clone(),
            "a PSF image whose spot is resolved by the retina's sampling (it vanished when resampled)",
            "",
        ));
    }
    core.mapv_inplace(|v| v / sum);
    let blur = geometric_psf(beam, pitch);
    let mut data = convolve2d(core.view(), blur.data.view(), ConvMode::Full, Parallelism::Sequential)?;
    data.mapv_inplace(|v| v.max(0.0));
    let s2 = data.sum();
    let power = focal.power.unwrap_or(1.0);
    data.mapv_inplace(|v| v / s2 * power);
    Ok(Psf {
        data,
        pitch,
        power,
        window_fraction,
        model: format!(
            "measured ({}): focal-plane PSF resampled at x = f q / (1 - z_e A), convolved with the footprint's geometric defocus blur ({:.3e} rad)",
            focal.source,
            beam.blur_width()
        ),
    })
}
