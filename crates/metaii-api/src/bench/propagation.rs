//! `metaii bench propagation`.
