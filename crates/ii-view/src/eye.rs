//! The eye (or camera), the view it takes, the retina's sampling, and the paraxial geometry of one lens's
//! beams as that eye sees them.
//!
//! **The view angle.** The paper's "-1, 0, +1 deg" views are defined here as a rotation of the eye about
//! the y axis through the centre of the lens array: the pupil centre sits at `(d sin a, 0, d cos a)` for eye
//! relief `d` and view angle `a`, and the eye looks at the array centre. A positive angle moves the eye to +x.
//! (Rotating about the pupil instead would change no relative position: no parallax.) The pupil is taken in
//! the plane `z = d cos a`, perpendicular to z (its 1 deg tilt shortens it by cos a, 1.5e-4, ignored).
//!
//! **The retina.** An ideal eye or thin-lens camera: what it records at retinal coordinate `q` is the
//! light arriving along viewing direction `q` (tangents; x right, y up, as the viewer sees it), refocused
//! from the plane it accommodates to. The retina is sampled on an FFT-aligned square grid in the camera's
//! own angles `psi` (sample `j` at `(j - n/2) dq`, row 0 at the top, largest `psi_y`); the world tangent
//! of a sample is `(tan(psi_x - a), tan(psi_y))`. A reduced eye and a thin-lens camera record the same
//! angular image (they differ only in the retinal distance that converts angle to millimetres).
//!
//! **The accommodation.** The eye accommodates to the signed plane `z_acc < z_e` (the same z as scene
//! layers): its vergence is `A = 1 / (z_e - z_acc)` dioptres (0 at infinity). A ray crossing the pupil at
//! `u` with viewing tangent `t` lands at `q = t + (u - E) A` (the thin-lens ray transfer, exact for an
//! ideal lens in tangent form).

use crate::{Error, Result};
use ii_render::system::{Aperture, System};

/// An eye or camera looking at the display.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eye {
    /// Distance from the array centre to the pupil centre, metres.
    pub relief: f64,
    /// Entrance-pupil diameter, metres.
    pub pupil_diameter: f64,
    /// Signed z of the accommodated plane, metres; `f64::NEG_INFINITY` for a relaxed eye.
    pub accommodation_z: f64,
    /// Rotation about the y axis through the array centre, radians (positive moves the eye to +x).
    pub view_angle: f64,
}

impl Eye {
    /// The system's eye (relief and pupil from the system file), accommodated to `accommodation_z`,
    /// looking along the axis.
    pub fn of_system(sys: &System, accommodation_z: f64) -> Self {
        Eye { relief: sys.eye_relief, pupil_diameter: sys.pupil_diameter, accommodation_z, view_angle: 0.0 }
    }

    /// The same eye at another view angle.
    pub fn at_angle(mut self, view_angle: f64) -> Self {
        self.view_angle = view_angle;
        self
    }

    /// Check every parameter, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        if !(self.relief.is_finite() && self.relief > 0.0) {
            return Err(Error::invalid("eye relief", "a finite length > 0", format!("{} m", self.relief)));
        }
        if !(self.pupil_diameter.is_finite() && self.pupil_diameter > 0.0) {
            return Err(Error::invalid("pupil diameter", "a finite length > 0", format!("{} m", self.pupil_diameter)));
        }
        if !(self.view_angle.is_finite() && self.view_angle.abs() < std::f64::consts::FRAC_PI_4) {
            return Err(Error::invalid("view angle", "a finite angle within +-45 deg", format!("{} rad", self.view_angle)));
        }
        let z = self.accommodation_z;
        if z.is_nan() || z == f64::INFINITY || z >= self.pupil_z() {
            return Err(Error::invalid(
                "accommodation",
                format!("a plane in front of the eye (z < {:.4e} m, or -inf for a relaxed eye), got {z:.4e} m", self.pupil_z()),
                "",
            ));
        }
        Ok(())
    }

    /// The pupil centre `(d sin a, 0, d cos a)`.
    pub fn pupil_centre(&self) -> (f64, f64, f64) {
        (self.relief * self.view_angle.sin(), 0.0, self.relief * self.view_angle.cos())
    }

    /// z of the pupil plane.
    pub fn pupil_z(&self) -> f64 {
        self.relief * self.view_angle.cos()
    }

    /// Accommodation vergence `A = 1 / (z_e - z_acc)`, dioptres (1/m); 0 for a relaxed eye.
    pub fn vergence(&self) -> f64 {
        if self.accommodation_z == f64::NEG_INFINITY { 0.0 } else { 1.0 / (self.pupil_z() - self.accommodation_z) }
    }

    /// Pupil radius.
    pub fn pupil_radius(&self) -> f64 {
        self.pupil_diameter / 2.0
    }
}

