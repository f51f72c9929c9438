//! `metaii bench view`.
