//! The dual active-set solver against independent references: the reference
//! QPs of the paper's tuning (Clarabel/DAQP solutions, tests/fixtures/qp/),
//! random QPs with a solution known by construction, Clarabel, and faer's
//! Cholesky for the unconstrained case.
//!
//! Tolerances: θ to 1e-6 (the acceptance; the references agree with
//! each other to 5e-9), KKT residuals to 1e-9 relative to the data's scale
//! (the solver's primal tolerance is 1e-9 and its steps are exact up to
//! rounding in a factor with cond ≈ 1e2–1e4).

use crate::common;

use common::*;
use faer::Mat;
use puma_mpc::qp::{
    kkt_residuals, ActiveSetSettings, ActiveSetSolver, ConstraintRhs, DenseRhs, QpData, QpError,
    QpSolver, QpStatus, RowGroup,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn fixture_data(groups: Vec<RowGroup>) -> (QpData, FixtureCommon) {
    let c = fixture_common();
    (
        QpData {
            hessian: c.hessian.clone(),
            constraints: c.constraints.clone(),
            row_groups: groups,
        },
        c,
    )
}

fn assert_fixture_solution(
    solver: &mut ActiveSetSolver,
    data: &QpData,
    step: &FixtureStep,
    warm: bool,
) {
    let mut theta = vec![0.0; data.n_var()];
    let info = solver.solve(&step.q, &DenseRhs(&step.omega), warm, &mut theta);
    assert_eq!(info.status, QpStatus::Optimal, "step {}", step.k);
    let diff = max_abs_diff(&theta, &step.theta);
    assert!(diff < 1e-6, "step {}: |θ − θ_ref|∞ = {diff:e}", step.k);
    // The reference lists as active every row with a non-negligible
    // interior-point multiplier. At step 15 that includes rows 1428–1433 with
    // λ ≈ 0.003 (4e-7 of the largest) whose slack is 1.4e-7 in the
    // reference's own θ: inactive at the exact minimiser, an interior-point
    // artefact. So: the rows with λ above 1e-5 of the largest must be exactly
    // our active set, and every other listed row must be strictly satisfied.
    let lmax = step.lambda.iter().fold(1.0_f64, |m, l| m.max(l.abs()));
    let strongly_active: Vec<usize> = step
        .active_rows
        .iter()
        .copied()
        .filter(|&r| step.lambda[r] > 1e-5 * lmax)
        .collect();
    assert_eq!(
        solver.active_rows(),
        &strongly_active[..],
        "step {}",
        step.k
    );
    assert_eq!(info.n_active, strongly_active.len());
    for &r in step
        .active_rows
        .iter()
        .filter(|r| !strongly_active.contains(r))
    {
        let slack = step.omega[r]
            - (0..data.n_var())
                .map(|c| data.constraints[(r, c)] * theta[c])
                .sum::<f64>();
        assert!(slack > 1e-8, "step {} row {r}: slack {slack:e}", step.k);
    }
    // Multipliers are unique here (independent active rows): compare them too,
    // relative to the largest. The reference's own stationarity residual is up
    // to 1.7e-8 (step 1; ours 3e-11) on nearly parallel z rows, which leaves
    // its λ uncertain to a few 1e-6 relative: hence 1e-5.
    for (&r, &l) in solver.active_rows().iter().zip(solver.active_multipliers()) {
        assert!(
            (l - step.lambda[r]).abs() < 1e-5 * lmax,
            "step {} row {r}: λ = {l}, reference {}",
            step.k,
            step.lambda[r]
        );
    }
    let kkt = kkt_residuals(
        data,
        &step.q,
        &DenseRhs(&step.omega),
        &theta,
        solver.active_rows(),
        solver.active_multipliers(),
    );
    let scale = step.q.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
    assert!(kkt.max() < 1e-9 * scale, "step {}: {kkt:?}", step.k);
}

#[test]
fn reference_qps_split_per_joint_equal_the_reference_solutions() {
    let (data, c) = fixture_data(per_joint_groups(6, 150));
    let mut solver = ActiveSetSolver::new(&data, ActiveSetSettings::default()).unwrap();
    // Diagonal weights: six parts of m = 6 variables, one per joint.
    assert_eq!(solver.n_parts(), 6);
    for j in 0..6 {
        let expect: Vec<usize> = (0..c.m).map(|i| 6 * i + j).collect();
        assert_eq!(solver.part_vars(j), &expect[..]);
        assert_eq!(solver.part_rows(j), (24 * c.m + 12 * c.p) / 6);
    }
    for k in FIXTURE_STEPS {
        let step = fixture_step(k);
        assert_fixture_solution(&mut solver, &data, &step, false);
    }
}

#[test]
fn reference_qps_coupled_and_warm_started_equal_the_reference_solutions() {
    // One group of all rows forces one coupled part of 36 variables.
    let (data, _) = fixture_data(vec![]);
    let mut coupled = ActiveSetSolver::new(&data, ActiveSetSettings::default()).unwrap();
    assert_eq!(coupled.n_parts(), 1);
    let (split_data, _) = fixture_data(per_joint_groups(6, 150));
    let no_split = ActiveSetSettings {
        split: false,
        ..ActiveSetSettings::default()
    };
    let mut forced = ActiveSetSolver::new(&split_data, no_split).unwrap();
    assert_eq!(forced.n_parts(), 1);
    let mut split = ActiveSetSolver::new(&split_data, ActiveSetSettings::default()).unwrap();
    // In closed-loop order, each warm-started from the previous sample.
    for k in FIXTURE_STEPS {
        let step = fixture_step(k);
        assert_fixture_solution(&mut coupled, &data, &step, true);
        assert_fixture_solution(&mut forced, &split_data, &step, true);
        assert_fixture_solution(&mut split, &split_data, &step, true);
    }
}

#[test]
fn random_qps_with_known_solutions_match_construction_and_clarabel() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0004);
    let mut n_active_total = 0;
    for case in 0..150 {
        let n_blocks = rng.gen_range(1..=4);
        let blocks: Vec<usize> = (0..n_blocks).map(|_| rng.gen_range(1..=8)).collect();
        let rows = rng.gen_range(1..=20);
        let qp = random_qp(&mut rng, &blocks, rows);
        let mut solver = ActiveSetSolver::new(&qp.data, ActiveSetSettings::default()).unwrap();
        assert!(solver.n_parts() >= n_blocks, "case {case}: parts found");
        let mut theta = vec![0.0; qp.data.n_var()];
        let info = solver.solve(&qp.q, &DenseRhs(&qp.omega), false, &mut theta);
        assert_eq!(info.status, QpStatus::Optimal, "case {case}");
        let d = max_abs_diff(&theta, &qp.theta);
        assert!(d < 1e-8, "case {case}: |θ − θ*| = {d:e}");
        assert_eq!(solver.active_rows(), &qp.active[..], "case {case}");
        let lambda_err = max_abs_diff(solver.active_multipliers(), &qp.lambda);
        assert!(lambda_err < 1e-7, "case {case}: λ error {lambda_err:e}");
        n_active_total += qp.active.len();
        if case % 5 == 0 {
            let reference = clarabel_minimiser(&qp.data, &qp.q, &qp.omega);
            let d = max_abs_diff(&theta, &reference);
            assert!(d < 1e-6, "case {case}: |θ − θ_clarabel| = {d:e}");
        }
    }
    // The property test means something only if active sets were non-trivial.
    assert!(n_active_total > 150);
}

