//! The wire floor of funnelrt: the `repr(C)` messages between the processes (versioned, plain
//! data), the iceoryx2 services they travel on (declared once, opened with one function), the
//! bounded log of the loops, the checked inbox of a channel, and the real-time preparation of a process (clock, absolute-deadline
//! waits, pinning, SCHED_FIFO, mlockall, termination signals).
//!
//! It depends on the model floor for the signals and time the messages carry, and on iceoryx2
//! and libc; nothing of the setup side (scenario files, serde, command lines).
//! `docs/architecture.md` §4 step 2 says why this is a crate of its own.
#![deny(missing_docs)]

pub mod bounded_log;
pub mod inbox;
pub mod msg;
pub mod realtime;
pub mod services;
