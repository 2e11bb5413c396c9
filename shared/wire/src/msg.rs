//! The messages between the plant and the controller processes: plain data, declared once.
//!
//! Every payload is `#[repr(C)]`, `Copy` and [`ZeroCopySend`], built from fixed-size integers and
//! `f64` arrays sized for the largest model ([`MAX_COORDS`] coordinates, [`MAX_IO`] inputs and
//! outputs) with a dimension field saying how many entries are used. The type name of each
//! payload carries its layout version ([`SCHEMA_VERSION`] for the state and the input,
//! [`TELEMETRY_SCHEMA_VERSION`] for the telemetry), so peers built against different layouts
//! cannot even connect; the `schema_version` field carries the same number and the receivers of
//! the state and the input check it again on every message. The byte layout is
//! written down in `docs/protocol.md` for peers in other languages, and the compile-time
//! assertions at the end of this file keep this code and that document in step.
//!
//! nalgebra types are converted at the edge ([`StateMsg::measurement`],
//! [`ControlInput::from_command`]); a law never sees these structs.

use core::mem::{offset_of, size_of};

use iceoryx2::prelude::ZeroCopySend;

use funnelrt_model::model::Vector;
use funnelrt_model::signals::{Command, ControlStatus, Measurement};
use funnelrt_model::time::Nanos;

/// Version of the byte layout of [`StateMsg`] and [`ControlInput`]: the `.v1` of their type
/// names and the `schema_version` of their headers, checked by every receiver.
pub const SCHEMA_VERSION: u32 = 1;
/// Version of the byte layout of [`ControllerTelemetry`]: the `.v2` of its type name and the
/// `schema_version` of its header (v2 added `rejected_by_reason`). A reader built for v1 cannot
/// open the service (iceoryx2 compares type names and sizes); no reader checks the field.
pub const TELEMETRY_SCHEMA_VERSION: u32 = 2;
/// Capacity of the coordinate arrays q, v (the five-bar has 5).
pub const MAX_COORDS: usize = 8;
/// Capacity of the input and output arrays u, y, e (the five-bar has 2).
pub const MAX_IO: usize = 4;
/// `input_seq` / `state_seq` value meaning "none yet".
pub const NO_SEQ: u64 = u64::MAX;

/// Status bits of the plant process, published in [`StateMsg::status`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct PlantStatus(pub u32);

impl PlantStatus {
    /// Nothing to report.
    pub const OK: Self = Self(0);
    /// No valid input arrived within the plant's input timeout (or none yet): the step that ended
    /// at `t` ran with the safe input.
    pub const SAFE_INPUT: Self = Self(1);
    /// The newest input was rejected (non-finite, out of range, wrong schema or dimension,
    /// sequence going backwards).
    pub const INPUT_REJECTED: Self = Self(1 << 1);
    /// The input applied over the step was not the answer to the previous state (it arrived after
    /// the plant's input deadline, so an older one was held).
    pub const LATE_INPUT: Self = Self(1 << 2);
    /// The integrator failed (singular dynamics or no convergence); the state was frozen.
    pub const INTEGRATION_FAILED: Self = Self(1 << 3);

    /// True when every bit of `other` is set.
    pub fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }

    /// Sets the bits of `other`.
    pub fn insert(&mut self, other: Self) {
        self.0 |= other.0;
    }
}

