//! `metaii bench render`.
