//! The unit tests of `puma_mpc::control::constraints`, moved out of
//! `src/control/constraints.rs` so that `cargo test` compiles the library once.
// Index loops mirror the sums of the formulas they check.
#![allow(clippy::needless_range_loop)]

use puma_mpc::control::constraints::*;
use puma_mpc::control::discretise::tracking_error_model;
use puma_mpc::control::model::AugState;
use puma_mpc::control::model::AugmentedModel;
use puma_mpc::control::prediction::CondensedPrediction;
use puma_mpc::qp::ConstraintRhs;
use puma_mpc::robot::JointVector;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn prediction(p: usize, m: usize) -> CondensedPrediction {
    let aug = AugmentedModel::from_discrete(&tracking_error_model(0.01, 6).unwrap());
    CondensedPrediction::new(&aug, p, m, &[50.0; 6], &[60.0; 6]).unwrap()
}

/// Every row's `Ω_rθ − ω_r` equals the constraint it stands for,
/// evaluated directly from u(k+i) = u(k−1) + Σ Δu and the predicted z.
fn check_rows_against_direct_evaluation(spec: &ConstraintSpec, p: usize, m: usize) {
    let pred = prediction(p, m);
    let cons = MpcConstraints::new(&pred, spec).unwrap();
    let data = cons.qp_data();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let x = AugState::from_fn(18, |_| rng.gen_range(-1.0..1.0));
    let u_prev: [f64; 6] = std::array::from_fn(|_| rng.gen_range(-5.0..5.0));
    let theta: Vec<f64> = (0..cons.n_var())
        .map(|_| rng.gen_range(-2.0..2.0))
        .collect();
    let nu = cons.n_moves();
    let mut z = vec![0.0; 6 * p];
    pred.predict(&x, &theta[..nu], &mut z);
    let rhs = cons.rhs(&x, &JointVector::from(u_prev));
    let mut omega = vec![0.0; cons.n_rows()];
    rhs.fill(&mut omega);
    let mut expected_rows = Vec::new();
    for b in ConstraintBlock::ALL {
        for r in cons.block_rows(b) {
            assert_eq!(cons.block_of(r), b);
        }
    }
    let slack = |j: usize, up: bool| cons.slack_column(j, up).map_or(0.0, |c| theta[c]);
    for i in 0..m {
        for j in 0..6 {
            let u: f64 = u_prev[j] + (0..=i).map(|l| theta[6 * l + j]).sum::<f64>();
            if spec.u_max[j].is_finite() {
                expected_rows.push((ConstraintBlock::UUpper, u - spec.u_max[j]));
            }
        }
    }
    for i in 0..m {
        for j in 0..6 {
            let u: f64 = u_prev[j] + (0..=i).map(|l| theta[6 * l + j]).sum::<f64>();
            if spec.u_min[j].is_finite() {
                expected_rows.push((ConstraintBlock::ULower, spec.u_min[j] - u));
            }
        }
    }
    for (block, sign) in [
        (ConstraintBlock::DuUpper, 1.0),
        (ConstraintBlock::DuLower, -1.0),
    ] {
        for i in 0..m {
            for j in 0..6 {
                if spec.du_max[j].is_finite() {
                    expected_rows.push((block, sign * theta[6 * i + j] - spec.du_max[j]));
                }
            }
        }
    }
    for i in 0..p {
        for j in 0..6 {
            if spec.z_max[j].is_finite() {
                let v = z[6 * i + j] - spec.z_max[j] - slack(j, true);
                expected_rows.push((ConstraintBlock::ZUpper, v));
            }
        }
    }
    for i in 0..p {
        for j in 0..6 {
            if spec.z_min[j].is_finite() {
                let v = spec.z_min[j] - z[6 * i + j] - slack(j, false);
                expected_rows.push((ConstraintBlock::ZLower, v));
            }
        }
    }
    for c in nu..cons.n_var() {
        expected_rows.push((ConstraintBlock::Slack, -theta[c]));
    }
    assert_eq!(expected_rows.len(), cons.n_rows());
    for (r, (block, want)) in expected_rows.iter().enumerate() {
        let lhs: f64 = (0..cons.n_var())
            .map(|c| data.constraints[(r, c)] * theta[c])
            .sum();
        assert_eq!(cons.block_of(r), *block, "row {r}");
        let got = lhs - omega[r];
        assert!(
            (got - want).abs() < 1e-12 * want.abs().max(1.0),
            "row {r}: {got} vs {want}"
        );
        assert!((rhs.value(r) - omega[r]).abs() <= 1e-15 * omega[r].abs().max(1.0));
    }
    // Groups: a partition, each group one (block, joint), rows as described.
    let mut seen = vec![0; cons.n_rows()];
    assert_eq!(cons.groups().len(), data.row_groups.len());
    for (g, rows) in cons.groups().iter().zip(&data.row_groups) {
        assert_eq!(rows.rows.len(), g.len);
        for (t, &r) in rows.rows.iter().enumerate() {
            assert_eq!(r, g.first_row + g.stride * t);
            assert_eq!(cons.block_of(r), g.block);
            assert_eq!(cons.rows[r].joint, g.joint);
            seen[r] += 1;
        }
    }
    assert!(seen.iter().all(|&s| s == 1));
    puma_mpc::qp::check_qp_data(data).unwrap();
}

