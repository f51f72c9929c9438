//! The thin-lens voxel-pixel mapping: every pixel's beam footprint on every layer, the renderer that shows
//! in each pixel what its beam sees there, and the ray-sampled reference it is tested against.
//!
//! The pinhole table ([`crate::lut`]) gives a pixel the one voxel its chief ray meets. Through a real lens
//! the pixel's light leaves the whole aperture: paraxially, the ray from panel point `x_s` through aperture
//! point `u` of the lens centred on `c` leaves with slope `(u - x_s) / g - (u - c) / f`, so on a layer at
//! depth z it meets
//!
//! `X = c + (x_s - c) (-z / g) + (u - c) k`,   `k = 1 + z / g - z / f = 1 - z / z_cdp`.
//!
//! Over the pixel (width d) and the square aperture (width w), `X` is the sum of two uniform variables:
//! the footprint is a trapezoid of widths `B = d |z| / g` (one voxel at the automatic pitch) and
//! `A = w |k|`, centred on the chief ray. `k` vanishes on the central depth plane, where the lens images the
//! pixel onto a patch one voxel wide (which generally straddles two voxels of the layer's grid, so even
//! there the thin-lens pixel mixes neighbours where the pinhole one takes the nearest); away from it the
//! footprint grows as `|1 - z/z_cdp|`. The weight of each voxel is the trapezoid's probability over the
//! voxel's cell (closed form), separable in x and y, so the table holds, per (pixel column, lens row, layer)
//! and per (pixel row, lens column, layer), a short list of weights.
//!
//! A frame then composites the layers front to back: layer l covers a fraction `alpha_l` of the beam (the
//! weight of its lit voxels) with mean colour `s_l / alpha_l`, and `C = sum_l T_l s_l`,
//! `T_{l+1} = T_l (1 - alpha_l)`. This is exact when no light passes a partly covered layer to meet content
//! behind it; there it assumes the holes of the nearer layer are uncorrelated with what lies behind them,
//! which fails at occlusion edges. The renderer counts those pixels
//! ([`ThinLensStats::mixed_fraction`]); the reference ([`render_rays`]) traces `s^4` rays per pixel with
//! per-ray occlusion.
//!
//! What this models and what it does not: geometric optics of an ideal thin lens with a square aperture of
//! the system's `aperture_width` centred on each lens (no diffraction, no aberration, no light through
//! neighbouring lenses, no circular apertures), unrotated arrays (shifts and per-lens offsets are allowed). It is the depth-dependent prefilter of a
//! light-field display: content off the central depth plane is averaged over the beam that will show it,
//! instead of point-sampled along the chief ray.

use crate::error::{Error, Result};
use crate::lut::{Calibration, Geometry, NONE, Parallelism, Signature, check, check_output, signature};
use crate::scene::{Layer, Scene};
use crate::system::{Aperture, System};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

/// A layer covering all but this fraction of a beam counts as covering it (the f32 weights sum to 1 within
/// about 1e-6 over a footprint of a hundred voxels).
const FULL: f64 = 1e-4;

/// One pixel's weights over a run of a layer's voxel columns (or rows): `weights[start .. start + len]` for
/// voxels `first .. first + len`; `len = 0` when the footprint misses the layer.
#[derive(Clone, Copy, Debug, Default)]
struct Span {
    first: u32,
    start: u32,
    len: u32,
}

/// The thin-lens voxel-pixel table of an unrotated array with square apertures.
#[derive(Clone, Debug)]
pub struct ThinLensLut {
    nx: usize,
    ny: usize,
    layers: usize,
    lens_col: Vec<u32>,
    lens_row: Vec<u32>,
    /// `xs[(b Nx + j) L + l]`: the column weights of pixel column j through a lens of row b.
    xs: Vec<Span>,
    /// `ys[(a Ny + r) L + l]`: the row weights of pixel row r through a lens of column a.
    ys: Vec<Span>,
    weights: Vec<f32>,
    sig: Signature,
}

