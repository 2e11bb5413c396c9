//! The checked inbox drains its channel: with a second publisher flooding refused samples on
//! the same channel (a channel keeps one sample per publisher, and one receive returns the
//! first publisher's), every cycle still returns the peer's newest valid sample and counts the
//! flooder's. One receive per cycle would return the flooder's sample every time and starve
//! the receiver of its peer (the flooder fault of issue 27). Real iceoryx2 ports, in process.

use funnelrt_shared::model::Vector;
use funnelrt_shared::msg::{ControlInput, Reject};
use funnelrt_shared::process::{Inbox, Received};
use funnelrt_shared::services::{self, Latest, Sender};
use funnelrt_shared::signals::Command;

/// An input of session 9 with sequence number `seq` and value `u`.
fn input(seq: u64, u: f64) -> ControlInput {
    let mut msg = ControlInput::from_command(&Command::<1> {
        u: Vector::<1>::new(u),
        ..Command::default()
    });
    msg.session = 9;
    msg.seq = seq;
    msg.state_seq = seq;
    msg
}

#[test]
fn a_flooding_second_publisher_starves_neither_the_peer_nor_the_count_of_its_refusals() {
    let prefix = format!("funnelrt-test/inbox_drain-{}", std::process::id());
    let node = services::create_node("inbox_drain").unwrap();
    let mut inbox = Inbox::new(Latest::<ControlInput>::open(&node, &prefix).unwrap());
    // Both orders of connection: the flooder as the first publisher and as the second.
    let first = Sender::<ControlInput>::open(&node, &prefix).unwrap();
    let second = Sender::<ControlInput>::open(&node, &prefix).unwrap();
    let check = |m: &ControlInput| m.check::<1>(10.0);
    let cycles = 20;
    for k in 0..cycles {
        let (flooder, peer) = if k < cycles / 2 {
            (&first, &second)
        } else {
            (&second, &first)
        };
        flooder.send(&input(1000 + k, f64::NAN)).unwrap();
        peer.send(&input(k, 0.1 * k as f64)).unwrap();
        flooder.send(&input(2000 + k, f64::NAN)).unwrap();
        match inbox.receive(check) {
            Received::Newer(m) | Received::NewSession(m) => {
                assert_eq!((m.seq, m.u[0]), (k, 0.1 * k as f64), "cycle {k}")
            }
            other => panic!("cycle {k}: the peer's input was not read: {other:?}"),
        }
    }
    // One refusal per cycle: the flooder's newest sample (its first was overwritten in the
    // channel before the cycle read it).
    let rejected = inbox.rejected();
    assert_eq!(rejected[Reject::NonFinite as usize], cycles, "{rejected:?}");
    assert_eq!(inbox.receive(check), Received::Nothing, "drained");
}
