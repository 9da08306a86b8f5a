//! `QpSolver::update_rows`: a solver whose rows were rewritten in place
//! solves the QP of the new rows, as a solver set up on those rows from
//! scratch does; bad updates are errors; solvers with constant Ω refuse.
//!
//! The active-set solver is checked warm-started across row changes that hit
//! rows of its active set (which it must drop from its factor and add back
//! with the new normals): its solution equals a cold solve on the new rows and
//! Clarabel's, and its KKT residuals vanish (1e-9: an active-set solution is
//! exact up to rounding).
//!
//! Tolerance: Clarabel stops at a relative gap of 1e-10; two Clarabel runs on
//! the same QP (one equilibrated for the old rows, one for the new) agree to
//! about 1e-8, so solutions are compared at 1e-6 · max(1, |θ|) as the
//! reference-QP tests do, and the KKT conditions of the new QP are checked
//! directly at 1e-6.

use faer::Mat;
use puma_mpc::qp::{
    kkt_residuals, ActiveSetSettings, ActiveSetSolver, ClarabelSettings, ClarabelSolver, DenseRhs,
    QpData, QpError, QpSolver, QpStatus, RowGroup, UnconstrainedSolver,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N: usize = 8;
const ROWS: usize = 14;
/// Rows 10..14 change; of them, entries of column 0..2 are zero at set-up.
const DYN: std::ops::Range<usize> = 10..14;

fn random_qp(rng: &mut ChaCha8Rng) -> (QpData, Vec<f64>, Vec<f64>) {
    let g = Mat::<f64>::from_fn(N, N, |_, _| rng.gen_range(-1.0..1.0));
    let mut p = Mat::<f64>::zeros(N, N);
    for i in 0..N {
        for j in 0..N {
            p[(i, j)] = (0..N).map(|k| g[(k, i)] * g[(k, j)]).sum::<f64>();
        }
        p[(i, i)] += 1.0;
    }
    let omega = Mat::<f64>::from_fn(ROWS, N, |r, c| {
        if DYN.contains(&r) && c < 2 {
            0.0
        } else {
            rng.gen_range(-1.0..1.0)
        }
    });
    let q: Vec<f64> = (0..N).map(|_| rng.gen_range(-5.0..5.0)).collect();
    let data = QpData {
        hessian: p,
        constraints: omega,
        row_groups: vec![
            RowGroup {
                rows: (0..10).collect(),
            },
            RowGroup {
                rows: DYN.collect(),
            },
        ],
    };
    let w = feasible_rhs(&data, rng);
    (data, q, w)
}

/// ω = Ωθ₀ + slack ≥ 0 for a random θ₀, half the rows tight at θ₀.
fn feasible_rhs(data: &QpData, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let theta0: Vec<f64> = (0..N).map(|_| rng.gen_range(-0.5..0.5)).collect();
    (0..ROWS)
        .map(|r| {
            let a: f64 = (0..N).map(|c| data.constraints[(r, c)] * theta0[c]).sum();
            a + if r % 2 == 0 {
                0.0
            } else {
                rng.gen_range(0.0..0.3)
            }
        })
        .collect()
}

fn solve(solver: &mut dyn QpSolver, q: &[f64], w: &[f64]) -> Vec<f64> {
    let mut theta = vec![0.0; N];
    let info = solver.solve(q, &DenseRhs(w), false, &mut theta);
    assert_eq!(info.status, QpStatus::Optimal);
    theta
}

/// Stationarity Pθ + q + Ωᵀλ = 0, primal feasibility and complementarity
/// of the solver's active set, all at 1e-6.
fn assert_kkt(data: &QpData, q: &[f64], w: &[f64], solver: &dyn QpSolver, theta: &[f64]) {
    let mut grad: Vec<f64> = (0..N)
        .map(|i| q[i] + (0..N).map(|j| data.hessian[(i, j)] * theta[j]).sum::<f64>())
        .collect();
    for (&r, &l) in solver.active_rows().iter().zip(solver.active_multipliers()) {
        assert!(l >= 0.0);
        let slack = w[r]
            - (0..N)
                .map(|c| data.constraints[(r, c)] * theta[c])
                .sum::<f64>();
        assert!(slack.abs() < 1e-6, "active row {r} has slack {slack}");
        for (c, g) in grad.iter_mut().enumerate() {
            *g += l * data.constraints[(r, c)];
        }
    }
    assert!(
        grad.iter().all(|g| g.abs() < 1e-6),
        "stationarity residual {grad:?}"
    );
    for (r, &w_r) in w.iter().enumerate().take(ROWS) {
        let v = (0..N)
            .map(|c| data.constraints[(r, c)] * theta[c])
            .sum::<f64>()
            - w_r;
        assert!(v < 1e-6, "row {r} violated by {v}");
    }
}

fn assert_close(a: &[f64], b: &[f64]) {
    let scale = b.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
    let d = a
        .iter()
        .zip(b)
        .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()));
    assert!(d <= 1e-6 * scale, "solutions differ by {d}");
}