#[test]
fn random_coupled_qps_match_clarabel() {
    // One block of up to 30 variables, many rows: the coupled path.
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0005);
    for case in 0..12 {
        let n = rng.gen_range(10..=30);
        let qp = random_qp(&mut rng, &[n], 3 * n);
        let mut solver = ActiveSetSolver::new(&qp.data, ActiveSetSettings::default()).unwrap();
        assert_eq!(solver.n_parts(), 1);
        let mut theta = vec![0.0; n];
        let info = solver.solve(&qp.q, &DenseRhs(&qp.omega), false, &mut theta);
        assert_eq!(info.status, QpStatus::Optimal);
        let reference = clarabel_minimiser(&qp.data, &qp.q, &qp.omega);
        assert!(max_abs_diff(&theta, &reference) < 1e-6, "case {case}");
        assert!(max_abs_diff(&theta, &qp.theta) < 1e-8, "case {case}");
        assert_eq!(solver.active_rows(), &qp.active[..]);
    }
}

#[test]
fn warm_start_gives_the_cold_solution_on_a_drifting_sequence() {
    // A sequence of QPs whose q and ω drift: warm and cold solves agree, and
    // the warm ones need no more iterations in total.
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0006);
    let qp = random_qp(&mut rng, &[6, 6, 7], 40);
    let mut warm = ActiveSetSolver::new(&qp.data, ActiveSetSettings::default()).unwrap();
    let mut cold = ActiveSetSolver::new(&qp.data, ActiveSetSettings::default()).unwrap();
    // Rebuilding the factor from J₀ at every warm start changes nothing.
    let rebuilding = ActiveSetSettings {
        refresh_interval: 1,
        ..ActiveSetSettings::default()
    };
    let mut rebuilt = ActiveSetSolver::new(&qp.data, rebuilding).unwrap();
    let n = qp.data.n_var();
    let (mut q, mut omega) = (qp.q.clone(), qp.omega.clone());
    let (mut it_warm, mut it_cold, mut changes) = (0, 0, 0);
    let mut last_active: Vec<usize> = Vec::new();
    for k in 0..200 {
        for v in q.iter_mut() {
            *v += 0.05 * rng.gen_range(-1.0..1.0);
        }
        for w in omega.iter_mut() {
            *w += 0.01 * rng.gen_range(-1.0..1.0);
        }
        let mut tw = vec![0.0; n];
        let mut tc = vec![0.0; n];
        let iw = warm.solve(&q, &DenseRhs(&omega), true, &mut tw);
        let ic = cold.solve(&q, &DenseRhs(&omega), false, &mut tc);
        let mut tr = vec![0.0; n];
        let ir = rebuilt.solve(&q, &DenseRhs(&omega), true, &mut tr);
        assert_eq!(ir.status, QpStatus::Optimal, "sample {k}");
        assert!(max_abs_diff(&tr, &tc) < 1e-9, "sample {k}");
        assert_eq!(rebuilt.active_rows(), cold.active_rows(), "sample {k}");
        assert_eq!(iw.status, QpStatus::Optimal, "sample {k}");
        assert_eq!(ic.status, QpStatus::Optimal, "sample {k}");
        assert!(max_abs_diff(&tw, &tc) < 1e-9, "sample {k}");
        assert_eq!(warm.active_rows(), cold.active_rows(), "sample {k}");
        let kkt = kkt_residuals(
            &qp.data,
            &q,
            &DenseRhs(&omega),
            &tw,
            warm.active_rows(),
            warm.active_multipliers(),
        );
        assert!(kkt.max() < 1e-9, "sample {k}: {kkt:?}");
        if warm.active_rows() != &last_active[..] {
            changes += 1;
            last_active = warm.active_rows().to_vec();
        }
        it_warm += iw.iterations;
        it_cold += ic.iterations;
    }
    assert!(
        changes > 10,
        "the sequence must change active sets ({changes})"
    );
    assert!(
        it_warm < it_cold,
        "warm {it_warm} vs cold {it_cold} iterations"
    );
}

