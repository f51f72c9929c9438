//! Resolution of the display as an eye sees it: the paper's ring target (Fig. 5a), the through-focus
//! modulation of a grating (a proxy for the accommodation response), and the eyebox against the lens
//! F-number (the paper's Sec. S6).
//!
//! - **Rings.** Concentric rings one `width` wide, alternately bright and dark, out to `pairs` pairs around
//!   a bright central disc (the paper's target: 8 pairs, 33 voxels across, 14.2 mm at 355 mm). A pair is
//!   resolved when the azimuthally averaged retinal profile's Michelson modulation between its dark and
//!   bright ring centres is at least [`RESOLVED_MODULATION`]; the resolved voxels are `1 + 4 k` for the first
//!   `k` resolved pairs. Their PPD (voxels over the angle they span) is one over the ring's angular width
//!   whenever any pair is resolved: the measurement is which widths resolve, so the limit comes from a sweep
//!   of widths (`metaii resolution`'s `limit_ppd`).
//! - **Through focus.** A sinusoidal grating layer at depth z, of fixed angular frequency at the eye; its
//!   retinal modulation (the fundamental's amplitude over the mean, in the central band of the field) as the
//!   accommodation sweeps. Where it peaks is where a grating drives accommodation: at the layer if the
//!   display forms the voxel, nearer the central depth plane if it does not (the accommodation shift of
//!   integral-imaging near-eye displays).
//! - **Eyebox.** The first-order eyebox `p d / g - (M - 1) p` against the F-number `f / p` (the gap set by the
//!   lens equation to keep the central depth plane), and the simulated one: the range of pupil positions from
//!   which a white panel is seen with less than [`MAX_CROSSTALK`] of its light from neighbouring elemental
//!   images and at least `1 - MAX_CROSSTALK` of the light the centred eye gets from the lenses' own ones
//!   (the first-order eyebox asks both of each lens's chief ray: its own image, and not off the panel).
//! - **Depth of field.** The same grating moved through depth with the eye accommodated on it
//!   ([`in_focus_scan`]): the depth range over which its modulation stays at or above a threshold
//!   ([`depth_range`]). The display forms a voxel off its central depth plane from several lenses' beams, each
//!   still focused on that plane, so the modulation falls with the dioptric distance from it. The scan keeps
//!   each depth's [`Fundamental`], which is linear in the image: the modulation of any mixture of
//!   polarisations ([`crate::multiplex`]) follows from its parts' scans without imaging it again.

use crate::eye::{Eye, Retina};
use crate::focus::render_eia;
use crate::image::{RetinalImage, ViewOptions, Viewer};
use crate::multiplex::{Multiplexed, Part};
use crate::{Error, Result};
use ii_render::scene::Layer;
use ii_render::system::System;
use ndarray::Array2;

/// Modulation at which a ring pair counts as resolved (0.1, a common visual threshold for gratings).
pub const RESOLVED_MODULATION: f64 = 0.1;

/// Crosstalk share below which a pupil position counts as inside the simulated eyebox.
pub const MAX_CROSSTALK: f64 = 0.05;

/// The ring target as a layer at depth `z` with the system's auto voxel pitch, in green.
pub fn ring_layer(sys: &System, z: f64, width: f64, pairs: usize) -> Result<Layer> {
    let pitch = sys.voxel_pitch(z);
    let radius = (2 * pairs) as f64 * width + width / 2.0;
    let n = ((2.0 * radius * 1.1) / pitch).ceil() as usize + 2;
    let rgb = (0..n * n)
        .map(|i| {
            let (r, c) = (i / n, i % n);
            let (x, y) = ((c as f64 + 0.5 - n as f64 / 2.0) * pitch, (n as f64 / 2.0 - r as f64 - 0.5) * pitch);
            let rho = x.hypot(y);
            let k = (rho / width + 0.5).floor() as usize;
            if rho <= radius && k.is_multiple_of(2) { [0, 255, 0] } else { [0, 0, 0] }
        })
        .collect();
    Ok(Layer::new(z, pitch, n, n, rgb, "rings")?)
}

/// Azimuthal mean of `img` about the retina's centre, in bins of one sample: `(radius_rad, mean)`.
pub fn radial_profile(img: &Array2<f64>, retina: &Retina, centre: (f64, f64)) -> Vec<(f64, f64)> {
    let nb = retina.n / 2;
    let (mut sum, mut cnt) = (vec![0.0; nb], vec![0usize; nb]);
    for ((r, c), &v) in img.indexed_iter() {
        let rho = (retina.psi_x(c) - centre.0).hypot(retina.psi_y(r) - centre.1) / retina.pitch;
        let b = (rho + 0.5).floor() as usize;
        if b < nb {
            sum[b] += v;
            cnt[b] += 1;
        }
    }
    (0..nb).filter(|&b| cnt[b] > 0).map(|b| (b as f64 * retina.pitch, sum[b] / cnt[b] as f64)).collect()
}

