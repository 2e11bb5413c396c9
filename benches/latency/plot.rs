//! SVG plots of the histograms: one percentile-distribution chart per row group, in the
//! HdrHistogram style (x: percentile on a "nines" log axis, y: latency on a log axis), so the
//! median, the tail and the maximum of every row can be read side by side.

use plotters::prelude::*;

use crate::stats::Row;

/// x of quantile q: 1/(1 − q), so 90 % → 10, 99 % → 100, 99.9 % → 1000.
fn nines(q: f64) -> f64 {
    1.0 / (1.0 - q)
}

/// Draws `rows` into `path`; `title` heads the chart.
pub fn percentiles(path: &std::path::Path, title: &str, rows: &[&Row]) -> Result<(), String> {
    if rows.is_empty() {
        return Ok(());
    }
    let series: Vec<(String, Vec<(f64, f64)>)> = rows
        .iter()
        .map(|r| {
            let n = r.hist.len().max(2) as f64;
            let q_max = 1.0 - 1.0 / n;
            let mut pts: Vec<(f64, f64)> = (0..=140)
                .map(|i| 1.0 - 10f64.powf(-(i as f64) / 20.0))
                .take_while(|&q| q <= q_max)
                .map(|q| (nines(q), r.q(q).max(1) as f64))
                .collect();
            pts.push((nines(q_max), r.hist.max().max(1) as f64));
            (r.name.clone(), pts)
        })
        .collect();
    let x_max = series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.0))
        .fold(10.0, f64::max);
    let y_min = series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.1))
        .fold(f64::MAX, f64::min)
        .max(1.0)
        * 0.7;
    let y_max = series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.1))
        .fold(1.0, f64::max)
        * 1.5;
    let root = SVGBackend::new(path, (1000, 640)).into_drawing_area();
    let e = |e: DrawingAreaErrorKind<_>| format!("plot {}: {e:?}", path.display());
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(80)
        .build_cartesian_2d((1.0..x_max).log_scale(), (y_min..y_max).log_scale())
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("percentile (1/(1−q): 10 = 90 %, 100 = 99 %, 1000 = 99.9 %)")
        .y_desc("latency")
        .x_label_formatter(&|x| {
            let p = format!("{:.4}", 100.0 * (1.0 - 1.0 / x));
            format!("{}%", p.trim_end_matches('0').trim_end_matches('.'))
        })
        .y_label_formatter(&|y| crate::stats::fmt_ns(*y as u64))
        .draw()
        .map_err(e)?;
    for (i, (name, pts)) in series.into_iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(e)?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}