/// What a thin-lens render reports beside the image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThinLensStats {
    /// Pixels inside the array.
    pub pixels: usize,
    /// Pixels where light passing a partly covered layer meets content behind it: where front-to-back
    /// compositing assumes uncorrelated coverage and may differ from per-ray occlusion.
    pub mixed: usize,
    /// `mixed / pixels`.
    pub mixed_fraction: f64,
}

/// Probability that the sum of uniform variables of widths `a` and `b` (centred on 0) is below `t`: the
/// trapezoid's distribution function, `sum_i c_i max(t - t_i, 0)^2 / (2 a b)` over its four corners.
fn trapezoid_cdf(t: f64, a: f64, b: f64) -> f64 {
    let (lo, hi) = (a.min(b), a.max(b));
    if lo <= 1e-9 * hi {
        // One width vanishes: a box of the other (the central depth plane, k = 0).
        return ((t + hi / 2.0) / hi).clamp(0.0, 1.0);
    }
    let r = |s: f64| if s > 0.0 { s * s / 2.0 } else { 0.0 };
    let (p, q) = ((a + b) / 2.0, (hi - lo) / 2.0);
    ((r(t + p) - r(t + q) - r(t - q) + r(t - p)) / (a * b)).clamp(0.0, 1.0)
}

/// The footprint weights of one pixel on one axis of one layer: voxel `i` spans `[edge(i), edge(i + 1))`
/// along the axis (increasing), `n` voxels; `centre` and widths `a`, `b` in metres.
fn footprint(centre: f64, a: f64, b: f64, pitch: f64, origin: f64, n: usize, weights: &mut Vec<f32>) -> Span {
    let half = (a + b) / 2.0;
    let i0 = ((centre - half - origin) / pitch).floor().max(0.0);
    let i1 = ((centre + half - origin) / pitch).floor().min(n as f64 - 1.0);
    if i1 < i0 {
        return Span::default();
    }
    let start = weights.len();
    let (i0, i1) = (i0 as usize, i1 as usize);
    for i in i0..=i1 {
        let e0 = origin + i as f64 * pitch - centre;
        weights.push((trapezoid_cdf(e0 + pitch, a, b) - trapezoid_cdf(e0, a, b)) as f32);
    }
    Span { first: i0 as u32, start: start as u32, len: (i1 + 1 - i0) as u32 }
}

fn refuse(sys: &System, cal: &Calibration) -> Result<()> {
    if sys.aperture != Aperture::Square {
        return Err(Error::Invalid {
            field: "lens_array.aperture".into(),
            expected: "square for the thin-lens mapping (a circular aperture's footprint is not separable)".into(),
            got: format!("{:?}", sys.aperture).to_lowercase(),
        });
    }
    if cal.rotation != 0.0 {
        return Err(Error::Invalid {
            field: "calibration.rotation".into(),
            expected: "0 for the thin-lens mapping (unrotated arrays only)".into(),
            got: format!("{}", cal.rotation),
        });
    }
    Ok(())
}