/// The plant's measured state after one step, published every step (service
/// [`crate::services::Channel::PlantState`]). 248 bytes, alignment 8. The wire message, named
/// apart from the plant's true state `funnelrt_plant::PlantState`; its iceoryx2 type name
/// stays `funnelrt::PlantState.v1` (the schema did not change).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("funnelrt::PlantState.v1")]
pub struct StateMsg {
    /// Must equal [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// [`PlantStatus`] bits of the step that ended at `t`.
    pub status: u32,
    /// Random id of this plant process run: a restarted plant has a new session and may restart
    /// its sequence; within a session `seq` only grows.
    pub session: u64,
    /// Step number in this session (0 = the initial state).
    pub seq: u64,
    /// Simulated time of the state (ns, the scenario's clock: horizon start + seq · T).
    pub t: Nanos,
    /// `CLOCK_MONOTONIC` when the sample was published (ns), for latency measurement.
    pub stamp: Nanos,
    /// `seq` of the control input applied over the step that ended at `t`, [`NO_SEQ`] if none.
    pub input_seq: u64,
    /// Number of coordinates used in `q` and `v` (≤ [`MAX_COORDS`]).
    pub n: u32,
    /// Number of outputs used in `y` and inputs in `u` (≤ [`MAX_IO`]).
    pub m: u32,
    /// Measured generalized coordinates (rad or m); entries ≥ n are 0.
    pub q: [f64; MAX_COORDS],
    /// Measured generalized velocities (rad/s or m/s); entries ≥ n are 0.
    pub v: [f64; MAX_COORDS],
    /// Measured output (m); entries ≥ m are 0.
    pub y: [f64; MAX_IO],
    /// Input the plant applied over the step that ended at `t` (N or N·m); entries ≥ m are 0.
    pub u: [f64; MAX_IO],
}

/// The controller's input for one hold interval (service
/// [`crate::services::Channel::ControlInput`]). 160 bytes, alignment 8.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("funnelrt::ControlInput.v1")]
pub struct ControlInput {
    /// Must equal [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// [`ControlStatus`] bits of the step that produced it.
    pub status: u32,
    /// Random id of this controller process run (see [`StateMsg::session`]).
    pub session: u64,
    /// Cycle number in this session.
    pub seq: u64,
    /// `seq` of the plant state it answers, [`NO_SEQ`] when it answers none (safe output before
    /// the first state).
    pub state_seq: u64,
    /// Start of the hold interval: the `t` of the state it answers (ns).
    pub t: Nanos,
    /// The controller's cycle deadline on `CLOCK_MONOTONIC` (ns): deadlines are
    /// `start + seq · T`, so a plant simulator can align its own grid to them.
    pub deadline: Nanos,
    /// `CLOCK_MONOTONIC` when it was published (ns).
    pub stamp: Nanos,
    /// Number of inputs used (≤ [`MAX_IO`]).
    pub m: u32,
    /// Reserved, 0.
    pub reserved: u32,
    /// Total input u = u_ff + u_fb (N or N·m), the only part the plant applies.
    pub u: [f64; MAX_IO],
    /// Feedforward part, for the recording.
    pub u_ff: [f64; MAX_IO],
    /// Feedback part, for the recording.
    pub u_fb: [f64; MAX_IO],
}

/// What the controller reports about each cycle (service
/// [`crate::services::Channel::Telemetry`]); nothing reads it in the loop. 208 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("funnelrt::ControllerTelemetry.v2")]
pub struct ControllerTelemetry {
    /// [`TELEMETRY_SCHEMA_VERSION`].
    pub schema_version: u32,
    /// [`ControlStatus`] bits of the cycle.
    pub status: u32,
    /// Controller session (see [`ControlInput::session`]).
    pub session: u64,
    /// Cycle number, equal to the `seq` of the input it published.
    pub seq: u64,
    /// `seq` of the state used, [`NO_SEQ`] if none.
    pub state_seq: u64,
    /// `t` of the state used (ns).
    pub t: Nanos,
    /// Number of outputs used in `e` (≤ [`MAX_IO`]).
    pub m: u32,
    /// Reserved, 0.
    pub reserved: u32,
    /// Measured tracking error e = y − y_ref (m).
    pub e: [f64; MAX_IO],
    /// ‖e‖₂ (m).
    pub e_norm: f64,
    /// Funnel radius 1/ϕ(t), the allowed ‖e‖ (m).
    pub funnel: f64,
    /// Wake-up lateness of this cycle: actual wake minus deadline (ns).
    pub lateness: Nanos,
    /// Time from wake-up to publishing the input (ns).
    pub compute: Nanos,
    /// Time between this wake-up and the previous one (ns).
    pub period: Nanos,
    /// Deadlines missed so far (a cycle that started a full period late or more).
    pub deadline_misses: u64,
    /// Cycles so far in which the state was stale or missing (safe output commanded).
    pub stale_cycles: u64,
    /// States rejected so far (non-finite, out of range, wrong schema or dimension, sequence
    /// going backwards).
    pub rejected: u64,
    /// Funnel gains α of the law's chain levels after this cycle's step (`ControlLaw::gains`;
    /// the law's docs say which level is which); NaN where it reports none.
    pub gains: [f64; MAX_IO],
    /// States rejected so far by reason, indexed by `Reject as usize` ([`Reject::ALL`] order);
    /// the slots beyond [`REJECT_KINDS`] are reserved (0). Layout v2 (type name `.v2`).
    pub rejected_by_reason: [u32; REJECT_SLOTS],
}

