//! Shared pieces of funnelrt: the multibody models (immutable parameters and their evaluation),
//! the scenario files that configure a run, the reference trajectories and funnel functions.
//!
//! Everything here is used by more than one process (plant, controller, feedforward generator,
//! launcher), so it lives in one crate and is defined once.
#![deny(missing_docs)]

pub use funnelrt_model::{
    funnel, mechanism, model, param, plant_spec, reference, signals, time, with_system,
};
pub use funnelrt_runtime::{recording, timing};
pub use funnelrt_wire::{bounded_log, msg, realtime, services};

/// The processes' configuration and setup error (runtime floor) and the checked inbox (wire
/// floor), under the path they had before the floors split.
pub mod process {
    pub use funnelrt_runtime::config::*;
    pub use funnelrt_wire::inbox::*;
}

pub mod alloc_count;
pub mod console;
pub mod mjcf;
pub mod process_args;
pub mod scenario;
pub mod scenario_error;
pub mod scenario_mechanism;
pub mod scenario_table;
pub mod sweep;
pub mod table;
