//! funnelrt plant floor: the multibody DAE integrator and the plants a controller can be put
//! behind, built on the model floor alone (no file format, no transport, no command line).
//!
//! - [`integrator`]: projected RK4 for the index-3 DAE (`docs/integrator.md`).
//! - [`plant`]: the [`Plant`] interface (state in, input in, step, measure) and
//!   [`SimulatedPlant`], the true model with disturbances and seeded sensor noise.
//! - [`initial`]: the initial state a scenario asks for, in the plant's own geometry.
//! - [`noise`]: the seeded Gaussian generator of the sensor noise.
//!
//! The real-time plant process (iceoryx2 ports, wall-clock pacing, faults, the replay plant and
//! the `funnelrt plant` command line) is the crate `funnelrt-plant-process` in `plant/process/`,
//! which puts these plants behind the wire.
#![deny(missing_docs)]

pub mod initial;
pub mod integrator;
pub mod noise;
pub mod plant;

pub use integrator::{ProjectedRk4, StepError};
pub use plant::{Plant, PlantConfig, PlantState, SimulatedPlant, Truth};
