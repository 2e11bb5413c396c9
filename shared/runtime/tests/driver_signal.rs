//! The loop driver ends a loop on SIGTERM: the signal handler's flag is checked before each
//! wait and a wait cut short by the signal goes round to that check. A binary of its own: the
//! flag, once set, stays set for the whole process.

use funnelrt_model::time::Nanos;
use funnelrt_runtime::driver::{Behind, End, Flow, Limits, Pace, Periodic, drive};
use funnelrt_wire::realtime::{self, WaitMode};

/// Raises SIGTERM in cycle `at`, then goes on.
struct RaisesAt {
    at: u64,
}

impl Periodic for RaisesAt {
    type Stop = ();

    fn cycle(&mut self, k: u64, _deadline: Nanos, _wake: Nanos) -> Flow<()> {
        if k == self.at {
            // SAFETY: raising a signal whose handler (installed above) only sets a flag.
            assert_eq!(unsafe { libc::raise(libc::SIGTERM) }, 0);
        }
        Flow::Next
    }
}

#[test]
fn a_termination_signal_ends_the_loop_before_the_next_cycle() {
    realtime::install_termination_handler().unwrap();
    let pace = Pace {
        period: Nanos(1_000_000),
        wait: WaitMode::Sleep,
        spin: Nanos(0),
        behind: Behind::Skip,
    };
    let limits = Limits {
        cycles: Some(1000),
        duration: None,
    };
    let ran = drive(&mut RaisesAt { at: 3 }, realtime::now(), &pace, &limits);
    assert_eq!((ran.end, ran.cycles), (End::Signal, 4));
}
