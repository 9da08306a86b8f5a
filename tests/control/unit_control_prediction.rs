//! The unit tests of `puma_mpc::control::prediction`, moved out of
//! `src/control/prediction.rs` so that `cargo test` compiles the library once.
// Index loops mirror the sums of the formulas they check.
#![allow(clippy::needless_range_loop)]

use nalgebra::DMatrix;
use nalgebra::DVector;
use puma_mpc::control::discretise::tracking_error_model;
use puma_mpc::control::model::AugState;
use puma_mpc::control::model::AugmentedModel;
use puma_mpc::control::prediction::*;
use puma_mpc::control::MpcError;
use puma_mpc::robot::JointVector;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const YWT: [f64; 6] = [50.0; 6];
const UWT: [f64; 6] = [60.0, 60.0, 60.0, 65.0, 60.0, 60.0];

#[test]
fn augmented_prediction_equals_the_maciejowski_form_with_upsilon() {
    // Eq. (14) with the non-augmented model (24) and input u:
    // Z = Ψ_d x_d(k) + Υ u(k−1) + Θ_M ΔU, Ψ_d,i = C_d A_dⁱ,
    // Υ_i = Σ_{l<i} C_d A_dˡ B_d, Θ_M,ij = Σ_{l≤i−1−j} C_d A_dˡ B_d —
    // built here from explicit powers, independently of the recursion.
    let (h, p, m) = (0.01, 40, 5);
    let d = tracking_error_model(h, 6).unwrap();
    let aug = AugmentedModel::from_discrete(&d);
    let pred = CondensedPrediction::new(&aug, p, m, &YWT, &UWT).unwrap();
    let (ad, bd, cd) = (d.a.clone(), d.b.clone(), d.c.clone());
    let markov: Vec<DMatrix<f64>> = (0..p).map(|l| &cd * ad.pow(l as u32) * &bd).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..20 {
        let xd_prev = DVector::<f64>::from_fn(12, |_, _| rng.gen_range(-1.0..1.0));
        let u_prev = DVector::<f64>::from_fn(6, |_, _| rng.gen_range(-5.0..5.0));
        let du: Vec<f64> = (0..6 * m).map(|_| rng.gen_range(-3.0..3.0)).collect();
        // x_d(k) from x_d(k−1) under u(k−1); the augmented state.
        let xd = &d.a * &xd_prev + &d.b * &u_prev;
        let mut x = AugState::zeros(18);
        x[..12].copy_from_slice((&xd - &xd_prev).as_slice());
        x[12..].copy_from_slice((&d.c * &xd).as_slice());
        let mut z = vec![0.0; 6 * p];
        pred.predict(&x, &du, &mut z);
        let (xdd, up) = (xd.clone(), u_prev.clone());
        for i in 1..=p {
            let mut zi = &cd * ad.pow(i as u32) * &xdd;
            for l in 0..i {
                zi += &markov[l] * &up;
            }
            for j in 0..m.min(i) {
                let dj = DVector::from_fn(6, |r, _| du[6 * j + r]);
                for l in 0..=(i - 1 - j) {
                    zi += &markov[l] * &dj;
                }
            }
            for r in 0..6 {
                let got = z[6 * (i - 1) + r];
                assert!(
                    (got - zi[r]).abs() <= 1e-10 * zi[r].abs().max(1.0),
                    "step {i}, joint {r}: {got} vs {}",
                    zi[r]
                );
            }
        }
    }
}

#[test]
fn prediction_equals_simulating_the_augmented_model() {
    let (p, m) = (30, 4);
    let aug = AugmentedModel::from_discrete(&tracking_error_model(0.01, 6).unwrap());
    let pred = CondensedPrediction::new(&aug, p, m, &YWT, &UWT).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let x0 = AugState::from_fn(18, |_| rng.gen_range(-1.0..1.0));
    let du: Vec<f64> = (0..6 * m).map(|_| rng.gen_range(-3.0..3.0)).collect();
    let mut z = vec![0.0; 6 * p];
    pred.predict(&x0, &du, &mut z);
    let mut x = x0;
    for i in 0..p {
        let d = if i < m {
            JointVector::from_fn(6, |j| du[6 * i + j])
        } else {
            JointVector::zeros(6)
        };
        x = aug.step(&x, &d);
        let y = aug.output(&x);
        for j in 0..6 {
            assert!((z[6 * i + j] - y[j]).abs() < 1e-12, "step {}", i + 1);
        }
    }
}

