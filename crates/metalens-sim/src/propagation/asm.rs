//! The angular-spectrum method, exact and band-limited.

use super::{Plans, Propagator, Validity, padded, start, transfer_propagate};
use crate::Error;
use num_complex::Complex64;
use optics_core::Field;

/// The exact angular spectrum: each plane wave `exp(2 pi i (fx x + fy y))` of the (zero-padded) field is
/// multiplied by `exp(i kz z)`, `kz = sqrt(k^2 - (2 pi fx)^2 - (2 pi fy)^2)`; for evanescent waves kz is
/// imaginary and the factor `exp(-|kz| z)` decays (Goodman, *Introduction to Fourier Optics*, 3rd ed.,
/// sec. 3.10). Exact for the sampled field's band-limited interpolant, but the transfer function's phase is
/// sampled on the padded frequency grid, which aliases at long z (see [`Propagator::validity`]).
#[derive(Clone, Copy, Debug)]
pub struct AngularSpectrum {
    /// Zero-padding factor per dimension (>= 1; 2 avoids wrap-around within the window).
    pub pad: usize,
}

impl AngularSpectrum {
    /// With padding factor `pad` (values below 1 are taken as 1).
    pub fn new(pad: usize) -> Self {
        AngularSpectrum { pad: pad.max(1) }
    }
}

pub(crate) fn kz(k: f64, fx: f64, fy: f64) -> Complex64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let q = k * k - (two_pi * fx).powi(2) - (two_pi * fy).powi(2);
    if q >= 0.0 { Complex64::new(q.sqrt(), 0.0) } else { Complex64::new(0.0, (-q).sqrt()) }
}

/// The largest |f| whose transfer-function phase `kz z` is sampled without aliasing on a frequency grid of
/// spacing `du`: Matsushima & Shimobaba, "Band-limited angular spectrum method for numerical simulation of
/// free-space propagation in far and near fields", Opt. Express 17, 19662 (2009), eq. (13):
/// `u_limit = 1 / (lambda sqrt((2 du z)^2 + 1))`.
pub fn band_limit(lambda: f64, du: f64, z: f64) -> f64 {
    1.0 / (lambda * ((2.0 * du * z).powi(2) + 1.0).sqrt())
}

/// The highest spatial frequency (cycles per metre) that carries more than `1e-10` of the field's peak
/// spectral power: the field's effective bandwidth, by its DFT (planned by `plans`).
pub fn bandwidth(field: &Field, plans: &Plans) -> f64 {
    let g = field.grid;
    let mut spec = optics_core::fft::ifftshift(&field.data);
    let (ny, nx) = g.shape();
    if plans.transform(&mut spec, optics_core::fft::Direction::Forward).is_err() {
        return 1.0 / (2.0 * g.dx.min(g.dy));
    }
    let peak = spec.iter().map(|c| c.norm_sqr()).fold(0.0, f64::max);
    let mut b: f64 = 0.0;
    for ((r, c), v) in spec.indexed_iter() {
        if v.norm_sqr() > 1e-10 * peak {
            let (fx, fy) = (super::fft_freq(c, nx, g.dx), super::fft_freq(r, ny, g.dy));
            b = b.max(fx.abs().max(fy.abs()));
        }
    }
    b
}

fn asm_validity(name: &str, field: &Field, z: f64, pad: usize, band_limited: bool, plans: &Plans) -> Validity {
    let g = padded(&field.grid, pad);
    let du = 1.0 / (g.nx as f64 * g.dx).max(g.ny as f64 * g.dy);
    let limit = band_limit(field.wavelength, du, z);
    let b = bandwidth(field, plans).min(1.0 / field.wavelength);
    let valid = b <= limit;
    // Both forms have the same limit; they differ in what happens beyond it: the band-limited form
    // discards that content, the exact form aliases it.
    let (what, consequence) = if band_limited {
        ("the band limit", ": content beyond it is discarded; pad more or use a zoomed/Fresnel method")
    } else {
        ("the alias-free limit", ": the transfer function aliases")
    };
    let of_tf = if band_limited { "" } else { " of the sampled transfer function" };
    Validity {
        valid,
        reason: format!(
            "{name}: field bandwidth {b:.4e} /m {} {what} {limit:.4e} /m{of_tf} at z = {z:.4e} m (Matsushima & Shimobaba 2009, eq. 13){}",
            if valid { "within" } else { "exceeds" },
            if valid { "" } else { consequence }
        ),
    }
}

impl Propagator for AngularSpectrum {
    fn name(&self) -> &'static str {
        "angular-spectrum"
    }

    fn propagate(&self, field: &Field, z: f64, plans: &Plans) -> Result<Field, Error> {
        if let Some(same) = start(field, z)? {
            return Ok(same);
        }
        let k = field.k();
        transfer_propagate(field, self.pad, plans, |fx, fy| (Complex64::i() * kz(k, fx, fy) * z).exp())
    }

    fn validity(&self, field: &Field, z: f64, plans: &Plans) -> Validity {
        asm_validity(self.name(), field, z, self.pad, false, plans)
    }
}

/// The band-limited angular spectrum of Matsushima & Shimobaba (2009): the exact transfer function, set to
/// zero beyond the band limit [`band_limit`] of the padded frequency grid, where its sampled phase would
/// alias. Accurate in the near and the far field as long as the field's own bandwidth lies within the limit.
#[derive(Clone, Copy, Debug)]
pub struct BandLimitedAngularSpectrum {
    /// Zero-padding factor per dimension (>= 1; the paper uses 2).
    pub pad: usize,
}

impl BandLimitedAngularSpectrum {
    /// With padding factor `pad` (values below 1 are taken as 1).
    pub fn new(pad: usize) -> Self {
        BandLimitedAngularSpectrum { pad: pad.max(1) }
    }
}

impl Propagator for BandLimitedAngularSpectrum {
    fn name(&self) -> &'static str {
        "band-limited-asm"
    }

    fn propagate(&self, field: &Field, z: f64, plans: &Plans) -> Result<Field, Error> {
        if let Some(same) = start(field, z)? {
            return Ok(same);
        }
        let k = field.k();
        let g = padded(&field.grid, self.pad);
        let (ux, uy) =
            (band_limit(field.wavelength, 1.0 / (g.nx as f64 * g.dx), z), band_limit(field.wavelength, 1.0 / (g.ny as f64 * g.dy), z));
        transfer_propagate(field, self.pad, plans, |fx, fy| {
            if fx.abs() <= ux && fy.abs() <= uy { (Complex64::i() * kz(k, fx, fy) * z).exp() } else { Complex64::new(0.0, 0.0) }
        })
    }

    fn validity(&self, field: &Field, z: f64, plans: &Plans) -> Validity {
        asm_validity(self.name(), field, z, self.pad, true, plans)
    }
}
