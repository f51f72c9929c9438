//! The reference: the direct Rayleigh-Sommerfeld sum.

use super::{Plans, Propagator, Validity, par_map, start};
use crate::Error;
use ndarray::Array2;
use num_complex::Complex64;
use optics_core::Field;
use optics_core::fft::Parallelism;
use rayon::prelude::*;

/// The first Rayleigh-Sommerfeld diffraction integral evaluated by direct summation over the samples:
/// `U(x, y, z) = sum U(x', y') h(x - x', y - y', z) dx dy`, with the exact impulse response (for
/// `exp(-i omega t)`)
/// `h(r) = z / (2 pi r^2) (1 / r - i k) exp(i k r)`, `r = sqrt(dx^2 + dy^2 + z^2)`
/// (Goodman, *Introduction to Fourier Optics*, 3rd ed., eq. 3-74 with the exact derivative of the Green's
/// function). No approximation but the quadrature; O(N_in N_out), parallel over output points. Use it for
/// points, line cuts and small windows; it is what every fast method is tested against.
#[derive(Clone, Copy, Debug, Default)]
pub struct RayleighSommerfeld;

/// The distance checks of every sum: `start`'s, and z = 0 refused (the kernel is singular on the source plane).
fn check_distance(field: &Field, z: f64) -> Result<(), Error> {
    start(field, z)?;
    if z == 0.0 {
        return Err(Error::invalid("z", "z > 0 for the Rayleigh-Sommerfeld sum (its kernel is singular at z = 0)", ""));
    }
    Ok(())
}

/// The impulse response `h` for a source at offset `(dx, dy)` from the point, `z2 = z^2`: one function, so that
/// every sum evaluates it with the same bits.
#[inline]
fn kernel(dx: f64, dy: f64, z: f64, z2: f64, k: f64) -> Complex64 {
    let r2 = dx.powi(2) + dy.powi(2) + z2;
    let r = r2.sqrt();
    Complex64::new(1.0 / r, -k) * Complex64::from_polar(z / (2.0 * std::f64::consts::PI * r2), k * r)
}

impl RayleighSommerfeld {
    /// The field at distance `z` at arbitrary points `(x, y)` (metres), each point's sum split over
    /// `parallelism` (the same bits either way).
    /// z = 0 is refused: the kernel is singular on the source plane (use the field itself there).
    pub fn at_points(&self, field: &Field, z: f64, points: &[(f64, f64)], parallelism: Parallelism) -> Result<Vec<Complex64>, Error> {
        check_distance(field, z)?;
        let g = field.grid;
        let k = field.k();
        let area = g.dx * g.dy;
        let xs = g.xs();
        let ys = g.ys();
        let src: Vec<(f64, f64, Complex64)> =
            field.data.indexed_iter().filter(|(_, v)| v.norm_sqr() > 0.0).map(|((r, c), v)| (xs[c], ys[r], *v)).collect();
        let z2 = z * z;
        let kernel_sum = |x: f64, y: f64, part: &[(f64, f64, Complex64)]| {
            let mut acc = Complex64::new(0.0, 0.0);
            for &(sx, sy, u) in part {
                acc += u * kernel(x - sx, y - sy, z, z2, k);
            }
            acc
        };
        // Parallel over fixed chunks of sources, the partial sums added in chunk order: balanced for a single
        // point, and the same bits whatever the thread count.
        const CHUNK: usize = 8192;
        Ok(points
            .iter()
            .map(|&(x, y)| {
                let parts: Vec<Complex64> = match parallelism {
                    Parallelism::Sequential => src.chunks(CHUNK).map(|part| kernel_sum(x, y, part)).collect(),
                    Parallelism::Rayon => src.par_chunks(CHUNK).map(|part| kernel_sum(x, y, part)).collect(),
                };
                parts.iter().sum::<Complex64>() * area
            })
            .collect())
    }