/// The retina's sampling: `n x n` samples of pitch `pitch` radians in the camera's angles, FFT-aligned
/// (sample `j` at `(j - n/2) pitch` in x; row `r` at `(n/2 - r) pitch` in y, row 0 at the top).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Retina {
    /// Samples per side.
    pub n: usize,
    /// Angular pitch, radians.
    pub pitch: f64,
}

impl Retina {
    /// `n` samples spanning `field` radians (the default: the system's field of view with 20 % margin each
    /// side, so the vignetted fringe and the first repeated images of neighbouring lenses are visible).
    pub fn spanning(n: usize, field: f64) -> Result<Self> {
        let r = Retina { n, pitch: field / n as f64 };
        r.validate()?;
        Ok(r)
    }

    /// The default retina for a system: 512 samples over 1.4 times the field of view.
    pub fn default_for(sys: &System) -> Result<Self> {
        Self::spanning(512, 1.4 * sys.field_of_view().x_rad)
    }

    /// Check the sampling.
    pub fn validate(&self) -> Result<()> {
        if !(2..=8192).contains(&self.n) {
            return Err(Error::invalid("retina samples", "2 to 8192 per side", format!("{}", self.n)));
        }
        if !(self.pitch.is_finite() && self.pitch > 0.0 && self.pitch * self.n as f64 <= 1.0) {
            return Err(Error::invalid("retina pitch", "a finite angle > 0 with the field under 1 rad", format!("{} rad", self.pitch)));
        }
        Ok(())
    }

    /// Camera angle of column `j`.
    pub fn psi_x(&self, j: usize) -> f64 {
        (j as f64 - (self.n / 2) as f64) * self.pitch
    }

    /// Camera angle of row `r` (row 0 at the top).
    pub fn psi_y(&self, r: usize) -> f64 {
        ((self.n / 2) as f64 - r as f64) * self.pitch
    }

    /// Half the field spanned, radians.
    pub fn half_field(&self) -> f64 {
        self.n as f64 * self.pitch / 2.0
    }
}

