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

/// Draws `panels` side by side into `path` (`.png` or `.svg`), atomically.
pub fn write_plot(path: &Path, panels: &[PlotPanel]) -> Result<(), PlotError> {
    // Registering twice is harmless; the font is valid by construction.
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    let size = (560 * panels.len().max(1) as u32, 520);
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let draw_err = |msg: String| PlotError::Draw(path.into(), msg);
    match extension.as_deref() {
        Some("svg") => {
            let mut svg = String::new();
            draw(
                SVGBackend::with_string(&mut svg, size).into_drawing_area(),
                panels,
            )
            .map_err(draw_err)?;
            crate::io::write_atomically(path, svg.as_bytes())
                .map_err(|err| PlotError::Io(path.into(), err))
        }
        Some("png") => {
            let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
            draw(
                BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area(),
                panels,
            )
            .map_err(draw_err)?;
            let png = encode_png(&rgb, size).map_err(draw_err)?;
            crate::io::write_atomically(path, &png).map_err(|err| PlotError::Io(path.into(), err))
        }
        _ => Err(PlotError::UnsupportedFormat(path.into())),
    }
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
