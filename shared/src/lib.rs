//! Shared pieces of funnelrt: the multibody models (immutable parameters and their evaluation),
//! the scenario files that configure a run, the reference trajectories and funnel functions.
//!
//! Everything here is used by more than one process (plant, controller, feedforward generator,
//! launcher), so it lives in one crate and is defined once.
#![deny(missing_docs)]

pub use funnelrt_model::{funnel, mechanism, model, param, reference, with_system};

pub mod alloc_count;
pub mod bounded_log;
pub mod mjcf;
pub mod msg;
pub mod process;
pub mod process_args;
pub mod realtime;
pub mod recording;
pub mod scenario;
pub mod scenario_error;
pub mod scenario_mechanism;
pub mod scenario_table;
pub mod services;
pub mod signals;
pub mod sweep;
pub mod table;
pub mod time;
pub mod timing;
