#![no_main]
//! Fuzz target: `metaii_api::fuzz::ply` (docs/hardening.md).
libfuzzer_sys::fuzz_target!(|data: &[u8]| metaii_api::fuzz::ply(data));
