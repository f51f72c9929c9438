//! `metaii bench fft`.
