//! The figure of `simulate --scenarios`: each scenario's worst-joint
//! tracking error |e|(t) on a log axis, the nominal scenario drawn thick
//! and black, the legend beside the plot so it never covers a curve.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{register_bundled_font, PlotError, FONT, PALETTE};
use crate::sim::RunRecord;

/// Smallest |e| the log axis shows [mrad]: below it the error is plotted at
/// the floor.
const FLOOR_MRAD: f64 = 1e-4;

fn err<E: std::fmt::Debug>(e: E) -> PlotError {
    PlotError(format!("scenarios figure: {e:?}"))
}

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

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    runs: &[(&str, &RunRecord)],
    nominal: usize,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let (w, _) = root.dim_in_pixel();
    let (plot_area, legend_area) = root.split_horizontally(w.saturating_sub(220));
    let series: Vec<Vec<(f64, f64)>> = runs.iter().map(|(_, r)| worst_error_mrad(r)).collect();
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
    // Decades from the floor to the decade above the largest error.
    let top = 10f64.powf(top.log10().ceil());
    let mut chart = ChartBuilder::on(&plot_area)
        .caption("Worst-joint tracking error per scenario", (FONT, 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..t_end, (FLOOR_MRAD..top).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("max over joints |e| [mrad] (log)")
        .y_label_formatter(&|v| format!("{v:e}"))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    let style_of = |i: usize| {
        if i == nominal {
            ShapeStyle::from(&BLACK).stroke_width(3)
        } else {
            ShapeStyle::from(&PALETTE[i % PALETTE.len()]).stroke_width(1)
        }
    };
    // The nominal curve last, on top of the others.
    let order = (0..runs.len())
        .filter(|&i| i != nominal)
        .chain((nominal < runs.len()).then_some(nominal));
    for i in order {
        let style = style_of(i);
        if i != nominal && (i / PALETTE.len()) % 2 == 1 {
            chart
                .draw_series(DashedLineSeries::new(
                    series[i].iter().copied(),
                    6,
                    4,
                    style,
                ))
                .map_err(err)?;
        } else {
            chart
                .draw_series(LineSeries::new(series[i].iter().copied(), style))
                .map_err(err)?;
        }
    }
    // The legend, in its own column.
    let text = TextStyle::from((FONT, 14).into_font()).color(&BLACK);
    for (i, (name, _)) in runs.iter().enumerate() {
        let y = 40 + 20 * i as i32;
        let style = style_of(i);
        let dashed = i != nominal && (i / PALETTE.len()) % 2 == 1;
        if dashed {
            for k in 0..3 {
                legend_area
                    .draw(&PathElement::new(
                        vec![(8 + 9 * k, y), (14 + 9 * k, y)],
                        style,
                    ))
                    .map_err(err)?;
            }
        } else {
            legend_area
                .draw(&PathElement::new(vec![(8, y), (34, y)], style))
                .map_err(err)?;
        }
        let label = if i == nominal && *name != "nominal" {
            format!("{name} (nominal)")
        } else {
            name.to_string()
        };
        legend_area
            .draw(&Text::new(label, (42, y - 8), text.clone()))
            .map_err(err)?;
    }
    root.present().map_err(err)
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
    let size = (1200, height);
    draw(
        BitMapBackend::new(png, size).into_drawing_area(),
        runs,
        nominal,
    )?;
    let svg = png.with_extension("svg");
    draw(
        SVGBackend::new(&svg, size).into_drawing_area(),
        runs,
        nominal,
    )
}
