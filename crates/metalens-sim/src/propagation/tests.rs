//! Every method against the Rayleigh-Sommerfeld reference and analytic results, in and out of its
//! region of validity (the hcipy habit).

use super::*;
use optics_core::fft::Parallelism;

/// One planner for every test, as a caller would hold it.
static PLANS: std::sync::LazyLock<Plans> = std::sync::LazyLock::new(|| Plans::new(Parallelism::Rayon));

const LAMBDA: f64 = 0.5e-6;

fn gaussian(n: usize, dx: f64, w0: f64) -> Field {
    Field::from_fn(Grid::square(n, dx).unwrap(), LAMBDA, |x, y| Complex64::new((-(x * x + y * y) / (w0 * w0)).exp(), 0.0)).unwrap()
}

fn square_aperture(n: usize, dx: f64, half: f64) -> Field {
    Field::from_fn(Grid::square(n, dx).unwrap(), LAMBDA, |x, y| {
        if x.abs() < half && y.abs() < half { Complex64::new(1.0, 0.0) } else { Complex64::new(0.0, 0.0) }
    })
    .unwrap()
}

/// Relative L2 error of the centre row of `f` (the x cut through y = 0) against the reference sum.
fn row_error(f: &Field, reference: &[Complex64]) -> f64 {
    relative_l2(&f.data.row(f.grid.ny / 2).to_vec(), reference)
}

fn reference_row(f: &Field, z: f64) -> Vec<Complex64> {
    RayleighSommerfeld.line_x(f, z, 0.0, &f.grid.xs(), Parallelism::Rayon).unwrap()
}

#[test]
fn exact_asm_matches_rayleigh_sommerfeld_on_a_well_sampled_beam() {
    // w0 = 4 lambda sampled at lambda/4: the spectrum is negligible (exp(-(4 pi)^2)) beyond 1/lambda, so the
    // sampled point sources and the band-limited interpolant radiate the same field.
    let f = gaussian(128, LAMBDA / 4.0, 4.0 * LAMBDA);
    for z in [2.0 * LAMBDA, 10.0 * LAMBDA, 40.0 * LAMBDA] {
        let asm = AngularSpectrum::new(2);
        assert!(asm.validity(&f, z, &PLANS).valid, "{}", asm.validity(&f, z, &PLANS).reason);
        let err = row_error(&asm.propagate(&f, z, &PLANS).unwrap(), &reference_row(&f, z));
        assert!(err < 1e-6, "z = {z}: relative L2 error {err:e}");
    }
}

#[test]
fn exact_asm_conserves_power() {
    let f = gaussian(128, LAMBDA / 4.0, 4.0 * LAMBDA);
    let out = AngularSpectrum::new(2).propagate(&f, 20.0 * LAMBDA, &PLANS).unwrap();
    let ratio = out.power() / f.power();
    assert!((ratio - 1.0).abs() < 1e-10, "power ratio {ratio}");
}

#[test]
fn band_limited_asm_equals_exact_asm_inside_the_band_limit() {
    let f = gaussian(64, LAMBDA / 2.0, 3.0 * LAMBDA);
    let z = 8.0 * LAMBDA;
    let a = AngularSpectrum::new(2).propagate(&f, z, &PLANS).unwrap();
    let b = BandLimitedAngularSpectrum::new(2).propagate(&f, z, &PLANS).unwrap();
    let diff = a.data.iter().zip(b.data.iter()).map(|(x, y)| (x - y).norm()).fold(0.0, f64::max);
    let peak = a.data.iter().map(|x| x.norm()).fold(0.0, f64::max);
    assert!(diff < 1e-9 * peak, "{diff:e}");
}

#[test]
fn plain_asm_fails_far_beyond_its_band_limit_and_is_flagged() {
    // A w0 = 6 lambda beam at lambda/2 (bandwidth about 0.18 / lambda): the sampled transfer function of the
    // 2x-padded 128-point grid stays alias-free up to about 350 lambda (Matsushima & Shimobaba eq. 13).
    let f = gaussian(128, LAMBDA / 2.0, 6.0 * LAMBDA);
    let (near, far) = (100.0 * LAMBDA, 3000.0 * LAMBDA);
    let asm = AngularSpectrum::new(2);
    assert!(RayleighSommerfeld.validity(&f, far, &PLANS).valid, "{}", RayleighSommerfeld.validity(&f, far, &PLANS).reason);
    assert!(asm.validity(&f, near, &PLANS).valid, "{}", asm.validity(&f, near, &PLANS).reason);
    assert!(!asm.validity(&f, far, &PLANS).valid, "{}", asm.validity(&f, far, &PLANS).reason);
    let e_near = row_error(&asm.propagate(&f, near, &PLANS).unwrap(), &reference_row(&f, near));
    let e_far = row_error(&asm.propagate(&f, far, &PLANS).unwrap(), &reference_row(&f, far));
    assert!(e_near < 1e-6, "inside its limit ASM is exact: {e_near:e}");
    assert!(e_far > 0.3, "far beyond its limit ASM is badly wrong: {e_far:e}");
    // The band-limited form knows it is out of its depth too (the beam's own bandwidth exceeds the limit).
    assert!(!BandLimitedAngularSpectrum::new(2).validity(&f, far, &PLANS).valid);
}