#[test]
fn condensed_cost_equals_the_paper_cost_and_the_minimiser_zeroes_its_gradient() {
    // θᵀHθ − ϑᵀθ + εᵀQε = ‖Z − T‖²_Q + ‖ΔU‖²_R for any θ, x, T.
    let (p, m) = (25, 3);
    let aug = AugmentedModel::from_discrete(&tracking_error_model(0.01, 6).unwrap());
    let pred = CondensedPrediction::new(&aug, p, m, &YWT, &UWT).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let x = AugState::from_fn(18, |_| rng.gen_range(-1.0..1.0));
    let t: Vec<f64> = (0..6 * p).map(|_| rng.gen_range(-0.5..0.5)).collect();
    let hold = JointVector::from_fn(6, |_| rng.gen_range(-0.5..0.5));
    let held: Vec<f64> = (0..6 * p).map(|r| hold[r % 6]).collect();
    let nu = 6 * m;
    for (preview, target) in [
        (ReferencePreview::Zero, vec![0.0; 6 * p]),
        (ReferencePreview::Horizon(&t), t.clone()),
        (ReferencePreview::Hold(hold), held.clone()),
    ] {
        let mut vt = vec![0.0; nu];
        pred.vartheta_into(&x, &preview, &mut vt);
        let mut free = vec![0.0; 6 * p];
        pred.predict(&x, &vec![0.0; nu], &mut free);
        let c: f64 = (0..6 * p)
            .map(|r| YWT[r % 6] * (target[r] - free[r]).powi(2))
            .sum();
        let th: Vec<f64> = (0..nu).map(|_| rng.gen_range(-2.0..2.0)).collect();
        let mut quad = 0.0;
        for r in 0..nu {
            for s in 0..nu {
                quad += th[r] * pred.hessian()[(r, s)] * th[s];
            }
        }
        let lin: f64 = vt.iter().zip(&th).map(|(a, b)| a * b).sum();
        let condensed = quad - lin + c;
        let direct = pred.cost(&x, &preview, &th);
        assert!((condensed - direct).abs() <= 1e-10 * direct.abs().max(1.0));
        // The unconstrained first move zeroes the gradient 2Hθ − ϑ.
        let gains = UnconstrainedMove::new(&pred).unwrap();
        let du0 = gains.first_move(&x, &preview);
        let hm = DMatrix::from_fn(nu, nu, |r, s| pred.hessian()[(r, s)]);
        let full = hm.lu().solve(&DVector::from_vec(vt.clone())).unwrap() * 0.5;
        for j in 0..6 {
            assert!((du0[j] - full[j]).abs() <= 1e-9 * full[j].abs().max(1.0));
        }
    }
    // A held target is the same as a constant horizon-long preview.
    let (mut a, mut b) = (vec![0.0; nu], vec![0.0; nu]);
    pred.vartheta_into(&x, &ReferencePreview::Hold(hold), &mut a);
    pred.vartheta_into(&x, &ReferencePreview::Horizon(&held), &mut b);
    for (u, v) in a.iter().zip(&b) {
        assert!((u - v).abs() <= 1e-10 * v.abs().max(1.0));
    }
}

#[test]
fn hessian_is_symmetric_positive_definite_and_bad_horizons_are_errors() {
    let aug = AugmentedModel::from_discrete(&tracking_error_model(0.01, 6).unwrap());
    let pred = CondensedPrediction::new(&aug, 150, 6, &YWT, &UWT).unwrap();
    let h = pred.hessian();
    for r in 0..36 {
        for c in 0..36 {
            assert_eq!(h[(r, c)], h[(c, r)]);
        }
    }
    assert!(h.llt(faer::Side::Lower).is_ok());
    for (p, m) in [(5, 6), (5, 0)] {
        assert!(matches!(
            CondensedPrediction::new(&aug, p, m, &YWT, &UWT),
            Err(MpcError::Tuning(_))
        ));
    }
    let mut bad = YWT;
    bad[2] = 0.0;
    assert!(CondensedPrediction::new(&aug, 10, 2, &bad, &UWT).is_err());
    assert!(pred
        .check_preview(&ReferencePreview::Horizon(&[0.0; 10]))
        .is_err());
    let mut t = vec![0.0; 900];
    t[3] = f64::NAN;
    assert_eq!(
        pred.check_preview(&ReferencePreview::Horizon(&t)),
        Err(MpcError::NonFinite("reference preview"))
    );
}
