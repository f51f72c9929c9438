//! Depth layers of RGB voxels and the pieces the scene readers share (the voxel under a point, diopter bins):
//! its own module so that `scene` (which reads files) and `ply` (which resamples point clouds into layers)
//! both build on it without importing each other.

use crate::error::{Error, Result};

/// The most layers a scene (and a look-up table) may have.
pub const MAX_LAYERS: usize = 64;

/// One depth layer.
#[derive(Clone, Debug, PartialEq)]
pub struct Layer {
    /// Signed depth, metres (z < 0 behind the array).
    pub z: f64,
    /// Voxel pitch, metres.
    pub pitch: f64,
    /// Width in voxels.
    pub width: usize,
    /// Height in voxels.
    pub height: usize,
    /// Voxels, row-major from the top row, RGB 8-bit.
    pub rgb: Vec<[u8; 3]>,
    /// The same voxels packed as `R | G << 8 | B << 16` (little-endian bytes R, G, B, 0; 0 = black = empty),
    /// what the renderers read.
    pub packed: Vec<u32>,
    /// Per voxel row, the lit columns `[first, last + 1)` (`(0, 0)` for an all-black row): what a renderer
    /// may skip in a sparse layer.
    pub lit_span: Vec<(u32, u32)>,
    /// Where the image came from (for messages).
    pub source: String,
}

impl Layer {
    /// A layer from raw voxels (validated: finite non-zero z, positive pitch, matching size).
    pub fn new(z: f64, pitch: f64, width: usize, height: usize, rgb: Vec<[u8; 3]>, source: impl Into<String>) -> Result<Self> {
        let source = source.into();
        let bad = |field: &str, expected: &str, got: String| Error::Invalid {
            field: format!("{source}: {field}"),
            expected: expected.into(),
            got,
        };
        if !z.is_finite() || z == 0.0 {
            return Err(bad("z", "a finite non-zero depth (z = 0 is the lens array itself)", format!("{z}")));
        }
        if !(pitch.is_finite() && pitch > 0.0) {
            return Err(bad("pitch", "a finite voxel pitch > 0", format!("{pitch}")));
        }
        if width == 0 || height == 0 || rgb.len() != width * height {
            return Err(bad("image", "a non-empty image with width x height voxels", format!("{width} x {height}, {} voxels", rgb.len())));
        }
        let packed: Vec<u32> = rgb.iter().map(|&[r, g, b]| u32::from_le_bytes([r, g, b, 0])).collect();
        let lit_span = packed
            .chunks_exact(width)
            .map(|row| match (row.iter().position(|&v| v != 0), row.iter().rposition(|&v| v != 0)) {
                (Some(a), Some(b)) => (a as u32, b as u32 + 1),
                _ => (0, 0),
            })
            .collect();
        Ok(Layer { z, pitch, width, height, rgb, packed, lit_span, source })
    }

    /// The voxel index (row-major) containing `(x, y)`, or `None` outside the image: the conventions'
    /// `col = floor(x / v + W/2)`, `row = floor(H/2 - y / v)`.
    #[inline]
    pub fn voxel_at(&self, x: f64, y: f64) -> Option<usize> {
        voxel_index(x, y, self.pitch, self.width, self.height)
    }

    /// Half extents `(x, y)` of the image, metres.
    pub fn half_extent(&self) -> (f64, f64) {
        (self.width as f64 * self.pitch / 2.0, self.height as f64 * self.pitch / 2.0)
    }
}

/// The voxel (row-major index) of a `width x height` layer of voxel pitch `pitch` containing `(x, y)`: the
/// conventions' `col = floor(x / v + W/2)`, `row = floor(H/2 - y / v)`; `None` outside.
#[inline]
pub(crate) fn voxel_index(x: f64, y: f64, pitch: f64, width: usize, height: usize) -> Option<usize> {
    let col = (x / pitch + width as f64 / 2.0).floor();
    let row = (height as f64 / 2.0 - y / pitch).floor();
    if col >= 0.0 && row >= 0.0 && col < width as f64 && row < height as f64 { Some(row as usize * width + col as usize) } else { None }
}

/// `n` bins uniform in diopters (1/|z|, the eye's depth resolution) over a range of depths on one side of the
/// array: which bin a depth falls in, and the depth at each bin's centre (where its layer goes).
#[derive(Clone, Copy, Debug)]
pub(crate) struct DiopterBins {
    d0: f64,
    span: f64,
    n: usize,
    sign: f64,
}

impl DiopterBins {
    /// Bins over the range of `depths` (all of one sign, non-zero; at least one).
    pub(crate) fn new(depths: impl Iterator<Item = f64>, n: usize) -> Option<Self> {
        let mut sign = None;
        let (d0, d1) = depths.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), z| {
            sign = Some(z.signum());
            (a.min(1.0 / z.abs()), b.max(1.0 / z.abs()))
        });
        Some(DiopterBins { d0, span: (d1 - d0).max(1e-12), n, sign: sign? })
    }

    /// The bin of depth `z`.
    pub(crate) fn bin(&self, z: f64) -> usize {
        (((1.0 / z.abs() - self.d0) / self.span * self.n as f64).floor() as usize).min(self.n - 1)
    }

    /// The depth at the centre of bin `k`.
    pub(crate) fn depth(&self, k: usize) -> f64 {
        self.sign / (self.d0 + self.span * (k as f64 + 0.5) / self.n as f64)
    }
}
