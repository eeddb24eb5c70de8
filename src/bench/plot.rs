//! PNG plots of error against wall time, one per scene: log-log, one line per
//! configuration (and dimension), each point labelled by its resolution.
//!
//! Drawn with `plotters`' bitmap backend; text is rasterised by `ab_glyph` from DejaVu
//! Sans, which the `dejavu` crate embeds, so no system font or C library is needed.

use std::path::Path;

use plotters::prelude::*;

use super::report::Row;
use super::sweeps::primary_error;
use crate::render::font::{register_embedded_font, FONT};

const SIZE: (u32, u32) = (1000, 700);

/// Matplotlib's "tab10": ten colours that stay apart on white, where `Palette99`
/// starts with a yellow that is hard to read.
const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// One line of a plot: (wall time, value, resolution) for each successful run.
struct Line {
    label: String,
    points: Vec<(f64, f64, u32)>,
}

fn lines(rows: &[&Row], quantity: &str) -> Vec<Line> {
    let mut out: Vec<Line> = Vec::new();
    for r in rows {
        let label = format!("{}D {}", r.dim, r.config);
        let value = r.errors.get(quantity).copied();
        let point = match value {
            // A log axis cannot show zero or a non-finite value.
            Some(v) if r.failed.is_none() && v > 0.0 && v.is_finite() && r.wall_s > 0.0 => {
                (r.wall_s, v, r.resolution)
            }
            _ => continue,
        };
        match out.iter_mut().find(|l| l.label == label) {
            Some(l) => l.points.push(point),
            None => out.push(Line {
                label,
                points: vec![point],
            }),
        }
    }
    for l in &mut out {
        l.points.sort_by_key(|p| p.2);
    }
    out
}

/// A log axis range around `values`, padded by a fifth of a decade each side.
fn log_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, 0.0_f64), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !(lo.is_finite() && hi > 0.0) {
        return 0.1..1.0;
    }
    let pad = 10f64.powf(0.2);
    (lo / pad)..(hi * pad)
}

