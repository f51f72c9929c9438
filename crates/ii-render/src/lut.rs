//! The voxel-pixel look-up table (the paper's EIA rendering method) and the renderers built on it, beside the
//! viewpoint-based reference they replace.
//!
//! Conventions (DESIGN.md, docs/conventions.md): pixel (row r, col j) centre `x = (j + 0.5 - Nx/2) d`,
//! `y = (Ny/2 - r - 0.5) d`; the pixel belongs to the lens cell containing its centre (pixels outside the
//! array stay black); its chief ray through the lens centre c meets layer z at `x_v = c + (x - c)(-z / g)`;
//! the nearest voxel is taken; along the ray the first non-black voxel nearest the eye (largest z) wins.
//!
//! Three renderers, one answer (tested pixel for pixel):
//! - [`Lut`]: one `u32` voxel index per pixel per layer, pixel-major (a pixel's layers share a cache line);
//!   any calibration, including a rotated array. Its size is [`crate::system::System::lut_bytes`].
//! - [`SeparableLut`]: for an unrotated array the voxel row depends only on the pixel row and the lens
//!   column, and the voxel column only on the pixel column and the lens row, so two small tables
//!   (`(Mx Ny + My Nx) L` entries) replace the full one: the compact layout, and the fast path.
//! - [`render_viewpoint`]: the reference, the conventional viewpoint-based method (one pinhole camera per lens
//!   renders the layers into its elemental image, geometry recomputed every frame).

use crate::error::{Error, Result};
use crate::scene::{Layer, Scene};
use crate::system::System;
pub use optics_core::fft::Parallelism;
use rayon::prelude::*;

/// No voxel: the ray misses the layer's image.
pub(crate) const NONE: u32 = u32::MAX;

/// The shortest mean contiguous piece (pixels) a (lens, layer) segment is split into before the plan looks
/// its columns up one by one instead.
const MIN_PIECE: usize = 8;

/// Pixel rows per block of the separable plan: the unit rayon splits a frame into, with one accumulator of
/// `BLOCK Nx` voxels.
const BLOCK: usize = 8;

/// Where the lens array really sits against the panel (real hardware is never aligned exactly).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Calibration {
    /// Shift of the whole array, metres (x, y).
    pub shift: (f64, f64),
    /// Rotation of the array about its centre, radians (counter-clockwise).
    pub rotation: f64,
    /// Per-lens offsets of the lens centres, metres, index `b Mx + a` (lens column a, row b from the
    /// bottom); empty for none.
    pub lens_offsets: Vec<(f64, f64)>,
}

/// The panel and array geometry under a calibration.
#[derive(Clone, Debug)]
pub(crate) struct Geometry {
    nx: usize,
    ny: usize,
    d: f64,
    p: f64,
    mx: usize,
    my: usize,
    g: f64,
    cal: Calibration,
    cos: f64,
    sin: f64,
}

impl Geometry {
    pub(crate) fn new(sys: &System, cal: &Calibration) -> Result<Self> {
        let [mx, my] = sys.lens_count;
        if !cal.lens_offsets.is_empty() && cal.lens_offsets.len() != mx * my {
            return Err(Error::Invalid {
                field: "calibration.lens_offsets".into(),
                expected: format!("{} offsets (one per lens) or none", mx * my),
                got: format!("{}", cal.lens_offsets.len()),
            });
        }
        let finite = [cal.shift.0, cal.shift.1, cal.rotation].iter().all(|v| v.is_finite())
            && cal.lens_offsets.iter().all(|(a, b)| a.is_finite() && b.is_finite());
        if !finite {
            return Err(Error::Invalid {
                field: "calibration".into(),
                expected: "finite shifts and rotation".into(),
                got: format!("{cal:?}"),
            });
        }
        Ok(Geometry {
            nx: sys.resolution[0],
            ny: sys.resolution[1],
            d: sys.pixel_pitch,
            p: sys.lens_pitch,
            mx,
            my,
            g: sys.gap,
            cos: cal.rotation.cos(),
            sin: cal.rotation.sin(),
            cal: cal.clone(),
        })
    }

    #[inline]
    pub(crate) fn pixel_x(&self, j: usize) -> f64 {
        (j as f64 + 0.5 - self.nx as f64 / 2.0) * self.d
    }

    #[inline]
    pub(crate) fn pixel_y(&self, r: usize) -> f64 {
        (self.ny as f64 / 2.0 - r as f64 - 0.5) * self.d
    }

