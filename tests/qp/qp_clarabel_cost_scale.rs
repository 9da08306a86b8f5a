//! Clarabel, the reference solver, solves the soft-constrained QPs at
//! h = 1 ms, where the exact slack penalty ρ₁ is some 1e7 times P's scale.
//!
//! Clarabel scales the cost by the data it is set up with and keeps that
//! scale through data updates. The back end sets it up once per QP with
//! q = 0, so before it set itself up again for the sample's q (the
//! back end's module doc), every solve of these QPs ended at its first
//! iteration, dual infeasible: `bench-qp --h 0.001 --p 10,50` reported
//! Clarabel `failed` on every step and, its reference run failing too,
//! left every other solver unchecked.

use puma_mpc::control::discretise::tracking_error_model;
use puma_mpc::control::{
    AugmentedModel, CondensedPrediction, ConstraintSpec, MpcConstraints, MpcTuning,
    OutputConstraints, ReferencePreview,
};
use puma_mpc::qp::{build_solver, QpSettings, QpStatus, SolverKind};
use puma_mpc::robot::JointVector;

#[test]
fn clarabel_solves_the_soft_qps_at_1_ms_whose_penalty_dwarfs_the_hessian() {
    let paper = MpcTuning::paper();
    let h = 0.001;
    for p in [10, 50] {
        let model = AugmentedModel::from_discrete(&tracking_error_model(h, 6).unwrap());
        let pred = CondensedPrediction::new(&model, p, paper.m, &paper.ywt, &paper.uwt).unwrap();
        let soft = MpcConstraints::new(
            &pred,
            &ConstraintSpec::reference(OutputConstraints::Soft(None)),
        )
        .unwrap();
        let data = soft.qp_data();
        let p_scale = (0..data.n_var())
            .map(|i| data.hessian[(i, i)].abs())
            .fold(0.0, f64::max);
        let rho1 = soft.penalty().unwrap().linear;
        // The case the fix is for: the cost's scale far outside the 1e4
        // either way that Clarabel's set-up scale tolerates.
        assert!(rho1 > 1e6 * p_scale, "p {p}: ρ₁ {rho1:e}, ‖P‖ {p_scale:e}");

        // Two samples of a joint moving off its reference, the second
        // further: the tracking term changes, the penalty stays.
        let settings = QpSettings::default();
        let mut clarabel = build_solver(SolverKind::Clarabel, data, &settings).unwrap();
        let mut active_set = build_solver(SolverKind::ActiveSet, data, &settings).unwrap();
        for (e0, rate0) in [(0.01, 0.2), (0.03, 0.5)] {
            let mut e = JointVector::zeros(6);
            let mut rate = JointVector::zeros(6);
            e[1] = e0;
            rate[1] = rate0;
            let mut e_prev = e;
            e_prev[1] = e0 - h * rate0;
            let x = AugmentedModel::state_from_measurement(&e, &rate, &e_prev, &rate);
            let u_prev = JointVector::zeros(6);
            let nu = soft.n_moves();
            let mut vartheta = vec![0.0; nu];
            pred.vartheta_into(&x, &ReferencePreview::Zero, &mut vartheta);
            let mut q = vec![0.0; soft.n_var()];
            soft.fill_slack_linear_term(&mut q);
            for (qi, v) in q.iter_mut().zip(&vartheta) {
                *qi = -v;
            }
            let rhs = soft.rhs(&x, &u_prev);
            let mut tc = vec![0.0; soft.n_var()];
            let info = clarabel.solve(&q, &rhs, false, &mut tc);
            assert_eq!(info.status, QpStatus::Optimal, "p {p} e₀ {e0}: Clarabel");
            let mut ta = vec![0.0; soft.n_var()];
            let info = active_set.solve(&q, &rhs, false, &mut ta);
            assert_eq!(info.status, QpStatus::Optimal, "p {p} e₀ {e0}: active set");
            // The same minimiser to 1e-6 of ‖θ‖∞ (the QP acceptance
            // tolerance; both stop at 1e-9).
            let scale = ta.iter().map(|v| v.abs()).fold(1.0, f64::max);
            let dev = tc
                .iter()
                .zip(&ta)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(dev <= 1e-6 * scale, "p {p} e₀ {e0}: θ differ by {dev:e}");
        }
    }
}