/// The paraxial beam of one lens, at one wavelength, as one eye sees it (every pixel's beam through a lens is
/// the same shape; only its position depends on the pixel).
///
/// A thin lens of focal length `f` at gap `g` images the panel onto the central depth plane at `1/z_c =
/// 1/f - 1/g =: w_c`. The beam a pixel at offset `delta` from the lens centre `c` sends through the aperture
/// crosses the pupil plane in a footprint of the aperture's shape scaled by `m_f = 1 - z_e w_c` about
/// `u_c = c - z_e delta / g`; its rays land on the retina at `q = q_c + (u - u_c) beta` with centroid
/// `q_c = kappa delta + (c - E) A`, `kappa = (1 - z_e A) / g`, and defocus `beta = A + w_c / m_f` (zero when the
/// eye accommodates to the central depth plane). Retinal irradiance of a pixel of radiance L is
/// `L w^2 / (1 - z_e A)^2 x (clipped footprint fraction) / (pi R^2)`: 1 for a uniform source filling the
/// pupil. These are the first-order (Gaussian) optics of the lens and the eye; their validity is checked
/// against the exact ray-sampled eye ([`crate::reference`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Beam {
    /// Wavelength, metres.
    pub wavelength: f64,
    /// First-order focal length at this wavelength, metres.
    pub focal_length: f64,
    /// Panel-to-array gap, metres.
    pub gap: f64,
    /// Aperture shape.
    pub aperture: Aperture,
    /// Metasurface lattice of the lens (the cell the wave kernels sample on), metres.
    pub lattice: f64,
    /// Aperture width (square side or circle diameter), metres.
    pub width: f64,
    /// Pupil-plane z, metres.
    pub z_e: f64,
    /// Accommodation vergence, 1/m.
    pub vergence: f64,
    /// Vergence of the central depth plane as seen from the lens, `1/f - 1/g`, 1/m.
    pub w_c: f64,
    /// Footprint scale at the pupil, `1 - z_e w_c`.
    pub m_f: f64,
    /// Retinal tangent per metre of pixel offset, `(1 - z_e A) / g`.
    pub kappa: f64,
    /// Defocus of each beam against the accommodation, `A + w_c / m_f`, 1/m.
    pub beta: f64,
}

impl Beam {
    /// The beam of `sys`'s lenses at `wavelength`, for `eye`; the focal length at `wavelength` is the
    /// system's dispersion model's (`f lambda_d / lambda` for a metalens).
    pub fn new(sys: &System, eye: &Eye, wavelength: f64) -> Result<Self> {
        eye.validate()?;
        if !(wavelength.is_finite() && wavelength > 0.0) {
            return Err(Error::invalid("wavelength", "a finite length > 0", format!("{wavelength} m")));
        }
        let f = sys.focal_length_at(wavelength);
        let g = sys.gap;
        let z_e = eye.pupil_z();
        let a = eye.vergence();
        let w_c = 1.0 / f - 1.0 / g;
        let m_f = 1.0 - z_e * w_c;
        if m_f.abs() < 1e-6 {
            return Err(Error::invalid(
                "eye relief",
                format!(
                    "a pupil away from the central depth plane (it is the image plane of the panel at {:.4e} m, where each beam focuses to a point)",
                    1.0 / w_c
                ),
                "",
            ));
        }
        if (1.0 - z_e * a).abs() < 1e-3 {
            return Err(Error::invalid(
                "accommodation",
                format!(
                    "a plane away from the lens array (accommodated at z = {:.4e} m, the eye would see each lens as a uniform patch and no image)",
                    eye.accommodation_z
                ),
                "",
            ));
        }
        let kappa = (1.0 - z_e * a) / g;
        Ok(Beam {
            wavelength,
            focal_length: f,
            gap: g,
            aperture: sys.aperture,
            lattice: sys.lattice,
            width: sys.aperture_width,
            z_e,
            vergence: a,
            w_c,
            m_f,
            kappa,
            beta: a + w_c / m_f,
        })
    }

    /// Side (square) or diameter (circle) of the footprint at the pupil.
    pub fn footprint_width(&self) -> f64 {
        self.m_f.abs() * self.width
    }

    /// Geometric angular width of one beam's defocus blur, `|m_f| w |beta|`, radians.
    pub fn blur_width(&self) -> f64 {
        self.footprint_width() * self.beta.abs()
    }

    /// Angular width of the footprint's diffraction, `lambda / (|m_f| w)`, radians (first zero, square).
    pub fn diffraction_width(&self) -> f64 {
        self.wavelength / self.footprint_width()
    }

    /// Area of the aperture.
    pub fn aperture_area(&self) -> f64 {
        match self.aperture {
            Aperture::Square => self.width * self.width,
            Aperture::Circle => std::f64::consts::PI * self.width * self.width / 4.0,
        }
    }

