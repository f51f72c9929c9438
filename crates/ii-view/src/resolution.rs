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

use crate::eye::{Eye, Retina};
use crate::focus::render_eia;
use crate::image::{ViewOptions, Viewer};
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

/// Modulation of the fundamental at `freq` cycles/rad along x over the central band of `img`
/// (the middle half of the field), relative to the mean.
pub fn modulation_at(img: &Array2<f64>, retina: &Retina, freq: f64) -> f64 {
    let n = retina.n;
    // At least one whole period must fit the central half of the field.
    if !(freq.is_finite() && freq * (n / 2) as f64 * retina.pitch >= 1.0) || img.dim() != (n, n) {
        return f64::NAN;
    }
    let (lo, hi) = (n / 4, 3 * n / 4);
    // Whole periods only, so the fundamental is orthogonal to the mean.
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
    if m <= 0.0 { 0.0 } else { 2.0 * s.hypot(c) / k as f64 / (m / k as f64) }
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
