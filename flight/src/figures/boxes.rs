//! Distributions side by side: one horizontal box per row (10th–90th percentile whiskers, the
//! quartiles' box, the median's bar), for a campaign's comparison of components over seeds and
//! perturbations. Rows are horizontal so that long labels (`cascade / ekf-params`) stay readable.

use std::path::Path;

use plotters::prelude::*;

use super::{canvas, drawn_atomically, register_font, save_png};
use crate::{Result, msg};

/// One row: its label, how many values it summarises, and their 10th, 25th, 50th, 75th and 90th
/// percentiles.
#[derive(Debug, Clone)]
pub struct BoxRow {
    /// Label.
    pub label: String,
    /// Values behind it.
    pub n: usize,
    /// p10, p25, p50, p75, p90.
    pub quantiles: [f64; 5],
}

/// Draws `rows` as horizontal boxes over `x_label` (a log10 axis when `log`, for metrics that
/// span decades, such as a position error from centimetres to a lost vehicle's metres).
pub fn boxes(path: &Path, title: &str, x_label: &str, rows: &[BoxRow], log: bool) -> Result<()> {
    drawn_atomically(path, |p| draw_boxes(p, title, x_label, rows, log))
}

fn draw_boxes(path: &Path, title: &str, x_label: &str, rows: &[BoxRow], log: bool) -> Result<()> {
    register_font();
    let size = (1000, 90 + 34 * rows.len().max(1) as u32);
    let mut pixels = canvas(size);
    {
        let f = |v: f64| if log { v.max(1e-12).log10() } else { v };
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for r in rows {
            for q in r.quantiles {
                if f(q).is_finite() {
                    lo = lo.min(f(q));
                    hi = hi.max(f(q));
                }
            }
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        let span = (hi - lo).max(1e-9);
        let (x0, x1) = (lo - 0.05 * span, hi + 0.05 * span);
        let root = BitMapBackend::with_buffer(&mut pixels, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| msg!("{e}"))?;
        let root = root.titled(title, ("sans-serif", 20)).map_err(|e| msg!("{e}"))?;
        let n = rows.len() as f64;
        let mut chart = ChartBuilder::on(&root)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(220)
            .build_cartesian_2d(x0..x1, -0.5..(n - 0.5).max(0.5))
            .map_err(|e| msg!("{e}"))?;
        let labels: Vec<String> = rows.iter().map(|r| format!("{} ({})", r.label, r.n)).collect();
        let desc = if log {
            format!("{x_label}, log10")
        } else {
            x_label.to_owned()
        };
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(rows.len().max(1))
            .y_label_formatter(&|y: &f64| {
                let i = y.round();
                if (y - i).abs() < 1e-6 && i >= 0.0 {
                    labels
                        .get(rows.len() - 1 - i as usize)
                        .cloned()
                        .unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .x_desc(desc)
            .draw()
            .map_err(|e| msg!("{e}"))?;
        for (k, r) in rows.iter().enumerate() {
            // The first row at the top.
            let y = (rows.len() - 1 - k) as f64;
            let [p10, p25, p50, p75, p90] = r.quantiles.map(f);
            let color = Palette99::pick(k).to_rgba();
            chart
                .draw_series([
                    PathElement::new(vec![(p10, y), (p25, y)], BLACK.stroke_width(1)),
                    PathElement::new(vec![(p75, y), (p90, y)], BLACK.stroke_width(1)),
                    PathElement::new(vec![(p10, y - 0.15), (p10, y + 0.15)], BLACK.stroke_width(1)),
                    PathElement::new(vec![(p90, y - 0.15), (p90, y + 0.15)], BLACK.stroke_width(1)),
                ])
                .map_err(|e| msg!("{e}"))?;
            chart
                .draw_series([Rectangle::new(
                    [(p25, y - 0.3), (p75, y + 0.3)],
                    color.mix(0.6).filled(),
                )])
                .map_err(|e| msg!("{e}"))?;
            chart
                .draw_series([Rectangle::new(
                    [(p25, y - 0.3), (p75, y + 0.3)],
                    BLACK.stroke_width(1),
                )])
                .map_err(|e| msg!("{e}"))?;
            chart
                .draw_series([PathElement::new(
                    vec![(p50, y - 0.3), (p50, y + 0.3)],
                    BLACK.stroke_width(3),
                )])
                .map_err(|e| msg!("{e}"))?;
        }
        root.present().map_err(|e| msg!("{e}"))?;
    }
    save_png(path, &pixels, size)
}
