//! ii-view against its references and against analytic answers, in the valid region and in the failure
//! regions, plus the paper's focus-cue and parallax experiment.

use ii_render::scene::{Layer, Scene};
use ii_render::system::{DepthPlane, System};
use ii_view::eye::{Beam, Eye, Retina};
use ii_view::focus::{focus_cue, render_eia};
use ii_view::image::{ChannelPsf, PsfModel, ViewOptions, channel_psf, retinal_image};
use ii_view::metrics::relative_l2;
use ii_view::psf::{FocalPsf, measured_psf, wave_psf};
use ii_view::reference::{ray_sampled, wave_pixels};
use ndarray::Array2;
use optics_core::fft::Parallelism;
use std::path::{Path, PathBuf};

fn data(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data").join(p)
}

fn paper() -> System {
    System::from_file(&data("systems/paper-real.toml")).unwrap()
}

fn glyphs(sys: &System) -> Vec<Layer> {
    Scene::from_file(&data("scenes/paper-real.toml"), sys, u64::MAX).unwrap().layers
}

fn cdp(sys: &System) -> f64 {
    let DepthPlane::Finite { z } = sys.central_depth_plane() else { panic!("finite CDP expected") };
    z
}

fn opts(sys: &System, n: usize, field: f64) -> ViewOptions {
    let mut o = ViewOptions::default_for(sys).unwrap();
    o.retina = Retina::spanning(n, field).unwrap();
    o
}

const DEG: f64 = std::f64::consts::PI / 180.0;

/// In focus on the central depth plane, a beam's kernel is the Fraunhofer pattern of the aperture seen from
/// the image point: sinc^2(q |m_f| w / lambda) along x for the square lens (exact in the paraxial limit).
#[test]
fn in_focus_kernel_is_the_aperture_sinc() {
    let sys = paper();
    let eye = Eye::of_system(&sys, cdp(&sys));
    let beam = Beam::new(&sys, &eye, 547e-9).unwrap();
    assert!(beam.beta.abs() < 1e-9, "accommodated on the CDP: no defocus, got {}", beam.beta);
    let pitch = 0.1e-3;
    let psf = wave_psf(&beam, 416e-9, pitch, Parallelism::Sequential).unwrap();
    let (h, _) = psf.data.dim();
    let k = h / 2;
    let peak = psf.data[[k, k]];
    let mut worst = 0.0f64;
    for c in 0..h {
        let q = (c as f64 - k as f64) * pitch;
        let a = std::f64::consts::PI * q * beam.footprint_width() / beam.wavelength;
        let sinc2 = if a == 0.0 { 1.0 } else { (a.sin() / a).powi(2) };
        worst = worst.max((psf.data[[k, c]] / peak - sinc2).abs());
    }
    assert!(worst < 1e-2, "kernel against sinc^2: worst {worst:.3e} of the peak");
    assert!(psf.window_fraction > 0.99, "window holds {:.4}", psf.window_fraction);
    // The kernel carries the aperture's power (lossless propagation, an unlimited pupil).
    assert!((psf.power - 1.0).abs() < 1e-3, "power {}", psf.power);
}

