//! The figure of a tuning grid, as PNG and SVG: with exactly two varied
//! axes, `heatmap.png`, the objective over them as coloured cells (darker
//! is better, on a log scale with decade ticks on the colour bar; points
//! ranked last for a deadline miss, a violation or divergence crossed out,
//! failed points grey); with one axis or more than two, `scatter.png`, the
//! objective of every point against each axis, one panel per axis, marked
//! points hollow. Both mark the grid's best point and, where the grid holds
//! it, the paper's tuning. Per-joint values are labelled compactly
//! ("60 (65 on q4)").

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::{
    self, build, colour, compact_vector, draw_axes, draw_marker, draw_note, err, format_sci,
    titled, Axis, Frame, Legend, Marker, Occupancy, Scale, SeriesStyle,
};
use super::{register_bundled_font, PlotError, FONT};

/// One finished grid point, as the figure needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct TunePoint {
    /// The point's position along each axis (0-based).
    pub position: Vec<usize>,
    /// Its objective (non-finite for a failed point).
    pub objective: f64,
    /// Whether it ranked normally (`ok`), not marked last.
    pub ok: bool,
}

/// One axis of the grid, as the figure labels it.
#[derive(Debug, Clone, PartialEq)]
pub struct TuneAxis {
    /// The configuration field.
    pub field: String,
    /// A short label for each value.
    pub labels: Vec<String>,
    /// The index of the paper's value on this axis, if the axis has it.
    pub paper: Option<usize>,
}

/// The axis title: the field, what it is and its unit where known.
fn field_desc(field: &str) -> String {
    let what = match field {
        "mpc.p" => "prediction horizon [samples]",
        "mpc.m" => "control horizon [samples]",
        "mpc.uwt" => "move weight per joint (no unit)",
        "mpc.ywt" => "output weight per joint (no unit)",
        "run.h" => "sample period [s]",
        "model.coulomb_gain" => "Coulomb friction gain (no unit)",
        "model.friction_velocity" => "velocity the friction model uses",
        _ => return field.to_string(),
    };
    format!("{field}: {what}")
}

/// The objective axis title: the metric, summed over the joints, and its
/// unit.
fn objective_desc(name: &str) -> String {
    let what = match name {
        "rms_error" => "RMS error [rad]",
        "max_abs_error" => "max |e| [rad]",
        "iae" => "IAE [rad·s]",
        "effort" => "max |τ| [N·m]",
        other => return format!("objective {other} (weighted sum of metrics)"),
    };
    format!("objective: {what}, summed over the joints")
}

/// The grid's best point (lowest objective of the points ranked normally)
/// and the paper's point, if the grid holds it.
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn marked(axes: &[TuneAxis], points: &[TunePoint]) -> (Option<usize>, Option<usize>) {
    let best = points
        .iter()
        .enumerate()
        .filter(|(_, p)| p.ok && p.objective.is_finite())
        .min_by(|a, b| a.1.objective.total_cmp(&b.1.objective))
        .map(|(i, _)| i);
    let paper: Option<Vec<usize>> = axes.iter().map(|a| a.paper).collect();
    let paper = paper.and_then(|pos| points.iter().position(|p| p.position == pos));
    (best, paper)
}

/// Draws `heatmap.png` (two axes) or `scatter.png` (any other number of
/// axes), each with its `.svg`, into `dir`; returns the PNG written, or
/// `None` for a grid with no axis or no finished point.
pub fn write_tune_plot(
    dir: &Path,
    axes: &[TuneAxis],
    points: &[TunePoint],
    objective_name: &str,
) -> Result<Option<std::path::PathBuf>, PlotError> {
    if axes.is_empty() || points.is_empty() {
        return Ok(None);
    }
    register_bundled_font()?;
    if axes.len() == 2 {
        let path = dir.join("heatmap.png");
        crate::write_png_and_svg!(&path, (980, 760), |root| draw_heatmap(
            root,
            axes,
            points,
            objective_name
        ))?;
        Ok(Some(path))
    } else {
        let path = dir.join("scatter.png");
        let cols = axes.len().min(2);
        let rows = axes.len().div_ceil(cols);
        let size = (680 * cols as u32, 420 * rows as u32);
        crate::write_png_and_svg!(&path, size, |root| draw_scatter(
            root,
            axes,
            points,
            objective_name
        ))?;
        Ok(Some(path))
    }
}