    /// Retinal irradiance per unit pixel radiance of an unclipped beam, relative to a uniform source filling
    /// the pupil: `area / (1 - z_e A)^2 / (pi R^2)`.
    pub fn gain(&self, pupil_radius: f64) -> f64 {
        let s = 1.0 - self.z_e * self.vergence;
        self.aperture_area() / (s * s) / (std::f64::consts::PI * pupil_radius * pupil_radius)
    }

    /// Fraction of the footprint centred `(ux, uy)` from the pupil centre that lies inside the pupil of
    /// radius `r` (exact areas: the disc against a square or a disc).
    pub fn clip_fraction(&self, ux: f64, uy: f64, r: f64) -> f64 {
        match self.aperture {
            Aperture::Square => self.square_clip(ux, uy, r, |h| disc_rect_area(r, ux - h, ux + h, uy - h, uy + h)),
            Aperture::Circle => {
                let h = self.footprint_width() / 2.0;
                disc_disc_area(r, h, (ux * ux + uy * uy).sqrt()) / (std::f64::consts::PI * h * h)
            }
        }
    }

    /// [`Beam::clip_fraction`] with the footprint's edges precomputed (`x` for `ux -+ h`, `y` for `uy -+ h`;
    /// the same value, bit for bit: tested).
    pub fn clip_fraction_edges(&self, ux: f64, uy: f64, r: f64, x: &[DiscEdge; 2], y: &[DiscEdge; 2]) -> f64 {
        match self.aperture {
            Aperture::Square => self.square_clip(ux, uy, r, |_| disc_rect_area_edges(r, &x[0], &x[1], &y[0], &y[1])),
            Aperture::Circle => self.clip_fraction(ux, uy, r),
        }
    }

    /// The square footprint's clip fraction: wholly inside or outside the pupil by its half-diagonal, else
    /// `area(h)` (the footprint's area inside the pupil, `h` its half-width) over the footprint's.
    fn square_clip(&self, ux: f64, uy: f64, r: f64, area: impl FnOnce(f64) -> f64) -> f64 {
        let h = self.footprint_width() / 2.0;
        let d2 = ux * ux + uy * uy;
        let inner = r - h * std::f64::consts::SQRT_2;
        if inner > 0.0 && d2 <= inner * inner {
            return 1.0;
        }
        let outer = r + h * std::f64::consts::SQRT_2;
        if d2 >= outer * outer {
            return 0.0;
        }
        area(h) / (4.0 * h * h)
    }

    /// The edges [`Beam::clip_fraction_edges`] takes for a footprint centred at `u` on one axis.
    pub fn footprint_edges(&self, u: f64, r: f64) -> [DiscEdge; 2] {
        let h = self.footprint_width() / 2.0;
        [DiscEdge::new(r, u - h), DiscEdge::new(r, u + h)]
    }
}

/// `int_0^s sqrt(r^2 - t^2) dt` for `|s| <= r`.
fn half_chord_integral(r: f64, s: f64) -> f64 {
    let s = s.clamp(-r, r);
    0.5 * (s * (r * r - s * s).max(0.0).sqrt() + r * r * (s / r).asin())
}

/// Area of `{x <= x1, y <= y1}` inside the disc of radius `r` centred at the origin.
fn disc_quadrant(r: f64, x1: f64, y1: f64) -> f64 {
    if y1 <= -r || x1 <= -r {
        return 0.0;
    }
    let xc = x1.min(r);
    let h = |a: f64, b: f64| half_chord_integral(r, b) - half_chord_integral(r, a);
    if y1 >= r {
        return 2.0 * h(-r, xc);
    }
    // For |s| < s* the chord at abscissa s crosses y = y1 and contributes y1 + h(s); outside it contributes the
    // whole chord 2 h(s) when y1 >= 0 and nothing when y1 < 0.
    let s_star = (r * r - y1 * y1).sqrt();
    let mut area = 0.0;
    let seg = |a: f64, b: f64| -> (f64, f64) { (a, b.min(xc)) };
    let (a, b) = seg(-r, -s_star);
    if b > a && y1 >= 0.0 {
        area += 2.0 * h(a, b);
    }
    let (a, b) = seg(-s_star, s_star);
    if b > a {
        area += y1 * (b - a) + h(a, b);
    }
    let (a, b) = seg(s_star, r);
    if b > a && y1 >= 0.0 {
        area += 2.0 * h(a, b);
    }
    area
}