#[test]
fn coarse_samples_are_not_a_valid_reference() {
    // A sharp-edged square sampled at 2 lambda: the replicas of its spectrum fall in the propagating band,
    // so point sources at the samples are not the continuous aperture.
    let f = square_aperture(64, 2.0 * LAMBDA, 8.0 * LAMBDA);
    assert!(!RayleighSommerfeld.validity(&f, 100.0 * LAMBDA, &PLANS).valid);
    assert!(RayleighSommerfeld.validity(&gaussian(64, LAMBDA / 2.0, 4.0 * LAMBDA), 10.0 * LAMBDA, &PLANS).valid);
}

#[test]
fn fresnel_transfer_is_accurate_for_paraxial_fields_and_fails_for_wide_angles() {
    // Paraxial: w0 = 20 lambda (far-field half angle lambda / (pi w0) = 0.9 deg).
    let wide = gaussian(128, LAMBDA, 20.0 * LAMBDA);
    let z = 100.0 * LAMBDA;
    let fr = FresnelTransfer::new(2);
    assert!(fr.validity(&wide, z, &PLANS).valid, "{}", fr.validity(&wide, z, &PLANS).reason);
    let e = row_error(&fr.propagate(&wide, z, &PLANS).unwrap(), &reference_row(&wide, z));
    assert!(e < 1e-3, "{e:e}");
    // The criterion is the Fresnel result's own error against the exact transfer function: it predicts it.
    let predicted = fresnel_error(&wide, z, &PLANS);
    assert!(predicted < MAX_FRESNEL_ERROR && (e - predicted).abs() < 0.5 * predicted.max(1e-6), "measured {e:e}, predicted {predicted:e}");
    // Non-paraxial: w0 = lambda/2 spreads over +-40 deg; the dropped fourth-order term is large.
    let narrow = gaussian(128, LAMBDA / 4.0, 0.5 * LAMBDA);
    let z = 10.0 * LAMBDA;
    assert!(!fr.validity(&narrow, z, &PLANS).valid, "{}", fr.validity(&narrow, z, &PLANS).reason);
    let e = row_error(&fr.propagate(&narrow, z, &PLANS).unwrap(), &reference_row(&narrow, z));
    // Light this wide leaves even a 2x-padded window within 10 lambda and wraps round: pad 4 for the check.
    let e_asm = row_error(&AngularSpectrum::new(4).propagate(&narrow, z, &PLANS).unwrap(), &reference_row(&narrow, z));
    // The exact method's residual (a few 1e-3) is light beyond ~80 deg leaving even the 4x window; the
    // Fresnel error is two orders of magnitude larger and is the approximation itself.
    assert!(e > 0.2 && e_asm < 1e-2 && e > 50.0 * e_asm, "fresnel {e:e}, asm {e_asm:e}");
}

#[test]
fn reference_sum_reproduces_the_on_axis_field_of_a_circular_aperture() {
    // On axis behind a uniformly lit circular aperture of radius a, the exact Rayleigh-Sommerfeld field is
    // U(z) = exp(ikz) - z / sqrt(z^2 + a^2) exp(ik sqrt(z^2 + a^2)) (e.g. Osterberg & Smith, JOSA 51, 1050, 1961).
    let (n, dx, a) = (200usize, LAMBDA / 5.0, 12.0 * LAMBDA);
    let f = Field::from_fn(Grid::square(n, dx).unwrap(), LAMBDA, |x, y| {
        if x * x + y * y <= a * a { Complex64::new(1.0, 0.0) } else { Complex64::new(0.0, 0.0) }
    })
    .unwrap();
    let k = f.k();
    for z in [20.0 * LAMBDA, 60.0 * LAMBDA] {
        let got = RayleighSommerfeld.at_points(&f, z, &[(0.0, 0.0)], Parallelism::Rayon).unwrap()[0];
        let r = (z * z + a * a).sqrt();
        let want = Complex64::from_polar(1.0, k * z) - Complex64::from_polar(z / r, k * r);
        // The pixelated circle's area and rim differ from the disc by O(dx / a) = 1.7 %.
        assert!((got - want).norm() < 0.05 * want.norm().max(0.5), "z = {z}: {got} vs {want}");
    }
}

