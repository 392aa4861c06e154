//! Output helpers shared by `cargo xtask run`, `sweep`, `aggregate` and `reproduce`: atomic
//! file writes, CSV tables, number formatting, JSON files and SVG line plots.

use plotters::prelude::*;
use serde::Serialize;
use std::path::Path;

/// Writes `contents` to `path` atomically: a temporary file in the same folder, then a
/// rename, so an interrupted run never leaves a half-written file.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), String> {
    let dir = path.parent().ok_or_else(|| format!("{}: no parent folder", path.display()))?;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let written = (|| {
        use std::io::Write;
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(contents)?;
        // the data reach the disk before the rename makes them visible under `path`
        f.sync_all()
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(format!("{}: {e}", tmp.display()));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        format!("{}: {e}", path.display())
    })
}

/// A CSV table built in memory (numbers printed with Rust's shortest round-trip format, so
/// equal values give equal bytes).
#[derive(Debug, Clone)]
pub struct Csv {
    text: String,
    columns: usize,
}

impl Csv {
    /// A table with the given header.
    pub fn new(header: &[&str]) -> Self {
        Self { text: format!("{}\n", header.join(",")), columns: header.len() }
    }

    /// Appends a row of cells (already formatted).
    pub fn row(&mut self, cells: &[String]) {
        debug_assert_eq!(cells.len(), self.columns);
        self.text.push_str(&cells.join(","));
        self.text.push('\n');
    }

    /// Data rows so far (the header not counted).
    pub fn len(&self) -> usize {
        self.text.lines().count() - 1
    }

    /// Whether the table has no data row.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Writes the table atomically.
    pub fn write(&self, path: &Path) -> Result<(), String> {
        write_atomic(path, self.text.as_bytes())
    }
}

/// Formats a number for CSV: `nan`, `inf`, `-inf` spelled out, others shortest round-trip.
pub fn fmt_num(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{v}")
    }
}

/// One line of a plot.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// Points `(x, y)`; non-finite points are skipped.
    pub points: Vec<(f64, f64)>,
    /// Colour index into a fixed palette.
    pub color: usize,
}

/// Axis scale of a plot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scale {
    /// Linear axis.
    Linear,
    /// Base-10 logarithmic axis (positive values only).
    Log,
}

/// A line plot's labels and scales.
#[derive(Debug, Clone)]
pub struct PlotSpec<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// x-axis label, with units.
    pub x_label: &'a str,
    /// y-axis label, with units.
    pub y_label: &'a str,
    /// x-axis scale.
    pub x_scale: Scale,
    /// y-axis scale.
    pub y_scale: Scale,
}

/// The fixed colour palette of every plot (indexed modulo its length).
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn bounds(series: &[Series], scale_x: Scale, scale_y: Scale) -> ((f64, f64), (f64, f64)) {
    let ok = |v: f64, s: Scale| v.is_finite() && (s == Scale::Linear || v > 0.0);
    let mut xr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &(x, y) in &s.points {
            if ok(x, scale_x) && ok(y, scale_y) {
                xr = (xr.0.min(x), xr.1.max(x));
                yr = (yr.0.min(y), yr.1.max(y));
            }
        }
    }
    let fix = |r: (f64, f64), s: Scale| {
        if !r.0.is_finite() {
            return if s == Scale::Log { (1.0, 10.0) } else { (0.0, 1.0) };
        }
        if r.0 == r.1 {
            return if s == Scale::Log { (r.0 / 2.0, r.0 * 2.0) } else { (r.0 - 1.0, r.1 + 1.0) };
        }
        match s {
            Scale::Log => (r.0 / 1.2, r.1 * 1.2),
            Scale::Linear => {
                let pad = 0.03 * (r.1 - r.0);
                (r.0 - pad, r.1 + pad)
            }
        }
    };
    (fix(xr, scale_x), fix(yr, scale_y))
}

/// Draws a line plot into an SVG string.
pub fn line_plot_svg(spec: &PlotSpec<'_>, series: &[Series]) -> Result<String, String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (800, 520)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let ((x0, x1), (y0, y1)) = bounds(series, spec.x_scale, spec.y_scale);
        let mut builder = ChartBuilder::on(&root);
        builder
            .caption(spec.title, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70);
        macro_rules! draw {
            ($chart:expr) => {{
                let mut chart = $chart;
                chart
                    .configure_mesh()
                    .x_desc(spec.x_label)
                    .y_desc(spec.y_label)
                    .draw()
                    .map_err(|e| e.to_string())?;
                for s in series {
                    let color = PALETTE[s.color % PALETTE.len()];
                    let pts: Vec<(f64, f64)> = s
                        .points
                        .iter()
                        .copied()
                        .filter(|&(x, y)| {
                            x.is_finite()
                                && y.is_finite()
                                && (spec.x_scale == Scale::Linear || x > 0.0)
                                && (spec.y_scale == Scale::Linear || y > 0.0)
                        })
                        .collect();
                    chart
                        .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                        .map_err(|e| e.to_string())?
                        .label(s.name.clone())
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                        });
                }
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .draw()
                    .map_err(|e| e.to_string())?;
            }};
        }
        match (spec.x_scale, spec.y_scale) {
            (Scale::Linear, Scale::Linear) => {
                draw!(builder.build_cartesian_2d(x0..x1, y0..y1).map_err(|e| e.to_string())?)
            }
            (Scale::Log, Scale::Linear) => {
                draw!(builder.build_cartesian_2d((x0..x1).log_scale(), y0..y1).map_err(|e| e.to_string())?)
            }
            (Scale::Linear, Scale::Log) => {
                draw!(builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale()).map_err(|e| e.to_string())?)
            }
            (Scale::Log, Scale::Log) => draw!(
                builder
                    .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
                    .map_err(|e| e.to_string())?
            ),
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

