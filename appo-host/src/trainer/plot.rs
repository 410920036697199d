//! Learning-curve figures, as SVG (plotters' SVG backend writes text as SVG text, so no font
//! files or system font libraries are needed).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::Error;
use super::metrics::Table;

/// One curve of a panel.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Abscissae (environment steps).
    pub x: Vec<f64>,
    /// Ordinates; NaN points are skipped.
    pub y: Vec<f64>,
    /// Half-width of a shaded band around `y`, if any.
    pub band: Option<Vec<f64>>,
    /// Index into the palette.
    pub color: usize,
    /// Draw dashed (used to mark constraint-violating curves).
    pub dashed: bool,
}

/// One panel: a title, its curves and an optional dashed horizontal line (the cost limit).
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    /// Title above the panel.
    pub title: String,
    /// Curves.
    pub series: Vec<Series>,
    /// Dashed horizontal reference line.
    pub limit: Option<f64>,
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn bounds(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for s in &panel.series {
        for (i, (&x, &y)) in s.x.iter().zip(s.y.iter()).enumerate() {
            if !y.is_finite() {
                continue;
            }
            let h = s.band.as_ref().map_or(0.0, |b| b[i]);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y - h);
            y1 = y1.max(y + h);
        }
    }
    if let Some(l) = panel.limit {
        y0 = y0.min(l);
        y1 = y1.max(l);
    }
    if x0 > x1 {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    if x1 - x0 < 1e-9 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.05)
        .max(y0.abs().max(y1.abs()) * 0.05)
        .max(1e-3);
    ((x0, x1), (y0 - pad, y1 + pad))
}

fn draw_panel(area: &DrawingArea<SVGBackend<'_>, Shift>, panel: &Panel) -> DrawResult {
    let ((x0, x1), (y0, y1)) = bounds(panel);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 16))
        .margin(8)
        .margin_right(28)
        .x_label_area_size(28)
        .y_label_area_size(56)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("environment steps")
        .x_labels(5)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_labels(6)
        .draw()?;
    for s in &panel.series {
        let color = PALETTE[s.color % PALETTE.len()];
        let points: Vec<(f64, f64)> =
            s.x.iter()
                .zip(s.y.iter())
                .filter(|(_, y)| y.is_finite())
                .map(|(&x, &y)| (x, y))
                .collect();
        if let Some(band) = &s.band {
            let mut polygon: Vec<(f64, f64)> = Vec::new();
            let finite: Vec<usize> = (0..s.y.len()).filter(|&i| s.y[i].is_finite()).collect();
            polygon.extend(finite.iter().map(|&i| (s.x[i], s.y[i] + band[i])));
            polygon.extend(finite.iter().rev().map(|&i| (s.x[i], s.y[i] - band[i])));
            chart.draw_series(std::iter::once(Polygon::new(
                polygon,
                color.mix(0.2).filled(),
            )))?;
        }
        let style = color.stroke_width(2);
        let drawn = if s.dashed {
            chart.draw_series(DashedLineSeries::new(points, 6, 4, style))?
        } else {
            chart.draw_series(LineSeries::new(points, style))?
        };
        drawn.label(&s.label).legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2))
        });
    }
    if let Some(limit) = panel.limit {
        let style = BLACK.stroke_width(1);
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x0, limit), (x1, limit)],
                5,
                5,
                style,
            ))?
            .label("cost limit")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], style));
    }
    if panel.limit.is_some() || panel.series.iter().any(|s| !s.label.is_empty()) {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK.mix(0.3))
            .label_font(("sans-serif", 12))
            .draw()?;
    }
    Ok(())
}

/// Draws `panels` in a grid of `columns` columns into an SVG file.
pub fn figure(path: &Path, title: &str, panels: &[Panel], columns: usize) -> Result<(), Error> {
    let rows = panels.len().div_ceil(columns).max(1);
    let size = (460 * columns as u32, 320 * rows as u32 + 40);
    let draw = || -> DrawResult {
        let root = SVGBackend::new(path, size).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, ("sans-serif", 20))?;
        let areas = root.split_evenly((rows, columns));
        for (area, panel) in areas.iter().zip(panels) {
            draw_panel(area, panel)?;
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| Error::Usage(format!("{}: cannot draw: {e}", path.display())))
}

/// The learning-curve figure of one run: return; cost with the limit dashed; λ; σ.
pub fn learning_curves(metrics: &Path, out: &Path, task: &str) -> Result<(), Error> {
    let table = Table::read(metrics)?;
    let col = |name: &str| table.column(name).unwrap_or_default();
    let x = col("env_steps");
    let limit = col("cost_limit").first().copied();
    let one = |title: &str, column: &str, limit: Option<f64>| Panel {
        title: title.to_owned(),
        series: vec![Series {
            label: String::new(),
            x: x.clone(),
            y: col(column),
            band: None,
            color: 0,
            dashed: false,
        }],
        limit,
    };
    let panels = [
        one("episode return", "ep_return", None),
        one("episode cost", "ep_cost", limit),
        one("lambda", "lambda", None),
        one("sigma", "sigma", None),
    ];
    figure(out, &format!("{task}: learning curves"), &panels, 2)
}
