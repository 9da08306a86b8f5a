//! The per-sample path of the controller does not allocate: a counting
//! global allocator, switched on for this thread around the steps only.
//! (With the allocation-free unconstrained solver; Clarabel allocates inside
//! its own solve and is the reference, not the real-time path.)

use puma_mpc::control::{MpcController, MpcSettings, ReferencePreview, StateEstimation};
use puma_mpc::qp::{ConstraintRhs, QpSolver, UnconstrainedSolver};
use puma_mpc::robot::JointVector;

use crate::allocations_in;

#[test]
fn controller_steps_and_rhs_formation_do_not_allocate() {
    // The counter sees allocations at all.
    assert!(allocations_in(|| drop(std::hint::black_box(vec![1.0_f64; 8]))) >= 1);
    let target: Vec<f64> = (0..900).map(|i| 0.01 * (i % 6) as f64).collect();
    for estimation in [StateEstimation::default(), StateEstimation::Measured] {
        let s = MpcSettings {
            estimation,
            ..MpcSettings::default()
        };
        let mut c = MpcController::with_solver(&s, |d| {
            Ok(Box::new(UnconstrainedSolver::new(d)?) as Box<dyn QpSolver>)
        })
        .unwrap();
        let mut omega = vec![0.0; c.constraints().n_rows()];
        let (mut e, mut e_dot) = (JointVector::repeat(6, 0.3), JointVector::zeros(6));
        let n = allocations_in(|| {
            for k in 0..200 {
                let preview = match k % 3 {
                    0 => ReferencePreview::Zero,
                    1 => ReferencePreview::Hold(JointVector::repeat(6, 0.01)),
                    _ => ReferencePreview::Horizon(&target),
                };
                let u = c.step_with_rate(&e, &e_dot, preview).unwrap();
                let u_prev = *c.u_prev();
                c.constraints()
                    .rhs(c.state_estimate(), &u_prev)
                    .fill(&mut omega);
                e += e_dot * 0.01 + u * 5e-5;
                e_dot += u * 0.01;
            }
        });
        assert_eq!(n, 0, "{n} allocations in 200 steps");
        assert!(omega.iter().all(|w| w.is_finite()));
    }
}
