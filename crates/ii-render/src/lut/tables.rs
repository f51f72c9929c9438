//! The two look-up tables: the full one (one voxel index per pixel per layer, any calibration) and the compact
//! separable one of an unrotated array with its render plan, and the checks they share.

use super::geometry::Geometry;
use super::kernel::{self, Kernel, Paint};
use super::{Calibration, NONE, Parallelism};
use crate::error::{Error, Result};
use crate::scene::{Layer, Scene};
use crate::system::System;
use rayon::prelude::*;

/// The shortest mean contiguous piece (pixels) a (lens, layer) segment is split into before the plan looks
/// its columns up one by one instead.
const MIN_PIECE: usize = 8;

/// The most pixel rows per block of the separable plan: the unit rayon splits a frame into, with one accumulator
/// of `block Nx` voxels.
const BLOCK: usize = 8;

/// The RGB bytes a block of the separable plan is sized to (12 KiB): a wide panel gets fewer rows per block
/// ([`block_rows`]), so that a block's output rows and accumulator (`u32`, 4/3 of the RGB: 28 KiB in all)
/// stay in a core's L1 data cache (32-48 KiB) while every layer is painted over them.
const BLOCK_BYTES: usize = 12 << 10;

/// Pixel rows per block for a panel `nx` pixels wide: [`BLOCK_BYTES`] of RGB rows, between 1 and [`BLOCK`]
/// rows (8 at 400 pixels, 2 at 1920, 1 at 3840).
pub(super) fn block_rows(nx: usize) -> usize {
    (BLOCK_BYTES / (3 * nx.max(1))).clamp(1, BLOCK)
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
/// words (shifts and ors), the remainder byte by byte. The reference of [`kernel::unpack`], which frames use.
#[inline(always)]
pub(super) fn unpack(src: &[u32], dst: &mut [u8]) {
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
        Self::build_with(sys, layers, cal, Parallelism::Rayon)
    }

    /// [`build`](Self::build) on the rayon pool or the caller's thread alone (the same table either way).
    pub fn build_with(sys: &System, layers: &[Layer], cal: &Calibration, par: Parallelism) -> Result<Self> {
        let geo = Geometry::new(sys, cal)?;
        let (nx, ny, nl) = (geo.nx, geo.ny, layers.len());
        let mut index = vec![NONE; nx * ny * nl];
        let pixel_row = |(r, row): (usize, &mut [u32])| {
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
        };
        match par {
            Parallelism::Rayon => index.par_chunks_mut(nx * nl).enumerate().for_each(pixel_row),
            Parallelism::Sequential => index.chunks_mut(nx * nl).enumerate().for_each(pixel_row),
        }
        Ok(Lut { nx, ny, layers: nl, index, sig: signature(layers) })
    }

    /// Bytes of the table.
    pub fn bytes(&self) -> usize {
        self.index.len() * std::mem::size_of::<u32>()
    }

    /// Render `scene` into `out` (RGB, row-major from the top row, `3 Nx Ny` bytes).
    pub fn render(&self, scene: &Scene, out: &mut [u8]) -> Result<()> {
        self.render_with(scene, out, Parallelism::Rayon)
    }

    /// [`render`](Self::render) on the rayon pool or the caller's thread alone (the same bytes either way).
    pub fn render_with(&self, scene: &Scene, out: &mut [u8], par: Parallelism) -> Result<()> {
        check(&self.sig, scene, out, self.nx * self.ny)?;
        let (nx, nl) = (self.nx, self.layers);
        let pixel_row = |(row, idx): (&mut [u8], &[u32])| {
            for (px, ix) in row.chunks_exact_mut(3).zip(idx.chunks_exact(nl)) {
                let v = first_visible(&scene.layers, ix.iter().copied().enumerate());
                unpack(&[v], px);
            }
        };
        match par {
            Parallelism::Rayon => out.par_chunks_mut(nx * 3).zip(self.index.par_chunks(nx * nl)).for_each(pixel_row),
            Parallelism::Sequential => out.chunks_mut(nx * 3).zip(self.index.chunks(nx * nl)).for_each(pixel_row),
        }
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
    /// Pixel rows per block ([`block_rows`]).
    block: usize,
    /// The render plan: per block of `block` pixel rows, the runs to paint, farthest layer first
    /// (`block_start[i]..block_start[i + 1]`).
    runs: Vec<Run>,
    block_start: Vec<usize>,
    /// The composite plan: per lens row `b`, its segments `segs[seg_start[b]..seg_start[b + 1]]`, pixel
    /// columns inside one lens column where every layer is contiguous, looked up or absent throughout.
    segs: Vec<Segment>,
    seg_start: Vec<usize>,
    /// `seg_cols[s L + l]`: layer `l`'s voxel column at segment `s`'s first pixel (the rest follow one
    /// voxel per pixel), [`NONE`] where the layer is absent, [`LOOKUP`] where each column is looked up.
    seg_cols: Vec<u32>,
    sig: Signature,
    /// The paint kernel chosen by timing on the first frame ([`SeparableLut::choose_kernel`]), and what later
    /// frames re-time ([`RECHECK_FIRST`]).
    choice: std::sync::OnceLock<Chosen>,
}

/// The paint kernel a plan chose by timing every kernel the CPU runs on one of its frames.
#[derive(Clone, Debug, PartialEq)]
pub struct KernelChoice {
    /// The fastest.
    pub kernel: Kernel,
    /// Each kernel's median one-thread frame over the rounds it was timed in, seconds, in
    /// [`Kernel::available`]'s order.
    pub frame_s: Vec<(Kernel, f64)>,
    /// Interleaved rounds: every kernel in the first [`FULL_ROUNDS`], the contenders in the rest.
    pub rounds: usize,
}

/// The most rounds of [`SeparableLut::choose_kernel`].
pub const CHOICE_ROUNDS: usize = 9;

/// The median of a non-empty list (sorted in place).
fn median_of(t: &mut [f64]) -> f64 {
    t.sort_by(f64::total_cmp);
    let n = t.len();
    if n % 2 == 1 { t[n / 2] } else { 0.5 * (t[n / 2 - 1] + t[n / 2]) }
}

/// The time after which [`SeparableLut::choose_kernel`] starts no further round, seconds (the first round
/// always runs whole).
pub const CHOICE_BUDGET_S: f64 = 0.15;

/// After the first [`FULL_ROUNDS`], [`SeparableLut::choose_kernel`] times only the kernels whose fastest frame
/// is within this factor of the fastest kernel's: the close contenders, which noise could reorder.
pub const CONTENDER: f64 = 1.25;

/// The rounds of [`SeparableLut::choose_kernel`] that time every kernel (budget allowing) before any is left
/// out: with one, a single frame slowed by the machine (a burst of another process's work) left the fastest
/// kernel out for good.
pub const FULL_ROUNDS: usize = 2;

/// The first frame after the choice at which a plan times its contenders again ([`SeparableLut::render_with`]);
/// it does so again at every power of two up to [`RECHECK_LAST`]: frames 64, 128, ..., 65536.
pub const RECHECK_FIRST: u64 = 64;

/// The last frame at which a plan times its contenders again.
pub const RECHECK_LAST: u64 = 1 << 16;

/// The kernels timed again: those whose median frame in the first choice was within this factor of the chosen
/// kernel's. Wider than [`CONTENDER`], since the first choice may have been timed while the machine was busy.
pub const RECHECK_BAND: f64 = 2.0;

/// A plan's kernel once chosen: the first choice, the kernel in use, and every timing so far.
#[derive(Debug)]
struct Chosen {
    isas: Vec<kernel::Isa>,
    first: KernelChoice,
    /// Index into `isas` of the kernel frames are rendered by.
    in_use: std::sync::atomic::AtomicUsize,
    /// Frames rendered by [`SeparableLut::render_with`] since the choice.
    frames: std::sync::atomic::AtomicU64,
    /// Per kernel, its one-thread frames in the choice, and in the re-checks. Locked only by a re-check.
    times: std::sync::Mutex<Timings>,
    /// Whether a kernel is timed again ([`RECHECK_BAND`]).
    band: Vec<bool>,
    rechecks: std::sync::atomic::AtomicUsize,
}

impl Clone for Chosen {
    fn clone(&self) -> Self {
        use std::sync::atomic::Ordering::Relaxed;
        Chosen {
            isas: self.isas.clone(),
            first: self.first.clone(),
            in_use: self.in_use.load(Relaxed).into(),
            frames: self.frames.load(Relaxed).into(),
            times: std::sync::Mutex::new(self.times.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone()),
            band: self.band.clone(),
            rechecks: self.rechecks.load(Relaxed).into(),
        }
    }
}

/// Per kernel, its one-thread frames: `choice[k]` in the first choice, `later[k]` in the re-checks.
#[derive(Clone, Debug, Default)]
pub(super) struct Timings {
    pub(super) choice: Vec<Vec<f64>>,
    pub(super) later: Vec<Vec<f64>>,
}

/// The re-checks after which their own timings alone rank the kernels.
pub const RECHECKS_ALONE: usize = 3;

/// A re-check moves to another kernel only if its median is below the kernel in use's by this factor: kernels
/// within a few per cent of each other would otherwise trade places on a busy machine's noise.
pub const SWITCH_MARGIN: f64 = 1.1;

/// A re-check's rule on timings alone: one more frame of every kernel of `band` by `frame(k)`, appended to
/// `t.later[k]`; returns the kernel of `band` with the fastest median if it beats the kernel in use,
/// `in_use`, by [`SWITCH_MARGIN`], else `in_use`. The medians are over the re-checks' frames alone once there
/// are [`RECHECKS_ALONE`] of them, and before that over the choice's and the re-checks' together (the
/// choice's may have been timed while the machine was busy, and may be up to [`CHOICE_ROUNDS`] of them).
pub(super) fn recheck_by(t: &mut Timings, band: &[bool], in_use: usize, mut frame: impl FnMut(usize) -> Result<f64>) -> Result<usize> {
    let n = band.len();
    t.later.resize(n, Vec::new());
    for k in (0..n).filter(|&k| band[k]) {
        let s = frame(k)?;
        t.later[k].push(s);
    }
    let median: Vec<f64> = (0..n)
        .map(|k| {
            let later = &t.later[k];
            let mut v = if later.len() >= RECHECKS_ALONE { later.clone() } else { [&t.choice[k][..], &later[..]].concat() };
            median_of(&mut v)
        })
        .collect();
    let best = (0..n).filter(|&k| band[k]).min_by(|&a, &b| median[a].total_cmp(&median[b])).expect("the chosen kernel is in the band");
    Ok(if SWITCH_MARGIN * median[best] < median[in_use] { best } else { in_use })
}

/// The rule of [`SeparableLut::choose_kernel`] on timings alone: `frame(k)` times one frame of kernel `k` of
/// `n`, `elapsed()` is the time since the choice began. Interleaved rounds, every kernel in the first
/// [`FULL_ROUNDS`], then the contenders ([`CONTENDER`]), up to [`CHOICE_ROUNDS`] rounds while `elapsed()` is
/// under [`CHOICE_BUDGET_S`] (the first round always runs whole). Returns the kernel with the fastest median
/// frame, every kernel's median, the rounds run, and every kernel's frames.
#[allow(clippy::type_complexity)]
pub(super) fn choose_by(
    n: usize,
    mut frame: impl FnMut(usize) -> Result<f64>,
    elapsed: impl Fn() -> f64,
) -> Result<(usize, Vec<f64>, usize, Vec<Vec<f64>>)> {
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); n];
    let mut rounds = 0;
    while rounds < CHOICE_ROUNDS && (rounds == 0 || elapsed() < CHOICE_BUDGET_S) {
        let fastest = |t: &[f64]| t.iter().copied().fold(f64::INFINITY, f64::min);
        let lead = times.iter().map(|t| fastest(t)).fold(f64::INFINITY, f64::min);
        for (k, t) in times.iter_mut().enumerate() {
            if rounds >= FULL_ROUNDS && fastest(t) > CONTENDER * lead {
                continue;
            }
            t.push(frame(k)?);
        }
        rounds += 1;
    }
    let median: Vec<f64> = times.iter().map(|t| median_of(&mut t.clone())).collect();
    let i = (0..n).min_by(|&a, &b| median[a].total_cmp(&median[b])).expect("at least one kernel");
    Ok((i, median, rounds, times))
}

