//! The unit tests of `puma_mpc::control::torque`, moved out of
//! `src/control/torque.rs` so that `cargo test` compiles the library once.

use puma_mpc::control::constraints::ConstraintSpec;
use puma_mpc::control::constraints::MpcConstraints;
use puma_mpc::control::constraints::OutputConstraints;
use puma_mpc::control::constraints::SoftPenalty;
use puma_mpc::control::discretise::tracking_error_model;
use puma_mpc::control::model::AugState;
use puma_mpc::control::model::AugmentedModel;
use puma_mpc::control::prediction::CondensedPrediction;
use puma_mpc::control::torque::*;
use puma_mpc::qp::ConstraintRhs;
use puma_mpc::reference::RefPoint;
use puma_mpc::robot::DynamicsOptions;
use puma_mpc::robot::JointVector;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const H: f64 = 0.01;

fn prediction(p: usize, m: usize) -> CondensedPrediction {
    let aug = AugmentedModel::from_discrete(&tracking_error_model(H, 6).unwrap());
    CondensedPrediction::new(&aug, p, m, &[50.0; 6], &[60.0; 6]).unwrap()
}

fn model() -> ArmTorqueModel {
    ArmTorqueModel {
        arm: puma_mpc::robot::Arm::puma560(),
        options: DynamicsOptions::full(),
    }
}

fn random6(rng: &mut ChaCha8Rng, a: f64) -> JointVector {
    JointVector::from_fn(6, |_| rng.gen_range(-a..a))
}

