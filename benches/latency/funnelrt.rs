//! `rtt_funnelrt_spin` and `rtt_funnelrt_block`: funnelrt's own round trip, plant state →
//! controller → control input → plant, through the project's message types and services, with
//! the plant side of the plant process ([`PlantLoop::publish_state`], [`PlantLoop::poll_input`])
//! and the controller's whole cycle ([`ControllerLoop::cycle`]: checks, the best law this build
//! has for scenario B, input and telemetry out, log row) on the peer.
//!
//! The processes of a funnelrt run are time-triggered; here the controller instead answers each
//! state as soon as it sees it, so that the row measures the path itself. Busy polling: the
//! controller polls a second subscriber of the state channel to see a state arrive (one extra
//! receive per round trip, counted against funnelrt), the plant polls the input channel.
//! Blocking: each side sleeps in the event service of the channel it waits for
//! ([`WakeupListener::wait`]) and the sender wakes it ([`Wakeup::notify`]).

use funnelrt::controllers::control_law;
use funnelrt::run::best_available_controller;
use funnelrt_controller::process::{ControllerLoop, LoopModel};
use funnelrt_plant::initial::fivebar_initial;
use funnelrt_plant::process::{PlantLoop, PlantLoopModel};
use funnelrt_plant::{PlantConfig, PlantState, SimulatedPlant};
use funnelrt_shared::model::Vector;
use funnelrt_shared::msg::PlantState as StateMsg;
use funnelrt_shared::realtime;
use funnelrt_shared::scenario::{InitialState, Scenario, System, rest_output};
use funnelrt_shared::services::{Channel, Latest, Wakeup, WakeupListener};
use funnelrt_shared::time::Nanos;
use hdrhistogram::Histogram;

use crate::stats::{self, Row};
use crate::sys::{self, Peer};
use crate::{RowSpec, compute};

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

/// The five-bar of scenario B and its rest configuration.
fn fivebar(
    sc: &Scenario,
) -> Result<
    (
        &funnelrt_shared::model::fivebar::FiveBar,
        &Vector<5>,
        &funnelrt_shared::model::fivebar::FiveBar,
    ),
    String,
> {
    match &sc.system {
        System::FiveBar { model, plant, rest } => Ok((model, rest, plant)),
        System::Car { .. } => Err("scenario B is not a five-bar scenario".into()),
    }
}

/// The measuring (plant) side on `spec.ping_core`; the peer runs [`controller`].
pub fn run(spec: &RowSpec, mode: Mode) -> Result<Row, String> {
    let sc = compute::scenario()?;
    let (model, rest, plant_model) = fivebar(&sc)?;
    let (q, v) =
        fivebar_initial(model, plant_model, rest, &InitialState::Rest, None).map_err(err)?;
    let mut plant = SimulatedPlant::new(
        *plant_model,
        &PlantConfig::from_spec(&sc.plant),
        PlantState {
            t: Nanos::ZERO,
            q,
            v,
        },
    )
    .map_err(err)?;
    let prefix = format!("{}/funnelrt", sys::run_tag());
    let (node, ports) = funnelrt_plant::process::open_ports("bench_plant", &prefix).map_err(err)?;
    let period = Nanos::from_secs_f64(sc.control_period());
    let loop_model = PlantLoopModel {
        period,
        input_timeout: Nanos(i64::MAX / 4),
        safe_input: Vector::zeros(),
        input_bound: 1e6,
    };
    let mut pl = PlantLoop::new(loop_model, &mut plant, ports, realtime::session_id(), 16);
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
    let hist = measure(&mut pl, wake.as_ref(), spec);
    peer.terminate(spec.exit_limit())?;
    let law = best_available_controller(&sc);
    let name = match mode {
        Mode::Spin => "rtt_funnelrt_spin",
        Mode::Block => "rtt_funnelrt_block",
    };
    Ok(Row::new(name, hist?, spec.policy.clone())
        .with("law", format!("{} (scenario {})", law.name(), sc.name))
        .with(
            "payload_bytes",
            format!(
                "{}/{}",
                crate::payload::STATE_BYTES,
                crate::payload::INPUT_BYTES
            ),
        ))
}