/// The objective's range on a log scale: (log10 min, log10 max).
fn log_range(points: &[TunePoint]) -> (f64, f64) {
    let (lo, hi) = points
        .iter()
        .filter(|p| p.objective.is_finite() && p.objective > 0.0)
        .map(|p| p.objective.log10())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo.is_finite() {
        (lo, hi.max(lo + 1e-9))
    } else {
        (0.0, 1.0)
    }
}

/// Viridis from dark (best, low objective) to light, on log10 `v`.
fn cell_colour(v: f64, (lo, hi): (f64, f64)) -> RGBColor {
    let t = ((v - lo) / (hi - lo)).clamp(0.0, 1.0);
    let c = ViridisRGB::get_color(t);
    RGBColor(c.0, c.1, c.2)
}

fn objective_colour(objective: f64, range: (f64, f64)) -> RGBColor {
    if !objective.is_finite() || objective <= 0.0 {
        return RGBColor(190, 190, 190);
    }
    cell_colour(objective.log10(), range)
}

/// Black text on light cells, white on dark ones.
fn text_on(c: RGBColor) -> RGBColor {
    let luma = 0.299 * c.0 as f64 + 0.587 * c.1 as f64 + 0.114 * c.2 as f64;
    if luma > 140.0 {
        BLACK
    } else {
        WHITE
    }
}

fn categories(axis: &TuneAxis) -> Scale {
    Scale::Categories(axis.labels.iter().map(|l| compact_vector(l)).collect())
}

fn draw_heatmap<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    axes: &[TuneAxis],
    points: &[TunePoint],
    objective_name: &str,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err("heatmap"))?;
    let body = titled(
        root,
        "objective per point: darker is better; ×: ranked last (deadline, violation, divergence)",
    )?;
    let (plot, bar) = body.split_horizontally(790);
    let (nx, ny) = (axes[1].labels.len(), axes[0].labels.len());
    let xs: Vec<f64> = (0..nx).map(|i| i as f64).collect();
    let ys: Vec<f64> = (0..ny).map(|i| i as f64).collect();
    let x = Axis::new(
        &categories(&axes[1]),
        &xs,
        &field_desc(&axes[1].field),
        false,
    );
    let y = Axis::new(
        &categories(&axes[0]),
        &ys,
        &field_desc(&axes[0].field),
        false,
    );
    let frame = Frame {
        y_label_area: 150,
        x_label_area: 64,
        ..Frame::default()
    };
    let mut chart = build(&plot, &x, &y, frame)?;
    draw_axes(&plot, &mut chart, &x, &y)?;
    let range = log_range(points);
    let (best, paper) = marked(axes, points);
    let base = plot.get_base_pixel();
    for (i, p) in points.iter().enumerate() {
        let (cx, cy) = (p.position[1] as f64, p.position[0] as f64);
        let c = objective_colour(p.objective, range);
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(cx - 0.5, cy - 0.5), (cx + 0.5, cy + 0.5)],
                c.filled(),
            )))
            .map_err(err("heatmap"))?;
        let mut lines = vec![if p.ok {
            format_sci(p.objective, 3)
        } else {
            format!("× {}", format_sci(p.objective, 3))
        }];
        if Some(i) == best {
            lines.push("best".into());
        }
        if Some(i) == paper {
            lines.push("paper's tuning".into());
        }
        let (px, py) = chart.backend_coord(&(cx, cy));
        let ink = text_on(c);
        let style = TextStyle::from((FONT, 13).into_font()).color(&ink).pos(
            plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Center,
            ),
        );
        let n = lines.len() as i32;
        for (k, line) in lines.into_iter().enumerate() {
            let dy = (2 * k as i32 - (n - 1)) * 8;
            plot.draw(&Text::new(
                line,
                (px - base.0, py - base.1 + dy),
                style.clone(),
            ))
            .map_err(err("heatmap"))?;
        }
        // A frame around the marked cells: solid for the best, dashed for
        // the paper's.
        let frame_of = |dashed: bool| -> Result<(), PlotError> {
            let (a, b) = (
                chart.backend_coord(&(cx - 0.47, cy + 0.47)),
                chart.backend_coord(&(cx + 0.47, cy - 0.47)),
            );
            let s = ShapeStyle::from(&text_on(c)).stroke_width(3);
            let corners = [(a.0, a.1), (b.0, a.1), (b.0, b.1), (a.0, b.1), (a.0, a.1)];
            for w in corners.windows(2) {
                let (p0, p1) = (w[0], w[1]);
                let segs = if dashed { 6 } else { 1 };
                for k in 0..segs {
                    let f = |t: f64| {
                        (
                            p0.0 + ((p1.0 - p0.0) as f64 * t) as i32 - base.0,
                            p0.1 + ((p1.1 - p0.1) as f64 * t) as i32 - base.1,
                        )
                    };
                    let (t0, t1) = if dashed {
                        (k as f64 / segs as f64, (k as f64 + 0.6) / segs as f64)
                    } else {
                        (0.0, 1.0)
                    };
                    plot.draw(&PathElement::new(vec![f(t0), f(t1)], s))
                        .map_err(err("heatmap"))?;
                }
            }
            Ok(())
        };
        if Some(i) == best {
            frame_of(false)?;
        }
        if Some(i) == paper {
            frame_of(true)?;
        }
    }
    draw_colour_bar(&bar, range, objective_name)?;
    root.present().map_err(err("heatmap"))
}

