//! The unit tests of `puma_mpc::experiments::bench_qp::judge`, moved out of
//! `src/experiments/bench_qp/judge.rs` so that `cargo test` compiles the library once.

use faer::Mat;
use puma_mpc::experiments::bench_qp::judge::*;
use puma_mpc::experiments::bench_qp::replay::SolverRun;
use puma_mpc::experiments::bench_qp::sequence::RecordedQps;
use puma_mpc::qp::QpStatus;
use puma_mpc::qp::SolverKind;
use std::time::Duration;

fn run(theta: Vec<f64>) -> SolverRun {
    let steps = theta.len() / 2;
    SolverRun {
        solver: SolverKind::ActiveSet,
        dense: false,
        setup: Duration::ZERO,
        step_times: vec![Duration::from_micros(1); steps],
        iterations: vec![0; steps],
        active: vec![0; steps],
        status: vec![QpStatus::Optimal; steps],
        theta,
        passes: 1,
        max_single: Duration::from_micros(1),
        loop_times: vec![Duration::from_micros(1); steps],
        skipped: None,
        recorded: None,
    }
}

/// min ½(θ₀² + θ₁²) − θ₀ s.t. θ₀ ≤ 0.5: the optimum is (0.5, 0),
/// f = −0.375.
fn qps() -> RecordedQps {
    let mut qps = RecordedQps::new(
        Mat::from_fn(2, 2, |r, c| if r == c { 1.0 } else { 0.0 }),
        Mat::from_fn(1, 2, |_, c| if c == 0 { 1.0 } else { 0.0 }),
        0..0,
    );
    qps.push(
        Mat::<f64>::zeros(0, 2).as_ref(),
        &[-1.0, 0.0],
        &[0.5],
        &[],
        &[],
    );
    qps
}

#[test]
fn a_point_close_to_the_reference_is_not_judged() {
    let j = judge(&run(vec![0.5, 1e-7]), &run(vec![0.5, 0.0]), &mut qps());
    assert_eq!(j, Judgement::default());
}

#[test]
fn a_distant_point_that_is_better_and_feasible_is_not_wrong() {
    // The reference is 1e-4 off the optimum, the solver at it.
    let j = judge(&run(vec![0.5, 0.0]), &run(vec![0.4999, 0.0]), &mut qps());
    assert_eq!(j.judged_steps, 1);
    assert_eq!(j.wrong_by(), "");
    assert!(j.objective_excess.unwrap() < 0.0, "{j:?}");
    assert_eq!(j.row_violation, Some(0.0));
}

#[test]
fn an_infeasible_point_is_wrong_by_feasibility_a_worse_one_by_objective() {
    // θ₀ = 0.5 + 2e-6 beats the reference's objective but breaks the row.
    let j = judge(
        &run(vec![0.5 + 2e-6, 0.0]),
        &run(vec![0.5, 0.0]),
        &mut qps(),
    );
    assert_eq!(j.wrong_by(), "feasibility", "{j:?}");
    assert!((j.row_violation.unwrap() - 2e-6).abs() < 1e-15);
    assert_eq!(j.first_failure, Some(0));
    // θ₁ = 1e-3: feasible, ½·1e-6 worse; the scale is 1 (the reference's
    // terms, 0.125 and −0.5, add up to less).
    let j = judge(&run(vec![0.5, 1e-3]), &run(vec![0.5, 0.0]), &mut qps());
    assert_eq!(j.wrong_by(), "objective", "{j:?}");
    assert!((j.objective_excess.unwrap() - 0.5e-6 / 1.0).abs() < 1e-12);
}
