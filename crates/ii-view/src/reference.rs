//! The references the fast method is checked against.
//!
//! **Ray-sampled eye** ([`ray_sampled`]): for every retinal sample, rays are traced backwards from a fixed
//! quasi-uniform set of points over the pupil disc (a Vogel sunflower), each to its own point of the sample
//! (an R2 sequence, so the sample integrates its footprint): the ray through pupil point `u`
//! that lands on retinal tangent `q` has viewing tangent `q - (u - E) A`; it meets the array at `x_L`, is
//! refracted by the metalens with the exact first-order grating equation of the hyperbolic phase,
//! `sigma_in = sigma_out + (lambda / lambda_d) rho / sqrt(rho^2 + f_d^2)` in direction sines (`rho` from the
//! lens centre; a ray that would be evanescent is dropped), and reaches the panel, whose pixel it reads
//! (box pixels, Lambertian). No first-order lens, no pupil model beyond the disc, no per-lens shift
//! invariance: clipping, field angle and crosstalk come out of the tracing. The lens diffraction is then
//! added by convolving with the in-focus wave kernel of the beam (normalised to 1), its angles scaled to
//! this eye (a ray deviated by theta at the lens lands theta (1 - z_e A) away): geometric optics followed by
//! diffraction, exact in focus and the usual hybrid out of focus. It shares with the fast method the ideal
//! eye's ray transfer, the white-panel normaliser and (in focus) the wave kernel, so those are checked
//! independently: against sinc^2 and the Rayleigh-Sommerfeld sum (`tests/view.rs`).
//!
//! **Per-pixel wave optics** ([`wave_pixels`]): on a small case, each lit pixel is a point source whose
//! field is propagated through its lens and the pupil to the retina by [`crate::psf::wave_beam`] with the
//! pupil clip and the pixel's own offset (no shift invariance, no first-order mapping), then spread over the
//! pixel's area and summed incoherently.

use crate::eye::{Beam, Eye, Retina};
use crate::image::{RetinalImage, ViewOptions, check_eia, white_peak};
use crate::psf::{PointSource, PupilClip, box_kernel, kernel_half, wave_beam, wave_psf};
use crate::{Error, Result};
use ii_render::system::{Aperture, System};
use ndarray::{Array2, Array3};
use optics_core::conv::{ConvMode, FftConvolver};
use optics_core::fft::Parallelism;
use rayon::prelude::*;

/// `n` quasi-uniform points over the unit disc (Vogel's sunflower: radius `sqrt((k + 1/2) / n)`, angle
/// `k` golden angles), each standing for an equal area.
pub fn sunflower(n: usize) -> Vec<(f64, f64)> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|k| {
            let r = ((k as f64 + 0.5) / n as f64).sqrt();
            let t = k as f64 * golden;
            (r * t.cos(), r * t.sin())
        })
        .collect()
}

