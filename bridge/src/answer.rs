//! Answering from the callback, on the controller's host: right after zenoh's callback published
//! a received state into iceoryx2, the controller's input for it may follow within the
//! controller's compute time. The callback then polls the input channel for a short bounded
//! window and puts the input on zenoh itself, from the thread that is awake anyway, instead of
//! leaving it to the poll thread's next wake-up (`--poll-us`) on whichever core that thread
//! sleeps.
//!
//! Only while inputs have been following states within the window: a state-triggered
//! controller (one that answers each state at once, as in `cargo bench --bench latency`'s
//! `rtt_funnelrt_tunnel`). A time-triggered controller (funnelrt's own, which takes the state
//! at its deadline, a quarter period after the plant published it) answers later than the
//! window; the poll thread, which forwards its inputs, sees that and the callback does not
//! wait at all. The poll thread stays the fallback for every input not taken in the window;
//! both poll the same iceoryx2 subscriber behind [`Outgoing`]'s try-flag, so each input is put
//! once and in order.
//!
//! The wait spins (a sleeping wait would cost the wake-up it is there to save), at zenoh's
//! priority: so it runs only when the bridge is pinned (`funnelrt bridge --core`) to a core
//! that is not the controller's, which it would otherwise hold off while waiting for it.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};

use funnelrt_shared::msg::ControlInput;
use funnelrt_shared::realtime;
use funnelrt_shared::services::IpcThreadsafe;
use funnelrt_shared::time::Nanos;

use crate::forward::{ChannelStats, Outgoing, Polled};

/// How long the other poller may hold the input channel before the callback stops waiting for
/// it: a poll takes about a µs; longer means its thread was preempted, possibly by this one.
const BUSY_GIVE_UP: Nanos = Nanos(5_000);

/// The input channel of the controller's host, polled by both the poll thread and the state's
/// zenoh callback.
pub struct Answer {
    input: Arc<Outgoing<ControlInput, IpcThreadsafe>>,
    window: Nanos,
    /// True while the last input came within `window` of the state before it.
    prompt: AtomicBool,
    /// When the callback last published a state (local clock, ns).
    last_state: AtomicI64,
}

impl Answer {
    /// Answers on `input` within `window` of each state.
    pub fn new(input: Arc<Outgoing<ControlInput, IpcThreadsafe>>, window: Nanos) -> Self {
        Self {
            input,
            window,
            prompt: AtomicBool::new(false),
            last_state: AtomicI64::new(i64::MIN / 2),
        }
    }

    /// On zenoh's callback, right after a state was published locally: while inputs are
    /// prompt, waits up to the window for the next one and puts it. Bounded by the window.
    ///
    /// # Allocation
    /// None but zenoh's own copy per put (as [`Outgoing::poll`]).
    pub fn after_state(&self) {
        let start = realtime::now();
        self.last_state.store(start.0, Ordering::Relaxed);
        if !self.prompt.load(Ordering::Relaxed) {
            return;
        }
        let end = start + self.window;
        let mut busy_since: Option<Nanos> = None;
        loop {
            let polled = self.input.poll();
            let now = realtime::now();
            match polled {
                Polled::Sent => {
                    ChannelStats::bump(&self.input.stats().answered);
                    return;
                }
                Polled::Busy => {
                    if now - *busy_since.get_or_insert(now) > BUSY_GIVE_UP {
                        return;
                    }
                }
                Polled::Nothing => busy_since = None,
            }
            if now > end {
                self.prompt.store(false, Ordering::Relaxed);
                return;
            }
            core::hint::spin_loop();
        }
    }

    /// On the poll thread, each round: forwards an input the callback did not take, and learns
    /// from its delay after the last state whether the callback should wait for the next one.
    pub fn poll(&self) {
        if self.input.poll() == Polled::Sent {
            let delay = realtime::now().0 - self.last_state.load(Ordering::Relaxed);
            self.prompt.store(delay <= self.window.0, Ordering::Relaxed);
        }
    }
}
