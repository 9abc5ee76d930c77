//! PR-curve plots (PNG or SVG) drawn with pure-Rust `plotters` and a bundled
//! font subset, so no system font or graphics library is needed.

use crate::curve::PrCurve;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use thiserror::Error;

/// DejaVu Sans, subset to ASCII (see `assets/LICENSE_DEJAVU`).
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans-ascii.ttf");

/// Why a plot could not be written.
#[derive(Debug, Error)]
pub enum PlotError {
    #[error("{path}: unsupported plot format; use a .png or .svg file name", path = .0.display())]
    UnsupportedFormat(std::path::PathBuf),
    #[error("{path}: cannot draw the plot: {detail}", path = .0.display(), detail = .1)]
    Draw(std::path::PathBuf, String),
    #[error("{path}: cannot write the plot: {source}", path = .0.display(), source = .1)]
    Io(std::path::PathBuf, std::io::Error),
}

/// One curve of a panel.
pub struct PlotSeries<'a> {
    pub label: String,
    pub curve: &'a PrCurve,
}

/// One panel: a title and the curves of every model.
pub struct PlotPanel<'a> {
    pub title: String,
    pub series: Vec<PlotSeries<'a>>,
}

/// At most this many points per drawn curve: a 1M-point curve drawn point by
/// point would take seconds and look the same.
const MAX_DRAWN_POINTS: usize = 4000;

fn decimated(curve: &PrCurve) -> Vec<(f32, f32)> {
    let n = curve.len();
    let step = n.div_ceil(MAX_DRAWN_POINTS).max(1);
    let mut points: Vec<(f32, f32)> = (0..n)
        .step_by(step)
        .map(|i| (curve.recall[i], curve.precision[i]))
        .filter(|(r, p)| r.is_finite() && p.is_finite())
        .collect();
    if n > 0 && (n - 1) % step != 0 && curve.recall[n - 1].is_finite() {
        points.push((curve.recall[n - 1], curve.precision[n - 1]));
    }
    points
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    panels: &[PlotPanel],
) -> Result<(), String> {
    let e = |err: DrawingAreaErrorKind<DB::ErrorType>| err.to_string();
    root.fill(&WHITE).map_err(e)?;
    let areas = root.split_evenly((1, panels.len().max(1)));
    for (area, panel) in areas.iter().zip(panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(55)
            .build_cartesian_2d(0f32..1.0f32, 0f32..1.0f32)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("Recall")
            .y_desc("Precision")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(e)?;
        for (i, series) in panel.series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(
                    decimated(series.curve),
                    color.stroke_width(2),
                ))
                .map_err(e)?
                .label(series.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerLeft)
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)
}

/// Something drawn into a picture of `size()` pixels, on any backend.
trait Drawing {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Renders `drawing` into `path` as PNG or SVG (by extension), atomically:
/// the one place both pictures are encoded and written.
fn write_drawing(path: &Path, drawing: &impl Drawing) -> Result<(), PlotError> {
    // Registering twice is harmless; the font is valid by construction.
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    let size = drawing.size();
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let draw_err = |msg: String| PlotError::Draw(path.into(), msg);
    match extension.as_deref() {
        Some("svg") => {
            let mut svg = String::new();
            drawing
                .draw(SVGBackend::with_string(&mut svg, size).into_drawing_area())
                .map_err(draw_err)?;
            crate::io::write_atomically(path, svg.as_bytes())
                .map_err(|err| PlotError::Io(path.into(), err))
        }
        Some("png") => {
            let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
            drawing
                .draw(BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area())
                .map_err(draw_err)?;
            let png = encode_png(&rgb, size).map_err(draw_err)?;
            crate::io::write_atomically(path, &png).map_err(|err| PlotError::Io(path.into(), err))
        }
        _ => Err(PlotError::UnsupportedFormat(path.into())),
    }
}

/// PR-curve panels side by side.
struct Panels<'a, 'b>(&'a [PlotPanel<'b>]);

impl Drawing for Panels<'_, '_> {
    fn size(&self) -> (u32, u32) {
        (560 * self.0.len().max(1) as u32, 520)
    }
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        draw(root, self.0)
    }
}

/// Draws `panels` side by side into `path` (`.png` or `.svg`), atomically.
pub fn write_plot(path: &Path, panels: &[PlotPanel]) -> Result<(), PlotError> {
    write_drawing(path, &Panels(panels))
}