#[test]
fn bad_distances_and_fields_are_refused_and_zero_distance_is_the_identity() {
    let f = gaussian(16, LAMBDA, 3.0 * LAMBDA);
    let methods: Vec<Box<dyn Propagator>> = vec![
        Box::new(AngularSpectrum::new(2)),
        Box::new(BandLimitedAngularSpectrum::new(2)),
        Box::new(FresnelTransfer::new(2)),
        Box::new(FresnelImpulse::new(2)),
        Box::new(FresnelSingleFft),
        Box::new(RayleighSommerfeld),
    ];
    let mut bad = f.clone();
    bad.data[[3, 4]] = Complex64::new(f64::NAN, 0.0);
    for m in &methods {
        for z in [-1e-6, f64::NAN, f64::INFINITY] {
            assert!(m.propagate(&f, z, &PLANS).is_err(), "{} accepted z = {z}", m.name());
        }
        let same = m.propagate(&f, 0.0, &PLANS).unwrap();
        assert_eq!(same.data, f.data, "{}: z = 0 is not the identity", m.name());
        let e = m.propagate(&bad, 1e-6, &PLANS).unwrap_err().to_string();
        assert!(e.contains("row 3, column 4"), "{}: {e}", m.name());
    }
    assert!(RayleighSommerfeld.at_points(&f, 0.0, &[(0.0, 0.0)], Parallelism::Rayon).is_err());
    let plane = AngularSpectrumPlane::new(&f, 2, false, &PLANS).unwrap();
    let at0 = plane.line_x(0.0, 0.0, &f.grid.xs()).unwrap();
    let err = at0.iter().zip(f.data.row(8).iter()).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
    assert!(err < 1e-12, "spectrum at z = 0 reproduces the input: {err:e}");
    assert!(AngularSpectrumPlane::new(&bad, 2, false, &PLANS).is_err());
    // 16 samples x pad 2 at lambda: the padded window is 32 lambda; 20 lambda off axis is out of reach.
    let e = plane.line_x(1e-6, 0.0, &[20.0 * LAMBDA]).unwrap_err().to_string();
    assert!(e.contains("output x") && e.contains("pad more"), "{e}");
    assert!(plane.window(1e-6, &[0.0], &[-20.0 * LAMBDA]).is_err());
}

#[test]
fn spectrum_outputs_equal_the_fft_method_on_its_samples() {
    let f = gaussian(64, LAMBDA / 2.0, 3.0 * LAMBDA);
    let z = 12.0 * LAMBDA;
    let full = AngularSpectrum::new(2).propagate(&f, z, &PLANS).unwrap();
    let plane = AngularSpectrumPlane::new(&f, 2, false, &PLANS).unwrap();
    let g = f.grid;
    let peak = full.data.iter().map(|v| v.norm()).fold(0.0, f64::max);
    // Same operations in another order: agreement to rounding, scaled by the number of terms summed.
    let tol = f64::EPSILON * 64.0 * (128.0f64 * 128.0).sqrt() * peak;
    let row = plane.line_x(z, g.y(40), &g.xs()).unwrap();
    let err = row.iter().zip(full.data.row(40).iter()).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
    assert!(err < tol, "line_x {err:e} > {tol:e}");
    let col = plane.line_y(z, g.x(20), &g.ys()).unwrap();
    let err = col.iter().zip(full.data.column(20).iter()).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
    assert!(err < tol, "line_y {err:e} > {tol:e}");
    let (xs, ys) = (&g.xs()[10..30], &g.ys()[25..35]);
    let w = plane.window(z, xs, ys).unwrap();
    let err = w.iter().zip(full.data.slice(ndarray::s![25..35, 10..30]).iter()).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
    assert!(err < tol, "window {err:e} > {tol:e}");
}

