//! The panel and array geometry under a calibration: pixel centres, lens cells and centres, chief rays.

use super::{Calibration, NONE};
use crate::error::{Error, Result};
use crate::scene::Layer;
use crate::system::System;

#[derive(Clone, Debug)]
pub(crate) struct Geometry {
    pub(crate) nx: usize,
    pub(crate) ny: usize,
    pub(crate) d: f64,
    pub(crate) p: f64,
    pub(crate) mx: usize,
    pub(crate) my: usize,
    pub(crate) g: f64,
    pub(crate) cal: Calibration,
    pub(crate) cos: f64,
    pub(crate) sin: f64,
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
    pub(crate) fn lens_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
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
    pub(crate) fn voxel(&self, layer: &Layer, (x, y): (f64, f64), (cx, cy): (f64, f64)) -> u32 {
        let m = -layer.z / self.g;
        layer.voxel_at(cx + (x - cx) * m, cy + (y - cy) * m).map_or(NONE, |i| i as u32)
    }
}
