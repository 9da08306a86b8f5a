//! Study `mismatch`: the controller's model differs from the arm — a payload
//! of 0–5 kg at the flange it does not know of, its inertial parameters
//! scaled by ±20 %, friction it does not model — for the MPC, PD, PID and
//! LQR outer loops on the same reference.

use super::{
    joint_range, joints_mrad, overall_rms, run_variants, runs_joints, sig3, Figure, StudyError,
    StudyResult, Table, VariantRun,
};
use crate::assembly::load_reference;
use crate::config::{Config, EffectiveConfig, FrictionSetting, OuterKind};
use crate::plot::study_plots::{Curve, CurveStyle, Mark, Panel, Scale};
use crate::sim::summarise;

const LOOPS: [OuterKind; 4] = [
    OuterKind::Mpc,
    OuterKind::Pd,
    OuterKind::Pid,
    OuterKind::Lqr,
];
const PAYLOADS: [f64; 6] = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];

/// A model case: label, description, and the edit of the base configuration.
type Scenario = (String, String, Box<dyn Fn(&mut Config)>);

/// The model cases.
fn scenarios() -> Vec<Scenario> {
    let mut out: Vec<Scenario> = Vec::new();
    for m in PAYLOADS {
        out.push((
            format!("payload-{m}kg"),
            if m == 0.0 {
                "matched model".to_string()
            } else {
                format!("{m} kg payload unknown to the controller")
            },
            Box::new(move |c: &mut Config| c.plant.payload_mass = m),
        ));
    }
    for s in [0.8, 1.2] {
        out.push((
            format!("inertia-x{s}"),
            format!("controller's masses and inertias × {s}"),
            Box::new(move |c: &mut Config| c.model.inertia_scale = s),
        ));
    }
    out.push((
        "friction-unmodelled".to_string(),
        "friction not modelled by the controller".to_string(),
        Box::new(|c: &mut Config| c.model.friction = FrictionSetting::None),
    ));
    out
}

/// The window at the end of a run over which a stable loop must have
/// settled [s], and how little its error may still change there [rad].
pub const SETTLE_WINDOW: f64 = 0.5;
/// See [`SETTLE_WINDOW`].
pub const SETTLE_CHANGE: f64 = 1e-3;
/// How long each run goes on past the base configuration's duration, the
/// reference held at its end [s], before the stability check: the paper's
/// MPC corrects over one to two seconds, so the default 2 s settle margin
/// after the last step does not show whether it comes to rest. The table's
/// errors are over the base duration only (the run is causal, so those
/// samples are exactly a run of the base duration).
pub const EXTRA_SETTLE: f64 = 6.0;

/// The largest change of any joint's error over the last [`SETTLE_WINDOW`]
/// s of a run [rad]; `None` if the run was stopped as diverged or is empty.
pub fn tail_change(run: &VariantRun) -> Option<f64> {
    let r = &run.record;
    let last = r.samples.last()?;
    if r.diverged_at.is_some() {
        return None;
    }
    let tail: Vec<_> = r
        .samples
        .iter()
        .filter(|s| s.t >= last.t - SETTLE_WINDOW)
        .collect();
    Some(
        (0..last.e.len())
            .map(|j| {
                let (lo, hi) = tail
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
                        (lo.min(s.e[j]), hi.max(s.e[j]))
                    });
                hi - lo
            })
            .fold(0.0, f64::max),
    )
}

/// Stable: the run was not stopped as diverged, and over its last
/// [`SETTLE_WINDOW`] s every joint's error changes by less than
/// [`SETTLE_CHANGE`]: it has come to rest, possibly at an offset (a PD loop
/// under an unknown payload).
pub fn is_stable(run: &VariantRun) -> bool {
    tail_change(run).is_some_and(|c| c < SETTLE_CHANGE)
}

