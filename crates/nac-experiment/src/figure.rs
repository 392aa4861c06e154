//! Figures: SVG line plots and band plots (a line with a shaded interval around it), drawn
//! by one chart setup.
//!
//! Every figure of the project — the reproduction's, the motor study's, a run's `curve.svg`
//! and a sweep's `curves*.svg` — is a [`Figure`]: its labels and axis scales ([`PlotSpec`]),
//! its lines ([`Series`]) and its bands ([`Band`]). [`Figure::svg`] draws it; a figure and
//! the table of its numbers are written together by [`crate::output::Files::figure`]. The
//! drawing is deterministic: the same figure gives the same bytes.

use plotters::prelude::*;

/// One line of a plot.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// Points `(x, y)`; non-finite points (and, on a log axis, non-positive ones) are skipped.
    pub points: Vec<(f64, f64)>,
    /// Colour index into [`PALETTE`].
    pub color: usize,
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

/// Axis scale of a plot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scale {
    /// Linear axis.
    Linear,
    /// Base-10 logarithmic axis (positive values only).
    Log,
}

/// A plot's labels and scales.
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

/// Title size of a line figure, in pixels.
const LINE_TITLE_PX: u32 = 20;
/// Title size of a band figure: a sweep's titles name the fixed axes and run longer.
const BAND_TITLE_PX: u32 = 18;

/// A figure: labels and scales, bands (drawn first, each a shaded interval and its central
/// line) and lines.
#[derive(Debug, Clone)]
pub struct Figure {
    title: String,
    x_label: String,
    y_label: String,
    x_scale: Scale,
    y_scale: Scale,
    bands: Vec<Band>,
    lines: Vec<Series>,
    title_px: u32,
}

impl Figure {
    fn new(spec: &PlotSpec<'_>, bands: Vec<Band>, lines: Vec<Series>, title_px: u32) -> Self {
        Self {
            title: spec.title.to_string(),
            x_label: spec.x_label.to_string(),
            y_label: spec.y_label.to_string(),
            x_scale: spec.x_scale,
            y_scale: spec.y_scale,
            bands,
            lines,
            title_px,
        }
    }

    /// A line figure.
    pub fn lines(spec: PlotSpec<'_>, lines: Vec<Series>) -> Self {
        Self::new(&spec, Vec::new(), lines, LINE_TITLE_PX)
    }

    /// A band figure (e.g. medians over seeds with their confidence intervals).
    pub fn bands(spec: PlotSpec<'_>, bands: Vec<Band>) -> Self {
        Self::new(&spec, bands, Vec::new(), BAND_TITLE_PX)
    }

    /// The figure's title.
    pub fn title(&self) -> &str {
        &self.title
    }

