//! funnelrt launcher.
fn main() {}