fn draw_colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (lo, hi): (f64, f64),
    objective_name: &str,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let y = Axis::new(
        &Scale::Log,
        &[10f64.powf(lo), 10f64.powf(hi)],
        &objective_desc(objective_name),
        false,
    );
    let x = Axis::new(&Scale::Linear, &[0.0, 1.0], "", false);
    let mut chart = ChartBuilder::on(area)
        .margin_top(12)
        .margin_bottom(76)
        .margin_right(8)
        .y_label_area_size(100)
        .build_cartesian_2d(x.coord(), y.coord())
        .map_err(err("colour bar"))?;
    let yf = |v: &f64| y.label(*v);
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(y.desc.as_str())
        .y_label_formatter(&yf)
        .label_style((FONT, style::TICK_LABEL))
        .axis_desc_style((FONT, 14))
        .draw()
        .map_err(err("colour bar"))?;
    // Minor ticks (2…9 × each decade) beside the bar, as on every log axis.
    let base = area.get_base_pixel();
    for &v in &y.minor {
        let (px, py) = chart.backend_coord(&(0.0, v));
        area.draw(&PathElement::new(
            vec![
                (px - base.0 - 4, py - base.1),
                (px - base.0 - 1, py - base.1),
            ],
            ShapeStyle::from(&BLACK).stroke_width(1),
        ))
        .map_err(err("colour bar"))?;
    }
    let n = 96;
    let (a0, a1) = (y.range.start, y.range.end);
    chart
        .draw_series((0..n).map(|i| {
            let a = a0 + (a1 - a0) * i as f64 / n as f64;
            let b = a0 + (a1 - a0) * (i + 1) as f64 / n as f64;
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                cell_colour(0.5 * (a + b), (lo, hi)).filled(),
            )
        }))
        .map_err(err("colour bar"))?;
    Ok(())
}

/// A spread of `k` of `n` points sharing one x group, in [-0.3, 0.3].
fn jitter(k: usize, n: usize) -> f64 {
    if n <= 1 {
        0.0
    } else {
        0.6 * (k as f64 / (n - 1) as f64 - 0.5)
    }
}

