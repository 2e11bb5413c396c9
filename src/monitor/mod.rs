//! `funnelrt monitor`: a live view of a running run, from the controller's telemetry and the
//! plant's state channel. A reader only: it opens the existing services of the run, creates
//! none, publishes nothing, and the loop does not wait for it (latest-value channels with safe
//! overflow), so it attaches and detaches at any time.
//!
//! Started before the run, it says once that it is waiting and attaches when the run's
//! telemetry appears; when the run ends it shows the run's own figures (its `summary.json`)
//! and waits for the next run, or exits with `--once`.
//!
//! [`sampler`] reads in its own thread; [`view`] folds the samples into what is shown;
//! [`summary`] finds the run's recording and reads its figures; [`record`] writes the CSV and
//! the `--plain` lines; [`tui`] draws the terminal screen.

pub mod record;
pub mod sampler;
pub mod summary;
pub mod tui;
pub mod view;

use std::io::Write as _;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime};

use funnelrt_shared::realtime;
use funnelrt_shared::services::{self, RunningRun};

use sampler::{EndReason, Event};
use view::View;

/// How often the screen or the plain line is refreshed, and the service list polled while
/// waiting for a run.
pub const REFRESH: Duration = Duration::from_millis(100);

/// The line said (once) while no run is there to attach to.
pub const WAITING: &str = "waiting for a funnelrt run…";

/// What `funnelrt monitor` was asked to do.
#[derive(Clone, Debug, PartialEq)]
pub struct MonitorOptions {
    /// Service prefix of the run; `None`: the only running run.
    pub prefix: Option<String>,
    /// One line per refresh on stdout instead of the terminal screen.
    pub plain: bool,
    /// Record every telemetry sample seen into this CSV file.
    pub csv: Option<PathBuf>,
    /// End after this long without telemetry (the run is over).
    pub idle: Duration,
    /// How long to wait for a run to appear; `None`: as long as it takes.
    pub wait_for: Option<Duration>,
    /// Watch one run only: `--plain` exits when it ends, the screen keeps its last picture
    /// until a key instead of following the next run.
    pub once: bool,
}

/// The run to attach to among `running`: the one on the given prefix, or the only one; `None`
/// while there is none (or only `ended`, the run already watched). Several running runs
/// without a prefix are an error that lists them.
pub fn choose_run(
    given: Option<&str>,
    running: Vec<RunningRun>,
    ended: Option<&RunningRun>,
) -> anyhow::Result<Option<RunningRun>> {
    // A run that ended stays listed while its processes finish; the next run on the same
    // prefix has other processes.
    let fresh: Vec<RunningRun> = running
        .into_iter()
        .filter(|r| given.is_none_or(|p| r.prefix == p))
        .filter(|r| {
            ended.is_none_or(|e| e.prefix != r.prefix || !r.pids.iter().any(|p| e.pids.contains(p)))
        })
        .collect();
    match fresh.len() {
        0 | 1 => Ok(fresh.into_iter().next()),
        n => anyhow::bail!(
            "{n} running funnelrt runs; choose one with --services:\n{}",
            fresh
                .iter()
                .map(|r| format!("  funnelrt monitor --services {}", r.prefix))
                .collect::<Vec<_>>()
                .join("\n")
        ),
    }
}

/// Runs the monitor: waits for a run, watches it until it ends (no telemetry for `idle`),
/// shows its figures, and follows the next one (unless `once`); ends on `q`/Esc/Ctrl-C or
/// SIGINT/SIGTERM. Returns the view of the last run watched.
pub fn run(options: &MonitorOptions) -> anyhow::Result<View> {
    realtime::install_termination_handler().map_err(|e| anyhow::anyhow!(e))?;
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
    let mut screen = if options.plain {
        Screen::Plain
    } else {
        Screen::Tui(ratatui::init())
    };
    let result = watch_runs(options, &mut screen, csv.as_mut());
    if let Screen::Tui(_) = screen {
        ratatui::restore();
    }
    if let Some(w) = csv.as_mut() {
        w.flush()?;
    }
    result
}

