//! Time as data: integer nanoseconds in a newtype, so that sample instants are exact
//! (k · T with T an integer number of ns) and every step takes its time from the caller.

use std::ops::{Add, Sub};

/// A time stamp or a duration in integer nanoseconds.
///
/// `repr(transparent)`: it travels in IPC messages as a plain `i64` (the wire floor's `msg.rs`).
#[repr(transparent)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Nanos(pub i64);

// SAFETY: `Nanos` is `#[repr(transparent)]` over an `i64`: plain data, no pointers, so a copy in
// shared memory read by another process is the same value.
#[cfg(feature = "zero-copy")]
unsafe impl iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend for Nanos {}

impl Nanos {
    /// Zero.
    pub const ZERO: Self = Self(0);

    /// The nearest whole number of nanoseconds to `seconds`.
    pub fn from_secs_f64(seconds: f64) -> Self {
        Self((seconds * 1e9).round() as i64)
    }

    /// The value in seconds.
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }

    /// `self · k`, for sample instants t_k = k · T.
    pub fn times(self, k: i64) -> Self {
        Self(self.0 * k)
    }
}

impl Add for Nanos {
    type Output = Self;
    fn add(self, rhs: Self) -> Self {
        Self(self.0 + rhs.0)
    }
}

impl Sub for Nanos {
    type Output = Self;
    fn sub(self, rhs: Self) -> Self {
        Self(self.0 - rhs.0)
    }
}