fn interp(profile: &[(f64, f64)], x: f64) -> f64 {
    match profile.iter().position(|p| p.0 >= x) {
        Some(0) => profile[0].1,
        Some(i) => {
            let (a, b) = (profile[i - 1], profile[i]);
            a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0)
        }
        None => profile.last().map_or(0.0, |p| p.1),
    }
}

/// What the ring target gives.
#[derive(Clone, Debug)]
pub struct RingResult {
    /// Angular width of one ring as seen from the pupil centre, radians.
    pub ring_rad: f64,
    /// Modulation of each pair, from the centre out.
    pub modulation: Vec<f64>,
    /// Pairs resolved from the centre out (consecutive).
    pub resolved_pairs: usize,
    /// Voxels across the resolved part, `1 + 4 k`.
    pub resolved_voxels: usize,
    /// Resolved voxels per degree of the angle they span.
    pub ppd: f64,
    /// The retinal image (luminance).
    pub image: Array2<f64>,
}

/// Image the ring target at depth `z` (accommodated there, on axis) and count the resolved rings.
pub fn rings(sys: &System, z: f64, width: f64, pairs: usize, opts: &ViewOptions) -> Result<RingResult> {
    if !(width.is_finite() && width > 0.0) || pairs == 0 {
        return Err(Error::invalid("rings", "a ring width > 0 and at least one pair", ""));
    }
    let layer = ring_layer(sys, z, width, pairs)?;
    let eia = render_eia(sys, vec![layer])?;
    let eye = Eye::of_system(sys, z);
    let image = Viewer::new(sys, &eye, opts)?.image(&eia)?.luminance();
    let distance = eye.pupil_z() - z;
    let ring_rad = width / distance;
    let profile = radial_profile(&image, &opts.retina, (0.0, 0.0));
    let modulation: Vec<f64> = (1..=pairs)
        .map(|k| {
            let dark = interp(&profile, (2 * k - 1) as f64 * ring_rad);
            let bright = interp(&profile, (2 * k) as f64 * ring_rad);
            if bright + dark > 0.0 { (bright - dark) / (bright + dark) } else { 0.0 }
        })
        .collect();
    let resolved_pairs = modulation.iter().take_while(|&&m| m >= RESOLVED_MODULATION).count();
    let resolved_voxels = 1 + 4 * resolved_pairs;
    let ppd = if resolved_pairs > 0 { resolved_voxels as f64 / (resolved_voxels as f64 * ring_rad).to_degrees() } else { 0.0 };
    Ok(RingResult { ring_rad, modulation, resolved_pairs, resolved_voxels, ppd, image })
}

/// A sinusoidal grating along x at depth `z` whose period subtends `1 / freq` radians from the eye on axis.
pub fn grating_layer(sys: &System, z: f64, freq: f64, half_field: f64) -> Result<Layer> {
    let pitch = sys.voxel_pitch(z);
    let distance = sys.eye_relief - z;
    let period = distance / freq;
    let n = ((2.0 * half_field * distance * 1.2) / pitch).ceil() as usize + 2;
    let rgb = (0..n * n)
        .map(|i| {
            let c = i % n;
            let x = (c as f64 + 0.5 - n as f64 / 2.0) * pitch;
            let v = 128.0 + 127.0 * (2.0 * std::f64::consts::PI * x / period).cos();
            [0, v.round() as u8, 0]
        })
        .collect();
    Ok(Layer::new(z, pitch, n, n, rgb, "grating")?)
}

/// The sums behind [`modulation_at`]: the fundamental's sine and cosine sums and the plain sum of the image
/// over the central band, and the samples summed. They are linear in the image, so the fundamental of a
/// weighted sum of images is the same weighted sum of theirs ([`Fundamental::mix`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fundamental {
    /// `sum v sin(2 pi freq psi_x)`.
    pub sin: f64,
    /// `sum v cos(2 pi freq psi_x)`.
    pub cos: f64,
    /// `sum v`.
    pub sum: f64,
    /// Samples summed.
    pub samples: usize,
}

