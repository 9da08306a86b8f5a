//! The figure of a tuning grid, `heatmap.png`: with exactly two varied axes,
//! the objective over them as coloured cells (darker is better, on a log
//! scale; points ranked last for a deadline miss, a violation or divergence
//! are crossed out, failed points grey); with one axis or more than two
//! (`scatter.png`), the objective of every point against each axis, one
//! panel per axis, marked points hollow.

use std::path::Path;

use plotters::prelude::*;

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
}

fn err<E: std::fmt::Debug>(e: E) -> PlotError {
    PlotError(format!("tune figure: {e:?}"))
}

fn short(label: &str) -> String {
    // Per-joint vectors: label by their first element, which the grids scale.
    let first = label.split(';').next().unwrap_or(label);
    let mut s: String = first.chars().take(10).collect();
    if label.contains(';') {
        s.push('…');
    }
    s
}

/// Draws `heatmap.png` (two axes) or `scatter.png` (any other number of
/// axes) into `dir`; returns the file written, or `None` for a grid with no
/// axis or no finished point.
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
        draw_heatmap(&path, axes, points, objective_name)?;
        Ok(Some(path))
    } else {
        let path = dir.join("scatter.png");
        draw_scatter(&path, axes, points, objective_name)?;
        Ok(Some(path))
    }
}

fn log_range(points: &[TunePoint]) -> (f64, f64) {
    let finite = points
        .iter()
        .filter(|p| p.objective.is_finite() && p.objective > 0.0)
        .map(|p| p.objective.ln());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if lo.is_finite() {
        (lo, hi.max(lo + 1e-12))
    } else {
        (0.0, 1.0)
    }
}

fn colour(objective: f64, (lo, hi): (f64, f64)) -> RGBColor {
    if !objective.is_finite() || objective <= 0.0 {
        return RGBColor(190, 190, 190);
    }
    let t = ((objective.ln() - lo) / (hi - lo)).clamp(0.0, 1.0);
    // Viridis runs from dark (best, low objective) to light.
    let c = ViridisRGB::get_color(t);
    RGBColor(c.0, c.1, c.2)
}

fn draw_heatmap(
    path: &Path,
    axes: &[TuneAxis],
    points: &[TunePoint],
    objective_name: &str,
) -> Result<(), PlotError> {
    let (nx, ny) = (axes[1].labels.len(), axes[0].labels.len());
    let root = BitMapBackend::new(path, (900, 720)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (plot, bar) = root.split_horizontally(780);
    let mut chart = ChartBuilder::on(&plot)
        .caption(
            format!("{objective_name} (darker is better; ×: marked)"),
            (FONT, 22),
        )
        .margin(16)
        .x_label_area_size(56)
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..nx as f64, 0.0..ny as f64)
        .map_err(err)?;
    let xl = axes[1].labels.clone();
    let yl = axes[0].labels.clone();
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(axes[1].field.as_str())
        .y_desc(axes[0].field.as_str())
        .x_labels(nx * 2 + 1)
        .y_labels(ny * 2 + 1)
        .x_label_formatter(&|x| label_at(&xl, *x))
        .y_label_formatter(&|y| label_at(&yl, *y))
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .draw()
        .map_err(err)?;
    let range = log_range(points);
    chart
        .draw_series(points.iter().map(|p| {
            let (x, y) = (p.position[1] as f64, p.position[0] as f64);
            Rectangle::new(
                [(x, y), (x + 1.0, y + 1.0)],
                colour(p.objective, range).filled(),
            )
        }))
        .map_err(err)?;
    chart
        .draw_series(points.iter().map(|p| {
            let (x, y) = (p.position[1] as f64 + 0.1, p.position[0] as f64 + 0.5);
            let text = if p.ok {
                format!("{:.3e}", p.objective)
            } else {
                format!("× {:.3e}", p.objective)
            };
            Text::new(text, (x, y), (FONT, 12).into_font().color(&WHITE))
        }))
        .map_err(err)?;
    draw_colour_bar(&bar, range)?;
    root.present().map_err(err)
}

