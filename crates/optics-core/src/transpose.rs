//! Cache-blocked transposes.
//!
//! A naive transpose of a large array walks one side with a stride of a whole row, touching a new cache
//! line (and often a new page) per element. Working in `BLOCK x BLOCK` tiles keeps both the rows read and the
//! rows written resident in L1, so every cache line brought in is used whole. [`transpose`] is the general
//! out-of-place form; [`gather_columns`] and [`scatter_columns`] are the strip forms the column pass of the
//! 2-D FFT uses (a strip of a few columns to and from a contiguous column-major tile).

use crate::error::{Error, Result};
use ndarray::{ArrayView2, ArrayViewMut2};

/// Tile edge, in elements. 32 x 32 complex f64 is 16 KiB, half of a 32 KiB L1 with room for the destination.
pub const BLOCK: usize = 32;

/// `dst = src^T`, tile by tile. `dst` must have the transposed shape; any strides are accepted, contiguous
/// rows are fastest.
pub fn transpose<T: Copy>(src: ArrayView2<T>, mut dst: ArrayViewMut2<T>) -> Result<()> {
    let (m, n) = src.dim();
    if dst.dim() != (n, m) {
        return Err(Error::Shape(format!("transpose of {:?} needs a {:?} destination, got {:?}", (m, n), (n, m), dst.dim())));
    }
    for rb in (0..m).step_by(BLOCK) {
        for cb in (0..n).step_by(BLOCK) {
            for r in rb..(rb + BLOCK).min(m) {
                for c in cb..(cb + BLOCK).min(n) {
                    dst[[c, r]] = src[[r, c]];
                }
            }
        }
    }
    Ok(())
}

/// The column stride [`gather_columns`] uses for a strip of `rows` rows: `rows` rounded up to a multiple of
/// 8, plus 8 more. A stride of exactly `rows` is a power of two for the usual sizes, which would put all of a
/// strip's columns in one L1 cache set and make the transposing writes evict each other.
pub fn tile_stride(rows: usize) -> usize {
    rows.div_ceil(8) * 8 + 8
}

/// Copy the columns of `strip` (shape `rows x w`, each row contiguous) into `tile` so that column `b`
/// occupies `tile[b * stride .. b * stride + rows]`, with `stride = tile_stride(rows)`: a transpose of the
/// strip, `BLOCK` rows at a time.
///
/// # Panics
/// If `tile` is shorter than `w * tile_stride(rows)` (callers size it; this is an internal kernel).
pub fn gather_columns<T: Copy>(strip: &ArrayView2<T>, tile: &mut [T]) {
    let (rows, w) = strip.dim();
    let stride = tile_stride(rows);
    for rb in (0..rows).step_by(BLOCK) {
        let re = (rb + BLOCK).min(rows);
        for r in rb..re {
            let row = strip.row(r);
            match row.as_slice() {
                Some(s) => {
                    for (b, v) in s.iter().enumerate() {
                        tile[b * stride + r] = *v;
                    }
                }
                None => {
                    for b in 0..w {
                        tile[b * stride + r] = row[b];
                    }
                }
            }
        }
    }
}

/// The inverse of [`gather_columns`]: write the column-major `tile` (same stride) back into `strip`.
pub fn scatter_columns<T: Copy>(tile: &[T], strip: &mut ArrayViewMut2<T>) {
    let (rows, w) = strip.dim();
    let stride = tile_stride(rows);
    for rb in (0..rows).step_by(BLOCK) {
        let re = (rb + BLOCK).min(rows);
        for r in rb..re {
            let mut row = strip.row_mut(r);
            match row.as_slice_mut() {
                Some(s) => {
                    for (b, v) in s.iter_mut().enumerate() {
                        *v = tile[b * stride + r];
                    }
                }
                None => {
                    for b in 0..w {
                        row[b] = tile[b * stride + r];
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::{Array2, Axis, s};

    #[test]
    fn blocked_transpose_equals_naive() {
        for (m, n) in [(1, 1), (3, 70), (33, 31), (64, 64), (100, 37)] {
            let a = Array2::from_shape_fn((m, n), |(r, c)| r * 1000 + c);
            let mut t = Array2::zeros((n, m));
            transpose(a.view(), t.view_mut()).unwrap();
            assert_eq!(t, a.t());
        }
        let a = Array2::<u8>::zeros((3, 4));
        let mut t = Array2::<u8>::zeros((3, 4));
        assert!(transpose(a.view(), t.view_mut()).is_err());
    }

    #[test]
    fn gather_and_scatter_round_trip_on_strips() {
        let mut a = Array2::from_shape_fn((45, 37), |(r, c)| (r * 100 + c) as u32);
        let orig = a.clone();
        for mut strip in a.axis_chunks_iter_mut(Axis(1), 16) {
            let (rows, w) = strip.dim();
            let stride = tile_stride(rows);
            // A power-of-two stride would alias in L1; the padded one must not be a multiple of 64 elements.
            assert!(stride >= rows && !stride.is_multiple_of(64));
            let mut tile = vec![0; stride * w];
            gather_columns(&strip.view(), &mut tile);
            for b in 0..w {
                for r in 0..rows {
                    assert_eq!(tile[b * stride + r], strip[[r, b]]);
                }
            }
            tile.iter_mut().for_each(|v| *v += 1);
            scatter_columns(&tile, &mut strip);
        }
        assert_eq!(a, orig.mapv(|v| v + 1));
        // Non-contiguous rows take the strided path and agree.
        let v = orig.slice(s![.., ..;2]);
        let st = tile_stride(45);
        let mut tile = vec![0; v.ncols() * st];
        gather_columns(&v, &mut tile);
        for b in 0..v.ncols() {
            for r in 0..45 {
                assert_eq!(tile[b * st + r], orig[[r, 2 * b]]);
            }
        }
    }
}