/// Tick marks of a log axis: labelled ones at 1, 2 and 5 times a power of ten (every
/// digit where the range is too short for three of those), and grid lines at every
/// digit. Plotters' own log axis labels only whole decades, which leaves most of
/// these plots, spanning a decade or two, with one label or none.
fn log_ticks(range: &std::ops::Range<f64>) -> (Vec<f64>, Vec<f64>) {
    let inside = |v: &f64| *v >= range.start && *v <= range.end;
    let lo = range.start.log10().floor() as i32;
    let hi = range.end.log10().ceil() as i32;
    let with = |digits: &[f64]| -> Vec<f64> {
        (lo..=hi)
            // Dividing by an exact power of ten gives the double nearest 0.02,
            // where multiplying by an inexact 0.01 need not.
            .flat_map(|k| {
                digits.iter().map(move |m| {
                    if k < 0 {
                        m / 10f64.powi(-k)
                    } else {
                        m * 10f64.powi(k)
                    }
                })
            })
            .filter(inside)
            .collect()
    };
    let every: Vec<f64> = with(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
    let mut bold = with(&[1.0, 2.0, 5.0]);
    if bold.len() < 3 {
        bold = every.clone();
    }
    let light = every.into_iter().filter(|v| !bold.contains(v)).collect();
    (bold, light)
}

/// The corner of the plot with the fewest points near it, for the legend: error
/// against time usually falls from upper left to lower right, but not always (the
/// Kelvin-Helmholtz amplitude grows, and a slow 3D line sits far right).
fn legend_corner(
    lines: &[Line],
    x: &std::ops::Range<f64>,
    y: &std::ops::Range<f64>,
) -> SeriesLabelPosition {
    // Position of a value across a log axis, 0 at the start and 1 at the end.
    let frac = |v: f64, r: &std::ops::Range<f64>| (v / r.start).ln() / (r.end / r.start).ln();
    let corners = [
        (SeriesLabelPosition::LowerLeft, 0.0, 0.0),
        (SeriesLabelPosition::UpperRight, 1.0, 1.0),
        (SeriesLabelPosition::UpperLeft, 0.0, 1.0),
        (SeriesLabelPosition::LowerRight, 1.0, 0.0),
    ];
    let crowd = |cx: f64, cy: f64| {
        lines
            .iter()
            .flat_map(|l| l.points.iter())
            .filter(|p| (frac(p.0, x) - cx).abs() < 0.45 && (frac(p.1, y) - cy).abs() < 0.45)
            .count()
    };
    corners
        .into_iter()
        .min_by_key(|&(_, cx, cy)| crowd(cx, cy))
        .map_or(SeriesLabelPosition::UpperRight, |c| c.0)
}

/// A tick label as short as its value allows: `0.02`, `5`, `300`, or `2e-3`.
fn tick_label(v: f64) -> String {
    if (1e-2..1e4).contains(&v) {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    } else {
        format!("{v:.0e}")
    }
}

/// Draws `<scene>.png` from the scene's rows into `path`: its primary error against
/// wall time. A scene without one (Brio-Wu, measured against a run of its own in the
/// tests) has no plot.
pub fn plot_scene(path: &Path, scene: &str, rows: &[&Row]) -> Result<(), String> {
    let Some(quantity) = primary_error(scene) else {
        return Ok(());
    };
    register_embedded_font();
    let lines = lines(rows, quantity);
    let all = || lines.iter().flat_map(|l| l.points.iter());
    let x_range = log_range(all().map(|p| p.0));
    let y_range = log_range(all().map(|p| p.1));
    let failed = |e: &dyn std::fmt::Display| format!("plotting {}: {e}", path.display());
    let corner = legend_corner(&lines, &x_range, &y_range);
    let (x_bold, x_light) = log_ticks(&x_range);
    let (y_bold, y_light) = log_ticks(&y_range);
    let x_axis = x_range
        .log_scale()
        .with_key_points(x_bold)
        .with_light_points(x_light);
    let y_axis = y_range
        .log_scale()
        .with_key_points(y_bold)
        .with_light_points(y_light);

    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| failed(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{scene}: {quantity} against wall time"), (FONT, 26))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(x_axis, y_axis)
        .map_err(|e| failed(&e))?;
    chart
        .configure_mesh()
        .x_desc("wall time (s)")
        .y_desc(quantity)
        .x_label_formatter(&|x| tick_label(*x))
        .y_label_formatter(&|y| tick_label(*y))
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .draw()
        .map_err(|e| failed(&e))?;

    for (i, line) in lines.iter().enumerate() {
        let color = COLOURS[i % COLOURS.len()].to_rgba();
        let xy: Vec<(f64, f64)> = line.points.iter().map(|p| (p.0, p.1)).collect();
        chart
            .draw_series(LineSeries::new(xy.clone(), color.stroke_width(2)))
            .map_err(|e| failed(&e))?
            .label(line.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart
            .draw_series(xy.iter().map(|&p| Circle::new(p, 4, color.filled())))
            .map_err(|e| failed(&e))?;
        // The resolution beside each point, nudged up-right so it clears the marker.
        chart
            .draw_series(line.points.iter().map(|&(x, y, res)| {
                EmptyElement::at((x, y))
                    + Text::new(
                        res.to_string(),
                        (6, -16),
                        (FONT, 14).into_font().color(&color),
                    )
            }))
            .map_err(|e| failed(&e))?;
    }
    if lines.is_empty() {
        root.draw(&Text::new(
            "no successful runs to show",
            (SIZE.0 as i32 / 2 - 120, SIZE.1 as i32 / 2),
            (FONT, 20),
        ))
        .map_err(|e| failed(&e))?;
    } else {
        chart
            .configure_series_labels()
            .position(corner)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 15))
            .draw()
            .map_err(|e| failed(&e))?;
    }
    root.present().map_err(|e| failed(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_ticks_label_one_two_five_and_fall_back_to_every_digit() {
        let (bold, light) = log_ticks(&(0.015..0.6));
        assert_eq!(bold, vec![0.02, 0.05, 0.1, 0.2, 0.5]);
        assert!(light.contains(&0.03) && !light.contains(&0.05));
        // Less than a decade: every digit gets a label.
        let (bold, _) = log_ticks(&(3.0e-3..8.0e-3));
        assert_eq!(bold.len(), 6, "{bold:?}");
        assert_eq!(tick_label(0.05), "0.05");
        assert_eq!(tick_label(200.0), "200");
        assert_eq!(tick_label(0.002), "2e-3");
    }
}