impl ThinLensLut {
    /// Build the table for `layers` (nearest the eye first, as in a [`Scene`]); refused for a rotated array
    /// or a circular aperture.
    pub fn build(sys: &System, layers: &[Layer], cal: &Calibration) -> Result<Self> {
        refuse(sys, cal)?;
        let geo = Geometry::new(sys, cal)?;
        let (nx, ny, nl) = (sys.resolution[0], sys.resolution[1], layers.len());
        let [mx, my] = sys.lens_count;
        let (g, f, d, w) = (sys.gap, sys.focal_length, sys.pixel_pitch, sys.aperture_width);
        let (lens_col, lens_row) = geo.unrotated_cells();
        let mut weights = Vec::new();
        let mut xs = vec![Span::default(); my * nx * nl];
        let mut ys = vec![Span::default(); mx * ny * nl];
        // The aperture term of the footprint, `w |k|`, and the pixel term, `d |z| / g`, on layer l.
        let widths = |l: usize| {
            let z = layers[l].z;
            (w * (1.0 + z / g - z / f).abs(), d * (z / g).abs())
        };
        geo.each_column(&lens_col, layers, |b, j, l, x| {
            let (layer, (aw, pw)) = (&layers[l], widths(l));
            let origin = -(layer.width as f64) / 2.0 * layer.pitch;
            xs[(b * nx + j) * nl + l] = footprint(x, aw, pw, layer.pitch, origin, layer.width, &mut weights);
        });
        geo.each_row(&lens_row, layers, |a, r, l, y| {
            // Rows run downwards: row i spans y in [(H/2 - i - 1) v, (H/2 - i) v]; flip the axis.
            let (layer, (aw, pw)) = (&layers[l], widths(l));
            let origin = -(layer.height as f64) / 2.0 * layer.pitch;
            ys[(a * ny + r) * nl + l] = footprint(-y, aw, pw, layer.pitch, origin, layer.height, &mut weights);
        });
        Ok(ThinLensLut { nx, ny, layers: nl, lens_col, lens_row, xs, ys, weights, sig: signature(layers) })
    }

    /// Bytes of the table.
    pub fn bytes(&self) -> usize {
        (self.xs.len() + self.ys.len()) * std::mem::size_of::<Span>()
            + self.weights.len() * std::mem::size_of::<f32>()
            + (self.lens_col.len() + self.lens_row.len()) * std::mem::size_of::<u32>()
    }

    /// Render `scene` into `out` (RGB, row-major from the top row), compositing each pixel's beam front to
    /// back; returns how many pixels needed the uncorrelated-coverage assumption.
    pub fn render(&self, scene: &Scene, out: &mut [u8]) -> Result<ThinLensStats> {
        self.render_with(scene, out, Parallelism::Rayon)
    }

    /// [`render`](Self::render) on the rayon pool or the caller's thread alone (the same bytes either way).
    pub fn render_with(&self, scene: &Scene, out: &mut [u8], par: Parallelism) -> Result<ThinLensStats> {
        let mut mask = vec![false; self.nx * self.ny];
        self.render_with_mask(scene, out, &mut mask, par)
    }

    /// [`render_with`](Self::render_with), also marking in `mask` (one entry per pixel, row-major) the pixels
    /// counted in [`ThinLensStats::mixed`].
    pub fn render_with_mask(&self, scene: &Scene, out: &mut [u8], mask: &mut [bool], par: Parallelism) -> Result<ThinLensStats> {
        check(&self.sig, scene, out, self.nx * self.ny)?;
        if mask.len() != self.nx * self.ny {
            return Err(Error::Invalid {
                field: "mask".into(),
                expected: format!("{} pixels", self.nx * self.ny),
                got: format!("{}", mask.len()),
            });
        }
        let (nx, nl) = (self.nx, self.layers);
        let pixel_row = |(r, (row, flags)): (usize, (&mut [u8], &mut [bool]))| {
            row.fill(0);
            flags.fill(false);
            let b = self.lens_row[r];
            if b == NONE {
                return (0, 0);
            }
            let (mut inside, mut mixed) = (0, 0);
            for (j, px) in row.chunks_exact_mut(3).enumerate() {
                let a = self.lens_col[j];
                if a == NONE {
                    continue;
                }
                inside += 1;
                let (mut c, mut t, mut partial, mut mix) = ([0f64; 3], 1f64, false, false);
                for (l, layer) in scene.layers.iter().enumerate() {
                    let (sx, sy) = (self.xs[(b as usize * nx + j) * nl + l], self.ys[(a as usize * self.ny + r) * nl + l]);
                    if sx.len == 0 || sy.len == 0 {
                        continue;
                    }
                    let (s, alpha) = self.beam(layer, sx, sy);
                    if alpha <= 0.0 {
                        continue;
                    }
                    mix |= partial;
                    for ch in 0..3 {
                        c[ch] += t * s[ch];
                    }
                    t *= (1.0 - alpha).max(0.0);
                    // Fully covered within the weights' f32 rounding (1e-4 of a level's worth of light).
                    partial |= alpha < 1.0 - FULL;
                    if t <= 1e-9 {
                        break;
                    }
                }
                mixed += mix as usize;
                flags[j] = mix;
                for ch in 0..3 {
                    px[ch] = c[ch].round().clamp(0.0, 255.0) as u8;
                }
            }
            (inside, mixed)
        };
        let counts: Vec<(usize, usize)> = match par {
            Parallelism::Rayon => out.par_chunks_mut(nx * 3).zip(mask.par_chunks_mut(nx)).enumerate().map(pixel_row).collect(),
            Parallelism::Sequential => out.chunks_mut(nx * 3).zip(mask.chunks_mut(nx)).enumerate().map(pixel_row).collect(),
        };
        let (pixels, mixed) = counts.iter().fold((0, 0), |(p, m), &(a, b)| (p + a, m + b));
        Ok(ThinLensStats { pixels, mixed, mixed_fraction: if pixels > 0 { mixed as f64 / pixels as f64 } else { 0.0 } })
    }

