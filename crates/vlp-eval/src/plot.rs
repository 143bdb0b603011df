//! The seed's figures as PNG charts: the error CDF (its Fig. 8 c-d), the
//! error histogram (Fig. 8 e-f) and the true against the located positions
//! (Fig. 8 a-b), one series or panel per set of results.

use std::path::Path;
use std::sync::Once;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::Score;

/// A chart could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {message}")]
pub struct PlotError {
    /// The file.
    pub file: String,
    /// What went wrong.
    pub message: String,
}

const WIDTH: u32 = 1000;
const HEIGHT: u32 = 700;
const FONT: &str = "sans-serif";

/// The series colours (distinguishable, also in grey print: dark to light).
const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn colour(k: usize) -> RGBColor {
    COLOURS[k % COLOURS.len()]
}

/// The bundled font (DejaVu Sans; see `fonts/DejaVuSans-LICENSE.txt`): no
/// system font library is needed.
fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../fonts/DejaVuSans.ttf");
        // A bundled, known-good font: registration cannot fail.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, bytes);
    });
}

/// Draws into an RGB buffer and writes it as a PNG.
fn render(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<(), String>,
) -> Result<(), PlotError> {
    register_font();
    let err = |message: String| PlotError {
        file: path.display().to_string(),
        message,
    };
    let mut buf = vec![255u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        draw(&root).map_err(err)?;
        root.present().map_err(|e| err(e.to_string()))?;
    }
    let img = image::RgbImage::from_raw(size.0, size.1, buf).ok_or_else(|| err("buffer size".into()))?;
    img.save(path).map_err(|e| err(e.to_string()))
}

fn s<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The axes with their descriptions, in the bundled font.
fn draw_mesh(chart: &mut Chart<'_, '_>, x_desc: &str, y_desc: &str, label: u32) -> Result<(), String> {
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT, label))
        .axis_desc_style((FONT, label + 2))
        .draw()
        .map_err(s)
}

/// The legend box.
fn draw_legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, position: SeriesLabelPosition, size: u32) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(position)
        .label_font((FONT, size))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()
        .map_err(s)
}

fn errors_mm(sc: &Score) -> Vec<f64> {
    let mut v: Vec<f64> = sc.per_frame.iter().map(|f| f.error_m * 1e3).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// A round upper bound for an axis.
fn nice_ceiling(x: f64) -> f64 {
    if !(x > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(x.log10().floor());
    [1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|v| *v >= x)
        .unwrap_or(10.0 * p)
}

fn legend_label(sc: &Score) -> String {
    match &sc.error_mm {
        Some(e) => format!(
            "{}: mean {:.2} mm, p90 {:.2} mm, max {:.2} mm",
            sc.label, e.mean, e.p90, e.max
        ),
        None => format!("{}: nothing located", sc.label),
    }
}

/// A chart of the horizontal error (mm) against `y_desc`, axes drawn.
fn error_chart<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    title: &str,
    x_max: f64,
    y_max: f64,
    y_desc: &str,
) -> Result<Chart<'a, 'b>, String> {
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, 26))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)
        .map_err(s)?;
    draw_mesh(&mut chart, "horizontal positioning error (mm)", y_desc, 16)?;
    Ok(chart)
}

/// The cumulative distribution of the horizontal error, one curve per score.
pub fn plot_cdf(path: &Path, title: &str, scores: &[Score]) -> Result<(), PlotError> {
    let x_max = nice_ceiling(scores.iter().flat_map(errors_mm).fold(0.0, f64::max) * 1.05);
    render(path, (WIDTH, HEIGHT), |root| {
        let mut chart = error_chart(root, title, x_max, 1.0, "cumulative fraction of located frames")?;
        for (k, sc) in scores.iter().enumerate() {
            let e = errors_mm(sc);
            let n = e.len().max(1) as f64;
            // The empirical CDF as a staircase.
            let mut pts = vec![(0.0, 0.0)];
            for (i, v) in e.iter().enumerate() {
                pts.push((*v, i as f64 / n));
                pts.push((*v, (i + 1) as f64 / n));
            }
            if let Some(last) = e.last() {
                pts.push((last.max(x_max), 1.0));
            }
            let c = colour(k);
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                .map_err(s)?
                .label(legend_label(sc))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
        }
        // The 90 % line the seed reads its p90 from.
        chart
            .draw_series(LineSeries::new(
                vec![(0.0, 0.9), (x_max, 0.9)],
                BLACK.mix(0.4).stroke_width(1),
            ))
            .map_err(s)?
            .label("90 %")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLACK.mix(0.4)));
        draw_legend(&mut chart, SeriesLabelPosition::LowerRight, 16)
    })
}

