//! The model floor of funnelrt: the multibody models (immutable parameters and their in-place
//! evaluation of M, f, g, G, B, h and derivatives), the reference trajectories, the funnel
//! functions, the parameter-range error they validate with, and the signals and time every
//! law and plant step speaks in.
//!
//! Nothing here does I/O, reads a file or talks to another process; the setup side
//! (`funnelrt-shared`'s scenario reader) enables the `serde` feature to read parameters from
//! scenario files, and the wire floor (`funnelrt-wire`) enables `zero-copy` so that [`time::Nanos`]
//! can travel in its messages. `docs/architecture.md` §4 steps 1–2 say why this is a crate of
//! its own.
#![deny(missing_docs)]

pub mod funnel;
pub mod mechanism;
pub mod model;
pub mod param;
pub mod plant_spec;
pub mod reference;
pub mod signals;
pub mod time;