/// Publishes state `seq` and waits for the input that answers it, until `timeout_at`.
fn bounce<const N: usize, const M: usize, P: funnelrt_plant::Plant<N, M>>(
    pl: &mut PlantLoop<'_, N, M, P>,
    wake: Option<&(Wakeup, WakeupListener)>,
    seq: u64,
    timeout_at: i64,
) -> Result<bool, String> {
    pl.publish_state(seq, realtime::now);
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
            return Ok(true);
        }
        if sys::now_ns() > timeout_at {
            return Ok(false);
        }
    }
}

fn measure<const N: usize, const M: usize, P: funnelrt_plant::Plant<N, M>>(
    pl: &mut PlantLoop<'_, N, M, P>,
    wake: Option<&(Wakeup, WakeupListener)>,
    spec: &RowSpec,
) -> Result<Histogram<u64>, String> {
    let mut seq = 0u64;
    let connect_by = sys::now_ns() + spec.connect_ns();
    loop {
        seq += 1;
        if bounce(pl, wake, seq, sys::now_ns() + 5_000_000)? {
            break;
        }
        if sys::now_ns() > connect_by {
            return Err("the funnelrt controller peer never answered".into());
        }
    }
    let mut hist = stats::histogram();
    let warm_until = sys::now_ns() + spec.warmup_ns();
    let end = warm_until + spec.measure_ns();
    loop {
        seq += 1;
        let t0 = sys::now_ns();
        if !bounce(pl, wake, seq, t0 + spec.reply_timeout_ns())? {
            return Err(format!(
                "the funnelrt controller stopped answering at seq {seq}"
            ));
        }
        let t1 = sys::now_ns();
        if t0 >= warm_until {
            stats::record(&mut hist, t1 - t0);
        }
        if t1 > end {
            return Ok(hist);
        }
    }
}

/// The controller peer: the controller's ports, loop and best available law for B, answering
/// every new state at once, until SIGTERM or `limit_ns`.
pub fn controller(prefix: &str, mode: Mode, limit_ns: i64) -> Result<(), String> {
    realtime::install_termination_handler()?;
    let sc = compute::scenario()?;
    let (model, rest, _) = fivebar(&sc)?;
    let reference = sc.reference(rest_output(model, rest));
    let mut law =
        control_law(best_available_controller(&sc), &sc, model, &reference).map_err(err)?;
    let (node, ports) =
        funnelrt_controller::process::open_ports("bench_controller", prefix).map_err(err)?;
    let loop_model = LoopModel {
        period: Nanos::from_secs_f64(sc.control_period()),
        stale_periods: u32::MAX,
        safe_input: Vector::zeros(),
        state_bound: 1e6,
        reference,
        funnel: sc.funnel,
        t_end: Nanos(i64::MAX),
    };
    let mut lp = ControllerLoop::new(loop_model, law.as_mut(), ports, realtime::session_id(), 16);
    let end = sys::now_ns() + limit_ns;
    let alive = || !realtime::termination_requested() && sys::now_ns() < end;
    match mode {
        Mode::Spin => {
            let probe = Latest::<StateMsg>::open(&node, prefix).map_err(err)?;
            let mut polls = 0u32;
            loop {
                if probe.newest().map_err(|_| "receive failed")?.is_some() {
                    let t = realtime::now();
                    lp.cycle(t, t, realtime::now);
                } else {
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
                if listener
                    .wait(Nanos(100_000_000))
                    .map_err(|_| "wait failed")?
                {
                    let t = realtime::now();
                    lp.cycle(t, t, realtime::now);
                    notifier.notify().map_err(|_| "notify failed")?;
                }
            }
            Ok(())
        }
    }
}
