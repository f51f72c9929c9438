//! `metaii study rcwa`.
