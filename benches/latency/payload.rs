//! The payload sizes every round-trip row carries, so that the baselines move the same bytes
//! as funnelrt: the plant state message one way, the control input message back.

/// Bytes of the plant-state message (funnelrt `msg::PlantState`, 248 B in schema v1).
pub const STATE_BYTES: usize = 248;
/// Bytes of the control-input message (funnelrt `msg::ControlInput`, 152 B in schema v1).
pub const INPUT_BYTES: usize = 152;