fn draw_scatter<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    axes: &[TuneAxis],
    points: &[TunePoint],
    objective_name: &str,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err("scatter"))?;
    let cols = axes.len().min(2);
    let rows = axes.len().div_ceil(cols);
    let panels = root.split_evenly((rows, cols));
    let drawn: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].objective.is_finite() && points[i].objective > 0.0)
        .collect();
    let objectives: Vec<f64> = drawn.iter().map(|&i| points[i].objective).collect();
    let (best, paper) = marked(axes, points);
    let point_style = SeriesStyle {
        size: 3,
        ..SeriesStyle::points(colour(0), Marker::Circle)
    };
    let last_style = SeriesStyle {
        filled: false,
        ..point_style
    };
    let best_style = SeriesStyle {
        size: 6,
        ..SeriesStyle::points(colour(1), Marker::Star)
    };
    let paper_style = SeriesStyle {
        size: 6,
        ..SeriesStyle::points(BLACK, Marker::Diamond)
    };
    let mut legend = Legend::default();
    legend.push("grid point", point_style);
    if drawn.iter().any(|&i| !points[i].ok) {
        legend.push("ranked last (deadline, violation, divergence)", last_style);
    }
    if let Some(b) = best {
        legend.push(
            format!("best: {}", format_sci(points[b].objective, 3)),
            best_style,
        );
    }
    if let Some(p) = paper {
        legend.push(
            format!("paper's tuning: {}", format_sci(points[p].objective, 3)),
            paper_style,
        );
    }
    for (k, (axis, area)) in axes.iter().zip(panels.iter()).enumerate() {
        let n = axis.labels.len();
        let groups: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let x = Axis::new(&categories(axis), &groups, &field_desc(&axis.field), false);
        let y = Axis::new(
            &Scale::Log,
            &objectives,
            &objective_desc(objective_name),
            true,
        );
        let body = titled(area, &axis.field)?;
        let mut chart = build(&body, &x, &y, Frame::default())?;
        draw_axes(&body, &mut chart, &x, &y)?;
        let mut occ = Occupancy::of(&chart);
        let base = body.get_base_pixel();
        // Points of one group spread sideways, in grid order.
        let mut in_group = vec![0usize; n];
        let mut size = vec![0usize; n];
        for &i in &drawn {
            size[points[i].position[k].min(n - 1)] += 1;
        }
        let mut at = vec![(0, 0); points.len()];
        let mut order = drawn.clone();
        order.sort_by(|&a, &b| points[a].position.cmp(&points[b].position));
        for &i in &order {
            let g = points[i].position[k].min(n - 1);
            let xv = g as f64 + jitter(in_group[g], size[g]);
            in_group[g] += 1;
            let p = chart.backend_coord(&(xv, points[i].objective.log10()));
            at[i] = p;
            occ.mark_disc(p, 4);
            let s = if points[i].ok {
                point_style
            } else {
                last_style
            };
            draw_marker(
                &body,
                (p.0 - base.0, p.1 - base.1),
                s.marker.unwrap_or(Marker::Circle),
                s.size,
                s.colour,
                s.filled,
            )?;
        }
        for (mark, s, name) in [(paper, paper_style, "paper"), (best, best_style, "best")] {
            if let Some(i) = mark.filter(|i| drawn.contains(i)) {
                let p = at[i];
                draw_marker(
                    &body,
                    (p.0 - base.0, p.1 - base.1),
                    s.marker.unwrap_or(Marker::Star),
                    s.size,
                    s.colour,
                    true,
                )?;
                draw_note(&body, p, name, &mut occ)?;
            }
        }
        if k == 0 {
            match legend.free_spot(&body, &occ) {
                Some(spot) => legend.draw(&body, spot)?,
                // No free corner in the first panel: under the last one.
                None => {
                    let (w, h) = root.dim_in_pixel();
                    let (lw, lh) = legend.size(root);
                    legend.draw(root, ((w as i32 - lw) / 2, h as i32 - lh - 4))?;
                }
            }
        }
    }
    root.present().map_err(err("scatter"))
}
