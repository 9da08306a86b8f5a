//! `bench-qp`'s figure, `feasibility.png` / `.svg`: one panel per sample
//! period h, the controller step time against the prediction horizon p on
//! log–log axes, the median (solid, circles) and the worst step (dashed,
//! triangles) of each solver, and the deadline h drawn across.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{register_bundled_font, PlotError, FONT};

/// One measured case of a line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeasibilityPoint {
    /// Prediction horizon [samples].
    pub p: usize,
    /// Median step [µs].
    pub median_us: f64,
    /// Worst step [µs].
    pub max_us: f64,
}

/// One solver (and control horizon) at one period.
#[derive(Clone, Debug, PartialEq)]
pub struct FeasibilityLine {
    /// Legend text (solver, m if several, a verdict if not correct).
    pub label: String,
    /// Sample period [s]: the panel.
    pub h: f64,
    /// Points, in any order (drawn by ascending p).
    pub points: Vec<FeasibilityPoint>,
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

fn err<E: std::fmt::Debug>(e: E) -> PlotError {
    PlotError(format!("feasibility: {e:?}"))
}

fn period_label(h: f64) -> String {
    let ms = h * 1e3;
    if ms >= 1.0 {
        format!("{ms} ms")
    } else {
        format!("{} µs", ms * 1e3)
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    lines: &[FeasibilityLine],
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let mut periods: Vec<f64> = Vec::new();
    for l in lines {
        if !periods.contains(&l.h) {
            periods.push(l.h);
        }
    }
    if periods.is_empty() {
        return root.present().map_err(err);
    }
    let panels = root.split_evenly((1, periods.len()));
    for (area, &h) in panels.iter().zip(&periods) {
        let mine: Vec<&FeasibilityLine> = lines.iter().filter(|l| l.h == h).collect();
        let deadline_us = h * 1e6;
        let ps = mine
            .iter()
            .flat_map(|l| l.points.iter().map(|pt| pt.p as f64));
        let (p_lo, p_hi) = ps.fold((f64::INFINITY, 0.0f64), |(a, b), p| (a.min(p), b.max(p)));
        let (p_lo, p_hi) = if p_lo.is_finite() {
            (p_lo / 1.3, p_hi * 1.3)
        } else {
            (1.0, 10.0)
        };
        let ys = mine
            .iter()
            .flat_map(|l| l.points.iter().flat_map(|pt| [pt.median_us, pt.max_us]))
            .filter(|y| y.is_finite() && *y > 0.0)
            .chain([deadline_us]);
        let (y_lo, y_hi) = ys.fold((f64::INFINITY, 0.0f64), |(a, b), y| (a.min(y), b.max(y)));
        let (y_lo, y_hi) = (y_lo / 2.0, y_hi * 3.0);
        // Ticks at the measured horizons and at the powers of ten.
        let mut p_ticks: Vec<f64> = mine
            .iter()
            .flat_map(|l| l.points.iter().map(|pt| pt.p as f64))
            .collect();
        p_ticks.sort_by(f64::total_cmp);
        p_ticks.dedup();
        let y_ticks: Vec<f64> = (-3..=9)
            .map(|e| 10f64.powi(e))
            .filter(|y| (y_lo..=y_hi).contains(y))
            .collect();
        let mut chart = ChartBuilder::on(area)
            .caption(format!("h = {}", period_label(h)), (FONT, 22))
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(70)
            .build_cartesian_2d(
                (p_lo..p_hi).log_scale().with_key_points(p_ticks),
                (y_lo..y_hi).log_scale().with_key_points(y_ticks),
            )
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_label_formatter(&|p| format!("{p:.0}"))
            .y_label_formatter(&|y| {
                if *y >= 1.0 {
                    format!("{y:.0}")
                } else {
                    format!("{y}")
                }
            })
            .x_desc("prediction horizon p [samples]")
            .y_desc("controller step [µs]")
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        let deadline = ShapeStyle::from(&BLACK).stroke_width(2);
        chart
            .draw_series(LineSeries::new(
                [(p_lo, deadline_us), (p_hi, deadline_us)],
                deadline,
            ))
            .map_err(err)?
            .label(format!("deadline h = {}", period_label(h)))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], deadline));
        for (i, line) in mine.iter().enumerate() {
            let c = COLOURS[i % COLOURS.len()];
            let solid = ShapeStyle::from(&c).stroke_width(2);
            let mut pts = line.points.clone();
            pts.sort_by_key(|pt| pt.p);
            let med: Vec<(f64, f64)> = pts
                .iter()
                .filter(|pt| pt.median_us.is_finite() && pt.median_us > 0.0)
                .map(|pt| (pt.p as f64, pt.median_us))
                .collect();
            let max: Vec<(f64, f64)> = pts
                .iter()
                .filter(|pt| pt.max_us.is_finite() && pt.max_us > 0.0)
                .map(|pt| (pt.p as f64, pt.max_us))
                .collect();
            chart
                .draw_series(LineSeries::new(med.clone(), solid))
                .map_err(err)?
                .label(format!("{} median", line.label))
                .legend(move |(x, y)| {
                    EmptyElement::at((x + 12, y))
                        + PathElement::new(vec![(-12, 0), (12, 0)], solid)
                        + Circle::new((0, 0), 4, c.filled())
                });
            chart
                .draw_series(med.iter().map(|&xy| Circle::new(xy, 4, c.filled())))
                .map_err(err)?;
            chart
                .draw_series(DashedLineSeries::new(max.clone(), 8, 5, solid))
                .map_err(err)?
                .label(format!("{} max", line.label))
                .legend(move |(x, y)| {
                    EmptyElement::at((x + 12, y))
                        + PathElement::new(vec![(-12, 0), (-4, 0)], solid)
                        + PathElement::new(vec![(4, 0), (12, 0)], solid)
                        + TriangleMarker::new((0, 0), 5, c.filled())
                });
            chart
                .draw_series(max.iter().map(|&xy| TriangleMarker::new(xy, 5, c.filled())))
                .map_err(err)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 14))
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)
}

/// Writes `feasibility.png` and `feasibility.svg` into `dir`.
pub fn write_feasibility_plots(dir: &Path, lines: &[FeasibilityLine]) -> Result<(), PlotError> {
    register_bundled_font()?;
    let mut n_panels = 0;
    let mut seen: Vec<f64> = Vec::new();
    for l in lines {
        if !seen.contains(&l.h) {
            seen.push(l.h);
            n_panels += 1;
        }
    }
    let size = (620 * n_panels.max(1) as u32, 540);
    let png = dir.join("feasibility.png");
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw(&root, lines)?;
    }
    let svg = dir.join("feasibility.svg");
    let root = SVGBackend::new(&svg, size).into_drawing_area();
    draw(&root, lines)
}
