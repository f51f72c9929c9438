//! Criterion benchmarks of the 2-D FFT (f32 and f64) and FFT convolution.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use ndarray::Array2;
use num_complex::Complex;
use optics_core::conv::{ConvMode, FftConvolver};
use optics_core::fft::{Direction, Fft2Planner, Parallelism};

fn fft2(c: &mut Criterion) {
    let mut g = c.benchmark_group("fft2_forward");
    g.sample_size(10);
    for n in [256usize, 1024] {
        let plan64 = Fft2Planner::<f64>::new().plan(n, n);
        // A fresh copy per run: repeated in-place forward transforms would grow the values by N each time.
        let a64 = Array2::from_shape_fn((n, n), |(r, c)| Complex::new(((r * 7 + c) % 13) as f64, 0.5));
        g.bench_with_input(BenchmarkId::new("f64", n), &n, |b, _| {
            b.iter_batched_ref(
                || a64.clone(),
                |a| plan64.process(a, Direction::Forward, Parallelism::Rayon).unwrap(),
                BatchSize::LargeInput,
            )
        });
        let plan32 = Fft2Planner::<f32>::new().plan(n, n);
        let a32 = Array2::from_shape_fn((n, n), |(r, c)| Complex::new(((r * 7 + c) % 13) as f32, 0.5));
        g.bench_with_input(BenchmarkId::new("f32", n), &n, |b, _| {
            b.iter_batched_ref(
                || a32.clone(),
                |a| plan32.process(a, Direction::Forward, Parallelism::Rayon).unwrap(),
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

fn convolution(c: &mut Criterion) {
    let img = Array2::from_shape_fn((512, 512), |(r, c)| ((r * 31 + c * 17) % 11) as f64);
    let ker = Array2::from_shape_fn((65, 65), |(r, c)| (-((r as f64 - 32.0).powi(2) + (c as f64 - 32.0).powi(2)) / 50.0).exp());
    let conv = FftConvolver::new(ker.view(), img.dim(), ConvMode::Same, Parallelism::Rayon).unwrap();
    c.bench_function("convolve_512_by_65", |b| b.iter(|| conv.apply(img.view()).unwrap()));
}

criterion_group!(benches, fft2, convolution);
criterion_main!(benches);
