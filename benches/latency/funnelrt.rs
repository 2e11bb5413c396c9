//! `rtt_funnelrt_spin` and `rtt_funnelrt_block`: funnelrt's own round trip, plant state →
//! controller → control input → plant, through the project's message types and services, with
//! the plant side of the plant process ([`PlantLoop::publish_state`], [`PlantLoop::poll_input`])
//! and the controller's whole cycle on the peer (state checks, the best law this build has for
//! scenario B, input and telemetry out, log row).
//!
//! The processes of a funnelrt run are time-triggered; here the controller instead answers each
//! state as soon as it arrives ([`ControllerLoop::cycle_on_new_state`]), so that the row
//! measures the path itself. Busy polling: the controller polls the state channel, the plant the
//! input channel. Blocking: each side sleeps in the event service of the channel it waits for
//! ([`WakeupListener::wait`]) and the sender wakes it ([`Wakeup::notify`]). Each row also
//! carries its three legs from the messages' stamps: state hop, controller, input hop.

use funnelrt_controller::process::{ControllerLoop, LoopModel};
use funnelrt_plant_process::{PlantLoop, PlantLoopModel};
use funnelrt_shared::model::Vector;
use funnelrt_shared::realtime;
use funnelrt_shared::services::{Channel, Wakeup, WakeupListener};
use funnelrt_shared::time::Nanos;
use hdrhistogram::Histogram;

use crate::RowSpec;
use crate::scenario_b::B;
use crate::stats::{self, Row};
use crate::sys::{self, Peer};

/// How both sides wait for the other.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Busy polling.
    Spin,
    /// Event-service wake-up.
    Block,
}

impl Mode {
    fn arg(self) -> &'static str {
        match self {
            Mode::Spin => "spin",
            Mode::Block => "block",
        }
    }

    /// Parses the peer's `--mode`.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "spin" => Ok(Mode::Spin),
            "block" => Ok(Mode::Block),
            _ => Err(format!("--mode {s}: expected spin or block")),
        }
    }
}

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// The plant loop's fixed part: the scenario's period, inputs never stale, no bound hit.
fn plant_loop_model(b: &B) -> PlantLoopModel<2> {
    PlantLoopModel {
        period: b.period(),
        input_timeout: Nanos(i64::MAX / 4),
        safe_input: Vector::zeros(),
        input_bound: 1e6,
    }
}

/// The controller loop's fixed part for B: states never stale, the run never done.
fn controller_loop_model(b: &B) -> LoopModel<2> {
    LoopModel {
        period: b.period(),
        stale_periods: u32::MAX,
        stale_grace_periods: 0,
        safe_input: Vector::zeros(),
        state_bound: 1e6,
        t_end: Nanos(i64::MAX),
    }
}

/// The measuring (plant) side on `spec.ping_core`; the peer runs [`controller`].
pub fn run(spec: &RowSpec, mode: Mode) -> Result<Row, String> {
    let b = B::load()?;
    let mut plant = b.plant()?;
    let prefix = format!("{}/funnelrt", sys::run_tag());
    let (node, ports) = funnelrt_plant_process::open_ports("bench_plant", &prefix).map_err(err)?;
    let session = realtime::session_id();
    let mut pl = PlantLoop::new(plant_loop_model(&b), &mut plant, ports, session, 16);
    let wake = match mode {
        Mode::Spin => None,
        Mode::Block => Some((
            Wakeup::open(&node, &prefix, Channel::PlantState).map_err(err)?,
            WakeupListener::open(&node, &prefix, Channel::ControlInput).map_err(err)?,
        )),
    };
    let peer = Peer::spawn(
        "funnelrt-controller",
        &spec.peer_args(&[("--path", &prefix), ("--mode", mode.arg())]),
    )?;
    let split = measure(&mut pl, wake.as_ref(), spec);
    peer.terminate(spec.exit_limit())?;
    let split = split?;
    let name = match mode {
        Mode::Spin => "rtt_funnelrt_spin",
        Mode::Block => "rtt_funnelrt_block",
    };
    Ok(Row::new(name, split.round_trip, spec.policy.clone())
        .with_part("state_hop", split.state_hop)
        .with_part("controller", split.controller)
        .with_part("input_hop", split.input_hop)
        .with(
            "law",
            format!("{} (scenario {})", b.choice.name(), b.sc.name),
        )
        .with("payload_bytes", crate::payload::sizes()))
}

