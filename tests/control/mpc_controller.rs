//! The controller's contract: validation, per-sample errors, the fallback
//! policy, reference previews, solver selection.

use puma_mpc::control::{
    ConstraintSpec, FallbackPolicy, MpcController, MpcError, MpcSettings, MpcTuning,
    OutputConstraints, ReferencePreview, StateEstimation,
};
use puma_mpc::qp::{
    build_solver, QpError, QpSettings, QpSolver, QpStatus, SolverKind, UnconstrainedSolver,
};
use puma_mpc::robot::JointVector;

fn unconstrained_solver(data: &puma_mpc::qp::QpData) -> Result<Box<dyn QpSolver>, QpError> {
    Ok(Box::new(UnconstrainedSolver::new(data)?))
}

fn small_tuning() -> MpcTuning {
    MpcTuning {
        p: 40,
        m: 4,
        ..MpcTuning::paper()
    }
}

#[test]
fn tuning_errors_name_the_bad_value() {
    let cases: Vec<(MpcTuning, &str)> = vec![
        (
            MpcTuning {
                h: 0.0,
                ..MpcTuning::paper()
            },
            "h = 0",
        ),
        (
            MpcTuning {
                h: f64::NAN,
                ..MpcTuning::paper()
            },
            "h = NaN",
        ),
        (
            MpcTuning {
                m: 0,
                ..MpcTuning::paper()
            },
            "m = 0",
        ),
        (
            MpcTuning {
                p: 5,
                ..MpcTuning::paper()
            },
            "p = 5 must be at least m = 6",
        ),
        (
            MpcTuning {
                ywt: JointVector::from([50.0, 50.0, -1.0, 50.0, 50.0, 50.0]),
                ..MpcTuning::paper()
            },
            "ywt[2] = -1",
        ),
        (
            MpcTuning {
                uwt: JointVector::repeat(6, 0.0),
                ..MpcTuning::paper()
            },
            "uwt[0] = 0",
        ),
    ];
    for (tuning, needle) in cases {
        let s = MpcSettings {
            tuning,
            solver: SolverKind::Clarabel,
            ..MpcSettings::default()
        };
        let err = MpcController::new(&s)
            .err()
            .expect("must be rejected")
            .to_string();
        assert!(err.contains(needle), "{err:?} should contain {needle:?}");
    }
    assert!(MpcTuning::paper().validate().is_ok());
}

#[test]
fn solvers_are_built_by_name_and_active_set_is_the_default() {
    let s = MpcSettings::default();
    assert_eq!(s.solver, SolverKind::ActiveSet);
    assert_eq!(MpcController::new(&s).unwrap().solver_name(), "active-set");
    let c = MpcController::with_solver(&s, unconstrained_solver).unwrap();
    let built = build_solver(SolverKind::ActiveSet, c.qp_data(), &QpSettings::default()).unwrap();
    assert_eq!(built.name(), "active-set");
    let osqp = build_solver(SolverKind::Osqp, c.qp_data(), &QpSettings::default());
    if SolverKind::Osqp.is_built() {
        assert_eq!(osqp.unwrap().name(), "osqp");
    } else {
        assert_eq!(osqp.err().unwrap(), QpError::NotBuilt("osqp"));
    }
    let s = MpcSettings {
        solver: SolverKind::Clarabel,
        ..MpcSettings::default()
    };
    assert_eq!(MpcController::new(&s).unwrap().solver_name(), "clarabel");
}

#[test]
fn bad_per_sample_inputs_are_errors_that_leave_the_state_alone() {
    let s = MpcSettings {
        tuning: small_tuning(),
        ..MpcSettings::default()
    };
    let mut c = MpcController::with_solver(&s, unconstrained_solver).unwrap();
    let y = JointVector::repeat(6, 0.01);
    c.step(&y, ReferencePreview::Zero).unwrap();
    let (u_before, k_before) = (*c.u_prev(), c.last_record().k);
    let mut bad = y;
    bad[4] = f64::NAN;
    assert_eq!(
        c.step(&bad, ReferencePreview::Zero),
        Err(MpcError::NonFinite("measured error"))
    );
    assert_eq!(
        c.step(&y, ReferencePreview::Horizon(&[0.0; 7])),
        Err(MpcError::PreviewLength {
            expected: 240,
            got: 7
        })
    );
    assert_eq!(*c.u_prev(), u_before);
    c.step(&y, ReferencePreview::Zero).unwrap();
    assert_eq!(c.last_record().k, k_before + 1);
    // Measured-state mode needs the rate.
    let s = MpcSettings {
        tuning: small_tuning(),
        estimation: StateEstimation::Measured,
        ..MpcSettings::default()
    };
    let mut c = MpcController::with_solver(&s, unconstrained_solver).unwrap();
    assert_eq!(
        c.step(&y, ReferencePreview::Zero),
        Err(MpcError::RateRequired)
    );
    assert!(c
        .step_with_rate(&y, &JointVector::zeros(6), ReferencePreview::Zero)
        .is_ok());
}