    /// The lens cell containing the panel point (x, y), in the array's own frame.
    #[inline]
    fn lens_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let (u, v) = (x - self.cal.shift.0, y - self.cal.shift.1);
        let (u, v) = (self.cos * u + self.sin * v, -self.sin * u + self.cos * v);
        let a = (u / self.p + self.mx as f64 / 2.0).floor();
        let b = (v / self.p + self.my as f64 / 2.0).floor();
        (a >= 0.0 && b >= 0.0 && a < self.mx as f64 && b < self.my as f64).then_some((a as usize, b as usize))
    }

    /// For an unrotated array: the lens column of each pixel column and the lens row of each pixel row
    /// (`u32::MAX` outside the array), which then depend on x and y alone.
    pub(crate) fn unrotated_cells(&self) -> (Vec<u32>, Vec<u32>) {
        let cell = |t: f64, m: usize| {
            let a = (t / self.p + m as f64 / 2.0).floor();
            if a >= 0.0 && a < m as f64 { a as u32 } else { NONE }
        };
        (
            (0..self.nx).map(|j| cell(self.pixel_x(j) - self.cal.shift.0, self.mx)).collect(),
            (0..self.ny).map(|r| cell(self.pixel_y(r) - self.cal.shift.1, self.my)).collect(),
        )
    }

    /// For an unrotated array: `f(b, j, l, x)` for every lens row b, pixel column j inside the array
    /// (`lens_col` from [`unrotated_cells`](Self::unrotated_cells)) and layer l, with x where the chief ray
    /// from the column's pixels through lens (column of j, row b) meets layer l. The separable tables are
    /// built from these.
    pub(crate) fn each_column(&self, lens_col: &[u32], layers: &[Layer], mut f: impl FnMut(usize, usize, usize, f64)) {
        for b in 0..self.my {
            for (j, &a) in lens_col.iter().enumerate() {
                if a == NONE {
                    continue;
                }
                let (cx, x) = (self.centre(a as usize, b).0, self.pixel_x(j));
                for (l, layer) in layers.iter().enumerate() {
                    f(b, j, l, cx + (x - cx) * (-layer.z / self.g));
                }
            }
        }
    }

    /// The same along y: `f(a, r, l, y)` for every lens column a, pixel row r inside the array and layer l.
    pub(crate) fn each_row(&self, lens_row: &[u32], layers: &[Layer], mut f: impl FnMut(usize, usize, usize, f64)) {
        for a in 0..self.mx {
            for (r, &b) in lens_row.iter().enumerate() {
                if b == NONE {
                    continue;
                }
                let (cy, y) = (self.centre(a, b as usize).1, self.pixel_y(r));
                for (l, layer) in layers.iter().enumerate() {
                    f(a, r, l, cy + (y - cy) * (-layer.z / self.g));
                }
            }
        }
    }

    /// Centre of lens (a, b) on the panel's axes.
    #[inline]
    pub(crate) fn centre(&self, a: usize, b: usize) -> (f64, f64) {
        let (u, v) = ((a as f64 + 0.5 - self.mx as f64 / 2.0) * self.p, (b as f64 + 0.5 - self.my as f64 / 2.0) * self.p);
        let (mut x, mut y) = (self.cos * u - self.sin * v + self.cal.shift.0, self.sin * u + self.cos * v + self.cal.shift.1);
        if let Some((ox, oy)) = self.cal.lens_offsets.get(b * self.mx + a) {
            x += ox;
            y += oy;
        }
        (x, y)
    }

    /// The voxel of `layer` on the chief ray from pixel (x, y) through lens centre c.
    #[inline]
    fn voxel(&self, layer: &Layer, (x, y): (f64, f64), (cx, cy): (f64, f64)) -> u32 {
        let m = -layer.z / self.g;
        layer.voxel_at(cx + (x - cx) * m, cy + (y - cy) * m).map_or(NONE, |i| i as u32)
    }
}

/// What a table was built for: each layer's depth, pitch and size, nearest first.
pub(crate) type Signature = Vec<(f64, f64, usize, usize)>;

pub(crate) fn signature(layers: &[Layer]) -> Signature {
    layers.iter().map(|l| (l.z, l.pitch, l.width, l.height)).collect()
}

pub(crate) fn check(sig: &Signature, scene: &Scene, out: &[u8], pixels: usize) -> Result<()> {
    if *sig != signature(&scene.layers) {
        return Err(Error::Invalid {
            field: "scene".into(),
            expected: "the layers (depth, pitch, size) the look-up table was built for".into(),
            got: format!("{} layers that differ", scene.layers.len()),
        });
    }
    check_output(out, pixels)
}

/// An RGB output buffer must hold `3 pixels` bytes.
pub(crate) fn check_output(out: &[u8], pixels: usize) -> Result<()> {
    if out.len() != pixels * 3 {
        return Err(Error::Invalid {
            field: "output".into(),
            expected: format!("{} bytes (RGB)", pixels * 3),
            got: format!("{}", out.len()),
        });
    }
    Ok(())
}

/// The first non-black voxel along a pixel's layer indices (nearest the eye first), packed, or 0 (black).
#[inline]
fn first_visible(layers: &[Layer], index: impl Iterator<Item = (usize, u32)>) -> u32 {
    for (l, i) in index {
        if i != NONE {
            let v = layers[l].packed[i as usize];
            if v != 0 {
                return v;
            }
        }
    }
    0
}

/// Write packed voxels (little-endian R, G, B, 0) as RGB bytes: four pixels become three little-endian
/// words (shifts and ors the compiler vectorises), the remainder byte by byte.
#[inline(always)]
fn unpack(src: &[u32], dst: &mut [u8]) {
    let n = src.len().min(dst.len() / 3);
    let (src, dst) = (&src[..n], &mut dst[..3 * n]);
    let mut s4 = src.chunks_exact(4);
    let mut d12 = dst.chunks_exact_mut(12);
    for (p, d) in (&mut s4).zip(&mut d12) {
        let w = [p[0] | p[1] << 24, p[1] >> 8 | p[2] << 16, p[2] >> 16 | p[3] << 8];
        d[0..4].copy_from_slice(&w[0].to_le_bytes());
        d[4..8].copy_from_slice(&w[1].to_le_bytes());
        d[8..12].copy_from_slice(&w[2].to_le_bytes());
    }
    for (p, d) in s4.remainder().iter().zip(d12.into_remainder().chunks_exact_mut(3)) {
        d.copy_from_slice(&p.to_le_bytes()[..3]);
    }
}

/// The paint kernels of [`SeparableLut`]: plain Rust, and explicit SIMD for x86-64 chosen at run time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// Plain Rust, vectorised by the compiler for the build's target.
    Portable,
    /// 8 voxels per step (x86-64 with AVX2).
    Avx2,
    /// 16 voxels per step (x86-64 with AVX-512F).
    Avx512,
}

impl Kernel {
    /// `"portable"`, `"avx2"` or `"avx512"`.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Portable => "portable",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
        }
    }

    /// The kernels this CPU runs, the portable one first.
    pub fn available() -> Vec<Kernel> {
        [Kernel::Portable, Kernel::Avx2, Kernel::Avx512].into_iter().filter(|&k| kernel::of(k).is_some()).collect()
    }
}

