//! Polarisation-multiplexed lens arrays: every lens focuses each of two orthogonal linear polarisations at its
//! own focal length (a birefringent metasurface of rectangular pillars, whose Jones matrix is diagonal in the
//! pillars' axes: `diag(t_x, t_y)`).
//!
//! Unpolarised display light is an equal incoherent mixture of the two polarisations, and a diagonal Jones
//! matrix keeps them apart, so the retinal image is the sum of each polarisation's image with half the power
//! each. Each polarisation is a [`Part`]: the system with its own focal length, its own kernel model (the
//! ideal lens, or the pillar-realised one's focal-plane PSF, whose `power` carries that polarisation's
//! efficiency), and its share of the light.
//!
//! [`mixture`] adds the parts' unnormalised irradiances (`data * white_peak`) weighted by their shares, and
//! normalises the sum by the mixture's own white peak, `sum_k w_k white_k`, so an in-focus white layer still
//! peaks near 1. With one part it returns that part's image unchanged; with two equal parts it reproduces the
//! single image bit for bit (halves and sums of equal doubles are exact).
//!
//! ```
//! use ii_render::system::System;
//! use ii_view::eye::{Eye, Retina};
//! use ii_view::image::{ViewOptions, retinal_image};
//! use ii_view::multiplex::{Multiplexed, Part};
//! let sys = System::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/systems/paper-real.toml").as_ref()).unwrap();
//! let mut opts = ViewOptions::default_for(&sys).unwrap();
//! opts.retina = Retina::spanning(64, 0.12).unwrap();
//! let eia = vec![200u8; sys.resolution[0] * sys.resolution[1] * 3];
//! let eye = Eye::of_system(&sys, -36.25e-3);
//! // A bifocal array whose two focal lengths are equal is the single array.
//! let part = Part { system: sys.clone(), options: opts.clone(), weight: 0.5 };
//! let both = Multiplexed::new(&[part.clone(), part], &eye).unwrap().image(&eia).unwrap();
//! assert_eq!(both.data, retinal_image(&sys, &eye, &eia, &opts).unwrap().data);
//! ```

use crate::eye::Eye;
use crate::image::{Diagnostics, RetinalImage, ViewOptions, Viewer};
use crate::{Error, Result};
use ii_render::system::System;
use ndarray::Axis;

/// One polarisation of a multiplexed array.
#[derive(Clone, Debug, PartialEq)]
pub struct Part {
    /// The system as this polarisation sees it (its focal length; everything else shared).
    pub system: System,
    /// Its kernel model and sampling (every part samples the same retina at the same wavelengths).
    pub options: ViewOptions,
    /// Its share of the display's light (0.5 each for unpolarised light and two polarisations).
    pub weight: f64,
}

/// Something that makes retinal images of elemental image arrays for one eye: a [`Viewer`] (one lens
/// array) or a [`Multiplexed`] one.
pub trait Imager {
    /// The retinal image of `eia` (RGB bytes, row 0 at the top).
    fn image(&mut self, eia: &[u8]) -> Result<RetinalImage>;
    /// The eye it images for.
    fn eye(&self) -> &Eye;
}

impl Imager for Viewer {
    fn image(&mut self, eia: &[u8]) -> Result<RetinalImage> {
        Viewer::image(self, eia)
    }
    fn eye(&self) -> &Eye {
        Viewer::eye(self)
    }
}

/// Check that `parts` describe one display seen through one multiplexed array: at least one part, finite
/// positive weights, the same panel, lens grid, gap, eye and retina; only the lenses' focusing may differ.
pub fn check_parts(parts: &[Part]) -> Result<()> {
    let Some(first) = parts.first() else {
        return Err(Error::invalid("multiplexed array", "at least one part", ""));
    };
    for (k, p) in parts.iter().enumerate() {
        if !(p.weight.is_finite() && p.weight > 0.0) {
            return Err(Error::invalid(format!("part {k} weight"), "a finite share > 0", format!("{}", p.weight)));
        }
        let (a, b) = (&first.system, &p.system);
        let same = a.pixel_pitch == b.pixel_pitch
            && a.resolution == b.resolution
            && a.lens_pitch == b.lens_pitch
            && a.lens_count == b.lens_count
            && a.aperture == b.aperture
            && a.aperture_width == b.aperture_width
            && a.gap == b.gap
            && a.eye_relief == b.eye_relief
            && a.pupil_diameter == b.pupil_diameter;
        if !same {
            return Err(Error::invalid(
                format!("part {k} system"),
                "the same panel, lens grid, aperture, gap and eye as part 0 (only the focusing may differ)",
                "",
            ));
        }
        if p.options.retina != first.options.retina || p.options.wavelengths != first.options.wavelengths {
            return Err(Error::invalid(format!("part {k} options"), "the same retina and wavelengths as part 0", ""));
        }
    }
    Ok(())
}

