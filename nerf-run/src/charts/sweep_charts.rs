//! The sweep's pictures, as SVG and PNG (they need DejaVu Sans, as the bench's do):
//! - `psnr_vs_time`: per config, val PSNR against training time: the median over seeds (of
//!   each validation in turn) with a band from the lowest to the highest seed;
//! - `failure_rate`: a heatmap of the fraction of finished seeds that failed (collapsed,
//!   diverged, degraded, stalled or slow), rows by run, columns by grid values (with two or
//!   more grid keys the first joins the rows), each cell with its counts;
//! - `final_psnr`: a strip plot of final val PSNR per config, one dot per seed coloured by
//!   outcome, with the constant image's score marked.

use std::path::Path;

use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::charts::bench_chart::{COLORS, bounds, finish, frame, register_font, save_chart};
use crate::sweep::outcome::Outcome;
use crate::sweep::results::{CellResults, median};
use crate::sweep::suite::{literal, short_key};

/// An outcome's colour in every sweep picture.
pub fn outcome_color(o: Outcome) -> RGBColor {
    match o {
        Outcome::Ok => RGBColor(31, 119, 180),
        Outcome::Collapsed => RGBColor(214, 39, 40),
        Outcome::Diverged => RGBColor(148, 103, 189),
        Outcome::Degraded => RGBColor(140, 86, 75),
        Outcome::Stalled => RGBColor(255, 127, 14),
        Outcome::Slow => RGBColor(44, 160, 44),
        Outcome::Error => RGBColor(127, 127, 127),
    }
}

/// The bench's eight colours, then plotters' 99-colour palette.
fn series_color(i: usize) -> RGBColor {
    match COLORS.get(i) {
        Some(c) => *c,
        None => {
            let all = <Palette99 as Palette>::COLORS;
            let (r, g, b) = all[(i - COLORS.len()) % all.len()];
            RGBColor(r, g, b)
        }
    }
}

/// Per validation index: `(median time, median PSNR, min PSNR, max PSNR)` over the seeds that
/// reached it.
pub fn band(cell: &CellResults) -> Vec<(f64, f64, f64, f64)> {
    let longest = cell.runs.iter().map(|r| r.curve.len()).max().unwrap_or(0);
    (0..longest)
        .map(|i| {
            let pts: Vec<(f64, f64)> = cell.runs.iter().filter_map(|r| r.curve.get(i).copied()).collect();
            let mut p: Vec<f64> = pts.iter().map(|p| p.1).collect();
            let (lo, hi) = p.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
            let mut t: Vec<f64> = pts.iter().map(|p| p.0.max(1e-3)).collect();
            // Each index has at least one seed (the longest curve reaches it).
            (median(&mut t).unwrap_or(f64::NAN), median(&mut p).unwrap_or(f64::NAN), lo, hi)
        })
        .collect()
}