/// Slots of [`ControllerTelemetry::rejected_by_reason`]: the [`REJECT_KINDS`] reasons and room for
/// more without a layout change.
pub const REJECT_SLOTS: usize = 8;

/// Why a received message was not used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Reject {
    /// `schema_version` differs from [`SCHEMA_VERSION`].
    SchemaVersion,
    /// The dimension fields do not match the model the receiver runs.
    Dimension,
    /// A used entry is NaN or infinite.
    NonFinite,
    /// A used entry is beyond the receiver's configured bound.
    OutOfRange,
    /// `seq` is not larger than the last accepted one of the same session.
    SeqBackwards,
}

/// Number of [`Reject`] variants, for counter arrays indexed by `Reject as usize`.
pub const REJECT_KINDS: usize = 5;

impl Reject {
    /// Every variant, in counter-index order.
    pub const ALL: [Reject; REJECT_KINDS] = [
        Reject::SchemaVersion,
        Reject::Dimension,
        Reject::NonFinite,
        Reject::OutOfRange,
        Reject::SeqBackwards,
    ];

    /// A short name for reports (`snake_case`).
    pub fn name(self) -> &'static str {
        match self {
            Reject::SchemaVersion => "schema_version",
            Reject::Dimension => "dimension",
            Reject::NonFinite => "non_finite",
            Reject::OutOfRange => "out_of_range",
            Reject::SeqBackwards => "seq_backwards",
        }
    }
}

/// Checks that `values` are finite and within `±bound`.
fn check_values(values: &[f64], bound: f64) -> Result<(), Reject> {
    for &x in values {
        if !x.is_finite() {
            return Err(Reject::NonFinite);
        }
    }
    for &x in values {
        if x.abs() > bound {
            return Err(Reject::OutOfRange);
        }
    }
    Ok(())
}

/// Copies a vector into the front of a fixed array, zeroing the rest.
fn pack<const K: usize, const CAP: usize>(v: &Vector<K>) -> [f64; CAP] {
    const { assert!(K <= CAP, "model dimension exceeds the message capacity") };
    let mut out = [0.0; CAP];
    out[..K].copy_from_slice(v.as_slice());
    out
}

/// The first `K` entries of a fixed array as a vector.
fn unpack<const K: usize, const CAP: usize>(a: &[f64; CAP]) -> Vector<K> {
    const { assert!(K <= CAP, "model dimension exceeds the message capacity") };
    Vector::<K>::from_column_slice(&a[..K])
}

impl StateMsg {
    /// A state message from the plant's measurement of an `N`-coordinate, `M`-output model.
    ///
    /// # Allocation
    /// None.
    pub fn from_measurement<const N: usize, const M: usize>(
        meas: &Measurement<N, M>,
        applied: &Vector<M>,
    ) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            status: PlantStatus::OK.0,
            session: 0,
            seq: 0,
            t: meas.t,
            stamp: Nanos::ZERO,
            input_seq: NO_SEQ,
            n: N as u32,
            m: M as u32,
            q: pack(&meas.q),
            v: pack(&meas.v),
            y: pack(&meas.y),
            u: pack(applied),
        }
    }

    /// Checks one message for a receiver running an `N`-coordinate, `M`-output model: schema,
    /// dimensions, and that every used entry of q, v, y is finite and within `±bound`.
    /// Sequence order is the receiver's business ([`SeqGuard`]).
    ///
    /// # Allocation
    /// None.
    pub fn check<const N: usize, const M: usize>(&self, bound: f64) -> Result<(), Reject> {
        if self.schema_version != SCHEMA_VERSION {
            return Err(Reject::SchemaVersion);
        }
        if self.n as usize != N || self.m as usize != M {
            return Err(Reject::Dimension);
        }
        check_values(&self.q[..N], bound)?;
        check_values(&self.v[..N], bound)?;
        check_values(&self.y[..M], bound)
    }

    /// The measurement the controller's law sees. Call after [`Self::check`].
    ///
    /// # Allocation
    /// None.
    pub fn measurement<const N: usize, const M: usize>(&self) -> Measurement<N, M> {
        Measurement {
            t: self.t,
            q: unpack(&self.q),
            v: unpack(&self.v),
            y: unpack(&self.y),
        }
    }
}

