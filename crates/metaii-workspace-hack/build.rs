//! Empty: present so that the build-dependencies (syn's features, unified with the proc macros') are resolved.
fn main() {}
