//! The paint kernels of the separable table: plain Rust, and block kernels for AVX-512 and AVX2 (the portable
//! build targets baseline x86-64).
//!
//! - `avx512` and `avx2` paint a run in full-width steps (16 or 8 voxels) and a tail under a lane mask,
//!   storing only the lit lanes with a masked store, so the frame is never read.
//! - `avx2-select` is the portable loop (read, select, write every lane) compiled for AVX2: no masked
//!   store, whose cost differs most between CPUs.
//! - `composite`, `composite-avx2` and `composite-avx512` work on another plan of the same table: per pixel
//!   row and lens segment, the layers' voxel runs are combined nearest first, 16 pixels at a time in
//!   registers ([`composite`]), so each output pixel is written once and no accumulator of the block is
//!   painted eight times. Plain Rust, compiled for the baseline, AVX2 and AVX-512F.
//!
//! - `lit-copy` paints the runs in the same order, but copies only the lit runs of each voxel row
//!   ([`Layer::lit_runs`](crate::scene::Layer::lit_runs), found when the layer is made, with an index by
//!   column), as RGB bytes straight into the output rows: no select, no accumulator and no packing, and work
//!   in proportion to the lit voxels rather than to the pixels times the layers.
//!
//! Which is fastest depends on the CPU, not on its instruction set. On a Xeon with AVX-512 the masked stores
//! won; on an AMD EPYC with AVX2 the masked `avx2` kernel took twice the portable loop's time. So the
//! kernel is chosen by timing each one the CPU runs on the plan's first frame
//! ([`SeparableLut::choose_kernel`](super::SeparableLut::choose_kernel)), and timed again at frames 64, 128, ...
//! ([`SeparableLut::render_with`](super::SeparableLut::render_with), `kernel_in_use`); `metaii bench render`
//! reports the choice, the kernel in use after its frames, and every kernel's one-thread time. All kernels
//! give the same bytes (integer selects only; tested).
#![allow(unsafe_code)]

use super::tables::{Run, SeparableLut};
use crate::scene::{Layer, Scene};

/// The paint kernels of [`SeparableLut`]: plain Rust, and explicit SIMD for x86-64 chosen at run time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// Plain Rust, vectorised by the compiler for the build's target.
    Portable,
    /// 8 voxels per step with masked stores (x86-64 with AVX2).
    Avx2,
    /// The portable loop compiled for AVX2: every lane read, selected and written (x86-64 with AVX2).
    Avx2Select,
    /// 16 voxels per step with masked stores (x86-64 with AVX-512F).
    Avx512,
    /// The composite plan in plain Rust: per pixel row and lens segment, the layers combined nearest first
    /// in registers, each output pixel written once ([`composite`]).
    Composite,
    /// The composite plan compiled for AVX2 (x86-64 with AVX2).
    CompositeAvx2,
    /// The composite plan compiled for AVX-512F (x86-64 with AVX-512F).
    CompositeAvx512,
    /// The paint plan copying only each voxel row's lit runs (plain Rust): a sparse scene costs its lit
    /// voxels.
    LitCopy,
}

impl Kernel {
    /// `"portable"`, `"avx2"`, `"avx2-select"`, `"avx512"`, `"composite"`, `"composite-avx2"`,
    /// `"composite-avx512"` or `"lit-copy"`.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Portable => "portable",
            Kernel::Avx2 => "avx2",
            Kernel::Avx2Select => "avx2-select",
            Kernel::Avx512 => "avx512",
            Kernel::Composite => "composite",
            Kernel::CompositeAvx2 => "composite-avx2",
            Kernel::CompositeAvx512 => "composite-avx512",
            Kernel::LitCopy => "lit-copy",
        }
    }

    /// The kernels this CPU runs, the portable one first.
    pub fn available() -> Vec<Kernel> {
        [
            Kernel::Portable,
            Kernel::Avx2,
            Kernel::Avx2Select,
            Kernel::Avx512,
            Kernel::Composite,
            Kernel::CompositeAvx2,
            Kernel::CompositeAvx512,
            Kernel::LitCopy,
        ]
        .into_iter()
        .filter(|&k| of(k).is_some())
        .collect()
    }
}