/// The round trips of one row and their three legs, from the stamps on the messages (one
/// host, one CLOCK_MONOTONIC): the state's publication stamp → the controller's wake-up on it
/// (the input's `deadline` in state-triggered operation) → the input's publication stamp → the
/// plant's receipt.
struct Split {
    round_trip: Histogram<u64>,
    state_hop: Histogram<u64>,
    controller: Histogram<u64>,
    input_hop: Histogram<u64>,
}

/// Publishes state `seq` and waits for the input that answers it, until `timeout_at`. Returns
/// the state's publication stamp when answered.
fn bounce<const N: usize, const M: usize, P: funnelrt_plant::Plant<N, M>>(
    pl: &mut PlantLoop<'_, N, M, P>,
    wake: Option<&(Wakeup, WakeupListener)>,
    seq: u64,
    timeout_at: i64,
) -> Result<Option<Nanos>, String> {
    let published = pl.publish_state(seq, realtime::now);
    if let Some((notifier, _)) = wake {
        notifier.notify().map_err(|_| "notify failed")?;
    }
    loop {
        if let Some((_, listener)) = wake {
            let left = (timeout_at - sys::now_ns()).max(0);
            listener
                .wait(Nanos(left.min(100_000_000)))
                .map_err(|_| "wait failed")?;
        }
        pl.poll_input(realtime::now());
        if pl.input().is_some_and(|i| i.state_seq == seq) {
            return Ok(Some(published));
        }
        if sys::now_ns() > timeout_at {
            return Ok(None);
        }
    }
}

fn measure<const N: usize, const M: usize, P: funnelrt_plant::Plant<N, M>>(
    pl: &mut PlantLoop<'_, N, M, P>,
    wake: Option<&(Wakeup, WakeupListener)>,
    spec: &RowSpec,
) -> Result<Split, String> {
    let mut seq = 0u64;
    let connect_by = sys::now_ns() + spec.connect_ns();
    loop {
        seq += 1;
        if bounce(pl, wake, seq, sys::now_ns() + 5_000_000)?.is_some() {
            break;
        }
        if sys::now_ns() > connect_by {
            return Err("the funnelrt controller peer never answered".into());
        }
    }
    let mut split = Split {
        round_trip: stats::histogram(),
        state_hop: stats::histogram(),
        controller: stats::histogram(),
        input_hop: stats::histogram(),
    };
    let warm_until = sys::now_ns() + spec.warmup_ns();
    let end = warm_until + spec.measure_ns();
    loop {
        seq += 1;
        let t0 = sys::now_ns();
        let Some(published) = bounce(pl, wake, seq, t0 + spec.reply_timeout_ns())? else {
            return Err(format!(
                "the funnelrt controller stopped answering at seq {seq}"
            ));
        };
        let t1 = sys::now_ns();
        if t0 >= warm_until {
            let input = pl.input().expect("bounce returned an answered input");
            stats::record(&mut split.round_trip, t1 - t0);
            stats::record(&mut split.state_hop, (input.deadline - published).0);
            stats::record(&mut split.controller, (input.stamp - input.deadline).0);
            stats::record(&mut split.input_hop, t1 - input.stamp.0);
        }
        if t1 > end {
            return Ok(split);
        }
    }
}

/// The measuring side of `rtt_funnelrt_tunnel` as a process on the plant's test host
/// (`crate::tunnel`): [`run`]'s plant side in spin mode on `prefix`, the round trips written
/// to `out`.
pub fn tunnel_ping(prefix: &str, warmup_ms: u64, measure_ms: u64, out: &str) -> Result<(), String> {
    let b = B::load()?;
    let mut plant = b.plant()?;
    let (_node, ports) = funnelrt_plant_process::open_ports("bench_plant", prefix).map_err(err)?;
    let session = realtime::session_id();
    let mut pl = PlantLoop::new(plant_loop_model(&b), &mut plant, ports, session, 16);
    let spec = RowSpec {
        ping_core: 0,
        peer_core: 0,
        warmup_ms,
        measure_ms,
        policy: crate::stats::Policy(String::new()),
    };
    let split = measure(&mut pl, None, &spec)?;
    crate::tunnel::write_samples(&split.round_trip, out)
}

