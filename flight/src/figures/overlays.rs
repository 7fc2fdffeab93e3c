//! Figures of several runs on one set of axes: quantities against time, the 2D and 3D trajectories
//! to scale.

use super::*;

/// One quantity of a run drawn against time: its axis label, its value, and the reference it tracks
/// (drawn once, from the first run), if any.
pub struct Quantity {
    /// Y axis label with unit.
    pub label: &'static str,
    /// The value of a sample.
    pub value: fn(&Sample) -> f64,
    /// The reference of a sample.
    pub reference: Option<fn(&Sample) -> f64>,
}

/// Roll, pitch, yaw in degrees with the attitude the controller tracked.
pub const ATTITUDE: [Quantity; 3] = [
    Quantity {
        label: "roll phi [deg]",
        value: |s| s.truth.euler()[0].to_degrees(),
        reference: Some(|s| attitude_ref(s, 0)),
    },
    Quantity {
        label: "pitch theta [deg]",
        value: |s| s.truth.euler()[1].to_degrees(),
        reference: Some(|s| attitude_ref(s, 1)),
    },
    Quantity {
        label: "yaw psi [deg]",
        value: |s| s.truth.euler()[2].to_degrees(),
        reference: Some(|s| attitude_ref(s, 2)),
    },
];

/// Body rates in degrees per second (no reference: the paper draws none).
pub const RATES: [Quantity; 3] = [
    Quantity {
        label: "p [deg/s]",
        value: |s| s.truth.rates()[0].to_degrees(),
        reference: None,
    },
    Quantity {
        label: "q [deg/s]",
        value: |s| s.truth.rates()[1].to_degrees(),
        reference: None,
    },
    Quantity {
        label: "r [deg/s]",
        value: |s| s.truth.rates()[2].to_degrees(),
        reference: None,
    },
];

/// Altitude with its reference.
pub const ALTITUDE: Quantity = Quantity {
    label: "altitude [m]",
    value: |s| s.truth.altitude(),
    reference: Some(|s| s.setpoint.altitude),
};

/// North and east position with the trajectory's reference (the reference is the start position
/// where the scenario has none).
pub const POSITION: [Quantity; 2] = [
    Quantity {
        label: "north x [m]",
        value: |s| s.truth.x[0],
        reference: Some(|s| s.setpoint.position.map_or(f64::NAN, |p| p[0])),
    },
    Quantity {
        label: "east y [m]",
        value: |s| s.truth.x[1],
        reference: Some(|s| s.setpoint.position.map_or(f64::NAN, |p| p[1])),
    },
];

/// Every run's `quantities` against time, one panel each, the reference from the first run.
pub fn runs_panels(
    path: &Path,
    title: &str,
    runs: &[(&str, &[Sample])],
    quantities: &[&Quantity],
) -> Result<()> {
    let panels_: Vec<Panel> = quantities
        .iter()
        .map(|q| {
            let mut lines: Vec<Line> = runs
                .iter()
                .enumerate()
                .map(|(i, (label, samples))| Line {
                    label: (*label).to_owned(),
                    color: TRUE_COLORS[i % 3],
                    points: series(samples, q.value),
                })
                .collect();
            if let (Some(r), Some((_, samples))) = (q.reference, runs.first()) {
                lines.push(Line {
                    label: "reference".into(),
                    color: REF_COLOR,
                    points: series(samples, r),
                });
            }
            Panel {
                y_label: q.label.into(),
                lines,
            }
        })
        .collect();
    panels(path, title, "t [s]", &panels_)
}

/// Two (or more) runs of one scenario on the same axes: roll, pitch, yaw and altitude.
pub fn overlay(path: &Path, title: &str, runs: &[(&str, &[Sample])]) -> Result<()> {
    let [a, b, c] = &ATTITUDE;
    runs_panels(path, title, runs, &[a, b, c, &ALTITUDE])
}

