//! The figures of the studies (`puma-mpc study`): stacked panels of
//! labelled curves, drawn from numbers the studies computed, in the style
//! of [`super::style`]: decade ticks on log axes, named groups on
//! categorical axes, legends clear of the data, marked points labelled.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

pub use super::style::Scale;
use super::style::{
    self, build, colour, draw_axes, draw_note, draw_series, err, mark_series, titled, Axis, Frame,
    Kind, Legend, Marker, Occupancy, SeriesStyle,
};
use super::{register_bundled_font, PlotError};

/// How a curve is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CurveStyle {
    /// A solid line.
    Line,
    /// A dashed line.
    Dashed,
    /// A line with a marker at every point (for few points); over a
    /// categorical axis, the markers only.
    Markers,
    /// A thin black line (bounds, limits); not in the legend when unlabelled.
    Limit,
    /// A black line as wide as a curve (a reference the others follow).
    Reference,
}

/// One labelled curve.
#[derive(Clone, Debug)]
pub struct Curve {
    /// Legend text (empty: no legend entry).
    pub label: String,
    /// The points, in drawing order. Over a categorical x axis, x is the
    /// 0-based group index.
    pub points: Vec<(f64, f64)>,
    /// Colour index (into [`style::PALETTE`]); also picks the marker shape.
    pub colour: usize,
    /// How it is drawn.
    pub style: CurveStyle,
}

/// Something the reader looks for, marked and labelled on a panel.
#[derive(Clone, Debug, PartialEq)]
pub enum Mark {
    /// Where two curves (indices into the panel's curves) first cross: a
    /// ring there and `label`, in which `{x}` becomes the crossing's x.
    Crossing {
        /// The two curves.
        curves: (usize, usize),
        /// The note; `{x}` is replaced by x at the crossing (2 significant
        /// digits).
        label: String,
    },
    /// A point, ringed and labelled.
    Point {
        /// Data coordinates.
        at: (f64, f64),
        /// The note.
        label: String,
    },
}

/// One panel: axes, title, curves and marks.
#[derive(Clone, Debug, Default)]
pub struct Panel {
    /// Title above the panel.
    pub title: String,
    /// x-axis label: the quantity and its unit.
    pub x_label: String,
    /// y-axis label: the quantity and its unit.
    pub y_label: String,
    /// The curves.
    pub curves: Vec<Curve>,
    /// How x is scaled ([`Scale::Auto`]: log over a decade or more of
    /// positive values, else linear).
    pub x_scale: Scale,
    /// How y is scaled.
    pub y_scale: Scale,
    /// Points to mark.
    pub marks: Vec<Mark>,
}

fn series_style(curve: &Curve, categorical: bool) -> SeriesStyle {
    let c = colour(curve.colour);
    let marker = Marker::nth(curve.colour);
    match (curve.style, categorical) {
        (CurveStyle::Limit, _) => SeriesStyle::line(BLACK, 1),
        (CurveStyle::Reference, _) => SeriesStyle::line(BLACK, 2),
        (_, true) => SeriesStyle {
            size: 5,
            ..SeriesStyle::points(c, marker)
        },
        (CurveStyle::Line, false) => SeriesStyle::line(c, 2),
        (CurveStyle::Dashed, false) => SeriesStyle {
            dashed: true,
            ..SeriesStyle::line(c, 2)
        },
        (CurveStyle::Markers, false) => SeriesStyle {
            marker: Some(marker),
            ..SeriesStyle::line(c, 2)
        },
    }
}

/// A curve in plot coordinates (`None`: a point the axes cannot show).
type PlotPoints = Vec<Option<(f64, f64)>>;

/// A panel resolved for drawing: axes, each curve in plot coordinates with
/// its style, the legend.
struct Resolved {
    x: Axis,
    y: Axis,
    curves: Vec<(PlotPoints, SeriesStyle)>,
    legend: Legend,
}

