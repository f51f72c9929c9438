//! `metaii study propagation`.
