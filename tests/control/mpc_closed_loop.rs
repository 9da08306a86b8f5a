//! The controller in closed loop with the nominal linear plant (ë = u per
//! joint, sampled exactly: what computed torque leaves with a perfect model),
//! no robot, at the paper's tuning.
//!
//! "Expected time": the unconstrained controller is the linear feedback
//! Δu = −K_x x, so its closed loop x(k+1) = (A − BK_x)x decays like ρᵏ with
//! ρ the spectral radius of A − BK_x (0.9876 at the paper's tuning). From
//! 0.5 rad to 1e-3 rad that is `T = h · ln(1e-3 / 0.5) / ln ρ` (≈ 4.98 s).

use nalgebra::DMatrix;
use puma_mpc::control::constraints::MpcConstraints;
use puma_mpc::control::riccati::spectral_radius;
use puma_mpc::control::{
    AugmentedModel, ConstraintSpec, MpcController, MpcSettings, MpcTuning, OutputConstraints,
    ReferencePreview, StateEstimation,
};
use puma_mpc::qp::{
    max_violation, ClarabelSettings, ClarabelSolver, QpSolver, QpStatus, SolverKind,
    UnconstrainedSolver,
};
use puma_mpc::robot::JointVector;

/// The exact sampled plant: e(k+1) = e + hė + h²/2 u, ė(k+1) = ė + hu.
struct Plant {
    h: f64,
    e: JointVector,
    e_dot: JointVector,
}

impl Plant {
    fn at_rest(e0: f64) -> Self {
        Self {
            h: 0.01,
            e: JointVector::repeat(6, e0),
            e_dot: JointVector::zeros(6),
        }
    }

    fn step(&mut self, u: &JointVector) {
        let h = self.h;
        self.e += self.e_dot * h + u * (h * h / 2.0);
        self.e_dot += u * h;
    }
}

fn settings(constraints: ConstraintSpec, estimation: StateEstimation) -> MpcSettings {
    MpcSettings {
        tuning: MpcTuning::paper(),
        constraints,
        estimation,
        solver: SolverKind::Clarabel,
        ..MpcSettings::default()
    }
}

/// h · ln(1e-3 / 0.5) / ln ρ(A − BK_x), and K_x.
fn expected_settling_time(mpc: &MpcController) -> f64 {
    let m = mpc.model();
    let acl = &m.a - &m.b * mpc.unconstrained_move().state_gain();
    let rho = spectral_radius(&DMatrix::from_fn(18, 18, |r, c| acl[(r, c)]));
    assert!(rho < 1.0);
    m.h * (1e-3f64 / 0.5).ln() / rho.ln()
}

#[test]
fn without_active_bounds_the_loop_is_the_linear_gain_and_settles_as_its_poles_predict() {
    // Bounds far away (hard output rows, so no slack variables): nothing is
    // ever active, so every QP's solution is the unconstrained one and the
    // loop is linear. Measured-state estimation;
    // the unconstrained solver, with its point checked feasible (hence the
    // QP's solution) at every step — Clarabel returns the same point on the
    // reference QPs without active rows (tests/control/mpc_reference_qp.rs).
    let spec = ConstraintSpec {
        u_min: JointVector::repeat(6, -1e3),
        u_max: JointVector::repeat(6, 1e3),
        du_max: JointVector::repeat(6, 1e3),
        z_min: JointVector::repeat(6, -10.0),
        z_max: JointVector::repeat(6, 10.0),
        output: OutputConstraints::Hard,
    };
    let mut mpc = MpcController::with_solver(&settings(spec, StateEstimation::Measured), |d| {
        Ok(Box::new(UnconstrainedSolver::new(d)?) as Box<dyn QpSolver>)
    })
    .unwrap();
    let expected = expected_settling_time(&mpc);
    let k_x = mpc.unconstrained_move().state_gain().clone();
    let mut plant = Plant::at_rest(0.5);
    let (mut e_prev, mut r_prev) = (plant.e, plant.e_dot);
    let mut u_lin = JointVector::zeros(6);
    let mut settled = 0;
    for k in 0..700 {
        let u = mpc
            .step_with_rate(&plant.e, &plant.e_dot, ReferencePreview::Zero)
            .unwrap();
        let rec = mpc.last_record();
        assert_eq!(rec.status, QpStatus::Optimal, "k = {k}");
        let x_hat = *mpc.state_estimate();
        let rhs = mpc.constraints().rhs(&x_hat, &u_lin);
        let (_, viol) = max_violation(mpc.qp_data(), &rhs, mpc.last_solution()).unwrap();
        assert!(viol < 0.0, "k = {k}: a bound would be active ({viol})");
        // The linear law from the true augmented state.
        let x = AugmentedModel::state_from_measurement(&plant.e, &plant.e_dot, &e_prev, &r_prev);
        u_lin -= JointVector::from_fn(6, |r| (0..18).map(|c| k_x[(r, c)] * x[c]).sum());
        for j in 0..6 {
            assert!(
                (u[j] - u_lin[j]).abs() <= 1e-6 * u_lin[j].abs().max(1.0),
                "k = {k}"
            );
        }
        (e_prev, r_prev) = (plant.e, plant.e_dot);
        plant.step(&u);
        if plant.e.amax() >= 1e-3 {
            settled = k + 1;
        }
    }
    let t = settled as f64 * 0.01;
    // Mode shapes make the envelope start a little above 0.5ρᵏ: ±10 %.
    assert!(
        (0.9 * expected..=1.1 * expected).contains(&t),
        "settled at {t} s, poles predict {expected} s"
    );
}