/// Runs the study on `base` (the paper's tuning).
pub fn study(base: &Config) -> Result<StudyResult, StudyError> {
    let reference = load_reference(base)?;
    let standard = EffectiveConfig::new(base.clone(), reference.end_time(), "mismatch study")?;
    let n_standard = standard.n_samples();
    let extended = standard.duration() + EXTRA_SETTLE;
    let scen = scenarios();
    let mut variants = Vec::new();
    for (label, _, edit) in &scen {
        for outer in LOOPS {
            let mut c = base.clone();
            edit(&mut c);
            c.controller.outer = outer;
            c.run.duration = Some(extended);
            variants.push((format!("{label}-{outer}"), c));
        }
    }
    let mut runs = run_variants(variants)?;
    // Judge stability on the whole run, then keep the base duration.
    let changes: Vec<Option<f64>> = runs.iter().map(tail_change).collect();
    for run in &mut runs {
        run.record.samples.truncate(n_standard);
        if run
            .record
            .diverged_at
            .is_some_and(|t| t >= standard.duration())
        {
            run.record.diverged_at = None;
        }
        run.summary = summarise(&run.record);
    }
    let n = runs_joints(&runs);
    let mut table = Table::new(
        "mismatch",
        "Tracking under model mismatch",
        &[
            "model",
            "outer loop",
            &format!("RMS {} [mrad]", joint_range("e", n, "")),
            &format!("max {} [mrad]", joint_range("|e", n, "|")),
            "RMS e [mrad]",
            "stable",
        ],
    );
    for (i, (_, what, _)) in scen.iter().enumerate() {
        for (l, outer) in LOOPS.iter().enumerate() {
            let run = &runs[i * LOOPS.len() + l];
            let s = &run.summary;
            table.push(vec![
                what.clone(),
                outer.to_string(),
                joints_mrad(&s.rms_error),
                joints_mrad(&s.max_abs_error),
                sig3(overall_rms(s) * 1e3),
                match changes[i * LOOPS.len() + l] {
                    Some(c) if c < SETTLE_CHANGE => "yes".to_string(),
                    Some(c) => format!("no: still moving by {} mrad", sig3(c * 1e3)),
                    None => "no: diverged".to_string(),
                },
            ]);
        }
    }
    table.notes.push(format!(
        "Errors over the base run ({} s). Stable: each run goes on {EXTRA_SETTLE} s longer with the reference held; it is stable if it was not stopped as diverged (|e| < π rad, finite state) and over its last {SETTLE_WINDOW} s every joint's error changed by less than {} mrad (at rest, possibly at an offset); otherwise the table gives the largest change there. The payload is a point mass at the flange origin, in the plant only.",
        sig3(standard.duration()),
        SETTLE_CHANGE * 1e3
    ));

    let n_payload = PAYLOADS.len();
    let curves = |pick: &dyn Fn(usize) -> (f64, usize)| -> Vec<Curve> {
        LOOPS
            .iter()
            .enumerate()
            .map(|(l, outer)| Curve {
                label: outer.to_string(),
                points: (0..n_payload)
                    .map(|i| {
                        let (x, idx) = pick(i);
                        (x, overall_rms(&runs[idx * LOOPS.len() + l].summary) * 1e3)
                    })
                    .collect(),
                colour: l,
                style: CurveStyle::Markers,
            })
            .collect()
    };
    let payload_panel = Panel {
        title: "unknown payload at the flange".into(),
        x_label: "payload [kg]".into(),
        y_label: "RMS e over all joints [mrad]".into(),
        curves: curves(&|i| (PAYLOADS[i], i)),
        // LOOPS: mpc, pd, pid, lqr.
        marks: vec![
            Mark::Crossing {
                curves: (0, 3),
                label: "MPC below LQR from ≈{x} kg".into(),
            },
            Mark::Crossing {
                curves: (0, 1),
                label: "MPC below PD from ≈{x} kg: its integrating model absorbs the load".into(),
            },
        ],
        // Linear: the errors grow about linearly with the mass (the
        // crossings are then the straight lines' between 0 and 1 kg).
        y_scale: Scale::Linear,
        ..Panel::default()
    };
    let other_panel = Panel {
        title: "the controller's model wrong in other ways".into(),
        x_label: "controller's model".into(),
        x_scale: Scale::Categories(
            [
                "matched",
                "masses, inertias ×0.8",
                "masses, inertias ×1.2",
                "friction not modelled",
            ]
            .map(String::from)
            .to_vec(),
        ),
        marks: Vec::new(),
        y_scale: Scale::Auto,
        y_label: "RMS e over all joints [mrad]".into(),
        curves: LOOPS
            .iter()
            .enumerate()
            .map(|(l, outer)| Curve {
                label: outer.to_string(),
                points: [0, n_payload, n_payload + 1, n_payload + 2]
                    .iter()
                    .enumerate()
                    .map(|(x, &idx)| {
                        (
                            x as f64,
                            overall_rms(&runs[idx * LOOPS.len() + l].summary) * 1e3,
                        )
                    })
                    .collect(),
                colour: l,
                style: CurveStyle::Markers,
            })
            .collect(),
    };
    Ok(StudyResult {
        question: "How does predictive computed-torque control degrade when the controller's model is wrong (unknown payload, inertial parameters off by ±20 %, friction not modelled), compared with PD, PID and LQR outer loops on the same inner loop?".to_string(),
        tables: vec![table],
        figures: vec![Figure {
            name: "mismatch".into(),
            panels: vec![payload_panel, other_panel],
            panel_height: 330,
        }],
        runs,
    })
}