/// Every torque row's `Ω_rθ − ω_r` is the torque of the law at move i
/// minus its bound (minus the slack), with M and N evaluated where the
/// module doc says: for the predicted trajectory, at the errors the
/// condensed prediction Z = Ψx + ΘΔU gives for the shifted plan (an
/// independent path to the same model), ė from its differences.
fn check_rows(limits: &TorqueLimits, seed: u64) {
    let (p, m_control) = (20, 4);
    let m = limits.moves.map_or(m_control - 1, |k| k.min(m_control));
    let pred = prediction(p, m_control);
    let base = MpcConstraints::new(
        &pred,
        &ConstraintSpec::reference(OutputConstraints::Soft(None)),
    )
    .unwrap();
    let model = model();
    let mut tc = TorqueConstraints::new(&base, limits, &model, &[50.0; 6], H).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let q = random6(&mut rng, 1.0);
    let reference: Vec<RefPoint> = (0..m)
        .map(|_| RefPoint {
            q: q + random6(&mut rng, 0.05),
            qd: random6(&mut rng, 1.0),
            qdd: random6(&mut rng, 20.0),
        })
        .collect();
    let e_dot = random6(&mut rng, 0.5);
    let u_prev = random6(&mut rng, 5.0);
    let plan: Vec<f64> = (0..6 * m_control)
        .map(|_| rng.gen_range(-3.0..3.0))
        .collect();
    let input = TorqueInput {
        q: &q,
        reference: &reference,
    };
    tc.linearise(&model, &input, &e_dot, &u_prev, Some(&plan));
    tc.write_rows(&u_prev);
    let n_var = tc.qp_data().n_var();
    let theta: Vec<f64> = (0..n_var).map(|_| rng.gen_range(-2.0..2.0)).collect();

    // Where the rows should have evaluated M and N.
    let e0 = reference[0].q - q;
    let mut x = AugState::zeros(18);
    let ed_prev = e_dot - u_prev * H;
    x[..6].copy_from_slice(&(ed_prev * H + u_prev * (0.5 * H * H)));
    x[6..12].copy_from_slice(&(u_prev * H));
    x[12..].copy_from_slice(&e0);
    let mut shifted = vec![0.0; 6 * m_control];
    shifted[..6 * (m_control - 1)].copy_from_slice(&plan[6..]);
    let mut z = vec![0.0; 6 * p];
    pred.predict(&x, &shifted, &mut z);
    let e_at = |i: usize| {
        if i == 0 {
            e0
        } else {
            JointVector::from_fn(6, |j| z[6 * (i - 1) + j])
        }
    };
    let points: Vec<(JointVector, JointVector)> = (0..m)
        .map(|i| match (i, limits.linearisation) {
            (0, _) | (_, TorqueLinearisation::HeldState) => (q, reference[0].qd - e_dot),
            (_, TorqueLinearisation::PredictedTrajectory) => {
                let u_i = u_prev
                    + (0..=i).fold(JointVector::zeros(6), |s, l| {
                        s + JointVector::from_fn(6, |j| shifted[6 * l + j])
                    });
                let ed = (e_at(i + 1) - e_at(i)) / H - u_i * (0.5 * H);
                (reference[i].q - e_at(i), reference[i].qd - ed)
            }
        })
        .collect();

    let data = tc.qp_data();
    let rows = tc.dynamic_rows();
    let mut rhs_all = vec![0.0; data.n_rows()];
    let base_rhs = base.rhs(&x, &u_prev);
    tc.rhs(base_rhs).fill(&mut rhs_all);
    let mut u = u_prev;
    let mut expected = Vec::new();
    let mut lower = Vec::new();
    for i in 0..m {
        u += JointVector::from_fn(6, |j| theta[6 * i + j]);
        let (qi, qdi) = points[i];
        let (mi, ni) = model.inertia_and_nonlinear(&qi, &qdi, &reference[i].qd);
        let tau = mi * (reference[i].qdd - u) + ni;
        for j in 0..6 {
            if limits.torque_max[j].is_finite() {
                let s = tc.slack_column(j, true).map_or(0.0, |c| theta[c]);
                expected.push(tau[j] - limits.torque_max[j] - s);
            }
        }
        for j in 0..6 {
            if limits.torque_min[j].is_finite() {
                let s = tc.slack_column(j, false).map_or(0.0, |c| theta[c]);
                lower.push(limits.torque_min[j] - tau[j] - s);
            }
        }
    }
    expected.extend(lower);
    assert_eq!(expected.len(), rows.len());
    for (r, want) in rows.clone().zip(&expected) {
        let lhs: f64 = (0..n_var)
            .map(|c| data.constraints[(r, c)] * theta[c])
            .sum();
        let got = lhs - rhs_all[r];
        assert!(
            (got - want).abs() <= 1e-9 * want.abs().max(1.0),
            "row {r}: {got} vs {want}"
        );
        let blk = tc.block_of(r);
        assert_ne!(blk, TorqueBlock::Slack);
    }
    // Slack rows −s ≤ 0, then nothing else.
    for (k, r) in (rows.end..data.n_rows()).enumerate() {
        assert_eq!(tc.block_of(r), TorqueBlock::Slack);
        let col = tc.n_base_var() + k;
        let lhs: f64 = (0..n_var)
            .map(|c| data.constraints[(r, c)] * theta[c])
            .sum();
        assert_eq!(lhs, -theta[col]);
        assert_eq!(rhs_all[r], 0.0);
    }
    // The base rows, P's base block and the base ω are the base QP's.
    let b = base.qp_data();
    let mut base_omega = vec![0.0; b.n_rows()];
    base.rhs(&x, &u_prev).fill(&mut base_omega);
    assert_eq!(&rhs_all[..b.n_rows()], &base_omega[..]);
    for c in 0..n_var {
        for r in 0..b.n_rows() {
            let want = if c < b.n_var() {
                b.constraints[(r, c)]
            } else {
                0.0
            };
            assert_eq!(data.constraints[(r, c)], want);
        }
        for r in 0..n_var {
            if r < b.n_var() && c < b.n_var() {
                assert_eq!(data.hessian[(r, c)], b.hessian[(r, c)]);
            }
        }
    }
    // Groups: the base ones, then the torque ones, a partition.
    puma_mpc::qp::check_qp_data(data).unwrap();
    assert_eq!(tc.n_base_groups(), b.groups().len());
    for (g, info) in tc.groups().iter().enumerate() {
        let rows = &data.row_groups[tc.n_base_groups() + g].rows;
        assert_eq!(rows.len(), info.len);
        for (t, &r) in rows.iter().enumerate() {
            assert_eq!(r, info.first_row + info.stride * t);
            assert_eq!(tc.block_of(r), info.block);
        }
    }
}

#[test]
fn rows_bound_the_law_s_torque_at_every_move() {
    let mut limits = TorqueLimits::puma560();
    // The default (m − 1 moves), every move, more than m (= m).
    check_rows(&limits, 21);
    limits.moves = Some(9);
    check_rows(&limits, 22);
    limits.moves = Some(4);
    for (seed, lin) in [
        (1, TorqueLinearisation::PredictedTrajectory),
        (2, TorqueLinearisation::HeldState),
    ] {
        limits.linearisation = lin;
        check_rows(&limits, seed);
        limits.kind = TorqueConstraintKind::Hard;
        check_rows(&limits, seed + 10);
        limits.kind = TorqueConstraintKind::default();
    }
    // Some joints without bounds, asymmetric ones elsewhere.
    limits.torque_max[1] = f64::INFINITY;
    limits.torque_min[4] = f64::NEG_INFINITY;
    limits.torque_min[0] = -10.0;
    limits.torque_max[0] = 40.0;
    check_rows(&limits, 5);
}

