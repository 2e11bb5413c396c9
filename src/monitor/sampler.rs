//! The monitor's reading thread: subscribes to a run's telemetry and plant state (a reader only:
//! it opens existing services, creates none, publishes nothing) and forwards every sample it
//! finds to the display thread.
//!
//! The telemetry channel buffers [`TELEMETRY_BUFFER_SIZE`] samples per subscriber
//! (`shared::services`), so polling every [`POLL`] (sleeping between polls, SCHED_OTHER, no
//! spinning) sees every sample unless the reader is held off for longer than the buffer lasts;
//! samples lost then show as gaps in `seq`, counted by the view. The plant state is latest
//! value: the reader sees the newest at each poll.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use funnelrt_shared::msg::{ControllerTelemetry, StateMsg};
use funnelrt_shared::services::settings::TELEMETRY_BUFFER_SIZE;
use funnelrt_shared::services::{self, Backlog, Latest};

/// The pause between two polls.
pub const POLL: Duration = Duration::from_millis(1);

/// What the reading thread reports.
#[derive(Clone, Copy, Debug)]
pub enum Event {
    /// A controller telemetry sample.
    Telemetry(ControllerTelemetry),
    /// A plant state (for its status bits and time).
    Plant(StateMsg),
    /// The reader stopped: the run ended or could not be attached.
    Ended(EndReason),
}

/// Why the reading thread stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndReason {
    /// No telemetry for the idle timeout after samples had arrived: the run is over.
    Idle,
    /// No telemetry at all within the idle timeout of attaching.
    NothingArrived,
    /// The display thread asked to stop (key press, signal).
    Stopped,
}

/// Opens the subscribers under `prefix` and starts the reading thread; it ends after `idle`
/// without telemetry, or when `stop` is set.
pub fn start(
    prefix: &str,
    idle: Duration,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<(mpsc::Receiver<Event>, std::thread::JoinHandle<()>)> {
    let (tx, rx) = mpsc::channel();
    let (ready_tx, ready_rx) = mpsc::channel();
    let prefix = prefix.to_owned();
    let thread_prefix = prefix.clone();
    // The iceoryx2 ports stay in the thread that uses them.
    let handle = std::thread::Builder::new()
        .name("monitor-reader".into())
        .spawn(move || {
            let prefix = thread_prefix;
            let ports = services::create_node("funnelrt_monitor").and_then(|node| {
                let telemetry = Backlog::<ControllerTelemetry>::attach(&node, &prefix)?;
                let plant = Latest::<StateMsg>::open_existing(&node, &prefix).ok();
                Ok((node, telemetry, plant))
            });
            match ports {
                Ok((_node, telemetry, plant)) => {
                    let _ = ready_tx.send(Ok(()));
                    read(&telemetry, plant.as_ref(), &tx, idle, &stop);
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                }
            }
        })?;
    match ready_rx.recv() {
        Ok(Ok(())) => Ok((rx, handle)),
        Ok(Err(e)) => {
            let _ = handle.join();
            Err(anyhow::anyhow!(
                "cannot attach to the run on service prefix `{prefix}`: {e} (is it running? \
                 `funnelrt monitor` without --services lists the running runs)"
            ))
        }
        Err(_) => anyhow::bail!("the monitor's reading thread ended before attaching"),
    }
}

fn read(
    telemetry: &Backlog<ControllerTelemetry>,
    plant: Option<&Latest<StateMsg>>,
    tx: &mpsc::Sender<Event>,
    idle: Duration,
    stop: &AtomicBool,
) {
    let mut last_sample = Instant::now();
    let mut any = false;
    let reason = loop {
        if stop.load(Ordering::Relaxed) {
            break EndReason::Stopped;
        }
        let mut got = false;
        // Bounded: a full buffer from each of the two publishers (a restarted controller and
        // its dead predecessor).
        for _ in 0..services::settings::MAX_PUBLISHERS * TELEMETRY_BUFFER_SIZE {
            match telemetry.next() {
                Ok(Some(sample)) => {
                    got = true;
                    if tx.send(Event::Telemetry(sample)).is_err() {
                        return;
                    }
                }
                _ => break,
            }
        }
        if let Some(Ok(Some(state))) = plant.map(Latest::newest)
            && tx.send(Event::Plant(state)).is_err()
        {
            return;
        }
        if got {
            last_sample = Instant::now();
            any = true;
        } else if last_sample.elapsed() > idle {
            break if any {
                EndReason::Idle
            } else {
                EndReason::NothingArrived
            };
        }
        std::thread::sleep(POLL);
    };
    let _ = tx.send(Event::Ended(reason));
}
