//! `metaii bench rcwa`.