fn resolve(panel: &Panel) -> Resolved {
    let xs: Vec<f64> = panel
        .curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.0))
        .collect();
    let ys: Vec<f64> = panel
        .curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.1))
        .collect();
    let x = Axis::new(&panel.x_scale, &xs, &panel.x_label, true);
    let y = Axis::new(&panel.y_scale, &ys, &panel.y_label, true);
    let categorical = matches!(x.kind, Kind::Categories(_));
    // Over groups, the curves sit side by side within each group.
    let dodged: Vec<usize> = panel
        .curves
        .iter()
        .enumerate()
        .filter(|(_, c)| !matches!(c.style, CurveStyle::Limit | CurveStyle::Reference))
        .map(|(i, _)| i)
        .collect();
    let k = dodged.len().max(1) as f64;
    let width = (0.7 / k).min(0.18);
    let mut legend = Legend::default();
    let curves = panel
        .curves
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let s = series_style(c, categorical);
            let dx = match dodged.iter().position(|&d| d == i) {
                Some(r) if categorical => (r as f64 - (k - 1.0) / 2.0) * width,
                _ => 0.0,
            };
            let pts = c
                .points
                .iter()
                .map(|&(px, py)| Some((x.to_plot(px)? + dx, y.to_plot(py)?)))
                .collect();
            if !c.label.is_empty() {
                legend.push(c.label.clone(), s);
            }
            (pts, s)
        })
        .collect();
    Resolved {
        x,
        y,
        curves,
        legend,
    }
}

/// The first crossing of two piecewise-linear curves (plot coordinates),
/// by linear interpolation of their difference over the x values of both.
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn crossing(a: &[(f64, f64)], b: &[(f64, f64)]) -> Option<(f64, f64)> {
    let at = |c: &[(f64, f64)], x: f64| -> Option<f64> {
        c.windows(2).find_map(|w| {
            let ((x0, y0), (x1, y1)) = (w[0], w[1]);
            let (lo, hi) = (x0.min(x1), x0.max(x1));
            (x >= lo && x <= hi && hi > lo).then(|| y0 + (y1 - y0) * (x - x0) / (x1 - x0))
        })
    };
    let mut xs: Vec<f64> = a.iter().chain(b).map(|p| p.0).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let d: Vec<(f64, f64)> = xs
        .iter()
        .filter_map(|&x| Some((x, at(a, x)? - at(b, x)?)))
        .collect();
    d.windows(2)
        .find_map(|w| {
            let ((x0, d0), (x1, d1)) = (w[0], w[1]);
            if d0 == 0.0 {
                return Some(x0);
            }
            (d0 * d1 < 0.0).then(|| x0 + (x1 - x0) * d0 / (d0 - d1))
        })
        .and_then(|x| Some((x, at(a, x)?)))
}

fn from_plot(axis: &Axis, p: f64) -> f64 {
    match axis.kind {
        Kind::Log { .. } => 10f64.powf(p),
        _ => p,
    }
}

/// The chart frame of a panel: room below for staggered group names.
fn frame_of<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, r: &Resolved) -> Frame {
    let mut f = Frame::default();
    if let Kind::Categories(names) = &r.x.kind {
        let (w, _) = area.dim_in_pixel();
        let slot =
            (w.saturating_sub(f.y_label_area + 2 * f.margin)) as f64 / names.len().max(1) as f64;
        if style::categories_staggered(area, names, slot) {
            f.x_label_area += style::TICK_LABEL + 6;
        }
    }
    f
}

