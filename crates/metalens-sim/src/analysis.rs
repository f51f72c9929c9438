//! Analyses of simulated fields (this release: the width of a peak; PSF, MTF and DOF follow in issue 4).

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
}
