//! `plot.svg`: the tracking error inside the funnel (log scale) and the inputs over time, with
//! the intervals of a real-time run in which the loop was not closed as designed shaded in
//! both panels ([`Marks`]): stale states, the plant's safe input, the funnel suspended.
//!
//! Drawn with plotters' SVG backend without its font features: text is emitted as SVG `<text>`
//! elements and laid out with plotters' built-in size estimate, so no system font is needed to
//! write the file; the browser that shows it renders the text.

use std::io;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::record::{Recording, RunMeta};

pub(crate) const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// A plotters error as an `io::Error` (the plots' callers report I/O errors).
pub(crate) fn other<E: std::fmt::Display>(e: E) -> io::Error {
    io::Error::other(e.to_string())
}

/// Draws the series labels of `chart` in the upper right, on a pale box: the legend style of
/// every funnelrt plot.
pub(crate) fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> io::Result<()> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(other)
}

/// Intervals [from, to] (s, the recording's time) to shade in the plot, one kind each. Empty
/// for `simulate`, which has no such intervals.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Marks {
    /// The controller's state was stale (status `STALE_MEASUREMENT`: open loop or its safe
    /// input).
    pub stale: Vec<(f64, f64)>,
    /// The plant applied its safe input (no valid fresh input: status `SAFE_INPUT`).
    pub safe_input: Vec<(f64, f64)>,
    /// The law acted on a funnel re-opened after a gap instead of the prescribed one.
    pub suspended: Vec<(f64, f64)>,
}

/// The kinds of [`Marks`]: label, fill colour (drawn at [`MARK_OPACITY`]).
pub const MARK_KINDS: [(&str, RGBColor); 3] = [
    ("stale state", RGBColor(255, 165, 0)),
    ("plant safe input", RGBColor(220, 20, 60)),
    ("funnel suspended", RGBColor(128, 128, 128)),
];

/// Opacity of the shading (the curves stay readable through it).
pub const MARK_OPACITY: f64 = 0.25;

impl Marks {
    /// The marks of each kind, in [`MARK_KINDS`] order.
    fn kinds(&self) -> [&[(f64, f64)]; 3] {
        [&self.stale, &self.safe_input, &self.suspended]
    }
}

/// The maximal runs of consecutive samples with `flag` set, as [from, to] of their sample
/// times `t`, `to` extended by one sample period `dt` (the interval a flagged sample holds).
pub fn flagged_intervals(t: &[f64], flag: impl Fn(usize) -> bool, dt: f64) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    let mut open: Option<f64> = None;
    for (i, &ti) in t.iter().enumerate() {
        match (flag(i), open) {
            (true, None) => open = Some(ti),
            (false, Some(from)) => {
                out.push((from, ti));
                open = None;
            }
            _ => {}
        }
    }
    if let (Some(from), Some(&last)) = (open, t.last()) {
        out.push((from, last + dt));
    }
    out
}

/// Shades `marks` over the full height `(lo, hi)` of `chart`, each kind in its colour, with a
/// legend entry for each kind that has an interval.
fn draw_marks<'a, DB: DrawingBackend + 'a, Y: Ranged<ValueType = f64>>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, Y>>,
    marks: &Marks,
    (lo, hi): (f64, f64),
) -> io::Result<()> {
    for ((label, color), intervals) in MARK_KINDS.iter().zip(marks.kinds()) {
        if intervals.is_empty() {
            continue;
        }
        let fill = color.mix(MARK_OPACITY).filled();
        chart
            .draw_series(
                intervals
                    .iter()
                    .map(|&(a, b)| Rectangle::new([(a, lo), (b, hi)], fill)),
            )
            .map_err(other)?
            .label(*label)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], fill));
    }
    Ok(())
}

/// Room (px) kept right of a chart's plotting area for [`draw_legend_beside`].
pub(crate) const LEGEND_WIDTH: u32 = 150;

/// Draws a legend of `entries` (label, line style) in the strip [`LEGEND_WIDTH`] wide at the
/// right edge of `area`, outside the plotting area, so that no curve hides under it (the
/// chart on `area` must keep that strip free: `margin_right(LEGEND_WIDTH)`).
pub(crate) fn draw_legend_beside(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    entries: &[(String, ShapeStyle)],
) -> io::Result<()> {
    let (width, _) = area.dim_in_pixel();
    let x = width as i32 - LEGEND_WIDTH as i32 + 14;
    for (i, (label, style)) in entries.iter().enumerate() {
        let y = 60 + 22 * i as i32;
        area.draw(&PathElement::new(vec![(x, y), (x + 24, y)], *style))
            .map_err(other)?;
        area.draw(&Text::new(
            label.clone(),
            (x + 30, y - 7),
            ("sans-serif", 14).into_font(),
        ))
        .map_err(other)?;
    }
    Ok(())
}

