//! `--export DIR`: each case's QPs as NumPy files, for any other solver.
//!
//! `DIR/h{h}_p{p}_m{m}/` holds `P.npy` (n_var × n_var) and `Omega.npy`
//! (n_rows × n_var), constant; per replayed sample (rows, in order)
//! `q.npy` (steps × n_var), `omega.npy` (steps × n_rows), `theta.npy`
//! (steps × n_var, the reference solver's solutions), the recorded
//! `x.npy` (steps × 18, x̂(k|k) = [Δe; Δė; e]) and `u_prev.npy`
//! (steps × 6) they were formed from, `step_us_<solver>.npy` (each solver's
//! measured step times [µs]), and `index.json` describing all of it.

use std::path::Path;

use serde_json::json;

use super::plan::BenchCase;
use super::replay::{QpFormer, SolverRun};
use super::report::micros;
use super::sequence::QpSequence;
use crate::control::{ConstraintBlock, N_AUG, N_JOINTS};
use crate::io::npy::write_f64;

fn block_name(b: ConstraintBlock) -> (&'static str, &'static str) {
    match b {
        ConstraintBlock::UUpper => ("u_up", "u_j(k+i) ≤ u_max_j, i = 0..m−1"),
        ConstraintBlock::ULower => ("u_lo", "−u_j(k+i) ≤ −u_min_j, i = 0..m−1"),
        ConstraintBlock::DuUpper => ("du_up", "Δu_j(k+i) ≤ du_max_j, i = 0..m−1"),
        ConstraintBlock::DuLower => ("du_lo", "−Δu_j(k+i) ≤ du_max_j, i = 0..m−1"),
        ConstraintBlock::ZUpper => (
            "z_up",
            "z_j(k+i) − s_up_j ≤ z_max_j, i = 1..p (no slack term when hard)",
        ),
        ConstraintBlock::ZLower => (
            "z_lo",
            "−z_j(k+i) − s_lo_j ≤ −z_min_j, i = 1..p (no slack term when hard)",
        ),
        ConstraintBlock::Slack => ("slack", "−s ≤ 0, one row per slack, in slack order"),
    }
}

