//! The runtime floor of funnelrt: what the real-time processes (controller, plant, bridge)
//! share around their loop bodies: the one loop driver ([`driver`]: deadline grid, counted
//! skips, termination), how the processes run and why they could not ([`config`]), the sample
//! grid of a run ([`timing`]), and the recording each writes after its loop ([`recording`]).
//!
//! It depends on the model floor (time) and the wire floor (clock, waits, termination flag,
//! services), and on serde for the end-of-run report; nothing of the scenario files or the
//! command lines. `docs/architecture.md` §4 step 6 says why this is a crate of its own.
#![deny(missing_docs)]

pub mod config;
pub mod driver;
pub mod recording;
pub mod timing;