fn encode_png(rgb: &[u8], (w, h): (u32, u32)) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
    writer.write_image_data(rgb).map_err(|e| e.to_string())?;
    writer.finish().map_err(|e| e.to_string())?;
    Ok(out)
}

/// One scan seen from above, for `frog-eval show`.
pub struct ScanPicture {
    pub title: String,
    /// Field of view edges (radians) and the range drawn (metres).
    pub fov_edges: (f64, f64),
    pub extent: f64,
    /// Finite scan points.
    pub points: Vec<(f32, f32)>,
    /// Annotations: centre and radius.
    pub circles: Vec<(f32, f32, f32)>,
    /// Detections: score, x, y, and whether it matched a person at 0.5 m.
    pub detections: Vec<(f32, f32, f32, bool)>,
}

impl Drawing for ScanPicture {
    fn size(&self) -> (u32, u32) {
        (720, 720)
    }
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        draw_scan(root, self)
    }
}

/// Draws a scan picture as PNG (or SVG by extension), atomically.
pub fn write_scan_picture(path: &Path, picture: &ScanPicture) -> Result<(), PlotError> {
    write_drawing(path, picture)
}

#[cfg(test)]
thread_local! {
    static SCALE_SEEN: std::cell::Cell<f32> = const { std::cell::Cell::new(0.0) };
}

