//! The shifted angular spectrum: a tilted field propagated to a window that follows it, and its adjoint.

use super::asm::kz;
use super::{Plans, check_finite, check_z, padded, transfer_propagate};
use crate::Error;
use num_complex::Complex64;
use optics_core::Field;

/// The angular spectrum of a field that carries a tilt, evaluated on an output window offset from the input's,
/// with the band limit of that window: Matsushima, "Shifted angular spectrum method for off-axis numerical
/// propagation", Opt. Express 18, 18453 (2010).
///
/// The field given is the envelope `v` of `v exp(i k (sx x + sy y))`: the carrier of direction sines
/// `(sx, sy)` is removed, so a plane wave tilted far beyond the grid's Nyquist limit is sampled as a constant.
/// The output is the envelope of the propagated field (the same carrier removed) on the input's grid, centred
/// at `offset` from the input's centre. In the envelope's frequency `f` the transfer function is
/// `H(f) = exp(i kz(f + s / lambda) z + 2 pi i f . offset)`: the plane wave's propagation and the window's shift.
///
/// The band limit: each plane wave travels in a straight line, landing at
/// `z lambda (f + s / lambda) / cos` from where it left, and its transfer phase aliases on the padded grid when
/// that landing point lies outside the padded window around the offset. Those plane waves are set to zero
/// (with `offset = s = 0` this is Matsushima & Shimobaba's band limit, 2009 eq. 13, in its 2-D form), as are
/// evanescent ones. The method is linear, and [`ShiftedAngularSpectrum::adjoint`] applies its adjoint exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShiftedAngularSpectrum {
    /// Zero-padding factor per dimension (>= 1; 2 keeps the circular convolution linear).
    pub pad: usize,
    /// Direction sines `(sx, sy)` of the carrier removed from the input and the output.
    pub carrier: (f64, f64),
    /// Centre of the output window relative to the input's centre, metres.
    pub offset: (f64, f64),
}

impl ShiftedAngularSpectrum {
    /// With padding `pad` (values below 1 are taken as 1), carrier direction sines and output offset.
    pub fn new(pad: usize, carrier: (f64, f64), offset: (f64, f64)) -> Self {
        ShiftedAngularSpectrum { pad: pad.max(1), carrier, offset }
    }