/// How a kernel paints voxels: nearer lit voxels overwrite. The portable version is plain Rust; this
/// module has AVX-512 and AVX2 ones. Results are bit-identical (integer selects only).
pub(super) trait Paint {
    /// `dst[i] = src[i]` where `src[i]` is lit (non-zero); equal lengths.
    fn blend(dst: &mut [u32], src: &[u32]);

    /// Paint voxels `c0 .. c0 + dst.len()` of `layer`'s voxel row `row` over `dst`: only the row's lit span
    /// is blended (black voxels change nothing, so a sparse scene is faster).
    #[inline(always)]
    fn paint(dst: &mut [u32], layer: &Layer, row: u32, c0: u32) {
        let (lo, hi) = layer.lit_span[row as usize];
        let (a, b) = (lo.max(c0), hi.min(c0 + dst.len() as u32));
        if a < b {
            let src = &layer.packed[row as usize * layer.width..][a as usize..b as usize];
            Self::blend(&mut dst[(a - c0) as usize..(b - c0) as usize], src);
        }
    }
}

/// Plain Rust, auto-vectorised for the build's target.
pub(super) struct Portable;

impl Paint for Portable {
    #[inline(always)]
    fn blend(dst: &mut [u32], src: &[u32]) {
        for (d, &v) in dst.iter_mut().zip(src) {
            *d = if v != 0 { v } else { *d };
        }
    }
}

/// Copy the lit voxels of `layer`'s voxel row `row`, columns `c0 .. c0 + dst.len() / 3`, as RGB bytes over `dst`
/// (the lit-copy kernel's paint, [`SeparableLut::block_lit_rgb`](super::SeparableLut::block_lit_rgb)): the row's
/// lit runs ([`Layer::row_runs_from`]) that meet the columns are copied from [`Layer::rgb`], and the black voxels
/// between them are never read. `dst.len()` is a multiple of 3.
///
/// The copies are unchecked: each is clamped to the columns `c0 .. c1`, which are checked once against the row,
/// so that they stay inside `dst` and the row whatever the runs hold (a run the clamp empties copies nothing).
#[inline(always)]
pub(super) fn copy_lit_runs(dst: &mut [u8], layer: &Layer, row: u32, c0: u32) {
    let c1 = c0 + (dst.len() / 3) as u32;
    let rgb = layer.rgb[row as usize * layer.width..][..layer.width].as_flattened();
    assert!(c1 as usize <= layer.width, "columns inside the row");
    let (d, s) = (dst.as_mut_ptr(), rgb.as_ptr());
    for &(start, end) in layer.row_runs_from(row as usize, c0) {
        if end <= c0 {
            continue;
        }
        if start >= c1 {
            break;
        }
        let (a, b) = (start.max(c0), end.min(c1));
        // SAFETY: c0 <= a and b <= c1 <= width, so bytes 3 (a - c0) .. 3 (b - c0) are inside `dst` (3 (c1 - c0)
        // bytes) and 3 a .. 3 b inside the row (3 width bytes); the length is 0 where a run is empty.
        unsafe { copy_short(d.add(3 * (a - c0) as usize), s.add(3 * a as usize), 3 * b.saturating_sub(a) as usize) }
    }
}