#[test]
fn no_rows_or_no_active_row_gives_the_unconstrained_minimiser() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let qp = random_qp(&mut rng, &[9], 1);
    let oracle = unconstrained_minimiser(&qp.data.hessian, &qp.q);
    // No rows at all.
    let bare = QpData {
        hessian: qp.data.hessian.clone(),
        constraints: Mat::zeros(0, 9),
        row_groups: vec![],
    };
    let mut solver = ActiveSetSolver::new(&bare, ActiveSetSettings::default()).unwrap();
    let mut theta = vec![0.0; 9];
    let info = solver.solve(&qp.q, &DenseRhs(&[]), false, &mut theta);
    assert_eq!((info.status, info.n_active), (QpStatus::Optimal, 0));
    assert!(max_abs_diff(&theta, &oracle) < 1e-10);
    // Rows far from binding.
    let mut solver = ActiveSetSolver::new(&qp.data, ActiveSetSettings::default()).unwrap();
    let loose: Vec<f64> = vec![1e6; qp.data.n_rows()];
    let info = solver.solve(&qp.q, &DenseRhs(&loose), true, &mut theta);
    assert_eq!(
        (info.status, info.n_active, info.iterations),
        (QpStatus::Optimal, 0, 0)
    );
    assert!(max_abs_diff(&theta, &oracle) < 1e-10);
}