#[test]
fn an_infeasible_hard_problem_is_reported_and_answered_by_the_fallback_policy() {
    // Hard z ≤ 0.45 with the error at 0.5 rad: no move can satisfy z(k+1).
    // |Δu| ≤ 0.1 rad/s² so that the unconstrained move (−0.32) is clipped.
    let spec = ConstraintSpec {
        z_max: JointVector::repeat(6, 0.45),
        du_max: JointVector::repeat(6, 0.1),
        ..ConstraintSpec::reference(OutputConstraints::Hard)
    };
    let y = JointVector::repeat(6, 0.5);
    for policy in [
        FallbackPolicy::ClippedUnconstrained,
        FallbackPolicy::HoldPrevious,
    ] {
        let s = MpcSettings {
            constraints: spec.clone(),
            solver: SolverKind::Clarabel,
            fallback: policy,
            ..MpcSettings::default()
        };
        let mut c = MpcController::new(&s).unwrap();
        let mut u_prev = JointVector::zeros(6);
        for k in 0..5 {
            let u = c.step(&y, ReferencePreview::Zero).unwrap();
            let rec = *c.last_record();
            assert_eq!(rec.status, QpStatus::Infeasible, "k = {k}");
            assert!(rec.fallback);
            match policy {
                FallbackPolicy::HoldPrevious => assert_eq!(u, u_prev),
                FallbackPolicy::ClippedUnconstrained => {
                    // The unconstrained move clipped to the Δu bound.
                    let free = c
                        .unconstrained_move()
                        .first_move(c.state_estimate(), &ReferencePreview::Zero);
                    for j in 0..6 {
                        assert!(free[j] < -0.1, "k = {k}: unconstrained {}", free[j]);
                        assert!((u[j] - u_prev[j] + 0.1).abs() < 1e-12, "k = {k}");
                        assert!(u[j].abs() <= 50.0);
                    }
                }
            }
            u_prev = u;
        }
    }
}

/// Issue 31.6: with u ∈ [1, 2] and |Δu| ≤ 0.1, u(−1) = 0 is outside the box
/// by more than one step, and a hard z bound no move can meet keeps every
/// step on the fallback. The fallback used to drop the u bounds then (u
/// stayed between −0.36 and 0.45 for 301 steps); it now steps toward the
/// box by Δu_max, reaching it after 10 steps (1.0 / 0.1), and stays in it.
#[test]
fn the_fallback_steps_u_into_its_box_when_it_starts_outside() {
    let spec = ConstraintSpec {
        u_min: JointVector::repeat(6, 1.0),
        u_max: JointVector::repeat(6, 2.0),
        du_max: JointVector::repeat(6, 0.1),
        z_max: JointVector::repeat(6, 0.45),
        ..ConstraintSpec::reference(OutputConstraints::Hard)
    };
    let s = MpcSettings {
        constraints: spec,
        solver: SolverKind::Clarabel,
        fallback: FallbackPolicy::ClippedUnconstrained,
        ..MpcSettings::default()
    };
    let mut c = MpcController::new(&s).unwrap();
    let y = JointVector::repeat(6, 0.5);
    let mut u_prev = JointVector::zeros(6);
    for k in 0..301 {
        let u = c.step(&y, ReferencePreview::Zero).unwrap();
        let rec = *c.last_record();
        assert!(rec.fallback && rec.status != QpStatus::Optimal, "k = {k}");
        for j in 0..6 {
            // Never more than one Δu step (rounding of the sum aside).
            assert!((u[j] - u_prev[j]).abs() <= 0.1 + 1e-12, "k = {k}");
            if k >= 10 {
                assert!(
                    (1.0 - 1e-9..=2.0 + 1e-9).contains(&u[j]),
                    "k = {k}: u{} = {}",
                    j + 1,
                    u[j]
                );
            } else {
                // Outside the box, the whole step toward it.
                assert!((u[j] - 0.1 * (k + 1) as f64).abs() < 1e-9, "k = {k}");
            }
        }
        u_prev = u;
    }
}

#[test]
fn held_and_previewed_targets_agree_and_are_tracked() {
    // z = e → T: a held target r and a constant horizon-long preview of r are
    // the same problem; the error converges to r (unconstrained solver, the
    // plant is the nominal model so the Kalman estimate is exact).
    // Tighter weights than the paper's for a loop that settles in seconds.
    let tuning = MpcTuning {
        ywt: JointVector::repeat(6, 1000.0),
        uwt: JointVector::repeat(6, 1.0),
        ..small_tuning()
    };
    let s = MpcSettings {
        tuning,
        constraints: ConstraintSpec::unconstrained(),
        ..MpcSettings::default()
    };
    let mut a = MpcController::with_solver(&s, unconstrained_solver).unwrap();
    let mut b = MpcController::with_solver(&s, unconstrained_solver).unwrap();
    let r = JointVector::from([0.1, -0.2, 0.05, 0.0, 0.3, -0.1]);
    let t: Vec<f64> = (0..6 * 40).map(|i| r[i % 6]).collect();
    let (h, mut e, mut e_dot) = (0.01, JointVector::zeros(6), JointVector::zeros(6));
    for k in 0..1000 {
        let ua = a.step(&e, ReferencePreview::Hold(r)).unwrap();
        let ub = b.step(&e, ReferencePreview::Horizon(&t)).unwrap();
        for j in 0..6 {
            assert!(
                (ua[j] - ub[j]).abs() <= 1e-9 * ua[j].abs().max(1.0),
                "k = {k}"
            );
        }
        e += e_dot * h + ua * (h * h / 2.0);
        e_dot += ua * h;
    }
    for j in 0..6 {
        assert!(
            (e[j] - r[j]).abs() < 1e-9,
            "joint {j}: e = {} vs r = {}",
            e[j],
            r[j]
        );
    }
}