/// One edge of a rectangle against the disc of radius `r`: what [`disc_quadrant`] needs of the edge, computed once
/// for every rectangle that shares it. The mapping's rectangles are the beam footprints, whose x edges depend
/// on a retinal column and whose y edges on a row: with these, a footprint's clipped area costs no
/// transcendental function ([`disc_rect_area_edges`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiscEdge {
    /// The edge's coordinate.
    pub v: f64,
    /// As an x edge: `H(min(v, r))`, `H` the half-chord integral.
    h_min: f64,
    /// As a y edge: the half-chord `s* = sqrt(r^2 - v^2)` (0 outside the disc) and `H(s*)`.
    s_star: f64,
    h_s: f64,
    /// `H(-r)`, the same for every edge of the disc: kept here so that no area computes it again.
    h_neg_r: f64,
}

impl DiscEdge {
    /// The edge at `v` of the disc of radius `r`.
    pub fn new(r: f64, v: f64) -> Self {
        let s_star = (r * r - v * v).max(0.0).sqrt();
        DiscEdge {
            v,
            h_min: half_chord_integral(r, v.min(r)),
            s_star,
            h_s: half_chord_integral(r, s_star),
            h_neg_r: half_chord_integral(r, -r),
        }
    }
}

/// [`disc_quadrant`] from precomputed edges (the same terms; `H` is odd, so `H(-s*) = -H(s*)`).
fn disc_quadrant_edges(r: f64, h_neg_r: f64, x: &DiscEdge, y: &DiscEdge) -> f64 {
    let (x1, y1) = (x.v, y.v);
    if y1 <= -r || x1 <= -r {
        return 0.0;
    }
    let (xc, h_xc) = (x1.min(r), x.h_min);
    if y1 >= r {
        return 2.0 * (h_xc - h_neg_r);
    }
    let (s, h_s) = (y.s_star, y.h_s);
    let mut area = 0.0;
    // [-r, -s*] (clipped at xc), whole chords when y1 >= 0.
    let b = (-s).min(xc);
    if b > -r && y1 >= 0.0 {
        let h_b = if -s <= xc { -h_s } else { h_xc };
        area += 2.0 * (h_b - h_neg_r);
    }
    // [-s*, s*]: the chord below y1.
    let b = s.min(xc);
    if b > -s {
        let h_b = if s <= xc { h_s } else { h_xc };
        area += y1 * (b + s) + (h_b + h_s);
    }
    // [s*, r]: whole chords when y1 >= 0.
    if xc > s && y1 >= 0.0 {
        area += 2.0 * (h_xc - h_s);
    }
    area
}

/// [`disc_rect_area`] of the rectangle `[x0, x1] x [y0, y1]` from its edges' [`DiscEdge`]s (equal to it to
/// rounding: tested against it).
pub fn disc_rect_area_edges(r: f64, x0: &DiscEdge, x1: &DiscEdge, y0: &DiscEdge, y1: &DiscEdge) -> f64 {
    let q = |x: &DiscEdge, y: &DiscEdge| disc_quadrant_edges(r, x0.h_neg_r, x, y);
    (q(x1, y1) - q(x0, y1) - q(x1, y0) + q(x0, y0)).max(0.0)
}

/// Area of the rectangle `[x0, x1] x [y0, y1]` inside the disc of radius `r` centred at the origin (exact).
pub fn disc_rect_area(r: f64, x0: f64, x1: f64, y0: f64, y1: f64) -> f64 {
    (disc_quadrant(r, x1, y1) - disc_quadrant(r, x0, y1) - disc_quadrant(r, x1, y0) + disc_quadrant(r, x0, y0)).max(0.0)
}

