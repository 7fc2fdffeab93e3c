//! PNG figures like the paper's: attitude, rates, altitude, 2D and 3D trajectory, and overlays of
//! two runs. Text uses the embedded DejaVu Sans, so no system font is needed.

use std::path::Path;
use std::sync::Once;

use crate::{Result, msg};
use plotters::prelude::*;
use sim::Sample;

mod boxes;
mod overlays;
pub use boxes::*;
pub use overlays::*;

/// At most this many points per line: more are invisible at this resolution and slow to draw.
const MAX_POINTS: usize = 3000;

pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Failing only means text is missing from the figures; the data are unaffected.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

/// One line of a panel.
pub struct Line {
    /// Legend label.
    pub label: String,
    /// Colour.
    pub color: RGBColor,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
}

/// A labelled 3D line: (label, colour, (east, north, altitude) points).
pub type Line3 = (String, RGBColor, Vec<(f64, f64, f64)>);

/// One panel: a y label and its lines.
pub struct Panel {
    /// Y axis label with unit.
    pub y_label: String,
    /// Lines.
    pub lines: Vec<Line>,
}

fn decimate<T: Copy>(v: &[T]) -> Vec<T> {
    let step = v.len().div_ceil(MAX_POINTS).max(1);
    v.iter().step_by(step).copied().collect()
}

fn bounds(points: impl Iterator<Item = (f64, f64)>) -> ((f64, f64), (f64, f64)) {
    let mut b = (
        (f64::INFINITY, f64::NEG_INFINITY),
        (f64::INFINITY, f64::NEG_INFINITY),
    );
    for (x, y) in points {
        if x.is_finite() && y.is_finite() {
            b.0 = (b.0.0.min(x), b.0.1.max(x));
            b.1 = (b.1.0.min(y), b.1.1.max(y));
        }
    }
    let pad = |(lo, hi): (f64, f64)| {
        if !lo.is_finite() {
            return (0.0, 1.0);
        }
        let span = (hi - lo).max(1e-9 * lo.abs().max(1.0)).max(1e-12);
        (lo - 0.05 * span, hi + 0.05 * span)
    };
    (pad(b.0), pad(b.1))
}

/// Draws a figure atomically ([`crate::written_atomically`]): a failed drawing never leaves half an
/// image nor destroys an earlier one.
pub(crate) fn drawn_atomically(path: &Path, draw: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    crate::written_atomically(path, draw)
}

/// An RGB canvas of `size` pixels.
pub(crate) fn canvas(size: (u32, u32)) -> Vec<u8> {
    vec![0; size.0 as usize * size.1 as usize * 3]
}

/// Writes the canvas as PNG with the best deflate compression. Why not plotters' own file output: it
/// saves with the `image` crate's fast setting, five times larger for these line drawings (24 MB of
/// figures per `pida paper` against under 5 MB), which is what puts its results past 60 MB.
pub(crate) fn save_png(path: &Path, pixels: &[u8], size: (u32, u32)) -> Result<()> {
    use image::ImageEncoder as _;
    let file = std::fs::File::create(path).map_err(|e| msg!("creating {}: {e}", path.display()))?;
    let mut out = std::io::BufWriter::new(file);
    image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Default,
        image::codecs::png::FilterType::Adaptive,
    )
    .write_image(pixels, size.0, size.1, image::ColorType::Rgb8)
    .map_err(|e| msg!("writing {}: {e}", path.display()))?;
    std::io::Write::flush(&mut out).map_err(|e| msg!("writing {}: {e}", path.display()))
}

/// A 2D chart of f64 ranges on a bitmap.
type Chart2d<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Draws `lines` (decimated) with their legend in the upper right.
fn draw_lines<'a>(chart: &mut Chart2d<'a, 'a>, lines: &[Line]) -> Result<()> {
    for line in lines {
        let color = line.color;
        chart
            .draw_series(LineSeries::new(decimate(&line.points), color.stroke_width(2)))
            .map_err(|e| msg!("{e}"))?
            .label(line.label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| msg!("{e}"))?;
    Ok(())
}