    /// The field at each distance of `zs` on the optical axis `x = y = 0`: [`RayleighSommerfeld::at_points`] at
    /// `(0, 0)`, with the same kernel values, the sum regrouped.
    ///
    /// On the axis the kernel depends on a sample only through `x'^2` and `y'^2`. The grid's columns `c` and
    /// `nx - c` sit at exactly opposite `x` (`Grid::x` is `(c - nx / 2) dx`), and so do its rows. So the field
    /// is folded once onto one quadrant (the four mirror samples added), and with `dx = dy` also across the
    /// diagonal, and the kernel is evaluated once per folded sample and distance: about 1/8 as many kernel
    /// evaluations for any field, symmetric or not. Each kernel value is computed from the same inputs as in
    /// the direct sum, bit for bit. The sum becomes `sum (u1 + u2 + ...) h` instead of `sum u h`, which agrees
    /// to rounding (tested against `at_points` to 1e-13 on an asymmetric field).
    pub fn on_axis(&self, field: &Field, zs: &[f64], parallelism: Parallelism) -> Result<Vec<Complex64>, Error> {
        for &z in zs {
            check_distance(field, z)?;
        }
        let g = field.grid;
        let (hx, hy) = (g.nx / 2, g.ny / 2);
        // folded[b][a]: the samples at |x| = a dx and |y| = b dy, added.
        let mut folded = Array2::<Complex64>::zeros((hy + 1, hx + 1));
        for ((r, c), v) in field.data.indexed_iter() {
            folded[[r.abs_diff(hy), c.abs_diff(hx)]] += *v;
        }
        let diagonal = g.dx == g.dy && hx == hy;
        if diagonal {
            for b in 0..=hy {
                for a in 0..b {
                    let v = folded[[a, b]];
                    folded[[b, a]] += v;
                    folded[[a, b]] = Complex64::new(0.0, 0.0);
                }
            }
        }
        // |x| of folded column a: exactly `Grid::x` of columns hx + a and, negated, hx - a.
        let xs: Vec<f64> = (0..=hx).map(|a| a as f64 * g.dx).collect();
        let ys: Vec<f64> = (0..=hy).map(|b| b as f64 * g.dy).collect();
        let k = field.k();
        Ok(zs.iter().map(|&z| self.folded_sum(&folded, &xs, &ys, k, z, parallelism) * (g.dx * g.dy)).collect())
    }

    /// `sum folded[b][a] h(xs[a], ys[b], z)` over the folded field, rows added in row order whatever the thread
    /// count (the same bits sequential or parallel).
    fn folded_sum(&self, folded: &Array2<Complex64>, xs: &[f64], ys: &[f64], k: f64, z: f64, parallelism: Parallelism) -> Complex64 {
        let z2 = z * z;
        // One row of the folded field, `at_points`'s kernel with x = y = 0.
        let row_sum = |b: usize| {
            let mut acc = Complex64::new(0.0, 0.0);
            for (a, &u) in folded.row(b).iter().enumerate() {
                if u.norm_sqr() == 0.0 {
                    continue;
                }
                acc += u * kernel(0.0 - xs[a], 0.0 - ys[b], z, z2, k);
            }
            acc
        };
        par_map(parallelism, ys.len(), row_sum).iter().sum()
    }

    /// The field at distance `z` along the x line at height `y`, at the given x positions.
    pub fn line_x(&self, field: &Field, z: f64, y: f64, xs: &[f64], parallelism: Parallelism) -> Result<Vec<Complex64>, Error> {
        let pts: Vec<(f64, f64)> = xs.iter().map(|&x| (x, y)).collect();
        self.at_points(field, z, &pts, parallelism)
    }
}

impl Propagator for RayleighSommerfeld {
    fn name(&self) -> &'static str {
        "rayleigh-sommerfeld"
    }

    fn propagate(&self, field: &Field, z: f64, plans: &Plans) -> Result<Field, Error> {
        if let Some(same) = start(field, z)? {
            return Ok(same);
        }
        let g = field.grid;
        let pts: Vec<(f64, f64)> = (0..g.ny).flat_map(|r| (0..g.nx).map(move |c| (g.x(c), g.y(r)))).collect();
        let v = self.at_points(field, z, &pts, plans.parallelism())?;
        let data = Array2::from_shape_vec(g.shape(), v).map_err(|e| Error::invalid("grid", e.to_string(), ""))?;
        Ok(Field::new(data, g, field.wavelength)?)
    }

    /// The sum is the exact field radiated by the samples taken as point sources. It is the field of the
    /// continuous, band-limited field they sample when no replica of the sampled spectrum (period `1 / dx`)
    /// reaches the propagating band `|f| < 1 / lambda`: `1 / dx - B >= 1 / lambda`, with B the field's
    /// bandwidth (the sampling theorem applied to the angular spectrum; replicas in the evanescent band decay
    /// within about a wavelength of the source plane).
    fn validity(&self, field: &Field, _z: f64, plans: &Plans) -> Validity {
        let b = super::asm::bandwidth(field, plans);
        let d = field.grid.dx.max(field.grid.dy);
        let need = 1.0 / (1.0 / field.wavelength + b);
        Validity {
            valid: d <= need,
            reason: format!(
                "rayleigh-sommerfeld: pitch {d:.4e} m {} 1 / (1/lambda + B) = {need:.4e} m for bandwidth B = {b:.4e} /m",
                if d <= need { "<=" } else { ">" }
            ),
        }
    }
}
