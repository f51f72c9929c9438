//! The modulation transfer function along x, from an angular spectrum (exact) or from a sampled PSF image
//! (simulated or measured), and the diffraction limits it is compared with.

use crate::propagation::SpectrumAt;
use num_complex::Complex64;
use optics_core::fft::Parallelism;

/// MTF along x at the frequencies `m dfx`, m = 0 .. count, from the spectrum `P = A H(z)` of the field at the
/// PSF plane. The incoherent OTF is the autocorrelation of the coherent spectrum (Goodman, *Introduction to
/// Fourier Optics*, 3rd ed., eq. 6-28): `OTF(nu, 0) = sum_f P(f + nu) conj(P(f)) / sum_f |P(f)|^2`. The shift
/// is by whole bins of the natural-order spectrum without wrap-around, so this is the MTF of the continuous
/// intensity of the band-limited field: exact, with no sampling of the PSF and no window truncation.
///
/// The fast form of [`mtf_x_from_spectrum_direct`] (the reference it is tested against): by the
/// Wiener-Khinchin theorem each row's autocorrelation is the inverse DFT of its power spectrum, so the rows'
/// sum is one inverse transform of `sum_rows |DFT(row)|^2`, each row zero-padded to at least `nx + count` so
/// that no lag wraps. That is `ny` forward transforms and one inverse, `O(ny L log L)` with `L` the padded
/// length, against the direct sum's `O(count ny nx)`. The rows are summed in fixed blocks in row order, so the
/// values do not depend on `parallelism`.
pub fn mtf_x_from_spectrum(s: &SpectrumAt, count: usize, parallelism: Parallelism) -> Vec<f64> {
    use rustfft::FftPlanner;
    const BLOCK: usize = 32;
    let p = &s.values;
    let (ny, nx) = p.dim();
    let norm: f64 = p.iter().map(|v| v.norm_sqr()).sum();
    if norm == 0.0 || count == 0 {
        return vec![0.0; count];
    }
    let lags = count.min(nx);
    let len = (nx + lags).next_power_of_two();
    let mut planner = FftPlanner::<f64>::new();
    let (fwd, inv) = (planner.plan_fft_forward(len), planner.plan_fft_inverse(len));
    let zero = Complex64::new(0.0, 0.0);
    let blocks = ny.div_ceil(BLOCK);
    // Each block of rows: zero-padded, transformed in one batch, its power spectra summed.
    let partial = crate::propagation::par_map(parallelism, blocks, |b| {
        let rows = b * BLOCK..((b + 1) * BLOCK).min(ny);
        let mut buf = vec![zero; rows.len() * len];
        for (chunk, r) in buf.chunks_exact_mut(len).zip(rows) {
            for (d, v) in chunk.iter_mut().zip(p.row(r)) {
                *d = *v;
            }
        }
        let mut scratch = vec![zero; fwd.get_inplace_scratch_len()];
        fwd.process_with_scratch(&mut buf, &mut scratch);
        let mut power = vec![0.0; len];
        for chunk in buf.chunks_exact(len) {
            for (a, v) in power.iter_mut().zip(chunk) {
                *a += v.norm_sqr();
            }
        }
        power
    });
    let mut acc = vec![zero; len];
    for power in &partial {
        for (a, v) in acc.iter_mut().zip(power) {
            a.re += v;
        }
    }
    inv.process(&mut acc);
    // rustfft's inverse is unscaled: the autocorrelation at lag m is acc[m] / len.
    let scale = 1.0 / (len as f64 * norm);
    (0..count).map(|m| if m < lags { acc[m].norm() * scale } else { 0.0 }).collect()
}