/// The whole wave path (exact angular spectrum to the pupil, the eye's phase, FFT to retinal angle) against
/// the obviously-correct answer for an ideal eye: the intensity of the field on the accommodated plane,
/// computed by the direct Rayleigh-Sommerfeld sum from the lens plane (back-propagated to the virtual plane
/// as the conjugate of the forward sum of the conjugate field), at `X = q (z_e - z_acc)`.
#[test]
fn wave_kernel_matches_rayleigh_sommerfeld() {
    use ii_view::psf::source_field;
    use metalens_sim::propagation::RayleighSommerfeld;
    let sys = paper();
    for z_acc in [cdp(&sys) - 10e-3, -100e-3] {
        let eye = Eye::of_system(&sys, z_acc);
        let beam = Beam::new(&sys, &eye, 547e-9).unwrap();
        let pitch = 5e-4; // coarse enough that the kernel is not binned (its FFT window is lambda / pitch)
        let psf = wave_psf(&beam, 416e-9, pitch, Parallelism::Sequential).unwrap();
        let k = psf.data.dim().0 / 2;
        let reach = ((beam.blur_width() / 2.0 + 4.0 * beam.diffraction_width()) / pitch).ceil() as usize;
        let cols: Vec<usize> = (k - reach..=k + reach).collect();
        let kernel: Vec<f64> = cols.iter().map(|&c| psf.data[[k, c]]).collect();
        let s_acc = eye.pupil_z() - z_acc;
        let xs: Vec<f64> = cols.iter().map(|&c| (c as f64 - k as f64) * pitch * s_acc).collect();
        let dx = 0.5e-6;
        let n = (sys.aperture_width / dx) as usize + 8;
        let mut field = source_field(&beam, 416e-9, n, dx, (0.0, 0.0)).unwrap();
        field.data.mapv_inplace(|v| v.conj());
        let direct: Vec<f64> =
            RayleighSommerfeld.line_x(&field, -z_acc, 0.0, &xs, Parallelism::Rayon).unwrap().iter().map(|v| v.norm_sqr()).collect();
        let (sk, sd): (f64, f64) = (kernel.iter().sum(), direct.iter().sum());
        let num: f64 = kernel.iter().zip(&direct).map(|(a, b)| (a / sk - b / sd).powi(2)).sum();
        let den: f64 = direct.iter().map(|b| (b / sd).powi(2)).sum();
        let err = (num / den).sqrt();
        assert!(err < 0.02, "accommodation {z_acc}: kernel row against the direct sum {err:.4}");
    }
}

/// The measured-PSF route, fed the ideal lens's analytic focal spot (sinc^2 at the focal plane), gives the
/// wave kernel in focus.
#[test]
fn measured_focal_psf_reproduces_the_wave_kernel_in_focus() {
    let sys = paper();
    let eye = Eye::of_system(&sys, cdp(&sys));
    let beam = Beam::new(&sys, &eye, 547e-9).unwrap();
    let pitch = 0.1e-3;
    let wave = wave_psf(&beam, 416e-9, pitch, Parallelism::Sequential).unwrap();
    let (w, f, lambda) = (sys.aperture_width, sys.focal_length, 547e-9);
    let dx = 0.25e-6;
    let n = 801;
    let sinc2 = |x: f64| {
        let a = std::f64::consts::PI * x * w / (lambda * f);
        if a == 0.0 { 1.0 } else { (a.sin() / a).powi(2) }
    };
    let img = Array2::from_shape_fn((n, n), |(r, c)| sinc2((c as f64 - 400.0) * dx) * sinc2((400.0 - r as f64) * dx));
    let focal = FocalPsf { data: img, pitch: dx, source: "analytic".into(), power: None };
    let measured = measured_psf(&beam, &focal, f, pitch).unwrap();
    // Compare on the measured kernel's support (it is smaller: the image is 200 um wide).
    let (hm, hw) = (measured.data.dim().0 / 2, wave.data.dim().0 / 2);
    let h = hm.min(hw);
    let cut = |a: &Array2<f64>, k: usize| a.slice(ndarray::s![k - h..=k + h, k - h..=k + h]).to_owned();
    let (a, b) = (cut(&measured.data, hm), cut(&wave.data, hw));
    let (sa, sb) = (a.sum(), b.sum());
    let err = relative_l2(&(a / sa), &(b / sb));
    assert!(err < 0.05, "measured-PSF kernel against the wave kernel: {err:.4}");
}

/// Bad PSF images are refused naming the source.
#[test]
fn bad_focal_psf_is_refused() {
    let sys = paper();
    let beam = Beam::new(&sys, &Eye::of_system(&sys, cdp(&sys)), 547e-9).unwrap();
    let mut img = Array2::from_elem((5, 5), 1.0);
    img[[2, 3]] = f64::NAN;
    let e = measured_psf(&beam, &FocalPsf { data: img, pitch: 1e-6, source: "spot.npy".into(), power: None }, 5.8e-3, 1e-4).unwrap_err();
    assert!(e.to_string().contains("spot.npy") && e.to_string().contains("row 2, column 3"), "{e}");
    let e = measured_psf(
        &beam,
        &FocalPsf { data: Array2::from_elem((5, 5), 1.0), pitch: 0.0, source: "spot.png".into(), power: None },
        5.8e-3,
        1e-4,
    )
    .unwrap_err();
    assert!(e.to_string().contains("spot.png: pitch"), "{e}");
}

