//! The active-set solver on closed-loop QP sequences of the controller
//! (tests/common/closed_loop.rs: filtered-step disturbances that drive the
//! output constraints active) at (h, p, m) ∈ {10 ms, 1 ms} × {10, 50, 150,
//! 500, 1500} × {2, 6, 12} (m ≤ p: p = 10 has no m = 12).
//!
//! Every sample: the solve is optimal; when no row but the slacks' `−s ≤ 0`
//! is active, the moves equal the unconstrained oracle (faer Cholesky, to
//! 100·ε·cond(P) relative: different arithmetic on P with cond up to ~1e8 at
//! p = 1500) and the slacks are 0 (1e-12).
//!
//! A sample of QPs from each sequence (the one with the most active output
//! rows, two more with some, one with none) is checked twice:
//! - certificate: the QP re-solved exactly (LU of the KKT matrix, iterative
//!   refinement) with our active set held as equalities is a KKT point of
//!   the whole QP (so the unique minimiser), and θ equals it to 1e-8·|θ|∞;
//! - Clarabel at tolerance 1e-12, polished on its own active set when that
//!   is a KKT point: θ agrees to 1e-6·max(1, |θ|∞). Polishing is needed at
//!   the longest horizons, where q reaches 1e10 and the exact-penalty
//!   multipliers ρ₁ = 1000·ywt·p: at h = 10 ms, p = 1500 Clarabel's raw θ at
//!   tolerances 1e-10…1e-13 spreads by 5e-6–1.3e-5 (|θ|∞ ≈ 6–10) while the
//!   certified minimiser and ours agree to 1e-8. Where neither Clarabel's θ
//!   nor any polish of its active set resolves the QP to 1e-6 (it mixes
//!   nearly parallel output rows, or at h = 1 ms has only rows of size h² to
//!   go by), the certificate stands and Clarabel's point must respect the
//!   dual bound of our multipliers (it is no better a point); such QPs are
//!   counted and reported, at most a fifth of those compared.
//!
//! Active sets are not compared with Clarabel's: these QPs are degenerate
//! (bounds met with zero multiplier, non-unique multipliers), where an
//! interior point's classification is a matter of threshold. Whole
//! sequences against Clarabel are `bench-qp`'s job (too slow for CI).

use crate::closed_loop;
use crate::parallel::map_in_parallel;

use puma_mpc::control::{ConstraintBlock, ReferencePreview};
use puma_mpc::qp::{
    ActiveSetSettings, ActiveSetSolver, ClarabelSettings, ClarabelSolver, ConstraintRhs, QpData,
    QpSolver, QpStatus, UnconstrainedSolver,
};

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The minimiser of the QP with the rows `active` held as equalities, by a
/// full-pivoting LU of the KKT matrix (faer) with five steps of iterative
/// refinement; `Some(θ)` only if it is a KKT point of the whole QP (every
/// multiplier ≥ 0, every row satisfied to 1e-9), in which case it is the
/// unique minimiser (P ≻ 0). A certificate independent of how the active
/// set was found.
fn polish_on(data: &QpData, q: &[f64], omega: &[f64], active: &[usize]) -> Option<Vec<f64>> {
    use faer::linalg::solvers::Solve;
    let n = data.n_var();
    let na = active.len();
    let kkt = faer::Mat::<f64>::from_fn(n + na, n + na, |i, j| match (i < n, j < n) {
        (true, true) => data.hessian[(i, j)],
        (true, false) => data.constraints[(active[j - n], i)],
        (false, true) => data.constraints[(active[i - n], j)],
        (false, false) => 0.0,
    });
    let b = faer::Mat::<f64>::from_fn(
        n + na,
        1,
        |i, _| if i < n { -q[i] } else { omega[active[i - n]] },
    );
    let lu = kkt.full_piv_lu();
    let mut x = b.clone();
    lu.solve_in_place(&mut x);
    for _ in 0..5 {
        let mut correction = &b - &kkt * &x;
        lu.solve_in_place(&mut correction);
        x = &x + &correction;
    }
    let theta: Vec<f64> = (0..n).map(|i| x[(i, 0)]).collect();
    // KKT of [P Aᵀ; A 0] gives Pθ + Aᵀν = −q: the multipliers are λ = ν.
    let lambda_max = (0..na).map(|i| x[(n + i, 0)].abs()).fold(1.0, f64::max);
    let dual_ok = (0..na).all(|i| x[(n + i, 0)] >= -1e-9 * lambda_max);
    // Every row's Ωθ in one product (faer's SIMD matrix–vector code: this
    // crate's opt-level 0 copy of it, still far faster than a loop over
    // Ω's elements through its index operator).
    let rows = &data.constraints * x.subrows(0, n);
    let primal_ok = (0..data.n_rows()).all(|r| rows[(r, 0)] - omega[r] <= 1e-9);
    (dual_ok && primal_ok).then_some(theta)
}

