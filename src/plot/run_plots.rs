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
pub(crate) struct JointSeries {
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

fn tracking_panels(record: &RunRecord) -> Vec<Panel> {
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

fn errors_panels(e: &JointSeries) -> (Vec<Panel>, usize) {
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
fn size(panels: usize, cols: usize, single_height: u32) -> (u32, u32) {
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

fn effort_panels(u: &JointSeries, tau: &JointSeries) -> (Vec<Panel>, usize) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plot::style::colour;
    use crate::robot::JointVector;
    use crate::sim::record::{RecordBounds, SampleRecord};
    use plotters::prelude::*;

    fn synthetic() -> RunRecord {
        RunRecord {
            h: 0.01,
            bounds: RecordBounds::none(6),
            u_initial: JointVector::from([0.0; 6]),
            diverged_at: None,
            divergence: None,
            samples: (0..500)
                .map(|k| {
                    let t = k as f64 * 0.01;
                    let mut s = SampleRecord {
                        t,
                        ..SampleRecord::zeros(6)
                    };
                    for j in 0..s.q.len() {
                        s.q_ref[j] = (t + j as f64).sin();
                        s.q[j] = (t + j as f64 - 0.05).sin();
                        s.e[j] = s.q_ref[j] - s.q[j];
                        s.u[j] = (3.0 * t).cos() * j as f64;
                        s.tau[j] = 10.0 * (2.0 * t).sin();
                    }
                    s
                })
                .collect(),
        }
    }

    /// Draws panels into an RGB buffer.
    fn pixels(panels: &[Panel], cols: usize, (w, h): (u32, u32)) -> Vec<u8> {
        register_bundled_font().unwrap();
        let mut buf = vec![0u8; (w * h * 3) as usize];
        draw_grid(
            &BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area(),
            panels,
            cols,
        )
        .unwrap();
        buf
    }

    fn count(buf: &[u8], pred: impl Fn(&[u8]) -> bool) -> usize {
        buf.chunks_exact(3).filter(|p| pred(p)).count()
    }

    fn has(buf: &[u8], c: RGBColor) -> usize {
        count(buf, |p| p == [c.0, c.1, c.2])
    }

    #[test]
    fn tracking_draws_q1_and_q2_with_references_and_text() {
        let panels = tracking_panels(&synthetic());
        assert_eq!(panels.len(), 2);
        let buf = pixels(&panels, 1, (1000, 700));
        let n = (buf.len() / 3) as f64;
        let ink = count(&buf, |p| p != [255, 255, 255]) as f64 / n;
        // Axes, grid, text and curves: some ink, but mostly white.
        assert!(ink > 0.01 && ink < 0.5, "{ink}");
        assert!(has(&buf, colour(0)) > 500);
        assert!(has(&buf, colour(1)) > 500);
        assert_eq!(has(&buf, colour(2)), 0, "only q1 and q2 are shown");
        assert!(
            count(&buf, |p| p == [0, 0, 0]) > 1000,
            "black references, axes and text"
        );
    }

    #[test]
    fn figures_are_written_as_png_and_svg_with_labels_and_legends() {
        let dir = tempfile::tempdir().unwrap();
        write_run_plots(dir.path(), &synthetic()).unwrap();
        for name in ["tracking", "errors", "effort"] {
            let bytes = std::fs::read(dir.path().join(format!("{name}.png"))).unwrap();
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{name}");
            assert!(bytes.len() > 10_000, "{name}");
            let svg = std::fs::read_to_string(dir.path().join(format!("{name}.svg"))).unwrap();
            assert!(svg.contains("time [s]"), "{name}.svg lacks its time axis");
        }
        let svg = std::fs::read_to_string(dir.path().join("tracking.svg")).unwrap();
        for text in ["q1 [rad]", "q2 [rad]", "reference q1ref", "q2 (plant)"] {
            assert!(svg.contains(text), "svg lacks {text}");
        }
        let svg = std::fs::read_to_string(dir.path().join("errors.svg")).unwrap();
        let texts = crate::plot::style::svg_texts(&svg);
        for text in ["e1…e6 [mrad]", "e1", "e6"] {
            assert!(texts.iter().any(|t| t == text), "errors.svg lacks {text}");
        }
    }

    /// `n` joints of sines, joint j at frequency j + 1.
    fn series(n: usize) -> JointSeries {
        let t: Vec<f64> = (0..300).map(|k| k as f64 * 0.01).collect();
        JointSeries {
            values: (0..n)
                .map(|j| t.iter().map(|t| (t * (j + 1) as f64).sin()).collect())
                .collect(),
            t,
        }
    }

    #[test]
    fn any_number_of_joints_gets_every_joint_in_its_own_colour() {
        for n in [1, 2, 6, 7, 12] {
            let (panels, cols) = errors_panels(&series(n));
            let drawn: usize = panels.iter().map(|p| p.curves.len()).sum();
            assert_eq!(drawn, n, "n = {n}: one curve per joint");
            if n <= 6 {
                assert_eq!((panels.len(), cols), (1, 1), "n = {n}");
            } else {
                // One panel per joint, whole rows.
                assert!(cols >= 3 && panels.len() % cols == 0, "n = {n}");
                assert!(panels.iter().filter(|p| !p.curves.is_empty()).count() == n);
            }
            let size = size(panels.len(), cols, 500);
            let buf = pixels(&panels, cols, size);
            for j in 0..n {
                assert!(
                    has(&buf, colour(j)) > 50,
                    "n = {n}: joint {} not drawn",
                    j + 1
                );
            }
            let (u, tau) = (series(n), series(n));
            let (panels, _) = effort_panels(&u, &tau);
            let drawn: usize = panels.iter().map(|p| p.curves.len()).sum();
            assert_eq!(drawn, 2 * n, "n = {n}: u and τ of every joint");
        }
    }

    #[test]
    fn an_empty_record_still_draws() {
        let dir = tempfile::tempdir().unwrap();
        let mut rec = synthetic();
        rec.samples.truncate(1);
        write_run_plots(dir.path(), &rec).unwrap();
        assert!(dir.path().join("effort.png").exists());
        rec.samples.clear();
        write_run_plots(dir.path(), &rec).unwrap();
    }
}