/// Per-channel PSFs: a channel takes the PSF computed at its own wavelength, scaled by the focal length given
/// with it. Given the same spot at every channel with the system's focal lengths, the kernels are the measured
/// route's, bit for bit; another spot at one channel changes that channel alone; a channel without a PSF is
/// refused naming its wavelength.
#[test]
fn per_channel_psfs_are_taken_at_each_channels_wavelength() {
    let sys = paper();
    let eye = Eye::of_system(&sys, cdp(&sys));
    let mut opts = ViewOptions::default_for(&sys).unwrap();
    let spot = |w: f64| {
        let img = Array2::from_shape_fn((41, 41), |(r, c)| (-((r as f64 - 20.0).powi(2) + (c as f64 - 20.0).powi(2)) / (w * w)).exp());
        FocalPsf { data: img, pitch: 0.5e-6, source: "spot".into(), power: Some(0.7) }
    };
    let per = |wide_green: bool| {
        PsfModel::PerChannel(
            opts.wavelengths
                .iter()
                .map(|&l| ChannelPsf {
                    wavelength: l,
                    focal: spot(if wide_green && l == 547e-9 { 9.0 } else { 3.0 }),
                    focal_length: sys.focal_length_at(l),
                })
                .collect(),
        )
    };
    let kernels = |opts: &ViewOptions| -> Vec<Array2<f64>> {
        opts.wavelengths.iter().map(|&l| channel_psf(&Beam::new(&sys, &eye, l).unwrap(), opts).unwrap().data).collect()
    };
    opts.psf = PsfModel::Measured(spot(3.0));
    let measured = kernels(&opts);
    opts.psf = per(false);
    assert_eq!(kernels(&opts), measured);
    opts.psf = per(true);
    let changed = kernels(&opts);
    for (ch, l) in opts.wavelengths.iter().enumerate() {
        assert_eq!(changed[ch] == measured[ch], *l != 547e-9, "channel {l:e}");
    }
    opts.psf = PsfModel::PerChannel(vec![ChannelPsf { wavelength: 547e-9, focal: spot(3.0), focal_length: sys.focal_length }]);
    let e = channel_psf(&Beam::new(&sys, &eye, 630e-9).unwrap(), &opts).unwrap_err().to_string();
    assert!(e.contains("630.0 nm") && e.contains("547.0 nm"), "{e}");
}

/// In the valid region (pupil clipping harmless, beams near their lens axes) the fast image agrees with the
/// ray-sampled eye: in focus on the CDP and accommodated 10 mm behind it, with the system's 4 mm pupil.
#[test]
fn fast_matches_the_ray_sampled_eye() {
    let sys = paper();
    let eia = render_eia(&sys, glyphs(&sys)).unwrap();
    let o = opts(&sys, 160, 0.13);
    for (z, tol) in [(cdp(&sys), 0.04), (cdp(&sys) - 10e-3, 0.07)] {
        let eye = Eye::of_system(&sys, z);
        let fast = retinal_image(&sys, &eye, &eia, &o).unwrap();
        let reference = ray_sampled(&sys, &eye, &eia, &o, 400, true).unwrap();
        let err = relative_l2(&fast.luminance(), &reference.luminance());
        assert!(err < tol, "accommodation {z}: fast against ray-sampled eye {err:.4} (tolerance {tol})");
        assert!(fast.warnings().is_empty(), "the valid region is silent: {:?}", fast.warnings());
    }
    // With a 1 mm pupil in focus: every beam is clipped but none is misplaced (beta = 0), no warning.
    let sys1 = sys.clone().with_pupil(1e-3).unwrap();
    let eye = Eye::of_system(&sys1, cdp(&sys1));
    let fast = retinal_image(&sys1, &eye, &eia, &o).unwrap();
    let reference = ray_sampled(&sys1, &eye, &eia, &o, 400, true).unwrap();
    let err = relative_l2(&fast.luminance(), &reference.luminance());
    assert!(err < 0.04, "1 mm pupil in focus: {err:.4}");
    assert!(fast.warnings().is_empty(), "{:?}", fast.warnings());
}

