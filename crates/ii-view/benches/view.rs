//! Retinal images of the paper's real-mode scene: the fast method with a prepared eye, and the ray-sampled
//! reference on a smaller retina (its time per sample is what matters; `metaii bench view` times both at
//! 512 x 512 in one run for the ratio).
#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::{Criterion, criterion_group, criterion_main};
use ii_render::scene::Scene;
use ii_render::system::System;
use ii_view::eye::{Eye, Retina};
use ii_view::focus::render_eia;
use ii_view::image::{ViewOptions, Viewer};
use ii_view::reference::ray_sampled;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data");
    let sys = System::from_file(&data.join("systems/paper-real.toml")).unwrap();
    let layers = Scene::from_file(&data.join("scenes/paper-real.toml"), &sys, u64::MAX).unwrap().layers;
    let eia = render_eia(&sys, layers).unwrap();
    let eye = Eye::of_system(&sys, -36.25e-3);
    let opts = ViewOptions::default_for(&sys).unwrap();
    let mut viewer = Viewer::new(&sys, &eye, &opts).unwrap();
    let mut g = c.benchmark_group("view");
    g.sample_size(10);
    g.bench_function("fast 512x512, prepared eye", |b| b.iter(|| viewer.image(&eia).unwrap()));
    let mut small = opts.clone();
    small.retina = Retina::spanning(128, opts.retina.pitch * opts.retina.n as f64).unwrap();
    g.bench_function("ray-sampled 128x128, 100 rays", |b| b.iter(|| ray_sampled(&sys, &eye, &eia, &small, 100, true).unwrap()));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
