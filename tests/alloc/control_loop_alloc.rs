//! The per-sample path (sensor → ControlLoop::step → plant advance) does not
//! allocate: a counting global allocator sees zero allocations over many
//! samples once the loop is set up (the plant with a torque offset). Covers
//! every outer loop without a QP (joint-pd included),
//! and the MPC with the active-set solver (Clarabel allocates inside its
//! solve by design and is excluded).

use puma_mpc::assembly::Assembly;
use puma_mpc::config::{Config, OuterKind};
use puma_mpc::control::control_loop::ControlInput;
use puma_mpc::qp::SolverKind;
use puma_mpc::reference::Reference;
use puma_mpc::robot::JointVector;
use puma_mpc::sim::plant::{JointSensor, Plant};

use crate::allocations;

/// Allocations during `samples` closed-loop samples after `warmup` ones, and
/// the most QP rows active at any of them.
fn allocations_per_run(config: &Config, warmup: usize, samples: usize) -> (usize, usize) {
    let mut c = config.clone();
    c.noise.position_std = JointVector::repeat(6, 1e-5);
    c.noise.encoder_resolution = JointVector::repeat(6, 1e-5);
    let reference = Reference::from_setpoints(
        vec![0.0, 0.1],
        vec![
            JointVector::zeros(6),
            JointVector::from([0.3, 0.2, -0.2, 0.3, 0.2, 0.3]),
        ],
        0.2,
    );
    let sampled = reference.sample(c.run.h, warmup + samples);
    let mut control = Assembly::of_validated(&c)
        .control_loop()
        .expect("control loop");
    let mut plant = Plant::new(
        Assembly::of_validated(&c).model_arm(),
        puma_mpc::robot::Friction::Full,
        puma_mpc::robot::CoulombModel::DEFAULT,
        c.run.plant_step,
        JointVector::zeros(6),
    )
    .with_torque_offset(&[0.5, -0.5, 0.2, 0.0, 0.1, 0.0]);
    let mut sensor = JointSensor::new(&c.noise);
    let mut count_from = 0;
    let mut most_active = 0;
    for k in 0..warmup + samples {
        if k == warmup {
            count_from = allocations();
        }
        let q = sensor.measure(&plant.state().q);
        let out = *control
            .step(&ControlInput {
                q: &q,
                qd: None,
                reference: sampled.at(k),
            })
            .expect("step");
        plant.advance(&out.tau, &JointVector::zeros(6), c.run.h);
        most_active = most_active.max(out.qp.map_or(0, |q| q.n_active));
    }
    (allocations() - count_from, most_active)
}

#[test]
fn classical_outer_loops_and_the_plant_do_not_allocate_per_sample() {
    for outer in [
        OuterKind::Pd,
        OuterKind::Pid,
        OuterKind::Lqr,
        OuterKind::None,
        OuterKind::JointPd,
    ] {
        let mut c = Config::default();
        c.controller.outer = outer;
        assert_eq!(allocations_per_run(&c, 5, 300).0, 0, "{outer}");
    }
}

#[test]
fn the_mpc_with_the_active_set_solver_does_not_allocate_per_sample() {
    let mut c = Config::default();
    c.controller.outer = OuterKind::Mpc;
    c.controller.solver = SolverKind::ActiveSet;
    c.mpc.p = 50;
    // Tight move bounds, so the active set changes along the run.
    c.constraints.du_max = JointVector::repeat(6, 0.05);
    let (allocs, most_active) = allocations_per_run(&c, 5, 300);
    assert!(most_active > 0, "constraints became active");
    assert_eq!(allocs, 0);
}

/// The MPC with an input delay (its ring buffer of moves, the prediction
/// through it) and the torque-rate-aware move box (M(q) and the box every
/// sample): no allocation once the loop is set up.
#[test]
fn the_mpc_with_input_delay_and_the_rate_aware_box_does_not_allocate_per_sample() {
    let mut c = Config::default();
    c.controller.outer = OuterKind::Mpc;
    c.controller.solver = SolverKind::ActiveSet;
    c.controller.input_delay = 3;
    c.constraints.torque_rate_share = Some(0.05);
    c.mpc.p = 50;
    let (allocs, most_active) = allocations_per_run(&c, 5, 300);
    assert!(most_active > 0, "constraints became active");
    assert_eq!(allocs, 0);
}

/// The torque-aware MPC (`experiments/torque_limits.toml`, p = 50 to keep
/// the test short) with the active-set solver on its aggressive reference,
/// where the torque rows bind: per sample M and N along the control
/// horizon, the torque rows rewritten and handed to the solver (which
/// drops and re-adds the active ones in its kept factor), the coupled
/// solve. No allocation once the loop is set up.
#[test]
fn the_torque_aware_mpc_does_not_allocate_per_sample() {
    let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let (mut c, origin) =
        puma_mpc::config::load_layered(&[path.join("experiments/torque_limits.toml")])
            .expect("config");
    c.reference.file = path.join("data/steps_aggressive.csv").display().to_string();
    c.mpc.p = 50;
    c.controller.solver = SolverKind::ActiveSet;
    let c = puma_mpc::config::fitted(&c, &origin).expect("fitted");
    let reference = puma_mpc::assembly::load_reference(&c).expect("reference");
    let (warmup, samples) = (5, 400);
    let sampled = reference.sample(c.run.h, warmup + samples + c.mpc.m);
    let points = sampled.points();
    let mut control = Assembly::of_validated(&c)
        .control_loop()
        .expect("control loop");
    let mut plant = Plant::new(
        Assembly::of_validated(&c).model_arm(),
        puma_mpc::robot::Friction::Full,
        puma_mpc::robot::CoulombModel::DEFAULT,
        c.run.plant_step,
        JointVector::zeros(6),
    );
    let mut sensor = JointSensor::new(&c.noise);
    let (mut count_from, mut torque_bound) = (0, 0);
    for k in 0..warmup + samples {
        if k == warmup {
            count_from = allocations();
        }
        let q = sensor.measure(&plant.state().q);
        let out = *control
            .step_with_preview(
                &ControlInput {
                    q: &q,
                    qd: None,
                    reference: &points[k],
                },
                &points[k..k + c.mpc.m],
            )
            .expect("step");
        plant.advance(&out.tau, &JointVector::zeros(6), c.run.h);
        if let puma_mpc::control::OuterLoop::Mpc(mpc) = control.outer() {
            torque_bound += usize::from(mpc.last_record().n_active_torque > 0);
        }
    }
    let allocs = allocations() - count_from;
    assert!(torque_bound > 0, "no torque row bound in the run");
    assert_eq!(allocs, 0, "{allocs} allocations in {samples} samples");
}