/// Pupil clipping with defocus is the fast method's failure region: a small pupil cuts every beam and the
/// eye accommodates far from the CDP, so each clipped beam's centroid moves and the error is large; the
/// diagnostics say so, and stay silent on the valid case above.
#[test]
fn pupil_clipping_is_the_failure_region() {
    let sys = paper().with_pupil(1e-3).unwrap();
    let eia = render_eia(&sys, glyphs(&sys)).unwrap();
    let o = opts(&sys, 160, 0.13);
    let eye = Eye::of_system(&sys, -100e-3);
    let fast = retinal_image(&sys, &eye, &eia, &o).unwrap();
    let reference = ray_sampled(&sys, &eye, &eia, &o, 400, true).unwrap();
    let err = relative_l2(&fast.luminance(), &reference.luminance());
    assert!(err > 0.12, "the failure region should fail visibly: {err:.4}");
    assert!(fast.warnings().iter().any(|w| w.starts_with("pupil clipping")), "no clipping warning: {:?}", fast.warnings());
    assert!(fast.diagnostics[1].clipped_centroid_error_rad > 3.0 * o.retina.pitch);
}

/// Large field angles (the eye 12 deg off axis, seeing its light through beams far from their lens axes)
/// degrade the first-order lens model: the error grows from under 2 % on axis to about 10 %, and the
/// diagnostics warn there and not on axis.
#[test]
fn field_angle_is_the_failure_region() {
    let sys = paper();
    let eia = render_eia(&sys, glyphs(&sys)).unwrap();
    let o = opts(&sys, 160, 0.13);
    let err_at = |angle: f64| {
        let eye = Eye::of_system(&sys, cdp(&sys)).at_angle(angle);
        let fast = retinal_image(&sys, &eye, &eia, &o).unwrap();
        let reference = ray_sampled(&sys, &eye, &eia, &o, 400, true).unwrap();
        (relative_l2(&fast.luminance(), &reference.luminance()), fast)
    };
    let (e0, f0) = err_at(0.0);
    let (e12, f12) = err_at(12.0 * DEG);
    assert!(e0 < 0.03, "on axis {e0:.4}");
    assert!(e12 > 3.0 * e0 && e12 > 0.07, "error at 12 deg {e12:.4} against {e0:.4} on axis");
    assert!(f12.warnings().iter().any(|w| w.starts_with("field angle")), "{:?}", f12.warnings());
    assert!(!f0.warnings().iter().any(|w| w.starts_with("field angle")), "{:?}", f0.warnings());
}

/// Per-pixel wave optics (each lit pixel's own clipped beam through each lens, no shift invariance, the
/// lens's off-axis aberrations included) against the fast method on a sparse case: the energy agrees to a
/// few per cent; the shapes of isolated 3 x 3 pixel spots differ by 5-20 % (L2), because the fast kernel is
/// the on-axis pixel's and these spots sit up to 2.6 deg off their lens axes, with crosstalk beams further
/// out (extended content averages this down: see `fast_matches_the_ray_sampled_eye`).
#[test]
fn fast_matches_per_pixel_wave_optics() {
    let sys = paper();
    let [nx, ny] = sys.resolution;
    let mut eia = vec![0u8; nx * ny * 3];
    for &(r, c) in &[(200usize, 200usize), (240, 130)] {
        for dr in 0..3 {
            for dc in 0..3 {
                eia[((r + dr) * nx + c + dc) * 3 + 1] = 255;
            }
        }
    }
    let o = opts(&sys, 128, 0.1);
    for z in [cdp(&sys), cdp(&sys) - 10e-3] {
        let eye = Eye::of_system(&sys, z);
        let fast = retinal_image(&sys, &eye, &eia, &o).unwrap().data.index_axis(ndarray::Axis(0), 1).to_owned();
        let wave = wave_pixels(&sys, &eye, &eia, &o, 1, 1000).unwrap();
        let energy = fast.sum() / wave.sum();
        assert!((energy - 1.0).abs() < 0.03, "accommodation {z}: energy ratio {energy:.4}");
        let err = relative_l2(&fast, &wave);
        assert!(err < 0.25, "accommodation {z}: fast against per-pixel wave optics {err:.4}");
    }
}