/// Draws a line plot and writes it atomically.
pub fn write_line_plot(path: &Path, spec: &PlotSpec<'_>, series: &[Series]) -> Result<(), String> {
    let svg = line_plot_svg(spec, series)?;
    write_atomic(path, svg.as_bytes())
}

/// Writes `value` as pretty-printed JSON (with a final newline) atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<(), String> {
    let mut s = serde_json::to_string_pretty(value).map_err(|e| e.to_string())?;
    s.push('\n');
    write_atomic(path, s.as_bytes())
}

/// One line of a band plot: a central curve and a shaded band around it.
#[derive(Debug, Clone)]
pub struct Band {
    /// Legend entry.
    pub name: String,
    /// Points `(x, lo, mid, hi)`; a point with a non-finite (or, on a log axis, non-positive)
    /// member is skipped.
    pub points: Vec<(f64, f64, f64, f64)>,
    /// Colour index into [`PALETTE`].
    pub color: usize,
}

/// Draws lines with shaded bands (e.g. a median over seeds with its confidence interval)
/// into an SVG string; the x axis is linear.
pub fn band_plot_svg(spec: &PlotSpec<'_>, bands: &[Band]) -> Result<String, String> {
    let log = spec.y_scale == Scale::Log;
    let ok = |v: f64| v.is_finite() && (!log || v > 0.0);
    let kept: Vec<Vec<(f64, f64, f64, f64)>> = bands
        .iter()
        .map(|b| {
            b.points
                .iter()
                .copied()
                .filter(|&(x, l, m, h)| x.is_finite() && ok(l) && ok(m) && ok(h))
                .collect()
        })
        .collect();
    // the bounds cover the bands, not only the lines
    let outline: Vec<Series> = kept
        .iter()
        .map(|pts| Series {
            name: String::new(),
            points: pts.iter().flat_map(|&(x, l, _, h)| [(x, l), (x, h)]).collect(),
            color: 0,
        })
        .collect();
    let ((x0, x1), (y0, y1)) = bounds(&outline, Scale::Linear, spec.y_scale);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (800, 520)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut builder = ChartBuilder::on(&root);
        builder
            .caption(spec.title, ("sans-serif", 18))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70);
        macro_rules! draw {
            ($chart:expr) => {{
                let mut chart = $chart;
                chart
                    .configure_mesh()
                    .x_desc(spec.x_label)
                    .y_desc(spec.y_label)
                    .draw()
                    .map_err(|e| e.to_string())?;
                for (b, pts) in bands.iter().zip(&kept) {
                    let color = PALETTE[b.color % PALETTE.len()];
                    if pts.len() >= 2 {
                        let mut poly: Vec<(f64, f64)> = pts.iter().map(|&(x, l, _, _)| (x, l)).collect();
                        poly.extend(pts.iter().rev().map(|&(x, _, _, h)| (x, h)));
                        chart
                            .draw_series(std::iter::once(Polygon::new(poly, color.mix(0.18).filled())))
                            .map_err(|e| e.to_string())?;
                    }
                    chart
                        .draw_series(LineSeries::new(
                            pts.iter().map(|&(x, _, m, _)| (x, m)),
                            color.stroke_width(2),
                        ))
                        .map_err(|e| e.to_string())?
                        .label(b.name.clone())
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                        });
                }
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .draw()
                    .map_err(|e| e.to_string())?;
            }};
        }
        if log {
            draw!(builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale()).map_err(|e| e.to_string())?)
        } else {
            draw!(builder.build_cartesian_2d(x0..x1, y0..y1).map_err(|e| e.to_string())?)
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

/// Draws a band plot and writes it atomically.
pub fn write_band_plot(path: &Path, spec: &PlotSpec<'_>, bands: &[Band]) -> Result<(), String> {
    let svg = band_plot_svg(spec, bands)?;
    write_atomic(path, svg.as_bytes())
}
