//! Workspace-level regression tests live in `tests/regressions.rs`; this library is empty on purpose.
