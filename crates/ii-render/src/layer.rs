//! Depth layers of RGB voxels and the pieces the scene readers share (the voxel under a point, diopter bins):
//! its own module so that `scene` (which reads files) and `ply` (which resamples point clouds into layers)
//! both build on it without importing each other.

use crate::error::{Error, Result};

/// The most layers a scene (and a look-up table) may have.
pub const MAX_LAYERS: usize = 64;

/// Columns per entry of a layer's lit-run index ([`Layer::row_runs_from`]).
pub const RUN_BUCKET: usize = 16;

/// The most bytes a `width x height` [`Layer`] holds, for memory estimates made before it exists: per voxel
/// its RGB (3) and its packed voxel (4); per row its lit runs (8 bytes a run, at most `(width + 1) / 2` runs:
/// `4 width + 4`), its lit span (8), where its runs start (4) and its run index (4 per [`RUN_BUCKET`] columns);
/// and the last run start (4).
pub fn max_heap_bytes(width: u64, height: u64) -> u64 {
    let per_row = 11u64.saturating_mul(width).saturating_add(16).saturating_add(4 * width.div_ceil(RUN_BUCKET as u64));
    per_row.saturating_mul(height).saturating_add(4)
}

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
    /// The lit voxels of every row as runs `[start, end)` of non-black columns, left to right, row after row:
    /// row `r`'s are `lit_runs[lit_run_start[r]..lit_run_start[r + 1]]` ([`Layer::row_runs`]). What the
    /// `lit-copy` render kernel copies, so that its work is the lit voxels, not the whole layer.
    pub lit_runs: Vec<(u32, u32)>,
    /// Where each row's runs start in `lit_runs` (`height + 1` entries).
    pub lit_run_start: Vec<u32>,
    /// The lit-run index: `lit_run_index[r * buckets + q]` (`buckets = width.div_ceil(RUN_BUCKET)`) is the
    /// first of row `r`'s runs (an index into `lit_runs`) that ends after column `q * RUN_BUCKET`, so that a
    /// renderer finds the runs a column range meets without scanning the row from its start.
    pub lit_run_index: Vec<u32>,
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
        let (lit_runs, lit_run_start) = lit_runs(&packed, width);
        let lit_run_index = run_index(&lit_runs, &lit_run_start, width);
        let lit_span = lit_run_start
            .windows(2)
            .map(|w| match &lit_runs[w[0] as usize..w[1] as usize] {
                [] => (0, 0),
                runs => (runs[0].0, runs[runs.len() - 1].1),
            })
            .collect();
        Ok(Layer { z, pitch, width, height, rgb, packed, lit_span, lit_runs, lit_run_start, lit_run_index, source })
    }

    /// The bytes the layer's buffers hold (RGB, packed voxels, lit spans, runs and their index), for memory
    /// accounting; at most [`max_heap_bytes`].
    pub fn heap_bytes(&self) -> u64 {
        (self.rgb.len() * 3
            + self.packed.len() * 4
            + self.lit_span.len() * 8
            + self.lit_runs.len() * 8
            + self.lit_run_start.len() * 4
            + self.lit_run_index.len() * 4) as u64
    }

    /// Row `r`'s lit runs `[start, end)` of columns, left to right.
    #[inline]
    pub fn row_runs(&self, r: usize) -> &[(u32, u32)] {
        &self.lit_runs[self.lit_run_start[r] as usize..self.lit_run_start[r + 1] as usize]
    }

    /// Row `r`'s lit runs from the first that may reach column `c` on (`c < width`): every run that ends after
    /// `c` is in the slice, and before it at most the runs that end inside `c`'s bucket of [`RUN_BUCKET`]
    /// columns. One look-up in the run index instead of a scan from the row's start.
    #[inline]
    pub fn row_runs_from(&self, r: usize, c: u32) -> &[(u32, u32)] {
        let first = self.lit_run_index[r * self.width.div_ceil(RUN_BUCKET) + c as usize / RUN_BUCKET];
        &self.lit_runs[first as usize..self.lit_run_start[r + 1] as usize]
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

/// The runs of non-zero voxels of every `width`-voxel row of `packed`, and where each row's start (the CSR
/// layout of [`Layer::lit_runs`]). A row is read in aligned chunks of 8 voxels: a chunk all black or all lit
/// (what a sparse layer mostly is) changes the run state at most at its first voxel, tested by two
/// reductions the compiler vectorises; a mixed chunk is read voxel by voxel.
fn lit_runs(packed: &[u32], width: usize) -> (Vec<(u32, u32)>, Vec<u32>) {
    const CHUNK: usize = 8;
    let mut runs = Vec::new();
    let mut start = Vec::with_capacity(packed.len() / width + 1);
    start.push(0);
    for row in packed.chunks_exact(width) {
        // The column where the open run started, if the voxel before `j` is lit.
        let mut open: Option<usize> = None;
        let mut step = |j: usize, lit: bool, runs: &mut Vec<(u32, u32)>| match (lit, open) {
            (true, None) => open = Some(j),
            (false, Some(s)) => {
                runs.push((s as u32, j as u32));
                open = None;
            }
            _ => {}
        };
        let mut chunks = row.chunks_exact(CHUNK);
        for (k, c) in (&mut chunks).enumerate() {
            let j = k * CHUNK;
            let all_lit = c.iter().fold(true, |a, &v| a & (v != 0));
            let any_lit = c.iter().fold(0, |a, &v| a | v) != 0;
            if all_lit || !any_lit {
                step(j, all_lit, &mut runs);
            } else {
                for (i, &v) in c.iter().enumerate() {
                    step(j + i, v != 0, &mut runs);
                }
            }
        }
        let j0 = width - chunks.remainder().len();
        for (i, &v) in chunks.remainder().iter().enumerate() {
            step(j0 + i, v != 0, &mut runs);
        }
        step(width, false, &mut runs);
        start.push(runs.len() as u32);
    }
    (runs, start)
}

/// The lit-run index of [`Layer::lit_run_index`]: per row and bucket of [`RUN_BUCKET`] columns, the first of the
/// row's runs that ends after the bucket's first column (the row's end where none does).
fn run_index(runs: &[(u32, u32)], start: &[u32], width: usize) -> Vec<u32> {
    let buckets = width.div_ceil(RUN_BUCKET);
    let mut index = Vec::with_capacity((start.len() - 1) * buckets);
    for w in start.windows(2) {
        let (mut i, end) = (w[0] as usize, w[1] as usize);
        for q in 0..buckets {
            let c = (q * RUN_BUCKET) as u32;
            while i < end && runs[i].1 <= c {
                i += 1;
            }
            index.push(i as u32);
        }
    }
    index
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    /// The runs against their definition, voxel by voxel: a run starts at a lit voxel after a black one (or
    /// the row's start) and ends at the next black voxel (or the row's end). Widths around the 8-voxel step,
    /// and patterns from all black to all lit in blocks and speckle.
    #[test]
    fn lit_runs_are_the_rows_runs_of_lit_voxels() {
        let mut rng = StdRng::seed_from_u64(5);
        for width in (1..40).chain([64, 100, 257]) {
            for fill in [0.0, 0.1, 0.5, 0.9, 1.0] {
                let block = rng.gen_range(1..12);
                let height = 3;
                let lit: Vec<bool> = (0..width * height / block + height).map(|_| rng.gen_bool(fill)).collect();
                let rgb: Vec<[u8; 3]> =
                    (0..width * height).map(|i| if lit[i / block] { [rng.gen_range(1..=255), 0, rng.r#gen()] } else { [0; 3] }).collect();
                let l = Layer::new(-1e-2, 1e-5, width, height, rgb, "t").unwrap();
                for r in 0..height {
                    let row = &l.packed[r * width..][..width];
                    let mut want = Vec::new();
                    for j in 0..width {
                        let starts = row[j] != 0 && (j == 0 || row[j - 1] == 0);
                        if starts {
                            let end = (j..width).find(|&k| row[k] == 0).unwrap_or(width);
                            want.push((j as u32, end as u32));
                        }
                    }
                    assert_eq!(l.row_runs(r), &want[..], "width {width}, fill {fill}, block {block}, row {r}");
                    let span = want.first().zip(want.last()).map_or((0, 0), |(a, b)| (a.0, b.1));
                    assert_eq!(l.lit_span[r], span);
                    // The index: from any column, every run ending after it, and before those only runs that
                    // end inside its bucket.
                    for c in 0..width as u32 {
                        let from = l.row_runs_from(r, c);
                        let after: Vec<_> = want.iter().copied().filter(|run| run.1 > c).collect();
                        assert!(from.ends_with(&after), "width {width}, row {r}, column {c}: {from:?}");
                        let bucket = c - c % RUN_BUCKET as u32;
                        assert!(from[..from.len() - after.len()].iter().all(|run| run.1 > bucket), "column {c}: {from:?}");
                    }
                }
                assert!(l.heap_bytes() <= max_heap_bytes(width as u64, height as u64), "width {width}");
            }
        }
    }

    /// The estimate made before a layer exists bounds what it holds, for the most runs a row can have (every
    /// other voxel lit) at widths around the index's bucket.
    #[test]
    fn max_heap_bytes_bounds_the_most_fragmented_layer() {
        for width in (1..40).chain([255, 256, 257]) {
            for height in [1, 2, 7] {
                let rgb = (0..width * height).map(|i| if (i % width) % 2 == 0 { [9, 9, 9] } else { [0; 3] }).collect();
                let l = Layer::new(-1e-2, 1e-5, width, height, rgb, "t").unwrap();
                assert_eq!(l.lit_runs.len(), width.div_ceil(2) * height);
                assert!(l.heap_bytes() <= max_heap_bytes(width as u64, height as u64), "{width} x {height}");
            }
        }
    }
}