#[test]
fn contradictory_rows_are_reported_infeasible() {
    // x₀ ≤ −1 and −x₀ ≤ −1 (x₀ ≥ 1), plus a harmless second part.
    let data = QpData {
        hessian: Mat::from_fn(2, 2, |i, j| if i == j { 1.0 } else { 0.0 }),
        constraints: Mat::from_fn(3, 2, |r, c| match (r, c) {
            (0, 0) => 1.0,
            (1, 0) => -1.0,
            (2, 1) => 1.0,
            _ => 0.0,
        }),
        row_groups: vec![],
    };
    let mut solver = ActiveSetSolver::new(&data, ActiveSetSettings::default()).unwrap();
    let mut theta = [0.0; 2];
    let info = solver.solve(
        &[0.0, 0.0],
        &DenseRhs(&[-1.0, -1.0, 5.0]),
        false,
        &mut theta,
    );
    assert_eq!(info.status, QpStatus::Infeasible);
    // The same rows with a gap are feasible, and the solver recovers warm.
    let info = solver.solve(&[0.0, 0.0], &DenseRhs(&[-1.0, 2.0, 5.0]), true, &mut theta);
    assert_eq!(info.status, QpStatus::Optimal);
    assert!((theta[0] + 1.0).abs() < 1e-12);
    // A zero row with negative right-hand side: 0 ≤ −1.
    let zero_row = QpData {
        hessian: Mat::identity(1, 1),
        constraints: Mat::zeros(1, 1),
        row_groups: vec![],
    };
    let mut solver = ActiveSetSolver::new(&zero_row, ActiveSetSettings::default()).unwrap();
    let mut t = [0.0];
    assert_eq!(
        solver
            .solve(&[1.0], &DenseRhs(&[-1.0]), false, &mut t)
            .status,
        QpStatus::Infeasible
    );
    assert_eq!(
        solver
            .solve(&[1.0], &DenseRhs(&[1.0]), false, &mut t)
            .status,
        QpStatus::Optimal
    );
}

#[test]
fn iteration_limit_is_reported_and_the_next_solve_recovers() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let qp = loop {
        let qp = random_qp(&mut rng, &[8], 16);
        if qp.active.len() >= 3 {
            break qp;
        }
    };
    let tight = ActiveSetSettings {
        max_iterations: 1,
        ..ActiveSetSettings::default()
    };
    let mut solver = ActiveSetSolver::new(&qp.data, tight).unwrap();
    let mut theta = vec![0.0; 8];
    let info = solver.solve(&qp.q, &DenseRhs(&qp.omega), false, &mut theta);
    assert_eq!(info.status, QpStatus::IterationLimit);
    assert_eq!(info.iterations, 1);
    // Warm-started repeatedly, one iteration at a time, it gets there.
    let mut status = info.status;
    for _ in 0..50 {
        status = solver
            .solve(&qp.q, &DenseRhs(&qp.omega), true, &mut theta)
            .status;
        if status == QpStatus::Optimal {
            break;
        }
    }
    assert_eq!(status, QpStatus::Optimal);
    assert!(max_abs_diff(&theta, &qp.theta) < 1e-8);
}

#[test]
fn degenerate_vertex_with_dependent_and_duplicate_rows() {
    // min ½‖x − (2, 2)‖² s.t. x₀ ≤ 1, x₁ ≤ 1, x₀ + x₁ ≤ 2 (dependent at the
    // vertex (1, 1)), x₀ ≤ 1 again (duplicate), x₀ + x₁ ≤ 2 scaled by 3.
    let rows = [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [3.0, 3.0]];
    let data = QpData {
        hessian: Mat::identity(2, 2),
        constraints: Mat::from_fn(5, 2, |r, c| rows[r][c]),
        row_groups: vec![],
    };
    let omega = [1.0, 1.0, 2.0, 1.0, 6.0];
    let q = [-2.0, -2.0];
    for warm in [false, true, true] {
        let mut solver = ActiveSetSolver::new(&data, ActiveSetSettings::default()).unwrap();
        let mut theta = [0.0; 2];
        let info = solver.solve(&q, &DenseRhs(&omega), warm, &mut theta);
        assert_eq!(info.status, QpStatus::Optimal);
        assert!(max_abs_diff(&theta, &[1.0, 1.0]) < 1e-12, "{theta:?}");
        // Multipliers are not unique here; the KKT conditions are what hold.
        assert!(info.n_active <= 2);
        let kkt = kkt_residuals(
            &data,
            &q,
            &DenseRhs(&omega),
            &theta,
            solver.active_rows(),
            solver.active_multipliers(),
        );
        assert!(kkt.max() < 1e-12, "{kkt:?}");
    }
}

/// A right-hand side with a structured search that is exact (it scans), and
/// optionally answers with a row that is active, which the solver must not
/// trust.
struct SearchingRhs<'a> {
    omega: &'a [f64],
    data: &'a QpData,
    answer_worst_active: bool,
    active_hint: Vec<usize>,
}