/// The controller peer: the controller's ports, loop and best available law for B, answering
/// every new state at once, until SIGTERM or `limit_ns`.
pub fn controller(prefix: &str, mode: Mode, limit_ns: i64) -> Result<(), String> {
    realtime::install_termination_handler().map_err(|e| e.to_string())?;
    let b = B::load()?;
    let mut law = b.law()?;
    let (node, ports) =
        funnelrt_controller::process::open_ports("bench_controller", prefix).map_err(err)?;
    let session = realtime::session_id();
    let mut lp = ControllerLoop::new(controller_loop_model(&b), law.as_mut(), ports, session, 16);
    let end = sys::now_ns() + limit_ns;
    let alive = || !realtime::termination_requested() && sys::now_ns() < end;
    match mode {
        Mode::Spin => {
            let mut polls = 0u32;
            loop {
                if lp.cycle_on_new_state(realtime::now).is_none() {
                    polls = polls.wrapping_add(1);
                    if polls.is_multiple_of(256) && !alive() {
                        return Ok(());
                    }
                }
            }
        }
        Mode::Block => {
            let listener = WakeupListener::open(&node, prefix, Channel::PlantState).map_err(err)?;
            let notifier = Wakeup::open(&node, prefix, Channel::ControlInput).map_err(err)?;
            while alive() {
                let woken = listener
                    .wait(Nanos(100_000_000))
                    .map_err(|_| "wait failed")?;
                if woken && lp.cycle_on_new_state(realtime::now).is_some() {
                    notifier.notify().map_err(|_| "notify failed")?;
                }
            }
            Ok(())
        }
    }
}

/// `compute_{plant_publish,controller_cycle,plant_poll_input}_b`: the three pieces of the
/// round trip's work, timed call by call in one process on one core with the real ports (no
/// cross-core transfer, no waiting): what funnelrt adds to the transport's round trip.
pub fn costs(b: &B, secs: f64) -> Result<Vec<Row>, String> {
    let prefix = format!("{}/costs", sys::run_tag());
    let mut plant = b.plant()?;
    let (_pn, pports) =
        funnelrt_plant_process::open_ports("bench_costs_plant", &prefix).map_err(err)?;
    let mut law = b.law()?;
    let (_cn, cports) =
        funnelrt_controller::process::open_ports("bench_costs_ctrl", &prefix).map_err(err)?;
    let mut pl = PlantLoop::new(
        plant_loop_model(b),
        &mut plant,
        pports,
        realtime::session_id(),
        16,
    );
    let mut lp = ControllerLoop::new(
        controller_loop_model(b),
        law.as_mut(),
        cports,
        realtime::session_id(),
        16,
    );
    let mut h = [stats::histogram(), stats::histogram(), stats::histogram()];
    let end = sys::now_ns() + (secs * 1e9) as i64;
    let mut seq = 0u64;
    let mut unanswered = 0u64;
    while sys::now_ns() < end {
        seq += 1;
        let t0 = sys::now_ns();
        pl.publish_state(seq, realtime::now);
        let t1 = sys::now_ns();
        lp.cycle(Nanos(t1), Nanos(t1), realtime::now);
        let t2 = sys::now_ns();
        pl.poll_input(Nanos(t2));
        let t3 = sys::now_ns();
        if pl.input().is_none_or(|i| i.state_seq != seq) {
            unanswered += 1;
        }
        for (hist, dt) in h.iter_mut().zip([t1 - t0, t2 - t1, t3 - t2]) {
            stats::record(hist, dt);
        }
    }
    if unanswered > 0 {
        return Err(format!(
            "{unanswered} of {seq} states were not answered in the same cycle"
        ));
    }
    let policy = sys::policy();
    let law = b.choice.name();
    let [a, b, c] = h;
    Ok(vec![
        Row::new("compute_plant_publish_b", a, policy.clone()),
        Row::new("compute_controller_cycle_b", b, policy.clone()).with("law", law),
        Row::new("compute_plant_poll_input_b", c, policy),
    ])
}