    /// The name of the method in reports.
    pub fn name(&self) -> &'static str {
        "shifted-asm"
    }

    fn check(&self, field: &Field, z: f64) -> Result<(), Error> {
        check_z(z)?;
        check_finite(field)?;
        let (sx, sy) = self.carrier;
        if !(sx.is_finite() && sy.is_finite() && sx * sx + sy * sy < 1.0) {
            return Err(Error::invalid("carrier", "direction sines with sx^2 + sy^2 < 1", format!("({sx}, {sy})")));
        }
        if !(self.offset.0.is_finite() && self.offset.1.is_finite()) {
            return Err(Error::invalid("offset", "a finite window offset, metres", format!("{:?}", self.offset)));
        }
        Ok(())
    }

    /// The transfer function at envelope frequency `(fx, fy)` (conjugated for the adjoint).
    fn transfer(&self, field: &Field, z: f64, conjugate: bool) -> impl Fn(f64, f64) -> Complex64 + Sync {
        let lambda = field.wavelength;
        let k = field.k();
        let g = padded(&field.grid, self.pad);
        let (hx, hy) = (g.nx as f64 * g.dx / 2.0, g.ny as f64 * g.dy / 2.0);
        let (sx, sy) = self.carrier;
        let (ox, oy) = self.offset;
        let two_pi = 2.0 * std::f64::consts::PI;
        move |fx: f64, fy: f64| {
            let (ux, uy) = (fx + sx / lambda, fy + sy / lambda);
            let c2 = 1.0 - lambda * lambda * (ux * ux + uy * uy);
            if c2 <= 0.0 {
                return Complex64::new(0.0, 0.0);
            }
            let c = c2.sqrt();
            // Where this plane wave lands relative to the output window's centre.
            let (lx, ly) = (z * lambda * ux / c - ox, z * lambda * uy / c - oy);
            if lx.abs() > hx || ly.abs() > hy {
                return Complex64::new(0.0, 0.0);
            }
            let phase = kz(k, ux, uy).re * z + two_pi * (fx * ox + fy * oy);
            let h = Complex64::from_polar(1.0, phase);
            if conjugate { h.conj() } else { h }
        }
    }

    /// The envelope at distance `z` on the window centred at `offset` (z = 0 and a zero offset give the input
    /// back, less the plane waves that the carrier tilts beyond 1 / lambda, which are dropped).
    pub fn propagate(&self, field: &Field, z: f64, plans: &Plans) -> Result<Field, Error> {
        self.check(field, z)?;
        transfer_propagate(field, self.pad, plans, self.transfer(field, z, false))
    }

    /// The adjoint of [`ShiftedAngularSpectrum::propagate`] at `z`: `<A u, v> = <u, A^H v>` for every pair of
    /// fields on the grid, with `<a, b> = sum conj(a) b`. The padded transform pair is unitary up to the factor
    /// its inverse divides by, and zero-padding is the adjoint of cropping at the same offset, so the adjoint
    /// is the same chain with the conjugate transfer function: one backward propagation.
    pub fn adjoint(&self, field: &Field, z: f64, plans: &Plans) -> Result<Field, Error> {
        self.check(field, z)?;
        transfer_propagate(field, self.pad, plans, self.transfer(field, z, true))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::propagation::{BandLimitedAngularSpectrum, Propagator, RayleighSommerfeld, relative_l2};
    use optics_core::Grid;
    use optics_core::fft::Parallelism;

    fn plans() -> Plans {
        Plans::new(Parallelism::Rayon)
    }

    /// A small lens: a focusing phase of f = 60 um at 0.5 um on a Gaussian beam of waist 5 um (no hard edge, so
    /// that nothing lies near either band limit), sampled at 0.25 um, tilted by direction sine `tilt` along x.
    fn lens(n: usize, tilt: f64) -> Field {
        let (lambda, f, w) = (0.5e-6, 60e-6, 5e-6);
        let k = 2.0 * std::f64::consts::PI / lambda;
        Field::from_fn(Grid::square(n, 0.25e-6).unwrap(), lambda, |x, y| {
            let r2 = x * x + y * y;
            Complex64::from_polar((-r2 / (w * w)).exp(), -k * ((r2 + f * f).sqrt() - f) + k * tilt * x)
        })
        .unwrap()
    }

    #[test]
    fn unshifted_it_is_the_band_limited_angular_spectrum() {
        let u = lens(128, 0.0);
        let z = 60e-6;
        let a = ShiftedAngularSpectrum::new(2, (0.0, 0.0), (0.0, 0.0)).propagate(&u, z, &plans()).unwrap();
        let b = BandLimitedAngularSpectrum::new(2).propagate(&u, z, &plans()).unwrap();
        let err = relative_l2(a.data.as_slice().unwrap(), b.data.as_slice().unwrap());
        // The two band limits differ only where fy != 0 shortens the 2-D limit, beyond the beam's band.
        assert!(err < 1e-6, "relative L2 {err:e}");
    }

    /// A tilted lens focuses off axis; the shifted window around that focus against the direct
    /// Rayleigh-Sommerfeld sum of the whole tilted field (carrier included).
    #[test]
    fn a_tilted_lens_matches_the_rayleigh_sommerfeld_sum_on_the_shifted_window() {
        let (n, z, s) = (128, 60e-6, 0.2_f64);
        let x0 = z * s / (1.0 - s * s).sqrt();
        let envelope = lens(n, 0.0);
        let full = lens(n, s);
        let out = ShiftedAngularSpectrum::new(2, (s, 0.0), (x0, 0.0)).propagate(&envelope, z, &plans()).unwrap();
        let k = full.k();
        let xs: Vec<f64> = (n / 2 - 24..n / 2 + 24).map(|c| out.grid.x(c)).collect();
        let points: Vec<(f64, f64)> = xs.iter().map(|&x| (x + x0, 0.0)).collect();
        let want = RayleighSommerfeld.at_points(&full, z, &points, Parallelism::Rayon).unwrap();
        let got: Vec<Complex64> = (n / 2 - 24..n / 2 + 24)
            .zip(&points)
            .map(|(c, &(x, _))| out.data[[n / 2, c]] * Complex64::from_polar(1.0, k * s * x))
            .collect();
        let err = relative_l2(&got, &want);
        assert!(err < 1e-4, "relative L2 against Rayleigh-Sommerfeld {err:e}");
        // The focus is where the chief ray lands.
        let peak = (0..n).max_by(|&a, &b| out.data[[n / 2, a]].norm().total_cmp(&out.data[[n / 2, b]].norm())).unwrap();
        assert!((out.grid.x(peak)).abs() <= 2.0 * out.grid.dx, "peak at {:e} m from the window centre", out.grid.x(peak));
    }

    #[test]
    fn the_adjoint_is_exact() {
        let n = 64;
        let g = Grid::square(n, 0.3e-6).unwrap();
        let mut seed = 7_u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut u = Field::from_fn(g, 0.5e-6, |_, _| Complex64::new(0.0, 0.0)).unwrap();
        let mut v = u.clone();
        u.data.mapv_inplace(|_| Complex64::new(rnd(), rnd()));
        v.data.mapv_inplace(|_| Complex64::new(rnd(), rnd()));
        let p = ShiftedAngularSpectrum::new(2, (0.15, -0.05), (3e-6, -1e-6));
        let (au, ahv) = (p.propagate(&u, 20e-6, &plans()).unwrap(), p.adjoint(&v, 20e-6, &plans()).unwrap());
        let dot = |a: &Field, b: &Field| a.data.iter().zip(b.data.iter()).map(|(x, y)| x.conj() * y).sum::<Complex64>();
        let (lhs, rhs) = (dot(&au, &v), dot(&u, &ahv));
        let scale = u.data.iter().map(|x| x.norm_sqr()).sum::<f64>().sqrt() * v.data.iter().map(|x| x.norm_sqr()).sum::<f64>().sqrt();
        assert!((lhs - rhs).norm() < 1e-12 * scale, "<Au, v> = {lhs}, <u, A^H v> = {rhs}");
    }

    #[test]
    fn bad_carriers_are_refused() {
        let u = lens(32, 0.0);
        let e = ShiftedAngularSpectrum::new(2, (1.0, 0.0), (0.0, 0.0)).propagate(&u, 1e-6, &plans()).unwrap_err();
        assert_eq!(e.to_string(), "carrier: expected direction sines with sx^2 + sy^2 < 1, got (1, 0)");
    }
}
