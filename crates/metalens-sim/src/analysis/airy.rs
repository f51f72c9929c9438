//! The Airy fit of a focal-spot cross-section (the paper's Fig. 2g), by Levenberg-Marquardt.

use crate::Error;
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DVector, Dyn, OMatrix, Owned, U3, Vector3};

/// The u at which the Airy pattern `[2 J1(u) / u]^2` falls to one half.
pub const AIRY_HALF_MAX_U: f64 = 1.616_339_948_310_703;

/// The Airy pattern `[2 J1(u) / u]^2` (1 at u = 0), Bessel J1 from libm.
pub fn airy(u: f64) -> f64 {
    let a = jinc(u);
    a * a
}

/// `2 J1(u) / u`, with its series below 1e-4 (where the quotient loses digits).
fn jinc(u: f64) -> f64 {
    if u.abs() < 1e-4 { 1.0 - u * u / 8.0 } else { 2.0 * libm::j1(u) / u }
}

/// `d/du [2 J1(u) / u] = -2 J2(u) / u`.
fn jinc_prime(u: f64) -> f64 {
    if u.abs() < 1e-4 { -u / 4.0 } else { -2.0 * libm::jn(2, u) / u }
}

/// The result of [`fit_airy`]: `I(x) = amplitude [2 J1(u) / u]^2`, `u = 2 u_half (x - centre) / fwhm`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AiryFit {
    /// Peak value.
    pub amplitude: f64,
    /// Centre, in the units of the abscissae.
    pub centre: f64,
    /// Full width at half maximum of the fitted Airy pattern.
    pub fwhm: f64,
    /// Root-mean-square residual over the fitted points, relative to the amplitude.
    pub rms_residual: f64,
    /// Number of points fitted.
    pub points: usize,
    /// Residual evaluations the minimiser used.
    pub evaluations: usize,
}

impl AiryFit {
    /// The fitted curve at `x`.
    pub fn eval(&self, x: f64) -> f64 {
        self.amplitude * airy(2.0 * AIRY_HALF_MAX_U * (x - self.centre) / self.fwhm)
    }
}

struct Problem<'a> {
    xs: &'a [f64],
    ys: &'a [f64],
    p: Vector3<f64>,
}

impl LeastSquaresProblem<f64, Dyn, U3> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U3>;
    type ParameterStorage = Owned<f64, U3>;

    fn set_params(&mut self, p: &Vector3<f64>) {
        self.p = *p;
    }

    fn params(&self) -> Vector3<f64> {
        self.p
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let (a, x0, w) = (self.p[0], self.p[1], self.p[2]);
        if w.is_nan() || w <= 0.0 {
            return None;
        }
        let c = 2.0 * AIRY_HALF_MAX_U / w;
        Some(DVector::from_iterator(self.xs.len(), self.xs.iter().zip(self.ys).map(|(&x, &y)| a * airy(c * (x - x0)) - y)))
    }

    fn jacobian(&self) -> Option<OMatrix<f64, Dyn, U3>> {
        let (a, x0, w) = (self.p[0], self.p[1], self.p[2]);
        if w.is_nan() || w <= 0.0 {
            return None;
        }
        let c = 2.0 * AIRY_HALF_MAX_U / w;
        let mut j = OMatrix::<f64, Dyn, U3>::zeros(self.xs.len());
        for (i, &x) in self.xs.iter().enumerate() {
            let u = c * (x - x0);
            let (g, dg) = (jinc(u), jinc_prime(u));
            let dm_du = a * 2.0 * g * dg;
            j[(i, 0)] = g * g;
            j[(i, 1)] = dm_du * -c;
            j[(i, 2)] = dm_du * -u / w;
        }
        Some(j)
    }
}