fn time_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    cells: &[CellResults],
    title: &str,
) -> Result<(), String> {
    let bands: Vec<_> = cells.iter().map(band).collect();
    let x = bounds(bands.iter().flatten().map(|b| b.0));
    let y = bounds(bands.iter().flatten().flat_map(|b| [b.2, b.3]));
    let caption = format!("{title}: val PSNR against training time (median, min–max over seeds)");
    let mut chart = frame(root, caption, x, (0.8, 1.25), y, ("training time (s, log scale)", "val PSNR (dB)"))?;
    for (i, (cell, b)) in cells.iter().zip(&bands).enumerate() {
        let c = series_color(i);
        let mut outline: Vec<(f64, f64)> = b.iter().map(|p| (p.0, p.3)).collect();
        outline.extend(b.iter().rev().map(|p| (p.0, p.2)));
        chart.draw_series(std::iter::once(Polygon::new(outline, c.mix(0.15).filled()))).map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(b.iter().map(|p| (p.0, p.1)), c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(format!("{} ({} seeds)", cell.name, cell.runs.len()))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    finish(chart, root, SeriesLabelPosition::UpperLeft)
}

/// The heatmap's rows (run label, and the first grid value when there are several grid keys)
/// and columns (the other grid values).
fn heat_layout(cells: &[CellResults]) -> (Vec<String>, Vec<String>, Vec<(usize, usize)>) {
    let (mut rows, mut cols, mut at) = (Vec::<String>::new(), Vec::<String>::new(), Vec::new());
    for c in cells {
        // One grid key: its values are the columns; more: the first joins the run's row.
        let on_row = usize::from(c.grid.len() > 1);
        let mut row = c.label.clone();
        for (k, v) in c.grid.iter().take(on_row) {
            row.push_str(&format!(" {}={}", short_key(k), literal(v)));
        }
        let rest: Vec<String> =
            c.grid.iter().skip(on_row).map(|(k, v)| format!("{}={}", short_key(k), literal(v))).collect();
        let col = if rest.is_empty() { "all seeds".to_owned() } else { rest.join(" ") };
        let r = rows.iter().position(|x| *x == row).unwrap_or_else(|| {
            rows.push(row);
            rows.len() - 1
        });
        let k = cols.iter().position(|x| *x == col).unwrap_or_else(|| {
            cols.push(col);
            cols.len() - 1
        });
        at.push((r, k));
    }
    (rows, cols, at)
}

const LEFT: i32 = 300;
const TOP: i32 = 90;
const CELL_W: i32 = 120;
const CELL_H: i32 = 46;

/// A heatmap cell's width: [`CELL_W`], or wider where a column's label (13 px type, about 7 px
/// a character) would run into its neighbour's.
fn cell_width(cols: &[String]) -> i32 {
    let longest = cols.iter().map(|c| c.chars().count()).max().unwrap_or(0) as i32;
    CELL_W.max(7 * longest + 16)
}

fn heat_size(cells: &[CellResults]) -> (u32, u32) {
    let (rows, cols, _) = heat_layout(cells);
    (
        (LEFT + cell_width(&cols) * cols.len() as i32 + 30).max(700) as u32,
        (TOP + CELL_H * rows.len() as i32 + 60) as u32,
    )
}

fn heatmap<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    cells: &[CellResults],
    title: &str,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (rows, cols, at) = heat_layout(cells);
    let cell_w = cell_width(&cols);
    let font = |size: i32| TextStyle::from(("sans-serif", size).into_font());
    let centre = Pos::new(HPos::Center, VPos::Center);
    root.draw(&Text::new(format!("{title}: failure rate over seeds"), (20, 14), font(20))).map_err(e)?;
    root.draw(&Text::new(
        "C collapsed, D diverged, G degraded, S stalled, L slow, E error (not counted); k/n: failed of finished seeds",
        (20, 42),
        font(13),
    ))
    .map_err(e)?;
    for (k, col) in cols.iter().enumerate() {
        let x = LEFT + cell_w * k as i32 + cell_w / 2;
        root.draw(&Text::new(col.clone(), (x, TOP - 14), font(13).pos(centre))).map_err(e)?;
    }
    for (r, row) in rows.iter().enumerate() {
        let y = TOP + CELL_H * r as i32 + CELL_H / 2;
        root.draw(&Text::new(row.clone(), (LEFT - 10, y), font(14).pos(Pos::new(HPos::Right, VPos::Center))))
            .map_err(e)?;
    }
    for (c, &(r, k)) in cells.iter().zip(&at) {
        let (x0, y0) = (LEFT + cell_w * k as i32, TOP + CELL_H * r as i32);
        let fill = match c.failure_rate() {
            Some(rate) => {
                let g = (255.0 * (1.0 - 0.85 * rate)) as u8;
                RGBColor(255, g, g)
            }
            None => RGBColor(220, 220, 220),
        };
        let corners = [(x0, y0), (x0 + cell_w - 2, y0 + CELL_H - 2)];
        root.draw(&Rectangle::new(corners, fill.filled())).map_err(e)?;
        root.draw(&Rectangle::new(corners, BLACK.mix(0.3))).map_err(e)?;
        let failed: usize = Outcome::ALL.iter().filter(|o| o.is_failure()).map(|&o| c.count(o)).sum();
        let letters = [
            (Outcome::Collapsed, "C"),
            (Outcome::Diverged, "D"),
            (Outcome::Degraded, "G"),
            (Outcome::Stalled, "S"),
            (Outcome::Slow, "L"),
            (Outcome::Error, "E"),
        ];
        let kinds: Vec<String> =
            letters.iter().filter(|(o, _)| c.count(*o) > 0).map(|(o, l)| format!("{l}{}", c.count(*o))).collect();
        let (cx, cy) = (x0 + cell_w / 2, y0 + CELL_H / 2);
        root.draw(&Text::new(format!("{failed}/{}", c.finished()), (cx, cy - 8), font(15).pos(centre))).map_err(e)?;
        root.draw(&Text::new(kinds.join(" "), (cx, cy + 10), font(12).pos(centre))).map_err(e)?;
    }
    root.present().map_err(|e| e.to_string())
}

fn strip_size(cells: &[CellResults]) -> (u32, u32) {
    (900, (140 + 34 * cells.len()) as u32)
}

fn strip_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    cells: &[CellResults],
    title: &str,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let n = cells.len() as i32;
    let x =
        bounds(cells.iter().flat_map(|c| {
            c.finals().into_iter().chain(c.runs.iter().filter_map(|r| r.record.as_ref()?.baseline_psnr))
        }));
    let names: Vec<String> = cells.iter().map(|c| c.name.clone()).collect();
    let mut chart = ChartBuilder::on(root)
        .caption(format!("{title}: final val PSNR per seed"), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(290)
        .build_cartesian_2d((x.0 - 1.0).floor()..(x.1 + 1.0).ceil(), -1..n)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .y_labels((n + 2) as usize)
        .y_label_formatter(&|y| {
            let i = n - 1 - *y;
            if (0..n).contains(&i) { names[i as usize].clone() } else { String::new() }
        })
        .x_desc("final val PSNR (dB)")
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, c) in cells.iter().enumerate() {
        let y = n - 1 - i as i32;
        for r in &c.runs {
            let Some(rec) = &r.record else { continue };
            if let Some(p) = rec.final_psnr.filter(|p| p.is_finite()) {
                let col = outcome_color(rec.outcome);
                chart.draw_series(std::iter::once(Circle::new((p, y), 5, col.filled()))).map_err(|e| e.to_string())?;
            }
        }
        if let Some(b) = c.runs.iter().find_map(|r| r.record.as_ref()?.baseline_psnr) {
            chart
                .draw_series(std::iter::once(Cross::new((b, y), 6, BLACK.stroke_width(2))))
                .map_err(|e| e.to_string())?;
        }
    }
    for o in Outcome::ALL {
        if cells.iter().any(|c| c.count(o) > 0) {
            let col = outcome_color(o);
            chart
                .draw_series(std::iter::empty::<Circle<(f64, i32), i32>>())
                .map_err(|e| e.to_string())?
                .label(o.name())
                .legend(move |(x, y)| Circle::new((x + 9, y), 5, col.filled()));
        }
    }
    chart
        .draw_series(std::iter::empty::<Cross<(f64, i32), i32>>())
        .map_err(|e| e.to_string())?
        .label("constant image")
        .legend(|(x, y)| Cross::new((x + 9, y), 5, BLACK.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// Writes the three pictures into `out`; returns false (writing nothing) without a font.
pub fn draw_sweep_charts(cells: &[CellResults], out: &Path, title: &str) -> Result<bool> {
    if !register_font() {
        return Ok(false);
    }
    save_chart(out, "psnr_vs_time", (1000, 600), &|r| time_chart(r, cells, title), &|r| time_chart(r, cells, title))?;
    save_chart(out, "failure_rate", heat_size(cells), &|r| heatmap(r, cells, title), &|r| heatmap(r, cells, title))?;
    save_chart(out, "final_psnr", strip_size(cells), &|r| strip_chart(r, cells, title), &|r| {
        strip_chart(r, cells, title)
    })?;
    Ok(true)
}