/// Stacked panels sharing an x label.
pub fn panels(path: &Path, title: &str, x_label: &str, panels: &[Panel]) -> Result<()> {
    drawn_atomically(path, |p| draw_panels(p, title, x_label, panels))
}

fn draw_panels(path: &Path, title: &str, x_label: &str, panels: &[Panel]) -> Result<()> {
    register_font();
    let height = 280 * panels.len() as u32 + 40;
    let size = (1100, height);
    let mut pixels = canvas(size);
    paint_panels(&mut pixels, size, title, x_label, panels)?;
    save_png(path, &pixels, size)
}

fn paint_panels(
    pixels: &mut [u8],
    size: (u32, u32),
    title: &str,
    x_label: &str,
    panels: &[Panel],
) -> Result<()> {
    let root = BitMapBackend::with_buffer(pixels, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| msg!("{e}"))?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(|e| msg!("{e}"))?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, panel) in areas.iter().zip(panels) {
        let ((x0, x1), (y0, y1)) = bounds(panel.lines.iter().flat_map(|l| l.points.iter().copied()));
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| msg!("{e}"))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(panel.y_label.as_str())
            .draw()
            .map_err(|e| msg!("{e}"))?;
        draw_lines(&mut chart, &panel.lines)?;
    }
    root.present().map_err(|e| msg!("{e}"))?;
    Ok(())
}

/// A 3D trajectory (north, east, altitude) with optional reference.
pub fn trajectory_3d(path: &Path, title: &str, lines: &[Line3]) -> Result<()> {
    drawn_atomically(path, |p| draw_trajectory_3d(p, title, lines))
}

fn draw_trajectory_3d(path: &Path, title: &str, lines: &[Line3]) -> Result<()> {
    register_font();
    let size = (1000, 900);
    let mut pixels = canvas(size);
    paint_trajectory_3d(&mut pixels, size, title, lines)?;
    save_png(path, &pixels, size)
}

