//! The monitor's terminal screen (ratatui): ‖e‖ against the funnel over the last seconds on a
//! log scale, the run's figures and counters, and the wake-up lateness histogram.

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Style};
use ratatui::symbols::Marker;
use ratatui::text::Line;
use ratatui::widgets::{Axis, BarChart, Block, Chart, Dataset, GraphType, Paragraph};

use super::view::{
    LATENESS_EDGES_US, PLANT_BITS, View, WINDOW_S, control_bits, plant_bits, rejected_reasons,
};

/// Draws the whole screen for `view` of the run on `prefix`.
pub fn draw(frame: &mut Frame, prefix: &str, view: &View, note: &str) {
    let [header, body, bottom] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Min(10),
        Constraint::Length(9),
    ])
    .areas(frame.area());
    let [chart_area, figures_area] =
        Layout::horizontal([Constraint::Min(40), Constraint::Length(44)]).areas(body);

    frame.render_widget(
        Paragraph::new(format!("funnelrt monitor  {prefix}  {note}  (q: quit)")),
        header,
    );
    draw_chart(frame, chart_area, view);
    frame.render_widget(
        Paragraph::new(figures(view)).block(Block::bordered().title("run")),
        figures_area,
    );
    draw_lateness(frame, bottom, view);
}

/// log10 of a positive value, or `None` (a log scale has no place for 0 or NaN).
fn log10(x: f64) -> Option<f64> {
    (x > 0.0 && x.is_finite()).then(|| x.log10())
}

fn draw_chart(frame: &mut Frame, area: ratatui::layout::Rect, view: &View) {
    let error: Vec<(f64, f64)> = view
        .points
        .iter()
        .filter_map(|p| Some((p.t, log10(p.e_norm)?)))
        .collect();
    let funnel: Vec<(f64, f64)> = view
        .points
        .iter()
        .filter_map(|p| Some((p.t, log10(p.funnel)?)))
        .collect();
    let t_end = view.points.back().map_or(WINDOW_S, |p| p.t.max(WINDOW_S));
    let (lo, hi) = error
        .iter()
        .chain(&funnel)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &(_, y)| {
            (lo.min(y), hi.max(y))
        });
    let (lo, hi) = if lo.is_finite() {
        (lo.floor(), hi.ceil().max(lo.floor() + 1.0))
    } else {
        (-4.0, 0.0)
    };
    let y_labels: Vec<String> = (lo as i32..=hi as i32).map(|k| format!("1e{k}")).collect();
    let datasets = vec![
        Dataset::default()
            .name("funnel")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::default().fg(Color::Yellow))
            .data(&funnel),
        Dataset::default()
            .name("|e|")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::default().fg(Color::Cyan))
            .data(&error),
    ];
    let chart = Chart::new(datasets)
        // The legend is in the title: ratatui's legend box would cover the curves.
        .legend_position(None)
        .block(Block::bordered().title(format!(
            "|e| (cyan) and the funnel (yellow), m, log scale, last {WINDOW_S} s"
        )))
        .x_axis(
            Axis::default()
                .title("t (s)")
                .bounds([t_end - WINDOW_S, t_end])
                .labels([format!("{:.1}", t_end - WINDOW_S), format!("{t_end:.1}")]),
        )
        .y_axis(Axis::default().bounds([lo, hi]).labels(y_labels));
    frame.render_widget(chart, area);
}

fn figures(view: &View) -> Vec<Line<'static>> {
    let Some(s) = &view.latest else {
        return vec![Line::from("waiting for telemetry")];
    };
    let mut lines = vec![
        Line::from(format!("t {:.3} s   cycle {}", s.t.as_secs_f64(), s.seq)),
        Line::from(format!("|e| {:.3e}   funnel {:.3e}", s.e_norm, s.funnel)),
        Line::from(match view.min_margin {
            Some((m, t)) => format!("min margin {m:.4} at t = {t:.3} s"),
            None => "min margin -".into(),
        }),
        Line::from(if view.covers_whole_run() {
            "  (every cycle so far)"
        } else {
            "  (since attach: over the samples seen)"
        }),
        Line::from(format!(
            "gains {}",
            s.gains
                .iter()
                .filter(|g| !g.is_nan())
                .map(|g| format!("{g:.3}"))
                .collect::<Vec<_>>()
                .join(" ")
        )),
        Line::from(format!(
            "deadline misses {}   stale cycles {}",
            s.deadline_misses, s.stale_cycles
        )),
        Line::from(format!(
            "rejected states {} ({})",
            s.rejected,
            rejected_reasons(&s.rejected_by_reason)
        )),
        Line::from(format!("controller {}", control_bits(s.status))),
        Line::from(format!(
            "plant {}",
            view.plant
                .map_or("no state seen".into(), |p| plant_bits(p.status))
        )),
    ];
    for ((_, name), count) in PLANT_BITS.iter().zip(view.plant_bits_seen) {
        lines.push(Line::from(format!("  plant steps {name}: {count}")));
    }
    lines.push(Line::from(format!(
        "samples {} seen, {} missed ({:.1} %)",
        view.received,
        view.missed,
        100.0 * view.coverage()
    )));
    if let Some(f) = &view.run_figures {
        lines.push(Line::from("whole run (summary.json):"));
        lines.push(Line::from(format!(
            "  min margin {:.4}   max |e| {:.3e}",
            f.min_margin, f.max_e
        )));
        lines.push(Line::from(format!(
            "  max |u| {:.3}   completed {}",
            f.max_u, f.completed
        )));
        lines.push(Line::from(match f.first_exit {
            None => "  |e| inside the funnel throughout".to_owned(),
            Some(t) => format!("  |e| left the funnel at t = {t:.3} s"),
        }));
        lines.push(Line::from(format!(
            "  deadline misses {}",
            f.deadline_misses
        )));
    }
    lines
}

fn draw_lateness(frame: &mut Frame, area: ratatui::layout::Rect, view: &View) {
    let labels: Vec<String> = LATENESS_EDGES_US
        .iter()
        .map(|e| format!("<={e}"))
        .chain(std::iter::once(">1000".to_owned()))
        .collect();
    let bars: Vec<(&str, u64)> = labels
        .iter()
        .map(String::as_str)
        .zip(view.lateness)
        .collect();
    let chart = BarChart::default()
        .block(Block::bordered().title(format!(
            "wake-up lateness (us), max {:.1}",
            view.max_lateness_us
        )))
        .data(bars.as_slice())
        .bar_width(7)
        .bar_gap(1);
    frame.render_widget(chart, area);
}