/// How a kernel paints voxels: nearer lit voxels overwrite. The portable version is plain Rust; [`kernel`]
/// has AVX-512 and AVX2 ones. Results are bit-identical (integer selects only).
trait Paint {
    /// `dst[i] = src[i]` where `src[i]` is lit (non-zero); equal lengths.
    fn blend(dst: &mut [u32], src: &[u32]);
}

/// Plain Rust, auto-vectorised for the build's target.
struct Portable;

impl Paint for Portable {
    #[inline(always)]
    fn blend(dst: &mut [u32], src: &[u32]) {
        for (d, &v) in dst.iter_mut().zip(src) {
            *d = if v != 0 { v } else { *d };
        }
    }
}

/// The full voxel-pixel look-up table.
#[derive(Clone, Debug)]
pub struct Lut {
    nx: usize,
    ny: usize,
    layers: usize,
    index: Vec<u32>,
    sig: Signature,
}

impl Lut {
    /// Build the table for `layers` (nearest the eye first, as in a [`Scene`]) under `cal`.
    pub fn build(sys: &System, layers: &[Layer], cal: &Calibration) -> Result<Self> {
        let geo = Geometry::new(sys, cal)?;
        let (nx, ny, nl) = (geo.nx, geo.ny, layers.len());
        let mut index = vec![NONE; nx * ny * nl];
        index.par_chunks_mut(nx * nl).enumerate().for_each(|(r, row)| {
            let y = geo.pixel_y(r);
            for j in 0..nx {
                let x = geo.pixel_x(j);
                if let Some((a, b)) = geo.lens_of(x, y) {
                    let c = geo.centre(a, b);
                    for (l, layer) in layers.iter().enumerate() {
                        row[j * nl + l] = geo.voxel(layer, (x, y), c);
                    }
                }
            }
        });
        Ok(Lut { nx, ny, layers: nl, index, sig: signature(layers) })
    }

    /// Bytes of the table.
    pub fn bytes(&self) -> usize {
        self.index.len() * std::mem::size_of::<u32>()
    }

    /// Render `scene` into `out` (RGB, row-major from the top row, `3 Nx Ny` bytes).
    pub fn render(&self, scene: &Scene, out: &mut [u8]) -> Result<()> {
        check(&self.sig, scene, out, self.nx * self.ny)?;
        let (nx, nl) = (self.nx, self.layers);
        out.par_chunks_mut(nx * 3).zip(self.index.par_chunks(nx * nl)).for_each(|(row, idx)| {
            for (px, ix) in row.chunks_exact_mut(3).zip(idx.chunks_exact(nl)) {
                let v = first_visible(&scene.layers, ix.iter().copied().enumerate());
                unpack(&[v], px);
            }
        });
        Ok(())
    }
}

/// The compact table of an unrotated array: voxel rows per (lens column, pixel row, layer) and voxel columns
/// per (lens row, pixel column, layer).
#[derive(Clone, Debug)]
pub struct SeparableLut {
    nx: usize,
    ny: usize,
    layers: usize,
    /// Lens column of each pixel column, `u32::MAX` outside the array.
    lens_col: Vec<u32>,
    /// Lens row of each pixel row.
    lens_row: Vec<u32>,
    /// `rows[(a Ny + r) L + l]`: voxel row, `NONE` outside the layer.
    rows: Vec<u32>,
    /// `cols[(b Nx + j) L + l]`: voxel column.
    cols: Vec<u32>,
    /// The render plan: per block of [`BLOCK`] pixel rows, the runs to paint, farthest layer first
    /// (`block_start[i]..block_start[i + 1]`).
    runs: Vec<Run>,
    block_start: Vec<usize>,
    sig: Signature,
}

/// Pixels `[dst, dst + len)` of one pixel row that see layer `layer` through one lens. When `src` is set the
/// voxels are the contiguous run `packed[src..src + len]` of that layer (always so at the automatic voxel
/// pitch, where a pixel step is a voxel step); otherwise each column is looked up in `cols` (with the voxel
/// row `row`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Run {
    layer: u16,
    /// Pixel row within the block.
    k: u16,
    dst: u32,
    len: u32,
    src: u32,
    row: u32,
    lens_row: u32,
}