/// Writes the plot of a recording to `path`: the error panel above the input panel, `marks`
/// shaded in both.
pub fn write_svg<const N: usize, const M: usize>(
    rec: &Recording<N, M>,
    meta: &RunMeta,
    marks: &Marks,
    path: &Path,
) -> io::Result<()> {
    let t: Vec<f64> = rec.column(0).collect();
    let span = time_span(&t);
    let root = SVGBackend::new(path, (1000, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(other)?;
    let root = root
        .titled(
            &format!("{} — controller {}", meta.scenario, meta.controller),
            ("sans-serif", 22),
        )
        .map_err(other)?;
    let (upper, lower) = root.split_vertically(360);
    draw_error_panel(&upper, rec, &t, span, marks)?;
    draw_input_panel(&lower, rec, &t, span, marks)?;
    root.present().map_err(other)
}

/// The plotted time range [t0, t1] of the sample times `t` (a unit range when empty or one).
fn time_span(t: &[f64]) -> (f64, f64) {
    match (t.first(), t.last()) {
        (Some(&a), Some(&b)) if b > a => (a, b),
        (Some(&a), _) => (a, a + 1.0),
        _ => (0.0, 1.0),
    }
}

/// Error and funnel radius, log scale. Zero or non-finite values are left out of the range
/// and drawn at its floor.
fn draw_error_panel<const N: usize, const M: usize>(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    rec: &Recording<N, M>,
    t: &[f64],
    (t0, t1): (f64, f64),
    marks: &Marks,
) -> io::Result<()> {
    let e_col = Recording::<N, M>::e_column();
    let e: Vec<f64> = rec.column(e_col).collect();
    let radius: Vec<f64> = rec.column(e_col + 1).collect();
    let positive = e
        .iter()
        .chain(radius.iter())
        .copied()
        .filter(|x| x.is_finite() && *x > 0.0);
    let (lo, hi) = positive.fold((f64::INFINITY, 0.0_f64), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    });
    let (lo, hi) = if lo.is_finite() && hi > 0.0 {
        ((lo / 2.0).max(hi * 1e-12), hi * 2.0)
    } else {
        (1e-9, 1.0)
    };
    let clamp = |x: f64| if x.is_finite() && x > lo { x } else { lo };
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .caption(
            "tracking error ‖e‖ = ‖h(q) − y_ref‖ and funnel radius 1/ϕ",
            ("sans-serif", 17),
        )
        .build_cartesian_2d(t0..t1, (lo..hi).log_scale())
        .map_err(other)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("m")
        .y_label_formatter(&|y| format!("{y:.0e}"))
        .draw()
        .map_err(other)?;
    draw_marks(&mut chart, marks, (lo, hi))?;
    chart
        .draw_series(LineSeries::new(
            t.iter().zip(&radius).map(|(&t, &r)| (t, clamp(r))),
            BLACK.stroke_width(2),
        ))
        .map_err(other)?
        .label("funnel 1/ϕ(t)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(
            t.iter().zip(&e).map(|(&t, &e)| (t, clamp(e))),
            COLORS[0].stroke_width(2),
        ))
        .map_err(other)?
        .label("‖e(t)‖")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], COLORS[0].stroke_width(2)));
    draw_legend(&mut chart)
}

/// The input series, one colour per input: the parts u_ff (pale) and u_fb (thin, second
/// colour) first, the total u (thick) on top; each as (label, column, style).
fn input_series<const N: usize, const M: usize>() -> Vec<(String, usize, ShapeStyle)> {
    (0..M)
        .flat_map(|i| {
            let base = COLORS[(2 * i) % COLORS.len()];
            let second = COLORS[(2 * i + 1) % COLORS.len()];
            [
                (
                    format!("uff{}", i + 1),
                    Recording::<N, M>::uff_column() + i,
                    base.mix(0.4).stroke_width(3),
                ),
                (
                    format!("ufb{}", i + 1),
                    Recording::<N, M>::ufb_column() + i,
                    second.stroke_width(1),
                ),
                (
                    format!("u{}", i + 1),
                    Recording::<N, M>::u_column() + i,
                    base.stroke_width(1),
                ),
            ]
        })
        .collect()
}

