//! Criterion benchmarks of the propagation methods on a 118 x 118 field (the paper lens at the planner's
//! pitch has this size; `metaii bench propagation` times the real case end to end).
#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::{Criterion, criterion_group, criterion_main};
use metalens_sim::propagation::{AngularSpectrum, AngularSpectrumPlane, BandLimitedAngularSpectrum, Plans, Propagator};
use num_complex::Complex64;
use optics_core::fft::Parallelism;
use optics_core::{Field, Grid};

fn lens_like() -> Field {
    let (lambda, f) = (547e-9, 5.8e-3);
    let k = 2.0 * std::f64::consts::PI / lambda;
    Field::from_fn(Grid::square(118, 3.9e-6).unwrap(), lambda, |x, y| Complex64::from_polar(1.0, -k * ((x * x + y * y + f * f).sqrt() - f)))
        .unwrap()
}

fn propagation(c: &mut Criterion) {
    let field = lens_like();
    let plans = Plans::new(Parallelism::Rayon);
    let xs: Vec<f64> = (0..=200).map(|i| -25e-6 + 50e-6 * i as f64 / 200.0).collect();
    c.bench_function("asm_plane_118_pad2", |b| b.iter(|| AngularSpectrum::new(2).propagate(&field, 5.8e-3, &plans).unwrap()));
    c.bench_function("blasm_plane_118_pad2", |b| b.iter(|| BandLimitedAngularSpectrum::new(2).propagate(&field, 5.8e-3, &plans).unwrap()));
    c.bench_function("spectrum_line_cut_201", |b| {
        b.iter(|| AngularSpectrumPlane::new(&field, 2, false, &plans).unwrap().line_x(5.8e-3, 0.0, &xs).unwrap())
    });
}

criterion_group!(benches, propagation);
criterion_main!(benches);