#[test]
fn clarabel_with_rewritten_rows_solves_the_new_qp() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for case in 0..20 {
        let (mut data, q, _) = random_qp(&mut rng);
        let mut solver = ClarabelSolver::new(&data, &ClarabelSettings::default()).unwrap();
        let nnz = solver.pattern_nnz();
        // New values in the rows' pattern (columns 0..2 stay zero).
        for r in DYN {
            for c in 2..N {
                data.constraints[(r, c)] = rng.gen_range(-2.0..2.0);
            }
        }
        let w = feasible_rhs(&data, &mut rng);
        let block = data.constraints.as_ref().subrows(DYN.start, DYN.len());
        solver.update_rows(DYN.start, block).unwrap();
        assert_eq!(solver.pattern_nnz(), nnz, "case {case}: pattern kept");
        let theta = solve(&mut solver, &q, &w);
        let mut fresh = ClarabelSolver::new(&data, &ClarabelSettings::default()).unwrap();
        let want = solve(&mut fresh, &q, &w);
        assert_close(&theta, &want);
        assert_kkt(&data, &q, &w, &solver, &theta);
        // Several updates in a row, each seen by the next solve.
        for r in DYN {
            data.constraints[(r, 3)] *= -1.5;
        }
        let w = feasible_rhs(&data, &mut rng);
        let block = data.constraints.as_ref().subrows(DYN.start, DYN.len());
        solver.update_rows(DYN.start, block).unwrap();
        let theta = solve(&mut solver, &q, &w);
        assert_kkt(&data, &q, &w, &solver, &theta);
    }
}

#[test]
fn clarabel_grows_its_pattern_when_a_new_row_needs_it() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut data, q, _) = random_qp(&mut rng);
    let mut solver = ClarabelSolver::new(&data, &ClarabelSettings::default()).unwrap();
    let nnz = solver.pattern_nnz();
    // Columns 0 and 1 of the dynamic rows become non-zero, and one entry
    // that was non-zero becomes zero.
    for r in DYN {
        data.constraints[(r, 0)] = rng.gen_range(0.5..1.0);
        data.constraints[(r, 1)] = -rng.gen_range(0.5..1.0);
    }
    data.constraints[(DYN.start, 5)] = 0.0;
    let w = feasible_rhs(&data, &mut rng);
    let block = data.constraints.as_ref().subrows(DYN.start, DYN.len());
    solver.update_rows(DYN.start, block).unwrap();
    assert_eq!(solver.pattern_nnz(), nnz + 2 * DYN.len() - 1);
    let theta = solve(&mut solver, &q, &w);
    let mut fresh = ClarabelSolver::new(&data, &ClarabelSettings::default()).unwrap();
    assert_close(&theta, &solve(&mut fresh, &q, &w));
    assert_kkt(&data, &q, &w, &solver, &theta);
    // The rows outside the block are untouched: an update of the first
    // rows only keeps the (grown) dynamic rows.
    let block = data.constraints.as_ref().subrows(0, 2);
    solver.update_rows(0, block).unwrap();
    let theta = solve(&mut solver, &q, &w);
    assert_kkt(&data, &q, &w, &solver, &theta);
}

#[test]
fn bad_row_updates_are_errors_and_constant_solvers_refuse() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (data, _, _) = random_qp(&mut rng);
    let mut solver = ClarabelSolver::new(&data, &ClarabelSettings::default()).unwrap();
    let too_far = data.constraints.as_ref().subrows(10, 4);
    assert!(matches!(
        solver.update_rows(11, too_far),
        Err(QpError::Dimension(_))
    ));
    let narrow = Mat::<f64>::zeros(2, N - 1);
    assert!(matches!(
        solver.update_rows(0, narrow.as_ref()),
        Err(QpError::Dimension(_))
    ));
    let mut nan = Mat::<f64>::zeros(1, N);
    nan[(0, 4)] = f64::NAN;
    let err = solver.update_rows(3, nan.as_ref()).unwrap_err();
    assert!(err.to_string().contains("row 3"), "{err}");
    let mut unconstrained = UnconstrainedSolver::new(&data).unwrap();
    let err = unconstrained
        .update_rows(0, data.constraints.as_ref().subrows(0, 1))
        .unwrap_err();
    assert_eq!(
        err,
        QpError::Backend("QP solver `unconstrained` does not support per-sample rows".into())
    );
}

/// A QP whose unconstrained minimiser lies far outside, so that many rows,
/// the dynamic ones among them, are active.
fn pushed_qp(rng: &mut ChaCha8Rng) -> (QpData, Vec<f64>) {
    let (data, _, _) = random_qp(rng);
    let target: Vec<f64> = (0..N).map(|_| rng.gen_range(-4.0..4.0)).collect();
    let q = (0..N)
        .map(|i| {
            -(0..N)
                .map(|j| data.hessian[(i, j)] * target[j])
                .sum::<f64>()
        })
        .collect();
    (data, q)
}

