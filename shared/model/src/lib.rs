//! The model floor of funnelrt: the multibody models (immutable parameters and their in-place
//! evaluation of M, f, g, G, B, h and derivatives), the reference trajectories, the funnel
//! functions and the parameter-range error they validate with.
//!
//! Nothing here does I/O, reads a file or talks to another process; the setup side
//! (`funnelrt-shared`'s scenario reader) enables the `serde` feature to read parameters from
//! scenario files. `docs/architecture.md` §4 step 1 says why this is a crate of its own.
#![deny(missing_docs)]

pub mod funnel;
pub mod mechanism;
pub mod model;
pub mod param;
pub mod reference;
