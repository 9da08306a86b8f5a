//! Study `torque-limits`: on a reference that asks for more torque than the
//! arm has, (a) the paper's controller without a limit, (b) the same with the
//! amplifier clipping τ after the fact (`[saturation]`), (c) the torque-aware
//! MPC (`[torque]`), plus ablations of (c) and the three at the paper's move
//! weights.
//!
//! The base configuration is (c): `[torque] enabled = true` with limits
//! symmetric about zero (they are also the clipping limits of (b)). (a) and
//! (b) turn the torque rows off; (a) and (c) run without saturation, so the
//! torque recorded in (c)'s `trajectory.csv` is the one its controller
//! commanded, and the check that it stays within the limits means something.

use super::{
    error_curve, joint_range, joints_mrad, overall_max, overall_rms, run_variants, runs_joints,
    sig3, Figure, StudyError, StudyResult, Table, VariantRun,
};
use crate::config::Config;
use crate::control::torque::TorqueLinearisation;
use crate::plot::study_plots::{Curve, CurveStyle, Panel};
use crate::sim::record::TimeStats;

/// The paper's move weights (Section 3.4).
const PAPER_UWT: [f64; 6] = [60.0, 60.0, 60.0, 65.0, 60.0, 60.0];

/// A torque beyond its limit by more than this counts as exceeding it
/// [N·m]: the active-set solver's primal tolerance (1e-9) times the rows'
/// scale, with a wide margin for the rounding of M(q)(q̈_d − u) + N.
pub const TORQUE_TOLERANCE: f64 = 1e-6;

/// The variants, in table order: (label, description, edit of the base).
fn variants(base: &Config) -> Vec<(String, String, Config)> {
    let mut out = Vec::new();
    let mut push = |label: &str, what: &str, edit: &dyn Fn(&mut Config)| {
        let mut c = base.clone();
        edit(&mut c);
        out.push((label.to_string(), what.to_string(), c));
    };
    let tau_max = base.torque.torque_max;
    let a = |c: &mut Config| {
        c.torque.enabled = false;
        c.saturation.enabled = false;
    };
    let b = move |c: &mut Config| {
        c.torque.enabled = false;
        c.saturation.enabled = true;
        c.saturation.tau_max = tau_max;
    };
    let cc = |c: &mut Config| {
        c.torque.enabled = true;
        c.saturation.enabled = false;
    };
    push("a-no-limit", "(a) no torque limit (the paper)", &a);
    push("b-clipped", "(b) τ clipped after the fact", &b);
    push("c-torque-aware", "(c) torque-aware MPC", &cc);
    push(
        "c-held-state",
        "(c) with M, N held at the current state",
        &|c| {
            cc(c);
            c.torque.linearisation = TorqueLinearisation::HeldState;
        },
    );
    push(
        "c-no-feedforward",
        "(c) without the feasibility feed-forward",
        &|c| {
            cc(c);
            c.torque.feasibility_feedforward = false;
        },
    );
    push("c-all-moves", "(c) with torque rows on all m moves", &|c| {
        cc(c);
        c.torque.moves = Some(c.mpc.m);
    });
    for (label, what, f) in [
        (
            "a-paper-uwt",
            "(a) at the paper's uwt",
            &a as &dyn Fn(&mut Config),
        ),
        ("b-paper-uwt", "(b) at the paper's uwt", &b),
        ("c-paper-uwt", "(c) at the paper's uwt", &cc),
    ] {
        push(label, what, &|c| {
            f(c);
            c.mpc.uwt = PAPER_UWT.into();
        });
    }
    out
}

/// Per-run torque figures against the limits.
struct TorqueStats {
    /// max over samples and joints of |τ_j| / limit_j.
    peak_ratio: f64,
    /// Samples where some |τ_j| exceeds its limit by more than
    /// [`TORQUE_TOLERANCE`].
    over: usize,
}

fn torque_stats(run: &VariantRun, lo: &[f64], hi: &[f64]) -> TorqueStats {
    let mut peak_ratio: f64 = 0.0;
    let mut over = 0;
    for s in &run.record.samples {
        let mut exceeded = false;
        for j in 0..s.tau.len() {
            let t = s.tau[j];
            let limit = if t >= 0.0 { hi[j] } else { -lo[j] };
            peak_ratio = peak_ratio.max(t.abs() / limit);
            exceeded |= t > hi[j] + TORQUE_TOLERANCE || t < lo[j] - TORQUE_TOLERANCE;
        }
        over += usize::from(exceeded);
    }
    TorqueStats { peak_ratio, over }
}

