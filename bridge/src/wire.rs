//! The bridge's frame on the zenoh wire: a fixed 16-byte header, then the iceoryx2 payload's
//! bytes as they are in shared memory (`#[repr(C)]`, little-endian, `docs/protocol.md`).
//!
//! The header says which channel, which wire version and which payload type (a hash of the
//! iceoryx2 type name, e.g. `funnelrt::PlantState.v1`, and of its size), so that a peer built
//! with other message versions is refused with a reason instead of misread. A frame is
//! encoded into and decoded from fixed-size stack buffers: nothing is allocated per sample.

use funnelrt_shared::services::{Channel, ChannelPayload};

/// `FRTZ` in little-endian byte order: the first word of every frame.
pub const MAGIC: u32 = u32::from_le_bytes(*b"FRTZ");

/// Version of this frame layout; a peer of another version is refused ([`FrameReject::WireVersion`]).
pub const WIRE_VERSION: u16 = 1;

/// Bytes before the payload: magic u32, wire version u16, channel u8, reserved u8, type hash u64.
pub const HEADER_LEN: usize = 16;

/// The largest frame: header plus the largest payload (`PlantState`, 248 bytes).
pub const MAX_FRAME: usize = HEADER_LEN + 256;

/// Why a received frame was dropped (counted per reason in `bridge.json`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameReject {
    /// Shorter or longer than header plus the channel's payload.
    Length,
    /// The first word is not [`MAGIC`]: not a funnelrt bridge frame.
    Magic,
    /// A bridge of another frame layout.
    WireVersion,
    /// A frame of another channel on this channel's key.
    Channel,
    /// Another payload type (name or size): a peer with other message versions.
    PayloadType,
    /// Older than (or the same as) the newest frame forwarded of the same session.
    SeqBackwards,
}

/// Number of [`FrameReject`] reasons.
pub const FRAME_REJECT_KINDS: usize = 6;

impl FrameReject {
    /// Every reason, in counter-index order.
    pub const ALL: [FrameReject; FRAME_REJECT_KINDS] = [
        FrameReject::Length,
        FrameReject::Magic,
        FrameReject::WireVersion,
        FrameReject::Channel,
        FrameReject::PayloadType,
        FrameReject::SeqBackwards,
    ];

    /// A short name for reports (`snake_case`).
    pub fn name(self) -> &'static str {
        match self {
            FrameReject::Length => "length",
            FrameReject::Magic => "magic",
            FrameReject::WireVersion => "wire_version",
            FrameReject::Channel => "channel",
            FrameReject::PayloadType => "payload_type",
            FrameReject::SeqBackwards => "seq_backwards",
        }
    }

    /// What it means, for the one line the bridge prints when it first happens.
    pub fn explain(self) -> &'static str {
        match self {
            FrameReject::Length => "a frame of the wrong length (another payload layout?)",
            FrameReject::Magic => "a frame that is not a funnelrt bridge frame",
            FrameReject::WireVersion => {
                "a frame of another bridge wire version: update both bridges"
            }
            FrameReject::Channel => "a frame of another channel on this key",
            FrameReject::PayloadType => {
                "a frame of another payload type or version (the peer runs other message \
                 versions, docs/protocol.md): update both hosts"
            }
            FrameReject::SeqBackwards => "a frame older than the newest one forwarded",
        }
    }
}

/// The channel's number in the header.
fn channel_id(channel: Channel) -> u8 {
    match channel {
        Channel::PlantState => 1,
        Channel::ControlInput => 2,
        Channel::Telemetry => 3,
    }
}

