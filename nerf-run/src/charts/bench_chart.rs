//! The bench's charts (plotters): validation PSNR against training time on a log axis, one
//! curve per run, and final PSNR against parameter count, as SVG and PNG. plotters lays text
//! out with a registered font in both, so the charts need DejaVu Sans
//! (`apt-get install fonts-dejavu-core`); without it the bench writes no charts and says so.

use std::path::Path;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::coord::combinators::{BindKeyPoints, WithKeyPoints};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::charts::log_ticks::{log_ticks, tick_label};

/// One run's curve.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    /// `(training seconds, val PSNR)`
    pub points: Vec<(f64, f64)>,
    pub params: usize,
    pub final_psnr: f64,
}

pub(crate) const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

pub(crate) fn bounds(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if lo.is_finite() { (lo, hi.max(lo + 1e-9)) } else { (0.0, 1.0) }
}

pub(crate) type LogXChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<WithKeyPoints<LogCoord<f64>>, RangedCoordf64>>;

/// A white chart with a caption, log-scale x over `x` (widened by `pad`, ticked at 1-2-5 per
/// decade: [`log_ticks`]) and linear y over `y` (rounded out to whole dB), axes described,
/// labels without a trailing `.0`.
pub(crate) fn frame<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    caption: String,
    x: (f64, f64),
    pad: (f64, f64),
    y: (f64, f64),
    descs: (&str, &str),
) -> Result<LogXChart<'a, DB>, String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (lo, hi) = (x.0 * pad.0, x.1 * pad.1);
    let ticks = log_ticks(lo, hi);
    let mut chart = ChartBuilder::on(root)
        .caption(caption, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(
            (lo..hi).log_scale().with_key_points(ticks.clone()).with_light_points(ticks),
            (y.0 - 1.0).floor()..(y.1 + 1.0).ceil(),
        )
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(descs.0)
        .y_desc(descs.1)
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v))
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(chart)
}

/// Draws the legend at `at` and presents the drawing.
pub(crate) fn finish<'a, DB: DrawingBackend + 'a>(
    mut chart: LogXChart<'a, DB>,
    root: &DrawingArea<DB, Shift>,
    at: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

fn time_chart<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, series: &[Series], title: &str) -> Result<(), String> {
    let x = bounds(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let y = bounds(series.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    let caption = format!("{title}: val PSNR against training time");
    let mut chart = frame(root, caption, x, (0.8, 1.25), y, ("training time (s, log scale)", "val PSNR (dB)"))?;
    for (i, s) in series.iter().enumerate() {
        let c = COLORS[i % COLORS.len()];
        chart
            .draw_series(LineSeries::new(s.points.clone(), c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(s.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
        chart.draw_series(s.points.iter().map(|p| Circle::new(*p, 3, c.filled()))).map_err(|e| e.to_string())?;
    }
    finish(chart, root, SeriesLabelPosition::LowerRight)
}

fn params_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    series: &[Series],
    title: &str,
) -> Result<(), String> {
    let x = bounds(series.iter().map(|s| s.params.max(1) as f64));
    let y = bounds(series.iter().map(|s| s.final_psnr));
    let caption = format!("{title}: final val PSNR against parameters");
    let mut chart = frame(root, caption, x, (0.7, 1.4), y, ("parameters (log scale)", "final val PSNR (dB)"))?;
    for (i, s) in series.iter().enumerate() {
        let c = COLORS[i % COLORS.len()];
        let p = (s.params.max(1) as f64, s.final_psnr);
        chart
            .draw_series(std::iter::once(Circle::new(p, 5, c.filled())))
            .map_err(|e| e.to_string())?
            .label(s.label.clone())
            .legend(move |(x, y)| Circle::new((x + 9, y), 4, c.filled()));
    }
    finish(chart, root, SeriesLabelPosition::LowerRight)
}

/// Registers DejaVu Sans as plotters' "sans-serif" (once); false when it is not installed.
pub(crate) fn register_font() -> bool {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *DONE.get_or_init(|| {
        let candidates = ["/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf", "/usr/share/fonts/dejavu/DejaVuSans.ttf"];
        for path in candidates {
            if let Ok(bytes) = std::fs::read(path) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

/// A chart drawn onto an SVG or a bitmap drawing area (of any lifetime).
pub(crate) type DrawSvg<'a> = dyn for<'b> Fn(&DrawingArea<SVGBackend<'b>, Shift>) -> Result<(), String> + 'a;
pub(crate) type DrawPng<'a> = dyn for<'b> Fn(&DrawingArea<BitMapBackend<'b>, Shift>) -> Result<(), String> + 'a;

/// Draws one chart of `size` pixels as `out/<stem>.svg` and `out/<stem>.png`.
pub(crate) fn save_chart(out: &Path, stem: &str, size: (u32, u32), svg: &DrawSvg<'_>, png: &DrawPng<'_>) -> Result<()> {
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        svg(&root).map_err(|e| anyhow!("chart {stem}.svg: {e}"))?;
    }
    nerf_data::atomic_write(&out.join(format!("{stem}.svg")), text.as_bytes())?;
    let (w, h) = size;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        png(&root).map_err(|e| anyhow!("chart {stem}.png: {e}"))?;
    }
    let pixels = buf.iter().map(|&v| f32::from(v) / 255.0).collect();
    nerf_data::ImageData::new(w as usize, h as usize, pixels).save_png(&out.join(format!("{stem}.png")))?;
    Ok(())
}

/// Writes both charts as SVG and PNG; returns false (writing nothing) when no font is found.
pub fn draw_charts(series: &[Series], out: &Path, title: &str) -> Result<bool> {
    if !register_font() {
        return Ok(false);
    }
    save_chart(out, "psnr_vs_time", (900, 560), &|r| time_chart(r, series, title), &|r| time_chart(r, series, title))?;
    save_chart(out, "psnr_vs_params", (900, 560), &|r| params_chart(r, series, title), &|r| {
        params_chart(r, series, title)
    })?;
    Ok(true)
}
