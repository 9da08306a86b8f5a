//! The figures of a closed-loop run, drawn from its [`RunRecord`], for any
//! number of joints n (taken from the data), each as PNG and SVG:
//! - `tracking.png`: q1 and q2 with their references over time, in the
//!   style of the paper's Fig. 3 (q1 only for a one-joint arm);
//! - `errors.png`: e1..en (mrad), one panel for n ≤ 6, else one panel per
//!   joint in a grid;
//! - `effort.png`: the outer loop's u (rad/s²) above the torque τ (N·m),
//!   likewise.
//!
//! Joint j is drawn in [`super::style::colour`]`(j)` in every figure.

use std::path::Path;

use super::study_plots::{draw_grid, Curve, CurveStyle, Panel, Scale};
use super::{register_bundled_font, PlotError};
use crate::sim::{RunRecord, SampleRecord};

/// Up to this many joints share one panel; more get a panel each.
const JOINTS_PER_PANEL: usize = 6;

/// Per-joint time series of a run: `values[j][k]` at `t[k]`.
#[derive(Debug, Clone, PartialEq, Default)]
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub struct JointSeries {
    pub t: Vec<f64>,
    pub values: Vec<Vec<f64>>,
}

impl JointSeries {
    /// One field of every sample, scaled by `scale`.
    fn of(record: &RunRecord, field: impl Fn(&SampleRecord) -> &[f64], scale: f64) -> Self {
        let n = joint_count(record);
        let mut values = vec![Vec::with_capacity(record.samples.len()); n];
        for s in &record.samples {
            for (j, v) in field(s).iter().take(n).enumerate() {
                values[j].push(scale * v);
            }
        }
        JointSeries {
            t: record.samples.iter().map(|s| s.t).collect(),
            values,
        }
    }

    fn n(&self) -> usize {
        self.values.len()
    }

    fn points(&self, j: usize) -> Vec<(f64, f64)> {
        self.t
            .iter()
            .copied()
            .zip(self.values[j].iter().copied())
            .collect()
    }
}

/// The arm's number of joints, from the data.
pub(crate) fn joint_count(record: &RunRecord) -> usize {
    record
        .samples
        .first()
        .map_or(record.u_initial.len(), |s| s.q.len())
}

/// The curve of joint j.
fn joint_curve(series: &JointSeries, j: usize, name: &str) -> Curve {
    Curve {
        label: format!("{name}{}", j + 1),
        points: series.points(j),
        colour: j,
        style: CurveStyle::Line,
    }
}

fn time_panel(title: String, y_label: String, curves: Vec<Curve>) -> Panel {
    Panel {
        title,
        x_label: "time [s]".into(),
        y_label,
        curves,
        x_scale: Scale::Linear,
        y_scale: Scale::Linear,
        marks: Vec::new(),
    }
}

/// The panels of one quantity: all joints in one panel (n ≤ 6), or one
/// panel per joint, padded with blank cells to whole rows of `cols`.
fn joint_panels(
    series: &JointSeries,
    title: &str,
    name: &str,
    unit: &str,
    cols: usize,
) -> Vec<Panel> {
    let n = series.n();
    if n <= JOINTS_PER_PANEL {
        let curves = (0..n).map(|j| joint_curve(series, j, name)).collect();
        let y = if n == 1 {
            format!("{name}1 {unit}")
        } else {
            format!("{name}1…{name}{n} {unit}")
        };
        return vec![time_panel(title.to_string(), y, curves)];
    }
    let mut panels: Vec<Panel> = (0..n)
        .map(|j| {
            let mut c = joint_curve(series, j, name);
            c.label.clear();
            time_panel(
                format!("{title}: joint {}", j + 1),
                format!("{name}{} {unit}", j + 1),
                vec![c],
            )
        })
        .collect();
    panels.resize(n.div_ceil(cols) * cols, Panel::default());
    panels
}

/// Columns of a per-joint grid.
fn grid_cols(n: usize) -> usize {
    if n <= 9 {
        3
    } else {
        4
    }
}

// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn tracking_panels(record: &RunRecord) -> Vec<Panel> {
    let q = JointSeries::of(record, |s| &s.q[..], 1.0);
    let q_ref = JointSeries::of(record, |s| &s.q_ref[..], 1.0);
    (0..q.n().min(2))
        .map(|j| {
            time_panel(
                format!("joint {}", j + 1),
                format!("q{} [rad]", j + 1),
                vec![
                    Curve {
                        label: format!("reference q{}ref", j + 1),
                        points: q_ref.points(j),
                        colour: j,
                        style: CurveStyle::Reference,
                    },
                    Curve {
                        label: format!("q{} (plant)", j + 1),
                        points: q.points(j),
                        colour: j,
                        style: CurveStyle::Line,
                    },
                ],
            )
        })
        .collect()
}

/// Writes `tracking.png` (1000 × 700) and `tracking.svg`.
pub fn tracking(png: &Path, record: &RunRecord) -> Result<(), PlotError> {
    register_bundled_font()?;
    let panels = tracking_panels(record);
    let h = 350 * panels.len().max(1) as u32;
    crate::write_png_and_svg!(png, (1000, h), |root| draw_grid(root, &panels, 1))
}

// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn errors_panels(e: &JointSeries) -> (Vec<Panel>, usize) {
    let cols = if e.n() <= JOINTS_PER_PANEL {
        1
    } else {
        grid_cols(e.n())
    };
    (
        joint_panels(e, "tracking error e = qref − q", "e", "[mrad]", cols),
        cols,
    )
}

/// The figure size of `panels` in `cols` columns.
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn size(panels: usize, cols: usize, single_height: u32) -> (u32, u32) {
    if cols == 1 {
        (1000, single_height * panels.max(1) as u32)
    } else {
        (cols as u32 * 340, panels.div_ceil(cols) as u32 * 250)
    }
}

/// Writes `errors.png` and `errors.svg`: e1..en in mrad.
pub fn errors(png: &Path, record: &RunRecord) -> Result<(), PlotError> {
    register_bundled_font()?;
    let (panels, cols) = errors_panels(&JointSeries::of(record, |s| &s.e[..], 1e3));
    let size = size(panels.len(), cols, 500);
    crate::write_png_and_svg!(png, size, |root| draw_grid(root, &panels, cols))
}

// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn effort_panels(u: &JointSeries, tau: &JointSeries) -> (Vec<Panel>, usize) {
    let cols = if u.n() <= JOINTS_PER_PANEL {
        1
    } else {
        grid_cols(u.n())
    };
    let mut panels = joint_panels(u, "outer-loop output u", "u", "[rad/s²]", cols);
    panels.extend(joint_panels(tau, "joint torque τ", "τ", "[N·m]", cols));
    (panels, cols)
}

/// Writes `effort.png` and `effort.svg`: u above τ.
pub fn effort(png: &Path, record: &RunRecord) -> Result<(), PlotError> {
    register_bundled_font()?;
    let (panels, cols) = effort_panels(
        &JointSeries::of(record, |s| &s.u[..], 1.0),
        &JointSeries::of(record, |s| &s.tau[..], 1.0),
    );
    let size = size(panels.len(), cols, 400);
    crate::write_png_and_svg!(png, size, |root| draw_grid(root, &panels, cols))
}

/// Writes every figure of a run into `dir`.
pub fn write_run_plots(dir: &Path, record: &RunRecord) -> Result<(), PlotError> {
    write_run_plots_while(dir, record, |_| true).map(|_| ())
}

/// Writes the figures of a run into `dir` as [`write_run_plots`] does,
/// asking `go_on` with each figure's name (`tracking.png`, …) before
/// drawing it: a figure of a long run takes seconds, and `run-hw` must stop
/// between them when a stop signal comes rather than after all of them.
/// Returns whether every figure was drawn (false: `go_on` said no, and
/// that figure and the ones after it were not drawn).
pub fn write_run_plots_while(
    dir: &Path,
    record: &RunRecord,
    mut go_on: impl FnMut(&str) -> bool,
) -> Result<bool, PlotError> {
    type Draw = fn(&Path, &RunRecord) -> Result<(), PlotError>;
    let figures: [(&str, Draw); 3] = [
        ("tracking.png", tracking),
        ("errors.png", errors),
        ("effort.png", effort),
    ];
    for (name, draw) in figures {
        if !go_on(name) {
            return Ok(false);
        }
        draw(&dir.join(name), record)?;
    }
    Ok(true)
}