#[test]
fn the_pattern_of_set_up_holds_every_pose_s_non_zeros() {
    let pred = prediction(10, 3);
    let base = MpcConstraints::new(&pred, &ConstraintSpec::unconstrained()).unwrap();
    let model = model();
    let mut tc =
        TorqueConstraints::new(&base, &TorqueLimits::puma560(), &model, &[50.0; 6], H).unwrap();
    let pattern = tc.dynamic_row_block().to_owned();
    let n_base_var = tc.n_base_var();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..50 {
        let q = random6(&mut rng, 3.0);
        let reference = [RefPoint {
            q,
            qd: random6(&mut rng, 2.0),
            qdd: random6(&mut rng, 50.0),
        }];
        let input = TorqueInput {
            q: &q,
            reference: &reference,
        };
        tc.linearise(
            &model,
            &input,
            &random6(&mut rng, 1.0),
            &JointVector::zeros(6),
            None,
        );
        tc.write_rows(&JointVector::from([0.0; 6]));
        let rows = tc.dynamic_row_block();
        for c in 0..rows.ncols() {
            for r in 0..rows.nrows() {
                if rows[(r, c)] != 0.0 {
                    assert_ne!(pattern[(r, c)], 0.0, "entry ({r}, {c}) outside the pattern");
                }
            }
        }
    }
    // Each row touches every joint's moves up to its own: M is full.
    // Default: torque rows on m − 1 = 2 of the 3 moves.
    let moves = 2;
    assert_eq!(pattern.nrows(), 2 * 6 * moves);
    for r in 0..pattern.nrows() {
        let i = (r % (6 * moves)) / 6;
        for c in 0..n_base_var {
            assert_eq!(pattern[(r, c)] != 0.0, c < 6 * (i + 1), "({r}, {c})");
        }
    }
}

#[test]
fn feasibility_corrections_are_what_the_feed_forward_needs_and_shift_the_move_penalty() {
    let pred = prediction(10, 4);
    let base = MpcConstraints::new(&pred, &ConstraintSpec::unconstrained()).unwrap();
    let model = model();
    let mut limits = TorqueLimits::puma560();
    limits.linearisation = TorqueLinearisation::HeldState;
    let mut tc = TorqueConstraints::new(&base, &limits, &model, &[50.0; 6], H).unwrap();
    let q = JointVector::from([0.1, 0.4, -0.6, 0.2, 0.5, -0.3]);
    let qd = JointVector::from([0.5, -0.2, 0.3, 0.0, 0.1, 0.2]);
    // Feasible: a gentle reference needs no correction, exactly.
    let gentle = [RefPoint {
        q,
        qd,
        qdd: JointVector::repeat(6, 0.5),
    }];
    let input = TorqueInput {
        q: &q,
        reference: &gentle,
    };
    tc.linearise(
        &model,
        &input,
        &JointVector::zeros(6),
        &JointVector::zeros(6),
        None,
    );
    tc.write_rows(&JointVector::from([0.0; 6]));
    assert!(tc
        .feasibility_corrections()
        .iter()
        .all(|f| f.iter().all(|&v| v == 0.0)));
    let uwt = [60.0, 60.0, 60.0, 65.0, 60.0, 60.0];
    let mut q_lin = vec![1.5; tc.qp_data().n_var()];
    let before = q_lin.clone();
    tc.shift_linear_term(&uwt, &mut q_lin);
    assert_eq!(q_lin, before);

    // Infeasible on joints 1 and 4 at the later moves.
    let steep: Vec<RefPoint> = (0..3)
        .map(|i| RefPoint {
            q,
            qd,
            qdd: JointVector::from([100.0 * i as f64, 1.0, 0.0, -150.0 * i as f64, 0.0, 2.0]),
        })
        .collect();
    let input = TorqueInput {
        q: &q,
        reference: &steep,
    };
    tc.linearise(
        &model,
        &input,
        &JointVector::zeros(6),
        &JointVector::zeros(6),
        None,
    );
    tc.write_rows(&JointVector::from([0.0; 6]));
    let (mq, nq) = model.inertia_and_nonlinear(&q, &qd, &qd);
    let f = tc.feasibility_corrections().to_vec();
    assert_eq!(f.len(), 3);
    for (i, fi) in f.iter().enumerate() {
        let tau = mq * steep[i].qdd + nq;
        let excess = JointVector::from_fn(6, |j| {
            tau[j] - tau[j].clamp(limits.torque_min[j], limits.torque_max[j])
        });
        // M f = τ_ff − sat(τ_ff) (to the rounding of a 6 × 6 solve).
        assert!(
            (mq * fi - excess).amax() <= 1e-9 * excess.amax().max(1.0),
            "move {i}"
        );
        // And the corrected feed-forward is within the limits.
        let corrected = mq * (steep[i].qdd - fi) + nq;
        for j in 0..6 {
            assert!(corrected[j] <= limits.torque_max[j] + 1e-9);
            assert!(corrected[j] >= limits.torque_min[j] - 1e-9);
        }
    }
    assert_eq!(f[0], JointVector::zeros(6));
    assert!(f[2][0] > 0.0 && f[2][3] < 0.0);
    // q_i −= 2 R (f_i − f_{i−1}), f_{−1} = 0 at the first sample.
    let mut q_lin = vec![0.0; tc.qp_data().n_var()];
    tc.shift_linear_term(&uwt, &mut q_lin);
    for i in 0..3 {
        let prev = if i == 0 {
            JointVector::zeros(6)
        } else {
            f[i - 1]
        };
        for j in 0..6 {
            let want = -2.0 * uwt[j] * (f[i][j] - prev[j]);
            assert_eq!(q_lin[6 * i + j], want, "move {i} joint {j}");
        }
    }
    assert!(q_lin[18..].iter().all(|&v| v == 0.0));
    // Next sample: Δf_0 is taken against this sample's f_0; without the
    // option nothing changes.
    tc.end_sample();
    limits.feasibility_feedforward = false;
    let off = TorqueConstraints::new(&base, &limits, &model, &[50.0; 6], H).unwrap();
    let mut q_off = vec![0.25; off.qp_data().n_var()];
    off.shift_linear_term(&uwt, &mut q_off);
    assert!(q_off.iter().all(|&v| v == 0.25));
}

