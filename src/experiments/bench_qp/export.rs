//! `--export DIR`: each case's QPs as NumPy files, for any other solver.
//!
//! `DIR/h{h}_p{p}_m{m}/` holds `P.npy` (n_var × n_var) and `Omega.npy`
//! (n_rows × n_var), constant; per replayed sample (rows, in order)
//! `q.npy` (steps × n_var), `omega.npy` (steps × n_rows), `theta.npy`
//! (steps × n_var, the reference solver's solutions), the recorded
//! `x.npy` (steps × 3n for an arm of n joints, x̂(k|k) = [Δe; Δė; e]) and
//! `u_prev.npy` (steps × n) they were formed from, `step_us_<solver>.npy` (each solver's
//! measured step times [µs]), and `index.json` describing all of it.
//!
//! A torque-aware case ([`write_torque_case`]) writes the same files, the
//! QPs being the reference controller's as it ran, plus
//! `Omega_torque.npy` (steps × n_torque × n_var): the torque rows of Ω,
//! which change every sample. `Omega.npy` holds them as of the first
//! sample; for sample k, rows `torque_rows.first_row ..` of Ω are
//! `Omega_torque[k]` (index.json's `torque_rows`).

use std::path::Path;

use serde_json::json;

use super::plan::BenchCase;
use super::replay::{QpFormer, SolverRun};
use super::report::micros;
use super::sequence::QpSequence;
use super::sequence::RecordedQps;
use super::solve_only::SolveOnlyRun;
use super::torque_replay::{self, TorqueSequence};
use crate::control::{
    ConstraintBlock, MpcConstraints, MpcTuning, OuterLoop, TorqueBlock, TorqueConstraints,
};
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

fn row_major(m: &faer::Mat<f64>) -> Vec<f64> {
    let mut v = Vec::with_capacity(m.nrows() * m.ncols());
    for r in 0..m.nrows() {
        for c in 0..m.ncols() {
            v.push(m[(r, c)]);
        }
    }
    v
}

fn u64s(n: usize) -> u64 {
    n as u64
}

/// `P.npy` (the Hessian) and `Omega.npy` (the constraint matrix, the
/// torque-aware rows as at set-up) of an export.
fn write_constant_matrices(
    dir: &Path,
    hessian: &faer::Mat<f64>,
    constraints: &faer::Mat<f64>,
) -> std::io::Result<()> {
    let (n_var, n_rows) = (hessian.ncols(), constraints.nrows());
    write_f64(
        &dir.join("P.npy"),
        &[u64s(n_var), u64s(n_var)],
        &row_major(hessian),
    )?;
    write_f64(
        &dir.join("Omega.npy"),
        &[u64s(n_rows), u64s(n_var)],
        &row_major(constraints),
    )
}

/// The base controller's row blocks and slack columns, for index.json.
fn base_layout(cons: &MpcConstraints) -> (Vec<serde_json::Value>, Vec<serde_json::Value>) {
    let blocks: Vec<_> = ConstraintBlock::ALL
        .iter()
        .map(|&b| {
            let r = cons.block_rows(b);
            let (name, meaning) = block_name(b);
            json!({"block": name, "first_row": r.start, "rows": r.len(), "meaning": meaning})
        })
        .collect();
    let n = cons.joints();
    let slacks = slack_columns(
        n,
        |j, upper| cons.slack_column(j, upper),
        ("z_max", "z_min"),
    );
    (blocks, slacks)
}

/// The slack columns of one kind of soft bound as index.json lists them:
/// upper bounds first, joint by joint; `names` are the (upper, lower)
/// bounds' names.
fn slack_columns(
    n: usize,
    column: impl Fn(usize, bool) -> Option<usize>,
    names: (&str, &str),
) -> Vec<serde_json::Value> {
    let mut slacks = Vec::new();
    for upper in [true, false] {
        for j in 0..n {
            if let Some(col) = column(j, upper) {
                slacks.push(json!({
                    "column": col,
                    "joint": j + 1,
                    "bound": if upper { names.0 } else { names.1 },
                }));
            }
        }
    }
    slacks
}