/// Histogram of the horizontal error: the fraction of located frames per
/// bin, one outlined series per score.
pub fn plot_histogram(path: &Path, title: &str, scores: &[Score]) -> Result<(), PlotError> {
    let x_max = nice_ceiling(scores.iter().flat_map(errors_mm).fold(0.0, f64::max) * 1.02);
    let bins = 40usize;
    let width = x_max / bins as f64;
    let histograms: Vec<Vec<f64>> = scores
        .iter()
        .map(|sc| {
            let e = errors_mm(sc);
            let mut h = vec![0.0; bins];
            for v in &e {
                let b = ((v / width) as usize).min(bins - 1);
                h[b] += 1.0 / e.len().max(1) as f64;
            }
            h
        })
        .collect();
    let y_max = nice_ceiling(histograms.iter().flatten().fold(0.0f64, |a, b| a.max(*b)) * 1.1);
    render(path, (WIDTH, HEIGHT), |root| {
        let mut chart = error_chart(root, title, x_max, y_max, "fraction of located frames per bin")?;
        for (k, (sc, h)) in scores.iter().zip(&histograms).enumerate() {
            let c = colour(k);
            chart
                .draw_series(h.iter().enumerate().filter(|(_, v)| **v > 0.0).map(|(b, v)| {
                    let x0 = b as f64 * width;
                    Rectangle::new([(x0, 0.0), (x0 + width, *v)], c.mix(0.25).filled())
                }))
                .map_err(s)?;
            chart
                .draw_series(h.iter().enumerate().filter(|(_, v)| **v > 0.0).map(|(b, v)| {
                    let x0 = b as f64 * width;
                    Rectangle::new([(x0, 0.0), (x0 + width, *v)], c.stroke_width(2))
                }))
                .map_err(s)?
                .label(legend_label(sc))
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 24, y + 6)], c.mix(0.5).filled()));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 16)
    })
}

