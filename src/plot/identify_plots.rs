//! The figures of identification, each as PNG and SVG beside it:
//! - `excite.png`: the excitation trajectory `puma-mpc excite` designed,
//!   q and q̇ of every joint over one period (all joints in one panel for
//!   n ≤ 6, a panel per joint beyond);
//! - `validation.png`: measured against predicted torque per joint on the
//!   validation run of `puma-mpc identify fit`, one panel per joint.

use std::path::Path;

use super::study_plots::{draw_grid, Curve, CurveStyle, Panel, Scale};
use super::{register_bundled_font, PlotError};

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

/// Columns of a per-joint grid.
fn cols(n: usize) -> usize {
    match n {
        0..=1 => 1,
        2..=4 => 2,
        _ => 3,
    }
}

/// Writes `png` and its `.svg`: q (rad) above q̇ (rad/s) of every joint,
/// `q[j]` and `qd[j]` sampled at `t`.
pub fn excitation(png: &Path, t: &[f64], q: &[Vec<f64>], qd: &[Vec<f64>]) -> Result<(), PlotError> {
    register_bundled_font()?;
    let n = q.len();
    let curves = |v: &[Vec<f64>], name: &str| -> Vec<Curve> {
        (0..n)
            .map(|j| Curve {
                label: format!("{name}{}", j + 1),
                points: t.iter().copied().zip(v[j].iter().copied()).collect(),
                colour: j,
                style: CurveStyle::Line,
            })
            .collect()
    };
    let panels = vec![
        time_panel(
            "excitation: joint angles".into(),
            "q [rad]".into(),
            curves(q, "q"),
        ),
        time_panel(
            "excitation: joint velocities".into(),
            "q̇ [rad/s]".into(),
            curves(qd, "qd"),
        ),
    ];
    crate::write_png_and_svg!(png, (1000, 800), |root| draw_grid(root, &panels, 1))
}

/// Writes `png` and its `.svg`: per joint, the measured torque and the
/// model's prediction (`measured[j]`, `predicted[j]` at `t`).
pub fn validation(
    png: &Path,
    t: &[f64],
    measured: &[Vec<f64>],
    predicted: &[Vec<f64>],
    model: &str,
) -> Result<(), PlotError> {
    register_bundled_font()?;
    let n = measured.len();
    let c = cols(n);
    let mut panels: Vec<Panel> = (0..n)
        .map(|j| {
            let series = |v: &[f64], label: &str, colour: usize, style: CurveStyle| Curve {
                label: label.to_string(),
                points: t.iter().copied().zip(v.iter().copied()).collect(),
                colour,
                style,
            };
            time_panel(
                format!("joint {}: torque on the validation run", j + 1),
                format!("τ{} [N·m]", j + 1),
                vec![
                    series(&measured[j], "measured", 0, CurveStyle::Line),
                    series(&predicted[j], model, 1, CurveStyle::Dashed),
                ],
            )
        })
        .collect();
    panels.resize(n.div_ceil(c) * c, Panel::default());
    let size = (c as u32 * 420, n.div_ceil(c) as u32 * 300);
    crate::write_png_and_svg!(png, size, |root| draw_grid(root, &panels, c))
}