/// The retinal image of a mixture: `sum_k w_k white_k data_k / sum_k w_k white_k` per channel (see the module
/// docs), with each channel's diagnostics weighted the same way (fractions averaged, extremes the largest,
/// energies summed, warnings all kept once). One image keeps its data and diagnostics; its white peaks are
/// scaled by its share, as in any mixture (so its [`crate::resolution::irradiance`] is its share of the light).
pub fn mixture(images: &[(RetinalImage, f64)]) -> Result<RetinalImage> {
    let Some((first, w0)) = images.first() else {
        return Err(Error::invalid("mixture", "at least one image", ""));
    };
    if let Some((k, (_, w))) = images.iter().enumerate().find(|(_, (_, w))| !(w.is_finite() && *w > 0.0)) {
        return Err(Error::invalid(format!("mixture share {k}"), "a finite share > 0", format!("{w}")));
    }
    if images.len() == 1 {
        let mut one = first.clone();
        for w in &mut one.white_peak {
            *w *= w0;
        }
        return Ok(one);
    }
    if images.iter().any(|(i, _)| i.data.dim() != first.data.dim() || i.retina != first.retina) {
        return Err(Error::invalid("mixture", "images on the same retina", ""));
    }
    let mut out = RetinalImage {
        data: ndarray::Array3::zeros(first.data.dim()),
        retina: first.retina,
        white_peak: [0.0; 3],
        diagnostics: Default::default(),
        models: Vec::new(),
    };
    for ch in 0..3 {
        let total: f64 = images.iter().map(|(i, w)| w * i.white_peak[ch]).sum();
        if total <= 0.0 {
            continue;
        }
        out.white_peak[ch] = total;
        let mut d = Diagnostics::default();
        let mut plane = out.data.index_axis_mut(Axis(0), ch);
        for (img, w) in images {
            let a = w * img.white_peak[ch] / total;
            if a == 0.0 {
                continue;
            }
            plane.zip_mut_with(&img.data.index_axis(Axis(0), ch), |o, &v| *o += a * v);
            let g = &img.diagnostics[ch];
            d.clipped_energy_fraction += a * g.clipped_energy_fraction;
            d.clipped_centroid_error_rad = d.clipped_centroid_error_rad.max(g.clipped_centroid_error_rad);
            d.off_axis_energy_fraction += a * g.off_axis_energy_fraction;
            d.max_field_angle_rad = d.max_field_angle_rad.max(g.max_field_angle_rad);
            d.beam_blur_rad = d.beam_blur_rad.max(g.beam_blur_rad);
            d.psf_window_fraction = d.psf_window_fraction.max(g.psf_window_fraction);
            d.lenses = d.lenses.max(g.lenses);
            d.energy += w * g.energy;
            d.crosstalk_energy_fraction += a * g.crosstalk_energy_fraction;
            for warning in &g.warnings {
                if !d.warnings.contains(warning) {
                    d.warnings.push(warning.clone());
                }
            }
        }
        out.diagnostics[ch] = d;
    }
    for (k, (img, w)) in images.iter().enumerate() {
        out.models.extend(img.models.iter().map(|m| format!("part {k} (share {w}): {m}")));
    }
    Ok(out)
}

/// A multiplexed array prepared for one eye: one [`Viewer`] per part.
pub struct Multiplexed {
    parts: Vec<(Viewer, f64)>,
    eye: Eye,
}

impl Multiplexed {
    /// Check the parts ([`check_parts`]) and the eye, and prepare a viewer per part.
    pub fn new(parts: &[Part], eye: &Eye) -> Result<Self> {
        check_parts(parts)?;
        let parts = parts.iter().map(|p| Ok((Viewer::new(&p.system, eye, &p.options)?, p.weight))).collect::<Result<_>>()?;
        Ok(Multiplexed { parts, eye: *eye })
    }
}

impl Imager for Multiplexed {
    /// Each part's image of `eia`, mixed by [`mixture`].
    fn image(&mut self, eia: &[u8]) -> Result<RetinalImage> {
        let images = self.parts.iter_mut().map(|(v, w)| Ok((v.image(eia)?, *w))).collect::<Result<Vec<_>>>()?;
        mixture(&images)
    }
    fn eye(&self) -> &Eye {
        &self.eye
    }
}