    /// Draws the figure into an SVG document (800 × 520 pixels).
    pub fn svg(&self) -> Result<String, String> {
        let spec = PlotSpec {
            title: &self.title,
            x_label: &self.x_label,
            y_label: &self.y_label,
            x_scale: self.x_scale,
            y_scale: self.y_scale,
        };
        let spec = &spec;
        let ok = |v: f64, s: Scale| v.is_finite() && (s == Scale::Linear || v > 0.0);
        let (sx, sy) = (spec.x_scale, spec.y_scale);
        let lines: Vec<Vec<(f64, f64)>> = self
            .lines
            .iter()
            .map(|s| s.points.iter().copied().filter(|&(x, y)| ok(x, sx) && ok(y, sy)).collect())
            .collect();
        let bands: Vec<Vec<(f64, f64, f64, f64)>> = self
            .bands
            .iter()
            .map(|b| {
                let keep =
                    |&(x, l, m, h): &(f64, f64, f64, f64)| ok(x, sx) && ok(l, sy) && ok(m, sy) && ok(h, sy);
                b.points.iter().copied().filter(keep).collect()
            })
            .collect();
        // the bounds cover the bands, not only their central lines
        let extent = lines
            .iter()
            .flatten()
            .copied()
            .chain(bands.iter().flatten().flat_map(|&(x, l, _, h)| [(x, l), (x, h)]));
        let ((x0, x1), (y0, y1)) = bounds(extent, sx, sy);
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (800, 520)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| e.to_string())?;
            let mut builder = ChartBuilder::on(&root);
            builder
                .caption(spec.title, ("sans-serif", self.title_px))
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
                    for (b, pts) in self.bands.iter().zip(&bands) {
                        let color = PALETTE[b.color % PALETTE.len()];
                        if pts.len() >= 2 {
                            let mut poly: Vec<(f64, f64)> = pts.iter().map(|&(x, l, _, _)| (x, l)).collect();
                            poly.extend(pts.iter().rev().map(|&(x, _, _, h)| (x, h)));
                            chart
                                .draw_series(std::iter::once(Polygon::new(poly, color.mix(0.18).filled())))
                                .map_err(|e| e.to_string())?;
                        }
                        let mid: Vec<(f64, f64)> = pts.iter().map(|&(x, _, m, _)| (x, m)).collect();
                        chart
                            .draw_series(LineSeries::new(mid, color.stroke_width(2)))
                            .map_err(|e| e.to_string())?
                            .label(b.name.clone())
                            .legend(move |(x, y)| {
                                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                            });
                    }
                    for (s, pts) in self.lines.iter().zip(&lines) {
                        let color = PALETTE[s.color % PALETTE.len()];
                        chart
                            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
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
            match (sx, sy) {
                (Scale::Linear, Scale::Linear) => {
                    draw!(builder.build_cartesian_2d(x0..x1, y0..y1).map_err(|e| e.to_string())?)
                }
                (Scale::Log, Scale::Linear) => {
                    draw!(
                        builder.build_cartesian_2d((x0..x1).log_scale(), y0..y1).map_err(|e| e.to_string())?
                    )
                }
                (Scale::Linear, Scale::Log) => {
                    draw!(
                        builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale()).map_err(|e| e.to_string())?
                    )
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
}

/// The axis ranges of the drawable points (already filtered for the scales): padded by 3%
/// on a linear axis and by a factor 1.2 on a log one; a single value is widened, and no
/// point at all gives a default range.
fn bounds(points: impl Iterator<Item = (f64, f64)>, sx: Scale, sy: Scale) -> ((f64, f64), (f64, f64)) {
    let mut xr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in points {
        xr = (xr.0.min(x), xr.1.max(x));
        yr = (yr.0.min(y), yr.1.max(y));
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
    (fix(xr, sx), fix(yr, sy))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(x_scale: Scale, y_scale: Scale) -> PlotSpec<'static> {
        PlotSpec { title: "t", x_label: "x", y_label: "y", x_scale, y_scale }
    }

    #[test]
    fn bounds_pad_widen_and_default() {
        let pts = [(1.0, 10.0), (3.0, 100.0)];
        let ((x0, x1), (y0, y1)) = bounds(pts.into_iter(), Scale::Linear, Scale::Log);
        assert!((x0 - 0.94).abs() < 1e-12 && (x1 - 3.06).abs() < 1e-12);
        assert!((y0 - 10.0 / 1.2).abs() < 1e-12 && (y1 - 120.0).abs() < 1e-12);
        assert_eq!(bounds([(2.0, 2.0)].into_iter(), Scale::Linear, Scale::Log), ((1.0, 3.0), (1.0, 4.0)));
        assert_eq!(bounds(std::iter::empty(), Scale::Linear, Scale::Log), ((0.0, 1.0), (1.0, 10.0)));
    }

    /// Points a log axis cannot show are left out of the drawing, not drawn at a clamped
    /// place: a figure with them draws the same bytes as one without.
    #[test]
    fn undrawable_points_are_skipped() {
        let line = |pts: Vec<(f64, f64)>| Series { name: "a".into(), points: pts, color: 0 };
        let with = Figure::lines(
            spec(Scale::Log, Scale::Log),
            vec![line(vec![(1.0, 1.0), (0.0, 5.0), (2.0, f64::NAN), (10.0, 0.1), (5.0, -1.0)])],
        );
        let without = Figure::lines(spec(Scale::Log, Scale::Log), vec![line(vec![(1.0, 1.0), (10.0, 0.1)])]);
        assert_eq!(with.svg().unwrap(), without.svg().unwrap());
        let band = |pts: Vec<(f64, f64, f64, f64)>| Band { name: "b".into(), points: pts, color: 1 };
        let with = Figure::bands(
            spec(Scale::Linear, Scale::Log),
            vec![band(vec![(0.0, 1.0, 2.0, 3.0), (1.0, 0.0, 2.0, 3.0), (2.0, 1.0, 2.0, 4.0)])],
        );
        let without = Figure::bands(
            spec(Scale::Linear, Scale::Log),
            vec![band(vec![(0.0, 1.0, 2.0, 3.0), (2.0, 1.0, 2.0, 4.0)])],
        );
        let svg = with.svg().unwrap();
        assert_eq!(svg, without.svg().unwrap());
        // the band is a filled polygon, the line figure has none
        assert!(svg.contains("<polygon"), "{svg}");
        assert!(
            !Figure::lines(spec(Scale::Linear, Scale::Linear), vec![line(vec![(0.0, 1.0), (1.0, 2.0)])])
                .svg()
                .unwrap()
                .contains("<polygon")
        );
    }
}