/// The reference for [`mtf_x_from_spectrum`]: the autocorrelation summed directly, lag by lag,
/// `O(count ny nx)`. The lags are computed in parallel when `parallelism` asks (the same values either way).
pub fn mtf_x_from_spectrum_direct(s: &SpectrumAt, count: usize, parallelism: Parallelism) -> Vec<f64> {
    let p = &s.values;
    let (ny, nx) = p.dim();
    let norm: f64 = p.iter().map(|v| v.norm_sqr()).sum();
    if norm == 0.0 {
        return vec![0.0; count];
    }
    crate::propagation::par_map(parallelism, count, |m| {
        if m >= nx {
            return 0.0;
        }
        let mut acc = Complex64::new(0.0, 0.0);
        for r in 0..ny {
            for c in 0..nx - m {
                acc += p[[r, c + m]] * p[[r, c]].conj();
            }
        }
        acc.norm() / norm
    })
}

/// MTF along x at `freqs` (cycles per metre) of an intensity image `psf` (row i, column j at `xs[j]`): the
/// line spread function `sum_i psf[i, j]` transformed by a direct sum and normalised at zero frequency. The
/// form for measured PSFs; it is only as good as the image's window (energy outside it is missing) and
/// sampling (the PSF must be sampled at least at twice its cut-off frequency).
pub fn mtf_x_from_psf(psf: ndarray::ArrayView2<f64>, xs: &[f64], freqs: &[f64]) -> Vec<f64> {
    let lsf: Vec<f64> = (0..psf.ncols()).map(|j| psf.column(j).sum()).collect();
    let total: f64 = lsf.iter().sum();
    let two_pi = 2.0 * std::f64::consts::PI;
    freqs
        .iter()
        .map(|&nu| {
            let v: Complex64 = lsf.iter().zip(xs).map(|(&l, &x)| Complex64::from_polar(l, -two_pi * nu * x)).sum();
            if total > 0.0 { v.norm() / total } else { 0.0 }
        })
        .collect()
}

/// MTF at frequency `nu` (cycles per metre) along the unit direction `u = (ux, uy)` of an intensity image `psf`
/// (row i at `ys[i]`, column j at `xs[j]`): `|sum I(x, y) exp(-2 pi i nu (ux x + uy y))| / sum I`, the modulus
/// of the OTF at the frequency vector `nu u` by a direct sum (separable: one factor per column and per row). For
/// a direction that is not an axis, such as the radial and tangential directions of an oblique lens's PSF. Like
/// [`mtf_x_from_psf`] (which it equals along x), it is only as good as the image's window and sampling.
pub fn mtf_from_psf_along(psf: ndarray::ArrayView2<f64>, xs: &[f64], ys: &[f64], u: (f64, f64), nu: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let ex: Vec<Complex64> = xs.iter().map(|&x| Complex64::from_polar(1.0, -two_pi * nu * u.0 * x)).collect();
    let (mut acc, mut total) = (Complex64::new(0.0, 0.0), 0.0);
    for (row, &y) in psf.rows().into_iter().zip(ys) {
        let line: Complex64 = row.iter().zip(&ex).map(|(&v, &e)| e * v).sum();
        acc += line * Complex64::from_polar(1.0, -two_pi * nu * u.1 * y);
        total += row.sum();
    }
    if total > 0.0 { acc.norm() / total } else { 0.0 }
}

/// Diffraction-limited MTF along x of an aberration-free square (or any rectangular) pupil: the triangle
/// `1 - nu / cutoff`, `cutoff = D / (lambda f)` (the autocorrelation of a rectangle).
pub fn mtf_square(nu: f64, cutoff: f64) -> f64 {
    (1.0 - nu.abs() / cutoff).max(0.0)
}