/// The measured fit of the output rows' quadratic tail (issue 31.7)
/// keeps the closed-form search on the controller's own model, at the
/// paper's rate and horizon and at 1 ms with a 1.5 s look-ahead.
#[test]
fn the_double_integrators_output_rows_keep_their_search_at_both_rates() {
    for (h, p) in [(0.01, 150), (0.001, 1500)] {
        let aug = AugmentedModel::from_discrete(&tracking_error_model(h, 6).unwrap());
        let pred = CondensedPrediction::new(&aug, p, 6, &[50.0; 6], &[60.0; 6]).unwrap();
        let spec = ConstraintSpec::reference(OutputConstraints::Hard);
        let c = MpcConstraints::new(&pred, &spec).unwrap();
        assert_eq!(c.output_searches(), 6, "h = {h}, p = {p}");
    }
}

#[test]
fn rows_are_the_constraints_they_stand_for_with_all_bounds() {
    check_rows_against_direct_evaluation(
        &ConstraintSpec::reference(OutputConstraints::Hard),
        20,
        4,
    );
    check_rows_against_direct_evaluation(
        &ConstraintSpec::reference(OutputConstraints::Soft(None)),
        20,
        4,
    );
}

#[test]
fn infinite_bounds_emit_no_rows_and_no_slacks() {
    let mut spec = ConstraintSpec::unconstrained();
    let pred = prediction(20, 4);
    let cons = MpcConstraints::new(&pred, &spec).unwrap();
    assert_eq!((cons.n_rows(), cons.n_slack(), cons.n_var()), (0, 0, 24));
    // Some joints bounded, some not.
    spec.u_max[0] = 3.0;
    spec.u_max[2] = 4.0;
    spec.du_max[5] = 1.0;
    spec.z_min[5] = -0.1;
    spec.z_max[1] = 0.2;
    let cons = MpcConstraints::new(&pred, &spec).unwrap();
    assert_eq!(cons.block_rows(ConstraintBlock::UUpper).len(), 2 * 4);
    assert_eq!(cons.block_rows(ConstraintBlock::ULower).len(), 0);
    assert_eq!(cons.block_rows(ConstraintBlock::DuUpper).len(), 4);
    assert_eq!(cons.block_rows(ConstraintBlock::ZUpper).len(), 20);
    assert_eq!(cons.block_rows(ConstraintBlock::ZLower).len(), 20);
    assert_eq!(cons.n_slack(), 2);
    assert_eq!(cons.slack_column(1, true), Some(24));
    assert_eq!(cons.slack_column(5, false), Some(25));
    assert_eq!(cons.slack_column(0, true), None);
    check_rows_against_direct_evaluation(&spec, 20, 4);
    spec.output = OutputConstraints::Hard;
    check_rows_against_direct_evaluation(&spec, 20, 4);
}

#[test]
fn unusable_bounds_are_clear_errors() {
    let base = ConstraintSpec::reference(OutputConstraints::Hard);
    let cases: Vec<(ConstraintSpec, &str)> = vec![
        (
            ConstraintSpec {
                u_min: JointVector::from([f64::NAN; 6]),
                ..base.clone()
            },
            "u_min[0]: is NaN",
        ),
        (
            ConstraintSpec {
                z_max: JointVector::from([-0.1; 6]),
                ..base.clone()
            },
            "z_min[0]",
        ),
        (
            ConstraintSpec {
                du_max: JointVector::from([0.0; 6]),
                ..base.clone()
            },
            "du_max[0]",
        ),
        (
            ConstraintSpec {
                u_min: JointVector::from([f64::INFINITY; 6]),
                ..base.clone()
            },
            "+inf",
        ),
        (
            ConstraintSpec {
                u_max: JointVector::from([f64::NEG_INFINITY; 6]),
                ..base.clone()
            },
            "-inf",
        ),
        (
            ConstraintSpec {
                output: OutputConstraints::Soft(Some(SoftPenalty {
                    linear: -1.0,
                    quadratic: 1.0,
                })),
                ..base.clone()
            },
            "linear",
        ),
    ];
    for (spec, needle) in cases {
        let err = spec.validate().unwrap_err().to_string();
        assert!(err.contains(needle), "{err:?} should mention {needle:?}");
    }
    assert!(base.validate().is_ok());
}
