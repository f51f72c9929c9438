//! `metaii demo`: everything on the built-in paper systems.