impl ControlInput {
    /// An input message from a law's command.
    ///
    /// # Allocation
    /// None.
    pub fn from_command<const M: usize>(cmd: &Command<M>) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            status: cmd.status.0,
            session: 0,
            seq: 0,
            state_seq: NO_SEQ,
            t: Nanos::ZERO,
            deadline: Nanos::ZERO,
            stamp: Nanos::ZERO,
            m: M as u32,
            reserved: 0,
            u: pack(&cmd.u),
            u_ff: pack(&cmd.u_ff),
            u_fb: pack(&cmd.u_fb),
        }
    }

    /// Checks one message for a plant with `M` inputs: schema, dimension, and that every used
    /// entry of u is finite and within `±bound` (the actuator limit).
    ///
    /// # Allocation
    /// None.
    pub fn check<const M: usize>(&self, bound: f64) -> Result<(), Reject> {
        if self.schema_version != SCHEMA_VERSION {
            return Err(Reject::SchemaVersion);
        }
        if self.m as usize != M {
            return Err(Reject::Dimension);
        }
        check_values(&self.u[..M], bound)
    }

    /// The command it carries (u, u_ff, u_fb, status; the tracking error stays with the
    /// controller's telemetry).
    pub fn command<const M: usize>(&self) -> Command<M> {
        Command {
            u: unpack(&self.u),
            u_ff: unpack(&self.u_ff),
            u_fb: unpack(&self.u_fb),
            status: ControlStatus(self.status),
            tracking: None,
        }
    }
}

impl Default for ControllerTelemetry {
    fn default() -> Self {
        Self {
            schema_version: TELEMETRY_SCHEMA_VERSION,
            status: 0,
            session: 0,
            seq: 0,
            state_seq: NO_SEQ,
            t: Nanos::ZERO,
            m: 0,
            reserved: 0,
            e: [0.0; MAX_IO],
            e_norm: 0.0,
            funnel: 0.0,
            lateness: Nanos::ZERO,
            compute: Nanos::ZERO,
            period: Nanos::ZERO,
            deadline_misses: 0,
            stale_cycles: 0,
            rejected: 0,
            gains: [f64::NAN; MAX_IO],
            rejected_by_reason: [0; REJECT_SLOTS],
        }
    }
}

/// Sequence order per session: accepts a message whose `seq` is larger than the last accepted
/// one of the same session, or any `seq` of a new session (a restarted peer).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SeqGuard {
    last: Option<(u64, u64)>,
}

/// What [`SeqGuard::accept`] decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SeqVerdict {
    /// Newer than the last accepted message of the same session.
    Newer,
    /// The first message of a new session (first contact or a restarted peer).
    NewSession,
    /// The very message accepted last (nothing new).
    Same,
    /// Older than the last accepted message of the same session: reject it.
    Backwards,
}

impl SeqGuard {
    /// Classifies `(session, seq)` and remembers it unless it is [`SeqVerdict::Backwards`] or
    /// [`SeqVerdict::Same`].
    pub fn accept(&mut self, session: u64, seq: u64) -> SeqVerdict {
        let verdict = self.classify(session, seq);
        if matches!(verdict, SeqVerdict::Newer | SeqVerdict::NewSession) {
            self.last = Some((session, seq));
        }
        verdict
    }

