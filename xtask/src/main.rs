//! `cargo xtask`: the command-line entry points of nac.
fn main() {}