#[test]
fn from_half_a_radian_the_constrained_loop_settles_in_time_within_its_bounds() {
    // u/Δu as in the reference QPs (hard). The output bound z ≤ 0.45 is
    // violated by the initial 0.5 rad, so the hard problem starts infeasible
    // and the soft one must relax it until the error is back under the bound;
    // z ≥ −0.02 limits the undershoot (−0.036 rad unconstrained).
    let spec = ConstraintSpec {
        z_max: JointVector::repeat(6, 0.45),
        z_min: JointVector::repeat(6, -0.02),
        ..ConstraintSpec::reference(OutputConstraints::Soft(None))
    };
    let mut mpc = MpcController::new(&settings(spec.clone(), StateEstimation::default())).unwrap();
    let expected = expected_settling_time(&mpc);
    // The same QP with hard output rows, solved independently every sample
    // to decide whether the hard problem is feasible.
    let hard_spec = ConstraintSpec {
        output: OutputConstraints::Hard,
        ..spec
    };
    let hard = MpcConstraints::new(mpc.prediction(), &hard_spec).unwrap();
    let hard_settings = ClarabelSettings {
        tolerance: 1e-9,
        ..ClarabelSettings::default()
    };
    let mut hard_solver = ClarabelSolver::new(hard.qp_data(), &hard_settings).unwrap();
    let mut hard_theta = vec![0.0; hard.n_var()];

    let mut plant = Plant::at_rest(0.5);
    let mut u_prev = JointVector::zeros(6);
    let mut u_prev_next;
    let (mut feasible, mut infeasible) = (0, 0);
    let mut settled = 0;
    for k in 0..600 {
        let u = mpc.step(&plant.e, ReferencePreview::Zero).unwrap();
        let rec = *mpc.last_record();
        assert_eq!(rec.status, QpStatus::Optimal, "k = {k}");
        assert!(!rec.fallback);
        // Hard input constraints, every step (1e-9: solver tolerance).
        for j in 0..6 {
            assert!(u[j].abs() <= 50.0 + 1e-9, "k = {k}: u = {}", u[j]);
            assert!((u[j] - u_prev[j]).abs() <= 10.0 + 1e-9, "k = {k}: Δu");
        }
        // Exact penalty: zero slack whenever the hard problem is feasible
        // (checked every step while the bounds matter, then every 5th).
        plant.step(&u);
        u_prev_next = u;
        if plant.e.amax() >= 1e-3 {
            settled = k + 1;
        }
        if k >= 150 && k % 5 != 0 {
            u_prev = u_prev_next;
            continue;
        }
        let x = *mpc.state_estimate();
        let q_hard = &mpc.last_linear_term()[..hard.n_var()];
        let info = hard_solver.solve(q_hard, &hard.rhs(&x, &u_prev), false, &mut hard_theta);
        match info.status {
            QpStatus::Optimal => {
                feasible += 1;
                assert!(
                    rec.slack_max <= 1e-9,
                    "k = {k}: slack {} while feasible",
                    rec.slack_max
                );
                // Same first move as the hard problem. 1e-5 of ‖θ‖∞: two
                // interior-point solutions of different problems whose
                // active sets are degenerate (rows touching tangentially)
                // agree only to about 1e-6 in θ.
                let scale = hard_theta.iter().map(|v| v.abs()).fold(1.0, f64::max);
                for (d, t) in rec.du.iter().zip(&hard_theta) {
                    assert!((d - t).abs() <= 1e-5 * scale, "k = {k}");
                }
            }
            QpStatus::Infeasible => {
                infeasible += 1;
                assert!(rec.slack_max > 1e-6, "k = {k}: infeasible but no slack");
            }
            other => panic!("k = {k}: hard problem status {other}"),
        }
        u_prev = u_prev_next;
    }
    // Both cases were exercised: infeasible at the start, feasible after.
    assert!(
        infeasible >= 5 && feasible >= 200,
        "{infeasible} / {feasible}"
    );
    let t = settled as f64 * 0.01;
    assert!(
        t <= expected,
        "settled at {t} s, expected within {expected} s"
    );
}