fn draw_scan<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    p: &ScanPicture,
) -> Result<(), String> {
    let e = |err: DrawingAreaErrorKind<DB::ErrorType>| err.to_string();
    root.fill(&WHITE).map_err(e)?;
    // The part of the plane the field of view covers (a square around it),
    // so a forward-facing scanner does not waste the picture's lower half.
    let r = p.extent;
    let (mut x0, mut x1, mut y0, mut y1) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for k in 0..=64 {
        let a = p.fov_edges.0 + (p.fov_edges.1 - p.fov_edges.0) * k as f64 / 64.0;
        x0 = x0.min(r * a.cos());
        x1 = x1.max(r * a.cos());
        y0 = y0.min(r * a.sin());
        y1 = y1.max(r * a.sin());
    }
    let side = (x1 - x0).max(y1 - y0) + 1.0;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let (xs, ys) = ((cx - side / 2.0) as f32, (cy - side / 2.0) as f32);
    let side = side as f32;
    // Equal metres per pixel on both axes, so circles are circles of the
    // right size: measure the plotting area, then widen the axis whose
    // pixels would cover less ground.
    let (pw, ph) = {
        let probe = ChartBuilder::on(&root)
            .caption(&p.title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(44)
            .build_cartesian_2d(0f32..1f32, 0f32..1f32)
            .map_err(e)?;
        let (w, h) = probe.plotting_area().dim_in_pixel();
        (w.max(1) as f32, h.max(1) as f32)
    };
    let (span_y, span_x) = if pw >= ph {
        (side * pw / ph, side)
    } else {
        (side, side * ph / pw)
    };
    let (ys, xs) = (ys - (span_y - side) / 2.0, xs - (span_x - side) / 2.0);
    let scale = pw / span_y;
    let mut chart = ChartBuilder::on(&root)
        .caption(&p.title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(44)
        // Robot convention: X forward (up in the picture), Y left (left).
        .build_cartesian_2d((ys + span_y)..ys, xs..(xs + span_x))
        .map_err(e)?;
    #[cfg(test)]
    {
        // Both axes map one metre to the same number of pixels, `scale`.
        let o = chart.backend_coord(&(ys + span_y / 2.0, xs + span_x / 2.0));
        let right = chart.backend_coord(&(ys + span_y / 2.0 - 1.0, xs + span_x / 2.0));
        let up = chart.backend_coord(&(ys + span_y / 2.0, xs + span_x / 2.0 + 1.0));
        let (sx, sy) = ((right.0 - o.0) as f32, (o.1 - up.1) as f32);
        assert!(
            (sx - scale).abs() <= 1.5 && (sy - scale).abs() <= 1.5,
            "{sx} {sy} {scale}"
        );
        SCALE_SEEN.with(|c| c.set(scale));
    }
    chart
        .configure_mesh()
        .x_desc("y (m, left)")
        .y_desc("x (m, forward)")
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(e)?;
    let grey = RGBColor(150, 150, 150);
    for a in [p.fov_edges.0, p.fov_edges.1] {
        let end = ((a.sin() * p.extent) as f32, (a.cos() * p.extent) as f32);
        chart
            .draw_series(LineSeries::new([(0.0, 0.0), end], grey.stroke_width(1)))
            .map_err(e)?;
    }
    // Only what lies near the picture is drawn: a range of 1e8 m would
    // overflow the backend's pixel arithmetic, and is off the page anyway.
    let reach = 4.0 * (side.max(span_x).max(span_y)) + 10.0;
    let near =
        |x: f32, y: f32| x.is_finite() && y.is_finite() && x.abs() <= reach && y.abs() <= reach;
    chart
        .draw_series(
            p.points
                .iter()
                .filter(|&&(x, y)| near(x, y))
                .map(|&(x, y)| Circle::new((y, x), 1, BLUE.filled())),
        )
        .map_err(e)?
        .label("scan points")
        .legend(|(x, y)| Circle::new((x, y), 3, BLUE.filled()));
    let green = RGBColor(0, 150, 60);
    chart
        .draw_series(
            p.circles
                .iter()
                .filter(|&&(x, y, r)| near(x, y) && r.is_finite() && r > 0.0 && r <= reach)
                .map(|&(x, y, radius)| {
                    // Radius in pixels from the chart's scale.
                    let px = scale * radius;
                    Circle::new((y, x), px.max(2.0) as i32, green.stroke_width(2))
                }),
        )
        .map_err(e)?
        .label("annotated people")
        .legend(move |(x, y)| Circle::new((x, y), 5, green.stroke_width(2)));
    let shade = |s: f32| RGBColor(200, (200.0 * (1.0 - s.clamp(0.0, 1.0))) as u8, 0);
    chart
        .draw_series(p.detections.iter().filter(|&&(_, x, y, _)| near(x, y)).map(
            |&(s, x, y, matched)| {
                let style = if matched {
                    shade(s).filled()
                } else {
                    shade(s).stroke_width(2)
                };
                TriangleMarker::new((y, x), 7, style)
            },
        ))
        .map_err(e)?
        .label("detections (filled: matched at 0.5 m; red: high score)")
        .legend(|(x, y)| TriangleMarker::new((x, y), 6, RED.filled()));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    root.present().map_err(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Circles are drawn at their true size: the picture's metres-per-pixel
    /// is the same on both axes (checked inside `draw_scan` in test builds)
    /// and a 1 m annotation's drawn ring spans 2 m of the axis in pixels.
    #[test]
    // Scanners' fields of view as their drivers state them, rounded (not
    // the constants): the picture must not need exact ones.
    #[allow(clippy::approx_constant)]
    fn scan_picture_circles_have_true_radii() {
        for (fov, extent) in [
            ((-1.5708, 1.5708), 10.0),
            ((-3.1416, 3.1416), 12.0),
            ((-1.9635, 1.9635), 15.0),
        ] {
            let picture = ScanPicture {
                title: "t".into(),
                points: vec![],
                circles: vec![(7.0, 0.0, 1.0)],
                detections: vec![],
                fov_edges: fov,
                extent,
            };
            let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
            let (w, h) = (800u32, 800u32);
            let mut rgb = vec![0u8; (w * h * 3) as usize];
            draw_scan(
                BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area(),
                &picture,
            )
            .unwrap();
            let scale = SCALE_SEEN.with(|c| c.get());
            // The ring's green pixels (7 m ahead: the upper half, away from
            // the legend): its horizontal extent is the diameter.
            let green = |x: u32, y: u32| {
                let i = ((y * w + x) * 3) as usize;
                rgb[i] < 40 && rgb[i + 1] > 120 && rgb[i + 2] < 100
            };
            let (mut lo, mut hi) = (u32::MAX, 0);
            for y in 0..h / 2 {
                for x in 0..w {
                    if green(x, y) {
                        lo = lo.min(x);
                        hi = hi.max(x);
                    }
                }
            }
            assert!(hi > lo, "no ring drawn");
            let diameter = (hi - lo) as f32;
            assert!(
                (diameter - 2.0 * scale).abs() <= 4.0,
                "fov {fov:?}: ring {diameter} px wide, 2 m is {} px",
                2.0 * scale
            );
        }
    }
}