impl SeparableLut {
    /// Build the compact table; refused for a rotated array (use [`Lut`]).
    pub fn build(sys: &System, layers: &[Layer], cal: &Calibration) -> Result<Self> {
        if cal.rotation != 0.0 {
            return Err(Error::Invalid {
                field: "calibration.rotation".into(),
                expected: "0 for the separable table (a rotated array needs the full table)".into(),
                got: format!("{}", cal.rotation),
            });
        }
        let geo = Geometry::new(sys, cal)?;
        let (nx, ny, nl, mx, my) = (geo.nx, geo.ny, layers.len(), geo.mx, geo.my);
        let (lens_col, lens_row) = geo.unrotated_cells();
        let mut rows = vec![NONE; mx * ny * nl];
        let mut cols = vec![NONE; my * nx * nl];
        geo.each_row(&lens_row, layers, |a, r, l, y| {
            let layer = &layers[l];
            let row = (layer.height as f64 / 2.0 - y / layer.pitch).floor();
            if row >= 0.0 && row < layer.height as f64 {
                rows[(a * ny + r) * nl + l] = row as u32;
            }
        });
        geo.each_column(&lens_col, layers, |b, j, l, x| {
            let layer = &layers[l];
            let col = (x / layer.pitch + layer.width as f64 / 2.0).floor();
            if col >= 0.0 && col < layer.width as f64 {
                cols[(b * nx + j) * nl + l] = col as u32;
            }
        });
        // The pixel columns of each lens column (pixel rows outside the array get no runs and render black).
        let lens_span: Vec<(usize, usize)> = (0..mx)
            .map(|a| {
                let js: Vec<usize> = (0..nx).filter(|&j| lens_col[j] == a as u32).collect();
                js.first().zip(js.last()).map_or((0, 0), |(&f, &l)| (f, l + 1))
            })
            .collect();
        // Per (lens row b, lens column a, layer l): the pixel columns that meet the layer, as contiguous
        // pieces (pixel step = voxel step). At the automatic pitch floor() rounding can repeat or skip one
        // column inside a lens, which splits a piece rather than forcing look-ups; a pattern of short pieces
        // (another pitch) becomes one looked-up segment.
        let mut segs: Vec<Vec<(usize, usize, Option<u32>)>> = Vec::with_capacity(my * mx * nl);
        for b in 0..my {
            for &(s0, s1) in &lens_span {
                for l in 0..nl {
                    let col = |j: usize| cols[(b * nx + j) * nl + l];
                    let valid: Vec<usize> = (s0..s1).filter(|&j| col(j) != NONE).collect();
                    let mut pieces: Vec<(usize, usize, Option<u32>)> = Vec::new();
                    for &j in &valid {
                        match pieces.last_mut() {
                            Some((j0, j1, Some(c0))) if *j1 == j && col(j) == *c0 + (j - *j0) as u32 => *j1 = j + 1,
                            _ => pieces.push((j, j + 1, Some(col(j)))),
                        }
                    }
                    if pieces.len() * MIN_PIECE > valid.len() {
                        pieces = vec![(valid[0], valid[valid.len() - 1] + 1, None)];
                    }
                    segs.push(pieces);
                }
            }
        }
        // The plan: per block of BLOCK pixel rows, every (row, lens, layer) run, farthest layer first, and
        // within a layer by column and then row (consecutive runs read neighbouring voxel rows). Only a
        // pixel's own runs need the far-to-near order.
        let mut runs = Vec::new();
        let mut block_start = Vec::with_capacity(ny.div_ceil(BLOCK) + 1);
        for r0 in (0..ny).step_by(BLOCK) {
            block_start.push(runs.len());
            let first = runs.len();
            for r in r0..(r0 + BLOCK).min(ny) {
                let b = lens_row[r];
                if b == NONE {
                    continue;
                }
                for l in (0..nl).rev() {
                    for a in 0..mx {
                        let vr = rows[(a * ny + r) * nl + l];
                        if vr == NONE {
                            continue;
                        }
                        let w = layers[l].width as u32;
                        for &(j0, j1, c0) in &segs[(b as usize * mx + a) * nl + l] {
                            runs.push(Run {
                                layer: l as u16,
                                dst: j0 as u32,
                                len: (j1 - j0) as u32,
                                src: c0.map_or(NONE, |c| vr * w + c),
                                row: vr,
                                lens_row: b,
                                k: (r - r0) as u16,
                            });
                        }
                    }
                }
            }
            runs[first..].sort_by_key(|run| (std::cmp::Reverse(run.layer), run.dst, run.k));
        }
        block_start.push(runs.len());
        Ok(SeparableLut { nx, ny, layers: nl, lens_col, lens_row, rows, cols, runs, block_start, sig: signature(layers) })
    }

    /// Whether `scene` has the layer geometry (depths, pitches, sizes) this plan was built for, so that a
    /// sequence of frames can reuse it.
    pub fn matches(&self, scene: &Scene) -> bool {
        self.sig == signature(&scene.layers)
    }

    /// Bytes of the tables.
    pub fn bytes(&self) -> usize {
        (self.rows.len() + self.cols.len() + self.lens_col.len() + self.lens_row.len()) * std::mem::size_of::<u32>()
            + self.runs.len() * std::mem::size_of::<Run>()
            + self.block_start.len() * std::mem::size_of::<usize>()
    }

    /// Render `scene` into `out` (RGB, row-major from the top row).
    ///
    /// Painter's order per lens and pixel row: layers from the farthest to the nearest, each overwriting the
    /// row with its non-black voxels, which gives the nearest non-black voxel (the same pixels as the
    /// front-to-back search). A contiguous run is a masked store of the lit voxels of one voxel row (an
    /// AVX-512 or AVX2 kernel where the CPU has one, chosen at run time); other runs look up each column.
    pub fn render(&self, scene: &Scene, out: &mut [u8]) -> Result<()> {
        self.render_with(scene, out, Parallelism::Rayon)
    }

    /// The paint kernel [`render`](Self::render) uses on this CPU (the fastest it runs).
    pub fn kernel() -> Kernel {
        kernel::best().public()
    }

    /// [`render_with`](Self::render_with) by a chosen kernel (for comparing them); refused for a kernel this
    /// CPU does not run. All kernels give the same bytes.
    pub fn render_kernel(&self, scene: &Scene, out: &mut [u8], par: Parallelism, k: Kernel) -> Result<()> {
        let isa = kernel::of(k).ok_or_else(|| Error::Invalid {
            field: "kernel".into(),
            expected: format!("one this CPU runs ({})", Kernel::available().iter().map(|k| k.name()).collect::<Vec<_>>().join(", ")),
            got: k.name().into(),
        })?;
        self.render_isa(scene, out, isa, par)
    }

    /// [`render`](Self::render) on the caller's thread alone or on the rayon pool. A frame of the paper's
    /// panel takes a fraction of a millisecond, comparable to waking pool threads, so a caller rendering
    /// many small frames may do better sequentially, or better still from a pool thread (inside
    /// `rayon::scope` or `ThreadPool::install`), where the caller works while the other threads wake
    /// (`metaii bench render` reports all three).
    pub fn render_with(&self, scene: &Scene, out: &mut [u8], par: Parallelism) -> Result<()> {
        self.render_isa(scene, out, kernel::best(), par)
    }

