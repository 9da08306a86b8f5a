//! Study `noise`: Gaussian noise on the measured joint angles and encoder
//! quantisation, with the MPC's state from the Kalman filter (the paper's)
//! or from raw measurements (the measured error and its backward difference;
//! `controller.estimator = "raw"`). The filter keeps its default covariances
//! (σ_v = 1e-4 rad) in every case: it is not re-tuned per noise level.

use super::{
    joint_range, joints_mrad, overall_max, overall_rms, run_variants, runs_joints, sig3, Figure,
    StudyError, StudyResult, Table, VariantRun,
};
use crate::config::{Config, EstimatorKind};
use crate::plot::study_plots::{Curve, CurveStyle, Panel, Scale};
use crate::robot::JointVector;

/// The sensor cases: (label, σ [rad], encoder resolution [rad]).
pub const CASES: [(&str, f64, f64); 6] = [
    ("exact", 0.0, 0.0),
    ("noise-1e-4", 1e-4, 0.0),
    ("noise-1e-3", 1e-3, 0.0),
    ("quant-1e-4", 0.0, 1e-4),
    ("quant-1e-3", 0.0, 1e-3),
    ("noise-1e-4-quant-1e-4", 1e-4, 1e-4),
];

const ESTIMATORS: [EstimatorKind; 2] = [EstimatorKind::Kalman, EstimatorKind::Raw];

fn estimator_name(e: EstimatorKind) -> &'static str {
    match e {
        EstimatorKind::Kalman => "kalman",
        EstimatorKind::Raw => "raw",
        EstimatorKind::Perfect => "perfect",
    }
}

/// RMS over the samples of the torque change τ(k) − τ(k−1), per joint
/// [N·m]: how much of the noise reaches the motors.
pub fn torque_chatter(run: &VariantRun) -> JointVector {
    let s = &run.record.samples;
    let n = s.len().saturating_sub(1).max(1) as f64;
    let joints = s.first().map_or(0, |x| x.tau.len());
    JointVector::from_fn(joints, |j| {
        (s.windows(2)
            .map(|w| (w[1].tau[j] - w[0].tau[j]).powi(2))
            .sum::<f64>()
            / n)
            .sqrt()
    })
}

/// Runs the study on `base`.
pub fn study(base: &Config) -> Result<StudyResult, StudyError> {
    let mut variants = Vec::new();
    for (label, std, res) in CASES {
        for est in ESTIMATORS {
            let mut c = base.clone();
            c.noise.position_std = JointVector::repeat(1, std);
            c.noise.encoder_resolution = JointVector::repeat(1, res);
            c.controller.estimator = est;
            variants.push((format!("{label}-{}", estimator_name(est)), c));
        }
    }
    let runs = run_variants(variants)?;
    let n = runs_joints(&runs);
    let mut table = Table::new(
        "noise",
        "Measurement noise and quantisation: Kalman filter vs raw measurements",
        &[
            "sensor",
            "state from",
            &format!("RMS {} [mrad]", joint_range("e", n, "")),
            "RMS e [mrad]",
            "max |e| [mrad]",
            &format!("RMS {} per sample [N·m]", joint_range("Δτ", n, "")),
            "stable",
        ],
    );
    for (i, (label, std, res)) in CASES.iter().enumerate() {
        for (k, est) in ESTIMATORS.iter().enumerate() {
            let run = &runs[i * ESTIMATORS.len() + k];
            let s = &run.summary;
            let chatter = torque_chatter(run);
            table.push(vec![
                format!("{label} (σ = {std} rad, resolution = {res} rad)"),
                estimator_name(*est).to_string(),
                joints_mrad(&s.rms_error),
                sig3(overall_rms(s) * 1e3),
                sig3(overall_max(s) * 1e3),
                chatter
                    .iter()
                    .map(|v| sig3(*v))
                    .collect::<Vec<_>>()
                    .join(" / "),
                if run.record.diverged_at.is_none() {
                    "yes".to_string()
                } else {
                    "no (diverged)".to_string()
                },
            ]);
        }
    }
    table.notes.push(
        "The error is measured against the plant's true angles. Noise: Gaussian per joint and sample (seed of the base configuration); quantisation rounds the (noisy) angle to a multiple of the resolution. RMS Δτ: root mean square of the change of the commanded torque from one sample to the next.".to_string(),
    );

    let pick = |label: &str| runs.iter().find(|r| r.label == label).expect("variant ran");
    let window = |r: &VariantRun, j: usize| -> Vec<(f64, f64)> {
        r.record
            .samples
            .iter()
            .filter(|s| (0.3..=1.5).contains(&s.t))
            .map(|s| (s.t, s.tau[j]))
            .collect()
    };
    let mut panels = Vec::new();
    for case in ["noise-1e-3", "quant-1e-3"] {
        panels.push(Panel {
            title: format!("joint 2 torque, sensor {case}"),
            x_label: "time [s]".into(),
            y_label: "τ2 [N·m]".into(),
            curves: ESTIMATORS
                .iter()
                .enumerate()
                .map(|(k, est)| Curve {
                    label: format!("state from {}", estimator_name(*est)),
                    points: window(pick(&format!("{case}-{}", estimator_name(*est))), 1),
                    colour: k,
                    style: CurveStyle::Line,
                })
                .collect(),
            ..Panel::default()
        });
    }
    panels.push(Panel {
        title: "tracking per sensor case (σ: noise, res.: quantisation)".into(),
        x_label: "sensor".into(),
        x_scale: Scale::Categories(
            CASES
                .iter()
                .map(|(_, std, res)| match (*std > 0.0, *res > 0.0) {
                    (false, false) => "exact".to_string(),
                    (true, false) => format!("σ = {std:e} rad"),
                    (false, true) => format!("res. {res:e} rad"),
                    (true, true) => format!("σ = {std:e}, res. {res:e} rad"),
                })
                .collect(),
        ),
        y_label: "RMS e over all joints [mrad]".into(),
        curves: ESTIMATORS
            .iter()
            .enumerate()
            .map(|(k, est)| Curve {
                label: format!("state from {}", estimator_name(*est)),
                points: (0..CASES.len())
                    .map(|i| {
                        (
                            i as f64,
                            overall_rms(&runs[i * ESTIMATORS.len() + k].summary) * 1e3,
                        )
                    })
                    .collect(),
                colour: k,
                style: CurveStyle::Markers,
            })
            .collect(),
        ..Panel::default()
    });
    Ok(StudyResult {
        question: "How much do measurement noise and encoder quantisation cost in tracking and in torque chatter, with the Kalman filter of the paper against raw measurements (finite-difference velocity)?".to_string(),
        tables: vec![table],
        figures: vec![Figure {
            name: "noise".into(),
            panels,
            panel_height: 300,
        }],
        runs,
    })
}