impl Fundamental {
    /// The sums of `img` at `freq` cycles/rad along x over the central band (the middle half of the field, cut to
    /// whole periods so the fundamental is orthogonal to the mean); `None` when not one period fits or the image
    /// is not the retina's.
    pub fn of(img: &Array2<f64>, retina: &Retina, freq: f64) -> Option<Self> {
        let n = retina.n;
        if !(freq.is_finite() && freq * (n / 2) as f64 * retina.pitch >= 1.0) || img.dim() != (n, n) {
            return None;
        }
        let (lo, hi) = (n / 4, 3 * n / 4);
        let span = (hi - lo) as f64 * retina.pitch;
        let periods = (span * freq).floor().max(1.0);
        let hi = lo + ((periods / freq) / retina.pitch).round() as usize;
        let (mut s, mut c, mut m, mut k) = (0.0, 0.0, 0.0, 0usize);
        for r in n / 4..3 * n / 4 {
            for j in lo..hi.min(n) {
                let v = img[[r, j]];
                let ph = 2.0 * std::f64::consts::PI * freq * retina.psi_x(j);
                s += v * ph.sin();
                c += v * ph.cos();
                m += v;
                k += 1;
            }
        }
        Some(Fundamental { sin: s, cos: c, sum: m, samples: k })
    }

    /// The modulation: the fundamental's amplitude over the mean (0 for an image without light).
    pub fn modulation(&self) -> f64 {
        let (s, c, m, k) = (self.sin, self.cos, self.sum, self.samples as f64);
        if m <= 0.0 { 0.0 } else { 2.0 * s.hypot(c) / k / (m / k) }
    }

    /// The modulation in phase with a grating `cos(2 pi freq psi_x)` (peak on the axis): `2 cos / sum`, negative
    /// where the image is contrast reversed (0 for an image without light).
    pub fn signed_modulation(&self) -> f64 {
        if self.sum <= 0.0 { 0.0 } else { 2.0 * self.cos / self.sum }
    }

    /// `sum_k w_k F_k` for fundamentals over the same samples (`None` for none, or for different samples).
    pub fn mix(parts: &[(Fundamental, f64)]) -> Option<Self> {
        let samples = parts.first()?.0.samples;
        if parts.iter().any(|(f, _)| f.samples != samples) {
            return None;
        }
        let (mut sin, mut cos, mut sum) = (0.0, 0.0, 0.0);
        for (f, w) in parts {
            sin += w * f.sin;
            cos += w * f.cos;
            sum += w * f.sum;
        }
        Some(Fundamental { sin, cos, sum, samples })
    }
}

/// Modulation of the fundamental at `freq` cycles/rad along x over the central band of `img`
/// (the middle half of the field), relative to the mean ([`Fundamental`]; NaN when not one period fits).
pub fn modulation_at(img: &Array2<f64>, retina: &Retina, freq: f64) -> f64 {
    Fundamental::of(img, retina, freq).map_or(f64::NAN, |f| f.modulation())
}

/// The modulation of the grating layers themselves (`128 +- 127` of 255): scans report the retinal modulation
/// over it.
pub const GRATING_MODULATION: f64 = 127.0 / 128.0;

/// A retinal image's unnormalised luminance, `sum_ch data_ch white_ch`: the irradiance in the units the parts
/// of a mixture share (normalised images of two focal lengths do not).
pub fn irradiance(img: &RetinalImage) -> Array2<f64> {
    let (_, rows, cols) = img.data.dim();
    let mut out = Array2::zeros((rows, cols));
    for ch in 0..3 {
        let w = img.white_peak[ch];
        if w > 0.0 {
            out.zip_mut_with(&img.data.index_axis(ndarray::Axis(0), ch), |o, &v| *o += w * v);
        }
    }
    out
}

/// The grating of `freq` cycles/rad at each vergence `a` of `vergences` (dioptres from the eye, > 0: depth
/// `z = d - 1 / a`), seen by the on-axis eye accommodated on it through the (multiplexed) array of `parts`:
/// the [`Fundamental`] of each image's [`irradiance`].
pub fn in_focus_scan(parts: &[Part], freq: f64, vergences: &[f64]) -> Result<Vec<Fundamental>> {
    crate::multiplex::check_parts(parts)?;
    let (sys, opts) = (&parts[0].system, &parts[0].options);
    if !(freq.is_finite() && freq * opts.retina.half_field() >= 1.0) {
        return Err(Error::invalid(
            "grating frequency",
            format!("at least one period over the central half of the field (>= {:.3e} cycles/rad)", 1.0 / opts.retina.half_field()),
            format!("{freq}"),
        ));
    }
    vergences
        .iter()
        .map(|&a| {
            if !(a.is_finite() && a > 1.0 / (sys.eye_relief * 1e3) && 1.0 / a > sys.eye_relief) {
                return Err(Error::invalid("vergence", "a depth behind the array (0 < 1 / a - d < 1000 d)", format!("{a} D")));
            }
            let z = sys.eye_relief - 1.0 / a;
            let eia = render_eia(sys, vec![grating_layer(sys, z, freq, opts.retina.half_field())?])?;
            let img = Multiplexed::new(parts, &Eye::of_system(sys, z))?.image(&eia)?;
            Fundamental::of(&irradiance(&img), &opts.retina, freq).ok_or_else(|| Error::invalid("retina", "a retina the grating fits", ""))
        })
        .collect()
}

