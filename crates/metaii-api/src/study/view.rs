//! `metaii study view`.