#[test]
fn zoomed_outputs_match_rayleigh_sommerfeld_between_samples() {
    // A focal-spot-like task: sample a beam at lambda/4 but evaluate the output every lambda/20.
    let f = gaussian(128, LAMBDA / 4.0, 4.0 * LAMBDA);
    let plane = AngularSpectrumPlane::new(&f, 2, false, &PLANS).unwrap();
    let xs: Vec<f64> = (0..41).map(|i| (i as f64 - 20.0) * LAMBDA / 20.0).collect();
    for z in [5.0 * LAMBDA, 30.0 * LAMBDA] {
        let got = plane.line_x(z, 0.3 * LAMBDA, &xs).unwrap();
        let want = RayleighSommerfeld.line_x(&f, z, 0.3 * LAMBDA, &xs, Parallelism::Rayon).unwrap();
        let err = relative_l2(&got, &want);
        assert!(err < 1e-6, "z = {z}: {err:e}");
        let axis = plane.on_axis(&[z]).unwrap()[0];
        let rs = RayleighSommerfeld.at_points(&f, z, &[(0.0, 0.0)], Parallelism::Rayon).unwrap()[0];
        assert!((axis - rs).norm() < 1e-6 * rs.norm(), "on axis {axis} vs {rs}");
    }
    let m = plane.yz_intensity(&[5.0 * LAMBDA, 10.0 * LAMBDA], 0.0, &xs).unwrap();
    assert_eq!(m.dim(), (2, 41));
    // The beam is symmetric in y about the axis, up to the unpaired edge sample (amplitude exp(-16) ~ 1e-7).
    assert!((m[[1, 10]] - m[[1, 30]]).abs() < 1e-6 * m[[1, 20]]);
}

#[test]
fn fresnel_impulse_and_single_fft_match_the_reference_at_long_distance() {
    // Paraxial beam, z well beyond L dx / lambda for the impulse response and N dx^2 / lambda for one FFT.
    let f = gaussian(64, LAMBDA, 5.0 * LAMBDA);
    let z = 300.0 * LAMBDA;
    let ir = FresnelImpulse::new(2);
    assert!(ir.validity(&f, z, &PLANS).valid, "{}", ir.validity(&f, z, &PLANS).reason);
    let e_ir = row_error(&ir.propagate(&f, z, &PLANS).unwrap(), &reference_row(&f, z));
    assert!(e_ir < 5e-3, "impulse response {e_ir:e}");
    let one = FresnelSingleFft;
    assert!(one.validity(&f, z, &PLANS).valid, "{}", one.validity(&f, z, &PLANS).reason);
    let out = one.propagate(&f, z, &PLANS).unwrap();
    assert!((out.grid.dx - LAMBDA * z / (64.0 * LAMBDA)).abs() < 1e-18);
    let want = RayleighSommerfeld.line_x(&f, z, 0.0, &out.grid.xs(), Parallelism::Rayon).unwrap();
    let e_one = row_error(&out, &want);
    assert!(e_one < 5e-3, "single FFT {e_one:e}");
    // Short distance: the impulse-response chirp aliases, flagged, and the result is wrong.
    let near = 10.0 * LAMBDA;
    assert!(!ir.validity(&f, near, &PLANS).valid);
    let e_near = row_error(&ir.propagate(&f, near, &PLANS).unwrap(), &reference_row(&f, near));
    assert!(e_near > 0.1, "impulse response at short z {e_near:e}");
}

#[test]
fn ideal_circular_lens_focuses_to_the_airy_pattern() {
    // a = 50 lambda, f = 250 lambda: NA = 0.196, Fresnel number a^2 / (lambda f) = 10, so the focal field is
    // the Debye (Airy) pattern I(r) = [2 J1(v) / v]^2, v = k NA r, to O(1 / N_F) (Born & Wolf sec. 8.8).
    let (a, f) = (50.0 * LAMBDA, 250.0 * LAMBDA);
    let k = 2.0 * std::f64::consts::PI / LAMBDA;
    let field = Field::from_fn(Grid::square(256, LAMBDA / 2.0).unwrap(), LAMBDA, |x, y| {
        let r2 = x * x + y * y;
        if r2 <= a * a { Complex64::from_polar(1.0, -k * ((r2 + f * f).sqrt() - f)) } else { Complex64::new(0.0, 0.0) }
    })
    .unwrap();
    let plane = AngularSpectrumPlane::new(&field, 2, false, &PLANS).unwrap();
    let na = a / (a * a + f * f).sqrt();
    let zero = 3.831_705_970_207_512 / (k * na);
    let rs: Vec<f64> = (0..=60).map(|i| i as f64 * 1.5 * zero / 60.0).collect();
    let u = plane.line_x(f, 0.0, &rs).unwrap();
    let i0 = u[0].norm_sqr();
    let mut worst: f64 = 0.0;
    for (r, v) in rs.iter().zip(&u) {
        let x = k * na * r;
        let airy = if x == 0.0 { 1.0 } else { (2.0 * libm::j1(x) / x).powi(2) };
        worst = worst.max((v.norm_sqr() / i0 - airy).abs());
    }
    assert!(worst < 0.02, "largest deviation from the Airy pattern {worst:.4}");
    // The first dark ring is where the Airy pattern puts it (to 2 %).
    let (imin, _) = u.iter().enumerate().take(55).skip(30).min_by(|p, q| p.1.norm_sqr().total_cmp(&q.1.norm_sqr())).unwrap();
    assert!((rs[imin] / zero - 1.0).abs() < 0.02, "first zero at {} vs {zero}", rs[imin]);
}