/// Copy `n` bytes from `s` to `d` (not overlapping) for the short runs of a sparse layer, inline, by a tree of
/// lengths without a loop up to 64 bytes: two overlapping copies of 32, 16, 8 or 4 bytes (the first from the
/// start, the second ending at the end), byte by byte below 4, and a loop of 32s with an overlapping last 32
/// above 64 (a `memcpy` call costs more than these; a loop's varying trip count is a mispredicted branch per
/// run). Tested against `copy_from_slice` at every length up to 140.
///
/// # Safety
/// `s .. s + n` must be readable, `d .. d + n` writable, and the two must not overlap.
#[inline(always)]
pub(super) unsafe fn copy_short(d: *mut u8, s: *const u8, n: usize) {
    use std::ptr::copy_nonoverlapping as copy;
    // SAFETY (every block): each copy lies inside s .. s + n and d .. d + n (offsets >= 0, offset + size <= n).
    unsafe {
        if n > 32 {
            if n > 64 {
                let mut i = 0;
                while i + 32 < n {
                    copy(s.add(i), d.add(i), 32);
                    i += 32;
                }
            } else {
                copy(s, d, 32);
            }
            copy(s.add(n - 32), d.add(n - 32), 32);
        } else if n >= 16 {
            copy(s, d, 16);
            copy(s.add(n - 16), d.add(n - 16), 16);
        } else if n >= 8 {
            copy(s, d, 8);
            copy(s.add(n - 8), d.add(n - 8), 8);
        } else if n >= 4 {
            copy(s, d, 4);
            copy(s.add(n - 4), d.add(n - 4), 4);
        } else {
            for i in 0..n {
                *d.add(i) = *s.add(i);
            }
        }
    }
}

/// A kernel this CPU runs: made only by [`of`], which detects its instruction set, so that holding one is the
/// proof the `unsafe` dispatch below relies on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Isa(Kind);

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Baseline,
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Avx2,
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Avx2Select,
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Avx512,
    Composite,
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    CompositeAvx2,
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    CompositeAvx512,
    LitCopy,
}

impl Isa {
    /// The public name of this kernel.
    pub(super) fn public(self) -> Kernel {
        match self.0 {
            Kind::Avx512 => Kernel::Avx512,
            Kind::Avx2 => Kernel::Avx2,
            Kind::Avx2Select => Kernel::Avx2Select,
            Kind::Baseline => Kernel::Portable,
            Kind::Composite => Kernel::Composite,
            Kind::CompositeAvx2 => Kernel::CompositeAvx2,
            Kind::CompositeAvx512 => Kernel::CompositeAvx512,
            Kind::LitCopy => Kernel::LitCopy,
        }
    }

    /// Whether this is a composite kernel (the composite plan) rather than a paint kernel (the runs).
    pub(super) fn composites(self) -> bool {
        matches!(self.0, Kind::Composite | Kind::CompositeAvx2 | Kind::CompositeAvx512)
    }

    /// Whether this paint kernel writes the RGB rows directly ([`SeparableLut::block_lit_rgb`](super::SeparableLut::block_lit_rgb)),
    /// with no accumulator.
    pub(super) fn paints_rgb(self) -> bool {
        self.0 == Kind::LitCopy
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
        Kernel::Composite => Some(Isa(Kind::Composite)),
        Kernel::LitCopy => Some(Isa(Kind::LitCopy)),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => std::arch::is_x86_feature_detected!("avx2").then_some(Isa(Kind::Avx2)),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2Select => std::arch::is_x86_feature_detected!("avx2").then_some(Isa(Kind::Avx2Select)),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => std::arch::is_x86_feature_detected!("avx512f").then_some(Isa(Kind::Avx512)),
        #[cfg(target_arch = "x86_64")]
        Kernel::CompositeAvx2 => std::arch::is_x86_feature_detected!("avx2").then_some(Isa(Kind::CompositeAvx2)),
        #[cfg(target_arch = "x86_64")]
        Kernel::CompositeAvx512 => std::arch::is_x86_feature_detected!("avx512f").then_some(Isa(Kind::CompositeAvx512)),
        #[cfg(not(target_arch = "x86_64"))]
        _ => None,
    }
}

/// Every kernel this CPU runs, the portable one first.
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
        // SAFETY: an `Isa` of this kind is made only where AVX2 was detected on this CPU.
        #[cfg(target_arch = "x86_64")]
        Kind::Avx2Select => unsafe { portable_avx2(dst, src) },
        _ => Portable::blend(dst, src),
    }
}

