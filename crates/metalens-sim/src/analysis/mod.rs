//! Analyses of simulated fields: widths of peaks, the Airy fit, the MTF, and the whole single-lens
//! characterisation behind the paper's Fig. 2 ([`lens`]).
//!
//! Geometry (the lens design), propagation and analysis are kept apart: this module takes fields and
//! angular spectra and measures them.

mod airy;
pub mod lens;
mod mtf;

pub use airy::{AIRY_HALF_MAX_U, AiryFit, airy, fit_airy};
pub use mtf::{mtf_circle, mtf_from_psf_along, mtf_square, mtf_x_from_psf, mtf_x_from_spectrum, mtf_x_from_spectrum_direct};

/// Full width at half maximum of the peak of `ys` sampled at increasing `xs`, by linear interpolation of
/// the two half-maximum crossings around the largest sample. `None` when the peak touches either end
/// (its width is not inside the window) or the input is empty or not finite.
pub fn fwhm(xs: &[f64], ys: &[f64]) -> Option<f64> {
    if xs.len() != ys.len() || xs.len() < 3 || ys.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let (imax, &peak) = ys.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    let half = peak / 2.0;
    let cross = |i: usize, j: usize| xs[i] + (half - ys[i]) * (xs[j] - xs[i]) / (ys[j] - ys[i]);
    let left = (0..imax).rev().find(|&i| ys[i] < half).map(|i| cross(i, i + 1))?;
    let right = (imax + 1..ys.len()).find(|&i| ys[i] < half).map(|i| cross(i - 1, i))?;
    Some(right - left)
}

/// The position of the largest of `ys` (at increasing, equally spaced `xs`) refined by the parabola through it
/// and its two neighbours; `None` at either end or for fewer than 3 samples.
pub fn parabolic_peak(xs: &[f64], ys: &[f64]) -> Option<(f64, f64)> {
    if xs.len() != ys.len() || xs.len() < 3 {
        return None;
    }
    let (i, _) = ys.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    if i == 0 || i == ys.len() - 1 {
        return None;
    }
    let (a, b, c) = (ys[i - 1], ys[i], ys[i + 1]);
    let den = a - 2.0 * b + c;
    let t = if den < 0.0 { 0.5 * (a - c) / den } else { 0.0 };
    let h = xs[i + 1] - xs[i];
    Some((xs[i] + t * h, b - 0.25 * (a - c) * t))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fwhm_of_a_gaussian_is_its_analytic_width() {
        // exp(-x^2 / (2 s^2)) has FWHM 2 sqrt(2 ln 2) s.
        let s = 1.3;
        let xs: Vec<f64> = (0..=2000).map(|i| -10.0 + i as f64 * 0.01).collect();
        let ys: Vec<f64> = xs.iter().map(|x| (-x * x / (2.0 * s * s)).exp()).collect();
        let w = fwhm(&xs, &ys).unwrap();
        let want = 2.0 * (2.0 * 2f64.ln()).sqrt() * s;
        // Linear interpolation over 0.01 of a curve of curvature ~1/s^2: error ~ h^2 / 8.
        assert!((w - want).abs() < 1e-4, "{w} vs {want}");
        assert_eq!(fwhm(&xs[1000..], &ys[1000..]), None, "peak at the window edge");
        assert_eq!(fwhm(&[], &[]), None);
    }

    #[test]
    fn the_parabolic_peak_of_a_parabola_is_exact() {
        let xs: Vec<f64> = (0..11).map(|i| i as f64 * 0.5).collect();
        let ys: Vec<f64> = xs.iter().map(|x| 3.0 - (x - 2.3f64).powi(2)).collect();
        let (x, y) = parabolic_peak(&xs, &ys).unwrap();
        assert!((x - 2.3).abs() < 1e-12 && (y - 3.0).abs() < 1e-12, "{x} {y}");
        assert_eq!(parabolic_peak(&xs[5..], &ys[5..]), None, "maximum at the first sample");
    }
}