/// C(t) + i S(t) = integral_0^t exp(i pi s^2 / 2) ds, by composite Simpson (10^4 panels per unit of t).
fn fresnel_cs(t: f64) -> Complex64 {
    let n = ((t.abs() * 10_000.0).ceil() as usize).max(2) * 2;
    let h = t / n as f64;
    let g = |s: f64| Complex64::from_polar(1.0, std::f64::consts::PI * s * s / 2.0);
    let mut acc = g(0.0) + g(t);
    for i in 1..n {
        acc += g(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    acc * h / 3.0
}

#[test]
fn square_aperture_matches_the_fresnel_integrals() {
    // Plane wave through a square of half width a at Fresnel number a^2 / (lambda z) = 1: the Fresnel
    // diffraction integral separates into Fresnel integrals (Goodman sec. 4.5.1):
    // U(x, 0, z) = exp(ikz) / (2i) F(x) F(0), F(x) = [C + iS](sqrt(2/(lambda z)) (a - x)) - [C + iS](sqrt(2/(lambda z)) (-a - x)).
    let (a, dx) = (20.0 * LAMBDA, LAMBDA / 2.0);
    let z = a * a / LAMBDA;
    // Edge samples weighted by the fraction of their cell inside the square (area and centroid exact).
    let cover = |x: f64| ((a - x.abs()) / dx + 0.5).clamp(0.0, 1.0);
    let field = Field::from_fn(Grid::square(160, dx).unwrap(), LAMBDA, |x, y| Complex64::new(cover(x) * cover(y), 0.0)).unwrap();
    let k = field.k();
    let s = (2.0 / (LAMBDA * z)).sqrt();
    let big_f = |x: f64| fresnel_cs(s * (a - x)) - fresnel_cs(s * (-a - x));
    // At z = 400 lambda > L dx / lambda = 80 lambda the impulse-response form is the sampled one.
    let ir = FresnelImpulse::new(2);
    // (Both report the Fresnel approximation itself as 16 % off the exact field for this sharp edge; here
    // the comparison is with the Fresnel integrals, i.e. within the approximation.)
    assert!(FresnelTransfer::new(2).validity(&field, z, &PLANS).reason.contains("exceeds the chirp-sampling limit"));
    assert!(ir.validity(&field, z, &PLANS).reason.contains(">= the chirp-sampling limit"));
    let out = ir.propagate(&field, z, &PLANS).unwrap();
    let g = out.grid;
    let idx: Vec<usize> = (0..g.nx).filter(|&i| g.x(i).abs() <= 1.5 * a).collect();
    let xs: Vec<f64> = idx.iter().map(|&i| g.x(i)).collect();
    let want: Vec<Complex64> =
        xs.iter().map(|&x| Complex64::from_polar(1.0, k * z) / Complex64::new(0.0, 2.0) * big_f(x) * big_f(0.0)).collect();
    // The impulse response computes the same approximation: it must agree closely.
    let got: Vec<Complex64> = idx.iter().map(|&i| out.data[[g.ny / 2, i]]).collect();
    let err = relative_l2(&got, &want);
    // Measured 1.0e-3: what is left is the sampling of the edge (coverage weights at lambda / 2).
    assert!(err < 5e-3, "Fresnel impulse response against the Fresnel integrals: {err:e}");
}

#[test]
fn stepped_yz_field_equals_the_direct_line_cuts() {
    // The recurrence H(z + dz) = H(z) exp(i kz dz) against the transfer function evaluated afresh per z, over
    // more than one resynchronisation period (128 steps), for the exact and the band-limited spectrum, on and
    // off the line x = 0. The aperture is off centre and its field ramped, so the mirror columns that are
    // stepped as one have unequal amplitudes.
    let f = Field::from_fn(Grid::square(48, LAMBDA / 2.0).unwrap(), LAMBDA, |x, y| {
        let inside = (x - 1.1 * LAMBDA).abs() <= 6.0 * LAMBDA && (y + 0.6 * LAMBDA).abs() <= 4.0 * LAMBDA;
        if inside { Complex64::from_polar(1.0 + 0.1 * x / LAMBDA, 0.3 * y / LAMBDA) } else { Complex64::new(0.0, 0.0) }
    })
    .unwrap();
    let ys: Vec<f64> = (0..15).map(|i| (i as f64 - 7.0) * LAMBDA * 0.7).collect();
    for band_limited in [false, true] {
        let plane = AngularSpectrumPlane::new(&f, 2, band_limited, &PLANS).unwrap();
        let (z0, dz, nz) = (3.0 * LAMBDA, 0.37 * LAMBDA, 140);
        for x in [0.4 * LAMBDA, 0.0] {
            let m = plane.yz_field(z0, dz, nz, x, &ys).unwrap();
            let peak = m.iter().map(|v| v.norm()).fold(0.0, f64::max);
            // Rounding: up to 128 complex multiplications per step chain plus sums of ~10^4 terms.
            let tol = 1e-12 * peak;
            for i in [0, 1, 31, 32, 33, 127, 128, 129, 139] {
                let want = plane.line_y(z0 + dz * i as f64, x, &ys).unwrap();
                let err = m.row(i).iter().zip(&want).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
                assert!(err < tol, "band_limited {band_limited}, x {x:e}, step {i}: {err:e} > {tol:e}");
            }
        }
    }
    let plane = AngularSpectrumPlane::new(&f, 2, false, &PLANS).unwrap();
    assert!(plane.yz_field(LAMBDA, f64::NAN, 3, 0.0, &[0.0]).is_err());
    assert!(plane.yz_field(LAMBDA, 1e-6, 3, 0.0, &[1.0]).is_err(), "y beyond the padded window");

    // Along a moving line (a chief ray): each row against the line cut at that z's shifted point, for a slope
    // along x (the mirror columns stepped apart), along y only (still paired) and both; a zero slope gives
    // yz_field's bits.
    for band_limited in [false, true] {
        let plane = AngularSpectrumPlane::new(&f, 2, band_limited, &PLANS).unwrap();
        let (z0, dz, nz) = (3.0 * LAMBDA, 0.05 * LAMBDA, 140);
        for slope in [(0.3, 0.0), (0.0, -0.2), (0.25, 0.15)] {
            let x = -0.3 * LAMBDA;
            let m = plane.yz_field_along(z0, dz, nz, x, slope, &ys).unwrap();
            let peak = m.iter().map(|v| v.norm()).fold(0.0, f64::max);
            let tol = 1e-12 * peak;
            for i in [0, 1, 127, 128, 129, 139] {
                let z = z0 + dz * i as f64;
                let shifted: Vec<f64> = ys.iter().map(|y| y + slope.1 * z).collect();
                let want = plane.line_y(z, x + slope.0 * z, &shifted).unwrap();
                let err = m.row(i).iter().zip(&want).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
                assert!(err < tol, "band_limited {band_limited}, slope {slope:?}, step {i}: {err:e} > {tol:e}");
            }
        }
        assert_eq!(
            plane.yz_field_along(z0, dz, nz, 0.4 * LAMBDA, (0.0, 0.0), &ys).unwrap(),
            plane.yz_field(z0, dz, nz, 0.4 * LAMBDA, &ys).unwrap()
        );
    }
    assert!(plane.yz_field_along(LAMBDA, 1e-6, 3, 0.0, (f64::NAN, 0.0), &[0.0]).is_err());
    assert!(plane.yz_field_along(LAMBDA, 1e-3, 3, 0.0, (1.0, 0.0), &[0.0]).is_err(), "the line leaves the padded window");
}

#[test]
fn a_carrier_is_the_tilted_field_sampled() {
    // A smooth beam tilted by a whole number of frequency bins: sampling the tilt shifts its spectrum by those
    // bins, so the carrier (a relabelling of the untilted spectrum) must give the same field anywhere, to
    // rounding. Its window follows the chief ray: a point far along it is served with the carrier and refused
    // without.
    let g = Grid::square(128, LAMBDA / 4.0).unwrap();
    let df = 1.0 / (128.0 * g.dx);
    let (sx, sy) = (8.0 * df * LAMBDA, -4.0 * df * LAMBDA);
    let beam = |x: f64, y: f64| Complex64::from_polar((-(x * x + y * y) / (3.0 * LAMBDA).powi(2)).exp(), 0.2 * x / LAMBDA);
    let plain = Field::from_fn(g, LAMBDA, beam).unwrap();
    let k = 2.0 * std::f64::consts::PI / LAMBDA;
    let tilted = Field::from_fn(g, LAMBDA, |x, y| beam(x, y) * Complex64::from_polar(1.0, k * (sx * x + sy * y))).unwrap();
    let carried = AngularSpectrumPlane::new(&plain, 2, false, &PLANS).unwrap().with_carrier((sx, sy)).unwrap();
    let sampled = AngularSpectrumPlane::new(&tilted, 2, false, &PLANS).unwrap();
    let z = 20.0 * LAMBDA;
    let c = (1.0 - sx * sx - sy * sy).sqrt();
    let (x0, y0) = (z * sx / c, z * sy / c);
    let xs: Vec<f64> = (0..9).map(|i| x0 + (i as f64 - 4.0) * 0.7 * LAMBDA).collect();
    let ys: Vec<f64> = (0..7).map(|i| y0 + (i as f64 - 3.0) * 0.9 * LAMBDA).collect();
    let (a, b) = (carried.window(z, &xs, &ys).unwrap(), sampled.window(z, &xs, &ys).unwrap());
    let peak = b.iter().map(|v| v.norm()).fold(0.0, f64::max);
    let err = a.iter().zip(&b).map(|(p, q)| (p - q).norm()).fold(0.0, f64::max);
    assert!(err < 1e-11 * peak, "window: {err:e} of {peak:e}");
    let (a, b) = (
        carried.yz_field_along(z, LAMBDA, 5, 0.0, (sx / c, sy / c), &[0.0, LAMBDA]).unwrap(),
        sampled.yz_field_along(z, LAMBDA, 5, 0.0, (sx / c, sy / c), &[0.0, LAMBDA]).unwrap(),
    );
    let err = a.iter().zip(&b).map(|(p, q)| (p - q).norm()).fold(0.0, f64::max);
    assert!(err < 1e-11 * peak, "chief-ray scan: {err:e} of {peak:e}");
    // 200 wavelengths along the chief ray its point is 52 wavelengths off axis, beyond the 32-wavelength window.
    let far = 200.0 * LAMBDA;
    assert!(carried.line_x(far, far * sy / c, &[far * sx / c]).is_ok());
    assert!(sampled.line_x(far, far * sy / c, &[far * sx / c]).is_err());
    // Refused: a second carrier, a band-limited plane, a sine of 1.
    assert!(carried.clone().with_carrier((0.1, 0.0)).is_err());
    assert!(AngularSpectrumPlane::new(&plain, 2, true, &PLANS).unwrap().with_carrier((0.1, 0.0)).is_err());
    assert!(AngularSpectrumPlane::new(&plain, 2, false, &PLANS).unwrap().with_carrier((1.0, 0.0)).is_err());
}

#[test]
fn cropping_the_spectrum_keeps_the_light_that_reaches_the_window() {
    // A tilted beam plus a wide-angle one: cropped to the band of the first, the window the first lands on
    // is unchanged to the second's leakage, and the dropped power is the second's share.
    // 64 lambda wide, so the envelope is exp(-28) at the edge (a truncated tail would spread both spectra).
    let n = 256;
    let dx = LAMBDA / 4.0;
    let w0 = 6.0 * LAMBDA;
    let (s1, s2) = (0.05, 0.6);
    let k = 2.0 * std::f64::consts::PI / LAMBDA;
    let g = Grid::square(n, dx).unwrap();
    let f = Field::from_fn(g, LAMBDA, |x, y| {
        let env = (-(x * x + y * y) / (w0 * w0)).exp();
        Complex64::from_polar(env, k * s1 * x) + Complex64::from_polar(env, k * s2 * x)
    })
    .unwrap();
    // Pad 2 (a 128 lambda window): the wide beam, 60 lambda off axis at z, must not wrap onto the first.
    let full = AngularSpectrumPlane::new(&f, 2, false, &PLANS).unwrap();
    let mut cropped = full.clone();
    let dropped = cropped.crop(0.3 / LAMBDA);
    assert!((dropped - 0.5).abs() < 1e-6, "{dropped}");
    let z = 80.0 * LAMBDA;
    let xs: Vec<f64> = (0..21).map(|i| s1 * z + (i as f64 - 10.0) * LAMBDA).collect();
    let a = full.line_x(z, 0.0, &xs).unwrap();
    let b = cropped.line_x(z, 0.0, &xs).unwrap();
    // The wide beam is centred 60 lambda off axis at this z, 46 lambda (six beam radii) beyond the cut.
    let num: f64 = a.iter().zip(&b).map(|(p, q)| (p - q).norm_sqr()).sum();
    let den: f64 = a.iter().map(|p| p.norm_sqr()).sum();
    assert!((num / den).sqrt() < 1e-6, "{:e}", (num / den).sqrt());
    assert!((cropped.power() / full.power() - 0.5).abs() < 1e-6);
}

#[test]
fn one_plans_object_plans_each_shape_once_and_the_parallelism_does_not_change_the_bits() {
    let f = gaussian(64, LAMBDA / 2.0, 3.0 * LAMBDA);
    let z = 8.0 * LAMBDA;
    let (seq, par) = (Plans::new(Parallelism::Sequential), Plans::new(Parallelism::Rayon));
    let methods: Vec<Box<dyn Propagator>> = vec![
        Box::new(AngularSpectrum::new(2)),
        Box::new(BandLimitedAngularSpectrum::new(2)),
        Box::new(FresnelTransfer::new(2)),
        Box::new(FresnelImpulse::new(2)),
        Box::new(FresnelSingleFft),
    ];
    for m in &methods {
        let (a, b) = (m.propagate(&f, z, &seq).unwrap(), m.propagate(&f, z, &par).unwrap());
        assert_eq!(a.data, b.data, "{}", m.name());
        assert_eq!(m.validity(&f, z, &seq), m.validity(&f, z, &par), "{}", m.name());
    }
    // Every padded method shares the 128 x 128 plan; the single-FFT form and the validity checks the 64 x 64.
    assert_eq!(seq.shapes(), vec![(128, 128), (64, 64)], "{seq:?}");
    let xs: Vec<f64> = (0..21).map(|i| (i as f64 - 10.0) * 0.2 * LAMBDA).collect();
    let (ps, pp) = (AngularSpectrumPlane::new(&f, 2, false, &seq).unwrap(), AngularSpectrumPlane::new(&f, 2, false, &par).unwrap());
    assert_eq!(ps.parallelism(), Parallelism::Sequential);
    assert_eq!(ps.line_x(z, 0.0, &xs).unwrap(), pp.line_x(z, 0.0, &xs).unwrap());
    assert_eq!(ps.line_y(z, 0.0, &xs).unwrap(), pp.line_y(z, 0.0, &xs).unwrap());
    assert_eq!(ps.window(z, &xs, &xs).unwrap(), pp.window(z, &xs, &xs).unwrap());
    assert_eq!(ps.yz_field(z, LAMBDA, 5, 0.0, &xs).unwrap(), pp.yz_field(z, LAMBDA, 5, 0.0, &xs).unwrap());
    let rs = |p| RayleighSommerfeld.line_x(&f, z, 0.0, &xs, p).unwrap();
    assert_eq!(rs(Parallelism::Sequential), rs(Parallelism::Rayon));
    assert_eq!(seq.shapes().len(), 2, "the planes reused the padded plan");
}

#[test]
fn the_folded_on_axis_sum_equals_the_direct_sum_for_an_asymmetric_field() {
    // A field with no mirror symmetry (a tilted, off-centre, amplitude-ramped beam), on square grids of odd
    // and even size and on one of 64 x 65 samples of equal pitch (all folded across the diagonal too), and on
    // grids of unequal pitch or half-sizes (quadrant fold only).
    let beam = |x: f64, y: f64| {
        let (u, v) = (x - 1.3 * LAMBDA, y + 0.4 * LAMBDA);
        Complex64::from_polar(
            (1.0 + 0.3 * x / LAMBDA) * (-(u * u + 2.0 * v * v) / (16.0 * LAMBDA * LAMBDA)).exp(),
            0.7 * x / LAMBDA - 0.2 * y / LAMBDA,
        )
    };
    let grids = [
        Grid::square(64, LAMBDA / 3.0),
        Grid::square(63, LAMBDA / 3.0),
        Grid::new(64, 65, LAMBDA / 3.0, LAMBDA / 3.0),
        Grid::new(60, 45, LAMBDA / 3.0, LAMBDA / 2.5),
        Grid::new(60, 60, LAMBDA / 3.0, LAMBDA / 2.5),
    ];
    let zs = [5.0 * LAMBDA, 40.0 * LAMBDA];
    for grid in grids {
        let f = Field::from_fn(grid.unwrap(), LAMBDA, beam).unwrap();
        let got = RayleighSommerfeld.on_axis(&f, &zs, Parallelism::Sequential).unwrap();
        for (&z, &got) in zs.iter().zip(&got) {
            let want = RayleighSommerfeld.at_points(&f, z, &[(0.0, 0.0)], Parallelism::Sequential).unwrap()[0];
            assert!((got - want).norm() <= 1e-13 * want.norm(), "{:?} z = {z}: {got} vs {want}", f.grid.shape());
        }
        assert_eq!(RayleighSommerfeld.on_axis(&f, &zs, Parallelism::Rayon).unwrap(), got, "the same bits on any thread count");
    }
    let f = gaussian(16, LAMBDA / 2.0, 2.0 * LAMBDA);
    assert!(RayleighSommerfeld.on_axis(&f, &[LAMBDA, 0.0], Parallelism::Sequential).is_err(), "z = 0 is refused");
}
