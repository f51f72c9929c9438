//! Benchmarks measured by the program itself (docs/benchmarks.md); every report carries the CPU model.

pub mod count;
pub mod fft;
pub mod propagation;
pub mod rcwa;
pub mod render;
pub mod view;