/// `ViewOptions::parallelism` chooses where the mapping, the ray-sampled eye and the per-pixel wave reference
/// run (the caller's thread or rayon's pool); the images are identical either way.
#[test]
fn images_do_not_depend_on_the_parallelism() {
    let sys = paper();
    let eia = render_eia(&sys, glyphs(&sys)).unwrap();
    let [nx, ny] = sys.resolution;
    let mut dots = vec![0u8; nx * ny * 3];
    dots[(200 * nx + 200) * 3 + 1] = 255;
    let eye = Eye::of_system(&sys, cdp(&sys) - 10e-3).at_angle(0.5 * DEG);
    let run = |par: Parallelism| {
        let o = ViewOptions { parallelism: par, ..opts(&sys, 96, 0.1) };
        let fast = retinal_image(&sys, &eye, &eia, &o).unwrap();
        let rays = ray_sampled(&sys, &eye, &eia, &o, 20, true).unwrap();
        let wave = wave_pixels(&sys, &eye, &dots, &o, 1, 1000).unwrap();
        (fast, rays.data, wave)
    };
    let (a, b) = (run(Parallelism::Sequential), run(Parallelism::Rayon));
    assert_eq!(a.0, b.0);
    assert_eq!(a.1, b.1);
    assert_eq!(a.2, b.2);
}

/// A white panel in focus peaks at 1 (the normalisation of the contract), and an empty panel is black.
#[test]
fn normalisation_and_empty() {
    let sys = paper();
    let o = opts(&sys, 128, 0.12);
    let eye = Eye::of_system(&sys, cdp(&sys));
    let white = vec![255u8; sys.resolution[0] * sys.resolution[1] * 3];
    let img = retinal_image(&sys, &eye, &white, &o).unwrap();
    for ch in 0..3 {
        let peak = img.data.index_axis(ndarray::Axis(0), ch).iter().fold(0.0f64, |m, &v| m.max(v));
        assert!((peak - 1.0).abs() < 0.02, "channel {ch}: white peak {peak}");
    }
    let black = vec![0u8; white.len()];
    assert!(retinal_image(&sys, &eye, &black, &o).unwrap().data.iter().all(|&v| v == 0.0));
}

/// Bad eyes are refused naming the parameter.
#[test]
fn bad_eyes_are_refused() {
    let sys = paper();
    let eia = vec![0u8; sys.resolution[0] * sys.resolution[1] * 3];
    let o = opts(&sys, 32, 0.1);
    let good = Eye::of_system(&sys, cdp(&sys));
    for (eye, field) in [
        (Eye { pupil_diameter: 0.0, ..good }, "pupil diameter"),
        (Eye { relief: -1e-3, ..good }, "eye relief"),
        (Eye { accommodation_z: 25e-3, ..good }, "accommodation"),
        (Eye { accommodation_z: f64::NAN, ..good }, "accommodation"),
        (Eye { view_angle: f64::NAN, ..good }, "view angle"),
    ] {
        let e = retinal_image(&sys, &eye, &eia, &o).unwrap_err().to_string();
        assert!(e.starts_with(field), "{field}: {e}");
    }
    let e = retinal_image(&sys, &good, &eia[..30], &o).unwrap_err().to_string();
    assert!(e.contains("elemental image array"), "{e}");
}