/// FNV-1a (64 bit) of the payload's iceoryx2 type name and its size: what identifies the
/// payload type between two hosts.
pub fn type_hash<T: ChannelPayload>() -> u64 {
    // SAFETY: `type_name` only returns the name given in `#[type_name(..)]`.
    let name = unsafe { <T as iceoryx2::prelude::ZeroCopySend>::type_name() };
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes().chain((size_of::<T>() as u64).to_le_bytes()) {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// A payload that can travel as raw bytes: every bit pattern of its fields is a valid value
/// (integers and floats only, no padding), so a frame's bytes can be read back as one.
///
/// # Safety
/// Implement only for `#[repr(C)]` types of integer and floating-point fields without padding.
pub unsafe trait Plain: ChannelPayload {}

// SAFETY: the three payloads are `#[repr(C)]` structs of u32/u64/i64/f64 fields and arrays of
// them; `shared/wire/src/msg.rs` asserts their layouts (no padding) at compile time.
unsafe impl Plain for funnelrt_shared::msg::StateMsg {}
// SAFETY: as above.
unsafe impl Plain for funnelrt_shared::msg::ControlInput {}
// SAFETY: as above.
unsafe impl Plain for funnelrt_shared::msg::ControllerTelemetry {}

/// Writes the frame of `value` into `buf`; returns its length.
///
/// # Allocation
/// None.
pub fn encode<T: Plain>(value: &T, type_hash: u64, buf: &mut [u8; MAX_FRAME]) -> usize {
    const { assert!(HEADER_LEN + size_of::<T>() <= MAX_FRAME) };
    let len = HEADER_LEN + size_of::<T>();
    buf[0..4].copy_from_slice(&MAGIC.to_le_bytes());
    buf[4..6].copy_from_slice(&WIRE_VERSION.to_le_bytes());
    buf[6] = channel_id(T::CHANNEL);
    buf[7] = 0;
    buf[8..16].copy_from_slice(&type_hash.to_le_bytes());
    // SAFETY: `T: Plain` has no padding, so all its bytes are initialized; the source is one
    // value of T and the destination has room for it (asserted above).
    let bytes =
        unsafe { core::slice::from_raw_parts((value as *const T).cast::<u8>(), size_of::<T>()) };
    buf[HEADER_LEN..len].copy_from_slice(bytes);
    len
}

/// Reads a frame of payload `T` (whose [`type_hash`] is `type_hash`), checking length, magic,
/// wire version, channel and payload type.
///
/// # Allocation
/// None.
pub fn decode<T: Plain>(frame: &[u8], type_hash: u64) -> Result<T, FrameReject> {
    if frame.len() != HEADER_LEN + size_of::<T>() {
        if frame.len() >= 4 && frame[0..4] != MAGIC.to_le_bytes() {
            return Err(FrameReject::Magic);
        }
        return Err(FrameReject::Length);
    }
    if frame[0..4] != MAGIC.to_le_bytes() {
        return Err(FrameReject::Magic);
    }
    if frame[4..6] != WIRE_VERSION.to_le_bytes() {
        return Err(FrameReject::WireVersion);
    }
    if frame[6] != channel_id(T::CHANNEL) {
        return Err(FrameReject::Channel);
    }
    if frame[8..16] != type_hash.to_le_bytes() {
        return Err(FrameReject::PayloadType);
    }
    // SAFETY: the length was checked; every bit pattern is a valid `T` (`Plain`); the read is
    // unaligned because the frame's bytes may sit at any address.
    Ok(unsafe { core::ptr::read_unaligned(frame[HEADER_LEN..].as_ptr().cast::<T>()) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use funnelrt_shared::msg::{ControlInput, StateMsg};

    fn state() -> StateMsg {
        let mut s = StateMsg::from_measurement::<2, 1>(
            &funnelrt_shared::signals::Measurement::default(),
            &funnelrt_shared::model::Vector::<1>::zeros(),
        );
        s.session = 7;
        s.seq = 42;
        s.q[1] = -1.25;
        s
    }

    #[test]
    fn a_frame_round_trips_bit_for_bit() {
        let h = type_hash::<StateMsg>();
        let mut buf = [0; MAX_FRAME];
        let n = encode(&state(), h, &mut buf);
        assert_eq!(n, HEADER_LEN + 248);
        assert_eq!(decode::<StateMsg>(&buf[..n], h), Ok(state()));
    }

    #[test]
    fn each_header_fault_is_refused_with_its_reason() {
        let h = type_hash::<StateMsg>();
        let mut buf = [0; MAX_FRAME];
        let n = encode(&state(), h, &mut buf);
        assert_eq!(
            decode::<StateMsg>(&buf[..n - 1], h),
            Err(FrameReject::Length)
        );
        let mut bad = buf;
        bad[0] ^= 1;
        assert_eq!(decode::<StateMsg>(&bad[..n], h), Err(FrameReject::Magic));
        let mut bad = buf;
        bad[4] = 9;
        assert_eq!(
            decode::<StateMsg>(&bad[..n], h),
            Err(FrameReject::WireVersion)
        );
        let mut bad = buf;
        bad[6] = 2;
        assert_eq!(decode::<StateMsg>(&bad[..n], h), Err(FrameReject::Channel));
        // A peer whose payload type has another name (another version) or size.
        assert_eq!(
            decode::<StateMsg>(&buf[..n], h ^ 1),
            Err(FrameReject::PayloadType)
        );
        assert_ne!(type_hash::<StateMsg>(), type_hash::<ControlInput>());
    }
}
