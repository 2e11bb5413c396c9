//! funnelrt plant: the multibody DAE integrator and the plants a controller can be put behind.
//!
//! - [`integrator`]: projected RK4 for the index-3 DAE (`docs/integrator.md`).
//! - [`plant`]: the [`Plant`] interface (state in, input in, step, measure) and
//!   [`SimulatedPlant`], the true model with disturbances and seeded sensor noise.
//! - [`initial`]: the initial state a scenario asks for, in the plant's own geometry.
//! - [`noise`]: the seeded Gaussian generator of the sensor noise.
//! - [`process`]: the real-time plant process (iceoryx2 ports, wall-clock pacing, faults).
//! - [`replay`]: a plant that publishes the states of a recorded `plant.csv` in order.
#![deny(missing_docs)]

pub mod cli;
pub mod initial;
pub mod integrator;
pub mod noise;
pub mod plant;
pub mod process;
pub mod replay;

pub use integrator::{ProjectedRk4, StepError};
pub use plant::{Plant, PlantConfig, PlantState, SimulatedPlant, Truth};
