//! The Fresnel (paraxial) transfer function.

use super::{Plans, Propagator, Validity, start, transfer_propagate};
use crate::Error;
use num_complex::Complex64;
use optics_core::Field;

/// Fresnel transfer function `H = exp(i k z) exp(-i pi lambda z (fx^2 + fy^2))` (Goodman, *Introduction to
/// Fourier Optics*, 3rd ed., eq. 4-21; the "TF" propagator of Voelz & Roggemann, "Digital simulation of scalar
/// optical diffraction: revisiting chirp function sampling criteria and consequences", Appl. Opt. 48, 6132
/// (2009)). It keeps the first two terms of `kz = k sqrt(1 - (lambda f)^2)`; see [`Propagator::validity`].
#[derive(Clone, Copy, Debug)]
pub struct FresnelTransfer {
    /// Zero-padding factor per dimension (>= 1).
    pub pad: usize,
}

impl FresnelTransfer {
    /// With padding factor `pad` (values below 1 are taken as 1).
    pub fn new(pad: usize) -> Self {
        FresnelTransfer { pad: pad.max(1) }
    }
}

/// Largest relative L2 error the Fresnel approximation may make before a method using it is called invalid.
pub const MAX_FRESNEL_ERROR: f64 = 0.01;

/// The relative L2 error of the Fresnel transfer function against the exact one for this field at `z`:
/// `sqrt(sum |A|^2 |H_exact - H_fresnel|^2 / sum |A|^2)` over the field's angular spectrum A. By Parseval
/// this *is* the relative L2 difference between the Fresnel and the exact angular-spectrum results (before
/// windowing), so it is a measured, not a rule-of-thumb, criterion. The spectrum's FFT is planned by `plans`.
pub fn fresnel_error(field: &Field, z: f64, plans: &Plans) -> f64 {
    let g = field.grid;
    let (ny, nx) = g.shape();
    let mut a = optics_core::fft::ifftshift(&field.data);
    if plans.transform(&mut a, optics_core::fft::Direction::Forward).is_err() {
        return f64::INFINITY;
    }
    let (k, lambda) = (field.k(), field.wavelength);
    let (mut num, mut den) = (0.0, 0.0);
    for ((r, c), v) in a.indexed_iter() {
        let p = v.norm_sqr();
        if p == 0.0 {
            continue;
        }
        let (fx, fy) = (super::fft_freq(c, nx, g.dx), super::fft_freq(r, ny, g.dy));
        let exact = (Complex64::i() * super::asm::kz(k, fx, fy) * z).exp();
        let fres = Complex64::from_polar(1.0, k * z - std::f64::consts::PI * lambda * z * (fx * fx + fy * fy));
        num += p * (exact - fres).norm_sqr();
        den += p;
    }
    if den == 0.0 { 0.0 } else { (num / den).sqrt() }
}

/// The verdict shared by the Fresnel methods: the approximation's own error ([`fresnel_error`]) against
/// [`MAX_FRESNEL_ERROR`], and a chirp-sampling limit on z, which holds below it (`z_is_max`) or above it.
#[allow(clippy::too_many_arguments)] // the verdict's parts, each named at the call
fn fresnel_validity(name: &str, field: &Field, z: f64, z_limit: f64, limit: &str, z_is_max: bool, extra: &str, plans: &Plans) -> Validity {
    let err = fresnel_error(field, z, plans);
    let para = err <= MAX_FRESNEL_ERROR;
    let samp = if z_is_max { z <= z_limit } else { z >= z_limit };
    let cmp = match (z_is_max, samp) {
        (true, true) => "<=",
        (true, false) => "exceeds",
        (false, true) => ">=",
        (false, false) => "below",
    };
    Validity {
        valid: para && samp,
        reason: format!(
            "{name}: Fresnel-approximation error {err:.3e} ({} {MAX_FRESNEL_ERROR}); z = {z:.4e} m {cmp} the {limit} = {z_limit:.4e} m (Voelz & Roggemann 2009){extra}",
            if para { "<=" } else { ">" }
        ),
    }
}

impl Propagator for FresnelTransfer {
    fn name(&self) -> &'static str {
        "fresnel-transfer"
    }

    fn propagate(&self, field: &Field, z: f64, plans: &Plans) -> Result<Field, Error> {
        if let Some(same) = start(field, z)? {
            return Ok(same);
        }
        let (k, lambda) = (field.k(), field.wavelength);
        let carrier = Complex64::from_polar(1.0, k * z);
        transfer_propagate(field, self.pad, plans, |fx, fy| {
            carrier * Complex64::from_polar(1.0, -std::f64::consts::PI * lambda * z * (fx * fx + fy * fy))
        })
    }

    /// Two criteria, both must hold:
    /// - paraxial: [`fresnel_error`] (the Fresnel result's relative error against the exact transfer
    ///   function) is at most [`MAX_FRESNEL_ERROR`];
    /// - sampling (Voelz & Roggemann 2009, eq. 20): the transfer-function chirp is sampled without aliasing
    ///   when `z <= L dx / lambda` on the padded window L; beyond it the impulse-response form is the right one.
    fn validity(&self, field: &Field, z: f64, plans: &Plans) -> Validity {
        let g = field.grid;
        let l = (g.nx * self.pad) as f64 * g.dx;
        fresnel_validity(self.name(), field, z, l * g.dx / field.wavelength, "chirp-sampling limit L dx / lambda", true, "", plans)
    }
}