/// Where the monitor shows what it sees.
enum Screen {
    /// `--plain`: lines on stdout, the waiting line on stderr.
    Plain,
    /// The terminal screen.
    Tui(ratatui::DefaultTerminal),
}

/// Whether a signal or (on the screen, `tui`) a key asked to quit, polled for up to one
/// refresh.
fn quit_requested(tui: bool) -> anyhow::Result<bool> {
    if realtime::termination_requested() {
        return Ok(true);
    }
    match tui {
        false => {
            std::thread::sleep(REFRESH);
            Ok(false)
        }
        true => {
            use crossterm::event::{self, KeyCode, KeyEventKind, KeyModifiers};
            if event::poll(REFRESH)?
                && let event::Event::Key(key) = event::read()?
                && key.kind == KeyEventKind::Press
            {
                let ctrl_c =
                    key.code == KeyCode::Char('c') && key.modifiers.contains(KeyModifiers::CONTROL);
                return Ok(ctrl_c || matches!(key.code, KeyCode::Char('q') | KeyCode::Esc));
            }
            Ok(false)
        }
    }
}

/// The loop over runs: wait, attach, watch, show the end, and again unless `once`.
fn watch_runs(
    options: &MonitorOptions,
    screen: &mut Screen,
    mut csv: Option<&mut impl std::io::Write>,
) -> anyhow::Result<View> {
    // A node first: iceoryx2's directory owned by another user is said now, in words, not
    // after waiting for a run this user could never attach to.
    drop(services::create_node("funnelrt_monitor")?);
    let mut view = View::default();
    let mut ended: Option<RunningRun> = None;
    let started = Instant::now();
    let mut said_waiting = false;
    loop {
        // Wait for a run (the first, or the next after one ended).
        let run = loop {
            if let Some(run) = choose_run(
                options.prefix.as_deref(),
                services::running_runs()?,
                ended.as_ref(),
            )? {
                break run;
            }
            if ended.is_none() && options.wait_for.is_some_and(|w| started.elapsed() >= w) {
                anyhow::bail!(
                    "no running funnelrt run found{} within --wait-for {:.1} s (no live \
                     `<prefix>/telemetry` service); start one with `funnelrt run SCENARIO`",
                    options
                        .prefix
                        .as_deref()
                        .map_or(String::new(), |p| format!(" on service prefix `{p}`")),
                    options.wait_for.unwrap_or_default().as_secs_f64()
                );
            }
            match screen {
                Screen::Plain if !said_waiting => {
                    eprintln!("funnelrt monitor: {WAITING}");
                    said_waiting = true;
                }
                Screen::Plain => {}
                Screen::Tui(terminal) => {
                    let note = if ended.is_some() {
                        format!("run ended; {WAITING}")
                    } else {
                        WAITING.to_owned()
                    };
                    let prefix = options.prefix.as_deref().unwrap_or("");
                    terminal.draw(|frame| tui::draw(frame, prefix, &view, &note))?;
                }
            }
            if quit_requested(matches!(screen, Screen::Tui(_)))? {
                return Ok(view);
            }
        };
        let attached_at = SystemTime::now();
        let mut out_dir = summary::out_dir_of(&run.pids);
        let stop = Arc::new(AtomicBool::new(false));
        let (events, reader) = match sampler::start(&run.prefix, options.idle, stop.clone()) {
            Ok(started) => started,
            // The run ended between the list and the attach: wait for the next.
            Err(_) if !services::running_prefixes()?.contains(&run.prefix) => {
                ended = Some(run);
                continue;
            }
            Err(e) => return Err(e),
        };
        view = View::default();
        let reason = match screen {
            Screen::Plain => plain_loop(
                &run.prefix,
                &events,
                &mut view,
                &mut out_dir,
                csv.as_deref_mut(),
            ),
            Screen::Tui(terminal) => tui_loop(
                terminal,
                &run.prefix,
                &events,
                &mut view,
                &mut out_dir,
                csv.as_deref_mut(),
            ),
        };
        stop.store(true, Ordering::Relaxed);
        let _ = reader.join();
        match reason? {
            EndReason::Stopped => return Ok(view),
            EndReason::NothingArrived => anyhow::bail!(
                "attached to `{}`, but no telemetry arrived within {:.1} s",
                run.prefix,
                options.idle.as_secs_f64()
            ),
            EndReason::Idle => {}
        }
        // The run ended: its own figures, from the summary the launcher writes.
        if let Screen::Tui(terminal) = screen {
            terminal.draw(|frame| {
                tui::draw(frame, &run.prefix, &view, "run ended; reading its summary")
            })?;
        }
        view.run_figures =
            out_dir.and_then(|d| summary::wait_for_figures(&d, attached_at, summary::SUMMARY_WAIT));
        match screen {
            Screen::Plain => {
                let mut stdout = std::io::stdout().lock();
                writeln!(stdout, "{}", record::plain_end_line(&view))?;
                stdout.flush()?;
                if options.once {
                    return Ok(view);
                }
            }
            Screen::Tui(terminal) if options.once => loop {
                terminal.draw(|frame| tui::draw(frame, &run.prefix, &view, "run ended"))?;
                if quit_requested(true)? {
                    return Ok(view);
                }
            },
            Screen::Tui(_) => {}
        }
        ended = Some(run);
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

/// Looks up the run's output directory while it is not known (the processes that tell it may
/// open their ports after the monitor attached).
fn find_out_dir(prefix: &str, out_dir: &mut Option<PathBuf>) {
    if out_dir.is_none() {
        *out_dir = summary::out_dir_of_run(prefix);
    }
}

fn plain_loop(
    prefix: &str,
    events: &mpsc::Receiver<Event>,
    view: &mut View,
    out_dir: &mut Option<PathBuf>,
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
        find_out_dir(prefix, out_dir);
        writeln!(stdout, "{}", record::plain_line(view, late_max))?;
        stdout.flush()?;
    }
}

fn tui_loop(
    terminal: &mut ratatui::DefaultTerminal,
    prefix: &str,
    events: &mpsc::Receiver<Event>,
    view: &mut View,
    out_dir: &mut Option<PathBuf>,
    mut csv: Option<&mut impl std::io::Write>,
) -> anyhow::Result<EndReason> {
    use crossterm::event::{self, KeyCode, KeyEventKind, KeyModifiers};
    loop {
        if realtime::termination_requested() {
            return Ok(EndReason::Stopped);
        }
        if let Some(reason) = drain(events, view, csv.as_deref_mut())?.0 {
            return Ok(reason);
        }
        find_out_dir(prefix, out_dir);
        terminal.draw(|frame| tui::draw(frame, prefix, view, "attached"))?;
        if event::poll(REFRESH)?
            && let event::Event::Key(key) = event::read()?
            && key.kind == KeyEventKind::Press
        {
            let ctrl_c =
                key.code == KeyCode::Char('c') && key.modifiers.contains(KeyModifiers::CONTROL);
            if ctrl_c || matches!(key.code, KeyCode::Char('q') | KeyCode::Esc) {
                return Ok(EndReason::Stopped);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(prefix: &str, pids: &[i32]) -> RunningRun {
        RunningRun {
            prefix: prefix.into(),
            pids: pids.to_vec(),
        }
    }

    #[test]
    fn the_run_that_ended_is_not_chosen_again_but_the_next_on_its_prefix_is() {
        let ended = run("p", &[10, 11]);
        assert_eq!(
            choose_run(None, vec![ended.clone()], Some(&ended)).unwrap(),
            None
        );
        let next = run("p", &[20, 21]);
        assert_eq!(
            choose_run(Some("p"), vec![next.clone()], Some(&ended)).unwrap(),
            Some(next)
        );
    }

    #[test]
    fn a_given_prefix_picks_its_run_and_several_runs_without_one_are_listed() {
        let (a, b) = (run("a", &[1]), run("b", &[2]));
        assert_eq!(
            choose_run(Some("b"), vec![a.clone(), b.clone()], None).unwrap(),
            Some(b.clone())
        );
        assert_eq!(choose_run(Some("c"), vec![a.clone()], None).unwrap(), None);
        let err = choose_run(None, vec![a, b], None).unwrap_err().to_string();
        assert!(
            err.contains("--services a") && err.contains("--services b"),
            "{err}"
        );
    }
}
