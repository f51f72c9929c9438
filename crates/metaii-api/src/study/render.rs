//! `metaii study render`.
