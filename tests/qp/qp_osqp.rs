//! The OSQP back end (cargo feature `osqp`) against the reference QPs and
//! random QPs with known solutions. OSQP is first-order; polished at
//! tolerances 1e-9 it is compared at 1e-5 in θ (what it reliably reaches on
//! the paper's QP, whose H has cond ≈ 180 but whose z rows are nearly
//! parallel).
use super::common::*;
use puma_mpc::qp::osqp::{OsqpSettings, OsqpSolver};
use puma_mpc::qp::{DenseRhs, QpData, QpSolver, QpStatus};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn osqp_reproduces_the_reference_qps() {
    let c = fixture_common();
    let data = QpData {
        hessian: c.hessian.clone(),
        constraints: c.constraints.clone(),
        row_groups: vec![],
    };
    let mut solver = OsqpSolver::new(&data, OsqpSettings::default()).unwrap();
    let mut theta = vec![0.0; 36];
    for (i, k) in FIXTURE_STEPS.into_iter().enumerate() {
        let step = fixture_step(k);
        let info = solver.solve(&step.q, &DenseRhs(&step.omega), i % 2 == 1, &mut theta);
        assert_eq!(info.status, QpStatus::Optimal, "step {k}");
        let d = max_abs_diff(&theta, &step.theta);
        eprintln!(
            "osqp step {k}: |θ − θ_ref|∞ = {d:.2e}, {} iterations",
            info.iterations
        );
        assert!(d < 1e-5, "step {k}: {d:e}");
    }
}

#[test]
fn osqp_finds_random_known_solutions_and_reports_infeasibility() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x05c9);
    let mut worst: f64 = 0.0;
    for case in 0..30 {
        let blocks: Vec<usize> = (0..rng.gen_range(1..=3))
            .map(|_| rng.gen_range(1..=6))
            .collect();
        let rows = rng.gen_range(1..=12);
        let qp = random_qp(&mut rng, &blocks, rows);
        let mut solver = OsqpSolver::new(&qp.data, OsqpSettings::default()).unwrap();
        let mut theta = vec![0.0; qp.data.n_var()];
        let info = solver.solve(&qp.q, &DenseRhs(&qp.omega), false, &mut theta);
        assert_eq!(info.status, QpStatus::Optimal, "case {case}");
        let d = max_abs_diff(&theta, &qp.theta);
        worst = worst.max(d);
        assert!(d < 1e-5, "case {case}: {d:e}");
        assert_eq!(solver.active_rows(), &qp.active[..], "case {case}");
    }
    eprintln!("osqp random QPs: worst |θ − θ*|∞ = {worst:.2e}");
    let data = QpData {
        hessian: faer::Mat::identity(1, 1),
        constraints: faer::Mat::from_fn(2, 1, |r, _| if r == 0 { 1.0 } else { -1.0 }),
        row_groups: vec![],
    };
    let mut solver = OsqpSolver::new(&data, OsqpSettings::default()).unwrap();
    let mut t = [0.0];
    let info = solver.solve(&[0.0], &DenseRhs(&[-1.0, -1.0]), false, &mut t);
    assert_eq!(info.status, QpStatus::Infeasible);
}
