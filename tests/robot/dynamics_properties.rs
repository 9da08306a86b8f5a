//! Properties of the model that hold for any state: forward dynamics inverts
//! inverse dynamics, CRBA agrees with RNE, payload and scaling act as
//! physics says, and the plant integrator behaves as documented.

use nalgebra::{Vector3, Vector6};
use puma_mpc::robot::{
    puma560, Arm, CoulombModel, DynamicsOptions, Friction, JointMatrix, JointState, JointVector,
    KinematicChain, QuinticMove, Rk4Integrator, SerialArm, QN, QR, QZ,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ALL_OPTIONS: [DynamicsOptions; 6] = [
    DynamicsOptions::full(),
    DynamicsOptions {
        friction: Friction::Viscous,
        armature: true,
        gravity: true,
    },
    DynamicsOptions {
        friction: Friction::None,
        armature: true,
        gravity: true,
    },
    DynamicsOptions {
        friction: Friction::None,
        armature: true,
        gravity: false,
    },
    DynamicsOptions::rigid_body(),
    DynamicsOptions {
        friction: Friction::Full,
        armature: false,
        gravity: false,
    },
];

fn random_state(rng: &mut ChaCha8Rng, arm: &Arm) -> (JointVector, JointVector) {
    let (lo, hi) = arm.joint_limits();
    let q = JointVector::from_fn(6, |j| rng.gen_range(lo[j]..hi[j]));
    let qd = JointVector::from_fn(6, |_| rng.gen_range(-2.0..2.0));
    (q, qd)
}

fn uniform(rng: &mut ChaCha8Rng, bound: f64) -> JointVector {
    JointVector::from_fn(6, |_| rng.gen_range(-bound..bound))
}

fn rel_err(a: &JointVector, b: &JointVector) -> f64 {
    (*a - *b).amax() / b.amax().max(1.0)
}

/// The unit vector e_i of six joints, times `v`.
fn ith(i: usize, v: f64) -> JointVector {
    JointVector::from_fn(6, |j| if j == i { v } else { 0.0 })
}

#[test]
fn forward_dynamics_inverts_inverse_dynamics() {
    // Both directions, 200 seeded random states per option set. Tolerance
    // 1e-9 relative to max(1, |τ|): M's condition number is ~1e2, so the
    // round-off of the solve stays near 1e-13.
    let arm = puma560();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for opts in ALL_OPTIONS {
        for _ in 0..200 {
            let (q, qd) = random_state(&mut rng, &arm);
            let tau = uniform(&mut rng, 50.0);
            let qdd = arm.forward_dynamics(&q, &qd, &tau, &opts);
            let back = arm.rne(&q, &qd, &qdd, &opts);
            assert!(
                rel_err(&back, &tau) < 1e-9,
                "{opts:?}: τ {tau:?} → {back:?}"
            );

            let qdd = uniform(&mut rng, 5.0);
            let tau = arm.rne(&q, &qd, &qdd, &opts);
            let back = arm.forward_dynamics(&q, &qd, &tau, &opts);
            assert!(
                rel_err(&back, &qdd) < 1e-9,
                "{opts:?}: q̈ {qdd:?} → {back:?}"
            );
        }
    }
}

#[test]
fn crba_matches_rne_columns_and_is_positive_definite() {
    // Column i of M is the RNE torque for q̈ = e_i at rest without gravity.
    let arm = puma560();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let opts = DynamicsOptions {
        friction: Friction::None,
        armature: true,
        gravity: false,
    };
    for _ in 0..100 {
        let (q, _) = random_state(&mut rng, &arm);
        let m = arm.inertia(&q, true).to_matrix6();
        let mut by_rne = JointMatrix::zeros(6);
        for j in 0..6 {
            let column = arm.rne(&q, &JointVector::zeros(6), &ith(j, 1.0), &opts);
            for i in 0..6 {
                by_rne[(i, j)] = column[i];
            }
        }
        let by_rne = by_rne.to_matrix6();
        assert!((m - by_rne).amax() < 1e-12, "{m} vs {by_rne}");
        assert!((m - m.transpose()).amax() == 0.0);
        assert!(m.cholesky().is_some());
    }
}

#[test]
fn nonlinear_torque_and_combined_evaluation_agree() {
    let arm = puma560();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for opts in ALL_OPTIONS {
        let (q, qd) = random_state(&mut rng, &arm);
        let n = arm.nonlinear_torque(&q, &qd, &opts);
        assert!((n - arm.rne(&q, &qd, &JointVector::zeros(6), &opts)).amax() < 1e-12);
        let (m, n2) = arm.inertia_and_nonlinear(&q, &qd, &opts);
        assert_eq!(m, arm.inertia(&q, opts.armature));
        assert_eq!(n, n2);
    }
}

#[test]
fn rne_coulomb_is_zero_at_rest_and_signed_otherwise() {
    let arm = puma560();
    let q = JointVector::from(QR);
    let full = DynamicsOptions::full();
    let viscous = DynamicsOptions {
        friction: Friction::Viscous,
        ..full
    };
    let zero = JointVector::zeros(6);
    assert_eq!(
        arm.rne(&q, &zero, &zero, &full),
        arm.rne(&q, &zero, &zero, &viscous)
    );
    let qd = JointVector::from_fn(6, |j| if j % 2 == 0 { 1e-300 } else { -1e-300 });
    let diff = arm.rne(&q, &qd, &zero, &full) - arm.rne(&q, &qd, &zero, &viscous);
    for (j, l) in SerialArm::puma560().links.iter().enumerate() {
        // The DH table's motor side, referred to the joint side: |G| Tc±.
        let (pos, neg) = l.joint_coulomb();
        let want = if j % 2 == 0 { pos } else { neg };
        assert!(
            (diff[j] - want).abs() < 1e-12,
            "joint {j}: {} vs {want}",
            diff[j]
        );
    }
}

/// Positional Jacobian of a point fixed in the flange, by central differences.
fn point_jacobian(arm: &Arm, q: &Vector6<f64>, offset: &Vector3<f64>) -> nalgebra::Matrix3x6<f64> {
    let point = |q: &Vector6<f64>| {
        let t = arm.fkine(q.as_slice());
        (t * offset.push(1.0)).xyz()
    };
    let h = 1e-6;
    nalgebra::Matrix3x6::from_fn(|r, j| {
        let dq = Vector6::ith(j, h);
        (point(&(q + dq))[r] - point(&(q - dq))[r]) / (2.0 * h)
    })
}

#[test]
fn payload_adds_a_point_mass() {
    // Independent check through kinematics: a point mass m at p(q) adds
    // m Jᵀ J to M and m Jᵀ (−gravity) to g. Central differences with h = 1e-6
    // are accurate to ~1e-9 in J, hence the 1e-7 tolerance.
    let arm = puma560();
    let offset = Vector3::new(0.02, -0.03, 0.1);
    let mass = 2.5;
    let loaded = arm.with_payload(mass, offset);
    assert!((loaded.chain().joints[5].mass - (0.09 + 2.5)).abs() < 1e-15);
    assert!(loaded.chain().validate().is_ok());
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..20 {
        let (q, _) = random_state(&mut rng, &arm);
        let j = point_jacobian(&arm, &q.to_vector6(), &offset);
        let dm = loaded.inertia(&q, true).to_matrix6() - arm.inertia(&q, true).to_matrix6();
        assert!((dm - j.transpose() * j * mass).amax() < 1e-7, "{dm}");
        let dg = (loaded.gravity_load(&q) - arm.gravity_load(&q)).to_vector6();
        let want = j.transpose() * (-arm.chain().gravity) * mass;
        assert!((dg - want).amax() < 1e-7, "{dg} vs {want}");
    }
    // A zero payload changes nothing.
    assert_eq!(arm.with_payload(0.0, offset), arm);
}

#[test]
fn a_urdf_arms_payload_sits_in_its_tip_frame() {
    // Issue 29: `payload_offset` is in the tip frame, the frame `dynamics
    // --quantity pose` gives: the PUMA's flange (above), a URDF arm's tip
    // link. A point mass m at p(q) = T_tip(q)·offset adds m Jᵀ(−gravity) to
    // g (J by central differences, h = 1e-6: 1e-7, as above).
    let arms = [
        ("ur5.urdf", None, vec![0.3, -1.2, 1.5, -1.9, -1.57, 0.4]),
        (
            "panda.urdf",
            Some("panda_hand"),
            vec![0.2, -0.785, 0.1, -2.356, 0.3, 1.571, 0.785],
        ),
    ];
    for (file, tip, q) in arms {
        let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
            .join("data/robots")
            .join(file);
        let opts = puma_mpc::robot::UrdfOptions {
            tip: tip.map(str::to_string),
            ..Default::default()
        };
        let arm = Arm::from(puma_mpc::robot::load_urdf(&path, &opts).unwrap().chain);
        let n = arm.dof();
        let offset = Vector3::new(0.02, -0.03, 0.1);
        let mass = 2.5;
        let loaded = arm.with_payload(mass, offset);
        let point = |q: &[f64]| (arm.fkine(q) * offset.push(1.0)).xyz();
        let h = 1e-6;
        let jacobian: Vec<Vector3<f64>> = (0..n)
            .map(|j| {
                let (mut a, mut b) = (q.clone(), q.clone());
                a[j] += h;
                b[j] -= h;
                (point(&a) - point(&b)) / (2.0 * h)
            })
            .collect();
        let qv = JointVector::from_slice(&q);
        let dg = loaded.gravity_load(&qv) - arm.gravity_load(&qv);
        for j in 0..n {
            let want = jacobian[j].dot(&(-arm.chain().gravity)) * mass;
            assert!(
                (dg[j] - want).abs() < 1e-7,
                "{file} joint {j}: {} vs {want}",
                dg[j]
            );
        }
    }
}

#[test]
fn scaled_inertia_scales_rigid_body_torques() {
    let arm = puma560();
    let scaled = arm.with_scaled_inertia(1.3);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let opts = DynamicsOptions::rigid_body();
    for _ in 0..20 {
        let (q, qd) = random_state(&mut rng, &arm);
        let qdd = uniform(&mut rng, 3.0);
        let want = arm.rne(&q, &qd, &qdd, &opts) * 1.3;
        assert!(rel_err(&scaled.rne(&q, &qd, &qdd, &opts), &want) < 1e-12);
    }
    // Motors and friction are not link inertia.
    assert_eq!(scaled.armature(), arm.armature());
}

#[test]
fn validate_rejects_unphysical_tables() {
    assert!(SerialArm::puma560().validate().is_ok());
    let mut arm = SerialArm::puma560();
    arm.links[2].mass = -1.0;
    assert_eq!(arm.validate().unwrap_err().link, 3);
    let mut arm = SerialArm::puma560();
    arm.links[1].inertia[(0, 0)] = -0.1;
    assert!(arm
        .validate()
        .unwrap_err()
        .reason
        .contains("negative principal"));
    let mut arm = SerialArm::puma560();
    arm.links[3].inertia[(0, 1)] = 0.01;
    assert!(arm.validate().unwrap_err().reason.contains("symmetric"));
    let mut arm = SerialArm::puma560();
    arm.gravity.z = f64::NAN;
    assert_eq!(arm.validate().unwrap_err().link, 0);
}

#[test]
#[allow(clippy::approx_constant)]
fn named_poses_and_limits() {
    let arm = puma560();
    let (lo, hi) = arm.joint_limits();
    for pose in [QZ, QR, QN] {
        for j in 0..6 {
            assert!(lo[j] <= pose[j] && pose[j] <= hi[j], "{pose:?} joint {j}");
        }
    }
    assert_eq!(QN[2], -std::f64::consts::PI);
    // PARAMS.md's qlim, as printed there (repr of the stored doubles).
    let want_hi = [
        2.792526803190927,
        3.9269908169872414,
        0.7853981633974483,
        2.9670597283903604,
        1.7453292519943295,
        4.642575810304916,
    ];
    let want_lo = [
        -2.792526803190927,
        -0.7853981633974483,
        -3.9269908169872414,
        -1.9198621771937625,
        -1.7453292519943295,
        -4.642575810304916,
    ];
    assert_eq!(lo, JointVector::from(want_lo));
    assert_eq!(hi, JointVector::from(want_hi));
}

#[test]
fn rk4_is_fourth_order() {
    // Global error over one period from halving the step should shrink ~16×.
    let arm = Arm::puma560();
    let opts = DynamicsOptions {
        friction: Friction::Viscous,
        ..DynamicsOptions::full()
    };
    let start = JointState {
        q: JointVector::from(QN),
        qd: JointVector::from([0.5, -0.4, 0.3, 1.0, -0.8, 1.5]),
    };
    let tau = arm.gravity_load(&start.q) + JointVector::from([10.0, -20.0, 5.0, 0.5, -0.3, 0.2]);
    let run = |h: f64| {
        let mut s = start;
        Rk4Integrator::new(h).advance(&arm, &opts, &mut s, &tau, &JointVector::zeros(6), 0.05);
        s
    };
    let fine = run(1e-5);
    let e1 = (run(5e-3).q - fine.q).amax();
    let e2 = (run(2.5e-3).q - fine.q).amax();
    let ratio = e1 / e2;
    assert!(
        (11.0..22.0).contains(&ratio),
        "error ratio {ratio} ({e1:e} / {e2:e})"
    );
}

#[test]
fn disturbance_acts_against_the_motor_torque() {
    let arm = Arm::puma560();
    let opts = DynamicsOptions::full();
    let start = JointState {
        q: JointVector::from(QN),
        qd: JointVector::repeat(6, 0.3),
    };
    let tau = JointVector::from([20.0, 30.0, 10.0, 1.0, 0.5, 0.2]);
    let dist = JointVector::from([3.0, -2.0, 1.0, 0.1, 0.0, -0.05]);
    let mut a = start;
    let mut b = start;
    let mut rk4 = Rk4Integrator::new(1e-4);
    rk4.advance(&arm, &opts, &mut a, &tau, &dist, 0.01);
    rk4.advance(
        &arm,
        &opts,
        &mut b,
        &(tau - dist),
        &JointVector::zeros(6),
        0.01,
    );
    assert_eq!(a, b);
    assert!((a.q - start.q).amax() > 1e-4);
}

#[test]
fn steps_for_handles_rounding_and_bad_periods() {
    let rk4 = Rk4Integrator::new(1e-4);
    assert_eq!(rk4.steps_for(0.01), 100);
    assert_eq!(rk4.steps_for(0.01 + 1e-16), 100);
    assert_eq!(rk4.steps_for(0.01005), 101);
    assert_eq!(rk4.steps_for(1e-6), 1);
    assert_eq!(rk4.steps_for(0.0), 0);
    assert_eq!(rk4.steps_for(f64::NAN), 0);
    let mut s = JointState {
        q: JointVector::zeros(6),
        qd: JointVector::zeros(6),
    };
    let before = s;
    let mut r = rk4;
    r.advance(
        &Arm::puma560(),
        &DynamicsOptions::full(),
        &mut s,
        &JointVector::repeat(6, 1.0),
        &JointVector::zeros(6),
        -1.0,
    );
    assert_eq!(s, before);
}

#[test]
fn coulomb_ramp_equals_exact_model_outside_its_band() {
    let arm = puma560();
    let opts = DynamicsOptions::full();
    let rk4 = Rk4Integrator::new(1e-4);
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for _ in 0..50 {
        let (q, mut qd) = random_state(&mut rng, &arm);
        for v in qd.iter_mut() {
            // At least the band away from zero.
            *v += 0.011f64.copysign(*v);
        }
        let tau = uniform(&mut rng, 30.0);
        let got = rk4.acceleration(&arm, &opts, &q, &qd, &tau);
        let want = arm.forward_dynamics(&q, &qd, &tau, &opts);
        assert!(rel_err(&got, &want) < 1e-12);
    }
}

#[test]
fn coulomb_ramp_is_continuous_and_zero_at_rest() {
    let levels = (24.7, -27.2);
    let ramp = CoulombModel::Ramp {
        velocity_band: 0.01,
    };
    assert_eq!(ramp.torque(levels, 0.0), 0.0);
    assert!((ramp.torque(levels, 0.005) - 12.35).abs() < 1e-12);
    assert!((ramp.torque(levels, -0.005) + 13.6).abs() < 1e-12);
    assert_eq!(ramp.torque(levels, 0.01), 24.7);
    assert_eq!(ramp.torque(levels, -3.0), -27.2);
    // Lipschitz with slope max|Tc|/δ everywhere: no jump.
    let mut v = -0.02;
    while v < 0.02 {
        let dv = 1e-5;
        let jump = (ramp.torque(levels, v + dv) - ramp.torque(levels, v)).abs();
        assert!(jump <= 27.2 / 0.01 * dv * (1.0 + 1e-9));
        v += dv;
    }
    assert_eq!(CoulombModel::Exact.torque(levels, 0.0), 0.0);
    assert_eq!(CoulombModel::Exact.torque(levels, 1e-300), 24.7);
}

#[test]
fn below_breakaway_the_arm_creeps_within_the_band() {
    // Holding torque g(q) plus half the positive Coulomb level on every joint:
    // an exact stick-slip model would stay at rest; the ramp must creep at
    // under δ/2 (plus the tiny change of g along the creep).
    let arm = puma560();
    let opts = DynamicsOptions::full();
    let band = 0.01;
    let mut rk4 = Rk4Integrator {
        substep: 1e-4,
        coulomb: CoulombModel::Ramp {
            velocity_band: band,
        },
    };
    let q0 = JointVector::from(QN);
    let mut state = JointState {
        q: q0,
        qd: JointVector::zeros(6),
    };
    let push = JointVector::from_fn(6, |j| 0.5 * arm.joint_coulomb(j).0);
    let min = |v: &JointVector| v.iter().copied().fold(f64::INFINITY, f64::min);
    for _ in 0..100 {
        let tau = arm.gravity_load(&q0) + push;
        rk4.advance(&arm, &opts, &mut state, &tau, &JointVector::zeros(6), 0.01);
        assert!(state.qd.amax() < 0.55 * band, "creep speed {:?}", state.qd);
        assert!(
            min(&state.qd) > -1e-3 * band,
            "moves backwards {:?}",
            state.qd
        );
    }
    assert!((state.q - q0).amax() < 0.55 * band * 1.0);
    // It does creep, forwards (a ramp cannot hold a torque at rest).
    assert!(min(&state.qd) > 0.0);
}

#[test]
fn quintic_move_is_rest_to_rest() {
    let m = QuinticMove {
        start: Vector6::from(QZ),
        end: Vector6::from(QN),
        duration: 2.0,
    };
    let (q0, qd0, qdd0) = m.sample(0.0);
    let (q1, qd1, qdd1) = m.sample(2.0);
    assert_eq!(q0, Vector6::from(QZ));
    assert!((q1 - Vector6::from(QN)).amax() < 1e-15);
    assert!(qd0.amax() == 0.0 && qdd0.amax() == 0.0);
    assert!(qd1.amax() < 1e-15 && qdd1.amax() < 1e-12);
    // Derivatives agree with central differences of the samples.
    let h = 1e-6;
    for t in [0.3, 1.0, 1.7] {
        let (qa, qda, _) = m.sample(t - h);
        let (qb, qdb, _) = m.sample(t + h);
        let (_, qd, qdd) = m.sample(t);
        assert!(((qb - qa) / (2.0 * h) - qd).amax() < 1e-8);
        assert!(((qdb - qda) / (2.0 * h) - qdd).amax() < 1e-7);
    }
}

#[test]
fn arbitrary_twists_and_offsets_use_general_trigonometry() {
    // A DH table with twists off the ±π/2 grid and non-zero offsets must
    // convert to a chain that agrees with the same arm expressed through q
    // (offset), and whose CRBA and RNE agree.
    let mut table = SerialArm::puma560();
    table.links[1].alpha = 0.3;
    table.links[3].alpha = -1.1;
    let mut shifted = table;
    shifted.links[2].offset = 0.25;
    let arm = Arm::from(KinematicChain::from_serial_arm(&table, "twisted"));
    let shifted = Arm::from(KinematicChain::from_serial_arm(&shifted, "shifted"));
    let q = JointVector::from([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
    let mut q_plus = q;
    q_plus[2] += 0.25;
    assert!((shifted.fkine(&q) - arm.fkine(&q_plus)).amax() < 1e-15);
    let opts = DynamicsOptions::full();
    let qd = JointVector::repeat(6, 0.7);
    let qdd = JointVector::repeat(6, -0.4);
    let tau = arm.rne(&q, &qd, &qdd, &opts);
    let back = arm.forward_dynamics(&q, &qd, &tau, &opts);
    assert!((back - qdd).amax() < 1e-10);
    let m = arm.inertia(&q, false);
    let no_g = DynamicsOptions {
        friction: Friction::None,
        armature: false,
        gravity: false,
    };
    let col = arm.rne(&q, &JointVector::zeros(6), &ith(4, 1.0), &no_g);
    for i in 0..6 {
        assert!((m[(i, 4)] - col[i]).abs() < 1e-13);
    }
}
