//! funnelrt launcher library: the in-process simulation runner, the controller selection, the
//! recording (`run.csv`, `summary.json`) and the plot. The `funnelrt` binary is a thin CLI over
//! it; the integration tests drive it directly.
#![deny(missing_docs)]

pub mod controllers;
pub mod feedforward;
pub mod plot;
pub mod record;
pub mod simulate;
