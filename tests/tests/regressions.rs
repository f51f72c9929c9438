//! Workspace-level physics regressions: the paper's system files and the numerical conventions the
//! optics crates rely on, checked against closed-form answers.

use ii_render::system::{DepthPlane, Limit, System};
use ndarray::Array2;
use num_complex::Complex64;
use optics_core::fft::{Direction, Fft2Planner, Parallelism, fftshift, ifftshift};
use optics_core::{Field, Grid};
use std::path::{Path, PathBuf};

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

fn cdp(s: &System) -> f64 {
    match s.central_depth_plane() {
        DepthPlane::Finite { z } => z,
        DepthPlane::Infinity => f64::INFINITY,
    }
}

#[test]
fn paper_real_mode_central_depth_plane_is_36_25_mm() {
    let s = System::from_file(&data("data/systems/paper-real.toml")).unwrap();
    assert!((cdp(&s) + 0.03625).abs() < 1e-6, "{}", cdp(&s));
    assert_eq!(s.pixels_per_lens(), 100.0);
    assert!(s.warnings().is_empty(), "{:?}", s.warnings());
}

#[test]
fn paper_ar_mode_central_depth_plane_is_about_555_mm() {
    let s = System::from_file(&data("data/systems/paper-ar.toml")).unwrap();
    assert!((cdp(&s) + 0.555).abs() < 1e-3, "{}", cdp(&s));
    // Diffraction at the 460 um aperture (1.19 mrad, 14.7 PPD) limits, not the 4.6 um pixel: the paper's
    // 14.4 PPD is within 3 % of it.
    let r = s.angular_resolution();
    assert_eq!(r.limited_by, Limit::Diffraction);
    assert!((r.pixels_per_degree / 14.4 - 1.0).abs() < 0.03, "{}", r.pixels_per_degree);
}

/// The FFT conventions (sign, scaling, centring by ifftshift/fftshift, frequency grid) reproduce the
/// continuous Fourier transform of a Gaussian: F{exp(-pi x^2 / a^2)} = a exp(-pi a^2 f^2) per axis.
#[test]
fn fft_of_a_gaussian_is_the_analytic_transform() {
    let (dx, a) = (0.05, 0.8);
    // Odd along x, even along y: the origin must be a sample in both cases.
    let grid = Grid::new(127, 100, dx, dx).unwrap();
    let g = |x: f64, y: f64| (-std::f64::consts::PI * (x * x + y * y) / (a * a)).exp();
    let field = Field::from_fn(grid, 1e-6, |x, y| Complex64::new(g(x, y), 0.0)).unwrap();
    let mut spec = ifftshift(&field.data);
    Fft2Planner::new().plan(grid.ny, grid.nx).process(&mut spec, Direction::Forward, Parallelism::Rayon).unwrap();
    let spec = fftshift(&spec).mapv(|c| c * dx * dx);
    let want = Array2::from_shape_fn(grid.shape(), |(r, i)| {
        let (fx, fy) = (grid.fx(i), grid.fy(r));
        a * a * (-std::f64::consts::PI * a * a * (fx * fx + fy * fy)).exp()
    });
    let err = spec.iter().zip(want.iter()).map(|(s, w)| (s - w).norm()).fold(0.0, f64::max);
    // The Gaussian is negligible at the window edge (exp(-pi 2.5^2/0.64) ~ 5e-14) and its spectrum at the
    // Nyquist frequency, so the DFT equals the continuous transform to rounding.
    assert!(err < 1e-12, "max error {err:e}");
    // The imaginary part vanishes: the origin sits exactly on a sample, as the grid convention promises.
    assert!(spec.iter().all(|c| c.im.abs() < 1e-12));
}
