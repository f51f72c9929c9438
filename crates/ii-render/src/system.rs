//! The display-system model, defined once in the `ii-system` crate and re-exported here so that
//! `ii_render::system::System` stays the path every renderer uses.

pub use ii_system::*;