/// The ray-sampled eye with `rays` pupil samples per retinal sample; `diffraction` adds the in-focus wave
/// kernel. Normalised like [`crate::image::retinal_image`] (the same white-panel peak).
pub fn ray_sampled(sys: &System, eye: &Eye, eia: &[u8], opts: &ViewOptions, rays: usize, diffraction: bool) -> Result<RetinalImage> {
    eye.validate()?;
    opts.retina.validate()?;
    check_eia(sys, eia)?;
    if rays == 0 {
        return Err(Error::invalid("rays", "at least one pupil ray", ""));
    }
    let retina = opts.retina;
    let n = retina.n;
    let [nx, ny] = sys.resolution;
    let [mx, my] = sys.lens_count;
    let (ex, ey, z_e) = eye.pupil_centre();
    let r_pupil = eye.pupil_radius();
    let pupil: Vec<(f64, f64)> = sunflower(rays).into_iter().map(|(x, y)| (ex + r_pupil * x, ey + r_pupil * y)).collect();
    let a = eye.vergence();
    let (p, d, g) = (sys.lens_pitch, sys.pixel_pitch, sys.gap);
    let hw = sys.aperture_width / 2.0;
    // Each ray also takes its own point inside the retinal sample (Roberts' R2 sequence), so a sample
    // integrates its footprint as the fast method's does.
    let jitter: Vec<(f64, f64)> = (0..rays)
        .map(|k| (((k as f64 + 0.5) * 0.754_877_666_246_692_7).fract() - 0.5, ((k as f64 + 0.5) * 0.569_840_290_998_053_3).fract() - 0.5))
        .collect();
    let mut data = Array3::zeros((3, n, n));
    let mut white = [0.0; 3];
    let mut models = Vec::new();
    for ch in 0..3 {
        if !eia.chunks_exact(3).any(|px| px[ch] != 0) {
            continue;
        }
        let lambda = opts.wavelengths[ch];
        let ratio = lambda / sys.design_wavelength;
        let f_d = sys.focal_length;
        let mut img = Array2::<f64>::zeros((n, n));
        let one_row = |(r, mut line): (usize, ndarray::ArrayViewMut1<f64>)| {
            for j in 0..n {
                let mut acc = 0.0;
                for (&(ux, uy), &(jx, jy)) in pupil.iter().zip(&jitter) {
                    let qx = (retina.psi_x(j) + jx * retina.pitch - eye.view_angle).tan();
                    let qy = (retina.psi_y(r) + jy * retina.pitch).tan();
                    let (tx, ty) = (qx - (ux - ex) * a, qy - (uy - ey) * a);
                    let (xl, yl) = (ux + tx * z_e, uy + ty * z_e);
                    let (ia, ib) = ((xl / p + mx as f64 / 2.0).floor(), (yl / p + my as f64 / 2.0).floor());
                    if ia < 0.0 || ib < 0.0 || ia >= mx as f64 || ib >= my as f64 {
                        continue;
                    }
                    let (cx, cy) = ((ia + 0.5 - mx as f64 / 2.0) * p, (ib + 0.5 - my as f64 / 2.0) * p);
                    let (rx, ry) = (xl - cx, yl - cy);
                    let inside = match sys.aperture {
                        Aperture::Square => rx.abs() <= hw && ry.abs() <= hw,
                        Aperture::Circle => rx * rx + ry * ry <= hw * hw,
                    };
                    if !inside {
                        continue;
                    }
                    // Light travels towards +z with direction tangent -t; its direction sines:
                    let norm = (1.0 + tx * tx + ty * ty).sqrt();
                    let (so_x, so_y) = (-tx / norm, -ty / norm);
                    let rr = (rx * rx + ry * ry + f_d * f_d).sqrt();
                    let (si_x, si_y) = (so_x + ratio * rx / rr, so_y + ratio * ry / rr);
                    let s2 = si_x * si_x + si_y * si_y;
                    if s2 >= 1.0 {
                        continue;
                    }
                    let cz = (1.0 - s2).sqrt();
                    let (xp, yp) = (xl - si_x / cz * g, yl - si_y / cz * g);
                    let (col, row) = ((xp / d + nx as f64 / 2.0).floor(), (ny as f64 / 2.0 - yp / d).floor());
                    if col < 0.0 || row < 0.0 || col >= nx as f64 || row >= ny as f64 {
                        continue;
                    }
                    acc += eia[(row as usize * nx + col as usize) * 3 + ch] as f64 / 255.0;
                }
                line[j] = acc / pupil.len() as f64;
            }
        };
        let rows_of = img.axis_iter_mut(ndarray::Axis(0));
        match opts.parallelism {
            Parallelism::Sequential => rows_of.into_iter().enumerate().for_each(one_row),
            Parallelism::Rayon => rows_of.into_par_iter().enumerate().for_each(one_row),
        }
        let beam = Beam::new(sys, eye, lambda)?;
        if diffraction {
            // The in-focus beam's kernel, its angles rescaled to this eye: a ray deviated by theta at the lens
            // lands theta (1 - z_e A) away, and theta / m_f in the focused eye the kernel is computed for.
            let focused =
                Beam { vergence: -beam.w_c / beam.m_f, beta: 0.0, kappa: (1.0 + beam.z_e * beam.w_c / beam.m_f) / beam.gap, ..beam };
            let stretch = (beam.m_f * (1.0 - beam.z_e * beam.vergence)).abs();
            let mut k = wave_psf(&focused, beam.lattice, retina.pitch / stretch, opts.parallelism)?;
            let s = k.data.sum();
            k.data.mapv_inplace(|v| v / s);
            img = FftConvolver::new(k.data.view(), (n, n), ConvMode::Same, opts.parallelism)?.apply(img.view())?;
            models.push(format!("ray-sampled eye ({rays} pupil rays) + in-focus wave diffraction"));
        } else {
            models.push(format!("ray-sampled eye ({rays} pupil rays), geometric"));
        }
        let peak = white_peak(sys, eye, &beam, &retina, opts.parallelism);
        if peak.is_nan() || peak <= 0.0 {
            return Err(Error::invalid("eye", "a pupil that sees the display", ""));
        }
        data.index_axis_mut(ndarray::Axis(0), ch).assign(&img.mapv(|v| v.max(0.0) / peak));
        white[ch] = peak;
    }
    Ok(RetinalImage { data, retina, white_peak: white, diagnostics: Default::default(), models })
}