/// Diffraction-limited MTF of an aberration-free circular pupil of cut-off `cutoff = D / (lambda f)`:
/// `(2 / pi) (acos s - s sqrt(1 - s^2))`, `s = nu / cutoff` (Goodman eq. 6-32). The paper's limit for its
/// square lenses is this with D the square's diagonal.
pub fn mtf_circle(nu: f64, cutoff: f64) -> f64 {
    let s = nu.abs() / cutoff;
    if s >= 1.0 { 0.0 } else { 2.0 / std::f64::consts::PI * (s.acos() - s * (1.0 - s * s).sqrt()) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    #[test]
    fn a_uniform_square_pupil_has_the_triangle_and_the_image_form_agrees() {
        // A uniform spectrum over a 41 x 41 square of bins: the autocorrelation is the triangle exactly.
        let n = 41;
        let df = 1.0;
        let s = SpectrumAt {
            values: Array2::from_elem((n, n), Complex64::new(1.0, 0.0)),
            fx: (0..n).map(|i| i as f64 - 20.0).collect(),
            fy: (0..n).map(|i| i as f64 - 20.0).collect(),
            dfx: df,
            dfy: df,
        };
        let m = mtf_x_from_spectrum(&s, 50, Parallelism::Sequential);
        for (k, v) in m.iter().enumerate() {
            let want = mtf_square(k as f64, n as f64);
            assert!((v - want).abs() < 1e-12, "{k}: {v} vs {want}");
        }
        // The PSF of that pupil is separable, |sum_f exp(2 pi i f x)|^2: its line spread function along x
        // (one row suffices), sampled at 1/(4 n) over one period 1/df, gives the same MTF by the image form.
        let xs: Vec<f64> = (0..4 * n).map(|i| (i as f64 - 2.0 * n as f64) / (4.0 * n as f64)).collect();
        let row: Vec<f64> = xs
            .iter()
            .map(|&x| s.fx.iter().map(|&f| Complex64::from_polar(1.0, 2.0 * std::f64::consts::PI * f * x)).sum::<Complex64>().norm_sqr())
            .collect();
        let psf = Array2::from_shape_vec((1, xs.len()), row).unwrap();
        let freqs: Vec<f64> = (0..41).map(f64::from).collect();
        let mi = mtf_x_from_psf(psf.view(), &xs, &freqs);
        for (k, v) in mi.iter().enumerate() {
            assert!((v - m[k]).abs() < 1e-9, "{k}: {v} vs {}", m[k]);
        }
    }

    #[test]
    fn the_fast_mtf_is_the_direct_autocorrelation() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        // Odd and even widths, fewer rows than a block and several blocks with a remainder, lags short of the
        // width and beyond it (the latter are 0 by definition).
        for (ny, nx, count) in [(1, 1, 3), (5, 17, 9), (33, 64, 64), (70, 101, 140), (97, 256, 40)] {
            let values = Array2::from_shape_fn((ny, nx), |_| Complex64::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)));
            let s =
                SpectrumAt { values, fx: (0..nx).map(|i| i as f64).collect(), fy: (0..ny).map(|i| i as f64).collect(), dfx: 1.0, dfy: 1.0 };
            let fast = mtf_x_from_spectrum(&s, count, Parallelism::Sequential);
            let direct = mtf_x_from_spectrum_direct(&s, count, Parallelism::Sequential);
            assert_eq!(fast.len(), count);
            // The FFT's rounding grows with log2 of the padded length; the MTF is at most 1.
            let tol = 1e-14 * ((nx + count).next_power_of_two() as f64).log2().max(1.0) * 4.0;
            for (m, (a, b)) in fast.iter().zip(&direct).enumerate() {
                assert!((a - b).abs() <= tol, "{ny} x {nx}, lag {m}: fast {a}, direct {b}");
            }
            assert_eq!(fast, mtf_x_from_spectrum(&s, count, Parallelism::Rayon), "the values depend on the parallelism");
        }
    }

    #[test]
    fn the_mtf_along_a_direction_is_the_x_form_on_x_and_the_gaussians_closed_form_on_a_diagonal() {
        // An anisotropic, off-centre Gaussian spot on a grid wide enough that its tails are below 1e-20.
        let (sx, sy, dx) = (2.0e-6, 3.0e-6, 0.25e-6);
        let xs: Vec<f64> = (0..201).map(|i| (i as f64 - 90.0) * dx).collect();
        let ys: Vec<f64> = (0..241).map(|i| (i as f64 - 130.0) * dx).collect();
        let psf = Array2::from_shape_fn((ys.len(), xs.len()), |(i, j)| {
            let (x, y) = (xs[j] - 1.5e-6, ys[i] + 2.0e-6);
            (-x * x / (2.0 * sx * sx) - y * y / (2.0 * sy * sy)).exp()
        });
        for nu in [0.0, 2.0e4, 1.0e5, 1.5e5] {
            let along_x = mtf_from_psf_along(psf.view(), &xs, &ys, (1.0, 0.0), nu);
            let x_form = mtf_x_from_psf(psf.view(), &xs, &[nu])[0];
            assert!((along_x - x_form).abs() < 1e-12, "nu {nu}: {along_x} vs {x_form}");
            // The Gaussian's OTF at frequency vector nu u: exp(-2 pi^2 nu^2 (sx^2 ux^2 + sy^2 uy^2)).
            let u = (0.6, -0.8);
            let want = (-2.0 * std::f64::consts::PI.powi(2) * nu * nu * (sx * sx * u.0 * u.0 + sy * sy * u.1 * u.1)).exp();
            let got = mtf_from_psf_along(psf.view(), &xs, &ys, u, nu);
            assert!((got - want).abs() < 1e-9, "nu {nu}: {got} vs {want}");
        }
        // A Gaussian rotated by 30 deg (its axes no longer the grid's), so that the sign of each direction
        // component and the pairing of rows with ys matter: exp(-2 pi^2 nu^2 u^T C u), C its covariance.
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let cov = [
            [c * c * sx * sx + s * s * sy * sy, c * s * (sx * sx - sy * sy)],
            [c * s * (sx * sx - sy * sy), s * s * sx * sx + c * c * sy * sy],
        ];
        let det = cov[0][0] * cov[1][1] - cov[0][1] * cov[0][1];
        let rotated = Array2::from_shape_fn((ys.len(), xs.len()), |(i, j)| {
            let (x, y) = (xs[j], ys[i]);
            (-(cov[1][1] * x * x - 2.0 * cov[0][1] * x * y + cov[0][0] * y * y) / (2.0 * det)).exp()
        });
        for u in [(0.6, 0.8), (0.6, -0.8), (1.0, 0.0), (0.0, 1.0)] {
            let nu = 1.0e5;
            let q = cov[0][0] * u.0 * u.0 + 2.0 * cov[0][1] * u.0 * u.1 + cov[1][1] * u.1 * u.1;
            let want = (-2.0 * std::f64::consts::PI.powi(2) * nu * nu * q).exp();
            let got = mtf_from_psf_along(rotated.view(), &xs, &ys, u, nu);
            assert!((got - want).abs() < 1e-9, "u {u:?}: {got} vs {want}");
        }
        // The two diagonals differ for the rotated spot, so a sign error would fail above.
        let (d1, d2) =
            (mtf_from_psf_along(rotated.view(), &xs, &ys, (0.6, 0.8), 1e5), mtf_from_psf_along(rotated.view(), &xs, &ys, (0.6, -0.8), 1e5));
        assert!((d1 - d2).abs() > 0.05, "{d1} vs {d2}");
        // The transposed image along y is the image along x.
        let t = psf.t().to_owned();
        let a = mtf_from_psf_along(psf.view(), &xs, &ys, (1.0, 0.0), 1e5);
        let b = mtf_from_psf_along(t.view(), &ys, &xs, (0.0, 1.0), 1e5);
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        assert_eq!(mtf_from_psf_along(Array2::zeros((3, 3)).view(), &[0.0; 3], &[0.0; 3], (1.0, 0.0), 1.0), 0.0);
    }

    #[test]
    fn the_circular_limit_has_its_closed_form_values() {
        assert!((mtf_circle(0.0, 1.0) - 1.0).abs() < 1e-15);
        assert_eq!(mtf_circle(1.0, 1.0), 0.0);
        // s = 0.5: (2/pi)(pi/3 - 0.5 sqrt(0.75)) = 0.391002...
        assert!((mtf_circle(0.5, 1.0) - 0.391_002_218_955_316).abs() < 1e-12);
        assert_eq!(mtf_square(2.0, 1.0), 0.0);
    }
}