mod unchecked {
    use std::time::Duration;

    use puma_mpc::experiments::bench_qp::plan::BenchCase;
    use puma_mpc::experiments::bench_qp::replay::SolverRun;
    use puma_mpc::experiments::bench_qp::report::BenchRow;
    use puma_mpc::experiments::bench_qp::{feasibility_lines, NoQps};
    use puma_mpc::qp::{QpStatus, SolverKind};

    fn run(solver: SolverKind, status: Vec<QpStatus>) -> SolverRun {
        let n = status.len();
        SolverRun {
            solver,
            dense: false,
            setup: Duration::from_micros(5),
            step_times: vec![Duration::from_micros(3); n],
            iterations: vec![1; n],
            active: vec![0; n],
            theta: vec![0.0; 2 * n],
            status,
            passes: 1,
            max_single: Duration::from_micros(3),
            loop_times: vec![Duration::from_micros(3); n],
            skipped: None,
            recorded: None,
        }
    }

    /// What the failing Clarabel reference did to every other row: a step
    /// the reference did not solve was passed over by the deviation and
    /// the judge alike, and the row said `ok` (and "meets h") with that
    /// step compared with nothing.
    #[test]
    fn a_step_the_reference_did_not_solve_leaves_the_row_unchecked_not_ok() {
        let case = BenchCase {
            h: 0.001,
            p: 10,
            m: 6,
        };
        let reference = run(
            SolverKind::Clarabel,
            vec![QpStatus::Optimal, QpStatus::Numerical, QpStatus::Optimal],
        );
        let solver = run(SolverKind::ActiveSet, vec![QpStatus::Optimal; 3]);
        let row = BenchRow::new(&case, 2, 1, &solver, &reference, false, &mut NoQps, 200.0);
        assert_eq!(row.verdict_class(), "unchecked", "{}", row.verdict);
        assert!(row.verdict.contains("1 of 3 steps"), "{}", row.verdict);
        assert!(!row.verdict.contains("  "), "{}", row.verdict);
        assert!(row.verdict.contains("step 1"), "{}", row.verdict);
        assert!(!row.is_correct() && !row.feasible, "{row:?}");
        let lines = feasibility_lines(std::slice::from_ref(&row));
        assert_eq!(lines[0].label, "active-set (unchecked)");

        // The reference solving every step: the same answer is ok.
        let reference = run(SolverKind::Clarabel, vec![QpStatus::Optimal; 3]);
        let row = BenchRow::new(&case, 2, 1, &solver, &reference, false, &mut NoQps, 200.0);
        assert_eq!(row.verdict, "ok");
        assert!(row.feasible);
        assert_eq!(feasibility_lines(&[row])[0].label, "active-set");
    }

    /// The legend names what is wrong with a line's rows, and only once:
    /// a failed row is not called wrong.
    #[test]
    fn the_legend_names_a_failed_row_failed() {
        let case = BenchCase {
            h: 0.001,
            p: 10,
            m: 6,
        };
        let reference = run(SolverKind::Clarabel, vec![QpStatus::Optimal; 2]);
        let failed = run(
            SolverKind::ActiveSet,
            vec![QpStatus::Optimal, QpStatus::IterationLimit],
        );
        let row = BenchRow::new(&case, 2, 1, &failed, &reference, false, &mut NoQps, 200.0);
        let mut later = row.clone();
        later.p = 50;
        let lines = feasibility_lines(&[row, later]);
        assert_eq!(lines.len(), 1);
        assert_eq!(lines[0].label, "active-set (failed)");
        assert_eq!(lines[0].points.len(), 2);
    }
}
