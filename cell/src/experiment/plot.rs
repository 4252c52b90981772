//! Paper-style figures for experiments, drawn with plotters as `comanip plot` draws (bitmap backend, text in
//! the recorder's bundled DejaVu Sans, so no system fonts are needed): a grid of panels, each with lines that
//! may carry a band (mean +- one standard deviation over trials), over time or along a path.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;

use super::ExperimentError;

/// The recorder's bundled font (one file in the repository, used by both).
const FONT: &[u8] = include_bytes!("../../../services/recorder/assets/DejaVuSans.ttf");

/// Line colours, in order (matplotlib's first six).
pub const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Most points drawn per line; longer lines are decimated.
const MAX_POINTS: usize = 3000;

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bundled font is valid; were registration to fail, text would be missing but lines still drawn.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One line: `(x, mean, sd)` points; `sd` draws a band of +- one sd (all 0: no band).
#[derive(Debug, Clone)]
pub struct Line {
    /// Legend label.
    pub label: String,
    /// Colour index into [`COLOURS`].
    pub colour: usize,
    /// Dashed (drawn as dots) instead of solid.
    pub dashed: bool,
    /// The points, sorted by x.
    pub points: Vec<(f64, f64, f64)>,
}

/// One panel: a title, axis labels, lines, and optional horizontal reference lines.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Title above the panel.
    pub title: String,
    /// X axis label.
    pub x_desc: String,
    /// Y axis label.
    pub y_desc: String,
    /// Lines.
    pub lines: Vec<Line>,
    /// Horizontal reference lines `(y, label)` (a force bound, say), drawn in grey.
    pub references: Vec<(f64, String)>,
    /// Fixed y range; default: the data's.
    pub y_range: Option<(f64, f64)>,
    /// Fixed x range; default: the data's.
    pub x_range: Option<(f64, f64)>,
}

fn plot_error(path: &Path, e: impl std::fmt::Display) -> ExperimentError {
    ExperimentError::Plot {
        path: path.to_owned(),
        reason: e.to_string(),
    }
}

fn data_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = if hi - lo < 1e-9 {
        (lo.abs() * 0.1).max(1.0)
    } else {
        (hi - lo) * 0.05
    };
    (lo - pad, hi + pad)
}

fn decimate(v: &[(f64, f64, f64)]) -> Vec<(f64, f64, f64)> {
    let step = v.len().div_ceil(MAX_POINTS).max(1);
    v.iter().step_by(step).copied().collect()
}

/// Draws `panels` in a grid of `rows` x `cols` (row-major) under `title` into a PNG of `size` pixels.
pub fn draw(
    path: &Path,
    title: &str,
    size: (u32, u32),
    rows: usize,
    cols: usize,
    panels: &[Panel],
) -> Result<(), ExperimentError> {
    register_font();
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let root = root
        .titled(title, ("sans-serif", 24))
        .map_err(|e| plot_error(path, e))?;
    let areas = root.split_evenly((rows.max(1), cols.max(1)));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let lines: Vec<Line> = panel
            .lines
            .iter()
            .map(|l| Line {
                points: decimate(&l.points),
                ..l.clone()
            })
            .collect();
        let (x0, x1) = panel.x_range.unwrap_or_else(|| {
            let (lo, hi) = data_range(lines.iter().flat_map(|l| l.points.iter().map(|p| p.0)));
            (lo, hi)
        });
        let (y0, y1) = panel.y_range.unwrap_or_else(|| {
            data_range(
                lines
                    .iter()
                    .flat_map(|l| l.points.iter().flat_map(|p| [p.1 - p.2, p.1 + p.2]))
                    .chain(panel.references.iter().map(|r| r.0)),
            )
        });
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| plot_error(path, e))?;
        chart
            .configure_mesh()
            .x_desc(panel.x_desc.as_str())
            .y_desc(panel.y_desc.as_str())
            .draw()
            .map_err(|e| plot_error(path, e))?;
        for (y, label) in &panel.references {
            let grey = RGBColor(110, 110, 110);
            chart
                .draw_series(DashedLineSeries::new(
                    [(x0, *y), (x1, *y)],
                    6,
                    4,
                    grey.stroke_width(1),
                ))
                .map_err(|e| plot_error(path, e))?
                .label(label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(1)));
        }
        for line in &lines {
            let colour = COLOURS[line.colour % COLOURS.len()];
            if line.points.iter().any(|p| p.2 > 0.0) {
                let upper = line.points.iter().map(|p| (p.0, p.1 + p.2));
                let lower = line.points.iter().rev().map(|p| (p.0, p.1 - p.2));
                let polygon: Vec<(f64, f64)> = upper.chain(lower).collect();
                chart
                    .draw_series(std::iter::once(Polygon::new(polygon, colour.mix(0.2).filled())))
                    .map_err(|e| plot_error(path, e))?;
            }
            let points: Vec<(f64, f64)> = line.points.iter().map(|p| (p.0, p.1)).collect();
            let style = colour.stroke_width(2);
            let series = if line.dashed {
                chart.draw_series(DashedLineSeries::new(points, 8, 5, style))
            } else {
                chart.draw_series(LineSeries::new(points, style))
            };
            series
                .map_err(|e| plot_error(path, e))?
                .label(line.label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
        }
        if !lines.is_empty() {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|e| plot_error(path, e))?;
        }
    }
    root.present().map_err(|e| plot_error(path, e))
}