impl Multiplexed {
    /// The retinal image of `eia` (see [`Imager::image`]).
    pub fn image(&mut self, eia: &[u8]) -> Result<RetinalImage> {
        Imager::image(self, eia)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eye::Retina;
    use crate::image::retinal_image;

    fn paper() -> (System, ViewOptions) {
        let sys = System::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/systems/paper-real.toml").as_ref()).unwrap();
        let mut opts = ViewOptions::default_for(&sys).unwrap();
        opts.retina = Retina::spanning(96, 0.1).unwrap();
        (sys, opts)
    }

    /// A striped panel, so that the two focal lengths image it differently.
    fn stripes(sys: &System) -> Vec<u8> {
        (0..sys.resolution[0] * sys.resolution[1])
            .flat_map(|k| if ((k % sys.resolution[0]) / 7).is_multiple_of(2) { [250, 200, 90] } else { [0, 0, 0] })
            .collect()
    }

    #[test]
    fn equal_parts_are_the_single_array_bit_for_bit() {
        let (sys, opts) = paper();
        let eia = stripes(&sys);
        let eye = Eye::of_system(&sys, -40e-3);
        let single = retinal_image(&sys, &eye, &eia, &opts).unwrap();
        let part = Part { system: sys.clone(), options: opts.clone(), weight: 0.5 };
        let both = Multiplexed::new(&[part.clone(), part], &eye).unwrap().image(&eia).unwrap();
        assert!(single.data.iter().zip(&both.data).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert_eq!(single.white_peak, both.white_peak);
        assert!(single.data.iter().any(|&v| v > 0.1));
    }

    /// The mixture is the weighted sum of the parts' unnormalised irradiances, checked sample by sample against
    /// the two images made apart, and it lies between them.
    #[test]
    fn the_mixture_is_the_weighted_sum_of_the_irradiances() {
        let (sys, opts) = paper();
        let eia = stripes(&sys);
        let eye = Eye::of_system(&sys, -36.25e-3);
        let other = System { focal_length: 6.2e-3, ..sys.clone() };
        let a = retinal_image(&sys, &eye, &eia, &opts).unwrap();
        let b = retinal_image(&other, &eye, &eia, &opts).unwrap();
        let parts = [Part { system: sys, options: opts.clone(), weight: 0.3 }, Part { system: other, options: opts, weight: 0.7 }];
        let m = Multiplexed::new(&parts, &eye).unwrap().image(&eia).unwrap();
        let mut differs = 0;
        for ch in 0..3 {
            let total = 0.3 * a.white_peak[ch] + 0.7 * b.white_peak[ch];
            assert!((m.white_peak[ch] - total).abs() <= 1e-15 * total);
            for ((&u, &v), &x) in
                a.data.index_axis(Axis(0), ch).iter().zip(b.data.index_axis(Axis(0), ch)).zip(m.data.index_axis(Axis(0), ch))
            {
                let want = (0.3 * a.white_peak[ch] * u + 0.7 * b.white_peak[ch] * v) / total;
                assert!((x - want).abs() <= 1e-12 * (1.0 + want.abs()), "{x} {want}");
                assert!(x >= u.min(v) * 0.999 - 1e-12 && x <= u.max(v) * 1.001 + 1e-12);
                differs += usize::from((u - v).abs() > 1e-3);
            }
        }
        assert!(differs > 100, "the two focal lengths should image the stripes differently ({differs} samples)");
    }

    #[test]
    fn mismatched_parts_are_refused() {
        let (sys, opts) = paper();
        let eye = Eye::of_system(&sys, -36.25e-3);
        let ok = Part { system: sys.clone(), options: opts.clone(), weight: 0.5 };
        let gap = Part { system: System { gap: 4e-3, ..sys.clone() }, ..ok.clone() };
        let e = Multiplexed::new(&[ok.clone(), gap], &eye).err().unwrap().to_string();
        assert!(e.starts_with("part 1 system: expected the same panel"), "{e}");
        let e = Multiplexed::new(&[Part { weight: 0.0, ..ok.clone() }], &eye).err().unwrap().to_string();
        assert_eq!(e, "part 0 weight: expected a finite share > 0, got 0");
        assert!(Multiplexed::new(&[], &eye).is_err() && mixture(&[]).is_err());
        let img = retinal_image(&sys, &eye, &stripes(&sys), &opts).unwrap();
        let e = mixture(&[(img.clone(), f64::NAN)]).err().unwrap().to_string();
        assert_eq!(e, "mixture share 0: expected a finite share > 0, got NaN");
        // One image at half the light: the same picture, half the irradiance.
        let half = mixture(&[(img.clone(), 0.5)]).unwrap();
        assert_eq!(half.data, img.data);
        assert_eq!(half.white_peak.map(|w| w * 2.0), img.white_peak);
    }
}
