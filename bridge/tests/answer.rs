//! Answering from the state's callback (`bridge/src/answer.rs`): it waits only while inputs have
//! been following states within the window, puts an input that is there at once, gives up at
//! the window's end and then stops waiting, and shares the input channel with the poll thread
//! so that each input is put once.

mod common;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use funnelrt_bridge::answer::Answer;
use funnelrt_bridge::forward::{self, ChannelStats, Outgoing};
use funnelrt_shared::msg::ControlInput;
use funnelrt_shared::services::{self, IpcThreadsafe, Sender};
use funnelrt_shared::signals::Command;
use funnelrt_shared::time::Nanos;

const WINDOW: Duration = Duration::from_millis(50);

#[test]
fn the_callback_waits_only_while_inputs_follow_states_and_puts_each_input_once() {
    let prefix = format!("funnelrt-test/bridge-answer-{}", std::process::id());
    let pair = common::counting_peer(21_000, forward::key::<ControlInput>(&prefix));
    let received = &pair.received;

    let node = services::create_node_of::<IpcThreadsafe>("bridge_answer").unwrap();
    let stats = Arc::new(ChannelStats::default());
    let input =
        Outgoing::<ControlInput, IpcThreadsafe>::open(&node, &pair.bridge, &prefix, stats.clone())
            .unwrap();
    let answer = Answer::new(Arc::new(input), Nanos(WINDOW.as_nanos() as i64));
    let writer_node = services::create_node("bridge_answer_controller").unwrap();
    let writer = Sender::<ControlInput>::open(&writer_node, &prefix).unwrap();
    let mut msg = ControlInput::from_command(&Command::<2>::default());
    let mut send = |seq: u64| {
        msg.seq = seq;
        writer.send(&msg).unwrap();
    };
    let load = |c: &AtomicU64| c.load(Ordering::Relaxed);

    // Nothing learnt yet: the callback does not take the input, the poll thread does; it came
    // right after the state, so the callback will wait from now on.
    send(1);
    answer.after_state();
    assert_eq!(load(&stats.sent), 0);
    answer.poll();
    assert_eq!((load(&stats.sent), load(&stats.answered)), (1, 0));

    // An input that follows the state is put by the callback; the poll thread finds nothing.
    send(2);
    answer.after_state();
    answer.poll();
    assert_eq!((load(&stats.sent), load(&stats.answered)), (2, 1));

    // No input: the callback waits the whole window, then gives up and stops waiting.
    let t = Instant::now();
    answer.after_state();
    assert!(t.elapsed() >= WINDOW, "gave up after {:?}", t.elapsed());
    send(3);
    let t = Instant::now();
    answer.after_state();
    assert!(t.elapsed() < WINDOW, "waited {:?}", t.elapsed());
    assert_eq!(load(&stats.sent), 2);
    answer.poll();
    assert_eq!((load(&stats.sent), load(&stats.answered)), (3, 1));

    let by = Instant::now() + Duration::from_secs(5);
    while load(received) < 3 && Instant::now() < by {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(load(received), 3, "frames at the peer");
}