/// Fit an Airy pattern to the samples `(xs, ys)` by Levenberg-Marquardt (Moré's MINPACK form, the
/// `levenberg-marquardt` crate), starting from the largest sample and the half-maximum width of the data.
/// Only points within `window` of the starting centre are fitted (the main lobe and its first rings, as a
/// measured profile would be fitted; pass `f64::INFINITY` for all).
///
/// A fit that does not converge, or converges to a non-finite or non-positive width, is an error naming why,
/// never a silent NaN.
pub fn fit_airy(xs: &[f64], ys: &[f64], window: f64) -> Result<AiryFit, Error> {
    let bad = |why: String| Error::invalid("Airy fit", why, "");
    if xs.len() != ys.len() || xs.len() < 4 || xs.iter().chain(ys).any(|v| !v.is_finite()) {
        return Err(bad(format!("at least 4 finite samples with matching abscissae, got {} and {}", xs.len(), ys.len())));
    }
    let (imax, &peak) = ys.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).ok_or_else(|| bad("samples".into()))?;
    let w0 = super::fwhm(xs, ys).ok_or_else(|| bad("a peak whose half maximum lies inside the samples".into()))?;
    let x0 = xs[imax];
    let (fx, fy): (Vec<f64>, Vec<f64>) = xs.iter().zip(ys).filter(|(x, _)| (*x - x0).abs() <= window).map(|(x, y)| (*x, *y)).unzip();
    if fx.len() < 4 {
        return Err(bad(format!("at least 4 samples within {window:e} of the peak, got {}", fx.len())));
    }
    let problem = Problem { xs: &fx, ys: &fy, p: Vector3::new(peak, x0, w0) };
    let (done, report) = LevenbergMarquardt::new().minimize(problem);
    let (a, c, w) = (done.p[0], done.p[1], done.p[2]);
    if !(report.termination.was_successful() && a.is_finite() && c.is_finite() && w.is_finite() && w > 0.0) {
        return Err(bad(format!("a converged fit, got {:?} with width {w:e}", report.termination)));
    }
    let rms = (2.0 * report.objective_function / fx.len() as f64).sqrt() / a.abs();
    Ok(AiryFit { amplitude: a, centre: c, fwhm: w, rms_residual: rms, points: fx.len(), evaluations: report.number_of_evaluations })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_half_maximum_constant_is_where_the_airy_pattern_is_one_half() {
        assert!((airy(AIRY_HALF_MAX_U) - 0.5).abs() < 1e-14);
        // First zero at the first root of J1, 3.8317.
        assert!(airy(3.831_705_970_207_512) < 1e-20);
        // Derivative against a central difference.
        for u in [0.3, 1.7, 5.2] {
            let h = 1e-6;
            let num = (jinc(u + h) - jinc(u - h)) / (2.0 * h);
            assert!((num - jinc_prime(u)).abs() < 1e-8, "{u}: {num} vs {}", jinc_prime(u));
        }
    }

    #[test]
    fn a_sampled_airy_pattern_is_fitted_back_to_its_parameters() {
        let truth = AiryFit { amplitude: 2.5, centre: 0.31, fwhm: 6.6, rms_residual: 0.0, points: 0, evaluations: 0 };
        let xs: Vec<f64> = (0..161).map(|i| -20.0 + i as f64 * 0.25).collect();
        // Deterministic pseudo-noise of 1 % of the peak.
        let ys: Vec<f64> = xs.iter().enumerate().map(|(i, &x)| truth.eval(x) + 0.025 * ((i as f64 * 12.9898).sin() * 0.5)).collect();
        let fit = fit_airy(&xs, &ys, f64::INFINITY).unwrap();
        assert!((fit.fwhm - 6.6).abs() < 0.02, "{fit:?}");
        assert!((fit.centre - 0.31).abs() < 0.02 && (fit.amplitude - 2.5).abs() < 0.02, "{fit:?}");
        assert!(fit.rms_residual < 0.01, "{fit:?}");
    }

    #[test]
    fn unfittable_data_is_an_error_not_a_nan() {
        let xs: Vec<f64> = (0..10).map(f64::from).collect();
        assert!(fit_airy(&xs, &[1.0; 10], f64::INFINITY).is_err(), "flat: no half maximum");
        let mut ys = vec![0.0; 10];
        ys[4] = f64::NAN;
        assert!(fit_airy(&xs, &ys, f64::INFINITY).is_err());
    }
}