/// Writes one case's export into `dir` (which must exist).
pub fn write_case(
    dir: &Path,
    case: &BenchCase,
    seq: &QpSequence,
    reference: &SolverRun,
    runs: &[&SolverRun],
) -> std::io::Result<()> {
    let mut former = QpFormer::new(&seq.settings).map_err(std::io::Error::other)?;
    let cons = former.constraints();
    let data = cons.qp_data();
    let (n_var, n_rows) = (data.n_var(), data.n_rows());
    let steps = seq.samples.len();
    let row_major = |m: &faer::Mat<f64>| -> Vec<f64> {
        let mut v = Vec::with_capacity(m.nrows() * m.ncols());
        for r in 0..m.nrows() {
            for c in 0..m.ncols() {
                v.push(m[(r, c)]);
            }
        }
        v
    };
    let u64s = |n: usize| n as u64;
    write_f64(
        &dir.join("P.npy"),
        &[u64s(n_var), u64s(n_var)],
        &row_major(&data.hessian),
    )?;
    write_f64(
        &dir.join("Omega.npy"),
        &[u64s(n_rows), u64s(n_var)],
        &row_major(&data.constraints),
    )?;

    // Layout for index.json, before `former` is borrowed mutably.
    let blocks: Vec<_> = ConstraintBlock::ALL
        .iter()
        .map(|&b| {
            let r = cons.block_rows(b);
            let (name, meaning) = block_name(b);
            json!({"block": name, "first_row": r.start, "rows": r.len(), "meaning": meaning})
        })
        .collect();
    let mut slacks = Vec::new();
    for upper in [true, false] {
        for j in 0..N_JOINTS {
            if let Some(col) = cons.slack_column(j, upper) {
                slacks.push(json!({
                    "column": col,
                    "joint": j + 1,
                    "bound": if upper { "z_max" } else { "z_min" },
                }));
            }
        }
    }
    let penalty = cons.penalty();
    let n_moves = cons.n_moves();
    let spec = cons.spec().clone();

    let mut q = vec![0.0; steps * n_var];
    let mut omega = vec![0.0; steps * n_rows];
    for (k, s) in seq.samples.iter().enumerate() {
        former.form(
            s,
            &mut q[k * n_var..(k + 1) * n_var],
            &mut omega[k * n_rows..(k + 1) * n_rows],
        );
    }
    write_f64(&dir.join("q.npy"), &[u64s(steps), u64s(n_var)], &q)?;
    drop(q);
    write_f64(&dir.join("omega.npy"), &[u64s(steps), u64s(n_rows)], &omega)?;
    drop(omega);
    write_f64(
        &dir.join("theta.npy"),
        &[u64s(steps), u64s(n_var)],
        &reference.theta,
    )?;
    let x: Vec<f64> = seq
        .samples
        .iter()
        .flat_map(|s| s.x.iter().copied())
        .collect();
    write_f64(&dir.join("x.npy"), &[u64s(steps), N_AUG as u64], &x)?;
    let u_prev: Vec<f64> = seq.samples.iter().flat_map(|s| s.u_prev).collect();
    write_f64(
        &dir.join("u_prev.npy"),
        &[u64s(steps), N_JOINTS as u64],
        &u_prev,
    )?;
    let mut timing_files = serde_json::Map::new();
    for run in runs {
        let name = format!("step_us_{}.npy", run.solver.as_str());
        let t: Vec<f64> = run.step_times.iter().map(micros).collect();
        write_f64(&dir.join(&name), &[t.len() as u64], &t)?;
        let what = match &run.skipped {
            Some(why) => format!(
                "{} steps only (the warm-up): skipped, {why}",
                run.step_times.len()
            ),
            None => format!("{} steps", run.step_times.len()),
        };
        timing_files.insert(name, json!(what));
    }

    let t = &seq.settings.tuning;
    let soft = penalty.is_some();
    let index = json!({
        "form": "min ½θᵀPθ + qᵀθ s.t. Ωθ ≤ ω",
        "case": {"h": case.h, "p": case.p, "m": case.m},
        "n_var": n_var,
        "n_rows": n_rows,
        "steps": steps,
        "first_sample": seq.first_sample,
        "run_samples": seq.run_samples,
        "files": {
            "P.npy": format!("P, {n_var} × {n_var}, symmetric positive definite"),
            "Omega.npy": format!("Ω, {n_rows} × {n_var}"),
            "q.npy": format!("q per sample, {steps} × {n_var}"),
            "omega.npy": format!("ω per sample, {steps} × {n_rows}"),
            "theta.npy": format!("the reference solver's θ per sample, {steps} × {n_var}"),
            "x.npy": format!("the controller's state estimate x̂(k|k) = [Δe; Δė; e] per sample, {steps} × 18"),
            "u_prev.npy": format!("u(k−1) per sample [rad/s²], {steps} × 6"),
            "step_us": timing_files,
        },
        "reference_solver": reference.solver.as_str(),
        "variables": {
            "moves": format!(
                "θ[6i + j] = Δu_j(k+i) [rad/s²], i = 0..{} (move), j = 0..5 (joint j+1); columns 0..{}",
                t.m - 1, n_moves
            ),
            "slacks": slacks,
            "slack_note": if soft {
                format!(
                    "soft output constraints: this is the QP the solver actually solves, with one \
                     slack per joint and direction after the 6m = {n_moves} moves, so the leading \
                     {n_moves} × {n_moves} block of P is 2H (H = ΘᵀQΘ + R), the slack block is \
                     2ρ₂ I and q's slack part is ρ₁"
                )
            } else {
                "hard output constraints: no slack variables, P = 2H".to_string()
            },
        },
        "rows": blocks,
        "row_order": "blocks in the order listed; inside a block time-major (step or move index), joint fastest, over the joints whose bound is finite",
        "predictions": "z(k+i) = row 6(i−1) + j of Z = Ψx + ΘΔU, the joint tracking error e = q_d − q [rad]",
        "tuning": {
            "h": t.h, "p": t.p, "m": t.m,
            "ywt": t.ywt, "uwt": t.uwt,
            "cost": "Σ_i ‖z(k+i) − T(k+i)‖²_Q + Σ_i ‖Δu(k+i)‖²_R, Q = diag(ywt), R = diag(uwt), T = 0; QP form P = 2H, q = −ϑ (constant dropped)",
        },
        "bounds": {
            "u_min": spec.u_min, "u_max": spec.u_max, "du_max": spec.du_max,
            "z_min": spec.z_min, "z_max": spec.z_max,
            "output": if soft { "soft" } else { "hard" },
            "penalty": penalty.map(|p| json!({"linear_rho1": p.linear, "quadratic_rho2": p.quadratic})),
            "units": "u, Δu in rad/s² (outer-loop acceleration), z in rad",
        },
    });
    let text = serde_json::to_string_pretty(&index).map_err(std::io::Error::other)?;
    std::fs::write(dir.join("index.json"), text + "\n")
}