fn active_set_solve(solver: &mut dyn QpSolver, q: &[f64], w: &[f64], warm: bool) -> Vec<f64> {
    let mut theta = vec![0.0; N];
    let info = solver.solve(q, &DenseRhs(w), warm, &mut theta);
    assert_eq!(info.status, QpStatus::Optimal);
    theta
}

#[test]
fn active_set_keeps_its_warm_start_across_changed_active_rows() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let settings = ActiveSetSettings::default();
    let mut changed_active = 0;
    for case in 0..40 {
        let (mut data, q) = pushed_qp(&mut rng);
        let w = feasible_rhs(&data, &mut rng);
        let mut solver = ActiveSetSolver::new(&data, settings).unwrap();
        assert_eq!(solver.n_parts(), 1, "dense P: one coupled part");
        active_set_solve(&mut solver, &q, &w, false);
        changed_active += solver
            .active_rows()
            .iter()
            .filter(|r| DYN.contains(r))
            .count();
        // A sequence of small changes of the dynamic rows, as per sample.
        for step in 0..5 {
            for r in DYN {
                for c in 2..N {
                    data.constraints[(r, c)] += rng.gen_range(-0.2..0.2);
                }
            }
            let w = feasible_rhs(&data, &mut rng);
            let block = data.constraints.as_ref().subrows(DYN.start, DYN.len());
            solver.update_rows(DYN.start, block).unwrap();
            let theta = active_set_solve(&mut solver, &q, &w, true);
            let kkt = kkt_residuals(
                &data,
                &q,
                &DenseRhs(&w),
                &theta,
                solver.active_rows(),
                solver.active_multipliers(),
            );
            assert!(kkt.max() < 1e-9, "case {case} step {step}: {kkt:?}");
            let mut cold = ActiveSetSolver::new(&data, settings).unwrap();
            let want = active_set_solve(&mut cold, &q, &w, false);
            assert_close(&theta, &want);
            let scale = want.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
            let d = theta
                .iter()
                .zip(&want)
                .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(d <= 1e-9 * scale, "warm and cold differ by {d}");
            let mut clarabel = ClarabelSolver::new(&data, &ClarabelSettings::default()).unwrap();
            assert_close(&theta, &solve(&mut clarabel, &q, &w));
        }
    }
    // The check means something only if changed rows were in the factor.
    assert!(
        changed_active >= 20,
        "only {changed_active} dynamic rows were active"
    );
}

#[test]
fn active_set_row_updates_respect_the_structure_split() {
    // Two independent blocks {0..4} and {4..8}; rows 0..3 on the first,
    // rows 3..6 on the second (the dynamic ones).
    let p = Mat::<f64>::from_fn(N, N, |i, j| {
        if i == j {
            3.0
        } else if (i < 4) == (j < 4) {
            0.5
        } else {
            0.0
        }
    });
    let omega = Mat::<f64>::from_fn(6, N, |r, c| {
        let first = r < 3;
        if first == (c < 4) {
            1.0 + 0.1 * (r + c) as f64
        } else {
            0.0
        }
    });
    let data = QpData {
        hessian: p,
        constraints: omega,
        row_groups: vec![
            RowGroup {
                rows: (0..3).collect(),
            },
            RowGroup {
                rows: (3..6).collect(),
            },
        ],
    };
    let mut solver = ActiveSetSolver::new(&data, ActiveSetSettings::default()).unwrap();
    assert_eq!(solver.n_parts(), 2);
    let q = vec![-10.0; N];
    let w = vec![0.5; 6];
    let before = active_set_solve(&mut solver, &q, &w, false);
    // New values inside the second block: the first block's solution stays.
    let mut new = data.clone();
    for r in 3..6 {
        for c in 4..N {
            new.constraints[(r, c)] = 0.3 + 0.2 * c as f64 - 0.1 * r as f64;
        }
    }
    solver
        .update_rows(3, new.constraints.as_ref().subrows(3, 3))
        .unwrap();
    let after = active_set_solve(&mut solver, &q, &w, true);
    // The first part's QP did not change (a warm start recomputes its point
    // on the kept active set: equal up to rounding).
    for (a, b) in after[..4].iter().zip(&before[..4]) {
        assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{a} vs {b}");
    }
    let mut cold = ActiveSetSolver::new(&new, ActiveSetSettings::default()).unwrap();
    assert_close(&after, &active_set_solve(&mut cold, &q, &w, false));
    // A non-zero that would couple the parts is refused.
    let mut coupling = Mat::<f64>::zeros(1, N);
    coupling[(0, 1)] = 1.0;
    coupling[(0, 5)] = 1.0;
    let err = solver.update_rows(4, coupling.as_ref()).unwrap_err();
    assert!(
        err.to_string().contains("outside its independent part"),
        "{err}"
    );
}