/// `step_us_<solver>.npy` of every run, and their descriptions.
fn write_step_times(
    dir: &Path,
    runs: &[&SolverRun],
) -> std::io::Result<serde_json::Map<String, serde_json::Value>> {
    let mut timing_files = serde_json::Map::new();
    for run in runs {
        let name = format!("step_us_{}.npy", run.name());
        let t: Vec<f64> = run.step_times.iter().map(micros).collect();
        write_f64(&dir.join(&name), &[t.len() as u64], &t)?;
        let what = match &run.skipped {
            Some(why) => format!(
                "{} steps only (the warm-up): skipped, {why}",
                run.step_times.len()
            ),
            None => format!(
                "{} steps, each the intrinsic time: its minimum over {} back-to-back passes \
                 (bench.csv's loop_max_us is the worst step of the loop-like pass)",
                run.step_times.len(),
                run.passes
            ),
        };
        timing_files.insert(name, json!(what));
    }
    Ok(timing_files)
}

/// index.json's `timing_note`: what the step times of the export's files
/// include, so that an external solver timed on them is compared like for
/// like.
pub const TIMING_NOTE: &str = "Each step_us_<solver> file times the controller's step with \
that solver (only the solvers --solver named have one). step_us_active-set, when the active-set \
solver ran, is the structured step, not a solve of these dense files: it forms q and never forms the whole ω; ω's rows are evaluated \
lazily, only those the solver asks for (the u and Δu rows directly, the output rows through \
closed-form and quadratic-tail searches that find a joint's most violated row without scanning \
its p rows), and Ω's structure is used throughout. An external solver handed P, Omega, q and \
omega does more work for the same answer: compare it with step_us_active-set-dense \
(bench-qp --dense), the same active-set solver on exactly these arrays (Ω one unstructured \
block, ω a vector formed before the timer starts), timed on the solve alone. Every step_us \
file is the intrinsic time (each sample's minimum over the timed passes, hot caches); \
bench.csv's loop_max_us is the loop-like worst case.";

/// [`TIMING_NOTE`] for a torque-aware export.
pub const TORQUE_TIMING_NOTE: &str = "step_us_<solver> is the torque-aware controller's whole \
step from the recorded measurement (Kalman filter, M and N along the control horizon, the torque \
rows rewritten in the solver, q, the lazily evaluated ω rows, the coupled solve, the computed \
torque), not a solve of these files: an external solver timed on them does less of the \
controller's work and uses none of Ω's structure. Every step_us file is the intrinsic time \
(each sample's minimum over the timed passes, hot caches); bench.csv's loop_max_us is the \
loop-like worst case. solve_us_<solver> is the like-for-like figure: that solver's solve-only \
replay of these files (per sample Omega_torque[k] handed over as the rows that changed, then a \
solve warm-started from the previous sample; timed on the row update and the solve alone, \
minimum over the same passes), to set beside an external solver's own solve time on them \
(experiments/daqp_head_to_head.py does so for DAQP).";

/// `solve_us_<solver>.npy` of every solve-only replay, and their
/// descriptions.
fn write_solve_times(
    dir: &Path,
    runs: &[&SolveOnlyRun],
) -> std::io::Result<serde_json::Map<String, serde_json::Value>> {
    let mut files = serde_json::Map::new();
    for run in runs {
        let name = format!("solve_us_{}.npy", run.solver.as_str());
        let t: Vec<f64> = run.times.iter().map(micros).collect();
        write_f64(&dir.join(&name), &[t.len() as u64], &t)?;
        files.insert(
            name,
            json!(format!(
                "{} samples of these files (P, Omega with Omega_torque[k], q[k], omega[k]) solved \
                 in order by {}: per sample its rows updated and a solve warm-started from the \
                 previous sample (the first cold); the time is that update and solve alone \
                 (the arrays laid out before the timer), each sample's minimum over {} passes",
                run.times.len(),
                run.solver.as_str(),
                run.passes
            )),
        );
    }
    Ok(files)
}

