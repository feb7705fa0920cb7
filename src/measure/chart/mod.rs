//! Convergence charts: log-log error against a cost (seconds, or density lookups), one line
//! per method, its first point (the time to first pixel) marked, the reference's own error as
//! a dashed noise floor. Written as SVG and PNG (plotters; the font is compiled in, so the
//! charts need nothing from the system).

use anyhow::{Result, anyhow};
use plotters::prelude::*;
use std::path::Path;

/// One method's curve: (cost, error) points in pass order.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// The highest relMSE drawn.
const Y_MAX: f64 = 10.0;

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let font: &'static [u8] = include_bytes!("DejaVuSans.ttf");
        // Registration fails only on an unreadable font, which this one is not.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, font);
    });
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    if lo.is_finite() {
        (lo / 1.5, hi * 1.5)
    } else {
        (1e-6, 1.0)
    }
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    x_label: &str,
    series: &[Series],
    floor: Option<f64>,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let (x0, x1) = range(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    // Errors above Y_MAX (an exploding estimator) are drawn on the chart's top edge.
    let (y0, y1) = range(
        series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1.min(Y_MAX)))
            .chain(floor),
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc("relMSE")
        // At most a few labels a decade: a range of a decade or two otherwise labels every
        // digit, and the labels run into each other at its top.
        .x_labels(8)
        .y_labels(8)
        .x_label_formatter(&|v| format!("{v:.0e}"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    for (i, s) in series.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|p| p.0 > 0.0 && p.1 > 0.0)
            .map(|p| (p.0, if p.1.is_finite() { p.1.min(y1) } else { y1 }))
            .collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(|e| anyhow!("{e}"))?
            .label(s.name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
        // The first image: the time to first pixel.
        if let Some(first) = pts.first() {
            chart
                .draw_series(std::iter::once(Circle::new(*first, 5, color.filled())))
                .map_err(|e| anyhow!("{e}"))?;
        }
    }
    if let Some(f) = floor {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x0, f), (x1, f)],
                6,
                4,
                BLACK.stroke_width(1),
            ))
            .map_err(|e| anyhow!("{e}"))?
            .label("reference noise floor")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(1)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// Writes `stem.svg` and `stem.png`.
pub fn write(
    stem: &Path,
    title: &str,
    x_label: &str,
    series: &[Series],
    floor: Option<f64>,
) -> Result<()> {
    register_font();
    let size = (900, 600);
    let svg = stem.with_extension("svg");
    crate::files::atomic::write_atomic(&svg, |tmp| {
        draw(
            SVGBackend::new(tmp, size).into_drawing_area(),
            title,
            x_label,
            series,
            floor,
        )
    })?;
    let png = stem.with_extension("png");
    crate::files::atomic::write_atomic(&png, |tmp| {
        // The bitmap backend picks the encoder from the file's extension.
        let with_ext = tmp.with_extension("png");
        draw(
            BitMapBackend::new(&with_ext, size).into_drawing_area(),
            title,
            x_label,
            series,
            floor,
        )?;
        std::fs::rename(&with_ext, tmp)?;
        Ok(())
    })
}