/// Per-pixel wave optics on a small case: every lit pixel of channel `ch`, through every lens, as its own
/// clipped wave computation, spread over the pixel's image (a box `kappa d` wide). Returns channel `ch`
/// normalised like the fast method. Cost grows with lit pixels x lenses; refused above `max_beams`.
pub fn wave_pixels(sys: &System, eye: &Eye, eia: &[u8], opts: &ViewOptions, ch: usize, max_beams: usize) -> Result<Array2<f64>> {
    eye.validate()?;
    check_eia(sys, eia)?;
    let retina: Retina = opts.retina;
    let n = retina.n;
    let [nx, ny] = sys.resolution;
    let [mx, my] = sys.lens_count;
    let beam = Beam::new(sys, eye, opts.wavelengths[ch])?;
    let (ex, ey, _) = eye.pupil_centre();
    let lit: Vec<(usize, usize, f64)> = (0..ny)
        .flat_map(|r| (0..nx).map(move |c| (r, c)))
        .filter_map(|(r, c)| {
            let v = eia[(r * nx + c) * 3 + ch];
            (v != 0).then_some((r, c, v as f64 / 255.0))
        })
        .collect();
    if lit.len() * mx * my > max_beams {
        return Err(Error::invalid(
            "per-pixel wave reference",
            format!("at most {max_beams} pixel-lens beams, got {} (a small case only)", lit.len() * mx * my),
            "",
        ));
    }
    let half = kernel_half(&beam, retina.pitch, 12.0) + (beam.kappa.abs() * sys.pixel_pitch / retina.pitch).ceil() as usize;
    let mut img = Array2::<f64>::zeros((n, n));
    let gain = beam.gain(eye.pupil_radius());
    let beams = |&(r, c, v): &(usize, usize, f64)| (0..my).flat_map(move |b| (0..mx).map(move |a| (r, c, v, a, b)));
    let one_beam = |(r, c, v, a, b): (usize, usize, f64, usize, usize)| -> Result<Option<(i64, i64, Array2<f64>)>> {
        let cx = (a as f64 + 0.5 - mx as f64 / 2.0) * sys.lens_pitch;
        let cy = (b as f64 + 0.5 - my as f64 / 2.0) * sys.lens_pitch;
        let xp = (c as f64 + 0.5 - nx as f64 / 2.0) * sys.pixel_pitch;
        let yp = (ny as f64 / 2.0 - r as f64 - 0.5) * sys.pixel_pitch;
        let delta = (xp - cx, yp - cy);
        // A beam whose footprint misses the pupil, or whose image falls off the retina, adds nothing.
        let (ucx, ucy) = (cx - beam.z_e * delta.0 / beam.gap - ex, cy - beam.z_e * delta.1 / beam.gap - ey);
        if ucx.hypot(ucy) > eye.pupil_radius() + beam.footprint_width() {
            return Ok(None);
        }
        // The beam's first-order centroid, rounded to the retina's grid, centres the computed window.
        let qc = (beam.kappa * delta.0 + (cx - ex) * beam.vergence, beam.kappa * delta.1 + (cy - ey) * beam.vergence);
        let psi = ((qc.0.atan() + eye.view_angle) / retina.pitch).round() as i64;
        let psy = (qc.1.atan() / retina.pitch).round() as i64;
        let edge = (n / 2 + half) as i64;
        if psi.abs() > edge || psy.abs() > edge {
            return Ok(None);
        }
        // The window's centre in world tangents (wave_beam's q is the world retinal tangent: its eye phase
        // is centred on the pupil).
        let local = ((psi as f64 * retina.pitch - eye.view_angle).tan(), (psy as f64 * retina.pitch).tan());
        let clip = PupilClip { centre: (ex - cx, ey - cy), radius: eye.pupil_radius() };
        let (mut w, _) =
            wave_beam(&beam, beam.lattice, retina.pitch, PointSource { delta, pupil: Some(clip) }, local, half, opts.parallelism)?;
        w.mapv_inplace(|x| x * v * gain);
        Ok(Some((psi, psy, w)))
    };
    let parts: Vec<Option<(i64, i64, Array2<f64>)>> = match opts.parallelism {
        Parallelism::Sequential => lit.iter().flat_map(beams).map(one_beam).collect::<Result<_>>()?,
        Parallelism::Rayon => lit.par_iter().flat_map_iter(beams).map(one_beam).collect::<Result<_>>()?,
    };
    let parts: Vec<(i64, i64, Array2<f64>)> = parts.into_iter().flatten().collect();
    let side = 2 * half + 1;
    for (psi, psy, w) in parts {
        let (c0, r0) = (psi + (n / 2) as i64 - half as i64, (n / 2) as i64 - psy - half as i64);
        for rr in 0..side {
            for cc in 0..side {
                let (ri, ci) = (r0 + rr as i64, c0 + cc as i64);
                if ri >= 0 && ci >= 0 && (ri as usize) < n && (ci as usize) < n {
                    img[[ri as usize, ci as usize]] += w[[rr, cc]];
                }
            }
        }
    }
    // Each point source stands for a pixel of side d, whose image is a box kappa d wide; in the fast method's
    // units that box carries (kappa d / pitch)^2 samples of the pixel's irradiance.
    let width = (beam.kappa * sys.pixel_pitch / retina.pitch).abs();
    let pixel = box_kernel(width, (width / 2.0).ceil() as usize + 1);
    let mut img = FftConvolver::new(pixel.view(), (n, n), ConvMode::Same, opts.parallelism)?.apply(img.view())?;
    let peak = white_peak(sys, eye, &beam, &retina, opts.parallelism);
    img.mapv_inplace(|x| x * width * width / peak);
    Ok(img)
}