#[test]
fn unusable_torque_limits_are_clear_errors() {
    let base = TorqueLimits::puma560();
    assert!(base.validate().is_ok());
    assert_eq!(base.torque_max, JointVector::from(PUMA560_MAX_TORQUE));
    assert_eq!(base.torque_min[1], -186.4);
    let mut cases = Vec::new();
    let mut l = base.clone();
    l.torque_min[2] = f64::NAN;
    cases.push((l, "torque_min[2]: is NaN"));
    let mut l = base.clone();
    l.torque_max[3] = -30.0;
    cases.push((l, "torque_min[3]: -24.2 must be below torque_max = -30"));
    let mut l = base.clone();
    l.torque_min[0] = f64::INFINITY;
    cases.push((l, "+inf"));
    let mut l = base.clone();
    l.torque_max[5] = f64::NEG_INFINITY;
    cases.push((l, "-inf"));
    let mut l = base.clone();
    l.kind = TorqueConstraintKind::Soft(Some(SoftPenalty {
        linear: 1.0,
        quadratic: 0.0,
    }));
    cases.push((l, "quadratic = 0"));
    for (limits, needle) in cases {
        let err = limits.validate().unwrap_err().to_string();
        assert!(err.contains(needle), "{err:?} should mention {needle:?}");
    }
}

#[test]
fn limits_read_from_toml_with_defaults() {
    let l: TorqueLimits = toml::from_str(
        "torque_min = [-1, -2, -3, -4, -5, -6]\ntorque_max = [1, 2, 3, 4, 5, 6]\nkind = \"hard\"\nlinearisation = \"held-state\"\n",
    )
    .unwrap();
    assert_eq!(l.kind, TorqueConstraintKind::Hard);
    assert_eq!(l.linearisation, TorqueLinearisation::HeldState);
    let l: TorqueLimits =
        toml::from_str("torque_min = [-1, -2, -3, -4, -5, -6]\ntorque_max = [1, 2, 3, 4, 5, 6]\n")
            .unwrap();
    assert_eq!(l.kind, TorqueConstraintKind::Soft(None));
    assert_eq!(l.linearisation, TorqueLinearisation::PredictedTrajectory);
    assert!(toml::from_str::<TorqueLimits>(
        "torque_min = [0,0,0,0,0,0]\ntorque_max = [1,1,1,1,1,1]\ntypo = 1\n"
    )
    .is_err());
}
