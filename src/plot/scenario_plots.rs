//! The figure of `simulate --scenarios`: each scenario's worst-joint
//! tracking error |e|(t) on a log axis, the nominal scenario drawn thick
//! and black, the legend beside the plot so it never covers a curve.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::PALETTE;
use super::style::{
    build, colour, draw_axes, draw_series, err, titled, Axis, Frame, Legend, Scale, SeriesStyle,
};
use super::{register_bundled_font, PlotError};
use crate::sim::RunRecord;

/// Smallest |e| the log axis shows [mrad]: below it the error is plotted at
/// the floor.
const FLOOR_MRAD: f64 = 1e-4;

/// The worst joint's |e| per sample [mrad], at least [`FLOOR_MRAD`].
fn worst_error_mrad(record: &RunRecord) -> Vec<(f64, f64)> {
    record
        .samples
        .iter()
        .map(|s| {
            let w = s.e.iter().fold(0.0_f64, |a, &b| a.max(b.abs()));
            (s.t, (w * 1e3).max(FLOOR_MRAD))
        })
        .collect()
}

fn style_of(i: usize, nominal: usize) -> SeriesStyle {
    if i == nominal {
        SeriesStyle::line(BLACK, 3)
    } else {
        SeriesStyle {
            // The second round of colours dashed.
            dashed: (i / PALETTE.len()) % 2 == 1,
            ..SeriesStyle::line(colour(i), 1)
        }
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    runs: &[(&str, &RunRecord)],
    nominal: usize,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err("scenarios"))?;
    let body = titled(root, "Worst-joint tracking error per scenario")?;
    let series: Vec<Vec<(f64, f64)>> = runs.iter().map(|(_, r)| worst_error_mrad(r)).collect();
    let mut legend = Legend::default();
    for (i, (name, _)) in runs.iter().enumerate() {
        let label = if i == nominal && *name != "nominal" {
            format!("{name} (nominal)")
        } else {
            name.to_string()
        };
        legend.push(label, style_of(i, nominal));
    }
    let (w, _) = body.dim_in_pixel();
    let column = legend.size(&body).0.max(120) as u32 + 16;
    let (plot_area, legend_area) = body.split_horizontally(w.saturating_sub(column));
    let t_end = series
        .iter()
        .flat_map(|s| s.last().map(|p| p.0))
        .fold(0.0_f64, f64::max)
        .max(1e-3);
    let top = series
        .iter()
        .flatten()
        .map(|p| p.1)
        .fold(FLOOR_MRAD * 10.0, f64::max);
    let x = Axis::new(&Scale::Linear, &[0.0, t_end], "time [s]", false);
    // Decades from the floor to the decade above the largest error.
    let y = Axis::new(
        &Scale::Log,
        &[FLOOR_MRAD, 10f64.powf(top.log10().ceil())],
        "max over joints |e| [mrad]",
        false,
    );
    let mut chart = build(&plot_area, &x, &y, Frame::default())?;
    draw_axes(&plot_area, &mut chart, &x, &y)?;
    // The nominal curve last, on top of the others.
    let order = (0..runs.len())
        .filter(|&i| i != nominal)
        .chain((nominal < runs.len()).then_some(nominal));
    for i in order {
        let pts: Vec<Option<(f64, f64)>> = series[i]
            .iter()
            .map(|&(t, e)| Some((t, y.to_plot(e)?)))
            .collect();
        draw_series(&plot_area, &mut chart, &pts, &style_of(i, nominal))?;
    }
    let (_, yr) = chart.plotting_area().get_pixel_range();
    let (lx, _) = legend_area.get_base_pixel();
    legend.draw(&legend_area, (lx + 4, yr.start))?;
    root.present().map_err(err("scenarios"))
}

/// Writes `png` and the same figure as SVG beside it (`.svg`): one curve
/// per `(name, record)`, the `nominal`-th emphasised.
pub fn write_scenarios_plot(
    png: &Path,
    runs: &[(&str, &RunRecord)],
    nominal: usize,
) -> Result<(), PlotError> {
    register_bundled_font()?;
    let height = (480 + 20 * runs.len() as u32).max(480);
    crate::write_png_and_svg!(png, (1200, height), |root| draw(root, runs, nominal))
}