    /// The weighted colour sum and lit weight of one layer over a pixel's footprint.
    #[inline]
    fn beam(&self, layer: &Layer, sx: Span, sy: Span) -> ([f64; 3], f64) {
        let wx = &self.weights[sx.start as usize..][..sx.len as usize];
        let wy = &self.weights[sy.start as usize..][..sy.len as usize];
        // Weights are stored as f32 (7 digits, ample for 8-bit colour); sums run in f64 so that a fully
        // covering layer's alpha stays within ~1e-7 of 1 however wide the footprint.
        let (mut s, mut alpha) = ([0f64; 3], 0f64);
        for (i, &vy) in wy.iter().enumerate() {
            let row = (sy.first as usize + i) * layer.width + sx.first as usize;
            let (mut rs, mut ra) = ([0f64; 3], 0f64);
            for (k, &vx) in wx.iter().enumerate() {
                if layer.packed[row + k] != 0 {
                    let (vx, [r, g, b]) = (vx as f64, layer.rgb[row + k]);
                    rs[0] += vx * r as f64;
                    rs[1] += vx * g as f64;
                    rs[2] += vx * b as f64;
                    ra += vx;
                }
            }
            for ch in 0..3 {
                s[ch] += vy as f64 * rs[ch];
            }
            alpha += vy as f64 * ra;
        }
        (s, alpha)
    }
}

/// The reference: `samples^2` points across each pixel times `samples^2` across its lens's square aperture,
/// each ray traced through the thin lens to every layer, the first lit voxel along it (nearest the eye)
/// taken, and the colours averaged. The points are stratified per axis: for each pixel, each of the four
/// coordinates (pixel x, y, aperture x, y) takes one uniformly jittered value in each of `samples` equal
/// strata, and the rays are their Cartesian product (the random stream is seeded per pixel row, so a render
/// is reproducible). Slow and obviously correct: an unbiased estimate of the beam's mean colour with per-ray
/// occlusion and no compositing assumption. (Grid midpoints would not do: a
/// footprint edge that falls between two midpoints is missed by every finer grid that shares them.)
pub fn render_rays(sys: &System, scene: &Scene, cal: &Calibration, samples: usize, out: &mut [u8]) -> Result<()> {
    render_rays_with(sys, scene, cal, samples, out, Parallelism::Rayon)
}

