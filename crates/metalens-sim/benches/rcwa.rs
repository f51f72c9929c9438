//! Criterion benchmarks of one RCWA solve of the paper's pillar cell (416 nm lattice, 500 nm of n = 1.9 on
//! glass, 300 nm square and circular pillars, 547 nm): Li's rule with and without the parity-sector reduction,
//! and Laurent's rule. `metaii bench rcwa` times the same cases and the default library end to end.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::{Criterion, criterion_group, criterion_main};
use metalens_sim::library::LibrarySpec;
use metalens_sim::rcwa::{Factorization, Incidence, Settings, Solver};

fn cell(circular: bool) -> metalens_sim::rcwa::Stack {
    LibrarySpec { circular, ..LibrarySpec::paper() }.cell(Some(300e-9), 547e-9).unwrap()
}

fn rcwa(c: &mut Criterion) {
    // As metaii runs it: one solver, its small reduced matrices solved without threads (the default).
    let solver = Solver::new();
    let solve = |s: &metalens_sim::rcwa::Stack, i: &Incidence, o: &Settings| solver.solve(s, i, o);
    let inc = Incidence::normal_x(547e-9);
    for (name, circular) in [("square", false), ("circle", true)] {
        let stack = cell(circular);
        for h in [97, 197] {
            c.bench_function(&format!("{name}_li_{h}"), |b| b.iter(|| solve(&stack, &inc, &Settings::new(h)).unwrap()));
        }
        c.bench_function(&format!("{name}_laurent_197"), |b| {
            b.iter(|| solve(&stack, &inc, &Settings::new(197).with(Factorization::Laurent)).unwrap())
        });
    }
    let mut slow = c.benchmark_group("full_space");
    slow.sample_size(10);
    let stack = cell(false);
    slow.bench_function("square_li_197_no_symmetry", |b| {
        b.iter(|| solve(&stack, &inc, &Settings { symmetry: false, ..Settings::new(197) }).unwrap())
    });
    slow.finish();
}

criterion_group!(benches, rcwa);
criterion_main!(benches);