fn paint_trajectory_3d(pixels: &mut [u8], size: (u32, u32), title: &str, lines: &[Line3]) -> Result<()> {
    let root = BitMapBackend::with_buffer(pixels, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| msg!("{e}"))?;
    let all = lines.iter().flat_map(|l| l.2.iter().copied());
    let (x, y) = bounds(all.clone().map(|(x, y, _)| (x, y)));
    let (z, _) = bounds(all.map(|(_, _, z)| (z, 0.0)));
    // To scale: the three axes span the same length (the longest of the three), each centred on
    // its data, so a climb and a circle keep their proportions.
    let span = (x.1 - x.0).max(y.1 - y.0).max(z.1 - z.0);
    let centred = |(lo, hi): (f64, f64)| (0.5 * (lo + hi) - 0.5 * span, 0.5 * (lo + hi) + 0.5 * span);
    let ((x0, x1), (y0, y1), (z0, z1)) = (centred(x), centred(y), centred(z));
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(20)
        .build_cartesian_3d(x0..x1, z0..z1, y0..y1)
        .map_err(|e| msg!("{e}"))?;
    chart.with_projection(|mut p| {
        p.yaw = 0.6;
        p.pitch = 0.35;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart.configure_axes().draw().map_err(|e| msg!("{e}"))?;
    for (label, color, pts) in lines {
        let color = *color;
        let pts: Vec<(f64, f64, f64)> = decimate(pts).into_iter().map(|(x, y, z)| (x, z, y)).collect();
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(|e| msg!("{e}"))?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| msg!("{e}"))?;
    root.present().map_err(|e| msg!("{e}"))?;
    Ok(())
}

const TRUE_COLORS: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
];
const REF_COLOR: RGBColor = RGBColor(0, 0, 0);

fn series(samples: &[Sample], f: impl Fn(&Sample) -> f64) -> Vec<(f64, f64)> {
    samples.iter().map(|s| (s.t, f(s))).collect()
}

fn attitude_ref(s: &Sample, k: usize) -> f64 {
    s.command
        .map_or(s.setpoint.attitude[k], |c| c.attitude_ref[k])
        .to_degrees()
}

/// Every figure of one run, named `<stem>_*.png` in `dir`. Returns the files written.
pub fn flight_figures(dir: &Path, stem: &str, title: &str, samples: &[Sample]) -> Result<Vec<String>> {
    let mut written = Vec::new();
    let names = ["roll phi [deg]", "pitch theta [deg]", "yaw psi [deg]"];
    let att: Vec<Panel> = (0..3)
        .map(|k| Panel {
            y_label: names[k].into(),
            lines: vec![
                Line {
                    label: "true".into(),
                    color: TRUE_COLORS[0],
                    points: series(samples, |s| s.truth.euler()[k].to_degrees()),
                },
                Line {
                    label: "reference".into(),
                    color: REF_COLOR,
                    points: series(samples, |s| attitude_ref(s, k)),
                },
            ],
        })
        .collect();
    let f = format!("{stem}_attitude.png");
    panels(
        &dir.join(&f),
        &format!("{title}: roll, pitch and yaw"),
        "t [s]",
        &att,
    )?;
    written.push(f);

    let rate_names = ["p [deg/s]", "q [deg/s]", "r [deg/s]"];
    let rates: Vec<Panel> = (0..3)
        .map(|k| Panel {
            y_label: rate_names[k].into(),
            lines: vec![Line {
                label: "true".into(),
                color: TRUE_COLORS[1],
                points: series(samples, |s| s.truth.rates()[k].to_degrees()),
            }],
        })
        .collect();
    let f = format!("{stem}_rates.png");
    panels(
        &dir.join(&f),
        &format!("{title}: angular velocity"),
        "t [s]",
        &rates,
    )?;
    written.push(f);

    let alt = [Panel {
        y_label: "altitude [m]".into(),
        lines: vec![
            Line {
                label: "true".into(),
                color: TRUE_COLORS[0],
                points: series(samples, |s| s.truth.altitude()),
            },
            Line {
                label: "reference".into(),
                color: REF_COLOR,
                points: series(samples, |s| s.setpoint.altitude),
            },
        ],
    }];
    let f = format!("{stem}_altitude.png");
    panels(&dir.join(&f), &format!("{title}: altitude"), "t [s]", &alt)?;
    written.push(f);

    let mut lines2d = vec![Line {
        label: "true".into(),
        color: TRUE_COLORS[0],
        points: samples.iter().map(|s| (s.truth.x[1], s.truth.x[0])).collect(),
    }];
    let mut lines3d = vec![(
        "true".to_owned(),
        TRUE_COLORS[0],
        samples
            .iter()
            .map(|s| (s.truth.x[1], s.truth.x[0], s.truth.altitude()))
            .collect::<Vec<_>>(),
    )];
    if samples.iter().any(|s| s.setpoint.position.is_some()) {
        let r: Vec<_> = samples
            .iter()
            .filter_map(|s| s.setpoint.position.map(|p| (p, s.setpoint.altitude)))
            .collect();
        lines2d.push(Line {
            label: "reference".into(),
            color: REF_COLOR,
            points: r.iter().map(|(p, _)| (p[1], p[0])).collect(),
        });
        lines3d.push((
            "reference".into(),
            REF_COLOR,
            r.iter().map(|(p, h)| (p[1], p[0], *h)).collect(),
        ));
    }
    let f = format!("{stem}_trajectory_2d.png");
    plane(
        &dir.join(&f),
        &format!("{title}: 2D trajectory (north vs east, to scale)"),
        "east y [m]",
        "north x [m]",
        &lines2d,
    )?;
    written.push(f);
    let f = format!("{stem}_trajectory_3d.png");
    trajectory_3d(
        &dir.join(&f),
        &format!("{title}: 3D trajectory (east, altitude, north)"),
        &lines3d,
    )?;
    written.push(f);
    Ok(written)
}

/// A convergence record (iteration, best objective) on a log scale.
pub fn convergence(path: &Path, title: &str, label: &str, record: &[(f64, f64)]) -> Result<()> {
    let points: Vec<(f64, f64)> = record.iter().map(|(i, v)| (*i, v.max(1e-300).log10())).collect();
    panels(
        path,
        title,
        "iteration",
        &[Panel {
            y_label: "log10 best objective".into(),
            lines: vec![Line {
                label: label.to_owned(),
                color: TRUE_COLORS[0],
                points,
            }],
        }],
    )
}
