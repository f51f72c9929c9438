# Recipes for common jobs (https://github.com/casey/just). Each is one command you can also run by hand.

# What CI runs: formatting, lints, tests.
ci:
    bash .ci/run

# The paper's Fig. 2 on its metalens array, into out/fig2.
fig2:
    cargo run --release -p metaii -- fig2 --out out/fig2

# The main job: everything on the built-in paper systems, into out/demo.
demo:
    cargo run --release -p metaii -- demo --out out/demo

# The paper's focus-cue and parallax experiment (Fig. 3), real and AR mode, into out/focus-cue-*.
focus-cue:
    cargo run --release -p metaii -- focus-cue --out out/focus-cue-real
    cargo run --release -p metaii -- focus-cue --mode ar --out out/focus-cue-ar

# Benchmarks: the program's own timings (docs/benchmarks.md) and the criterion benches.
bench:
    cargo build --release -p metaii
    for p in f64 f32; do for n in 2048 4096; do ./target/release/metaii bench fft --size $n --precision $p --json; done; done
    ./target/release/metaii bench view --json
    cargo bench -p optics-core
    cargo bench -p ii-view

# Write golden values for the regression tests. Golden values are never written automatically; run this
# only after checking that a change of result is intended, and commit the diff with the reason.
bless:
    BLESS=1 cargo test -p metaii-tests --test regressions -- --ignored --exact bless_fig2
    git diff --stat tests/golden
