//! Fig. 1's own figure: a shaded landscape with an arrow field and learning paths on top
//! (the line and band figures of every study are `nac_experiment::figure::Figure`).

use nac_experiment::figure::{PALETTE, Series};
use plotters::prelude::*;

/// An arrow field (normalized arrows) over a heat-map-free landscape: contour-like shading
/// of `values` on a grid plus arrows, for Fig. 1.
pub struct FieldPlot<'a> {
    /// Title.
    pub title: &'a str,
    /// x-axis label.
    pub x_label: &'a str,
    /// y-axis label.
    pub y_label: &'a str,
    /// Grid cells `(x, y, value)` shaded by value.
    pub cells: Vec<(f64, f64, f64)>,
    /// Half-width and half-height of a cell.
    pub cell_half: (f64, f64),
    /// Arrows `(x, y, dx, dy)`, already scaled to plot units.
    pub arrows: Vec<(f64, f64, f64, f64)>,
    /// Paths drawn on top (e.g. learning runs).
    pub paths: Vec<Series>,
    /// Axis ranges.
    pub x_range: (f64, f64),
    /// Axis ranges.
    pub y_range: (f64, f64),
}

/// Draws a [`FieldPlot`] into an SVG document (800 × 600 pixels).
pub fn field_plot_svg(plot: &FieldPlot<'_>) -> Result<String, String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (800, 600)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(&root)
            .caption(plot.title, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(plot.x_range.0..plot.x_range.1, plot.y_range.0..plot.y_range.1)
            .map_err(|e| e.to_string())?;
        chart.configure_mesh().x_desc(plot.x_label).y_desc(plot.y_label).draw().map_err(|e| e.to_string())?;
        let finite: Vec<f64> = plot.cells.iter().map(|c| c.2).filter(|v| v.is_finite()).collect();
        let lo = finite.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = finite.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let (hx, hy) = plot.cell_half;
        chart
            .draw_series(plot.cells.iter().map(|&(x, y, v)| {
                let t = if v.is_finite() && hi > lo { (v - lo) / (hi - lo) } else { 0.0 };
                let shade = (255.0 - 120.0 * t) as u8;
                let color = if v.is_finite() { RGBColor(shade, shade, 255) } else { RGBColor(235, 235, 235) };
                Rectangle::new([(x - hx, y - hy), (x + hx, y + hy)], color.filled())
            }))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(plot.arrows.iter().map(|&(x, y, dx, dy)| {
                PathElement::new(vec![(x, y), (x + dx, y + dy)], BLACK.stroke_width(1))
            }))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(
                plot.arrows.iter().map(|&(x, y, dx, dy)| Circle::new((x + dx, y + dy), 2, BLACK.filled())),
            )
            .map_err(|e| e.to_string())?;
        for s in &plot.paths {
            let color = PALETTE[s.color % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(s.points.clone(), color.stroke_width(3)))
                .map_err(|e| e.to_string())?
                .label(s.name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3)));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}
