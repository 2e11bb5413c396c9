//! The payload sizes every round-trip row carries, so that the baselines move the same bytes
//! as funnelrt: the plant-state message one way, the control-input message back.

/// Bytes of funnelrt's plant-state message ([`funnelrt_shared::msg::StateMsg`]).
pub const STATE_BYTES: usize = size_of::<funnelrt_shared::msg::StateMsg>();
/// Bytes of funnelrt's control-input message ([`funnelrt_shared::msg::ControlInput`]).
pub const INPUT_BYTES: usize = size_of::<funnelrt_shared::msg::ControlInput>();

// The iceoryx2 baseline carries them as u64 arrays.
const _: () = assert!(STATE_BYTES.is_multiple_of(8) && INPUT_BYTES.is_multiple_of(8));

/// `payload_bytes` of a row: state size / input size.
pub fn sizes() -> String {
    format!("{STATE_BYTES}/{INPUT_BYTES}")
}
