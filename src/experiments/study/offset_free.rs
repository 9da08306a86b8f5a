//! Study `offset-free`: a constant disturbance torque τ_d acts on the arm
//! from some instant on (`[disturbance]` of the base configuration) while it
//! holds or tracks its reference. The augmented incremental model of the
//! MPC (and its Kalman filter) integrates the unexplained acceleration, so
//! the steady-state error goes to zero; a PD outer loop keeps an offset
//! `Kp⁻¹ M⁻¹ τ_d`; PID removes it by its integrator; LQR on [e; ė] keeps one.

use super::{
    error_curve, joint_range, joints_mrad, run_variants, runs_joints, Figure, StudyError,
    StudyResult, Table, VariantRun,
};
use crate::config::{Config, DisturbanceKind, OuterKind};
use crate::plot::study_plots::{Curve, CurveStyle, Panel};
use crate::robot::JointVector;

const LOOPS: [OuterKind; 4] = [
    OuterKind::Mpc,
    OuterKind::Pd,
    OuterKind::Pid,
    OuterKind::Lqr,
];

/// The final window whose mean |e| is the steady-state error [s].
pub const STEADY_WINDOW: f64 = 0.5;

/// Mean |e_j| over the last [`STEADY_WINDOW`] s of a run, per joint [rad].
pub fn steady_state_error(run: &VariantRun) -> JointVector {
    let samples = &run.record.samples;
    let t_end = samples.last().map_or(0.0, |s| s.t);
    let tail: Vec<_> = samples
        .iter()
        .filter(|s| s.t >= t_end - STEADY_WINDOW)
        .collect();
    let count = tail.len().max(1) as f64;
    let joints = samples.first().map_or(0, |s| s.e.len());
    JointVector::from_fn(joints, |j| {
        tail.iter().map(|s| s.e[j].abs()).sum::<f64>() / count
    })
}

/// Runs the study on `base` (which must have a disturbance).
pub fn study(base: &Config) -> Result<StudyResult, StudyError> {
    if base.disturbance.kind == DisturbanceKind::None
        || base.disturbance.torque.iter().all(|&t| t == 0.0)
    {
        return Err(StudyError::Unsuitable {
            origin: "offset-free study".to_string(),
            reason: "the base configuration needs a constant or step [disturbance] with a non-zero torque".to_string(),
        });
    }
    let variants = LOOPS
        .iter()
        .map(|&outer| {
            let mut c = base.clone();
            c.controller.outer = outer;
            (outer.to_string(), c)
        })
        .collect();
    let runs = run_variants(variants)?;
    let n = runs_joints(&runs);
    let mut table = Table::new(
        "offset_free",
        "Steady-state error under a constant disturbance torque",
        &[
            "outer loop",
            &format!("steady-state {} [mrad]", joint_range("|e", n, "|")),
            &format!("max {} [mrad]", joint_range("|e", n, "|")),
        ],
    );
    for run in &runs {
        table.push(vec![
            run.label.clone(),
            joints_mrad(&steady_state_error(run)),
            joints_mrad(&run.summary.max_abs_error),
        ]);
    }
    let d = &base.disturbance;
    table.notes.push(format!(
        "τ_d = {:?} N·m ({:?} from t = {} s). Steady-state error: mean |e| over the last {STEADY_WINDOW} s of the run.",
        d.torque, d.kind, d.start
    ));

    // The two joints the disturbance moves most under PD.
    let pd = &runs[1];
    let sse = steady_state_error(pd);
    let mut order: Vec<usize> = (0..sse.len()).collect();
    order.sort_by(|&a, &b| sse[b].total_cmp(&sse[a]));
    let panels = order[..2]
        .iter()
        .map(|&j| Panel {
            title: format!("joint {} under the disturbance", j + 1),
            x_label: "time [s]".into(),
            y_label: format!("e{} [mrad]", j + 1),
            curves: runs
                .iter()
                .enumerate()
                .map(|(i, r)| Curve {
                    label: r.label.clone(),
                    points: error_curve(r, j),
                    colour: i,
                    style: if i < 2 {
                        CurveStyle::Line
                    } else {
                        CurveStyle::Dashed
                    },
                })
                .collect(),
            ..Panel::default()
        })
        .collect();
    Ok(StudyResult {
        question: "Under a constant disturbance torque, does the augmented incremental model of the MPC remove the steady-state error, as the paper claims, where a PD outer loop cannot?".to_string(),
        tables: vec![table],
        figures: vec![Figure {
            name: "offset_free".into(),
            panels,
            panel_height: 300,
        }],
        runs,
    })
}
