//! The unit tests of `puma_mpc::control::computed_torque`, moved out of
//! `src/control/computed_torque.rs` so that `cargo test` compiles the library once.

use puma_mpc::control::computed_torque::*;
use puma_mpc::robot::CoulombModel;
use puma_mpc::robot::DynamicsOptions;
use puma_mpc::robot::Friction;
use puma_mpc::robot::JointVector;
use puma_mpc::robot::Rk4Integrator;
use puma_mpc::robot::QN;

fn state(seed: u64) -> (JointVector, JointVector, JointVector, JointVector) {
    // A small deterministic generator (splitmix64) for test states.
    let mut s = seed;
    let mut next = || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) as f64 / u64::MAX as f64) * 2.0 - 1.0
    };
    let q = JointVector::from_fn(6, |_| next());
    let qd = JointVector::from_fn(6, |_| next());
    let qdd = JointVector::from_fn(6, |_| 3.0 * next());
    let u = JointVector::from_fn(6, |_| next());
    (q, qd, qdd, u)
}

#[test]
fn with_a_matched_model_the_arm_accelerates_at_qdd_d_minus_u() {
    // The plant's own acceleration under τ is M⁻¹(τ − N) with the same
    // Coulomb ramp; it must equal q̈_d − u (relative rounding 1e-9).
    let arm = puma_mpc::robot::Arm::puma560();
    let ctc = ComputedTorque::new(
        arm.clone(),
        Friction::Full,
        CoulombModel::DEFAULT,
        FrictionCompensation::default(),
    );
    let rk4 = Rk4Integrator::new(1e-3);
    for seed in 0..50 {
        let (q, qd, qdd_d, u) = state(seed);
        let tau = ctc.torque(&q, &qd, &qd, &qdd_d, &u);
        let qdd = rk4.acceleration(
            &puma_mpc::robot::Arm::puma560(),
            &DynamicsOptions::full(),
            &q,
            &qd,
            &tau,
        );
        let want = qdd_d - u;
        assert!(
            (qdd - want).amax() < 1e-9 * (1.0 + want.amax()),
            "seed {seed}"
        );
    }
}

#[test]
fn at_rest_with_no_demand_it_holds_gravity() {
    let arm = puma_mpc::robot::Arm::puma560();
    let ctc = ComputedTorque::new(
        arm.clone(),
        Friction::Full,
        CoulombModel::DEFAULT,
        FrictionCompensation::default(),
    );
    let q = JointVector::from(QN);
    let z = JointVector::zeros(6);
    let tau = ctc.torque(&q, &z, &z, &z, &z);
    assert!((tau - arm.gravity_load(&q)).amax() < 1e-12);
}

#[test]
fn the_correction_is_subtracted_through_the_inertia() {
    // τ(u) − τ(0) = −M(q) u exactly (the law is affine in u).
    let arm = puma_mpc::robot::Arm::puma560();
    let ctc = ComputedTorque::new(
        arm.clone(),
        Friction::Viscous,
        CoulombModel::DEFAULT,
        FrictionCompensation::default(),
    );
    let (q, qd, qdd_d, u) = state(7);
    let d = ctc.torque(&q, &qd, &qd, &qdd_d, &u)
        - ctc.torque(&q, &qd, &qd, &qdd_d, &JointVector::zeros(6));
    let want = -(arm.inertia(&q, true) * u);
    assert!((d - want).amax() < 1e-12);
}

#[test]
fn friction_settings_change_only_the_friction_term() {
    let arm = puma_mpc::robot::Arm::puma560();
    let (q, qd, _, _) = state(3);
    let none = ComputedTorque::new(
        arm.clone(),
        Friction::None,
        CoulombModel::DEFAULT,
        FrictionCompensation::default(),
    )
    .nonlinear(&q, &qd, &qd);
    let visc = ComputedTorque::new(
        arm.clone(),
        Friction::Viscous,
        CoulombModel::DEFAULT,
        FrictionCompensation::default(),
    )
    .nonlinear(&q, &qd, &qd);
    let expected = JointVector::from_fn(6, |j| arm.joint_viscous(j) * qd[j]);
    assert!((visc - none - expected).amax() < 1e-12);
}

#[test]
fn desired_velocity_compensation_takes_friction_at_qd_desired_only() {
    // Coriolis and gravity at the estimate, viscous and Coulomb at q̇_d:
    // N_desired(q, q̇, q̇_d) = N_none(q, q̇) + B q̇_d + Tc(q̇_d), to
    // rounding (1e-12 relative to the torques, about 1e2 N·m).
    let arm = puma_mpc::robot::Arm::puma560();
    let none = ComputedTorque::new(
        arm.clone(),
        Friction::None,
        CoulombModel::DEFAULT,
        FrictionCompensation::default(),
    );
    let desired = ComputedTorque::new(
        arm.clone(),
        Friction::Full,
        CoulombModel::DEFAULT,
        FrictionCompensation {
            velocity: FrictionVelocity::Desired,
            coulomb_gain: 1.0,
        },
    );
    for seed in 0..20 {
        let (q, qd, qd_d, _) = state(seed);
        let qd_d = qd_d * 0.01; // inside and outside the ramp
        let want = none.nonlinear(&q, &qd, &qd_d)
            + arm.friction_torque(&qd_d, Friction::Viscous)
            + JointVector::from_fn(6, |j| {
                CoulombModel::DEFAULT.torque(arm.joint_coulomb(j), qd_d[j])
            });
        let got = desired.nonlinear(&q, &qd, &qd_d);
        assert!((got - want).amax() < 1e-12 * 1e2, "seed {seed}");
        // and not at the estimate: the two differ where q̇ ≠ q̇_d.
        let at_estimate = desired.nonlinear(&q, &qd, &qd);
        assert!((got - at_estimate).amax() > 1e-3, "seed {seed}");
    }
}

#[test]
fn the_coulomb_gain_scales_only_the_coulomb_part() {
    let arm = puma_mpc::robot::Arm::puma560();
    let with_gain = |gain: f64| {
        ComputedTorque::new(
            arm.clone(),
            Friction::Full,
            CoulombModel::DEFAULT,
            FrictionCompensation {
                velocity: FrictionVelocity::Estimated,
                coulomb_gain: gain,
            },
        )
    };
    let (q, qd, _, _) = state(3);
    let full = with_gain(1.0).nonlinear(&q, &qd, &qd);
    let half = with_gain(0.5).nonlinear(&q, &qd, &qd);
    let zero = with_gain(0.0).nonlinear(&q, &qd, &qd);
    let coulomb = full - zero;
    assert!(coulomb.amax() > 1.0, "the state has Coulomb friction");
    assert!((half - zero - coulomb * 0.5).amax() < 1e-12 * 1e2);
}