/// The paper's experiment (Sec. 3.1): accommodated on "3" (the CDP) it is clearly sharper than "D", and
/// accommodated on "D" the reverse, with the system's 4 mm pupil.
#[test]
fn focus_cue_follows_accommodation() {
    let sys = paper();
    let g = glyphs(&sys);
    let (z3, zd) = (g[0].z, g[1].z);
    let o = opts(&sys, 256, 0.13);
    let fc = focus_cue(&sys, &g, &[z3, zd], &[-DEG, 0.0, DEG], &o).unwrap();
    for iv in 0..3 {
        let on3 = &fc.case(0, iv).glyphs;
        let ond = &fc.case(1, iv).glyphs;
        assert!(on3[0].sharpness > 2.0 * on3[1].sharpness, "on 3: {} vs {}", on3[0].sharpness, on3[1].sharpness);
        assert!(ond[1].sharpness > 2.0 * ond[0].sharpness, "on D: {} vs {}", ond[1].sharpness, ond[0].sharpness);
    }
}

/// Motion parallax: with a pupil smaller than the eye's travel between the views (1 mm against 0.7 mm of
/// travel between -1 and +1 deg), the simulated relative shift of "3" against "D" has the geometric sign and
/// lies within 20 % of the pinhole prediction. With the 4 mm pupil the pupil takes in almost the same rays
/// from both positions, so the relative shift nearly vanishes (a translated camera that captures the same
/// rays sees the same image, shifted as a whole): the prediction applies to pupils smaller than the travel.
#[test]
fn parallax_matches_geometry_for_a_small_pupil() {
    let sys = paper();
    let g = glyphs(&sys);
    // The default retina: 2.4 samples per pixel image, so centroids are not biased by the pixel grid.
    let o = ViewOptions::default_for(&sys).unwrap();
    let small = sys.clone().with_pupil(1e-3).unwrap();
    let fc = focus_cue(&small, &g, &[g[0].z], &[-DEG, DEG], &o).unwrap();
    let (pred, sim) = (fc.parallax_predicted, fc.parallax_simulated[0]);
    assert!(pred < 0.0, "the near glyph moves against the eye: {pred}");
    assert!(sim.signum() == pred.signum() && (sim / pred - 1.0).abs() < 0.2, "simulated {sim:.4e} against predicted {pred:.4e}");
    let big = focus_cue(&sys, &g, &[g[0].z], &[-DEG, DEG], &o).unwrap();
    assert!(big.parallax_simulated[0].abs() < 0.3 * pred.abs(), "4 mm pupil: {:.4e} against {pred:.4e}", big.parallax_simulated[0]);
}

fn paper_ar() -> System {
    System::from_file(&data("systems/paper-ar.toml")).unwrap()
}

/// The paper's ring target (Fig. 5a: 8 pairs, 14.2 mm across at 355 mm) is resolved to the last pair, and
/// rings half as wide, beyond the diffraction limit of the 460 um apertures, are not.
#[test]
fn rings_resolve_at_the_papers_size_and_not_beyond_the_limit() {
    use ii_view::resolution::rings;
    let sys = paper_ar();
    let o = ViewOptions::default_for(&sys).unwrap();
    let width = 14.2e-3 / 33.0;
    let paper = rings(&sys, -355e-3, width, 8, &o).unwrap();
    assert_eq!(paper.resolved_pairs, 8, "modulation {:?}", paper.modulation);
    assert_eq!(paper.resolved_voxels, 33);
    let fine = rings(&sys, -355e-3, width / 2.0, 8, &o).unwrap();
    assert!(fine.resolved_pairs < 8, "half-width rings all resolved: {:?}", fine.modulation);
}

