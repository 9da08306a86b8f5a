//! The unit tests of `puma_mpc::robot::chain::kernels`, moved out of
//! `src/robot/chain/kernels.rs` so that `cargo test` compiles the library once.

use nalgebra::Matrix3;
use nalgebra::Matrix4;
use nalgebra::Vector3;
use puma_mpc::robot::chain::JointKind;
use puma_mpc::robot::chain::KinematicChain;
use puma_mpc::robot::dynamics::DynamicsOptions;
use puma_mpc::robot::Arm;
use puma_mpc::robot::QN;

fn state(seed: u64) -> ([f64; 6], [f64; 6], [f64; 6]) {
    // A small deterministic generator: the test needs spread, not quality.
    let mut x = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
    let mut next = || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((x >> 11) as f64 / (1u64 << 53) as f64) * 4.0 - 2.0
    };
    let mut v = || [next(), next(), next(), next(), next(), next()];
    (v(), v(), v())
}

/// On the PUMA's chain (the toolbox fixtures in tests/robot check its
/// values), the entry points agree with each other: forward dynamics
/// inverts RNE (1e-9 relative: M's condition number is ~1e2), M and N
/// together equal M and N apart exactly (same arithmetic), g is N at
/// rest, and the last drawn point is the tip pose's origin (1e-12 m).
#[test]
fn puma_chain_entry_points_agree() {
    let arm = Arm::puma560();
    let chain = arm.chain();
    chain.validate().unwrap();
    let opts = DynamicsOptions::full();
    for seed in 0..20 {
        let (q, qd, qdd) = state(seed);
        let mut tau = [0.0; 6];
        chain.rne_into(&q, &qd, &qdd, &opts, &mut tau);
        let mut qdd_out = [0.0; 6];
        chain.forward_dynamics_into(&q, &qd, &tau, &opts, &mut qdd_out);
        for i in 0..6 {
            assert!((qdd_out[i] - qdd[i]).abs() <= 1e-9 * qdd[i].abs().max(1.0));
        }
        let (mut m, mut n) = ([0.0; 36], [0.0; 6]);
        chain.inertia_and_nonlinear_into(&q, &qd, &opts, &mut m, &mut n);
        let (mut m_alone, mut n_alone) = ([0.0; 36], [0.0; 6]);
        chain.inertia_into(&q, opts.armature, &mut m_alone);
        chain.nonlinear_into(&q, &qd, &opts, &mut n_alone);
        assert_eq!((m, n), (m_alone, n_alone));
        let t = chain.fkine(&q);
        // The PUMA's tool is at the wrist centre's offset, so the drawn
        // points are distinct.
        let mut points = [Vector3::zeros(); 7];
        chain.joint_origins(&q, &mut points);
        let tip = Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
        assert!((points[6] - tip).amax() <= 1e-12);
    }
    let (mut g, mut n) = ([0.0; 6], [0.0; 6]);
    chain.gravity_into(&QN, &mut g);
    let at_rest = DynamicsOptions::full();
    chain.nonlinear_into(&QN, &[0.0; 6], &at_rest, &mut n);
    assert_eq!(g, n);
}

/// A prismatic joint carrying a mass m straight up needs m(g + q̈) and
/// has M = m, whatever its position.
#[test]
fn vertical_prismatic_joint_lifts_its_mass() {
    let m = 2.5;
    let chain = KinematicChain {
        name: "lift".into(),
        joints: vec![puma_mpc::robot::chain::ChainJoint {
            name: "slide".into(),
            kind: JointKind::Prismatic,
            rotation: Matrix3::identity(),
            translation: Vector3::new(0.1, 0.0, 0.2),
            mass: m,
            com: Vector3::new(0.0, 0.3, 0.0),
            inertia: Matrix3::from_diagonal_element(0.01),
            limits: [-1.0, 1.0],
            effort: 100.0,
            velocity: 1.0,
            armature: 0.0,
            viscous: 0.0,
            coulomb_pos: 0.0,
            coulomb_neg: 0.0,
        }],
        tool: Matrix4::identity(),
        gravity: Vector3::new(0.0, 0.0, -9.81),
        root_link: "base".into(),
        tip_link: "carriage".into(),
    };
    chain.validate().unwrap();
    let mut tau = [0.0];
    chain.rne_into(
        &[0.4],
        &[0.7],
        &[1.5],
        &DynamicsOptions::rigid_body(),
        &mut tau,
    );
    assert!((tau[0] - m * (9.81 + 1.5)).abs() < 1e-12);
    let mut mm = [0.0];
    chain.inertia_into(&[0.4], false, &mut mm);
    assert!((mm[0] - m).abs() < 1e-15);
    let t = chain.fkine(&[0.4]);
    assert!((t[(2, 3)] - 0.6).abs() < 1e-15);
}
