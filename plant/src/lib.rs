//! funnelrt plant: multibody DAE integrator and plant process.
#![deny(missing_docs)]