/// A grating drives accommodation to its own depth: the through-focus modulation of a layer 300 mm from the
/// array peaks within a quarter dioptre of its vergence from the eye.
#[test]
fn through_focus_peaks_at_the_layer() {
    use ii_view::resolution::through_focus;
    let sys = paper_ar();
    let o = opts(&sys, 256, 0.07);
    let z = -300e-3;
    let intended = 1.0 / (sys.eye_relief - z);
    let vergences: Vec<f64> = (0..=32).map(|i| 1.0 + 0.125 * i as f64).collect();
    let m = through_focus(&sys, z, 3.0 * 180.0 / std::f64::consts::PI, &vergences, &o).unwrap();
    let (i, _) = m.iter().enumerate().fold((0, f64::NEG_INFINITY), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
    assert!((vergences[i] - intended).abs() <= 0.25, "peak at {} D, layer at {intended:.3} D: {m:?}", vergences[i]);
    assert!(m[i] > 2.0 * m[0].max(m[m.len() - 1]), "the peak stands out 2 D either side: {m:?}");
}

/// The mapping's clip fraction from precomputed footprint edges is the direct one, bit for bit, for footprints
/// inside, across and outside the pupil (square and circular apertures).
#[test]
fn the_clip_fraction_from_edges_is_the_direct_one() {
    for aperture in ["square", "circle"] {
        let text = std::fs::read_to_string(data("systems/paper-real.toml"))
            .unwrap()
            .replace("aperture = \"square\"", &format!("aperture = \"{aperture}\""));
        let sys = System::from_toml(&text, Path::new("paper-real.toml")).unwrap();
        let eye = Eye::of_system(&sys, -46.25e-3);
        let beam = Beam::new(&sys, &eye, 547e-9).unwrap();
        let r = eye.pupil_radius();
        let h = beam.footprint_width() / 2.0;
        let mut clipped = 0;
        for i in 0..61 {
            for j in 0..61 {
                let (ux, uy) = (-1.5 * (r + h) + 3.0 * (r + h) * i as f64 / 60.0, -1.5 * (r + h) + 3.0 * (r + h) * j as f64 / 60.0);
                let (x, y) = (beam.footprint_edges(ux, r), beam.footprint_edges(uy, r));
                let direct = beam.clip_fraction(ux, uy, r);
                assert_eq!(beam.clip_fraction_edges(ux, uy, r, &x, &y).to_bits(), direct.to_bits(), "{aperture} at ({ux}, {uy})");
                clipped += usize::from(direct > 0.0 && direct < 1.0);
            }
        }
        assert!(clipped > 100, "{aperture}: {clipped} footprints cross the pupil's edge");
    }
}

/// The grating moved through depth with the eye on it is sharpest at the central depth plane and loses its
/// modulation away from it (the beams stay focused on that plane), within the scanned range.
#[test]
fn in_focus_modulation_peaks_at_the_central_depth_plane() {
    use ii_view::multiplex::Part;
    use ii_view::resolution::{GRATING_MODULATION, depth_range, in_focus_scan};
    let sys = paper();
    let o = opts(&sys, 192, 0.1);
    let freq = 3.0 * 180.0 / std::f64::consts::PI;
    let vergences: Vec<f64> = (0..=20).map(|i| 4.0 + 2.0 * i as f64).collect();
    let part = Part { system: sys.clone(), options: o, weight: 1.0 };
    let m: Vec<f64> = in_focus_scan(&[part], freq, &vergences).unwrap().iter().map(|f| f.modulation() / GRATING_MODULATION).collect();
    let cdp = 1.0 / (sys.eye_relief - cdp(&sys));
    let (i, peak) = m.iter().enumerate().fold((0, f64::NEG_INFINITY), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
    assert!((vergences[i] - cdp).abs() <= 2.0 && peak > 0.6, "peak {peak} at {} D, CDP at {cdp:.2} D: {m:?}", vergences[i]);
    let r = depth_range(&vergences, &m, 0.3).unwrap();
    assert!(!r.clipped && r.far_vergence < cdp && r.near_vergence > cdp, "{r:?}: {m:?}");
}

/// The modulation of an unpolarised bifocal array follows from its two polarisations' scans, mixed by their
/// fundamentals, as imaging the mixture gives it.
#[test]
fn a_bifocal_scan_follows_from_its_polarisations_scans() {
    use ii_render::system::System as S;
    use ii_view::multiplex::Part;
    use ii_view::resolution::{Fundamental, in_focus_scan};
    let sys = paper();
    let o = opts(&sys, 128, 0.1);
    let freq = 3.0 * 180.0 / std::f64::consts::PI;
    let vergences = [8.0, 14.0, 20.0, 30.0];
    let x = Part { system: S { focal_length: 5.6e-3, ..sys.clone() }, options: o.clone(), weight: 0.5 };
    let y = Part { system: S { focal_length: 6.1e-3, ..sys.clone() }, options: o, weight: 0.5 };
    let alone = |p: &Part| in_focus_scan(&[Part { weight: 1.0, ..p.clone() }], freq, &vergences).unwrap();
    let (fx, fy) = (alone(&x), alone(&y));
    let both = in_focus_scan(&[x, y], freq, &vergences).unwrap();
    for k in 0..vergences.len() {
        let mixed = Fundamental::mix(&[(fx[k], 0.5), (fy[k], 0.5)]).unwrap();
        assert!((mixed.modulation() - both[k].modulation()).abs() < 1e-12, "{k}: {mixed:?} {:?}", both[k]);
        assert!((fx[k].modulation() - fy[k].modulation()).abs() > 0.02, "the two focal lengths differ at {} D", vergences[k]);
    }
}

/// Lenses with kernels of their own: the image is the sum of each set of lenses convolved with its kernel.
/// Giving every lens the common model again reproduces the plain image; giving every lens another model
/// reproduces that model's image; one lens with its own kernel changes the image but not the light; a lens
/// outside the array or given twice is refused in one line.
#[test]
fn lenses_with_their_own_kernels_add_up_to_the_image() {
    use ii_view::image::LensPsf;
    let sys = paper();
    let eia = render_eia(&sys, glyphs(&sys)).unwrap();
    let eye = Eye::of_system(&sys, cdp(&sys) - 10e-3);
    let base = opts(&sys, 96, 0.1);
    let every = |psf: &PsfModel| -> Vec<LensPsf> {
        (0..4).flat_map(|a| (0..4).map(move |b| [a, b])).map(|lens| LensPsf { lens, psf: psf.clone() }).collect()
    };
    let image = |o: &ViewOptions| retinal_image(&sys, &eye, &eia, o).unwrap();
    let close = |a: &ndarray::Array3<f64>, b: &ndarray::Array3<f64>| {
        let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0f64, f64::max) / scale
    };
    let wave = image(&base);
    let geometric = image(&ViewOptions { psf: PsfModel::Geometric, ..base.clone() });
    let split = image(&ViewOptions { lens_psfs: every(&PsfModel::Wave), ..base.clone() });
    assert!(close(&split.data, &wave.data) < 1e-12, "{}", close(&split.data, &wave.data));
    let all_geometric = image(&ViewOptions { lens_psfs: every(&PsfModel::Geometric), ..base.clone() });
    assert!(close(&all_geometric.data, &geometric.data) < 1e-12, "{}", close(&all_geometric.data, &geometric.data));
    // One corner lens with the geometric kernel: the image moves from the wave one, and the mapped light is the
    // same (the kernel spreads it; the statistics are merged over the lens sets).
    let one = image(&ViewOptions { lens_psfs: vec![LensPsf { lens: [3, 3], psf: PsfModel::Geometric }], ..base.clone() });
    assert!(close(&one.data, &wave.data) > 1e-3 && close(&one.data, &geometric.data) > 1e-3);
    let (dw, d1) = (&wave.diagnostics[1], &one.diagnostics[1]);
    assert!((d1.energy / dw.energy - 1.0).abs() < 1e-12 && d1.lenses == dw.lenses, "{d1:?} against {dw:?}");
    assert!(one.models.iter().any(|m| m.contains("lens [3, 3]")), "{:?}", one.models);
    for (lens_psfs, want) in [
        (
            vec![LensPsf { lens: [4, 0], psf: PsfModel::Geometric }],
            "lens_psfs[0].lens: expected a lens [column, row] of the 4 x 4 array, got [4, 0]",
        ),
        (
            vec![LensPsf { lens: [1, 2], psf: PsfModel::Geometric }, LensPsf { lens: [1, 2], psf: PsfModel::Wave }],
            "lens_psfs[1].lens: expected each lens once, got [1, 2] again",
        ),
    ] {
        let e = retinal_image(&sys, &eye, &eia, &ViewOptions { lens_psfs, ..base.clone() }).unwrap_err().to_string();
        assert_eq!(e, want);
    }
}
