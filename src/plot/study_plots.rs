//! The figures of the studies (`puma-mpc study`): stacked panels of
//! labelled curves, drawn from numbers the studies computed, with the same
//! bundled font and colours as the run figures.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{padded_range, register_bundled_font, PlotError, FONT, PALETTE};

/// How a curve is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CurveStyle {
    /// A solid line.
    Line,
    /// A dashed line.
    Dashed,
    /// A line with a marker at every point (for few points).
    Markers,
    /// A thin black line (bounds, limits); not in the legend when unlabelled.
    Limit,
}

/// One labelled curve.
#[derive(Clone, Debug)]
pub struct Curve {
    /// Legend text (empty: no legend entry).
    pub label: String,
    /// The points, in drawing order.
    pub points: Vec<(f64, f64)>,
    /// Colour index.
    pub colour: usize,
    /// How it is drawn.
    pub style: CurveStyle,
}

/// One panel: axes, title and curves.
#[derive(Clone, Debug)]
pub struct Panel {
    /// Title above the panel.
    pub title: String,
    /// x-axis label, with units.
    pub x_label: String,
    /// y-axis label, with units.
    pub y_label: String,
    /// The curves.
    pub curves: Vec<Curve>,
}

fn err<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> PlotError + '_ {
    move |e| PlotError(format!("{what}: {e:?}"))
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let what = panel.title.as_str();
    let xs = padded_range(
        panel
            .curves
            .iter()
            .flat_map(|c| c.points.iter().map(|p| p.0)),
    );
    let ys = padded_range(
        panel
            .curves
            .iter()
            .flat_map(|c| c.points.iter().map(|p| p.1)),
    );
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(xs, ys)
        .map_err(err(what))?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err(what))?;
    let mut any_label = false;
    for curve in &panel.curves {
        let c = if curve.style == CurveStyle::Limit {
            RGBColor(0, 0, 0)
        } else {
            PALETTE[curve.colour % PALETTE.len()]
        };
        let width = if curve.style == CurveStyle::Limit {
            1
        } else {
            2
        };
        let style = ShapeStyle::from(&c).stroke_width(width);
        let pts = curve.points.iter().copied();
        let drawn = match curve.style {
            CurveStyle::Dashed => chart
                .draw_series(DashedLineSeries::new(pts, 8, 5, style))
                .map_err(err(what))?,
            _ => chart
                .draw_series(LineSeries::new(pts, style))
                .map_err(err(what))?,
        };
        if !curve.label.is_empty() {
            any_label = true;
            drawn
                .label(curve.label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
        if curve.style == CurveStyle::Markers {
            chart
                .draw_series(
                    curve
                        .points
                        .iter()
                        .map(|&p| Circle::new(p, 4, ShapeStyle::from(&c).filled())),
                )
                .map_err(err(what))?;
        }
    }
    if any_label {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 14))
            .draw()
            .map_err(err(what))?;
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, panels: &[Panel]) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err("figure"))?;
    let areas = root.split_evenly((panels.len().max(1), 1));
    for (panel, area) in panels.iter().zip(&areas) {
        draw_panel(area, panel)?;
    }
    root.present().map_err(err("figure"))
}

/// Writes `panels` stacked top to bottom as a PNG (1000 px wide, `height`
/// px per panel) and, when `svg` is given, the same figure as SVG.
pub fn write_panels(
    png: &Path,
    svg: Option<&Path>,
    panels: &[Panel],
    height: u32,
) -> Result<(), PlotError> {
    register_bundled_font()?;
    let size = (1000, height * panels.len().max(1) as u32);
    draw(BitMapBackend::new(png, size).into_drawing_area(), panels)?;
    if let Some(svg) = svg {
        draw(SVGBackend::new(svg, size).into_drawing_area(), panels)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_figure_is_written_as_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let panel = Panel {
            title: "test".into(),
            x_label: "x [s]".into(),
            y_label: "y [rad]".into(),
            curves: vec![
                Curve {
                    label: "a".into(),
                    points: (0..50).map(|i| (i as f64, (i as f64).sin())).collect(),
                    colour: 0,
                    style: CurveStyle::Line,
                },
                Curve {
                    label: String::new(),
                    points: vec![(0.0, 1.0), (49.0, 1.0)],
                    colour: 0,
                    style: CurveStyle::Limit,
                },
                Curve {
                    label: "b".into(),
                    points: vec![(1.0, 0.5), (10.0, -0.5)],
                    colour: 1,
                    style: CurveStyle::Markers,
                },
                Curve {
                    label: "c".into(),
                    points: vec![(1.0, 0.2), (40.0, -0.2)],
                    colour: 2,
                    style: CurveStyle::Dashed,
                },
            ],
        };
        let png = dir.path().join("f.png");
        let svg = dir.path().join("f.svg");
        write_panels(&png, Some(&svg), &[panel.clone(), panel], 300).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.contains("<svg") && text.contains("y [rad]"));
    }
}