impl ConstraintRhs for SearchingRhs<'_> {
    fn value(&self, row: usize) -> f64 {
        self.omega[row]
    }

    fn most_violated(&self, group: usize, theta: &[f64]) -> Option<(usize, f64)> {
        let rows = &self.data.row_groups[group].rows;
        if self.answer_worst_active {
            if let Some(&r) = rows.iter().find(|r| self.active_hint.contains(r)) {
                return Some((r, 1e3));
            }
        }
        rows.iter()
            .map(|&r| {
                let v: f64 = (0..theta.len())
                    .map(|c| self.data.constraints[(r, c)] * theta[c])
                    .sum::<f64>()
                    - self.omega[r];
                (r, v)
            })
            .fold(None, |best: Option<(usize, f64)>, (r, v)| match best {
                Some((_, bv)) if bv >= v => best,
                _ => Some((r, v)),
            })
    }
}

#[test]
fn structured_row_search_gives_the_scanned_solution_and_wrong_hints_are_checked() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for case in 0..40 {
        let qp = random_qp(&mut rng, &[5, 7], 12);
        let mut solver = ActiveSetSolver::new(&qp.data, ActiveSetSettings::default()).unwrap();
        let mut theta = vec![0.0; 12];
        for answer_worst_active in [false, true] {
            let rhs = SearchingRhs {
                omega: &qp.omega,
                data: &qp.data,
                answer_worst_active,
                active_hint: qp.active.clone(),
            };
            let info = solver.solve(&qp.q, &rhs, answer_worst_active, &mut theta);
            assert_eq!(info.status, QpStatus::Optimal, "case {case}");
            assert!(max_abs_diff(&theta, &qp.theta) < 1e-8, "case {case}");
            assert_eq!(solver.active_rows(), &qp.active[..], "case {case}");
        }
    }
}

#[test]
fn bad_problem_data_is_rejected_with_a_reason() {
    let indefinite = QpData {
        hessian: Mat::from_fn(2, 2, |i, j| if i == j { 1.0 } else { 2.0 }),
        constraints: Mat::zeros(0, 2),
        row_groups: vec![],
    };
    assert_eq!(
        ActiveSetSolver::new(&indefinite, ActiveSetSettings::default()).unwrap_err(),
        QpError::NotPositiveDefinite
    );
    let overlapping = QpData {
        hessian: Mat::identity(2, 2),
        constraints: Mat::identity(2, 2),
        row_groups: vec![RowGroup { rows: vec![0, 1] }, RowGroup { rows: vec![1] }],
    };
    assert!(matches!(
        ActiveSetSolver::new(&overlapping, ActiveSetSettings::default()),
        Err(QpError::Dimension(_))
    ));
    let missing = QpData {
        row_groups: vec![RowGroup { rows: vec![0] }],
        ..overlapping.clone()
    };
    assert!(matches!(
        ActiveSetSolver::new(&missing, ActiveSetSettings::default()),
        Err(QpError::Dimension(_))
    ));
    let bad_settings = ActiveSetSettings {
        dependency_tol: 0.0,
        ..ActiveSetSettings::default()
    };
    assert!(matches!(
        ActiveSetSolver::new(&overlapping, bad_settings),
        Err(QpError::Settings(_))
    ));
    let nan = QpData {
        hessian: Mat::from_fn(1, 1, |_, _| f64::NAN),
        constraints: Mat::zeros(0, 1),
        row_groups: vec![],
    };
    assert!(matches!(
        ActiveSetSolver::new(&nan, ActiveSetSettings::default()),
        Err(QpError::Dimension(_))
    ));
}

#[test]
fn nan_data_is_a_numerical_failure_not_a_panic() {
    let data = QpData {
        hessian: Mat::identity(2, 2),
        constraints: Mat::identity(2, 2),
        row_groups: vec![],
    };
    let mut solver = ActiveSetSolver::new(&data, ActiveSetSettings::default()).unwrap();
    let mut theta = [0.0; 2];
    let info = solver.solve(&[f64::NAN, 0.0], &DenseRhs(&[1.0, 1.0]), false, &mut theta);
    assert_eq!(info.status, QpStatus::Numerical);
    let info = solver.solve(&[-3.0, 0.0], &DenseRhs(&[1.0, 1.0]), true, &mut theta);
    assert_eq!(info.status, QpStatus::Optimal);
    assert_eq!(theta, [1.0, 0.0]);
    // A NaN right-hand side is not taken as satisfied.
    let info = solver.solve(&[-3.0, 0.0], &DenseRhs(&[1.0, f64::NAN]), true, &mut theta);
    assert_eq!(info.status, QpStatus::Numerical);
    let info = solver.solve(&[-3.0, 0.0], &DenseRhs(&[1.0, 1.0]), true, &mut theta);
    assert_eq!(info.status, QpStatus::Optimal);
}