/// The portable blend compiled for AVX2 (the test's view of `avx2-select`).
#[cfg(all(test, target_arch = "x86_64"))]
#[target_feature(enable = "avx2")]
fn portable_avx2(dst: &mut [u32], src: &[u32]) {
    Portable::blend(dst, src)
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

/// Write a row of packed voxels (little-endian R, G, B, 0) as RGB bytes, for every kernel: with SSSE3 (every
/// x86-64 CPU with AVX2 has it) one byte shuffle turns four pixels into twelve bytes, where the plain
/// [`tables::unpack`](super::tables::unpack) (the reference, tested equal) takes about five shifts, three ors
/// and three stores; the plain one elsewhere.
#[inline]
pub(super) fn unpack(src: &[u32], dst: &mut [u8]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("ssse3") {
        // SAFETY: SSSE3 was detected on this CPU.
        return unsafe { ssse3::unpack(src, dst) };
    }
    super::tables::unpack(src, dst)
}

#[cfg(target_arch = "x86_64")]
mod ssse3 {
    use std::arch::x86_64::{__m128i, _mm_loadu_si128, _mm_setr_epi8, _mm_shuffle_epi8, _mm_storeu_si128};

    /// [`super::unpack`] eight pixels at a time: two shuffles give 2 x 12 bytes, stored as two 16-byte stores
    /// of which the second overwrites the first's last four (garbage) bytes; each store stays inside the
    /// `3 n` bytes written. The rest (the last pixels, too near the end for a 16-byte store) by the reference.
    #[target_feature(enable = "ssse3")]
    pub(super) unsafe fn unpack(src: &[u32], dst: &mut [u8]) {
        let n = src.len().min(dst.len() / 3);
        let shuffle = _mm_setr_epi8(0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, -1, -1, -1, -1);
        let mut i = 0;
        // The second store of pixels i .. i + 8 writes bytes 3i + 12 .. 3i + 28.
        while 3 * i + 28 <= 3 * n {
            // SAFETY: pixels i .. i + 8 are inside `src` (3i + 24 <= 3n), bytes 3i .. 3i + 28 inside the 3n bytes
            // of `dst` that are written (checked above).
            unsafe {
                let a = _mm_loadu_si128(src.as_ptr().add(i).cast::<__m128i>());
                let b = _mm_loadu_si128(src.as_ptr().add(i + 4).cast::<__m128i>());
                let d = dst.as_mut_ptr().add(3 * i);
                _mm_storeu_si128(d.cast::<__m128i>(), _mm_shuffle_epi8(a, shuffle));
                _mm_storeu_si128(d.add(12).cast::<__m128i>(), _mm_shuffle_epi8(b, shuffle));
            }
            i += 8;
        }
        super::super::tables::unpack(&src[i..n], &mut dst[3 * i..3 * n]);
    }
}

/// Pixels per register step of the composite kernels: two 256-bit (four 128-bit) vectors, so that two
/// independent select chains overlap.
const COMPOSITE_STEP: usize = 16;

/// `dst[i]` = the first lit (non-zero) `srcs[k][i]`, `k` from 0 (the nearest layer), or 0: `W` pixels at a time
/// in registers, so `dst` is written once and never read. A tail shorter than `W` is computed as the last
/// `W` pixels again (every pixel's value depends on its position alone), or pixel by pixel in a run shorter
/// than `W`. Every slice of `srcs` has `dst`'s length.
#[inline(always)]
pub(super) fn composite<const W: usize>(dst: &mut [u32], srcs: &[&[u32]]) {
    let n = dst.len();
    let step = |i: usize, dst: &mut [u32]| {
        let mut v = [0u32; W];
        for s in srcs {
            let x: &[u32; W] = s[i..i + W].try_into().expect("W voxels");
            for (v, &x) in v.iter_mut().zip(x) {
                *v = if *v != 0 { *v } else { x };
            }
        }
        dst[i..i + W].copy_from_slice(&v);
    };
    if n < W {
        for (i, d) in dst.iter_mut().enumerate() {
            *d = srcs.iter().map(|s| s[i]).find(|&v| v != 0).unwrap_or(0);
        }
        return;
    }
    let mut i = 0;
    while i + W <= n {
        step(i, dst);
        i += W;
    }
    if i < n {
        step(n - W, dst);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn composite_avx2(t: &SeparableLut, scene: &Scene, r0: usize, rows: &mut [u8], acc: &mut [u32]) {
    t.composite_rows::<COMPOSITE_STEP>(scene, r0, rows, acc);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn composite_avx512(t: &SeparableLut, scene: &Scene, r0: usize, rows: &mut [u8], acc: &mut [u32]) {
    t.composite_rows::<COMPOSITE_STEP>(scene, r0, rows, acc);
}

/// The pixel rows from `r0` (their RGB bytes `rows`) by `isa`'s composite kernel ([`SeparableLut::composite_rows`]), compiled for
/// its instruction set; `isa` is one whose [`Isa::composites`] holds.
pub(super) fn composite_rows(isa: Isa, t: &SeparableLut, scene: &Scene, r0: usize, rows: &mut [u8], acc: &mut [u32]) {
    match isa.0 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: an `Isa` of this kind is made only where AVX2 was detected on this CPU.
        Kind::CompositeAvx2 => unsafe { composite_avx2(t, scene, r0, rows, acc) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: an `Isa` of this kind is made only where AVX-512F was detected on this CPU.
        Kind::CompositeAvx512 => unsafe { composite_avx512(t, scene, r0, rows, acc) },
        _ => t.composite_rows::<COMPOSITE_STEP>(scene, r0, rows, acc),
    }
}

/// One composite step on its own, compiled for `isa`'s instruction set where it is a composite kernel (the
/// test's view of [`composite`]).
#[cfg(test)]
pub(super) fn composite_with(isa: Isa, dst: &mut [u32], srcs: &[&[u32]]) {
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn avx2(dst: &mut [u32], srcs: &[&[u32]]) {
        composite::<COMPOSITE_STEP>(dst, srcs)
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn avx512(dst: &mut [u32], srcs: &[&[u32]]) {
        composite::<COMPOSITE_STEP>(dst, srcs)
    }
    match isa.0 {
        // SAFETY: an `Isa` of this kind is made only where AVX2 was detected on this CPU.
        #[cfg(target_arch = "x86_64")]
        Kind::CompositeAvx2 => unsafe { avx2(dst, srcs) },
        // SAFETY: an `Isa` of this kind is made only where AVX-512F was detected on this CPU.
        #[cfg(target_arch = "x86_64")]
        Kind::CompositeAvx512 => unsafe { avx512(dst, srcs) },
        _ => composite::<COMPOSITE_STEP>(dst, srcs),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn block_avx2(t: &SeparableLut, scene: &Scene, runs: &[Run], acc: &mut [u32], out: &mut [u8]) {
    t.block::<Avx2>(scene, runs, acc, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn block_avx2_select(t: &SeparableLut, scene: &Scene, runs: &[Run], acc: &mut [u32], out: &mut [u8]) {
    t.block::<Portable>(scene, runs, acc, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn block_avx512(t: &SeparableLut, scene: &Scene, runs: &[Run], acc: &mut [u32], out: &mut [u8]) {
    t.block::<Avx512>(scene, runs, acc, out);
}

/// One block of pixel rows by `isa`'s paint kernel ([`SeparableLut::block`]), compiled for its instruction set
/// (an [`Isa`] exists only for a detected one); `isa` is a paint kernel (not [`Isa::composites`]).
pub(super) fn block(isa: Isa, t: &SeparableLut, scene: &Scene, runs: &[Run], acc: &mut [u32], out: &mut [u8]) {
    match isa.0 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: an `Isa` of this kind is made only where AVX2 was detected on this CPU.
        Kind::Avx2 => unsafe { block_avx2(t, scene, runs, acc, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: an `Isa` of this kind is made only where AVX2 was detected on this CPU.
        Kind::Avx2Select => unsafe { block_avx2_select(t, scene, runs, acc, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: an `Isa` of this kind is made only where AVX-512F was detected on this CPU.
        Kind::Avx512 => unsafe { block_avx512(t, scene, runs, acc, out) },
        Kind::LitCopy => t.block_lit_rgb(scene, runs, out),
        _ => t.block::<Portable>(scene, runs, acc, out),
    }
}
