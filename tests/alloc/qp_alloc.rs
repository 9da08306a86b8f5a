//! `ActiveSetSolver::solve` allocates nothing after set-up: counted by a
//! global allocator that tallies allocations made on the current thread.

use crate::{allocations, closed_loop, common};
use common::*;
use puma_mpc::control::{MpcController, ReferencePreview};
use puma_mpc::qp::{ActiveSetSettings, ActiveSetSolver, DenseRhs, QpData, QpSolver, QpStatus};
use puma_mpc::robot::JointVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[test]
fn solves_after_set_up_do_not_allocate() {
    let c = fixture_common();
    let steps: Vec<FixtureStep> = FIXTURE_STEPS.iter().map(|&k| fixture_step(k)).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let random = random_qp(&mut rng, &[6, 6, 6, 7], 30);
    let split = QpData {
        hessian: c.hessian.clone(),
        constraints: c.constraints.clone(),
        row_groups: per_joint_groups(c.m, c.p),
    };
    let coupled = QpData {
        row_groups: vec![],
        ..split.clone()
    };
    for data in [&split, &coupled] {
        let mut solver = ActiveSetSolver::new(data, ActiveSetSettings::default()).unwrap();
        let mut theta = vec![0.0; data.n_var()];
        solver.solve(&steps[0].q, &DenseRhs(&steps[0].omega), false, &mut theta);
        let before = allocations();
        let mut active_seen = 0;
        for round in 0..20 {
            for step in &steps {
                let info =
                    solver.solve(&step.q, &DenseRhs(&step.omega), round % 2 == 0, &mut theta);
                assert_eq!(info.status, QpStatus::Optimal);
                active_seen += info.n_active;
            }
        }
        assert_eq!(allocations() - before, 0, "solve allocated");
        assert!(active_seen > 0);
    }
    let mut solver = ActiveSetSolver::new(&random.data, ActiveSetSettings::default()).unwrap();
    let mut theta = vec![0.0; random.data.n_var()];
    solver.solve(&random.q, &DenseRhs(&random.omega), false, &mut theta);
    let before = allocations();
    for _ in 0..100 {
        solver.solve(&random.q, &DenseRhs(&random.omega), false, &mut theta);
    }
    assert_eq!(allocations() - before, 0, "solve allocated");
}

#[test]
fn the_controller_step_with_the_active_set_solver_does_not_allocate() {
    // The default controller (active set, exact output-row search) through
    // the closed-loop scenario, output constraints becoming active.
    for (h, p, m) in [(0.01, 150, 6), (0.001, 1500, 6)] {
        let settings = closed_loop::settings(h, p, m, puma_mpc::qp::SolverKind::ActiveSet);
        let mut mpc = MpcController::new(&settings).unwrap();
        let (mut e, mut e_dot) = (JointVector::zeros(6), JointVector::zeros(6));
        let mut active_output = 0;
        let mut before = 0;
        for k in 0..(1.5 / h) as usize {
            if k == 1 {
                before = allocations();
            }
            let u = mpc
                .step_with_rate(&e, &e_dot, ReferencePreview::Zero)
                .unwrap();
            active_output += mpc.last_record().n_active_output;
            let a = u + closed_loop::disturbance(k as f64 * h);
            e += e_dot * h + a * (h * h / 2.0);
            e_dot += a * h;
        }
        assert_eq!(allocations() - before, 0, "h {h} p {p}: a step allocated");
        assert!(
            active_output > 0,
            "h {h} p {p}: no output row became active"
        );
    }
}