/// Fresnel propagation by convolution with the sampled impulse response
/// `h(x, y) = exp(i k z) / (i lambda z) exp(i pi (x^2 + y^2) / (lambda z))` (Goodman eq. 4-16; the "IR"
/// propagator of Voelz & Roggemann 2009). Its chirp is sampled without aliasing when `z >= L dx / lambda`:
/// the long-distance complement of [`FresnelTransfer`].
#[derive(Clone, Copy, Debug)]
pub struct FresnelImpulse {
    /// Zero-padding factor per dimension (>= 1).
    pub pad: usize,
}

impl FresnelImpulse {
    /// With padding factor `pad` (values below 1 are taken as 1).
    pub fn new(pad: usize) -> Self {
        FresnelImpulse { pad: pad.max(1) }
    }
}

impl Propagator for FresnelImpulse {
    fn name(&self) -> &'static str {
        "fresnel-impulse"
    }

    fn propagate(&self, field: &Field, z: f64, plans: &Plans) -> Result<Field, Error> {
        if let Some(same) = start(field, z)? {
            return Ok(same);
        }
        let (k, lambda) = (field.k(), field.wavelength);
        let g = super::padded(&field.grid, self.pad);
        // The transfer function is the DFT of the sampled impulse response (times dx dy), on the padded grid.
        let amp = Complex64::from_polar(1.0, k * z) / Complex64::new(0.0, lambda * z);
        let h = ndarray::Array2::from_shape_fn(g.shape(), |(r, c)| {
            let (x, y) = (g.x(c), g.y(r));
            amp * Complex64::from_polar(g.dx * g.dy, std::f64::consts::PI * (x * x + y * y) / (lambda * z))
        });
        let mut hs = optics_core::fft::ifftshift(&h);
        plans.transform(&mut hs, optics_core::fft::Direction::Forward)?;
        let (fx0, fy0) = (1.0 / (g.nx as f64 * g.dx), 1.0 / (g.ny as f64 * g.dy));
        // transfer_propagate hands us frequencies; map each back to its FFT-order index.
        let idx = |f: f64, d: f64, n: usize| ((f / d).round() as i64).rem_euclid(n as i64) as usize;
        transfer_propagate(field, self.pad, plans, |fx, fy| hs[[idx(fy, fy0, g.ny), idx(fx, fx0, g.nx)]])
    }

    /// Valid when the impulse-response chirp is sampled (`z >= L dx / lambda`, Voelz & Roggemann 2009) and
    /// the Fresnel approximation holds (the same [`fresnel_error`] criterion as [`FresnelTransfer`]).
    fn validity(&self, field: &Field, z: f64, plans: &Plans) -> Validity {
        let g = field.grid;
        let z_ir = (g.nx * self.pad) as f64 * g.dx * g.dx / field.wavelength;
        fresnel_validity(self.name(), field, z, z_ir, "chirp-sampling limit L dx / lambda", false, "", plans)
    }
}

/// Single-FFT Fresnel transform: `U2(x2) = exp(i k z) / (i lambda z) exp(i pi x2^2 / (lambda z))
/// FT[U1 exp(i pi x1^2 / (lambda z))](x2 / (lambda z))` (Goodman eq. 4-17; Voelz & Roggemann 2009). One FFT,
/// but the output pitch is fixed by the physics, `lambda z / (N dx)`: the returned field is on that grid.
/// Valid (unaliased input chirp) when `z >= N dx^2 / lambda`, i.e. for long distances.
#[derive(Clone, Copy, Debug, Default)]
pub struct FresnelSingleFft;

impl FresnelSingleFft {
    /// The output grid for `field` at distance `z`.
    pub fn output_grid(field: &Field, z: f64) -> optics_core::Grid {
        let g = field.grid;
        let l = field.wavelength * z;
        optics_core::Grid { nx: g.nx, ny: g.ny, dx: l / (g.nx as f64 * g.dx), dy: l / (g.ny as f64 * g.dy) }
    }
}

impl Propagator for FresnelSingleFft {
    fn name(&self) -> &'static str {
        "fresnel-single-fft"
    }

    fn propagate(&self, field: &Field, z: f64, plans: &Plans) -> Result<Field, Error> {
        if let Some(same) = start(field, z)? {
            return Ok(same);
        }
        let (k, lambda) = (field.k(), field.wavelength);
        let g = field.grid;
        let pi_lz = std::f64::consts::PI / (lambda * z);
        let chirped = ndarray::Array2::from_shape_fn(g.shape(), |(r, c)| {
            let (x, y) = (g.x(c), g.y(r));
            field.data[[r, c]] * Complex64::from_polar(1.0, pi_lz * (x * x + y * y))
        });
        let mut a = optics_core::fft::ifftshift(&chirped);
        plans.transform(&mut a, optics_core::fft::Direction::Forward)?;
        let a = optics_core::fft::fftshift(&a);
        let og = Self::output_grid(field, z);
        let amp = Complex64::from_polar(g.dx * g.dy, k * z) / Complex64::new(0.0, lambda * z);
        let out = ndarray::Array2::from_shape_fn(g.shape(), |(r, c)| {
            let (x, y) = (og.x(c), og.y(r));
            amp * Complex64::from_polar(1.0, pi_lz * (x * x + y * y)) * a[[r, c]]
        });
        Ok(Field::new(out, og, lambda)?)
    }

    fn validity(&self, field: &Field, z: f64, plans: &Plans) -> Validity {
        let g = field.grid;
        let z_min = g.nx as f64 * g.dx * g.dx / field.wavelength;
        let pitch = format!("; output pitch {:.4e} m", field.wavelength * z / (g.nx as f64 * g.dx));
        fresnel_validity(self.name(), field, z, z_min, "input-chirp sampling limit N dx^2 / lambda", false, &pitch, plans)
    }
}