/// index.json's `tuning` entry.
fn tuning_json(t: &MpcTuning) -> serde_json::Value {
    json!({
        "h": t.h, "p": t.p, "m": t.m,
        "ywt": t.ywt, "uwt": t.uwt,
        "cost": "Σ_i ‖z(k+i) − T(k+i)‖²_Q + Σ_i ‖Δu(k+i)‖²_R, Q = diag(ywt), R = diag(uwt), T = 0; QP form P = 2H, q = −ϑ (constant dropped)",
    })
}

/// index.json's `bounds` entry.
fn bounds_json(cons: &MpcConstraints) -> serde_json::Value {
    let spec = cons.spec();
    let penalty = cons.penalty();
    json!({
        "u_min": spec.u_min, "u_max": spec.u_max, "du_max": spec.du_max,
        "z_min": spec.z_min, "z_max": spec.z_max,
        "output": if penalty.is_some() { "soft" } else { "hard" },
        "penalty": penalty.map(|p| json!({"linear_rho1": p.linear, "quadratic_rho2": p.quadratic})),
        "units": "u, Δu in rad/s² (outer-loop acceleration), z in rad",
    })
}

fn slack_note(cons: &MpcConstraints) -> String {
    let n_moves = cons.n_moves();
    let n = n_moves / cons.m().max(1);
    if cons.penalty().is_some() {
        format!(
            "soft output constraints: this is the QP the solver actually solves, with one \
             slack per joint and direction after the {n}m = {n_moves} moves, so the leading \
             {n_moves} × {n_moves} block of P is 2H (H = ΘᵀQΘ + R), the slack block is \
             2ρ₂ I and q's slack part is ρ₁"
        )
    } else {
        "hard output constraints: no slack variables, P = 2H".to_string()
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
    write_constant_matrices(dir, &data.hessian, &data.constraints)?;

    // Layout for index.json, before `former` is borrowed mutably.
    let (blocks, slacks) = base_layout(cons);
    let n_moves = cons.n_moves();
    let bounds = bounds_json(cons);
    let note = slack_note(cons);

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
    let n = seq.settings.tuning.ywt.len();
    write_f64(&dir.join("x.npy"), &[u64s(steps), u64s(3 * n)], &x)?;
    let u_prev: Vec<f64> = seq
        .samples
        .iter()
        .flat_map(|s| s.u_prev.iter().copied())
        .collect();
    write_f64(&dir.join("u_prev.npy"), &[u64s(steps), u64s(n)], &u_prev)?;
    let timing_files = write_step_times(dir, runs)?;

    let t = &seq.settings.tuning;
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
            "x.npy": format!("the controller's state estimate x̂(k|k) = [Δe; Δė; e] per sample, {steps} × {}", 3 * n),
            "u_prev.npy": format!("u(k−1) per sample [rad/s²], {steps} × {n}"),
            "step_us": timing_files,
        },
        "reference_solver": reference.solver.as_str(),
        "timing_note": TIMING_NOTE,
        "variables": {
            "moves": format!(
                "θ[{n}i + j] = Δu_j(k+i) [rad/s²], i = 0..{} (move), j = 0..{} (joint j+1); columns 0..{}",
                t.m - 1, n - 1, n_moves
            ),
            "slacks": slacks,
            "slack_note": note,
        },
        "rows": blocks,
        "row_order": "blocks in the order listed; inside a block time-major (step or move index), joint fastest, over the joints whose bound is finite",
        "predictions": format!("z(k+i) = row {n}(i−1) + j of Z = Ψx + ΘΔU, the joint tracking error e = q_d − q [rad]"),
        "tuning": tuning_json(t),
        "bounds": bounds,
    });
    let text = serde_json::to_string_pretty(&index).map_err(std::io::Error::other)?;
    std::fs::write(dir.join("index.json"), text + "\n")
}