/// Whether a panel's legend fits inside its plot without covering data.
fn legend_fits_inside<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    r: &Resolved,
) -> Result<bool, PlotError>
where
    DB::ErrorType: 'static,
{
    if r.legend.entries.is_empty() {
        return Ok(true);
    }
    // Measured where the chart will be; nothing is drawn.
    let inner = style::below_title(area, &panel.title);
    let chart = build(&inner, &r.x, &r.y, frame_of(area, r))?;
    let mut occ = Occupancy::of(&chart);
    for (pts, s) in &r.curves {
        mark_series(&chart, pts, s, &mut occ);
    }
    Ok(r.legend.free_spot(&inner, &occ).is_some())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    r: &Resolved,
    legend_column: u32,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let what = panel.title.as_str();
    let body = titled(area, &panel.title)?;
    let (plot_area, legend_area) = if legend_column > 0 {
        let (w, _) = body.dim_in_pixel();
        let (a, b) = body.split_horizontally(w.saturating_sub(legend_column));
        (a, Some(b))
    } else {
        (body.clone(), None)
    };
    let mut chart = build(&plot_area, &r.x, &r.y, frame_of(&plot_area, r))?;
    draw_axes(&plot_area, &mut chart, &r.x, &r.y)?;
    let mut occ = Occupancy::of(&chart);
    for (pts, s) in &r.curves {
        draw_series(&plot_area, &mut chart, pts, s)?;
        mark_series(&chart, pts, s, &mut occ);
    }
    // Marks, after every curve so their notes avoid all of them.
    let base = plot_area.get_base_pixel();
    let ring = |chart: &ChartContext<'_, DB, style::Coord>, p: (f64, f64)| {
        let (px, py) = chart.backend_coord(&p);
        plot_area
            .draw(&Circle::new(
                (px - base.0, py - base.1),
                8,
                ShapeStyle::from(&BLACK).stroke_width(2),
            ))
            .map_err(err(what))
            .map(|_| (px, py))
    };
    for mark in &panel.marks {
        match mark {
            Mark::Crossing {
                curves: (a, b),
                label,
            } => {
                let pts = |i: usize| -> Vec<(f64, f64)> {
                    r.curves
                        .get(i)
                        .map(|(p, _)| p.iter().flatten().copied().collect())
                        .unwrap_or_default()
                };
                if let Some((cx, cy)) = crossing(&pts(*a), &pts(*b)) {
                    let at = ring(&chart, (cx, cy))?;
                    let text = label.replace("{x}", &style::format_sig(from_plot(&r.x, cx), 2));
                    draw_note(&plot_area, at, &text, &mut occ)?;
                }
            }
            Mark::Point { at, label } => {
                if let (Some(px), Some(py)) = (r.x.to_plot(at.0), r.y.to_plot(at.1)) {
                    let at = ring(&chart, (px, py))?;
                    draw_note(&plot_area, at, label, &mut occ)?;
                }
            }
        }
    }
    match legend_area {
        Some(la) => {
            let (lx, ly) = la.get_base_pixel();
            let (_, yr) = chart.plotting_area().get_pixel_range();
            r.legend.draw(&la, (lx + 4, ly.max(yr.start)))?;
        }
        None => {
            if let Some(at) = r.legend.free_spot(&plot_area, &occ) {
                r.legend.draw(&plot_area, at)?;
            }
        }
    }
    Ok(())
}

/// Draws `panels` on `root` in a grid of `cols` columns, row by row; a
/// panel without title and curves leaves its cell blank.
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn draw_grid<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[Panel],
    cols: usize,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err("figure"))?;
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols).max(1);
    let areas = root.split_evenly((rows, cols));
    let resolved: Vec<Resolved> = panels.iter().map(resolve).collect();
    let blank = |p: &Panel| p.title.is_empty() && p.curves.is_empty();
    // One decision for the whole figure, so aligned panels keep one x axis
    // width: every legend inside if each fits clear of the data, else all
    // in a column on the right.
    let mut inside = true;
    for ((panel, r), area) in panels.iter().zip(&resolved).zip(&areas) {
        if !blank(panel) {
            inside &= legend_fits_inside(area, panel, r)?;
        }
    }
    let column = if inside {
        0
    } else {
        resolved
            .iter()
            .map(|r| r.legend.size(root).0 as u32 + 12)
            .max()
            .unwrap_or(0)
    };
    for ((panel, r), area) in panels.iter().zip(&resolved).zip(&areas) {
        if !blank(panel) {
            draw_panel(area, panel, r, column)?;
        }
    }
    root.present().map_err(err("figure"))
}

/// The figure's width: 1000 px, wider when a categorical panel's group
/// names need the room (up to 1600 px).
fn width(panels: &[Panel]) -> u32 {
    let groups = panels
        .iter()
        .filter_map(|p| match &p.x_scale {
            Scale::Categories(n) => Some(n.len() as u32),
            _ => None,
        })
        .max()
        .unwrap_or(0);
    (200 + 90 * groups).clamp(1000, 1600)
}

/// Writes `panels` stacked top to bottom as a PNG (`height` px per panel)
/// and the same figure as SVG beside it (`.svg`).
pub fn write_panels(png: &Path, panels: &[Panel], height: u32) -> Result<(), PlotError> {
    register_bundled_font()?;
    let size = (width(panels), height * panels.len().max(1) as u32);
    crate::write_png_and_svg!(png, size, |root| draw_grid(root, panels, 1))
}
