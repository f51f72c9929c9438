//! The paint kernels of the separable table: plain Rust, and the block kernels for AVX-512 and AVX2, chosen at run time (the portable build targets baseline x86-64).
//! Each paints a run in full-width steps (16 or 8 voxels) and a tail under a lane mask, storing only the lit
//! lanes with a masked store. `metaii bench render` times every kernel the CPU runs on one thread
//! (`kernel_sequential_median_frame_s`): on the bench scene AVX-512 is the fastest and AVX2 next, both
//! ahead of the portable loop as the compiler vectorises it (a scalar tail per run). The results are
//! bit-identical to the portable kernel (integer selects only; tested).
#![allow(unsafe_code)]

use super::tables::{Run, SeparableLut};
use crate::scene::Scene;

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
        [Kernel::Portable, Kernel::Avx2, Kernel::Avx512].into_iter().filter(|&k| of(k).is_some()).collect()
    }
}

/// How a kernel paints voxels: nearer lit voxels overwrite. The portable version is plain Rust; this
/// module has AVX-512 and AVX2 ones. Results are bit-identical (integer selects only).
pub(super) trait Paint {
    /// `dst[i] = src[i]` where `src[i]` is lit (non-zero); equal lengths.
    fn blend(dst: &mut [u32], src: &[u32]);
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
