//! The per-sample paths of the model do not allocate (counted on this thread).

use nalgebra::Vector3;
use puma_mpc::robot::{puma560, DynamicsOptions, JointState, JointVector, Rk4Integrator, QN};

use crate::allocations;

#[test]
fn model_evaluations_and_integration_do_not_allocate() {
    let arm = puma560().with_payload(1.0, Vector3::new(0.0, 0.0, 0.05));
    let opts = DynamicsOptions::full();
    let q = JointVector::from(QN);
    let qd = JointVector::from([0.1, -0.2, 0.3, -0.4, 0.5, -0.6]);
    let tau = arm.gravity_load(&q);
    let mut rk4 = Rk4Integrator::new(1e-4);
    let zero = JointVector::zeros(6);
    let mut state = JointState { q, qd };
    let before = allocations();
    let mut sink = 0.0;
    sink += arm.fkine(&q)[(0, 3)];
    sink += arm.rne(&q, &qd, &qd, &opts)[0];
    sink += arm.inertia(&q, true)[(0, 0)];
    sink += arm.gravity_load(&q)[1];
    sink += arm.nonlinear_torque(&q, &qd, &opts)[2];
    sink += arm.forward_dynamics(&q, &qd, &tau, &opts)[3];
    rk4.advance(&arm, &opts, &mut state, &tau, &zero, 0.01);
    let after = allocations();
    assert!(sink.is_finite() && state.q.iter().all(|v| v.is_finite()));
    assert_eq!(after - before, 0, "allocations in the model's hot paths");
}
