//! Feature unification for the Python wheel (see Cargo.toml): no code, only dependencies with the features the
//! workspace build enables, so that `maturin` building `metaii-py` alone reuses `cargo test --workspace`'s
//! artefacts.