/// A segment's layer whose columns are looked up one by one (see [`SeparableLut::build`]).
const LOOKUP: u32 = u32::MAX - 1;

/// Pixel columns `[j0, j0 + len)` of lens column `a`, within one lens row: the unit the composite kernels
/// work on, every layer of it one contiguous voxel run (or absent, or looked up).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Segment {
    j0: u32,
    len: u32,
    a: u32,
}

/// Pixels `[dst, dst + len)` of one pixel row that see layer `layer` through one lens. When `src` is set the
/// voxels are the contiguous run `packed[src..src + len]` of that layer (always so at the automatic voxel
/// pitch, where a pixel step is a voxel step); otherwise each column is looked up in `cols` (with the voxel
/// row `row`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Run {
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
        // The plan: per block of `block` pixel rows, every (row, lens, layer) run, farthest layer first, and
        // within a layer by column and then row (consecutive runs read neighbouring voxel rows). Only a
        // pixel's own runs need the far-to-near order.
        let mut runs = Vec::new();
        let block = block_rows(nx);
        let mut block_start = Vec::with_capacity(ny.div_ceil(block) + 1);
        for r0 in (0..ny).step_by(block) {
            block_start.push(runs.len());
            let first = runs.len();
            for r in r0..(r0 + block).min(ny) {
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
        // The composite plan: each lens's pixel span cut wherever any layer's piece starts or ends, so that
        // inside a segment every layer is one contiguous run, one looked-up piece, or absent.
        let (mut csegs, mut seg_start, mut seg_cols) = (Vec::new(), Vec::with_capacity(my + 1), Vec::new());
        for b in 0..my {
            seg_start.push(csegs.len());
            for a in 0..mx {
                let pieces = &segs[(b * mx + a) * nl..][..nl];
                let mut cuts: Vec<usize> = pieces.iter().flatten().flat_map(|&(j0, j1, _)| [j0, j1]).collect();
                cuts.sort_unstable();
                cuts.dedup();
                for w in cuts.windows(2) {
                    let (p, q) = (w[0], w[1]);
                    let col = |l: usize| match pieces[l].iter().find(|&&(j0, j1, _)| j0 <= p && p < j1) {
                        Some(&(j0, _, Some(c0))) => c0 + (p - j0) as u32,
                        Some(&(_, _, None)) => LOOKUP,
                        None => NONE,
                    };
                    let cs: Vec<u32> = (0..nl).map(col).collect();
                    if cs.iter().any(|&c| c != NONE) {
                        csegs.push(Segment { j0: p as u32, len: (q - p) as u32, a: a as u32 });
                        seg_cols.extend(cs);
                    }
                }
            }
        }
        seg_start.push(csegs.len());
        Ok(SeparableLut {
            nx,
            ny,
            layers: nl,
            lens_col,
            lens_row,
            rows,
            cols,
            block,
            runs,
            block_start,
            segs: csegs,
            seg_start,
            seg_cols,
            sig: signature(layers),
            choice: std::sync::OnceLock::new(),
        })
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
            + self.segs.len() * std::mem::size_of::<Segment>()
            + self.seg_start.len() * std::mem::size_of::<usize>()
            + self.seg_cols.len() * std::mem::size_of::<u32>()
    }

    /// Render `scene` into `out` (RGB, row-major from the top row).
    ///
    /// Painter's order per lens and pixel row: layers from the farthest to the nearest, each overwriting the
    /// row with its non-black voxels, which gives the nearest non-black voxel (the same pixels as the
    /// front-to-back search). A contiguous run is a blend of the lit voxels of one voxel row by the paint
    /// kernel chosen on the first frame ([`choose_kernel`](Self::choose_kernel)); other runs look up each
    /// column.
    pub fn render(&self, scene: &Scene, out: &mut [u8]) -> Result<()> {
        self.render_with(scene, out, Parallelism::Rayon)
    }

    /// Choose the kernel by measurement, once per plan: render `scene` into `out` on the calling thread by
    /// every kernel this CPU runs, in [`FULL_ROUNDS`] interleaved rounds, then in further rounds by the
    /// contenders alone (those whose fastest frame is within [`CONTENDER`] of the fastest so far), up to
    /// [`CHOICE_ROUNDS`] rounds while the timing has taken under [`CHOICE_BUDGET_S`] (the first round always
    /// runs whole), and keep the kernel with the fastest median frame (what a render loop sees; the fastest
    /// single frame is noisier). Later calls return the first choice; later frames may change the kernel in
    /// use ([`render_with`](Self::render_with)).
    /// `out` holds the frame (every kernel gives the same bytes). The first frame of
    /// [`render`](Self::render) calls this.
    pub fn choose_kernel(&self, scene: &Scene, out: &mut [u8]) -> Result<&KernelChoice> {
        if let Some(c) = self.choice.get() {
            return Ok(&c.first);
        }
        let isas = kernel::supported();
        let started = std::time::Instant::now();
        let frame = |i: usize| self.timed_frame(scene, out, isas[i]);
        let (i, median, rounds, times) = choose_by(isas.len(), frame, || started.elapsed().as_secs_f64())?;
        let band = median.iter().map(|&m| m <= RECHECK_BAND * median[i]).collect();
        let first = KernelChoice { kernel: isas[i].public(), frame_s: isas.iter().map(|k| k.public()).zip(median).collect(), rounds };
        let chosen = Chosen {
            isas,
            first,
            in_use: i.into(),
            frames: 0.into(),
            times: std::sync::Mutex::new(Timings { choice: times, later: Vec::new() }),
            band,
            rechecks: 0.into(),
        };
        // Two threads rendering a first frame at once both measure; the first to finish is kept.
        let _ = self.choice.set(chosen);
        Ok(&self.choice.get().expect("set above").first)
    }

    /// The kernel chosen by [`choose_kernel`](Self::choose_kernel), once a frame has been rendered.
    pub fn kernel_choice(&self) -> Option<&KernelChoice> {
        self.choice.get().map(|c| &c.first)
    }

    /// The kernel frames are rendered by now: the first choice, or the one a later re-check found faster
    /// ([`render_with`](Self::render_with)); `None` before the first frame.
    pub fn kernel_in_use(&self) -> Option<Kernel> {
        self.choice.get().map(|c| c.isas[c.in_use.load(std::sync::atomic::Ordering::Relaxed)].public())
    }

    /// How many re-checks have run.
    pub fn rechecks(&self) -> usize {
        self.choice.get().map_or(0, |c| c.rechecks.load(std::sync::atomic::Ordering::Relaxed))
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
    ///
    /// The first frame chooses the kernel ([`choose_kernel`](Self::choose_kernel)). Frames [`RECHECK_FIRST`],
    /// 128, 256, ... [`RECHECK_LAST`] after it are each rendered on the calling thread once by every kernel of
    /// [`RECHECK_BAND`], timed, and the kernel with the fastest median is used from then on if it beats the
    /// kernel in use by [`SWITCH_MARGIN`] ([`kernel_in_use`](Self::kernel_in_use); the median over the
    /// re-checks' timings alone from the
    /// [`RECHECKS_ALONE`]th, frame 256): a first choice timed while the machine was busy is corrected, at the
    /// cost of 11 slower frames in 65536.
    pub fn render_with(&self, scene: &Scene, out: &mut [u8], par: Parallelism) -> Result<()> {
        use std::sync::atomic::Ordering::Relaxed;
        let Some(c) = self.choice.get() else {
            // The timing renders the frame.
            return self.choose_kernel(scene, out).map(|_| ());
        };
        // Only frames that render count (a refused scene is refused here, before the count).
        check(&self.sig, scene, out, self.nx * self.ny)?;
        let n = c.frames.fetch_add(1, Relaxed) + 1;
        if (RECHECK_FIRST..=RECHECK_LAST).contains(&n) && n.is_power_of_two() {
            // Another thread re-checking leaves this frame to the kernel in use; a panic in one left the timings
            // whole (each is appended once timed), so they are used as they are.
            let times = match c.times.try_lock() {
                Ok(t) => Some(t),
                Err(std::sync::TryLockError::Poisoned(p)) => Some(p.into_inner()),
                Err(std::sync::TryLockError::WouldBlock) => None,
            };
            if let Some(mut times) = times {
                let frame = |k: usize| self.timed_frame(scene, out, c.isas[k]);
                let best = recheck_by(&mut times, &c.band, c.in_use.load(Relaxed), frame)?;
                c.in_use.store(best, Relaxed);
                c.rechecks.fetch_add(1, Relaxed);
                return Ok(());
            }
        }
        self.render_isa(scene, out, c.isas[c.in_use.load(Relaxed)], par)
    }

    /// One frame by `isa` on the calling thread, timed (the kernel choice's and the re-checks' unit), seconds.
    fn timed_frame(&self, scene: &Scene, out: &mut [u8], isa: kernel::Isa) -> Result<f64> {
        let clock = std::time::Instant::now();
        self.render_isa(scene, out, isa, Parallelism::Sequential)?;
        Ok(clock.elapsed().as_secs_f64())
    }

    fn render_isa(&self, scene: &Scene, out: &mut [u8], simd: kernel::Isa, par: Parallelism) -> Result<()> {
        check(&self.sig, scene, out, self.nx * self.ny)?;
        let (nx, block) = (self.nx, self.block);
        if simd.composites() {
            let rows =
                |(i, rows_out): (usize, &mut [u8]), acc: &mut Vec<u32>| kernel::composite_rows(simd, self, scene, i * block, rows_out, acc);
            match par {
                Parallelism::Sequential => {
                    let mut acc = vec![0u32; nx];
                    out.chunks_mut(nx * 3 * block).enumerate().for_each(|b| rows(b, &mut acc))
                }
                Parallelism::Rayon => {
                    out.par_chunks_mut(nx * 3 * block).enumerate().for_each_init(|| vec![0u32; nx], |acc, b| rows(b, acc))
                }
            }
            return Ok(());
        }
        let paint = |(i, rows_out): (usize, &mut [u8]), acc: &mut Vec<u32>| {
            let runs = &self.runs[self.block_start[i]..self.block_start[i + 1]];
            kernel::block(simd, self, scene, runs, acc, rows_out);
        };
        // The lit-copy kernel paints the RGB rows themselves and needs no accumulator.
        let acc_len = if simd.paints_rgb() { 0 } else { nx * block };
        match par {
            Parallelism::Sequential => {
                let mut acc = vec![0u32; acc_len];
                out.chunks_mut(nx * 3 * block).enumerate().for_each(|b| paint(b, &mut acc));
            }
            Parallelism::Rayon => {
                out.par_chunks_mut(nx * 3 * block).enumerate().for_each_init(|| vec![0u32; acc_len], |acc, b| paint(b, acc))
            }
        }
        Ok(())
    }

    /// One block of pixel rows: clear, paint every run (farthest layer first), write RGB. Inlined into each
    /// kernel so that it is compiled for that kernel's instruction set.
    #[inline(always)]
    pub(super) fn block<P: Paint>(&self, scene: &Scene, runs: &[Run], acc: &mut [u32], rows_out: &mut [u8]) {
        let nx = self.nx;
        acc.fill(0);
        for run in runs {
            let layer = &scene.layers[run.layer as usize];
            let (d0, len) = (run.dst as usize, run.len as usize);
            let acc = &mut acc[run.k as usize * nx..][..nx];
            if run.src != NONE {
                let c0 = run.src - run.row * layer.width as u32;
                P::paint(&mut acc[d0..d0 + len], layer, run.row, c0);
            } else {
                self.each_looked_up(run, layer, |j, v| acc[j] = v);
            }
        }
        for (row, row_out) in acc.chunks_exact(nx).zip(rows_out.chunks_exact_mut(nx * 3)) {
            kernel::unpack(row, row_out);
        }
    }

    /// One block of pixel rows by the lit-copy kernel: clear the RGB rows, then paint every run (farthest layer
    /// first) by copying the lit voxels it meets as RGB bytes straight into them ([`kernel::copy_lit_runs`]).
    /// No accumulator and no packing: each lit voxel's 3 bytes are read once and written once per run. A
    /// looked-up run tests each packed voxel and writes its 3 bytes. It trusts a layer's `rgb`, `packed` and
    /// lit runs to agree, as [`Layer::new`] makes them.
    #[inline(always)]
    pub(super) fn block_lit_rgb(&self, scene: &Scene, runs: &[Run], rows_out: &mut [u8]) {
        let nx = self.nx;
        rows_out.fill(0);
        for run in runs {
            let layer = &scene.layers[run.layer as usize];
            let (d0, len) = (run.dst as usize, run.len as usize);
            let out = &mut rows_out[run.k as usize * nx * 3..][..nx * 3];
            if run.src != NONE {
                let c0 = run.src - run.row * layer.width as u32;
                kernel::copy_lit_runs(&mut out[3 * d0..3 * (d0 + len)], layer, run.row, c0);
            } else {
                self.each_looked_up(run, layer, |j, v| out[3 * j..3 * j + 3].copy_from_slice(&v.to_le_bytes()[..3]));
            }
        }
    }

    /// The lit voxels of a run whose columns are looked up one by one (`src` is [`NONE`]): `paint(j, voxel)` for
    /// every pixel column `j` of the run whose voxel is lit, in order. Shared by the paint kernels.
    #[inline(always)]
    fn each_looked_up(&self, run: &Run, layer: &Layer, mut paint: impl FnMut(usize, u32)) {
        let (nx, nl) = (self.nx, self.layers);
        let src = &layer.packed[run.row as usize * layer.width..][..layer.width];
        for j in run.dst as usize..(run.dst + run.len) as usize {
            let c = self.cols[(run.lens_row as usize * nx + j) * nl + run.layer as usize];
            if c != NONE && src[c as usize] != 0 {
                paint(j, src[c as usize]);
            }
        }
    }

    /// The pixel rows from `r0` whose RGB bytes are `rows_out`, composited: per pixel row and segment, the lit
    /// layers' voxel runs are combined nearest first, `W` pixels at a time in registers
    /// ([`kernel::composite`]), into one row buffer `acc` that is written once per pixel and then packed as
    /// RGB. Layers whose voxel row is black over the segment are skipped (sparse scenes are faster). Inlined
    /// into each kernel so that it is compiled for that kernel's instruction set.
    #[inline(always)]
    pub(super) fn composite_rows<const W: usize>(&self, scene: &Scene, r0: usize, rows_out: &mut [u8], acc: &mut [u32]) {
        let (nx, ny, nl) = (self.nx, self.ny, self.layers);
        let row = &mut acc[..nx];
        let mut srcs: [&[u32]; crate::layer::MAX_LAYERS] = [&[]; crate::layer::MAX_LAYERS];
        for (r, row_out) in (r0..ny).zip(rows_out.chunks_exact_mut(nx * 3)) {
            row.fill(0);
            let b = self.lens_row[r];
            if b != NONE {
                let b = b as usize;
                for (s, seg) in self.segs.iter().enumerate().take(self.seg_start[b + 1]).skip(self.seg_start[b]) {
                    let (j0, len) = (seg.j0 as usize, seg.len as usize);
                    let cols = &self.seg_cols[s * nl..][..nl];
                    let vrows = &self.rows[(seg.a as usize * ny + r) * nl..][..nl];
                    // The active layers, and the pixels [p0, p1) where any of them is lit: the rest of the
                    // segment stays black.
                    let (mut n, mut lookup, mut p0, mut p1) = (0, false, len as u32, 0);
                    for (l, (&c0, &vr)) in cols.iter().zip(vrows).enumerate() {
                        if c0 == NONE || vr == NONE {
                            continue;
                        }
                        if c0 == LOOKUP {
                            lookup = true;
                            break;
                        }
                        let layer = &scene.layers[l];
                        let (lo, hi) = layer.lit_span[vr as usize];
                        if hi > c0 && lo < c0 + len as u32 {
                            srcs[n] = &layer.packed[vr as usize * layer.width + c0 as usize..][..len];
                            n += 1;
                            p0 = p0.min(lo.saturating_sub(c0));
                            p1 = p1.max((hi - c0).min(len as u32));
                        }
                    }
                    let dst = &mut row[j0..j0 + len];
                    if lookup {
                        self.look_up(scene, b, seg, cols, vrows, dst);
                    } else if n > 0 {
                        let (p0, p1) = (p0 as usize, p1 as usize);
                        for s in &mut srcs[..n] {
                            *s = &s[p0..p1];
                        }
                        kernel::composite::<W>(&mut dst[p0..p1], &srcs[..n]);
                    }
                }
            }
            kernel::unpack(row, row_out);
        }
    }

    /// A segment with a looked-up layer, pixel by pixel: the nearest lit voxel along each pixel's layers.
    fn look_up(&self, scene: &Scene, b: usize, seg: &Segment, cols: &[u32], vrows: &[u32], dst: &mut [u32]) {
        let (nx, nl) = (self.nx, self.layers);
        for (k, d) in dst.iter_mut().enumerate() {
            let j = seg.j0 as usize + k;
            let index = cols.iter().zip(vrows).enumerate().map(|(l, (&c0, &vr))| {
                let c = match c0 {
                    LOOKUP => self.cols[(b * nx + j) * nl + l],
                    NONE => NONE,
                    _ => c0 + k as u32,
                };
                let w = scene.layers[l].width as u32;
                (l, if c == NONE || vr == NONE { NONE } else { vr * w + c })
            });
            *d = first_visible(&scene.layers, index);
        }
    }
}
