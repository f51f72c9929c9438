//! The tables, the kernels and the reference against each other.

use super::*;
use crate::scene::{Layer, Scene};
use crate::system::System;
use rand::{Rng, SeedableRng, rngs::StdRng};

fn system(nx: usize, ny: usize, d: &str, p: &str, m: [usize; 2], gap: &str) -> System {
    let text = format!(
        "[display]\npixel_pitch = \"{d}\"\nresolution = [{nx}, {ny}]\n[lens_array]\npitch = \"{p}\"\ncount = [{}, {}]\nfocal_length = \"5.8mm\"\ndesign_wavelength = \"547nm\"\naperture = \"square\"\n[layout]\ngap = \"{gap}\"\n[eye]\nrelief = \"20mm\"\npupil_diameter = \"4mm\"\n",
        m[0], m[1]
    );
    System::from_toml(&text, "t.toml".as_ref()).unwrap()
}

/// Random sparse layers (about a third of the voxels lit) at random depths on both sides of the array.
fn scene(sys: &System, n: usize, rng: &mut StdRng) -> Scene {
    let layers = (0..n)
        .map(|i| {
            let z: f64 = if rng.r#gen::<f64>() < 0.8 { -rng.gen_range(5e-3..300e-3) } else { rng.gen_range(2e-3..15e-3) };
            let (w, h) = (rng.gen_range(40..160), rng.gen_range(40..160));
            // Half the layers at the automatic pitch (a pixel step is a voxel step: contiguous runs).
            let scale = if rng.r#gen::<bool>() { 1.0 } else { rng.gen_range(0.7..1.4) };
            let pitch = sys.pixel_pitch * z.abs() / sys.gap * scale;
            let rgb = (0..w * h)
                .map(|_| if rng.r#gen::<f64>() < 0.35 { [rng.r#gen(), rng.r#gen(), 1 + rng.r#gen::<u8>() / 2] } else { [0, 0, 0] })
                .collect();
            Layer::new(z, pitch, w, h, rgb, format!("layer{i}")).unwrap()
        })
        .collect();
    Scene::new(layers, sys).unwrap()
}

fn render3(sys: &System, sc: &Scene, cal: &Calibration) -> (Vec<u8>, Vec<u8>, Option<Vec<u8>>) {
    let n = sys.resolution[0] * sys.resolution[1] * 3;
    let (mut a, mut b) = (vec![7u8; n], vec![9u8; n]);
    let lut = Lut::build(sys, &sc.layers, cal).unwrap();
    lut.render(sc, &mut a).unwrap();
    let mut seq = vec![3u8; n];
    Lut::build_with(sys, &sc.layers, cal, Parallelism::Sequential).unwrap().render_with(sc, &mut seq, Parallelism::Sequential).unwrap();
    assert!(seq == a, "the full table on one thread differs from the pool's render");
    render_viewpoint(sys, sc, cal, &mut b).unwrap();
    let c = SeparableLut::build(sys, &sc.layers, cal).ok().map(|t| {
        let mut c = vec![5u8; n];
        t.render(sc, &mut c).unwrap();
        c
    });
    (a, b, c)
}

#[test]
fn look_up_tables_equal_the_viewpoint_reference_pixel_for_pixel() {
    let mut rng = StdRng::seed_from_u64(2024);
    // The paper's panel; odd sizes with a fractional lens/pixel ratio; an array smaller than the panel
    // (pixels outside stay black); one lens; a panel smaller than the array; wide panels, whose blocks have
    // fewer rows (3 and 1), the last of them short.
    let cases = [
        system(400, 400, "4.6um", "460um", [4, 4], "5mm"),
        system(123, 77, "4.6um", "61.3um", [5, 3], "5.74mm"),
        system(101, 99, "5um", "100um", [3, 2], "5mm"),
        system(64, 48, "4.6um", "460um", [1, 1], "5mm"),
        system(90, 90, "4.6um", "230um", [3, 3], "5mm"),
        system(1100, 31, "4.6um", "230um", [22, 1], "5mm"),
        system(4100, 9, "4.6um", "460um", [41, 1], "5mm"),
    ];
    assert_eq!([400, 1100, 1920, 4100].map(tables::block_rows), [8, 3, 2, 1], "rows per block");
    for (k, sys) in cases.iter().enumerate() {
        for cal in [
            Calibration::default(),
            Calibration { shift: (3.3e-6, -7.1e-6), ..Calibration::default() },
            Calibration {
                shift: (-2e-6, 1e-6),
                lens_offsets: (0..sys.lens_count[0] * sys.lens_count[1]).map(|i| (i as f64 * 1e-7, -(i as f64) * 2e-7)).collect(),
                ..Calibration::default()
            },
            Calibration { rotation: 0.01, shift: (1e-6, 0.0), ..Calibration::default() },
        ] {
            let sc = scene(sys, rng.gen_range(1..9), &mut rng);
            let (full, reference, sep) = render3(sys, &sc, &cal);
            let diff = full.chunks(3).zip(reference.chunks(3)).filter(|(a, b)| a != b).count();
            assert_eq!(diff, 0, "case {k}, {cal:?}: {diff} pixels differ from the reference");
            assert!(full.iter().any(|&v| v != 0), "case {k}: nothing lit, the test would be vacuous");
            match sep {
                Some(s) => assert!(s == full, "case {k}, {cal:?}: the separable table differs"),
                None => assert!(cal.rotation != 0.0, "the separable table refused an unrotated array"),
            }
            // Every kernel this CPU runs, on the pool or the caller's thread, gives the same bytes.
            if let Ok(t) = SeparableLut::build(sys, &sc.layers, &cal) {
                for kern in Kernel::available() {
                    for par in [Parallelism::Rayon, Parallelism::Sequential] {
                        let mut other = vec![3u8; full.len()];
                        t.render_kernel(&sc, &mut other, par, kern).unwrap();
                        assert!(other == full, "case {k}: the {kern:?} kernel ({par:?}) differs");
                    }
                }
            }
        }
    }
}

/// A frame that failed, for the scripted timings.
fn failed_frame() -> crate::error::Error {
    crate::error::Error::Invalid { field: "frame".into(), expected: "a frame".into(), got: "a failure".into() }
}

/// The choice's rule on scripted timings (a clock that advances by the frames' own times): a kernel whose first
/// frame was slowed by the machine is timed again before any is left out, and still wins; a slow kernel is
/// left out after the full rounds; the budget stops the rounds, but never the first.
#[test]
fn the_choice_survives_one_slowed_frame_and_drops_slow_kernels() {
    use std::cell::{Cell, RefCell};
    // Kernel 1 is the fastest (0.8 ms), but its first frame took 2.0 ms.
    let true_s = [0.9e-3, 0.8e-3, 1.2e-3, 3.0e-3];
    let clock = Cell::new(0.0);
    let calls = RefCell::new(vec![0usize; 4]);
    let frame = |k: usize| {
        let mut c = calls.borrow_mut();
        c[k] += 1;
        let t = if k == 1 && c[k] == 1 { 2.0e-3 } else { true_s[k] };
        clock.set(clock.get() + t);
        Ok(t)
    };
    let (i, median, rounds, times) = tables::choose_by(4, frame, || clock.get()).unwrap();
    assert_eq!(times.iter().map(Vec::len).collect::<Vec<_>>(), [CHOICE_ROUNDS, CHOICE_ROUNDS, FULL_ROUNDS, FULL_ROUNDS]);
    assert_eq!(i, 1, "the fastest kernel is chosen despite its slowed first frame: {median:?}");
    assert_eq!(rounds, CHOICE_ROUNDS);
    let c = calls.borrow().clone();
    assert_eq!(c[..2], [CHOICE_ROUNDS, CHOICE_ROUNDS], "the contenders are timed every round");
    assert_eq!(c[2..], [FULL_ROUNDS, FULL_ROUNDS], "the kernels beyond CONTENDER x the fastest are left out after the full rounds");
    assert!((median[1] - 0.8e-3).abs() < 1e-12 && (median[3] - 3.0e-3).abs() < 1e-12, "{median:?}");
    // A frame longer than the budget: one round, every kernel timed once.
    let long = Cell::new(0.0);
    let (_, _, rounds, times) = tables::choose_by(
        3,
        |_| {
            long.set(long.get() + CHOICE_BUDGET_S);
            Ok(CHOICE_BUDGET_S)
        },
        || long.get(),
    )
    .unwrap();
    assert_eq!((rounds, times), (1, vec![vec![CHOICE_BUDGET_S]; 3]));
    // A failed frame is the choice's error.
    assert!(tables::choose_by(2, |k| if k == 1 { Err(failed_frame()) } else { Ok(1.0) }, || 0.0).is_err());
}

/// A re-check's rule on scripted timings: a first choice timed in a busy phase (kernel 0, at 1.0 ms, while
/// kernel 1 took 1.5 ms in all nine rounds) gives way to kernel 1 (0.7 ms later) at the third re-check, when the
/// re-checks' own timings rank the kernels; a kernel outside the band is never timed again; a kernel faster by
/// less than `SWITCH_MARGIN` does not displace the one in use, and one faster by more does.
#[test]
fn re_checks_correct_a_choice_timed_while_the_machine_was_busy() {
    let mut times = tables::Timings { choice: vec![vec![1.0e-3; 9], vec![1.5e-3; 9], vec![5.0e-3; 2]], later: Vec::new() };
    let band = [true, true, false];
    let later = [1.0e-3, 0.7e-3, 2.0e-3];
    let (mut picks, mut in_use) = (Vec::new(), 0);
    for _ in 0..4 {
        in_use = tables::recheck_by(&mut times, &band, in_use, |k| Ok(later[k])).unwrap();
        picks.push(in_use);
    }
    // Kernel 1's median: over its 9 + 1 and 9 + 2 frames 1.5 ms, then over the re-checks' alone 0.7 ms.
    assert_eq!(picks, [0, 0, 1, 1]);
    assert_eq!((times.choice[2].len(), times.later[2].len()), (2, 0), "outside the band, not timed again");
    assert!(tables::recheck_by(&mut times, &band, 0, |_| Err(failed_frame())).is_err());
    // The margin: kernel 1 at 0.95 ms (5 % faster) stays out; at 0.8 ms (20 % faster) it comes in.
    for (k1, want) in [(0.95e-3, 0), (0.8e-3, 1)] {
        let mut t = tables::Timings { choice: vec![vec![1.0e-3; 2], vec![k1; 2]], later: Vec::new() };
        let timed = [1.0e-3, k1];
        let picks: Vec<usize> = (0..3).map(|_| tables::recheck_by(&mut t, &[true, true], 0, |k| Ok(timed[k])).unwrap()).collect();
        assert_eq!(picks, [want; 3], "kernel 1 at {k1} s");
    }
}

/// Re-checks run at frames 64, 128, ... after the choice, and every frame, re-checked or not, is the frame.
#[test]
fn a_plan_re_checks_its_kernel_at_powers_of_two_and_keeps_the_bytes() {
    let sys = system(90, 90, "4.6um", "230um", [3, 3], "5mm");
    let mut rng = StdRng::seed_from_u64(11);
    let sc = scene(&sys, 4, &mut rng);
    let sep = SeparableLut::build(&sys, &sc.layers, &Calibration::default()).unwrap();
    assert_eq!((sep.kernel_in_use(), sep.rechecks()), (None, 0));
    let mut want = vec![0u8; 90 * 90 * 3];
    Lut::build(&sys, &sc.layers, &Calibration::default()).unwrap().render(&sc, &mut want).unwrap();
    let mut out = vec![1u8; want.len()];
    sep.render(&sc, &mut out).unwrap();
    let first = sep.kernel_choice().unwrap().kernel;
    assert_eq!(sep.kernel_in_use(), Some(first));
    for n in 1..=300u64 {
        out.fill(1);
        sep.render_with(&sc, &mut out, if n % 2 == 0 { Parallelism::Rayon } else { Parallelism::Sequential }).unwrap();
        assert!(out == want, "frame {n}");
        assert_eq!(sep.rechecks(), [64u64, 128, 256].iter().filter(|&&k| k <= n).count(), "frame {n}");
    }
    assert!(Kernel::available().contains(&sep.kernel_in_use().unwrap()));
    assert_eq!(sep.kernel_choice().unwrap().kernel, first, "the first choice is kept as it was");
}

/// The first frame chooses the kernel by timing every one the CPU runs: the choice is the fastest of its
/// timings, it is kept for later frames, and the first frame's bytes are every kernel's.
#[test]
fn the_first_frame_chooses_the_fastest_kernel_and_keeps_it() {
    let sys = system(400, 400, "4.6um", "460um", [4, 4], "5mm");
    let mut rng = StdRng::seed_from_u64(3);
    let sc = scene(&sys, 8, &mut rng);
    let sep = SeparableLut::build(&sys, &sc.layers, &Calibration::default()).unwrap();
    assert!(sep.kernel_choice().is_none());
    let mut first = vec![7u8; 400 * 400 * 3];
    sep.render(&sc, &mut first).unwrap();
    let c = sep.kernel_choice().expect("chosen on the first frame").clone();
    eprintln!("kernel choice: {c:?}");
    assert_eq!(c.frame_s.iter().map(|(k, _)| *k).collect::<Vec<_>>(), Kernel::available());
    assert!(c.rounds >= 1 && c.frame_s.iter().all(|(_, t)| t.is_finite() && *t > 0.0), "{c:?}");
    let fastest = c.frame_s.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0;
    assert_eq!(c.kernel, fastest);
    let mut want = vec![0u8; first.len()];
    Lut::build(&sys, &sc.layers, &Calibration::default()).unwrap().render(&sc, &mut want).unwrap();
    assert!(first == want, "the timed first frame is the frame");
    let mut again = vec![9u8; first.len()];
    sep.render_with(&sc, &mut again, Parallelism::Sequential).unwrap();
    assert!(again == want);
    assert_eq!(sep.kernel_choice(), Some(&c), "chosen once");
    assert_eq!(sep.kernel_in_use(), Some(c.kernel), "no re-check before frame 64");
    // A scene the plan was not built for is refused before any timing.
    let fresh = SeparableLut::build(&sys, &sc.layers, &Calibration::default()).unwrap();
    assert!(fresh.render(&scene(&sys, 3, &mut rng), &mut again).is_err() && fresh.kernel_choice().is_none());
}

#[test]
fn every_blend_kernel_equals_the_plain_loop_on_seeded_runs() {
    // Lengths around the 8- and 16-lane steps and their tails, voxels black about a third of the time.
    let mut rng = StdRng::seed_from_u64(7);
    let isas: Vec<_> = kernel::supported().into_iter().filter(|i| !i.composites()).collect();
    // Kernels this CPU lacks are not tested here: say which were.
    eprintln!("blend kernels tested: {:?}", isas.iter().map(|i| i.name()).collect::<Vec<_>>());
    for n in (0..70).chain([100, 255, 256, 257]) {
        for _ in 0..20 {
            let src: Vec<u32> = (0..n).map(|_| if rng.gen_bool(0.35) { 0 } else { rng.gen_range(1..1 << 24) }).collect();
            let start: Vec<u32> = (0..n).map(|_| rng.gen_range(0..1 << 24)).collect();
            let mut want = start.clone();
            for (d, &v) in want.iter_mut().zip(&src) {
                if v != 0 {
                    *d = v;
                }
            }
            for &isa in &isas {
                // A guard voxel either side must survive: no lane outside the run is written.
                let mut dst = [vec![u32::MAX], start.clone(), vec![u32::MAX]].concat();
                kernel::blend(isa, &mut dst[1..n + 1], &src);
                assert_eq!(dst[1..n + 1], want[..], "{isa:?}, n = {n}");
                assert_eq!((dst[0], dst[n + 1]), (u32::MAX, u32::MAX), "{isa:?}, n = {n}: wrote outside the run");
            }
        }
    }
}

#[test]
fn near_layers_hide_far_ones_black_is_transparent_and_empty_is_black() {
    let sys = system(40, 40, "4.6um", "92um", [2, 2], "5mm");
    let lit = |z: f64, colour: [u8; 3], name: &str| Layer::new(z, 20e-6, 200, 200, vec![colour; 200 * 200], name).unwrap();
    let black = |z: f64| Layer::new(z, 20e-6, 200, 200, vec![[0, 0, 0]; 200 * 200], "black").unwrap();
    let n = 40 * 40 * 3;
    let run = |layers: Vec<Layer>| {
        let sc = Scene::new(layers, &sys).unwrap();
        let mut out = vec![1u8; n];
        Lut::build(&sys, &sc.layers, &Calibration::default()).unwrap().render(&sc, &mut out).unwrap();
        out
    };
    // The layer nearer the eye (z = -10 mm) wins over the farther one (z = -40 mm), in either file order.
    for layers in [
        vec![lit(-10e-3, [200, 0, 0], "near"), lit(-40e-3, [0, 0, 200], "far")],
        vec![lit(-40e-3, [0, 0, 200], "far"), lit(-10e-3, [200, 0, 0], "near")],
    ] {
        assert!(run(layers).chunks(3).all(|p| p == [200, 0, 0]));
    }
    // A black near layer is transparent.
    assert!(run(vec![black(-10e-3), lit(-40e-3, [0, 0, 200], "far")]).chunks(3).all(|p| p == [0, 0, 200]));
    // An all-black scene renders black.
    assert!(run(vec![black(-10e-3), black(-40e-3)]).iter().all(|&v| v == 0));
}

#[test]
fn tables_refuse_a_scene_they_were_not_built_for_and_report_their_size() {
    let sys = system(400, 400, "4.6um", "460um", [4, 4], "5mm");
    let mut rng = StdRng::seed_from_u64(1);
    let sc = scene(&sys, 8, &mut rng);
    let lut = Lut::build(&sys, &sc.layers, &Calibration::default()).unwrap();
    assert_eq!(lut.bytes() as u64, sys.lut_bytes(8));
    let sep = SeparableLut::build(&sys, &sc.layers, &Calibration::default()).unwrap();
    assert!(sep.bytes() * 10 < lut.bytes(), "{} vs {}", sep.bytes(), lut.bytes());
    let other = scene(&sys, 8, &mut rng);
    let mut out = vec![0u8; 400 * 400 * 3];
    assert!(lut.render(&other, &mut out).unwrap_err().to_string().starts_with("scene:"));
    assert!(sep.render(&sc, &mut out[..10]).unwrap_err().to_string().starts_with("output:"));
    let bad = Calibration { lens_offsets: vec![(0.0, 0.0); 3], ..Calibration::default() };
    assert!(Lut::build(&sys, &sc.layers, &bad).unwrap_err().to_string().starts_with("calibration.lens_offsets:"));
}

#[test]
fn every_composite_kernel_equals_the_front_to_back_search_on_seeded_runs() {
    // 0 to 9 layers, lengths around the 16-pixel step (the overlapped last step) and below it, voxels black
    // about half the time so that deep layers show through.
    let mut rng = StdRng::seed_from_u64(11);
    let isas: Vec<_> = kernel::supported().into_iter().filter(|i| i.composites()).collect();
    eprintln!("composite kernels tested: {:?}", isas.iter().map(|i| i.name()).collect::<Vec<_>>());
    assert!(!isas.is_empty(), "the portable composite kernel runs everywhere");
    for n in (0..70).chain([100, 255, 256, 257]) {
        for layers in 0..10 {
            let srcs: Vec<Vec<u32>> =
                (0..layers).map(|_| (0..n).map(|_| if rng.gen_bool(0.5) { 0 } else { rng.gen_range(1..1 << 24) }).collect()).collect();
            let want: Vec<u32> = (0..n).map(|i| srcs.iter().map(|s| s[i]).find(|&v| v != 0).unwrap_or(0)).collect();
            let views: Vec<&[u32]> = srcs.iter().map(|s| &s[..]).collect();
            for &isa in &isas {
                let mut dst = vec![u32::MAX; n + 2];
                kernel::composite_with(isa, &mut dst[1..n + 1], &views);
                assert_eq!(dst[1..n + 1], want[..], "{isa:?}, n = {n}, {layers} layers");
                assert_eq!((dst[0], dst[n + 1]), (u32::MAX, u32::MAX), "{isa:?}, n = {n}: wrote outside the run");
            }
        }
    }
}

/// The output packing every kernel uses (a byte shuffle where the CPU has SSSE3) against the plain shifts,
/// at lengths around its 8-pixel step, with output buffers exact and a little longer (whose extra bytes it
/// must not touch).
#[test]
fn the_fast_unpack_equals_the_plain_one() {
    let mut rng = StdRng::seed_from_u64(13);
    for n in (0..40).chain([400, 401, 1920]) {
        let src: Vec<u32> = (0..n).map(|_| rng.gen_range(0..1 << 24)).collect();
        for extra in [0, 1, 5, 16] {
            let (mut want, mut got) = (vec![0xAAu8; 3 * n + extra], vec![0xAAu8; 3 * n + extra]);
            tables::unpack(&src, &mut want);
            kernel::unpack(&src, &mut got);
            assert_eq!(got, want, "n = {n}, {extra} bytes spare");
            assert!(want[3 * n..].iter().all(|&b| b == 0xAA), "the reference wrote past its pixels");
        }
    }
}

/// The short copies of the lit-copy kernel against `copy_from_slice`, at every length up to 140 bytes and
/// offsets 0-7, with guard bytes either side.
#[test]
#[allow(unsafe_code)]
fn the_short_copy_equals_copy_from_slice() {
    let src: Vec<u8> = (0..160u8).map(|i| i.wrapping_mul(37).wrapping_add(1)).collect();
    for n in 0..=140 {
        for off in 0..8 {
            let mut want = vec![0xEEu8; 150];
            want[off..off + n].copy_from_slice(&src[off..off + n]);
            let mut got = vec![0xEEu8; 150];
            // SAFETY: off + n <= 147 < 150 bytes of `got` and 160 of `src`; two distinct buffers.
            unsafe { kernel::copy_short(got.as_mut_ptr().add(off), src.as_ptr().add(off), n) };
            assert_eq!(got, want, "length {n}, offset {off}");
        }
    }
}

/// The lit-copy paint (copies of the row's lit runs, as RGB bytes) and the default paint (a blend of the row's
/// lit span) against the plain blend of the whole run, on seeded rows from all black to all lit, in blocks and speckle,
/// at every start and many lengths, with guard voxels either side.
#[test]
fn painting_lit_runs_equals_the_plain_blend_of_the_run() {
    use kernel::Paint;
    let mut rng = StdRng::seed_from_u64(17);
    for width in [1, 7, 8, 9, 31, 64, 100] {
        for fill in [0.0, 0.2, 0.6, 1.0] {
            let block = rng.gen_range(1..10);
            let lit: Vec<bool> = (0..2 * width / block + 2).map(|_| rng.gen_bool(fill)).collect();
            let rgb: Vec<[u8; 3]> =
                (0..2 * width).map(|i| if lit[i / block] { [rng.gen_range(1..=255), rng.r#gen(), 0] } else { [0; 3] }).collect();
            let layer = Layer::new(-1e-2, 1e-5, width, 2, rgb, "t").unwrap();
            for row in 0..2u32 {
                let voxels = &layer.packed[row as usize * width..][..width];
                for c0 in 0..width {
                    for len in [0, 1, 2, 3, 5, 6, 8, 9, 17, width].into_iter().filter(|&n| c0 + n <= width) {
                        let start: Vec<u32> = (0..len).map(|_| rng.gen_range(1..1 << 24)).collect();
                        let mut want = start.clone();
                        kernel::Portable::blend(&mut want, &voxels[c0..c0 + len]);
                        let mut dst = [vec![u32::MAX], start.clone(), vec![u32::MAX]].concat();
                        kernel::Portable::paint(&mut dst[1..len + 1], &layer, row, c0 as u32);
                        assert_eq!(dst[1..len + 1], want[..], "portable: width {width}, fill {fill}, row {row}, c0 {c0}, len {len}");
                        assert_eq!((dst[0], dst[len + 1]), (u32::MAX, u32::MAX), "portable: wrote outside the run");
                        // The lit copy writes RGB bytes: the same pixels, 3 bytes each, with guard bytes.
                        let bytes = |v: &[u32]| v.iter().flat_map(|p| p.to_le_bytes()[..3].to_vec()).collect::<Vec<u8>>();
                        let mut dst = [vec![0xAB; 3], bytes(&start), vec![0xCD; 3]].concat();
                        kernel::copy_lit_runs(&mut dst[3..3 * len + 3], &layer, row, c0 as u32);
                        assert_eq!(
                            dst[3..3 * len + 3],
                            bytes(&want)[..],
                            "lit-copy: width {width}, fill {fill}, row {row}, c0 {c0}, len {len}"
                        );
                        assert_eq!((&dst[..3], &dst[3 * len + 3..]), (&[0xAB; 3][..], &[0xCD; 3][..]), "lit-copy: wrote outside the run");
                    }
                }
            }
        }
    }
}