    fn render_isa(&self, scene: &Scene, out: &mut [u8], simd: kernel::Isa, par: Parallelism) -> Result<()> {
        check(&self.sig, scene, out, self.nx * self.ny)?;
        let nx = self.nx;
        let paint = |(i, rows_out): (usize, &mut [u8]), acc: &mut Vec<u32>| {
            let runs = &self.runs[self.block_start[i]..self.block_start[i + 1]];
            kernel::block(simd, self, scene, runs, acc, rows_out);
        };
        match par {
            Parallelism::Sequential => {
                let mut acc = vec![0u32; nx * BLOCK];
                out.chunks_mut(nx * 3 * BLOCK).enumerate().for_each(|b| paint(b, &mut acc));
            }
            Parallelism::Rayon => {
                out.par_chunks_mut(nx * 3 * BLOCK).enumerate().for_each_init(|| vec![0u32; nx * BLOCK], |acc, b| paint(b, acc))
            }
        }
        Ok(())
    }

    /// One block of pixel rows: clear, paint every run (farthest layer first), write RGB. Inlined into each
    /// kernel so that it is compiled for that kernel's instruction set.
    #[inline(always)]
    fn block<P: Paint>(&self, scene: &Scene, runs: &[Run], acc: &mut [u32], rows_out: &mut [u8]) {
        let (nx, nl) = (self.nx, self.layers);
        acc.fill(0);
        for run in runs {
            let layer = &scene.layers[run.layer as usize];
            let (d0, len) = (run.dst as usize, run.len as usize);
            let acc = &mut acc[run.k as usize * nx..][..nx];
            if run.src != NONE {
                // Only the lit part of the voxel row: black voxels change nothing (sparse scenes are faster).
                let (lo, hi) = layer.lit_span[run.row as usize];
                let c0 = run.src - run.row * layer.width as u32;
                let (a, b) = (lo.max(c0), hi.min(c0 + run.len));
                if a < b {
                    let (off, n) = ((a - c0) as usize, (b - a) as usize);
                    let src = &layer.packed[(run.src + a - c0) as usize..][..n];
                    P::blend(&mut acc[d0 + off..d0 + off + n], src);
                }
            } else {
                let src = &layer.packed[run.row as usize * layer.width..][..layer.width];
                let l = run.layer as usize;
                for (j, d) in acc.iter_mut().enumerate().skip(d0).take(len) {
                    let c = self.cols[(run.lens_row as usize * nx + j) * nl + l];
                    if c != NONE && src[c as usize] != 0 {
                        *d = src[c as usize];
                    }
                }
            }
        }
        for (row, row_out) in acc.chunks_exact(nx).zip(rows_out.chunks_exact_mut(nx * 3)) {
            unpack(row, row_out);
        }
    }
}

/// The block kernels for AVX-512 and AVX2, chosen at run time (the portable build targets baseline x86-64).
/// Each paints a run in full-width steps (16 or 8 voxels) and a tail under a lane mask, storing only the lit
/// lanes with a masked store. `metaii bench render` times every kernel the CPU runs on one thread
/// (`kernel_sequential_median_frame_s`): on the bench scene AVX-512 is the fastest and AVX2 next, both
/// ahead of the portable loop as the compiler vectorises it (a scalar tail per run). The results are
/// bit-identical to the portable kernel (integer selects only; tested).
mod kernel {
    #![allow(unsafe_code)]
    use super::{Kernel, Paint, Portable, Run, Scene, SeparableLut};

    /// An instruction set this CPU runs: made only by [`of`], which detects it (and by [`best`] for the
    /// portable fallback), so that holding one is the proof the `unsafe` dispatch below relies on.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub(super) struct Isa(Kind);

    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    enum Kind {
        Baseline,
        #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
        Avx2,
        #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
        Avx512,
    }

    impl Isa {
        /// The public name of this kernel.
        pub(super) fn public(self) -> Kernel {
            match self.0 {
                Kind::Avx512 => Kernel::Avx512,
                Kind::Avx2 => Kernel::Avx2,
                Kind::Baseline => Kernel::Portable,
            }
        }

