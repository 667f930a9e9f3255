//! The plots of 4.2 (Figs. 4.4–4.8): mean actions with 95 % confidence-interval bars.

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

/// One series of a plot: a name and (category, mean, CI half-width) points.
pub struct Series {
    /// Legend entry ("" for a single unnamed series).
    pub name: String,
    /// (category, mean, half-width) per category, in category order.
    pub points: Vec<(String, f64, f64)>,
}

fn fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

const COLOURS: [RGBColor; 3] = [
    RGBColor(40, 90, 210),
    RGBColor(210, 60, 40),
    RGBColor(40, 150, 60),
];

/// A mean-and-CI plot over categories, one offset marker per series, written as PNG.
pub fn mean_ci_plot(path: &Path, title: &str, x_label: &str, series: &[Series]) -> Result<()> {
    fonts();
    let cats: Vec<String> = series
        .first()
        .map(|s| s.points.iter().map(|p| p.0.clone()).collect())
        .unwrap_or_default();
    let top = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1 + p.2))
        .fold(0.0f64, f64::max)
        .max(1.0)
        * 1.15;
    let root = BitMapBackend::new(path, (720, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let n = cats.len() as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(-0.5f64..(n - 0.5), 0.0f64..top)?;
    let cats_for_fmt = cats.clone();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(cats.len().max(1))
        .x_label_formatter(&move |x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < cats_for_fmt.len() {
                cats_for_fmt[i as usize].clone()
            } else {
                String::new()
            }
        })
        .x_desc(x_label)
        .y_desc("actions to solve (mean, 95% CI)")
        .label_style(("sans-serif", 16))
        .draw()?;
    let k = series.len() as f64;
    for (si, s) in series.iter().enumerate() {
        let colour = COLOURS[si % COLOURS.len()];
        let off = if k > 1.0 {
            (si as f64 - (k - 1.0) / 2.0) * 0.18
        } else {
            0.0
        };
        let pts: Vec<(f64, f64, f64)> = s
            .points
            .iter()
            .enumerate()
            .map(|(i, p)| (i as f64 + off, p.1, p.2))
            .collect();
        chart.draw_series(pts.iter().map(|&(x, m, h)| {
            ErrorBar::new_vertical(x, m - h, m, m + h, colour.stroke_width(2), 10)
        }))?;
        let drawn = chart.draw_series(
            LineSeries::new(pts.iter().map(|&(x, m, _)| (x, m)), colour.stroke_width(1))
                .point_size(4),
        )?;
        if !s.name.is_empty() {
            drawn.label(s.name.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(3))
            });
        }
    }
    if series.iter().any(|s| !s.name.is_empty()) {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 16))
            .draw()?;
    }
    root.present()?;
    Ok(())
}
