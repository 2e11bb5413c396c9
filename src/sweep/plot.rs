//! `sweep.svg`: per controller, the held fraction against the size of the model mismatch (ten
//! bins of [`super::draw::Draw::mismatch`]) and the distribution of the min margins (empirical
//! CDF, margins clipped to [−1, 1]). Drawn like every funnelrt plot (`crate::plot`), with the
//! legend beside the plotting area (the curves crowd near 1, where a legend inside would cover
//! them) and each controller's line thinner than the one drawn before it, so that equal curves
//! stay visible one inside the other.

use std::io;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::SweepResult;
use crate::plot::{COLORS, LEGEND_WIDTH, draw_legend_beside, other};

/// Mismatch bins of the upper panel.
const BINS: usize = 10;

/// The line style of the `i`-th of `count` controllers: its colour, thinner the later it is
/// drawn (so a curve equal to an earlier one shows inside it).
fn controller_style(i: usize, count: usize) -> ShapeStyle {
    COLORS[i % COLORS.len()].stroke_width(2 + 2 * (count - 1 - i) as u32)
}

/// The legend entries of the controllers of `result`.
fn legend_entries(result: &SweepResult) -> Vec<(String, ShapeStyle)> {
    let n = result.controllers.len();
    result
        .controllers
        .iter()
        .enumerate()
        .map(|(i, c)| (c.name().to_owned(), controller_style(i, n)))
        .collect()
}

/// Writes the plot of `result` to `path`.
pub fn write_svg(result: &SweepResult, path: &Path) -> io::Result<()> {
    let root = SVGBackend::new(path, (1000, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(other)?;
    let root = root
        .titled(
            &format!(
                "{} — sweep, {} ranges, {} draws",
                result.scenario,
                result.set.name(),
                result.draws.len()
            ),
            ("sans-serif", 22),
        )
        .map_err(other)?;
    let (upper, lower) = root.split_vertically(360);
    draw_held_panel(&upper, result)?;
    draw_margin_panel(&lower, result)?;
    root.present().map_err(other)
}

/// The upper panel: per controller, the held fraction in each of [`BINS`] mismatch bins.
fn draw_held_panel(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    result: &SweepResult,
) -> io::Result<()> {
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .margin_right(LEGEND_WIDTH)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .caption(
            "held fraction against the mismatch (max |p/p_nominal − 1| / r over the parameters)",
            ("sans-serif", 17),
        )
        .build_cartesian_2d(0.0..1.0, 0.0..1.05)
        .map_err(other)?;
    chart
        .configure_mesh()
        .x_desc("mismatch (1 = a corner of the range box)")
        .y_desc("held fraction")
        .draw()
        .map_err(other)?;
    for (i, &c) in result.controllers.iter().enumerate() {
        let style = controller_style(i, result.controllers.len());
        let mut bins = [(0usize, 0usize); BINS];
        for r in result.rows.iter().filter(|r| r.controller == c) {
            let m = result.draws[r.draw].mismatch;
            let b = ((m * BINS as f64) as usize).min(BINS - 1);
            bins[b].0 += 1;
            bins[b].1 += usize::from(r.outcome.held);
        }
        let points: Vec<(f64, f64)> = bins
            .iter()
            .enumerate()
            .filter(|(_, (n, _))| *n > 0)
            .map(|(b, (n, h))| ((b as f64 + 0.5) / BINS as f64, *h as f64 / *n as f64))
            .collect();
        chart
            .draw_series(LineSeries::new(points.iter().copied(), style))
            .map_err(other)?;
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 3, style.filled())))
            .map_err(other)?;
    }
    draw_legend_beside(area, &legend_entries(result))
}

/// The lower panel: per controller, the empirical CDF of the min margins, with the line at 0.
fn draw_margin_panel(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    result: &SweepResult,
) -> io::Result<()> {
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .margin_right(LEGEND_WIDTH)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .caption(
            "distribution of the min margin min_t (1 − ‖e‖/radius), clipped to [−1, 1]",
            ("sans-serif", 17),
        )
        .build_cartesian_2d(-1.0..1.0, 0.0..1.05)
        .map_err(other)?;
    chart
        .configure_mesh()
        .x_desc("min margin (> 0: held)")
        .y_desc("fraction of draws ≤ margin")
        .draw()
        .map_err(other)?;
    for (i, &c) in result.controllers.iter().enumerate() {
        let style = controller_style(i, result.controllers.len());
        let mut margins: Vec<f64> = result
            .rows
            .iter()
            .filter(|r| r.controller == c)
            .map(|r| {
                let m = r.outcome.stats.min_margin;
                if m.is_nan() { -1.0 } else { m.clamp(-1.0, 1.0) }
            })
            .collect();
        margins.sort_by(f64::total_cmp);
        let n = margins.len().max(1) as f64;
        let steps = std::iter::once((-1.0, 0.0)).chain(
            margins
                .iter()
                .enumerate()
                .flat_map(|(k, &m)| [(m, k as f64 / n), (m, (k + 1) as f64 / n)]),
        );
        let steps: Vec<(f64, f64)> = steps.chain(std::iter::once((1.0, 1.0))).collect();
        chart
            .draw_series(LineSeries::new(steps, style))
            .map_err(other)?;
    }
    chart
        .draw_series(LineSeries::new(
            [(0.0, 0.0), (0.0, 1.05)],
            BLACK.stroke_width(1),
        ))
        .map_err(other)?;
    draw_legend_beside(area, &legend_entries(result))
}
