//! `bench-qp`'s figure, `feasibility.png` / `.svg`: one panel per sample
//! period h, the controller step time against the prediction horizon p on
//! log–log axes with decade ticks, the intrinsic median (solid, circles)
//! and the loop-like worst step (dashed, triangles) of each solver, and the
//! deadline h drawn across and named on the line.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::{
    self, build, colour, draw_axes, draw_series, err, mark_series, Axis, Frame, Legend, Marker,
    Occupancy, Scale, SeriesStyle,
};
use super::{register_bundled_font, PlotError, FONT};

/// One measured case of a line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeasibilityPoint {
    /// Prediction horizon [samples].
    pub p: usize,
    /// Median step (intrinsic: each sample's minimum over passes) [µs].
    pub median_us: f64,
    /// Worst step under loop-like conditions (`loop_max_us`) [µs].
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

fn period_label(h: f64) -> String {
    let ms = h * 1e3;
    if ms >= 1.0 {
        format!("{} ms", style::format_sig(ms, 3))
    } else {
        format!("{} µs", style::format_sig(ms * 1e3, 3))
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    lines: &[FeasibilityLine],
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err("feasibility"))?;
    let mut periods: Vec<f64> = Vec::new();
    for l in lines {
        if !periods.contains(&l.h) {
            periods.push(l.h);
        }
    }
    if periods.is_empty() {
        return root.present().map_err(err("feasibility"));
    }
    // One legend for the figure, in a column on the right: the solvers'
    // lines keep one colour in every panel.
    let mut labels: Vec<&str> = Vec::new();
    for l in lines {
        if !labels.contains(&l.label.as_str()) {
            labels.push(&l.label);
        }
    }
    let styles = |i: usize| {
        let c = colour(i);
        (
            SeriesStyle {
                marker: Some(Marker::Circle),
                ..SeriesStyle::line(c, 2)
            },
            SeriesStyle {
                marker: Some(Marker::Triangle),
                dashed: true,
                ..SeriesStyle::line(c, 2)
            },
        )
    };
    let deadline = SeriesStyle::line(BLACK, 2);
    let mut legend = Legend::default();
    legend.push("deadline h", deadline);
    for (i, label) in labels.iter().enumerate() {
        let (med, max) = styles(i);
        legend.push(format!("{label} median"), med);
        legend.push(format!("{label} loop max"), max);
    }
    let (w, _) = root.dim_in_pixel();
    let column = legend.size(root).0 as u32 + 16;
    let (plots, legend_area) = root.split_horizontally(w.saturating_sub(column));
    let panels = plots.split_evenly((1, periods.len()));
    for (k, (area, &h)) in panels.iter().zip(&periods).enumerate() {
        let mine: Vec<&FeasibilityLine> = lines.iter().filter(|l| l.h == h).collect();
        let deadline_us = h * 1e6;
        let ps: Vec<f64> = mine
            .iter()
            .flat_map(|l| l.points.iter().map(|pt| pt.p as f64))
            .collect();
        let ys: Vec<f64> = mine
            .iter()
            .flat_map(|l| l.points.iter().flat_map(|pt| [pt.median_us, pt.max_us]))
            .filter(|y| y.is_finite() && *y > 0.0)
            .chain([deadline_us])
            .collect();
        let x = Axis::new(&Scale::Log, &ps, "prediction horizon p [samples]", true);
        let y = Axis::new(&Scale::Log, &ys, "controller step [µs]", true);
        let body = style::titled(area, &format!("h = {}", period_label(h)))?;
        let mut chart = build(&body, &x, &y, Frame::default())?;
        draw_axes(&body, &mut chart, &x, &y)?;
        let mut occ = Occupancy::of(&chart);
        let to = |p: f64, v: f64| Some((x.to_plot(p)?, y.to_plot(v)?));
        // The deadline across the whole panel, labelled on the line.
        let dl = [
            Some((x.range.start, y.to_plot(deadline_us).unwrap_or(0.0))),
            Some((x.range.end, y.to_plot(deadline_us).unwrap_or(0.0))),
        ];
        draw_series(&body, &mut chart, &dl, &deadline)?;
        for line in &mine {
            let i = labels.iter().position(|l| *l == line.label).unwrap_or(0);
            let mut pts = line.points.clone();
            pts.sort_by_key(|pt| pt.p);
            let med: Vec<Option<(f64, f64)>> =
                pts.iter().map(|pt| to(pt.p as f64, pt.median_us)).collect();
            let max: Vec<Option<(f64, f64)>> =
                pts.iter().map(|pt| to(pt.p as f64, pt.max_us)).collect();
            let (med_style, max_style) = styles(i);
            draw_series(&body, &mut chart, &med, &med_style)?;
            draw_series(&body, &mut chart, &max, &max_style)?;
            mark_series(&chart, &med, &med_style, &mut occ);
            mark_series(&chart, &max, &max_style, &mut occ);
        }
        mark_series(&chart, &dl, &deadline, &mut occ);
        // The deadline's name on the line, where it covers no data.
        let (xr, _) = chart.plotting_area().get_pixel_range();
        let (_, py) = chart.backend_coord(&(x.range.start, y.to_plot(deadline_us).unwrap_or(0.0)));
        let label = format!("deadline h = {}", period_label(h));
        let w = style::text_width(&body, &label, style::NOTE) as i32 + 8;
        let text_h = style::NOTE as i32 + 6;
        let spot = [xr.end - w - 6, xr.start + 6, (xr.start + xr.end - w) / 2]
            .into_iter()
            .flat_map(|lx| [(lx, py - text_h - 6), (lx, py + 6)])
            .find(|&(lx, ly)| occ.count((lx, ly, w, text_h)) == 0);
        if let Some((lx, ly)) = spot {
            let base = body.get_base_pixel();
            body.draw(&Text::new(
                label,
                (lx + 4 - base.0, ly + 2 - base.1),
                TextStyle::from((FONT, style::NOTE).into_font()).color(&BLACK),
            ))
            .map_err(err("feasibility"))?;
            occ.mark_rect((lx, ly, w, text_h));
        }
        if k == 0 {
            let (_, yr) = chart.plotting_area().get_pixel_range();
            let (lx, _) = legend_area.get_base_pixel();
            legend.draw(&legend_area, (lx + 4, yr.start))?;
        }
    }
    root.present().map_err(err("feasibility"))
}

/// Writes `feasibility.png` and `feasibility.svg` into `dir`.
pub fn write_feasibility_plots(dir: &Path, lines: &[FeasibilityLine]) -> Result<(), PlotError> {
    register_bundled_font()?;
    let mut seen: Vec<f64> = Vec::new();
    for l in lines {
        if !seen.contains(&l.h) {
            seen.push(l.h);
        }
    }
    let size = (620 * seen.len().max(1) as u32 + 200, 560);
    crate::write_png_and_svg!(&dir.join("feasibility.png"), size, |root| draw(root, lines))
}
