//! The viewpoint-based reference renderer the look-up tables replace (and must equal pixel for pixel).

use super::Calibration;
use super::geometry::Geometry;
use super::tables::check_output;
use crate::error::Result;
use crate::scene::Scene;
use crate::system::System;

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