fn torque_block_name(b: TorqueBlock) -> (&'static str, &'static str) {
    match b {
        TorqueBlock::Upper => (
            "tau_up",
            "τ_j(k+i) − s_up_j ≤ τ_max_j, i = 0..m_τ−1, with τ(k+i) = M_i (q̈_d(k+i) − u(k+i)) + N_i: \
             the row is −[M_i]_j Σ_{l≤i} Δu(k+l) − s_up_j ≤ τ_max_j − [M_i (q̈_d(k+i) − u(k−1)) + N_i]_j \
             (no slack term when hard)",
        ),
        TorqueBlock::Lower => (
            "tau_lo",
            "−τ_j(k+i) − s_lo_j ≤ −τ_min_j, i = 0..m_τ−1: the row is \
             [M_i]_j Σ_{l≤i} Δu(k+l) − s_lo_j ≤ −τ_min_j + [M_i (q̈_d(k+i) − u(k−1)) + N_i]_j \
             (no slack term when hard)",
        ),
        TorqueBlock::Slack => (
            "tau_slack",
            "−s ≤ 0, one row per torque slack, in torque-slack order",
        ),
    }
}

/// The torque rows' blocks (after the base ones) and slack columns.
fn torque_layout(
    tc: &TorqueConstraints,
    n_rows: usize,
) -> (Vec<serde_json::Value>, Vec<serde_json::Value>) {
    let mut blocks = Vec::new();
    for b in [TorqueBlock::Upper, TorqueBlock::Lower, TorqueBlock::Slack] {
        let rows: Vec<usize> = (tc.n_base_rows()..n_rows)
            .filter(|&r| tc.block_of(r) == b)
            .collect();
        let (name, meaning) = torque_block_name(b);
        let first = rows.first().copied().unwrap_or(n_rows);
        blocks.push(
            json!({"block": name, "first_row": first, "rows": rows.len(), "meaning": meaning}),
        );
    }
    let n = tc.limits().torque_max.len();
    let slacks = slack_columns(
        n,
        |j, upper| tc.slack_column(j, upper),
        ("tau_max", "tau_min"),
    );
    (blocks, slacks)
}

