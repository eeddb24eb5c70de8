//! A [`Picture`] drawn as a PNG: one image pixel per grid pixel (viridis), framed by
//! axes labelled in the scene's coordinates with their units, a colour bar with its
//! scale, and a title with the field, its units, the view and the time. The image is
//! the grid plus fixed margins ([`size`]), so that `pixels` fixes the picture's size.
//!
//! **Depends on**: plotters (bitmap backend), the png encoder, `font`.

use plotters::prelude::*;

use super::font::{register_embedded_font, FONT};
use super::{Axis, Kind, Picture, RenderError};

pub const MARGIN_LEFT: u32 = 90;
pub const MARGIN_RIGHT: u32 = 150;
pub const MARGIN_TOP: u32 = 40;
pub const MARGIN_BOTTOM: u32 = 60;
/// The colour bar: its gap from the map and its width.
const BAR_GAP: i32 = 20;
const BAR_WIDTH: i32 = 20;
/// Pixels that hold no value (no particle reaches them, or not positive on a log scale).
const NO_DATA: RGBColor = RGBColor(210, 210, 210);

/// matplotlib's viridis at nine evenly spaced points, interpolated linearly between.
const VIRIDIS: [(u8, u8, u8); 9] = [
    (68, 1, 84),
    (71, 44, 122),
    (59, 81, 139),
    (44, 113, 142),
    (33, 144, 141),
    (39, 173, 129),
    (92, 200, 99),
    (170, 220, 50),
    (253, 231, 37),
];

/// The PNG's width and height for a grid of `nx` by `ny` pixels.
pub fn size(nx: usize, ny: usize) -> (u32, u32) {
    let side = |n: usize| u32::try_from(n).unwrap_or(u32::MAX);
    (
        side(nx).saturating_add(MARGIN_LEFT + MARGIN_RIGHT),
        side(ny).saturating_add(MARGIN_TOP + MARGIN_BOTTOM),
    )
}

/// The colour of a fraction of the colour range.
pub fn colour(t: f64) -> RGBColor {
    let x = t.clamp(0.0, 1.0) * (VIRIDIS.len() - 1) as f64;
    let k = (x as usize).min(VIRIDIS.len() - 2);
    let f = x - k as f64;
    let mix = |a: u8, b: u8| (f64::from(a) + f * (f64::from(b) - f64::from(a))).round() as u8;
    let (a, b) = (VIRIDIS[k], VIRIDIS[k + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A pixel's value on the colour scale: itself, or its log10 (none if not positive).
fn scaled(v: f64, log: bool) -> Option<f64> {
    let s = if log { v.log10() } else { v };
    (s.is_finite() && !(log && v <= 0.0)).then_some(s)
}

/// The range of the scaled values, widened where they are all equal.
fn range(p: &Picture) -> (f64, f64) {
    let (lo, hi) = p
        .values
        .iter()
        .filter_map(|&v| scaled(v, p.query.log))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if hi > lo {
        (lo, hi)
    } else {
        let pad = if lo == 0.0 { 1.0 } else { 0.01 * lo.abs() };
        (lo - pad, hi + pad)
    }
}

/// A tick label with four significant digits: `0.125`, `12.5`, `3.2e-5`.
pub fn tick_label(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let magnitude = v.abs().log10().floor();
    if (-3.0..4.0).contains(&magnitude) {
        let decimals = (3.0 - magnitude).max(0.0) as usize;
        let s = format!("{v:.decimals$}");
        let s = if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.')
        } else {
            &s
        };
        s.to_string()
    } else {
        format!("{v:.2e}")
    }
}

fn title(p: &Picture) -> String {
    let name = if p.query.log {
        format!("log10 {}", p.label)
    } else {
        p.label.clone()
    };
    let view = match (p.dim, p.query.kind) {
        (2, _) => String::new(),
        (_, Kind::Slice) => format!(
            ", slice at {} = {}",
            Axis::name(p.query.axis.index()),
            tick_label(p.slice_at.unwrap_or(0.0))
        ),
        (_, Kind::Projection) => format!(", projection along {}", Axis::name(p.query.axis.index())),
    };
    format!("{name} [{}]{view}, t = {} s", p.units, tick_label(p.time))
}

/// The PNG of `p`.
pub fn draw(p: &Picture) -> Result<Vec<u8>, RenderError> {
    register_embedded_font();
    let (w, h) = size(p.frame.nx, p.frame.ny);
    let cells = (w as usize) * (h as usize) * 3;
    let mut rgb = vec![255u8; cells];
    let failed = |e: &dyn std::fmt::Display| RenderError::Draw(e.to_string());
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| failed(&e))?;
        axes(&root, p).map_err(|e| failed(&e))?;
        let range = range(p);
        map(&root, p, range).map_err(|e| failed(&e))?;
        colour_bar(&root, p, range).map_err(|e| failed(&e))?;
        root.present().map_err(|e| failed(&e))?;
    }
    encode(&rgb, w, h)
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type DrawResult = Result<(), String>;

fn text_of(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// The frame's axes in scene coordinates, and the title above.
fn axes(root: &Area<'_>, p: &Picture) -> DrawResult {
    let f = &p.frame;
    let (x1, y1) = (f.x0 + f.nx as f64 * f.dx, f.y0 + f.ny as f64 * f.dy);
    let mut chart = ChartBuilder::on(root)
        .margin_top(MARGIN_TOP)
        .margin_right(MARGIN_RIGHT)
        .x_label_area_size(MARGIN_BOTTOM)
        .y_label_area_size(MARGIN_LEFT)
        .build_cartesian_2d(f.x0..x1, f.y0..y1)
        .map_err(text_of)?;
    let ticks = |n: usize| (n / 80).clamp(2, 10);
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(ticks(f.nx))
        .y_labels(ticks(f.ny))
        .x_desc(format!("{} [cm]", Axis::name(p.axes.0)))
        .y_desc(format!("{} [cm]", Axis::name(p.axes.1)))
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v))
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .draw()
        .map_err(text_of)?;
    root.draw(&Text::new(title(p), (10, 12), (FONT, 16)))
        .map_err(text_of)
}