    /// What [`Self::accept`] would decide for `(session, seq)`, remembering nothing: to choose
    /// among several candidates before accepting one.
    pub fn classify(&self, session: u64, seq: u64) -> SeqVerdict {
        match self.last {
            None => SeqVerdict::NewSession,
            Some((s, _)) if s != session => SeqVerdict::NewSession,
            Some((_, last)) if seq > last => SeqVerdict::Newer,
            Some((_, last)) if seq == last => SeqVerdict::Same,
            Some(_) => SeqVerdict::Backwards,
        }
    }
}

// The layout of docs/protocol.md, checked at compile time.
const _: () = {
    assert!(size_of::<Nanos>() == 8);
    assert!(size_of::<StateMsg>() == 248);
    assert!(align_of::<StateMsg>() == 8);
    assert!(offset_of!(StateMsg, schema_version) == 0);
    assert!(offset_of!(StateMsg, status) == 4);
    assert!(offset_of!(StateMsg, session) == 8);
    assert!(offset_of!(StateMsg, seq) == 16);
    assert!(offset_of!(StateMsg, t) == 24);
    assert!(offset_of!(StateMsg, stamp) == 32);
    assert!(offset_of!(StateMsg, input_seq) == 40);
    assert!(offset_of!(StateMsg, n) == 48);
    assert!(offset_of!(StateMsg, m) == 52);
    assert!(offset_of!(StateMsg, q) == 56);
    assert!(offset_of!(StateMsg, v) == 120);
    assert!(offset_of!(StateMsg, y) == 184);
    assert!(offset_of!(StateMsg, u) == 216);

    assert!(size_of::<ControlInput>() == 160);
    assert!(align_of::<ControlInput>() == 8);
    assert!(offset_of!(ControlInput, schema_version) == 0);
    assert!(offset_of!(ControlInput, status) == 4);
    assert!(offset_of!(ControlInput, session) == 8);
    assert!(offset_of!(ControlInput, seq) == 16);
    assert!(offset_of!(ControlInput, state_seq) == 24);
    assert!(offset_of!(ControlInput, t) == 32);
    assert!(offset_of!(ControlInput, deadline) == 40);
    assert!(offset_of!(ControlInput, stamp) == 48);
    assert!(offset_of!(ControlInput, m) == 56);
    assert!(offset_of!(ControlInput, reserved) == 60);
    assert!(offset_of!(ControlInput, u) == 64);
    assert!(offset_of!(ControlInput, u_ff) == 96);
    assert!(offset_of!(ControlInput, u_fb) == 128);

    assert!(size_of::<ControllerTelemetry>() == 208);
    assert!(offset_of!(ControllerTelemetry, rejected_by_reason) == 176);
    assert!(REJECT_KINDS <= REJECT_SLOTS);
    assert!(offset_of!(ControllerTelemetry, e) == 48);
    assert!(offset_of!(ControllerTelemetry, e_norm) == 80);
    assert!(offset_of!(ControllerTelemetry, funnel) == 88);
    assert!(offset_of!(ControllerTelemetry, lateness) == 96);
    assert!(offset_of!(ControllerTelemetry, deadline_misses) == 120);
    assert!(offset_of!(ControllerTelemetry, gains) == 144);
};

#[cfg(test)]
mod tests {
    use super::*;

    /// The iceoryx2 type name of a payload.
    fn type_name<T: ZeroCopySend>() -> &'static str {
        // SAFETY: `type_name` only returns the name given in `#[type_name(..)]`.
        unsafe { T::type_name() }
    }

    #[test]
    fn every_type_name_ends_with_the_schema_version_of_its_header() {
        let headers = [
            (
                type_name::<StateMsg>(),
                StateMsg::from_measurement(&Measurement::<2, 1>::default(), &Vector::zeros())
                    .schema_version,
            ),
            (
                type_name::<ControlInput>(),
                ControlInput::from_command(&Command::<1>::default()).schema_version,
            ),
            (
                type_name::<ControllerTelemetry>(),
                ControllerTelemetry::default().schema_version,
            ),
        ];
        for (name, version) in headers {
            assert!(
                name.ends_with(&format!(".v{version}")),
                "{name} carries schema_version {version}"
            );
        }
    }
}
