//! Study `robustness`: PD, PID, LQR, the paper's MPC and the robust MPC (the
//! base configuration, `experiments/robust.toml`) on every plant of the lab
//! scenario set (`experiments/scenarios/lab.toml`). The classical loops and
//! the paper's MPC keep their documented gains and the law as written
//! (friction compensated at the estimated velocity); only the robust MPC has
//! the base configuration's controller. Every run uses the base's period,
//! duration and reference.

use std::path::Path;

use super::{overall_max, run_variants, sig3, Figure, StudyError, StudyResult, Table, VariantRun};
use crate::assembly::load_reference;
use crate::config::{Config, MpcConfig, OuterKind};
use crate::experiments::scenarios::{max_abs_error_from, ScenarioSet, SETTLE_AFTER};
use crate::plot::study_plots::{Curve, CurveStyle, Panel, Scale};

/// The scenario set the study runs on.
pub const LAB_SCENARIOS: &str = "experiments/scenarios/lab.toml";

/// The acceptance bounds of the robust tuning at h = 10 ms [rad]: RMS error
/// of every joint, and |e| once settled.
pub const BOUNDS: (f64, f64) = (3e-3, 2e-3);

/// The controllers compared, by label.
pub const CONTROLLERS: [&str; 5] = ["pd", "pid", "lqr", "paper-mpc", "robust-mpc"];

/// The controller `label` on the base configuration's run settings.
fn controller(base: &Config, label: &str) -> Config {
    let mut c = base.clone();
    let written = Config::default();
    match label {
        "robust-mpc" => return c,
        "paper-mpc" => {
            c.controller.outer = OuterKind::Mpc;
            c.mpc = MpcConfig::default();
        }
        "pd" => c.controller.outer = OuterKind::Pd,
        "pid" => c.controller.outer = OuterKind::Pid,
        _ => c.controller.outer = OuterKind::Lqr,
    }
    c.model = written.model;
    c
}

fn worst(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, f64::max)
}

/// Runs the study on `base` over the scenarios of `scenarios`.
pub fn study(base: &Config, scenarios: &Path) -> Result<StudyResult, StudyError> {
    let set = ScenarioSet::load(scenarios).map_err(|e| StudyError::Unsuitable {
        origin: scenarios.display().to_string(),
        reason: e.to_string(),
    })?;
    set.check_against(base)
        .map_err(|e| StudyError::Unsuitable {
            origin: scenarios.display().to_string(),
            reason: e.to_string(),
        })?;
    if base.controller.outer != OuterKind::Mpc {
        return Err(StudyError::Unsuitable {
            origin: "base configuration".into(),
            reason: "the robust controller must be an MPC (controller.outer = \"mpc\")".into(),
        });
    }
    let mut variants = Vec::new();
    for label in CONTROLLERS {
        let c = controller(base, label);
        for s in &set.scenarios {
            let applied = s.apply(&c)?;
            variants.push((format!("{label}-{}", s.name), applied));
        }
    }
    let runs = run_variants(variants)?;
    let n = set.scenarios.len();
    let run = |k: usize, i: usize| -> &VariantRun { &runs[k * n + i] };
    // Every variant runs the base's reference (a scenario changes only the
    // plant), so the settled window is the same for all.
    let settle_from = load_reference(base)?.end_time() + SETTLE_AFTER;
    let settled = |r: &VariantRun| max_abs_error_from(&r.record, settle_from);

    let mut header = vec!["scenario".to_string()];
    header.extend(
        CONTROLLERS
            .iter()
            .map(|c| format!("{c}: worst RMS e / settled max |e| [mrad]")),
    );
    let header_refs: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut table = Table::new(
        "robustness",
        "Worst joint's RMS error and the largest |e| from 2 s after the last setpoint, per plant",
        &header_refs,
    );
    for (i, s) in set.scenarios.iter().enumerate() {
        let mut row = vec![s.name.clone()];
        for k in 0..CONTROLLERS.len() {
            let r = run(k, i);
            row.push(if r.record.diverged_at.is_some() {
                "diverged".to_string()
            } else {
                format!(
                    "{} / {}",
                    sig3(worst(&r.summary.rms_error) * 1e3),
                    sig3(settled(r) * 1e3)
                )
            });
        }
        table.push(row);
    }
    let mut summary = Table::new(
        "robustness_summary",
        "Over the whole set: the worst scenario, and the scenarios within RMS ≤ 3 mrad and settled |e| ≤ 2 mrad",
        &[
            "controller",
            "worst RMS e [mrad]",
            "worst settled |e| [mrad]",
            "worst max |e| [mrad]",
            "scenarios within the bounds",
            "outside",
        ],
    );
    for (k, label) in CONTROLLERS.iter().enumerate() {
        let rs: Vec<&VariantRun> = (0..n).map(|i| run(k, i)).collect();
        let w_rms = rs
            .iter()
            .map(|r| worst(&r.summary.rms_error))
            .fold(0.0, f64::max);
        let w_set = rs.iter().map(|r| settled(r)).fold(0.0, f64::max);
        let w_max = rs
            .iter()
            .map(|r| overall_max(&r.summary))
            .fold(0.0, f64::max);
        let outside: Vec<String> = rs
            .iter()
            .zip(&set.scenarios)
            .filter(|(r, _)| {
                r.record.diverged_at.is_some()
                    || worst(&r.summary.rms_error) > BOUNDS.0
                    || settled(r).is_nan()
                    || settled(r) > BOUNDS.1
            })
            .map(|(_, s)| s.name.clone())
            .collect();
        summary.push(vec![
            label.to_string(),
            sig3(w_rms * 1e3),
            sig3(w_set * 1e3),
            sig3(w_max * 1e3),
            format!("{} of {n}", n - outside.len()),
            if outside.is_empty() {
                "–".to_string()
            } else {
                outside.join(", ")
            },
        ]);
    }

    let curves = |metric: &dyn Fn(&VariantRun) -> f64| -> Vec<Curve> {
        CONTROLLERS
            .iter()
            .enumerate()
            .map(|(k, label)| Curve {
                label: label.to_string(),
                points: (0..n)
                    .map(|i| (i as f64, metric(run(k, i)) * 1e3))
                    .collect(),
                colour: k,
                style: CurveStyle::Markers,
            })
            .collect()
    };
    let x_label = "plant (scenario)".to_string();
    let plants = Scale::Categories(set.scenarios.iter().map(|s| s.name.clone()).collect());
    let figure = Figure {
        name: "robustness".into(),
        panels: vec![
            Panel {
                title: "Worst joint's RMS tracking error per plant".into(),
                x_label: x_label.clone(),
                y_label: "RMS e [mrad]".into(),
                curves: curves(&|r| worst(&r.summary.rms_error)),
                x_scale: plants.clone(),
                ..Panel::default()
            },
            Panel {
                title: "Largest |e| from 2 s after the last setpoint".into(),
                x_label,
                y_label: "settled max |e| [mrad]".into(),
                curves: curves(&|r| settled(r)),
                x_scale: plants,
                ..Panel::default()
            },
        ],
        panel_height: 420,
    };
    Ok(StudyResult {
        question: format!(
            "Which controllers hold the arm on the plants a real PUMA 560 may be? PD, PID, LQR \
             and the paper's MPC against the robust MPC of the base configuration, on the {n} \
             plants of `{}`.",
            scenarios.display()
        ),
        tables: vec![summary, table],
        figures: vec![figure],
        runs,
    })
}