/// The grid, one image pixel per grid pixel, the top row first.
fn map(root: &Area<'_>, p: &Picture, (lo, hi): (f64, f64)) -> DrawResult {
    let f = &p.frame;
    for row in 0..f.ny {
        let j = f.ny - 1 - row;
        for i in 0..f.nx {
            let colour = match scaled(p.values[j * f.nx + i], p.query.log) {
                Some(v) => colour((v - lo) / (hi - lo)),
                None => NO_DATA,
            };
            let at = (
                MARGIN_LEFT as i32 + i as i32,
                MARGIN_TOP as i32 + row as i32,
            );
            root.draw_pixel(at, &colour).map_err(text_of)?;
        }
    }
    Ok(())
}

/// The colour bar right of the map, with labelled ticks of the scaled values.
fn colour_bar(root: &Area<'_>, p: &Picture, (lo, hi): (f64, f64)) -> DrawResult {
    let ny = p.frame.ny as i32;
    let left = MARGIN_LEFT as i32 + p.frame.nx as i32 + BAR_GAP;
    let top = MARGIN_TOP as i32;
    for row in 0..ny {
        let t = 1.0 - (f64::from(row) + 0.5) / f64::from(ny);
        let c = colour(t);
        for x in left..left + BAR_WIDTH {
            root.draw_pixel((x, top + row), &c).map_err(text_of)?;
        }
    }
    // The border lies just outside the bar's pixels.
    root.draw(&Rectangle::new(
        [(left - 1, top - 1), (left + BAR_WIDTH, top + ny)],
        BLACK.stroke_width(1),
    ))
    .map_err(text_of)?;
    let ticks = if ny < 60 { 2 } else { 5 };
    for k in 0..ticks {
        let t = k as f64 / (ticks - 1) as f64;
        let y = top + ((1.0 - t) * f64::from(ny - 1)).round() as i32;
        let x = left + BAR_WIDTH;
        root.draw(&PathElement::new(vec![(x, y), (x + 4, y)], BLACK))
            .map_err(text_of)?;
        let label = tick_label(lo + t * (hi - lo));
        root.draw(&Text::new(label, (x + 7, y - 7), (FONT, 13)))
            .map_err(text_of)?;
    }
    Ok(())
}

fn encode(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, RenderError> {
    let failed = |e: ::png::EncodingError| RenderError::Draw(e.to_string());
    let mut out = Vec::new();
    let mut encoder = ::png::Encoder::new(&mut out, w, h);
    encoder.set_color(::png::ColorType::Rgb);
    encoder.set_depth(::png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(failed)?;
    writer.write_image_data(rgb).map_err(failed)?;
    writer.finish().map_err(failed)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_keep_four_digits() {
        assert_eq!(tick_label(0.125), "0.125");
        assert_eq!(tick_label(12.5), "12.5");
        assert_eq!(tick_label(1.0), "1");
        assert_eq!(tick_label(-0.5), "-0.5");
        assert_eq!(tick_label(3.2e-5), "3.20e-5");
        assert_eq!(tick_label(0.0), "0");
    }

    /// A 32 x 16 grid rising from left to right: the PNG is the grid plus the margins,
    /// the map's pixels have the colours of their values, and the colour bar runs from
    /// the top colour to the bottom one.
    #[test]
    fn the_map_and_the_colour_bar_are_drawn_in_their_colours() {
        let (nx, ny) = (32, 16);
        let picture = Picture {
            frame: super::super::grid::Frame {
                nx,
                ny,
                x0: 0.0,
                y0: 0.0,
                dx: 1.0 / 32.0,
                dy: 1.0 / 32.0,
            },
            values: (0..nx * ny).map(|k| (k % nx) as f64).collect(),
            label: "density".into(),
            units: "g cm^-3".into(),
            axes: (0, 1),
            query: super::super::Query::default(),
            slice_at: None,
            time: 0.5,
            dim: 3,
        };
        let bytes = draw(&picture).unwrap();
        let decoder = ::png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().unwrap();
        let mut rgb = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut rgb).unwrap();
        assert_eq!((info.width, info.height), size(nx, ny));
        let at = |x: u32, y: u32| {
            let k = 3 * (y * info.width + x) as usize;
            RGBColor(rgb[k], rgb[k + 1], rgb[k + 2])
        };
        let (left, top) = (MARGIN_LEFT, MARGIN_TOP);
        assert_eq!(at(left, top + 3), colour(0.0));
        assert_eq!(at(left + 31, top + 3), colour(1.0));
        let bar = left + nx as u32 + BAR_GAP as u32 + BAR_WIDTH as u32 / 2;
        assert_eq!(at(bar, top), colour(1.0 - 0.5 / 16.0));
        assert_eq!(at(bar, top + 15), colour(0.5 / 16.0));
    }

    #[test]
    fn the_colour_map_runs_from_dark_purple_to_yellow() {
        assert_eq!(colour(0.0), RGBColor(68, 1, 84));
        assert_eq!(colour(1.0), RGBColor(253, 231, 37));
        assert_eq!(colour(0.5), RGBColor(33, 144, 141));
        assert_eq!(colour(f64::NAN.max(2.0)), RGBColor(253, 231, 37));
    }
}