/// What one sequence showed: samples with active output rows, QPs compared
/// with Clarabel, the largest |Δθ|∞ polished and raw, the QPs beyond
/// Clarabel's resolution.
type SequenceCheck = (usize, usize, f64, f64, usize);

fn check_sequence(h: f64, p: usize, m: usize) -> SequenceCheck {
    let (mpc, samples) = closed_loop::run(h, p, m);
    let cons = mpc.constraints();
    let data = mpc.qp_data();
    let n = cons.n_var();
    let nu = cons.n_moves();
    assert!(
        samples.iter().all(|s| s.status == QpStatus::Optimal),
        "h {h} p {p} m {m}: a controller solve was not optimal"
    );

    // Replay: a fresh solver, warm-started along the sequence as the
    // controller does, so its solutions are available sample by sample.
    let mut solver = ActiveSetSolver::new(data, ActiveSetSettings::default()).unwrap();
    let oracle = UnconstrainedSolver::new(data).unwrap();
    let eig = data
        .hessian
        .self_adjoint_eigenvalues(faer::Side::Lower)
        .unwrap();
    let cond = eig.iter().fold(0.0_f64, |a, v| a.max(*v))
        / eig.iter().fold(f64::INFINITY, |a, v| a.min(*v));
    // Plus the rounding of the slack's unconstrained value −ρ₁/(2ρ₂), which
    // the active `−s ≤ 0` rows cancel through the same factor as the moves
    // (3.5e5 at h = 1 ms, p = 150 with the default ρ₁ sized from h²/2).
    let pen = cons.penalty().expect("soft output bounds");
    let slack_rounding = f64::EPSILON * pen.linear / (2.0 * pen.quadratic);
    let oracle_tol = (100.0 * f64::EPSILON * cond)
        .max(1e-10)
        .max(1e3 * slack_rounding);
    let mut q = vec![0.0; n];
    cons.fill_slack_linear_term(&mut q);
    let mut vartheta = vec![0.0; nu];
    let mut theta = vec![0.0; n];
    let mut theta_free = vec![0.0; n];
    let is_output = |r: usize| {
        matches!(
            cons.block_of(r),
            ConstraintBlock::ZUpper | ConstraintBlock::ZLower
        )
    };
    let mut per_sample = Vec::with_capacity(samples.len());
    let mut solutions = Vec::with_capacity(samples.len());
    let mut solver_rows: Vec<Vec<usize>> = Vec::with_capacity(samples.len());
    let mut solver_lambdas: Vec<Vec<(usize, f64)>> = Vec::with_capacity(samples.len());
    for (k, s) in samples.iter().enumerate() {
        mpc.prediction()
            .vartheta_into(&s.x, &ReferencePreview::Zero, &mut vartheta);
        for (qi, v) in q.iter_mut().zip(&vartheta) {
            *qi = -v;
        }
        let rhs = cons.rhs(&s.x, &s.u_prev);
        let info = solver.solve(&q, &rhs, k > 0, &mut theta);
        assert_eq!(
            info.status,
            QpStatus::Optimal,
            "h {h} p {p} m {m} sample {k}"
        );
        let active = solver.active_rows();
        let n_out = active.iter().filter(|&&r| is_output(r)).count();
        let only_slacks = active
            .iter()
            .all(|&r| cons.block_of(r) == ConstraintBlock::Slack);
        if only_slacks {
            oracle.minimiser(&q, &mut theta_free);
            let scale = theta_free[..nu].iter().fold(1.0_f64, |a, v| a.max(v.abs()));
            let d = max_abs_diff(&theta[..nu], &theta_free[..nu]);
            // Different arithmetic (a kept, Givens-updated factor against a
            // fresh Cholesky): agreement to a small multiple of ε·cond(P).
            assert!(
                d <= oracle_tol * scale,
                "h {h} p {p} m {m} sample {k}: oracle {d:e} (tolerance {oracle_tol:e})"
            );
            // The slack starts at its unconstrained value −ρ₁/(2ρ₂) and the
            // active `−s ≤ 0` row cancels that: zero to the rounding of that
            // magnitude (5e4 at p = 10 with the default ρ₁), 64 ε of it.
            let slack_tol = (64.0 * slack_rounding).max(64.0 * f64::EPSILON);
            assert!(
                theta[nu..].iter().all(|s| s.abs() <= slack_tol),
                "h {h} p {p} m {m} sample {k}: slack of an inactive bound: {:?} \
                 (tolerance {slack_tol:e})",
                &theta[nu..]
            );
        }
        per_sample.push((k, n_out, only_slacks, q.clone()));
        solutions.push(theta.clone());
        solver_rows.push(solver.active_rows().to_vec());
        solver_lambdas.push(
            solver
                .active_rows()
                .iter()
                .copied()
                .zip(solver.active_multipliers().iter().copied())
                .collect::<Vec<_>>(),
        );
    }

    // The QPs compared with Clarabel.
    let mut chosen: Vec<usize> = Vec::new();
    let mut by_activity: Vec<&(usize, usize, bool, Vec<f64>)> =
        per_sample.iter().filter(|s| s.1 > 0).collect();
    by_activity.sort_by_key(|s| std::cmp::Reverse(s.1));
    chosen.extend(by_activity.iter().take(1).map(|s| s.0));
    let with_active: Vec<usize> = per_sample.iter().filter(|s| s.1 > 0).map(|s| s.0).collect();
    if !with_active.is_empty() {
        chosen.push(with_active[with_active.len() / 3]);
        chosen.push(with_active[2 * with_active.len() / 3]);
    }
    if let Some(s) = per_sample.iter().find(|s| s.2 && s.0 > 0) {
        chosen.push(s.0);
    }
    chosen.sort_unstable();
    chosen.dedup();

    // Tolerance 1e-12, not the default 1e-10: these QPs are degenerate
    // (bounds met with zero multiplier) and their exact-penalty multipliers
    // reach ρ₁ = 1000·ywt·p, so Clarabel's residual infeasibility at 1e-10
    // (~5e-12 on rows with λ ≈ 2.5e6) moves its θ by up to 2e-6 (seen at
    // h = 10 ms, p = 50, m = 12); at 1e-12 it agrees with the active set to
    // 3e-8 there.
    let settings = ClarabelSettings {
        tolerance: 1e-12,
        max_iterations: 500,
        ..ClarabelSettings::default()
    };
    let mut clarabel = ClarabelSolver::new(data, &settings).unwrap();
    let mut clarabel_default = ClarabelSolver::new(data, &ClarabelSettings::default()).unwrap();
    let mut reference = vec![0.0; n];
    let mut worst: f64 = 0.0;
    let mut worst_raw: f64 = 0.0;
    let mut unresolved = 0;
    for &k in &chosen {
        let s = &samples[k];
        let q = &per_sample[k].3;
        let rhs = cons.rhs(&s.x, &s.u_prev);
        let mut omega = vec![0.0; cons.n_rows()];
        rhs.fill(&mut omega);
        let scale = solutions[k].iter().fold(1.0_f64, |a, v| a.max(v.abs()));
        // Certificate: our active set, re-solved exactly, is a KKT point.
        let certified = polish_on(data, q, &omega, &solver_rows[k]).unwrap_or_else(|| {
            panic!("h {h} p {p} m {m} sample {k}: active set fails the KKT check")
        });
        let dc = max_abs_diff(&solutions[k], &certified);
        // 1e-8 of |θ|∞, or the rounding of the slack's unconstrained value
        // −ρ₁/(2ρ₂) that the active `−s ≤ 0` rows cancel (1e6 at h = 1 ms,
        // p = 50 with the default ρ₁ sized from h²/2), 1e3 ε of it.
        let kkt_tol = (1e-8 * scale).max(1e3 * slack_rounding);
        assert!(
            dc < kkt_tol,
            "h {h} p {p} m {m} sample {k}: |θ − θ_KKT|∞ = {dc:e} (tolerance {kkt_tol:e})"
        );
        // Clarabel, polished on its own active set when that gives a KKT
        // point (an interior point's θ is only as exact as its tolerance).
        // At 1e-12 it may stop on a numerical failure (tiny rows at h = 1 ms);
        // then at its default 1e-10.
        let mut info = clarabel.solve(q, &rhs, false, &mut reference);
        if info.status != QpStatus::Optimal {
            info = clarabel_default.solve(q, &rhs, false, &mut reference);
        }
        if info.status != QpStatus::Optimal {
            eprintln!(
                "h {h} p {p} m {m} sample {k}: Clarabel {:?}, certificate only",
                info.status
            );
            unresolved += 1;
            continue;
        }
        // Its classification of nearly active rows depends on thresholds, so
        // the rows with multipliers above a rising fraction of the largest
        // are tried in turn, the first KKT point taken.
        let lambda_max = clarabel
            .active_multipliers()
            .iter()
            .fold(0.0_f64, |a, l| a.max(*l));
        let polished = [0.0, 1e-9, 1e-7, 1e-5, 1e-3].into_iter().find_map(|frac| {
            let rows: Vec<usize> = clarabel
                .active_rows()
                .iter()
                .zip(clarabel.active_multipliers())
                .filter(|(_, &l)| l > frac * lambda_max)
                .map(|(&r, _)| r)
                .collect();
            polish_on(data, q, &omega, &rows)
        });
        let clarabel_ref = polished.as_deref().unwrap_or(&reference);
        let d = max_abs_diff(&solutions[k], clarabel_ref);
        let d_raw = max_abs_diff(&solutions[k], &reference);
        worst = worst.max(d);
        worst_raw = worst_raw.max(d_raw);
        if d < 1e-6 * scale {
            continue;
        }
        // Clarabel's raw θ off by more, and no polish of its active set a
        // KKT point (it mixes nearly parallel output rows at long horizons,
        // or has only tiny rows to go by at h = 1 ms). The certificate above
        // has shown θ exact; Clarabel's point must not beat its dual bound:
        // for our multipliers λ, f(θ') ≥ f(θ*) − Σ λ_r (Ω_rθ' − ω_r)⁺, with
        // θ* the certified point, the active set re-solved exactly. Not our
        // θ itself: at h = 1 ms its slacks carry the rounding of −ρ₁/(2ρ₂)
        // (above), and with ρ₁ ≈ 5e9 on each of them that rounding alone
        // moves f by ~1e-9 relative (seen at p = 10, m = 2, once Clarabel
        // solved these QPs: ours 8.6 above the certificate's f ≈ 9e9,
        // Clarabel's 2.5e-3 from it).
        assert!(
            polished.is_none(),
            "h {h} p {p} m {m} sample {k}: polished Clarabel off by {d:e}"
        );
        let objective = |t: &[f64]| -> f64 {
            (0..n)
                .map(|i| {
                    t[i] * (q[i] + 0.5 * (0..n).map(|j| data.hessian[(i, j)] * t[j]).sum::<f64>())
                })
                .sum()
        };
        let bound: f64 = solver_lambdas[k]
            .iter()
            .map(|&(r, l)| {
                let v = (0..n)
                    .map(|c| data.constraints[(r, c)] * reference[c])
                    .sum::<f64>()
                    - omega[r];
                l * v.max(0.0)
            })
            .sum();
        let (f_ours, f_clarabel) = (objective(&certified), objective(&reference));
        assert!(
            f_clarabel >= f_ours - bound - 1e-12 * f_ours.abs().max(1.0),
            "h {h} p {p} m {m} sample {k}: Clarabel's point {f_clarabel} beats the dual bound {}",
            f_ours - bound
        );
        eprintln!("h {h} p {p} m {m} sample {k}: Clarabel off by {d:.1e} (|θ|∞ {scale:.1}), within the dual bound");
        unresolved += 1;
    }
    (
        with_active.len(),
        chosen.len(),
        worst,
        worst_raw,
        unresolved,
    )
}