        #[cfg(test)]
        pub(super) fn name(self) -> &'static str {
            self.public().name()
        }
    }

    /// The kernel `k` if this CPU runs it (checked by the standard library, cached).
    pub(super) fn of(k: Kernel) -> Option<Isa> {
        match k {
            Kernel::Portable => Some(Isa(Kind::Baseline)),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => std::arch::is_x86_feature_detected!("avx2").then_some(Isa(Kind::Avx2)),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => std::arch::is_x86_feature_detected!("avx512f").then_some(Isa(Kind::Avx512)),
            #[cfg(not(target_arch = "x86_64"))]
            _ => None,
        }
    }

    /// The best kernel this CPU runs.
    pub(super) fn best() -> Isa {
        [Kernel::Avx512, Kernel::Avx2].into_iter().find_map(of).unwrap_or(Isa(Kind::Baseline))
    }

    /// Every kernel this CPU runs, the portable one first (for tests that compare them).
    #[cfg(test)]
    pub(super) fn supported() -> Vec<Isa> {
        Kernel::available().into_iter().filter_map(of).collect()
    }

    #[cfg(target_arch = "x86_64")]
    struct Avx2;

    #[cfg(target_arch = "x86_64")]
    impl Paint for Avx2 {
        #[inline(always)]
        fn blend(dst: &mut [u32], src: &[u32]) {
            // SAFETY: only reached through `block_avx2` (or the test `blend`), which run only for an `Isa`
            // made where AVX2 was detected.
            unsafe { avx2::blend(dst, src) }
        }
    }

    #[cfg(target_arch = "x86_64")]
    struct Avx512;

    #[cfg(target_arch = "x86_64")]
    impl Paint for Avx512 {
        #[inline(always)]
        fn blend(dst: &mut [u32], src: &[u32]) {
            // SAFETY: only reached through `block_avx512` (or the test `blend`), which run only for an `Isa`
            // made where AVX-512F was detected.
            unsafe { avx512::blend(dst, src) }
        }
    }

    /// One blend with `isa`'s kernel, through the same `Paint` impls the block kernels use.
    #[cfg(test)]
    pub(super) fn blend(isa: Isa, dst: &mut [u32], src: &[u32]) {
        match isa.0 {
            #[cfg(target_arch = "x86_64")]
            Kind::Avx2 => Avx2::blend(dst, src),
            #[cfg(target_arch = "x86_64")]
            Kind::Avx512 => Avx512::blend(dst, src),
            _ => Portable::blend(dst, src),
        }
    }

    #[cfg(target_arch = "x86_64")]
    mod avx512 {
        use std::arch::x86_64::{__m512i, _mm512_loadu_si512, _mm512_mask_storeu_epi32, _mm512_maskz_loadu_epi32, _mm512_test_epi32_mask};

        /// Blend `src` into `dst` 16 lanes at a time: the lit lanes (a mask register from one test) are
        /// stored, the tail under a length mask; `dst` is never read.
        #[target_feature(enable = "avx512f")]
        #[inline]
        pub(super) unsafe fn blend(dst: &mut [u32], src: &[u32]) {
            let n = dst.len();
            assert_eq!(n, src.len(), "blend lengths");
            let (d, s) = (dst.as_mut_ptr(), src.as_ptr());
            let mut i = 0;
            while i + 16 <= n {
                // SAFETY: lanes i .. i + 16 are inside both slices.
                unsafe {
                    let v = _mm512_loadu_si512(s.add(i).cast::<__m512i>());
                    _mm512_mask_storeu_epi32(d.add(i).cast::<i32>(), _mm512_test_epi32_mask(v, v), v);
                }
                i += 16;
            }
            if i < n {
                let inside = ((1u32 << (n - i)) - 1) as u16;
                // SAFETY: only lanes i .. n (inside both slices) are loaded or stored; masked-off lanes are
                // not accessed.
                unsafe {
                    let v = _mm512_maskz_loadu_epi32(inside, s.add(i).cast::<i32>());
                    _mm512_mask_storeu_epi32(d.add(i).cast::<i32>(), _mm512_test_epi32_mask(v, v) & inside, v);
                }
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    mod avx2 {
        use std::arch::x86_64::{
            __m256i, _mm256_andnot_si256, _mm256_cmpeq_epi32, _mm256_cmpgt_epi32, _mm256_loadu_si256, _mm256_maskload_epi32,
            _mm256_maskstore_epi32, _mm256_set1_epi32, _mm256_setr_epi32, _mm256_setzero_si256,
        };

        /// Blend `src` into `dst` 8 lanes at a time, a shorter tail under a lane mask. Only lit lanes are
        /// stored (a masked store), so `dst` is never read: a read-blend-write would wait on recent stores
        /// to the same lanes (failed store-to-load forwarding: the largest single cost in a profile).
        #[target_feature(enable = "avx2")]
        #[inline]
        pub(super) unsafe fn blend(dst: &mut [u32], src: &[u32]) {
            let n = dst.len();
            assert_eq!(n, src.len(), "blend lengths");
            let (d, s) = (dst.as_mut_ptr(), src.as_ptr());
            let zero = _mm256_setzero_si256();
            let mut i = 0;
            while i + 8 <= n {
                // SAFETY: lanes i .. i + 8 are inside both slices.
                unsafe {
                    let v = _mm256_loadu_si256(s.add(i).cast::<__m256i>());
                    let lit = _mm256_andnot_si256(_mm256_cmpeq_epi32(v, zero), _mm256_set1_epi32(-1));
                    _mm256_maskstore_epi32(d.add(i).cast::<i32>(), lit, v);
                }
                i += 8;
            }
            if i < n {
                let inside = _mm256_cmpgt_epi32(_mm256_set1_epi32((n - i) as i32), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
                // SAFETY: only lanes i .. n (inside both slices) are loaded or stored; masked-off lanes are
                // not accessed.
                unsafe {
                    let v = _mm256_maskload_epi32(s.add(i).cast::<i32>(), inside);
                    let lit = _mm256_andnot_si256(_mm256_cmpeq_epi32(v, zero), inside);
                    _mm256_maskstore_epi32(d.add(i).cast::<i32>(), lit, v);
                }
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn block_avx2(t: &SeparableLut, scene: &Scene, runs: &[Run], acc: &mut [u32], out: &mut [u8]) {
        t.block::<Avx2>(scene, runs, acc, out);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn block_avx512(t: &SeparableLut, scene: &Scene, runs: &[Run], acc: &mut [u32], out: &mut [u8]) {
        t.block::<Avx512>(scene, runs, acc, out);
    }

    /// [`SeparableLut::block`] compiled for `isa` (an [`Isa`] exists only for a detected instruction set).
    pub(super) fn block(isa: Isa, t: &SeparableLut, scene: &Scene, runs: &[Run], acc: &mut [u32], out: &mut [u8]) {
        match isa.0 {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an `Isa` of this kind is made only where AVX2 was detected on this CPU.
            Kind::Avx2 => unsafe { block_avx2(t, scene, runs, acc, out) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an `Isa` of this kind is made only where AVX-512F was detected on this CPU.
            Kind::Avx512 => unsafe { block_avx512(t, scene, runs, acc, out) },
            _ => t.block::<Portable>(scene, runs, acc, out),
        }
    }
}

/// The reference: the viewpoint-based method. Each lens is a pinhole camera at its centre; it renders its
/// elemental image (the panel pixels whose centres lie in its cell) by casting each pixel's ray through the
/// pinhole into every layer, nearest the eye first, with the geometry recomputed every frame and nothing
/// tabulated. Slow and obviously correct; the look-up tables must equal it pixel for pixel.
pub fn render_viewpoint(sys: &System, scene: &Scene, cal: &Calibration, out: &mut [u8]) -> Result<()> {
    let geo = Geometry::new(sys, cal)?;
    let (nx, ny) = (geo.nx, geo.ny);
    check_output(out, nx * ny)?;
    out.fill(0);
    for b in 0..geo.my {
        for a in 0..geo.mx {
            let (cx, cy) = geo.centre(a, b);
            // The camera's elemental image: every pixel whose centre lies in this lens's cell, searched over
            // the cell's bounding box on the panel (one pixel of margin).
            let corners = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)].map(|(da, db)| {
                let (u, v) = ((a as f64 + da - geo.mx as f64 / 2.0) * geo.p, (b as f64 + db - geo.my as f64 / 2.0) * geo.p);
                (geo.cos * u - geo.sin * v + cal.shift.0, geo.sin * u + geo.cos * v + cal.shift.1)
            });
            let (x0, x1) = corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), c| (lo.min(c.0), hi.max(c.0)));
            let (y0, y1) = corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), c| (lo.min(c.1), hi.max(c.1)));
            let col = |x: f64| (x / geo.d + nx as f64 / 2.0).floor();
            let row = |y: f64| (ny as f64 / 2.0 - y / geo.d).floor();
            let (j0, j1) = ((col(x0) - 1.0).max(0.0) as usize, ((col(x1) + 2.0).max(0.0) as usize).min(nx));
            let (r0, r1) = ((row(y1) - 1.0).max(0.0) as usize, ((row(y0) + 2.0).max(0.0) as usize).min(ny));
            for r in r0..r1 {
                for j in j0..j1 {
                    let (x, y) = (geo.pixel_x(j), geo.pixel_y(r));
                    if geo.lens_of(x, y) != Some((a, b)) {
                        continue;
                    }
                    let mut colour = [0u8; 3];
                    for layer in &scene.layers {
                        // The ray from the pixel (x, y, -g) through the pinhole (cx, cy, 0) meets the plane z at
                        // the conventions' x_v = c + (x - c)(-z / g).
                        let m = -layer.z / geo.g;
                        let (xv, yv) = (cx + (x - cx) * m, cy + (y - cy) * m);
                        if let Some(i) = layer.voxel_at(xv, yv)
                            && layer.rgb[i] != [0, 0, 0]
                        {
                            colour = layer.rgb[i];
                            break;
                        }
                    }
                    out[(r * nx + j) * 3..][..3].copy_from_slice(&colour);
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    fn system(nx: usize, ny: usize, d: &str, p: &str, m: [usize; 2], gap: &str) -> System {
        let text = format!(
            "[display]\npixel_pitch = \"{d}\"\nresolution = [{nx}, {ny}]\n[lens_array]\npitch = \"{p}\"\ncount = [{}, {}]\nfocal_length = \"5.8mm\"\ndesign_wavelength = \"547nm\"\naperture = \"square\"\n[layout]\ngap = \"{gap}\"\n[eye]\nrelief = \"20mm\"\npupil_diameter = \"4mm\"\n",
            m[0], m[1]
        );
        System::from_toml(&text, "t.toml".as_ref()).unwrap()
    }

    /// Random sparse layers (about a third of the voxels lit) at random depths on both sides of the array.
    fn scene(sys: &System, n: usize, rng: &mut StdRng) -> Scene {
        let layers = (0..n)
            .map(|i| {
                let z: f64 = if rng.r#gen::<f64>() < 0.8 { -rng.gen_range(5e-3..300e-3) } else { rng.gen_range(2e-3..15e-3) };
                let (w, h) = (rng.gen_range(40..160), rng.gen_range(40..160));
                // Half the layers at the automatic pitch (a pixel step is a voxel step: contiguous runs).
                let scale = if rng.r#gen::<bool>() { 1.0 } else { rng.gen_range(0.7..1.4) };
                let pitch = sys.pixel_pitch * z.abs() / sys.gap * scale;
                let rgb = (0..w * h)
                    .map(|_| if rng.r#gen::<f64>() < 0.35 { [rng.r#gen(), rng.r#gen(), 1 + rng.r#gen::<u8>() / 2] } else { [0, 0, 0] })
                    .collect();
                Layer::new(z, pitch, w, h, rgb, format!("layer{i}")).unwrap()
            })
            .collect();
        Scene::new(layers, sys).unwrap()
    }

    fn render3(sys: &System, sc: &Scene, cal: &Calibration) -> (Vec<u8>, Vec<u8>, Option<Vec<u8>>) {
        let n = sys.resolution[0] * sys.resolution[1] * 3;
        let (mut a, mut b) = (vec![7u8; n], vec![9u8; n]);
        Lut::build(sys, &sc.layers, cal).unwrap().render(sc, &mut a).unwrap();
        render_viewpoint(sys, sc, cal, &mut b).unwrap();
        let c = SeparableLut::build(sys, &sc.layers, cal).ok().map(|t| {
            let mut c = vec![5u8; n];
            t.render(sc, &mut c).unwrap();
            c
        });
        (a, b, c)
    }

    #[test]
    fn look_up_tables_equal_the_viewpoint_reference_pixel_for_pixel() {
        let mut rng = StdRng::seed_from_u64(2024);
        // The paper's panel; odd sizes with a fractional lens/pixel ratio; an array smaller than the panel
        // (pixels outside stay black); one lens; a panel smaller than the array.
        let cases = [
            system(400, 400, "4.6um", "460um", [4, 4], "5mm"),
            system(123, 77, "4.6um", "61.3um", [5, 3], "5.74mm"),
            system(101, 99, "5um", "100um", [3, 2], "5mm"),
            system(64, 48, "4.6um", "460um", [1, 1], "5mm"),
            system(90, 90, "4.6um", "230um", [3, 3], "5mm"),
        ];
        for (k, sys) in cases.iter().enumerate() {
            for cal in [
                Calibration::default(),
                Calibration { shift: (3.3e-6, -7.1e-6), ..Calibration::default() },
                Calibration {
                    shift: (-2e-6, 1e-6),
                    lens_offsets: (0..sys.lens_count[0] * sys.lens_count[1]).map(|i| (i as f64 * 1e-7, -(i as f64) * 2e-7)).collect(),
                    ..Calibration::default()
                },
                Calibration { rotation: 0.01, shift: (1e-6, 0.0), ..Calibration::default() },
            ] {
                let sc = scene(sys, rng.gen_range(1..9), &mut rng);
                let (full, reference, sep) = render3(sys, &sc, &cal);
                let diff = full.chunks(3).zip(reference.chunks(3)).filter(|(a, b)| a != b).count();
                assert_eq!(diff, 0, "case {k}, {cal:?}: {diff} pixels differ from the reference");
                assert!(full.iter().any(|&v| v != 0), "case {k}: nothing lit, the test would be vacuous");
                match sep {
                    Some(s) => assert!(s == full, "case {k}, {cal:?}: the separable table differs"),
                    None => assert!(cal.rotation != 0.0, "the separable table refused an unrotated array"),
                }
                // Every kernel this CPU runs, on the pool or the caller's thread, gives the same bytes.
                if let Ok(t) = SeparableLut::build(sys, &sc.layers, &cal) {
                    for kern in Kernel::available() {
                        for par in [Parallelism::Rayon, Parallelism::Sequential] {
                            let mut other = vec![3u8; full.len()];
                            t.render_kernel(&sc, &mut other, par, kern).unwrap();
                            assert!(other == full, "case {k}: the {kern:?} kernel ({par:?}) differs");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn every_blend_kernel_equals_the_plain_loop_on_seeded_runs() {
        // Lengths around the 8- and 16-lane steps and their tails, voxels black about a third of the time.
        let mut rng = StdRng::seed_from_u64(7);
        let isas = kernel::supported();
        // Kernels this CPU lacks are not tested here: say which were.
        eprintln!("blend kernels tested: {:?}", isas.iter().map(|i| i.name()).collect::<Vec<_>>());
        for n in (0..70).chain([100, 255, 256, 257]) {
            for _ in 0..20 {
                let src: Vec<u32> = (0..n).map(|_| if rng.gen_bool(0.35) { 0 } else { rng.gen_range(1..1 << 24) }).collect();
                let start: Vec<u32> = (0..n).map(|_| rng.gen_range(0..1 << 24)).collect();
                let mut want = start.clone();
                for (d, &v) in want.iter_mut().zip(&src) {
                    if v != 0 {
                        *d = v;
                    }
                }
                for &isa in &isas {
                    // A guard voxel either side must survive: no lane outside the run is written.
                    let mut dst = [vec![u32::MAX], start.clone(), vec![u32::MAX]].concat();
                    kernel::blend(isa, &mut dst[1..n + 1], &src);
                    assert_eq!(dst[1..n + 1], want[..], "{isa:?}, n = {n}");
                    assert_eq!((dst[0], dst[n + 1]), (u32::MAX, u32::MAX), "{isa:?}, n = {n}: wrote outside the run");
                }
            }
        }
    }

    #[test]
    fn near_layers_hide_far_ones_black_is_transparent_and_empty_is_black() {
        let sys = system(40, 40, "4.6um", "92um", [2, 2], "5mm");
        let lit = |z: f64, colour: [u8; 3], name: &str| Layer::new(z, 20e-6, 200, 200, vec![colour; 200 * 200], name).unwrap();
        let black = |z: f64| Layer::new(z, 20e-6, 200, 200, vec![[0, 0, 0]; 200 * 200], "black").unwrap();
        let n = 40 * 40 * 3;
        let run = |layers: Vec<Layer>| {
            let sc = Scene::new(layers, &sys).unwrap();
            let mut out = vec![1u8; n];
            Lut::build(&sys, &sc.layers, &Calibration::default()).unwrap().render(&sc, &mut out).unwrap();
            out
        };
        // The layer nearer the eye (z = -10 mm) wins over the farther one (z = -40 mm), in either file order.
        for layers in [
            vec![lit(-10e-3, [200, 0, 0], "near"), lit(-40e-3, [0, 0, 200], "far")],
            vec![lit(-40e-3, [0, 0, 200], "far"), lit(-10e-3, [200, 0, 0], "near")],
        ] {
            assert!(run(layers).chunks(3).all(|p| p == [200, 0, 0]));
        }
        // A black near layer is transparent.
        assert!(run(vec![black(-10e-3), lit(-40e-3, [0, 0, 200], "far")]).chunks(3).all(|p| p == [0, 0, 200]));
        // An all-black scene renders black.
        assert!(run(vec![black(-10e-3), black(-40e-3)]).iter().all(|&v| v == 0));
    }

    #[test]
    fn tables_refuse_a_scene_they_were_not_built_for_and_report_their_size() {
        let sys = system(400, 400, "4.6um", "460um", [4, 4], "5mm");
        let mut rng = StdRng::seed_from_u64(1);
        let sc = scene(&sys, 8, &mut rng);
        let lut = Lut::build(&sys, &sc.layers, &Calibration::default()).unwrap();
        assert_eq!(lut.bytes() as u64, sys.lut_bytes(8));
        let sep = SeparableLut::build(&sys, &sc.layers, &Calibration::default()).unwrap();
        assert!(sep.bytes() * 10 < lut.bytes(), "{} vs {}", sep.bytes(), lut.bytes());
        let other = scene(&sys, 8, &mut rng);
        let mut out = vec![0u8; 400 * 400 * 3];
        assert!(lut.render(&other, &mut out).unwrap_err().to_string().starts_with("scene:"));
        assert!(sep.render(&sc, &mut out[..10]).unwrap_err().to_string().starts_with("output:"));
        let bad = Calibration { lens_offsets: vec![(0.0, 0.0); 3], ..Calibration::default() };
        assert!(Lut::build(&sys, &sc.layers, &bad).unwrap_err().to_string().starts_with("calibration.lens_offsets:"));
    }
}