/// True positions (black circles) and located positions (crosses), one
/// panel per score, on the floor plan in metres.
pub fn plot_positions(path: &Path, title: &str, scores: &[Score]) -> Result<(), PlotError> {
    let all = scores.iter().flat_map(|sc| sc.per_frame.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for f in all {
        for p in [f.true_xy, f.located_xy] {
            x0 = x0.min(p[0]);
            x1 = x1.max(p[0]);
            y0 = y0.min(p[1]);
            y1 = y1.max(p[1]);
        }
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    // Square axes with a margin, so that the floor plan is not distorted.
    let span = (x1 - x0).max(y1 - y0).max(0.05) * 1.1;
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    // Room above the points for the legend.
    let (xr, yr) = (
        (cx - span / 2.0)..(cx + span / 2.0),
        (cy - span / 2.0)..(cy + span / 2.0 + 0.12 * span),
    );
    let panels = scores.len().max(1);
    let cols = panels.min(2);
    let rows = panels.div_ceil(cols);
    let size = (700 * cols as u32, 790 * rows as u32 + 50);
    render(path, size, |root| {
        let root = root.titled(title, (FONT, 26)).map_err(s)?;
        let areas = root.split_evenly((rows, cols));
        for (k, (sc, area)) in scores.iter().zip(areas).enumerate() {
            let mut chart = ChartBuilder::on(&area)
                .caption(legend_label(sc), (FONT, 16))
                .margin(15)
                .x_label_area_size(50)
                .y_label_area_size(60)
                .build_cartesian_2d(xr.clone(), yr.clone())
                .map_err(s)?;
            draw_mesh(&mut chart, "x (m)", "y (m)", 14)?;
            chart
                .draw_series(
                    sc.per_frame
                        .iter()
                        .map(|f| Circle::new((f.true_xy[0], f.true_xy[1]), 7, BLACK.stroke_width(2))),
                )
                .map_err(s)?
                .label("true position")
                .legend(|(x, y)| Circle::new((x + 12, y), 6, BLACK.stroke_width(2)));
            let c = colour(k);
            chart
                .draw_series(
                    sc.per_frame
                        .iter()
                        .map(|f| Cross::new((f.located_xy[0], f.located_xy[1]), 5, c.stroke_width(2))),
                )
                .map_err(s)?
                .label("located")
                .legend(move |(x, y)| Cross::new((x + 12, y), 5, c.stroke_width(2)));
            draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 14)?;
        }
        Ok(())
    })
}

/// The confusion matrix of one set of results: a row per true lamp (clear
/// whole lamps), a column per verdict (each lamp ID, then "unknown" and
/// "not found"), each cell shaded by its share of the row and labelled with
/// its count. Off-diagonal lamp cells are wrong IDs (red); the diagonal is
/// green.
pub fn plot_confusion(path: &Path, title: &str, score: &Score) -> Result<(), PlotError> {
    let mut ids: Vec<u16> = score.confusion.iter().map(|c| c.0).collect();
    for c in &score.confusion {
        if let Ok(id) = c.1.parse::<u16>() {
            ids.push(id);
        }
    }
    ids.sort_unstable();
    ids.dedup();
    let mut cols: Vec<String> = ids.iter().map(u16::to_string).collect();
    cols.push("unknown".into());
    cols.push("not found".into());
    let n_rows = ids.len().max(1);
    let cell = (640 / (cols.len().max(1) as u32)).clamp(8, 48);
    let (left, top) = (90u32, 70u32);
    let size = (left + cell * cols.len() as u32 + 30, top + cell * n_rows as u32 + 90);
    render(path, size, |root| {
        let text = |_: &str, px: u32| TextStyle::from((FONT, f64::from(px)).into_font()).color(&BLACK);
        root.draw(&Text::new(title.to_owned(), (10, 10), text("", 18)))
            .map_err(s)?;
        root.draw(&Text::new(
            "verdict (column) for each true lamp (row)".to_owned(),
            (10, 34),
            text("", 13),
        ))
        .map_err(s)?;
        let font_px = (cell * 2 / 5).clamp(7, 13);
        for (r, id) in ids.iter().enumerate() {
            let total: usize = score.confusion.iter().filter(|c| c.0 == *id).map(|c| c.2).sum();
            let y = (top + cell * r as u32) as i32;
            root.draw(&Text::new(
                format!("lamp {id}"),
                (10, y + (cell / 3) as i32),
                text("", font_px),
            ))
            .map_err(s)?;
            for (k, col) in cols.iter().enumerate() {
                let n = score
                    .confusion
                    .iter()
                    .find(|c| c.0 == *id && c.1 == *col)
                    .map_or(0, |c| c.2);
                let share = if total == 0 { 0.0 } else { n as f64 / total as f64 };
                let x = (left + cell * k as u32) as i32;
                let base = if *col == id.to_string() {
                    (44.0, 160.0, 44.0)
                } else if k < ids.len() {
                    (214.0, 39.0, 40.0)
                } else {
                    (120.0, 120.0, 120.0)
                };
                let mix = |c: f64| (255.0 - (255.0 - c) * share.sqrt()) as u8;
                let fill = RGBColor(mix(base.0), mix(base.1), mix(base.2));
                root.draw(&Rectangle::new(
                    [(x, y), (x + cell as i32, y + cell as i32)],
                    fill.filled(),
                ))
                .map_err(s)?;
                root.draw(&Rectangle::new(
                    [(x, y), (x + cell as i32, y + cell as i32)],
                    RGBColor(220, 220, 220).stroke_width(1),
                ))
                .map_err(s)?;
                if n > 0 {
                    root.draw(&Text::new(
                        n.to_string(),
                        (x + 2, y + (cell / 3) as i32),
                        text("", font_px),
                    ))
                    .map_err(s)?;
                }
            }
        }
        let y = (top + cell * n_rows as u32 + 6) as i32;
        for (k, col) in cols.iter().enumerate() {
            let x = (left + cell * k as u32) as i32;
            let label = if k < ids.len() {
                col.clone()
            } else {
                col.chars().take(4).collect()
            };
            root.draw(&Text::new(label, (x + 2, y), text("", font_px))).map_err(s)?;
        }
        Ok(())
    })
}
