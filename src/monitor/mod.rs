//! `funnelrt monitor`: a live view of a running run, from the controller's telemetry and the
//! plant's state channel. A reader only: it opens the existing services of the run, creates
//! none, publishes nothing, and the loop does not wait for it (latest-value channels with safe
//! overflow), so it attaches and detaches at any time.
//!
//! [`sampler`] reads in its own thread; [`view`] folds the samples into what is shown;
//! [`record`] writes the CSV and the `--plain` lines; [`tui`] draws the terminal screen.

pub mod record;
pub mod sampler;
pub mod tui;
pub mod view;

use std::io::Write as _;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use funnelrt_shared::realtime;
use funnelrt_shared::services;

use sampler::{EndReason, Event};
use view::View;

/// How often the screen or the plain line is refreshed.
pub const REFRESH: Duration = Duration::from_millis(100);

/// What `funnelrt monitor` was asked to do.
#[derive(Clone, Debug, PartialEq)]
pub struct MonitorOptions {
    /// Service prefix of the run; `None`: find the running runs.
    pub prefix: Option<String>,
    /// One line per refresh on stdout instead of the terminal screen.
    pub plain: bool,
    /// Record every telemetry sample seen into this CSV file.
    pub csv: Option<PathBuf>,
    /// End after this long without telemetry (the run is over).
    pub idle: Duration,
}

/// The prefix to attach to: the given one, or the only running run. Several running runs are
/// listed in the error.
pub fn choose_prefix(given: Option<&str>) -> anyhow::Result<String> {
    if let Some(p) = given {
        return Ok(p.to_owned());
    }
    let running = services::running_prefixes()?;
    match running.as_slice() {
        [only] => Ok(only.clone()),
        [] => anyhow::bail!(
            "no running funnelrt run found (no live `<prefix>/telemetry` service); start one \
             with `funnelrt run SCENARIO` or pass --services PREFIX"
        ),
        many => anyhow::bail!(
            "{} running funnelrt runs; choose one with --services:\n{}",
            many.len(),
            many.iter()
                .map(|p| format!("  funnelrt monitor --services {p}"))
                .collect::<Vec<_>>()
                .join("\n")
        ),
    }
}

/// Runs the monitor until the run ends (no telemetry for `idle`), `q`/Esc/Ctrl-C, or
/// SIGINT/SIGTERM. Returns the final view.
pub fn run(options: &MonitorOptions) -> anyhow::Result<View> {
    let prefix = choose_prefix(options.prefix.as_deref())?;
    realtime::install_termination_handler().map_err(|e| anyhow::anyhow!(e))?;
    let stop = Arc::new(AtomicBool::new(false));
    let (events, reader) = sampler::start(&prefix, options.idle, stop.clone())?;
    let mut csv = match &options.csv {
        Some(path) => {
            let file = std::fs::File::create(path)
                .map_err(|e| anyhow::anyhow!("--csv {}: {e}", path.display()))?;
            let mut w = std::io::BufWriter::new(file);
            writeln!(w, "{}", record::csv_header())?;
            Some(w)
        }
        None => None,
    };
    let mut view = View::default();
    let result = if options.plain {
        plain_loop(&events, &mut view, csv.as_mut())
    } else {
        tui_loop(&prefix, &events, &mut view, csv.as_mut())
    };
    stop.store(true, Ordering::Relaxed);
    let _ = reader.join();
    if let Some(w) = csv.as_mut() {
        w.flush()?;
    }
    match result? {
        EndReason::NothingArrived => anyhow::bail!(
            "attached to `{prefix}`, but no telemetry arrived within {:.1} s",
            options.idle.as_secs_f64()
        ),
        EndReason::Idle | EndReason::Stopped => Ok(view),
    }
}

/// Takes every pending event into the view and the CSV; returns the reader's end, if it
/// ended, and the largest lateness among the samples taken (µs).
fn drain(
    events: &mpsc::Receiver<Event>,
    view: &mut View,
    mut csv: Option<&mut impl std::io::Write>,
) -> anyhow::Result<(Option<EndReason>, f64)> {
    let mut late_max = f64::NAN;
    loop {
        match events.try_recv() {
            Ok(Event::Telemetry(s)) => {
                view.telemetry(&s);
                late_max = late_max.max(s.lateness.0 as f64 / 1e3);
                if let Some(w) = csv.as_deref_mut() {
                    record::write_csv_row(w, &s)?;
                }
            }
            Ok(Event::Plant(s)) => view.plant(&s),
            Ok(Event::Ended(reason)) => return Ok((Some(reason), late_max)),
            Err(mpsc::TryRecvError::Empty) => return Ok((None, late_max)),
            Err(mpsc::TryRecvError::Disconnected) => {
                return Ok((Some(EndReason::Stopped), late_max));
            }
        }
    }
}

fn plain_loop(
    events: &mpsc::Receiver<Event>,
    view: &mut View,
    mut csv: Option<&mut impl std::io::Write>,
) -> anyhow::Result<EndReason> {
    let mut next = Instant::now() + REFRESH;
    let mut stdout = std::io::stdout().lock();
    loop {
        if realtime::termination_requested() {
            return Ok(EndReason::Stopped);
        }
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        next += REFRESH;
        let (ended, late_max) = drain(events, view, csv.as_deref_mut())?;
        if let Some(reason) = ended {
            return Ok(reason);
        }
        writeln!(stdout, "{}", record::plain_line(view, late_max))?;
        stdout.flush()?;
    }
}

fn tui_loop(
    prefix: &str,
    events: &mpsc::Receiver<Event>,
    view: &mut View,
    mut csv: Option<&mut impl std::io::Write>,
) -> anyhow::Result<EndReason> {
    use crossterm::event::{self, KeyCode, KeyEventKind, KeyModifiers};
    let mut terminal = ratatui::init();
    let mut ended = None;
    let result = (|| loop {
        if realtime::termination_requested() {
            return Ok(EndReason::Stopped);
        }
        if ended.is_none() {
            ended = drain(events, view, csv.as_deref_mut())?.0;
        }
        // The run is over: keep its last picture on screen until a key ends the monitor.
        let note = match ended {
            None => "attached",
            Some(EndReason::Idle) => "run ended",
            Some(EndReason::NothingArrived) => return Ok(EndReason::NothingArrived),
            Some(EndReason::Stopped) => return Ok(EndReason::Stopped),
        };
        terminal.draw(|frame| tui::draw(frame, prefix, view, note))?;
        if event::poll(REFRESH)?
            && let event::Event::Key(key) = event::read()?
            && key.kind == KeyEventKind::Press
        {
            let ctrl_c =
                key.code == KeyCode::Char('c') && key.modifiers.contains(KeyModifiers::CONTROL);
            if ctrl_c || matches!(key.code, KeyCode::Char('q') | KeyCode::Esc) {
                return Ok(ended.unwrap_or(EndReason::Stopped));
            }
        }
    })();
    ratatui::restore();
    result
}
