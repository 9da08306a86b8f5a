//! Study `sampling`: the sampling period h ∈ {10, 5, 2, 1} ms with the
//! prediction horizon p = 1.5 s / h, so the look-ahead stays the paper's
//! 1.5 s; m and the weights per sample stay the base's (the paper's). What
//! the faster loop buys in tracking, against what it costs per sample.

use super::{
    joint_range, joints_mrad, overall_max, overall_rms, run_variants, runs_joints, sig3, Figure,
    StudyError, StudyResult, Table,
};
use crate::config::Config;
use crate::plot::study_plots::{Curve, CurveStyle, Panel};
use crate::sim::record::TimeStats;

/// The periods [s].
pub const PERIODS: [f64; 4] = [0.01, 0.005, 0.002, 0.001];
/// The look-ahead p·h [s].
pub const LOOK_AHEAD: f64 = 1.5;

/// Runs the study on `base`.
pub fn study(base: &Config) -> Result<StudyResult, StudyError> {
    let variants = PERIODS
        .iter()
        .map(|&h| {
            let mut c = base.clone();
            c.run.h = h;
            c.mpc.p = (LOOK_AHEAD / h).round() as usize;
            (format!("h-{}ms", h * 1e3), c)
        })
        .collect();
    let runs = run_variants(variants)?;
    let n = runs_joints(&runs);
    let mut table = Table::new(
        "sampling",
        "Sampling period at a fixed 1.5 s look-ahead",
        &[
            "h [ms]",
            "p",
            &format!("RMS {} [mrad]", joint_range("e", n, "")),
            "RMS e [mrad]",
            "max |e| [mrad]",
            "QP median / p99 / max [µs]",
            "step median / max [µs]",
            "deadline misses",
        ],
    );
    let mut points = Vec::new();
    for run in &runs {
        let c = run.config.config();
        let s = &run.summary;
        let steps: Vec<f64> = run.record.samples.iter().map(|r| r.step_us).collect();
        let st = TimeStats::of(&steps);
        let h_ms = c.run.h * 1e3;
        table.push(vec![
            sig3(h_ms),
            c.mpc.p.to_string(),
            joints_mrad(&s.rms_error),
            sig3(overall_rms(s) * 1e3),
            sig3(overall_max(s) * 1e3),
            format!(
                "{} / {} / {}",
                sig3(s.qp_time_us.median),
                sig3(s.qp_time_us.p99),
                sig3(s.qp_time_us.max)
            ),
            format!("{} / {}", sig3(st.median), sig3(st.max)),
            s.deadline_misses.to_string(),
        ]);
        points.push(SamplingPoint {
            h_ms,
            rms_mrad: overall_rms(s) * 1e3,
            step_median_us: st.median,
            step_max_us: st.max,
        });
    }
    table.notes.push(
        "Step: the whole controller step (Kalman filter, forming q and ω, QP, computed torque), wall-clock in the closed-loop run on the machine that ran the study (shared; medians are meaningful, maxima include pre-emption). A deadline miss is a step longer than h. The per-sample weights are the paper's at every h, so at small h the output weight sums over more samples.".to_string(),
    );
    let panels = panels(&points);
    Ok(StudyResult {
        question: "What does a faster loop buy once it is feasible: tracking error for h ∈ {10, 5, 2, 1} ms at the paper's 1.5 s look-ahead (p = 150 … 1500), against the time a controller step takes?".to_string(),
        tables: vec![table],
        figures: vec![Figure {
            name: "sampling".into(),
            panels,
            panel_height: 320,
        }],
        runs,
    })
}

/// One row of the study, as its figure draws it (the table's columns
/// `h [ms]`, `RMS e [mrad]` and `step median / max [µs]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SamplingPoint {
    /// Sample period [ms].
    pub h_ms: f64,
    /// RMS error over all joints [mrad].
    pub rms_mrad: f64,
    /// Median controller step [µs].
    pub step_median_us: f64,
    /// Longest controller step [µs].
    pub step_max_us: f64,
}

/// The figure's panels: RMS error against h, and the step time against h
/// with the deadline h (`examples/replot_sampling.rs` redraws them from a
/// committed `sampling.csv`).
pub fn panels(points: &[SamplingPoint]) -> Vec<Panel> {
    vec![
        Panel {
            title: "tracking".into(),
            x_label: "h [ms]".into(),
            y_label: "RMS e over all joints [mrad]".into(),
            curves: vec![Curve {
                label: "MPC, p = 1.5 s / h".into(),
                points: points.iter().map(|p| (p.h_ms, p.rms_mrad)).collect(),
                colour: 0,
                style: CurveStyle::Markers,
            }],
            ..Panel::default()
        },
        Panel {
            title: "cost per sample (the maxima are pre-emptions on the shared machine)".into(),
            x_label: "h [ms]".into(),
            y_label: "controller step [µs]".into(),
            curves: vec![
                Curve {
                    label: "median".into(),
                    points: points.iter().map(|p| (p.h_ms, p.step_median_us)).collect(),
                    colour: 1,
                    style: CurveStyle::Markers,
                },
                Curve {
                    label: "max".into(),
                    points: points.iter().map(|p| (p.h_ms, p.step_max_us)).collect(),
                    colour: 3,
                    style: CurveStyle::Markers,
                },
                Curve {
                    label: "deadline h".into(),
                    points: points.iter().map(|p| (p.h_ms, p.h_ms * 1e3)).collect(),
                    colour: 0,
                    style: CurveStyle::Limit,
                },
            ],
            ..Panel::default()
        },
    ]
}