/// [`render_rays`] on the rayon pool or the caller's thread alone (the same bytes either way: the random
/// stream is seeded per pixel row).
pub fn render_rays_with(sys: &System, scene: &Scene, cal: &Calibration, samples: usize, out: &mut [u8], par: Parallelism) -> Result<()> {
    refuse(sys, cal)?;
    let geo = Geometry::new(sys, cal)?;
    let (nx, ny) = (sys.resolution[0], sys.resolution[1]);
    check_output(out, nx * ny)?;
    if samples == 0 {
        return Err(Error::Invalid { field: "samples".into(), expected: "at least 1 ray per axis".into(), got: "0".into() });
    }
    let (g, f, d, w) = (sys.gap, sys.focal_length, sys.pixel_pitch, sys.aperture_width);
    let (lens_col, lens_row) = geo.unrotated_cells();
    let n = samples as f64;
    let pixel_row = |(r, row): (usize, &mut [u8])| {
        row.fill(0);
        let mut rng = StdRng::seed_from_u64(r as u64);
        let mut strata = |v: &mut Vec<f64>| {
            v.clear();
            v.extend((0..samples).map(|i| (i as f64 + rng.r#gen::<f64>()) / n - 0.5));
        };
        let (mut px_x, mut px_y, mut ap_x, mut ap_y) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (j, px) in row.chunks_exact_mut(3).enumerate() {
            let (a, b) = (lens_col[j], lens_row[r]);
            if a == NONE || b == NONE {
                continue;
            }
            let (cx, cy) = geo.centre(a as usize, b as usize);
            let (x, y) = (geo.pixel_x(j), geo.pixel_y(r));
            let mut sum = [0f64; 3];
            for v in [&mut px_x, &mut px_y, &mut ap_x, &mut ap_y] {
                strata(v);
            }
            for &sy in &px_y {
                for &sx in &px_x {
                    let (xs, ys) = (x + sx * d, y + sy * d);
                    for &uy in &ap_y {
                        for &ux in &ap_x {
                            let (u, v) = (cx + ux * w, cy + uy * w);
                            let (tx, ty) = ((u - xs) / g - (u - cx) / f, (v - ys) / g - (v - cy) / f);
                            for layer in &scene.layers {
                                if let Some(i) = layer.voxel_at(u + tx * layer.z, v + ty * layer.z)
                                    && layer.packed[i] != 0
                                {
                                    for (s, &c) in sum.iter_mut().zip(&layer.rgb[i]) {
                                        *s += c as f64;
                                    }
                                    break;
                                }
                            }
                        }
                    }
                }
            }
            for (p, s) in px.iter_mut().zip(sum) {
                *p = (s / n.powi(4)).round().clamp(0.0, 255.0) as u8;
            }
        }
    };
    match par {
        Parallelism::Rayon => out.par_chunks_mut(nx * 3).enumerate().for_each(pixel_row),
        Parallelism::Sequential => out.chunks_mut(nx * 3).enumerate().for_each(pixel_row),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn system(n: usize, lenses: usize, aperture: &str) -> System {
        let text = format!(
            "[display]\npixel_pitch = \"4.6um\"\nresolution = [{n}, {n}]\n[lens_array]\npitch = \"{}um\"\ncount = [{lenses}, {lenses}]\nfocal_length = \"5.8mm\"\ndesign_wavelength = \"547nm\"\naperture = \"{aperture}\"\n[layout]\ngap = \"5mm\"\n[eye]\nrelief = \"20mm\"\npupil_diameter = \"4mm\"\n",
            4.6 * (n / lenses) as f64
        );
        System::from_toml(&text, "t.toml".as_ref()).unwrap()
    }

    /// A layer at depth z (automatic pitch) of random 3 x 3-voxel blocks, a fraction `lit` of them lit.
    fn blocks(sys: &System, z: f64, size: usize, lit: f64, rng: &mut StdRng) -> Layer {
        let cells: Vec<[u8; 3]> = (0..size.div_ceil(3).pow(2))
            .map(|_| if rng.gen_bool(lit) { [rng.gen_range(1..=255), rng.gen_range(1..=255), rng.gen_range(1..=255)] } else { [0; 3] })
            .collect();
        let rgb = (0..size * size).map(|i| cells[(i / size / 3) * size.div_ceil(3) + (i % size) / 3]).collect();
        Layer::new(z, sys.pixel_pitch * z.abs() / sys.gap, size, size, rgb, format!("z{z}")).unwrap()
    }

    fn both(sys: &System, sc: &Scene, samples: usize) -> (Vec<u8>, Vec<u8>, ThinLensStats) {
        let n = sys.resolution[0] * sys.resolution[1] * 3;
        let (mut fast, mut rays) = (vec![1u8; n], vec![2u8; n]);
        let stats = ThinLensLut::build(sys, &sc.layers, &Calibration::default()).unwrap().render(sc, &mut fast).unwrap();
        render_rays(sys, sc, &Calibration::default(), samples, &mut rays).unwrap();
        (fast, rays, stats)
    }

    fn mean_abs(a: &[u8], b: &[u8]) -> f64 {
        a.iter().zip(b).map(|(&x, &y)| (x as f64 - y as f64).abs()).sum::<f64>() / a.len() as f64
    }

    #[test]
    fn occlusion_edges_are_flagged_and_the_rest_agrees_with_per_ray_occlusion() {
        let sys = system(48, 2, "square");
        let mut rng = StdRng::seed_from_u64(5);
        // A near layer lit on its left half only (one straight occlusion edge) over a fully lit far layer.
        let mut near = blocks(&sys, -46e-3, 90, 1.0, &mut rng);
        let far = blocks(&sys, -100e-3, 90, 1.0, &mut rng);
        let rgb: Vec<[u8; 3]> = near.rgb.iter().enumerate().map(|(i, &c)| if i % 90 < 45 { c } else { [0; 3] }).collect();
        near = Layer::new(near.z, near.pitch, 90, 90, rgb, "near").unwrap();
        let sc = Scene::new(vec![near, far], &sys).unwrap();
        let n = 48 * 48;
        let (mut fast, mut rays, mut mask) = (vec![0u8; 3 * n], vec![0u8; 3 * n], vec![false; n]);
        let t = ThinLensLut::build(&sys, &sc.layers, &Calibration::default()).unwrap();
        let stats = t.render_with_mask(&sc, &mut fast, &mut mask, Parallelism::Sequential).unwrap();
        render_rays(&sys, &sc, &Calibration::default(), 8, &mut rays).unwrap();
        assert_eq!(stats.mixed, mask.iter().filter(|&&m| m).count());
        // The pool and the caller's thread alone give the same bytes, for the table and the reference.
        let (mut pooled, mut rays_seq) = (vec![0u8; 3 * n], vec![0u8; 3 * n]);
        assert_eq!(t.render_with(&sc, &mut pooled, Parallelism::Rayon).unwrap(), stats);
        render_rays_with(&sys, &sc, &Calibration::default(), 8, &mut rays_seq, Parallelism::Sequential).unwrap();
        assert!(pooled == fast && rays_seq == rays, "the renders depend on the parallelism");
        let err = |flagged: bool| {
            let px: Vec<usize> = (0..n).filter(|&i| mask[i] == flagged).collect();
            let e = px.iter().map(|&i| mean_abs(&fast[3 * i..3 * i + 3], &rays[3 * i..3 * i + 3])).sum::<f64>() / px.len() as f64;
            (px.len(), e)
        };
        let ((_, e_clear), (mixed, e_mixed)) = (err(false), err(true));
        // Measured: 2112 clear pixels within 1.26 levels (the reference's own noise at 8^4 rays), 192 flagged
        // along the edge at 3.15.
        assert!(mixed > 0 && mixed < n / 4, "{mixed} flagged");
        assert!(e_clear < 2.0, "clear pixels: {e_clear}");
        assert!(e_mixed > 1.5 * e_clear, "the flagged pixels are where the assumption costs: {e_mixed} vs {e_clear}");
    }

    #[test]
    fn a_uniform_layer_renders_its_colour_and_bad_set_ups_are_refused() {
        let sys = system(48, 2, "square");
        for z in [-36.25e-3, -60e-3, 5e-3] {
            let layer =
                Layer::new(z, sys.pixel_pitch * z.abs() / sys.gap * 3.0, 200, 200, vec![[10, 120, 250]; 200 * 200], "flat").unwrap();
            let sc = Scene::new(vec![layer], &sys).unwrap();
            let mut out = vec![0u8; 48 * 48 * 3];
            let t = ThinLensLut::build(&sys, &sc.layers, &Calibration::default()).unwrap();
            assert_eq!(t.render(&sc, &mut out).unwrap().mixed, 0);
            assert!(out.chunks(3).all(|p| p == [10, 120, 250]), "z {z}");
        }
        let sc = Scene::new(vec![Layer::new(-0.05, 1e-5, 100, 100, vec![[1, 1, 1]; 10000], "l").unwrap()], &sys).unwrap();
        let rotated = Calibration { rotation: 0.01, ..Calibration::default() };
        let e = ThinLensLut::build(&sys, &sc.layers, &rotated).unwrap_err().to_string();
        assert!(e.starts_with("calibration.rotation:"), "{e}");
        let e = ThinLensLut::build(&system(48, 2, "circle"), &sc.layers, &Calibration::default()).unwrap_err().to_string();
        assert!(e.starts_with("lens_array.aperture:"), "{e}");
        let e = render_rays(&sys, &sc, &Calibration::default(), 0, &mut vec![0; 48 * 48 * 3]).unwrap_err().to_string();
        assert!(e.starts_with("samples:"), "{e}");
    }

    #[test]
    fn footprint_weights_are_the_trapezoid_and_sum_to_one() {
        let mut rng = StdRng::seed_from_u64(3);
        for _ in 0..200 {
            let (a, b) = (rng.gen_range(0.0..5.0) * rng.gen_range(0.0..1.0f64).powi(3), rng.gen_range(0.05..3.0));
            let centre = rng.gen_range(-3.0..3.0);
            let mut w = Vec::new();
            let span = footprint(centre, a, b, 0.37, -20.0, 120, &mut w);
            let total: f64 = w.iter().map(|&v| v as f64).sum();
            assert!((total - 1.0).abs() < 1e-5, "a {a}, b {b}: weights sum to {total}");
            // Against direct sampling of the two uniform variables (midpoints, 400 x 400 pairs).
            let k = rng.gen_range(0..span.len as usize);
            let lo = -20.0 + (span.first as usize + k) as f64 * 0.37;
            let m = 400;
            let inside = (0..m * m)
                .filter(|i| {
                    let x = centre + a * ((i / m) as f64 + 0.5) / m as f64 - a / 2.0 + b * ((i % m) as f64 + 0.5) / m as f64 - b / 2.0;
                    (lo..lo + 0.37).contains(&x)
                })
                .count();
            let sampled = inside as f64 / (m * m) as f64;
            assert!((w[k] as f64 - sampled).abs() < 4.0 / m as f64, "a {a}, b {b}: weight {} vs sampled {sampled}", w[k]);
        }
    }

    #[test]
    fn single_layers_converge_to_the_ray_sampled_reference() {
        let sys = system(48, 2, "square");
        let mut rng = StdRng::seed_from_u64(11);
        // On the central depth plane (-36.25 mm), behind and in front of it, and in front of the array.
        // The last case is a layer too small for the field: its edges cut the beams.
        for (z, size) in [(-36.25e-3, 90), (-46e-3, 90), (-100e-3, 90), (-20e-3, 90), (8e-3, 90), (-60e-3, 20)] {
            let sc = Scene::new(vec![blocks(&sys, z, size, 0.5, &mut rng)], &sys).unwrap();
            let errs: Vec<f64> = [2, 4, 8, 16]
                .iter()
                .map(|&s| {
                    let (fast, rays, _) = both(&sys, &sc, s);
                    mean_abs(&fast, &rays)
                })
                .collect();
            eprintln!("z {z}: {errs:?}");
            // The stratified reference converges on the analytic footprint; below 0.6 levels (the rounding
            // of both 8-bit images) a further fall is not required.
            for k in 1..errs.len() {
                assert!(errs[k] < (0.8 * errs[k - 1]).max(0.6), "z {z}: no convergence {errs:?}");
            }
            assert!(errs[3] < 3.0, "z {z}: {errs:?}");
        }
    }
}
