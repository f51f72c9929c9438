//! The Fresnel (paraxial) transfer function.

use super::asm::bandwidth;
use super::{Propagator, Validity, check_z, transfer_propagate};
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

/// Largest phase error the paraxial approximation may make at the field's band edge, radians.
pub const MAX_PARAXIAL_PHASE_ERROR: f64 = 0.1;

impl Propagator for FresnelTransfer {
    fn name(&self) -> &'static str {
        "fresnel-transfer"
    }

    fn propagate(&self, field: &Field, z: f64) -> Result<Field, Error> {
        check_z(z)?;
        let (k, lambda) = (field.k(), field.wavelength);
        let carrier = Complex64::from_polar(1.0, k * z);
        transfer_propagate(field, self.pad, |fx, fy| {
            carrier * Complex64::from_polar(1.0, -std::f64::consts::PI * lambda * z * (fx * fx + fy * fy))
        })
    }

    /// Two criteria, both must hold:
    /// - paraxial: the dropped fourth-order term of kz, `k z (lambda B)^4 / 8`, at the field's bandwidth B,
    ///   is at most [`MAX_PARAXIAL_PHASE_ERROR`];
    /// - sampling (Voelz & Roggemann 2009, eq. 20): the transfer-function chirp is sampled without aliasing
    ///   when `z <= L dx / lambda` on the padded window L; beyond it the impulse-response form is the right one.
    fn validity(&self, field: &Field, z: f64) -> Validity {
        let lambda = field.wavelength;
        let b = bandwidth(field).min(1.0 / lambda);
        let err = field.k() * z * (lambda * b).powi(4) / 8.0;
        let g = field.grid;
        let l = (g.nx * self.pad) as f64 * g.dx;
        let z_tf = l * g.dx / lambda;
        let (para, samp) = (err <= MAX_PARAXIAL_PHASE_ERROR, z <= z_tf);
        Validity {
            valid: para && samp,
            reason: format!(
                "fresnel-transfer: paraxial phase error {err:.3e} rad at bandwidth {b:.4e} /m ({} {MAX_PARAXIAL_PHASE_ERROR} rad); z = {z:.4e} m {} the chirp-sampling limit L dx / lambda = {z_tf:.4e} m (Voelz & Roggemann 2009)",
                if para { "<=" } else { ">" },
                if samp { "<=" } else { "exceeds" }
            ),
        }
    }
}
