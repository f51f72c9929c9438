//! Workspace-level physics regressions: the paper's system files and the numerical conventions the
//! optics crates rely on, checked against closed-form answers; and the paper's metalens (Fig. 2) against
//! diffraction theory, the paper's measurements, and golden values written by `just bless`.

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

// ---- Fig. 2: the paper's ideal lens (460 um square, f = 5.8 mm, 547 nm), as `metaii fig2` simulates it ----

use metalens_sim::analysis::lens::{LensReport, Settings, characterise};
use metalens_sim::analysis::mtf_square;
use metalens_sim::design::LensDesign;

fn paper_lens() -> LensReport {
    let lens = LensDesign::paper();
    let plans = metalens_sim::propagation::Plans::new(Parallelism::Rayon);
    characterise(&lens, lens.design_wavelength, None, &Settings::default(), &plans).unwrap()
}

const GOLDEN: &str = "tests/golden/fig2.json";

fn golden_values(r: &LensReport) -> serde_json::Value {
    serde_json::json!({
        "focal_length_m": r.focal_length,
        "dof_m": r.dof,
        "fwhm_x_m": r.fwhm_x,
        "fwhm_airy_m": r.airy.fwhm,
        "efficiency": r.efficiency,
        "strehl": r.strehl,
    })
}

#[test]
fn fig2_ideal_lens_meets_diffraction_theory_and_the_paper() {
    let r = paper_lens();
    let lens = LensDesign::paper();
    // Half-maximum width of the x cut against 0.886 lambda z / D for a square aperture at the plane it is in.
    let theory = 0.886 * lens.design_wavelength * r.focal_length / lens.width;
    assert!((r.fwhm_x / theory - 1.0).abs() < 0.01, "FWHM {:.4e} vs theory {theory:.4e}", r.fwhm_x);
    // The Airy fit against the paper's measured 6.6 um.
    assert!((r.airy.fwhm / 6.6e-6 - 1.0).abs() < 0.10, "Airy FWHM {:.4e} vs 6.6 um", r.airy.fwhm);
    // The MTF along x of the ideal square lens is the triangle to D / (lambda f).
    let worst = r.mtf_x.iter().zip(&r.limit_square).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(worst < 0.01, "MTF differs from the triangle by {worst}");
    for (nu, l) in r.mtf_freq.iter().zip(&r.limit_square) {
        let want = mtf_square(*nu, lens.width / (lens.design_wavelength * lens.focal_length));
        assert!((l - want).abs() < 1e-12);
    }
    // The depth of focus and the focal length are of the paper's order (measured 392 um, 5.8 mm); the exact
    // values are pinned by the golden test below.
    assert!(r.dof > 300e-6 && r.dof < 600e-6, "{}", r.dof);
    assert!((r.focal_length / 5.8e-3 - 1.0).abs() < 0.01, "{}", r.focal_length);
}

#[test]
fn fig2_ideal_lens_matches_its_golden_values() {
    let path = data(GOLDEN);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e}; golden values are written only by `just bless`", path.display()));
    let golden: serde_json::Value = serde_json::from_str(&text).unwrap();
    let got = golden_values(&paper_lens());
    // Tight: the computation is deterministic (fixed sums, any thread count); the slack is for other CPUs'
    // libm and FMA rounding only.
    for (key, tol) in
        [("focal_length_m", 1e-7), ("dof_m", 1e-6), ("fwhm_x_m", 1e-6), ("fwhm_airy_m", 1e-6), ("efficiency", 1e-6), ("strehl", 1e-6)]
    {
        let (a, b) = (got[key].as_f64().unwrap(), golden["values"][key].as_f64().unwrap_or(f64::NAN));
        assert!((a / b - 1.0).abs() < tol, "{key}: {a:.9e} vs golden {b:.9e} (rel {:.2e} > {tol:e})", a / b - 1.0);
    }
}

/// Writes the golden file. Run only by `just bless` (ignored, and refuses without BLESS=1).
#[test]
#[ignore = "writes golden values: run by `just bless` only"]
fn bless_fig2() {
    assert_eq!(std::env::var("BLESS").as_deref(), Ok("1"), "set BLESS=1 (use `just bless`)");
    let v = serde_json::json!({
        "what": "the paper's ideal lens (460 um square, f = 5.8 mm, 547 nm), metalens_sim::analysis::lens::characterise with default settings",
        "written_by": "just bless",
        "values": golden_values(&paper_lens()),
    });
    let path = data(GOLDEN);
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap() + "\n").unwrap();
}
