//! The default soft-output penalty is exact (issue 31, item 5): where the
//! hard QP is feasible, the soft QP with the default ρ₁ has zero slack and
//! the hard QP's moves, at the paper's tuning (h = 10 ms, p = 150, m = 6)
//! and with h = 1 ms in it, in both built-in solvers.
//!
//! The state is a joint approaching its output bound fast: e₀ against
//! z_max = 0.05 rad while coasting at ė = 0.7 rad/s (u(k−1) = 0, so one
//! sample ago it was at e₀ − hė with the same rate), other joints at rest.
//! The hard QP can still brake in time, so it is feasible, but only with
//! output multipliers far above what the output weight suggests, because
//! the first move reaches the first predicted error through Θ₁ = h²/2 only.
//! With the former default ρ₁ = 1000·max(ywt)·p = 7.5e6 (both rates, p = 150):
//!
//! | h | e₀ [rad] | max Σλ (hard) | old slack [rad] | old max ‖ΔU − ΔU_hard‖ |
//! |---|---|---|---|---|
//! | 10 ms | 0.035 | 8.0e6 | 1.1e-4 | 0.58 |
//! | 1 ms | 0.035 | 6.0e6 | 0 | 2e-13 |
//! | 1 ms | 0.036 | 1.6e7 | 7.4e-4 | 4.3 |
//!
//! (e₀ = 0.036 rad is the last feasible value on a 1 mrad grid at 1 ms;
//! 0.037 is infeasible.) At 1 ms the horizon stays p = 150 (0.15 s): with
//! fast.toml's p = 1500 and m = 6 the input is held from 6 ms on for 1.5 s,
//! and no held input keeps these states within ±0.05 rad that long — the
//! hard QP is infeasible there and exactness has nothing to say.

use puma_mpc::control::discretise::tracking_error_model;
use puma_mpc::control::{
    AugmentedModel, CondensedPrediction, ConstraintBlock, ConstraintSpec, MpcConstraints,
    MpcTuning, OutputConstraints, ReferencePreview,
};
use puma_mpc::qp::{build_solver, QpSettings, QpStatus, SolverKind};
use puma_mpc::robot::JointVector;

/// The per-(joint, direction) sums of the multipliers of the output rows at
/// the last solution: the dual norm the shared slack's ρ₁ must exceed.
fn output_multiplier_sums(cons: &MpcConstraints, rows: &[usize], lambda: &[f64]) -> Vec<f64> {
    let groups: Vec<_> = cons
        .groups()
        .iter()
        .filter(|g| matches!(g.block, ConstraintBlock::ZUpper | ConstraintBlock::ZLower))
        .collect();
    let mut sums = vec![0.0; groups.len()];
    for (&r, &l) in rows.iter().zip(lambda) {
        for (s, g) in sums.iter_mut().zip(&groups) {
            let off = r.wrapping_sub(g.first_row);
            if r >= g.first_row && off % g.stride == 0 && off / g.stride < g.len {
                *s += l;
            }
        }
    }
    sums
}

#[test]
fn soft_default_penalty_is_exact_at_10_ms_and_1_ms_from_a_fast_approach() {
    let paper = MpcTuning::paper();
    let e_dot = 0.7;
    for (h, e0) in [(0.01, 0.035), (0.001, 0.035), (0.001, 0.036)] {
        let p = paper.p;
        let model = AugmentedModel::from_discrete(&tracking_error_model(h, 6).unwrap());
        let pred = CondensedPrediction::new(&model, p, paper.m, &paper.ywt, &paper.uwt).unwrap();
        let hard = MpcConstraints::new(&pred, &ConstraintSpec::reference(OutputConstraints::Hard))
            .unwrap();
        let soft = MpcConstraints::new(
            &pred,
            &ConstraintSpec::reference(OutputConstraints::Soft(None)),
        )
        .unwrap();
        let rho1 = soft.penalty().unwrap().linear;
        let mut e = JointVector::zeros(6);
        let mut rate = JointVector::zeros(6);
        e[0] = e0;
        rate[0] = e_dot;
        let mut e_prev = e;
        e_prev[0] = e0 - h * e_dot;
        let x = AugmentedModel::state_from_measurement(&e, &rate, &e_prev, &rate);
        let u_prev = JointVector::zeros(6);
        let nu = hard.n_moves();
        let mut vartheta = vec![0.0; nu];
        pred.vartheta_into(&x, &ReferencePreview::Zero, &mut vartheta);
        let q_hard: Vec<f64> = vartheta.iter().map(|v| -v).collect();
        let mut q_soft = vec![0.0; soft.n_var()];
        soft.fill_slack_linear_term(&mut q_soft);
        q_soft[..nu].copy_from_slice(&q_hard);

        for kind in [SolverKind::ActiveSet, SolverKind::Clarabel] {
            let settings = QpSettings::default();
            let mut hs = build_solver(kind, hard.qp_data(), &settings).unwrap();
            let mut th = vec![0.0; hard.n_var()];
            let info = hs.solve(&q_hard, &hard.rhs(&x, &u_prev), false, &mut th);
            assert_eq!(info.status, QpStatus::Optimal, "h {h} {kind:?}: hard QP");
            let sums = output_multiplier_sums(&hard, hs.active_rows(), hs.active_multipliers());
            let worst = sums.iter().copied().fold(0.0, f64::max);

            let mut ss = build_solver(kind, soft.qp_data(), &settings).unwrap();
            let mut ts = vec![0.0; soft.n_var()];
            let info = ss.solve(&q_soft, &soft.rhs(&x, &u_prev), false, &mut ts);
            assert_eq!(info.status, QpStatus::Optimal, "h {h} {kind:?}: soft QP");
            let slack = soft.max_slack(&ts);
            let scale = th.iter().map(|v| v.abs()).fold(1.0, f64::max);
            let dmove = th
                .iter()
                .zip(&ts[..nu])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            eprintln!(
                "h {h} p {p} e₀ {e0} {kind:?}: max Σλ = {worst:.3e}, ρ₁ = {rho1:.3e}, \
                 slack = {slack:.3e} rad, max |ΔU_soft − ΔU_hard| = {dmove:.3e}"
            );
            // The exactness condition of the shared slack (module doc of
            // control::constraints): ρ₁ above the dual norm of its rows.
            assert!(
                worst < rho1,
                "h {h} {kind:?}: Σλ = {worst:e} ≥ ρ₁ = {rho1:e}"
            );
            // Zero slack to 1e-8 rad: the solvers stop at 1e-9 (primal
            // tolerance / gap); the slacks the old default bought here are
            // 1e-4..1e-3 rad, and 0.05 rad is the bound itself.
            assert!(slack <= 1e-8, "h {h} {kind:?}: slack {slack:e} rad");
            // The hard QP's moves to 1e-6 of ‖ΔU‖∞ (the QP acceptance
            // tolerance): with s = 0 the two problems have the same
            // minimiser, and what remains is each solver's stopping error.
            assert!(
                dmove <= 1e-6 * scale,
                "h {h} {kind:?}: moves differ by {dmove:e} (scale {scale})"
            );
        }
    }
}
