//! Figures of merit of retinal images: glyph windows, centroids, sharpness, the ideal (pinhole-eye) image.
//!
//! **Sharpness** is the normalised gradient energy `G = sum |grad I|^2 / sum I^2` (central differences, per
//! radian squared) over the glyph's window, reported relative to the same figure of the glyph's ideal
//! image (what a pinhole eye at the pupil centre would see of the layer itself, sampled on the same retina):
//! 1 is as sharp as the scene, smaller is blurred. Normalising by `sum I^2` makes it independent of
//! brightness, so a dim sharp glyph still scores high (a Tenengrad-type focus measure; Krotkov, "Focusing",
//! Int. J. Comput. Vision 1, 223 (1988)).

use crate::eye::{Eye, Retina};
use ii_render::scene::Layer;
use ndarray::Array2;

/// A rectangle of retinal samples `[r0, r1) x [c0, c1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    /// First row.
    pub r0: usize,
    /// One past the last row.
    pub r1: usize,
    /// First column.
    pub c0: usize,
    /// One past the last column.
    pub c1: usize,
}

impl Window {
    /// The whole image.
    pub fn all(img: &Array2<f64>) -> Self {
        let (h, w) = img.dim();
        Window { r0: 0, r1: h, c0: 0, c1: w }
    }

    /// The bounding box of the samples above `threshold` times the maximum, grown by `grow` times its
    /// larger side on every side (clamped to the image); `None` for an empty image.
    pub fn around(img: &Array2<f64>, threshold: f64, grow: f64) -> Option<Self> {
        let max = img.iter().fold(0.0f64, |m, &v| m.max(v));
        if max.is_nan() || max <= 0.0 {
            return None;
        }
        let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
        for ((r, c), &v) in img.indexed_iter() {
            if v > threshold * max {
                r0 = r0.min(r);
                r1 = r1.max(r + 1);
                c0 = c0.min(c);
                c1 = c1.max(c + 1);
            }
        }
        if r0 == usize::MAX {
            return None;
        }
        let (h, w) = img.dim();
        let m = ((r1 - r0).max(c1 - c0) as f64 * grow).ceil() as usize;
        Some(Window { r0: r0.saturating_sub(m), r1: (r1 + m).min(h), c0: c0.saturating_sub(m), c1: (c1 + m).min(w) })
    }
}

/// Intensity-weighted centroid in camera angles `(psi_x, psi_y)`, radians; `None` without light.
pub fn centroid(img: &Array2<f64>, retina: &Retina, win: Window) -> Option<(f64, f64)> {
    let (h, w) = img.dim();
    let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for r in win.r0..win.r1.min(h) {
        for c in win.c0..win.c1.min(w) {
            let v = img[[r, c]];
            s += v;
            sx += v * retina.psi_x(c);
            sy += v * retina.psi_y(r);
        }
    }
    (s > 0.0).then(|| (sx / s, sy / s))
}

/// Normalised gradient energy `sum |grad I|^2 / sum I^2` over the window (interior samples), per radian^2.
pub fn gradient_energy(img: &Array2<f64>, pitch: f64, win: Window) -> f64 {
    let (h, w) = img.dim();
    if h < 3 || w < 3 {
        return 0.0;
    }
    let (mut g, mut e) = (0.0, 0.0);
    for r in win.r0.max(1)..win.r1.min(h - 1) {
        for c in win.c0.max(1)..win.c1.min(w - 1) {
            let gx = (img[[r, c + 1]] - img[[r, c - 1]]) / (2.0 * pitch);
            let gy = (img[[r + 1, c]] - img[[r - 1, c]]) / (2.0 * pitch);
            g += gx * gx + gy * gy;
            e += img[[r, c]] * img[[r, c]];
        }
    }
    if e > 0.0 { g / e } else { 0.0 }
}

/// Relative L2 difference `||a - b|| / ||b||`.
pub fn relative_l2(a: &Array2<f64>, b: &Array2<f64>) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    if den > 0.0 { (num / den).sqrt() } else { num.sqrt() }
}

/// What a pinhole eye at the pupil centre sees of `layer` itself (no display): channel sum / 765, on the retina.
pub fn ideal_image(layer: &Layer, eye: &Eye, retina: &Retina) -> Array2<f64> {
    let (ex, ey, z_e) = eye.pupil_centre();
    let depth = z_e - layer.z;
    Array2::from_shape_fn((retina.n, retina.n), |(r, c)| {
        let (tx, ty) = ((retina.psi_x(c) - eye.view_angle).tan(), retina.psi_y(r).tan());
        match layer.voxel_at(ex + tx * depth, ey + ty * depth) {
            Some(i) => layer.rgb[i].iter().map(|&v| v as f64).sum::<f64>() / 765.0,
            None => 0.0,
        }
    })
}

/// The light-weighted centre of a layer's voxels in the layer plane, metres; `None` for a black layer.
pub fn layer_centroid(layer: &Layer) -> Option<(f64, f64)> {
    let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for row in 0..layer.height {
        for col in 0..layer.width {
            let v: f64 = layer.rgb[row * layer.width + col].iter().map(|&v| v as f64).sum();
            if v > 0.0 {
                s += v;
                sx += v * (col as f64 + 0.5 - layer.width as f64 / 2.0) * layer.pitch;
                sy += v * (layer.height as f64 / 2.0 - row as f64 - 0.5) * layer.pitch;
            }
        }
    }
    (s > 0.0).then(|| (sx / s, sy / s))
}

/// Camera angle `psi_x` at which the eye sees the point `(x, z)` (pinhole at the pupil centre).
pub fn seen_angle_x(eye: &Eye, x: f64, z: f64) -> f64 {
    let (ex, _, z_e) = eye.pupil_centre();
    ((x - ex) / (z_e - z)).atan() + eye.view_angle
}