/// Writes one torque-aware case's export into `dir` (which must exist):
/// the QPs `recorded` (the reference controller's, as it ran), their
/// layout (from a controller of the reference's settings,
/// [`torque_replay::reference_loop`]), the reference's θ, every run's step
/// times.
pub fn write_torque_case(
    dir: &Path,
    case: &BenchCase,
    seq: &TorqueSequence,
    recorded: &RecordedQps,
    reference: &SolverRun,
    runs: &[&SolverRun],
    solve_only: &[&SolveOnlyRun],
) -> std::io::Result<()> {
    let control = torque_replay::reference_loop(seq).map_err(std::io::Error::other)?;
    let OuterLoop::Mpc(mpc) = control.outer() else {
        return Err(std::io::Error::other("the outer loop is not the MPC"));
    };
    let base = mpc.constraints();
    let torque = mpc
        .torque_constraints()
        .ok_or_else(|| std::io::Error::other("no torque rows in a torque-aware configuration"))?;
    let (n_var, n_rows) = (recorded.n_var(), recorded.n_rows());
    let steps = recorded.steps();
    let dyn_rows = recorded.dynamic_rows.clone();
    write_constant_matrices(dir, &recorded.hessian, &recorded.constraints)?;
    write_f64(
        &dir.join("Omega_torque.npy"),
        &[u64s(steps), u64s(dyn_rows.len()), u64s(n_var)],
        &recorded.rows,
    )?;
    write_f64(&dir.join("q.npy"), &[u64s(steps), u64s(n_var)], &recorded.q)?;
    write_f64(
        &dir.join("omega.npy"),
        &[u64s(steps), u64s(n_rows)],
        &recorded.omega,
    )?;
    write_f64(
        &dir.join("theta.npy"),
        &[u64s(steps), u64s(n_var)],
        &reference.theta,
    )?;
    let n = torque.limits().torque_max.len();
    write_f64(&dir.join("x.npy"), &[u64s(steps), u64s(3 * n)], &recorded.x)?;
    write_f64(
        &dir.join("u_prev.npy"),
        &[u64s(steps), u64s(n)],
        &recorded.u_prev,
    )?;
    let timing_files = write_step_times(dir, runs)?;
    let solve_files = write_solve_times(dir, solve_only)?;

    let (mut blocks, slacks) = base_layout(base);
    let (torque_blocks, torque_slacks) = torque_layout(torque, n_rows);
    blocks.extend(torque_blocks);
    let t = &mpc.settings().tuning;
    let limits = torque.limits();
    let index = json!({
        "form": "min ½θᵀPθ + qᵀθ s.t. Ωθ ≤ ω",
        "case": {"h": case.h, "p": case.p, "m": case.m},
        "torque_aware": true,
        "n_var": n_var,
        "n_rows": n_rows,
        "steps": steps,
        "first_sample": seq.first_sample,
        "run_samples": seq.run_samples,
        "files": {
            "P.npy": format!("P, {n_var} × {n_var}, symmetric positive definite, the same every sample"),
            "Omega.npy": format!(
                "Ω, {n_rows} × {n_var}: rows {}..{} (the torque rows) as of the first sample, the others the same every sample",
                dyn_rows.start, dyn_rows.end
            ),
            "Omega_torque.npy": format!(
                "the torque rows of Ω per sample, {steps} × {} × {n_var}: for sample k, rows {}..{} of Ω are Omega_torque[k]",
                dyn_rows.len(), dyn_rows.start, dyn_rows.end
            ),
            "q.npy": format!("q per sample, {steps} × {n_var}"),
            "omega.npy": format!("ω per sample, {steps} × {n_rows}"),
            "theta.npy": format!("the reference solver's θ per sample, {steps} × {n_var}"),
            "x.npy": format!("the reference controller's state estimate x̂(k|k) = [Δe; Δė; e] per sample, {steps} × {}", 3 * n),
            "u_prev.npy": format!("u(k−1) per sample [rad/s²], {steps} × {n}"),
            "step_us": timing_files,
            "solve_us": solve_files,
        },
        "torque_rows": {
            "first_row": dyn_rows.start,
            "rows": dyn_rows.len(),
            "source": "Omega_torque.npy",
            "note": "M_i and N_i (inertia and nonlinear torques) are evaluated per sample along the controller's predicted trajectory or at the held state, so these rows and their ω change every sample; q also carries the feasibility feed-forward when it is on",
        },
        "history_note": "each sample's QP is the reference controller's (Clarabel at the torque tolerance) as it ran the recorded measurements: the torque rows depend on its previous solutions, so another solver's controller poses slightly different QPs; these are the reference's, and theta.npy solves them",
        "reference_solver": reference.solver.as_str(),
        "timing_note": TORQUE_TIMING_NOTE,
        "timing_passes": solve_only.first().map(|r| r.passes),
        "variables": {
            "moves": format!(
                "θ[{n}i + j] = Δu_j(k+i) [rad/s²], i = 0..{} (move), j = 0..{} (joint j+1); columns 0..{}",
                t.m - 1, n - 1, base.n_moves()
            ),
            "slacks": slacks,
            "slack_note": slack_note(base),
            "torque_slacks": torque_slacks,
            "torque_slack_note": match torque.penalty() {
                Some(_) => format!(
                    "soft torque rows: one slack per joint and direction with a finite limit, columns {}..{n_var}, after the base variables; their block of P is 2ρ₂ I and q's part ρ₁",
                    torque.n_base_var()
                ),
                None => "hard torque rows: no torque slacks".to_string(),
            },
        },
        "rows": blocks,
        "row_order": "blocks in the order listed; inside a block time-major (step or move index), joint fastest, over the joints whose bound is finite",
        "predictions": format!("z(k+i) = row {n}(i−1) + j of Z = Ψx + ΘΔU, the joint tracking error e = q_d − q [rad]"),
        "tuning": tuning_json(t),
        "bounds": bounds_json(base),
        "torque": {
            "torque_max": limits.torque_max,
            "torque_min": limits.torque_min,
            "penalty": torque.penalty().map(|p| json!({"linear_rho1": p.linear, "quadratic_rho2": p.quadratic})),
            "units": "N·m, joint side",
        },
    });
    let text = serde_json::to_string_pretty(&index).map_err(std::io::Error::other)?;
    std::fs::write(dir.join("index.json"), text + "\n")
}