#[test]
fn closed_loop_sequences_match_clarabel_and_the_unconstrained_oracle() {
    let cases: Vec<(f64, usize, usize)> = [0.01, 0.001]
        .into_iter()
        .flat_map(|h| {
            [10, 50, 150, 500, 1500]
                .into_iter()
                .flat_map(move |p| [2, 6, 12].into_iter().map(move |m| (h, p, m)))
        })
        .filter(|&(_, p, m)| m <= p)
        .collect();
    // The 28 sequences are independent: two at a time, each with its own
    // controller and solvers, the longest (h = 1 ms, p = 1500) first so
    // that no long one is left to run alone at the end; reported in their
    // order, and each named as it starts, so that a failing one is known.
    let longest_first: Vec<(f64, usize, usize)> = cases.iter().rev().copied().collect();
    let mut results = map_in_parallel(&longest_first, 2, |&(h, p, m)| {
        eprintln!("h {h} p {p:4} m {m:2}: checking");
        check_sequence(h, p, m)
    });
    results.reverse();
    let mut total_active = 0;
    let (mut total_unresolved, mut total_compared) = (0, 0);
    for (&(h, p, m), (n_active, n_compared, worst, worst_raw, unresolved)) in
        cases.iter().zip(results)
    {
        eprintln!(
            "h {h} p {p:4} m {m:2}: {n_active:4} samples with active output rows, \
             {n_compared} compared with Clarabel: |Δθ|∞ ≤ {worst:.1e} \
             (unpolished Clarabel {worst_raw:.1e}), {unresolved} beyond Clarabel's resolution"
        );
        total_unresolved += unresolved;
        total_compared += n_compared;
        total_active += n_active;
    }
    assert!(
        total_active > 500,
        "the sequences must exercise output constraints"
    );
    eprintln!("{total_unresolved} of {total_compared} compared QPs beyond Clarabel's resolution");
    // Clarabel must resolve the large majority.
    assert!(
        total_unresolved * 5 <= total_compared,
        "{total_unresolved} of {total_compared} beyond Clarabel's resolution"
    );
}