/// Two (or more) runs' horizontal trajectories on the same axes, with the reference of the first.
pub fn trajectory_overlay(path: &Path, title: &str, runs: &[(&str, &[Sample])]) -> Result<()> {
    let mut lines: Vec<Line> = runs
        .iter()
        .enumerate()
        .map(|(i, (label, samples))| Line {
            label: (*label).to_owned(),
            color: TRUE_COLORS[i % 3],
            points: samples.iter().map(|s| (s.truth.x[1], s.truth.x[0])).collect(),
        })
        .collect();
    if let Some((_, samples)) = runs.first() {
        lines.push(Line {
            label: "reference".into(),
            color: REF_COLOR,
            points: samples
                .iter()
                .filter_map(|s| s.setpoint.position.map(|p| (p[1], p[0])))
                .collect(),
        });
    }
    plane(path, title, "east y [m]", "north x [m]", &lines)
}

/// Lines in the horizontal plane drawn to scale: a metre is as long on both axes (a circle stays a
/// circle), whatever the spread of the data in each direction.
pub fn plane(path: &Path, title: &str, x_label: &str, y_label: &str, lines: &[Line]) -> Result<()> {
    drawn_atomically(path, |p| draw_plane(p, title, x_label, y_label, lines))
}

/// Canvas and the parts of it that are not the plot area (title, margins, label areas), pixels.
const PLANE_SIZE: (u32, u32) = (1000, 1000);
const PLANE_TITLE: u32 = 40;
const PLANE_MARGIN: u32 = 12;
const PLANE_X_LABELS: u32 = 40;
const PLANE_Y_LABELS: u32 = 70;

/// Widens the narrower of two ranges about its centre so that both have the same length per pixel
/// of a plot area `w` × `h`.
pub fn equal_scale(x: (f64, f64), y: (f64, f64), w: f64, h: f64) -> ((f64, f64), (f64, f64)) {
    let per_pixel = ((x.1 - x.0) / w).max((y.1 - y.0) / h);
    let centred = |(lo, hi): (f64, f64), pixels: f64| {
        let c = 0.5 * (lo + hi);
        (c - 0.5 * per_pixel * pixels, c + 0.5 * per_pixel * pixels)
    };
    (centred(x, w), centred(y, h))
}

fn draw_plane(path: &Path, title: &str, x_label: &str, y_label: &str, lines: &[Line]) -> Result<()> {
    register_font();
    let size = PLANE_SIZE;
    let mut pixels = canvas(size);
    paint_plane(&mut pixels, size, title, x_label, y_label, lines)?;
    save_png(path, &pixels, size)
}

fn paint_plane(
    pixels: &mut [u8],
    size: (u32, u32),
    title: &str,
    x_label: &str,
    y_label: &str,
    lines: &[Line],
) -> Result<()> {
    let root = BitMapBackend::with_buffer(pixels, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| msg!("{e}"))?;
    let w = f64::from(PLANE_SIZE.0 - 2 * PLANE_MARGIN - PLANE_Y_LABELS);
    let h = f64::from(PLANE_SIZE.1 - PLANE_TITLE - 2 * PLANE_MARGIN - PLANE_X_LABELS);
    let (x, y) = bounds(lines.iter().flat_map(|l| l.points.iter().copied()));
    let ((x0, x1), (y0, y1)) = equal_scale(x, y, w, h);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(PLANE_MARGIN)
        .x_label_area_size(PLANE_X_LABELS)
        .y_label_area_size(PLANE_Y_LABELS)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| msg!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()
        .map_err(|e| msg!("{e}"))?;
    draw_lines(&mut chart, lines)?;
    root.present().map_err(|e| msg!("{e}"))?;
    Ok(())
}

/// Several runs' 3D trajectories (east, north, altitude) on one set of axes, with the reference of
/// the first run where the scenario has one.
pub fn trajectory_3d_overlay(path: &Path, title: &str, runs: &[(&str, &[Sample])]) -> Result<()> {
    let mut lines: Vec<Line3> = runs
        .iter()
        .enumerate()
        .map(|(i, (label, samples))| {
            (
                (*label).to_owned(),
                TRUE_COLORS[i % 3],
                samples
                    .iter()
                    .map(|s| (s.truth.x[1], s.truth.x[0], s.truth.altitude()))
                    .collect(),
            )
        })
        .collect();
    if let Some((_, samples)) = runs.first() {
        let r: Vec<(f64, f64, f64)> = samples
            .iter()
            .filter_map(|s| s.setpoint.position.map(|p| (p[1], p[0], s.setpoint.altitude)))
            .collect();
        if !r.is_empty() {
            lines.push(("reference".into(), REF_COLOR, r));
        }
    }
    trajectory_3d(path, title, &lines)
}