/// The inputs over time ([`input_series`]), linear scale.
fn draw_input_panel<const N: usize, const M: usize>(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    rec: &Recording<N, M>,
    t: &[f64],
    (t0, t1): (f64, f64),
    marks: &Marks,
) -> io::Result<()> {
    let series = input_series::<N, M>();
    let values = series
        .iter()
        .flat_map(|(_, col, _)| rec.column(*col))
        .filter(|x| x.is_finite());
    let (umin, umax) = values.fold((0.0_f64, 0.0_f64), |(a, b), x| (a.min(x), b.max(x)));
    let pad = ((umax - umin) * 0.05).max(1e-3);
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .caption("inputs u = u_ff + u_fb", ("sans-serif", 17))
        .build_cartesian_2d(t0..t1, (umin - pad)..(umax + pad))
        .map_err(other)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("N·m (or N)")
        .draw()
        .map_err(other)?;
    draw_marks(&mut chart, marks, (umin - pad, umax + pad))?;
    for (label, col, style) in &series {
        let style = *style;
        chart
            .draw_series(LineSeries::new(
                t.iter()
                    .copied()
                    .zip(rec.column(*col))
                    .filter(|(_, u)| u.is_finite()),
                style,
            ))
            .map_err(other)?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
    }
    draw_legend(&mut chart)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flagged_samples_become_intervals_closed_by_the_next_unflagged_sample() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        let flags = [false, true, true, false, false, true];
        assert_eq!(
            flagged_intervals(&t, |i| flags[i], 1.0),
            vec![(1.0, 3.0), (5.0, 6.0)]
        );
        assert!(flagged_intervals(&t, |_| false, 1.0).is_empty());
    }

    #[test]
    fn the_svg_shades_each_marked_interval_in_both_panels_with_its_legend() {
        use crate::record::{Sample, SampleSink as _};
        use funnelrt_shared::model::Vector;
        use funnelrt_shared::signals::Command;
        let mut rec = Recording::<1, 1>::with_capacity(100);
        let (q, v, y) = (
            Vector::<1>::zeros(),
            Vector::<1>::zeros(),
            Vector::<1>::zeros(),
        );
        for k in 0..100 {
            let y_ref = Vector::<1>::new(1e-3 * (1.0 + k as f64));
            rec.push_sample(&Sample {
                t: k as f64 * 0.01,
                q: &q,
                v: &v,
                command: &Command::default(),
                y: &y,
                y_ref: &y_ref,
                funnel: 0.1,
                g_norm: 0.0,
                gv_norm: 0.0,
            });
        }
        let meta = RunMeta {
            scenario: "test".into(),
            controller: "ff+fb".into(),
            rate_hz: 100.0,
        };
        let dir = std::env::temp_dir().join(format!("plot_marks_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let shaded = |marks: &Marks| {
            let path = dir.join("plot.svg");
            write_svg(&rec, &meta, marks, &path).unwrap();
            std::fs::read_to_string(&path).unwrap()
        };
        let plain = shaded(&Marks::default());
        let marks = Marks {
            stale: vec![(0.2, 0.3), (0.5, 0.55)],
            safe_input: vec![(0.6, 0.7)],
            suspended: Vec::new(),
        };
        let svg = shaded(&marks);
        std::fs::remove_dir_all(&dir).unwrap();
        let fill = |c: RGBColor| format!("fill=\"#{:02X}{:02X}{:02X}\"", c.0, c.1, c.2);
        let count = |text: &str, c: RGBColor| text.matches(&fill(c)).count();
        let (stale, safe, suspended) = (MARK_KINDS[0].1, MARK_KINDS[1].1, MARK_KINDS[2].1);
        // Two stale intervals in each of the two panels, plus one legend swatch per panel.
        assert_eq!(
            count(&svg, stale) - count(&plain, stale),
            2 * (2 + 1),
            "{svg}"
        );
        assert_eq!(count(&svg, safe) - count(&plain, safe), 2 * (1 + 1));
        assert_eq!(count(&svg, suspended), count(&plain, suspended));
        assert!(svg.contains("stale state") && svg.contains("plant safe input"));
        assert!(!svg.contains("funnel suspended") && !plain.contains("stale state"));
    }
}