/// A depth range in vergence (dioptres from the eye): where a modulation curve stays at or above a threshold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthRange {
    /// The smaller vergence (the far end), dioptres.
    pub far_vergence: f64,
    /// The larger vergence (the near end), dioptres.
    pub near_vergence: f64,
    /// Whether the range runs to the scan's first or last vergence, so it may be wider than reported.
    pub clipped: bool,
}

impl DepthRange {
    /// The range's width, dioptres.
    pub fn width(&self) -> f64 {
        self.near_vergence - self.far_vergence
    }
}

/// The widest run of consecutive samples of `modulation` (at increasing `vergences`) at or above `threshold`,
/// each end placed where the straight line to the next sample below crosses the threshold; `None` when no
/// sample reaches it. A NaN sample counts as below.
pub fn depth_range(vergences: &[f64], modulation: &[f64], threshold: f64) -> Option<DepthRange> {
    let n = vergences.len().min(modulation.len());
    let above = |i: usize| modulation[i] >= threshold;
    let cross = |i: usize, j: usize| {
        // Sample i is above, j below (or NaN): where the line between them meets the threshold.
        let (mi, mj) = (modulation[i], modulation[j]);
        if !mj.is_finite() || mi == mj {
            return vergences[i];
        }
        vergences[i] + (vergences[j] - vergences[i]) * (mi - threshold) / (mi - mj)
    };
    let mut best: Option<DepthRange> = None;
    let mut i = 0;
    while i < n {
        if !above(i) {
            i += 1;
            continue;
        }
        let start = i;
        while i + 1 < n && above(i + 1) {
            i += 1;
        }
        let far = if start == 0 { vergences[0] } else { cross(start, start - 1) };
        let near = if i + 1 == n { vergences[n - 1] } else { cross(i, i + 1) };
        let r = DepthRange { far_vergence: far, near_vergence: near, clipped: start == 0 || i + 1 == n };
        if best.is_none_or(|b| r.width() > b.width()) {
            best = Some(r);
        }
        i += 1;
    }
    best
}

/// The retinal modulation of a grating at depth `z` for each accommodation vergence in `vergences`
/// (dioptres from the eye; 0 = relaxed), relative to the grating's own modulation (127/128).
pub fn through_focus(sys: &System, z: f64, freq: f64, vergences: &[f64], opts: &ViewOptions) -> Result<Vec<f64>> {
    if !(freq.is_finite() && freq * opts.retina.half_field() >= 1.0) {
        return Err(Error::invalid(
            "grating frequency",
            format!(
                "at least one period over the central half of the field (>= {:.3e} cycles/rad), got {freq}",
                1.0 / opts.retina.half_field()
            ),
            "",
        ));
    }
    let layer = grating_layer(sys, z, freq, opts.retina.half_field())?;
    let eia = render_eia(sys, vec![layer])?;
    vergences
        .iter()
        .map(|&a| {
            let z_acc = if a <= 0.0 { f64::NEG_INFINITY } else { sys.eye_relief - 1.0 / a };
            let eye = Eye::of_system(sys, z_acc);
            let img = Viewer::new(sys, &eye, opts)?.image(&eia)?.luminance();
            Ok(modulation_at(&img, &opts.retina, freq) / (127.0 / 128.0))
        })
        .collect()
}

/// The simulated eyebox along x: the span of pupil-centre positions (moved by rotating the eye about the
/// array centre, looking at it) from which less than `max_crosstalk` of a white panel's light comes from
/// neighbouring elemental images, scanning `positions` (metres, increasing). Returns the crosstalk share and
/// the light from the lenses' own elemental images at each position; [`eyebox_width`] turns them into a width.
pub fn eyebox_scan(sys: &System, positions: &[f64], opts: &ViewOptions) -> Result<Vec<(f64, f64)>> {
    let mut green = vec![0u8; sys.resolution[0] * sys.resolution[1] * 3];
    for p in green.chunks_exact_mut(3) {
        p[1] = 255;
    }
    positions
        .iter()
        .map(|&x| {
            if x.abs() >= sys.eye_relief {
                return Err(Error::invalid("eyebox scan", "positions within the eye relief", ""));
            }
            let eye = Eye::of_system(sys, f64::NEG_INFINITY).at_angle((x / sys.eye_relief).asin());
            let d = &Viewer::new(sys, &eye, opts)?.image(&green)?.diagnostics[1];
            Ok((d.crosstalk_energy_fraction, d.energy * (1.0 - d.crosstalk_energy_fraction)))
        })
        .collect()
}