/// Area of the intersection of two discs of radii `r1`, `r2` whose centres are `d` apart (exact).
pub fn disc_disc_area(r1: f64, r2: f64, d: f64) -> f64 {
    use std::f64::consts::PI;
    if d >= r1 + r2 {
        return 0.0;
    }
    if d <= (r1 - r2).abs() {
        let r = r1.min(r2);
        return PI * r * r;
    }
    let a1 = ((d * d + r1 * r1 - r2 * r2) / (2.0 * d * r1)).clamp(-1.0, 1.0).acos();
    let a2 = ((d * d + r2 * r2 - r1 * r1) / (2.0 * d * r2)).clamp(-1.0, 1.0).acos();
    let k = ((-d + r1 + r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2)).max(0.0).sqrt();
    r1 * r1 * a1 + r2 * r2 * a2 - 0.5 * k
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The precomputed-edge area is the direct one, bit for bit, over rectangles inside, across and outside
    /// the disc (the same terms in the same order).
    #[test]
    fn the_edge_area_equals_the_direct_area() {
        let r = 1.7;
        let vals: Vec<f64> = (0..41).map(|i| -2.2 + 4.4 * i as f64 / 40.0).chain([-r, r, 0.0, -1e-300]).collect();
        let mut n = 0;
        for &x0 in &vals {
            for &w in &[0.05, 0.6, 2.5] {
                for &y0 in &vals {
                    let (x1, y1) = (x0 + w, y0 + 0.7 * w);
                    let e = |v: f64| DiscEdge::new(r, v);
                    let fast = disc_rect_area_edges(r, &e(x0), &e(x1), &e(y0), &e(y1));
                    assert_eq!(fast.to_bits(), disc_rect_area(r, x0, x1, y0, y1).to_bits(), "[{x0}, {x1}] x [{y0}, {y1}]");
                    n += 1;
                }
            }
        }
        assert!(n > 5000);
    }

    /// The closed-form areas against a fine midpoint count, whose error is at most the boundary's length
    /// (under 10 here) times half a cell.
    #[test]
    fn overlap_areas_match_counting() {
        let n = 3000;
        let count = |inside: &dyn Fn(f64, f64) -> bool, lo: f64, hi: f64| {
            let h = (hi - lo) / n as f64;
            let mut k = 0usize;
            for i in 0..n {
                for j in 0..n {
                    if inside(lo + (i as f64 + 0.5) * h, lo + (j as f64 + 0.5) * h) {
                        k += 1;
                    }
                }
            }
            k as f64 * h * h
        };
        let r = 1.0;
        for &(x0, x1, y0, y1) in
            &[(-0.3, 0.4, -0.2, 0.9), (0.5, 1.5, -1.5, -0.4), (-2.0, 2.0, -2.0, 2.0), (-0.9, -0.1, 0.2, 0.3), (0.8, 1.2, 0.5, 0.9)]
        {
            let exact = disc_rect_area(r, x0, x1, y0, y1);
            let counted = count(&|x, y| x * x + y * y < r * r && x > x0 && x < x1 && y > y0 && y < y1, -2.0, 2.0);
            assert!((exact - counted).abs() < 5.0 * 4.0 / n as f64, "rect {x0} {x1} {y0} {y1}: {exact} vs {counted}");
        }
        for &(r2, d) in &[(0.5, 0.9), (0.3, 0.2), (1.5, 1.0), (0.4, 1.5)] {
            let exact = disc_disc_area(1.0, r2, d);
            let counted = count(&|x, y| x * x + y * y < 1.0 && (x - d) * (x - d) + y * y < r2 * r2, -2.0, 3.0);
            assert!((exact - counted).abs() < 5.0 * 5.0 / n as f64, "discs {r2} {d}: {exact} vs {counted}");
        }
    }
}