fn label_at(labels: &[String], v: f64) -> String {
    // Labels sit at cell centres (k + 0.5).
    let k = v - 0.5;
    if (k - k.round()).abs() < 1e-9 && k >= 0.0 && (k.round() as usize) < labels.len() {
        short(&labels[k.round() as usize])
    } else {
        String::new()
    }
}

fn draw_colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    (lo, hi): (f64, f64),
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let mut chart = ChartBuilder::on(area)
        .margin_top(60)
        .margin_bottom(72)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(5)
        .y_label_formatter(&|v| format!("{:.2e}", v.exp()))
        .label_style((FONT, 13))
        .draw()
        .map_err(err)?;
    let n = 64;
    chart
        .draw_series((0..n).map(|i| {
            let a = lo + (hi - lo) * i as f64 / n as f64;
            let b = lo + (hi - lo) * (i + 1) as f64 / n as f64;
            Rectangle::new([(0.0, a), (1.0, b)], colour(a.exp(), (lo, hi)).filled())
        }))
        .map_err(err)?;
    Ok(())
}

fn draw_scatter(
    path: &Path,
    axes: &[TuneAxis],
    points: &[TunePoint],
    objective_name: &str,
) -> Result<(), PlotError> {
    let cols = axes.len().min(2);
    let rows = axes.len().div_ceil(cols);
    let root = BitMapBackend::new(path, (560 * cols as u32, 380 * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let panels = root.split_evenly((rows, cols));
    let (lo, hi) = log_range(points);
    for (k, (axis, area)) in axes.iter().zip(panels.iter()).enumerate() {
        let n = axis.labels.len();
        let mut chart = ChartBuilder::on(area)
            .caption(axis.field.as_str(), (FONT, 19))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(80)
            .build_cartesian_2d(-0.5..(n as f64 - 0.5), (lo - 0.1)..(hi + 0.1))
            .map_err(err)?;
        let labels = axis.labels.clone();
        chart
            .configure_mesh()
            .x_labels(n.min(12) * 2 + 1)
            .x_label_formatter(&|x| {
                let r = x.round();
                if (x - r).abs() < 1e-9 && r >= 0.0 && (r as usize) < labels.len() {
                    short(&labels[r as usize])
                } else {
                    String::new()
                }
            })
            .y_desc(format!("{objective_name} (log)"))
            .y_label_formatter(&|v| format!("{:.2e}", v.exp()))
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(
                points
                    .iter()
                    .filter(|p| p.objective.is_finite() && p.objective > 0.0)
                    .map(|p| {
                        let c = RGBColor(31, 119, 180).mix(0.6);
                        let style = if p.ok { c.filled() } else { c.stroke_width(1) };
                        Circle::new((p.position[k] as f64, p.objective.ln()), 3, style)
                    }),
            )
            .map_err(err)?;
    }
    root.present().map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_a_heatmap_for_two_axes_and_a_scatter_otherwise() {
        let dir = tempfile::tempdir().unwrap();
        let axis = |f: &str| TuneAxis {
            field: f.into(),
            labels: vec!["1".into(), "2;2".into(), "3".into()],
        };
        let points: Vec<TunePoint> = (0..9)
            .map(|i| TunePoint {
                position: vec![i / 3, i % 3],
                objective: 1.0 + i as f64,
                ok: i != 4,
            })
            .collect();
        let f = write_tune_plot(dir.path(), &[axis("a"), axis("b")], &points, "rms").unwrap();
        assert_eq!(f, Some(dir.path().join("heatmap.png")));
        let png = std::fs::read(dir.path().join("heatmap.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let three: Vec<TunePoint> = points
            .iter()
            .map(|p| TunePoint {
                position: vec![p.position[0], p.position[1], 0],
                ..p.clone()
            })
            .collect();
        let f = write_tune_plot(
            dir.path(),
            &[axis("a"), axis("b"), axis("c")],
            &three,
            "rms",
        )
        .unwrap();
        assert_eq!(f, Some(dir.path().join("scatter.png")));
        assert!(write_tune_plot(dir.path(), &[], &points, "rms")
            .unwrap()
            .is_none());
    }
}