/// Width of the widest run of consecutive `positions` inside the eyebox: crosstalk share below `limit` and
/// own-image light at least `1 - limit` of that at the position nearest zero (0 when none is inside).
pub fn eyebox_width(positions: &[f64], scan: &[(f64, f64)], limit: f64) -> f64 {
    if positions.len() != scan.len() || positions.is_empty() {
        return 0.0;
    }
    let centre = positions.iter().enumerate().min_by(|a, b| a.1.abs().total_cmp(&b.1.abs())).map_or(0, |(i, _)| i);
    let own0 = scan.get(centre).map_or(0.0, |s| s.1);
    let (mut best, mut start) = (0.0f64, None);
    for (i, &(x, own)) in scan.iter().enumerate() {
        let inside = x < limit && own >= (1.0 - limit) * own0;
        match (inside, start) {
            (true, None) => start = Some(i),
            (false, Some(a)) => {
                best = best.max(positions[i - 1] - positions[a]);
                start = None;
            }
            _ => {}
        }
    }
    if let Some(a) = start {
        best = best.max(positions[positions.len() - 1] - positions[a]);
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_depth_range_is_the_widest_run_with_interpolated_ends() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        // Two runs: samples 1-2 (1.5 to 3.5 D once interpolated, 2 D) and 4-5 (4.25 to 6.5 D, 2.25 D).
        let m = [0.1, 0.5, 0.4, 0.2, 0.6, 0.6, 0.0];
        let r = depth_range(&v, &m, 0.3).unwrap();
        assert!((r.far_vergence - 4.25).abs() < 1e-12 && (r.near_vergence - 6.5).abs() < 1e-12 && !r.clipped, "{r:?}");
        assert!((r.width() - 2.25).abs() < 1e-12);
        let first = depth_range(&v[..4], &m[..4], 0.3).unwrap();
        assert!((first.far_vergence - 1.5).abs() < 1e-12 && (first.near_vergence - 3.5).abs() < 1e-12, "{first:?}");
        // A run to the scan's end is clipped there; NaN counts as below; nothing above is None.
        let r = depth_range(&v, &[0.9, 0.9, f64::NAN, 0.0, 0.0, 0.0, 0.0], 0.3).unwrap();
        assert!(r.clipped && r.far_vergence == 1.0 && r.near_vergence == 2.0, "{r:?}");
        assert!(depth_range(&v, &[0.1; 7], 0.3).is_none());
    }

    #[test]
    fn fundamentals_mix_linearly_and_give_the_modulation() {
        let retina = Retina::spanning(64, 0.05).unwrap();
        let freq = 8.0 / retina.half_field();
        let grating = |amp: f64, shift: f64| {
            Array2::from_shape_fn((64, 64), |(_, j)| 1.0 + amp * (2.0 * std::f64::consts::PI * freq * retina.psi_x(j) + shift).cos())
        };
        let (a, b) = (grating(0.8, 0.0), grating(0.4, std::f64::consts::PI));
        let fa = Fundamental::of(&a, &retina, freq).unwrap();
        assert!((fa.modulation() - 0.8).abs() < 1e-9, "{}", fa.modulation());
        let mixed = Fundamental::mix(&[(fa, 0.5), (Fundamental::of(&b, &retina, freq).unwrap(), 0.5)]).unwrap();
        let direct = modulation_at(&(0.5 * &a + 0.5 * &b), &retina, freq);
        // Out of phase: (0.8 - 0.4) / 2 over a mean of 1.
        assert!((mixed.modulation() - direct).abs() < 1e-12 && (direct - 0.2).abs() < 1e-9, "{} {direct}", mixed.modulation());
        assert!(modulation_at(&a, &retina, 0.1).is_nan());
        // In phase with the cosine: signed; the reversed grating is negative.
        assert!((fa.signed_modulation() - 0.8).abs() < 1e-9 && (mixed.signed_modulation() - 0.2).abs() < 1e-9);
        let fb = Fundamental::of(&b, &retina, freq).unwrap();
        assert!((fb.signed_modulation() + 0.4).abs() < 1e-9 && (fb.modulation() - 0.4).abs() < 1e-9);
    }
}
