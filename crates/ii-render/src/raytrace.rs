//! The reference for continuous-depth scenes: each RGB-D sample is a small square at its own depth, and the
//! pixel sees the nearest square its chief ray passes through (exact within the pinhole model, no layers).

use crate::error::Result;
use crate::lut::check_output;
use crate::scene::Rgbd;
use crate::system::System;

/// Render `scene` exactly by z-buffered projection of every sample square through every lens: pixel x of
/// lens centre c sees square [a, b] at depth z when `c + (x - c)(-z / g)` falls in [a, b), the same chief-ray
/// condition as the look-up table but against the sample's true depth. RGB, row-major from the top.
pub fn render_rgbd(sys: &System, scene: &Rgbd, out: &mut [u8]) -> Result<()> {
    let [nx, ny] = sys.resolution;
    let [mx, my] = sys.lens_count;
    check_output(out, nx * ny)?;
    let (d, p, g) = (sys.pixel_pitch, sys.lens_pitch, sys.gap);
    let mut zbuf = vec![f64::NEG_INFINITY; nx * ny];
    out.fill(0);
    // Pixel index range whose centres (j + 0.5 - n/2) d lie in [lo, hi).
    let span = |lo: f64, hi: f64, n: usize| {
        let a = (lo / d + n as f64 / 2.0 - 0.5).ceil().max(0.0) as usize;
        let b = ((hi / d + n as f64 / 2.0 - 0.5).ceil().max(0.0) as usize).min(n);
        (a, b)
    };
    for i in (0..scene.rgb.len()).filter(|&i| scene.rgb[i] != [0, 0, 0]) {
        let z = scene.depth[i];
        let m = -z / g;
        let (x, y) = scene.centre(i);
        let h = scene.pitch / 2.0;
        for b in 0..my {
            let cy = (b as f64 + 0.5 - my as f64 / 2.0) * p;
            // Pixels of this lens row: centres with y in [cy - p/2, cy + p/2).
            for a in 0..mx {
                let cx = (a as f64 + 0.5 - mx as f64 / 2.0) * p;
                // x_v = c + (x_pix - c) m in [x - h, x + h)  <=>  x_pix in c + ([x - h, x + h) - c) / m.
                let (xa, xb) = (cx + (x - h - cx) / m, cx + (x + h - cx) / m);
                let (ya, yb) = (cy + (y - h - cy) / m, cy + (y + h - cy) / m);
                let (xlo, xhi) = (xa.min(xb).max(cx - p / 2.0), xa.max(xb).min(cx + p / 2.0));
                let (ylo, yhi) = (ya.min(yb).max(cy - p / 2.0), ya.max(yb).min(cy + p / 2.0));
                if xlo >= xhi || ylo >= yhi {
                    continue;
                }
                // Candidate pixels (one pixel of margin; the exact tests below decide).
                let (j0, j1) = span(xlo, xhi, nx);
                let (j0, j1) = (j0.saturating_sub(1), (j1 + 1).min(nx));
                // Rows: y = (ny/2 - r - 0.5) d is x's formula mirrored.
                let (r0, r1) = span(-yhi, -ylo, ny);
                let (r0, r1) = (r0.saturating_sub(1), (r1 + 1).min(ny));
                for r in r0..r1 {
                    let py = (ny as f64 / 2.0 - r as f64 - 0.5) * d;
                    for j in j0..j1 {
                        let px = (j as f64 + 0.5 - nx as f64 / 2.0) * d;
                        // The exact tests, at the pixel centre: in this lens's cell, and in the square.
                        let in_cell = (px / p + mx as f64 / 2.0).floor() == a as f64 && (py / p + my as f64 / 2.0).floor() == b as f64;
                        let (xv, yv) = (cx + (px - cx) * m, cy + (py - cy) * m);
                        if in_cell && xv >= x - h && xv < x + h && yv > y - h && yv <= y + h && z > zbuf[r * nx + j] {
                            zbuf[r * nx + j] = z;
                            out[(r * nx + j) * 3..][..3].copy_from_slice(&scene.rgb[i]);
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

pub use crate::metrics::psnr;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lut::{Calibration, SeparableLut};
    use crate::scene::Scene;
    use crate::scene::synthetic::{patches, tilted};

    fn paper() -> System {
        let text = include_str!("../../../data/systems/paper-real.toml");
        System::from_toml(text, "paper-real.toml".as_ref()).unwrap()
    }

    fn scores(sys: &System, scene: &Rgbd, counts: &[usize]) -> Vec<f64> {
        let n = 400 * 400 * 3;
        let mut exact = vec![0u8; n];
        render_rgbd(sys, scene, &mut exact).unwrap();
        assert!(exact.iter().filter(|&&v| v != 0).count() > n / 2, "the scene should fill most of the panel");
        counts
            .iter()
            .map(|&k| {
                let sc = Scene::new(scene.to_layers(k, sys, u64::MAX).unwrap(), sys).unwrap();
                let t = SeparableLut::build(sys, &sc.layers, &Calibration::default()).unwrap();
                let mut out = vec![0u8; n];
                t.render(&sc, &mut out).unwrap();
                psnr(&out, &exact)
            })
            .collect()
    }

    #[test]
    fn layered_renders_converge_to_the_ray_traced_image_as_layers_are_added() {
        let sys = paper();
        let counts = [1, 2, 4, 8, 16, 32, 64];
        let s = scores(&sys, &patches(&sys), &counts);
        eprintln!("patches: PSNR against layers {counts:?}: {s:?}");
        // Rising until the floor set by the nearest-voxel quantisation at the patches' edges (about 22 dB here),
        // where it may wobble by a fraction of a dB.
        for w in s.windows(2) {
            assert!(w[1] > w[0] - 1.0, "PSNR fell as layers were added: {s:?}");
        }
        assert!(s[6] > s[0] + 6.0, "{s:?}");
        assert!(s[3] > 18.0, "the default 8 layers: {s:?}");
    }

    /// The failure region: a surface steeply inclined to the rays is a staircase in layers, and rays slip
    /// between its steps (the risers carry no voxels), so adding layers does not converge.
    #[test]
    fn steep_depth_slopes_do_not_converge_with_layers() {
        let sys = paper();
        let s = scores(&sys, &tilted(&sys), &[8, 64]);
        let p = scores(&sys, &patches(&sys), &[8, 64]);
        eprintln!("tilted: {s:?}, patches: {p:?}");
        assert!(s[1] < p[1] - 5.0, "tilted {s:?} against patches {p:?}");
        // And the detector flags exactly the tilted one.
        let (ft, fp) = (tilted(&sys).slip_fraction(&sys), patches(&sys).slip_fraction(&sys));
        assert!(ft > crate::scene::MAX_SLIP && fp < crate::scene::MAX_SLIP, "slip fractions {ft} (tilted), {fp} (patches)");
    }

    /// Where the layered method is exact: one flat image on its own layer's voxel grid. Then the resampled
    /// layer render and the ray tracer agree pixel for pixel (two independent codes, one answer).
    #[test]
    fn a_flat_image_on_the_voxel_grid_renders_exactly() {
        let sys = paper();
        let z = -40e-3;
        let v = sys.pixel_pitch * 40e-3 / sys.gap;
        let mut s = tilted(&sys);
        s.pitch = v;
        let (w, h) = (s.width, s.height);
        s = Rgbd::new(w, h, v, s.rgb.clone(), vec![z; w * h], &sys).unwrap();
        let n = 400 * 400 * 3;
        let mut exact = vec![0u8; n];
        render_rgbd(&sys, &s, &mut exact).unwrap();
        let mut layer = s.to_layers(1, &sys, u64::MAX).unwrap();
        // The resampled layer sits at 1 / (1 / |z|), which may differ from z in the last bit: put it on z.
        layer[0] = crate::scene::Layer::new(z, v, w, h, s.rgb.clone(), "flat").unwrap();
        let sc = Scene::new(layer, &sys).unwrap();
        let mut out = vec![0u8; n];
        SeparableLut::build(&sys, &sc.layers, &Calibration::default()).unwrap().render(&sc, &mut out).unwrap();
        let diff = out.chunks(3).zip(exact.chunks(3)).filter(|(a, b)| a != b).count();
        assert_eq!(diff, 0, "{diff} pixels differ");
        assert!(exact.iter().any(|&x| x != 0));
    }

    #[test]
    fn rgbd_inputs_are_checked() {
        let sys = paper();
        assert!(Rgbd::new(2, 2, 1e-5, vec![[1, 1, 1]; 4], vec![-0.03; 3], &sys).unwrap_err().to_string().starts_with("rgbd.size:"));
        assert!(
            Rgbd::new(2, 2, 1e-5, vec![[1, 1, 1]; 4], vec![-0.03, f64::NAN, -0.03, -0.03], &sys)
                .unwrap_err()
                .to_string()
                .starts_with("rgbd.depth:")
        );
        assert!(
            Rgbd::new(2, 2, 1e-5, vec![[1, 1, 1]; 4], vec![-0.03, 0.01, -0.03, -0.03], &sys).unwrap_err().to_string().contains("one side")
        );
        let s = Rgbd::new(2, 2, 1e-5, vec![[1, 1, 1]; 4], vec![-0.03; 4], &sys).unwrap();
        assert!(s.to_layers(0, &sys, u64::MAX).is_err() && s.to_layers(65, &sys, u64::MAX).is_err());
    }
}