/// Runs the study on base configuration `base` (from `origin`).
pub fn study(base: &Config, origin: &str) -> Result<StudyResult, StudyError> {
    let t = &base.torque;
    if !t.enabled {
        return Err(StudyError::Unsuitable {
            origin: origin.to_string(),
            reason:
                "the torque-limits study takes variant (c) as its base: set [torque] enabled = true"
                    .to_string(),
        });
    }
    if (0..t.torque_max.len())
        .any(|j| t.torque_min[j] != -t.torque_max[j] || !t.torque_max[j].is_finite())
    {
        return Err(StudyError::Unsuitable {
            origin: origin.to_string(),
            reason: "the torque limits must be finite and symmetric (torque_min = −torque_max): they are also the clipping limits of variant (b)".to_string(),
        });
    }
    let (lo, hi) = (t.torque_min, t.torque_max);
    let vars = variants(base);
    let descriptions: Vec<String> = vars.iter().map(|v| v.1.clone()).collect();
    let runs = run_variants(vars.into_iter().map(|(l, _, c)| (l, c)).collect())?;

    let n = runs_joints(&runs);
    let mut table = Table::new(
        "torque_limits",
        "Tracking and torque on the aggressive reference",
        &[
            "variant",
            "RMS e [mrad]",
            &format!("RMS {} [mrad]", joint_range("e", n, "")),
            "max |e| [mrad]",
            "max |τ|/τ_max",
            "samples over the limit",
            "samples with a torque row active",
            "QP median / p99 [µs]",
            "step median / p99 [µs]",
        ],
    );
    for (run, what) in runs.iter().zip(&descriptions) {
        let ts = torque_stats(run, &lo, &hi);
        let steps: Vec<f64> = run.record.samples.iter().map(|s| s.step_us).collect();
        let st = TimeStats::of(&steps);
        let active = run
            .record
            .samples
            .iter()
            .filter(|s| s.torque_active > 0)
            .count();
        let s = &run.summary;
        table.push(vec![
            format!("{what} `{}`", run.label),
            sig3(overall_rms(s) * 1e3),
            joints_mrad(&s.rms_error),
            sig3(overall_max(s) * 1e3),
            format!("{:.3}", ts.peak_ratio),
            format!("{} of {}", ts.over, run.record.samples.len()),
            active.to_string(),
            format!("{} / {}", sig3(s.qp_time_us.median), sig3(s.qp_time_us.p99)),
            format!("{} / {}", sig3(st.median), sig3(st.p99)),
        ]);
    }
    table.notes.push(format!(
        "A sample is over the limit when some |τ_j| exceeds τ_max,j = {:?} N·m by more than {TORQUE_TOLERANCE} N·m. Times are wall-clock inside the study's runs (variants in parallel on a shared machine; `puma-mpc bench-qp --config experiments/torque_limits.toml --ref data/steps_aggressive.csv` measures the step properly). The step is the whole controller step; for (c) it includes evaluating M and N along the horizon and rewriting the torque rows.",
        hi
    ));

    // The figure: the two joints whose torque (a) exceeds its limit most.
    let by_label = |l: &str| runs.iter().find(|r| r.label == l).expect("variant ran");
    let (ra, rb, rc) = (
        by_label("a-no-limit"),
        by_label("b-clipped"),
        by_label("c-torque-aware"),
    );
    let mut excess: Vec<(usize, f64)> = (0..ra.record.bounds.joints())
        .map(|j| {
            let peak = ra
                .record
                .samples
                .iter()
                .map(|s| s.tau[j].abs())
                .fold(0.0, f64::max);
            (j, peak / hi[j])
        })
        .collect();
    excess.sort_by(|a, b| b.1.total_cmp(&a.1));
    let joints = [excess[0].0, excess[1].0];
    let names = ["(a) no limit", "(b) clipped", "(c) torque-aware"];
    let mut panels = Vec::new();
    for &j in &joints {
        let mut curves: Vec<Curve> = [ra, rb, rc]
            .iter()
            .zip(names)
            .enumerate()
            .map(|(i, (r, n))| Curve {
                label: n.to_string(),
                points: r.record.samples.iter().map(|s| (s.t, s.tau[j])).collect(),
                colour: i,
                style: CurveStyle::Line,
            })
            .collect();
        let t_end = ra.record.samples.last().map_or(1.0, |s| s.t);
        for (k, limit) in [hi[j], lo[j]].into_iter().enumerate() {
            curves.push(Curve {
                label: if k == 0 {
                    "±τ_max".into()
                } else {
                    String::new()
                },
                points: vec![(0.0, limit), (t_end, limit)],
                colour: 0,
                style: CurveStyle::Limit,
            });
        }
        panels.push(Panel {
            title: format!("joint {} torque", j + 1),
            x_label: "time [s]".into(),
            y_label: format!("τ{} [N·m]", j + 1),
            curves,
            ..Panel::default()
        });
    }
    for &j in &joints {
        panels.push(Panel {
            title: format!("joint {} tracking error", j + 1),
            x_label: "time [s]".into(),
            y_label: format!("e{} [mrad]", j + 1),
            curves: [ra, rb, rc]
                .iter()
                .zip(names)
                .enumerate()
                .map(|(i, (r, n))| Curve {
                    label: n.to_string(),
                    points: error_curve(r, j),
                    colour: i,
                    style: CurveStyle::Line,
                })
                .collect(),
            ..Panel::default()
        });
    }
    Ok(StudyResult {
        question: "When the reference asks for more torque than the PUMA 560 has, is it better to bound the torque inside the predictive controller (c) than to let the amplifier clip it (b)? Variant (a) shows what the reference would need without limits.".to_string(),
        tables: vec![table],
        figures: vec![Figure {
            name: "torque_limits".into(),
            panels,
            panel_height: 260,
        }],
        runs,
    })
}
