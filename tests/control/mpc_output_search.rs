//! The closed-form most-violated-row search of the MPC's row groups
//! (`MpcRhs::most_violated`: output groups by their quadratic tail, u and Δu
//! groups by a running sum) against the dense scan it replaces: the same
//! largest violation on random states and moves, and the same QP solution
//! when the active-set solver uses it instead of scanning all rows.
//!
//! Tolerances: violations agree to 1e-12 (the closed form evaluates the same
//! rows with compact coefficients, a different summation order); solutions to
//! 1e-9 (the solver's primal tolerance is 1e-9; both runs take the same steps).

use puma_mpc::control::discretise::tracking_error_model;
use puma_mpc::control::{
    AugState, AugmentedModel, CondensedPrediction, ConstraintBlock, ConstraintSpec, MpcConstraints,
    OutputConstraints,
};
use puma_mpc::qp::{
    kkt_residuals, ActiveSetSettings, ActiveSetSolver, ConstraintRhs, DenseRhs, QpSolver, QpStatus,
};
use puma_mpc::robot::JointVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn constraints(h: f64, p: usize, m: usize, output: OutputConstraints) -> MpcConstraints {
    let model = AugmentedModel::from_discrete(&tracking_error_model(h, 6).unwrap());
    let pred = CondensedPrediction::new(
        &model,
        p,
        m,
        &[50.0; 6],
        &[60.0, 60.0, 60.0, 65.0, 60.0, 60.0],
    )
    .unwrap();
    MpcConstraints::new(&pred, &ConstraintSpec::reference(output)).unwrap()
}

/// A state near the output bounds with error rates that carry the
/// prediction across them: x = [Δe; Δė; e].
fn random_state(rng: &mut ChaCha8Rng, h: f64) -> AugState {
    let mut x = AugState::zeros(18);
    for j in 0..6 {
        let e_dot: f64 = rng.gen_range(-0.3..0.3);
        let e_ddot: f64 = rng.gen_range(-3.0..3.0);
        x[j] = h * e_dot;
        x[6 + j] = h * e_ddot;
        x[12 + j] = rng.gen_range(-0.07..0.07);
    }
    x
}

fn scanned_max(
    cons: &MpcConstraints,
    rhs: &dyn ConstraintRhs,
    group: usize,
    omega_theta: &[f64],
) -> (usize, f64) {
    cons.qp_data().row_groups[group]
        .rows
        .iter()
        .map(|&r| (r, omega_theta[r] - rhs.value(r)))
        .fold((usize::MAX, f64::NEG_INFINITY), |b, (r, v)| {
            if v > b.1 {
                (r, v)
            } else {
                b
            }
        })
}

/// Ωθ, every row: one product (faer's SIMD matrix–vector code, this
/// crate's opt-level 0 copy of it still far faster than a loop over Ω's
/// elements through its index operator).
fn every_row(cons: &MpcConstraints, theta: &[f64]) -> Vec<f64> {
    let omega = &cons.qp_data().constraints;
    let theta = faer::Mat::<f64>::from_fn(theta.len(), 1, |i, _| theta[i]);
    let product = omega * &theta;
    (0..product.nrows()).map(|r| product[(r, 0)]).collect()
}

#[test]
fn the_closed_form_finds_the_scanned_maximum_of_every_output_and_input_group() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x0e5);
    for (h, p, m) in [
        (0.01, 150, 6),
        (0.001, 1500, 6),
        (0.01, 10, 2),
        (0.001, 500, 12),
        (0.01, 12, 12),
    ] {
        for output in [OutputConstraints::Soft(None), OutputConstraints::Hard] {
            let cons = constraints(h, p, m, output);
            for _ in 0..20 {
                let x = random_state(&mut rng, h);
                let u_prev = JointVector::from_fn(6, |_| rng.gen_range(-20.0..20.0));
                let rhs = cons.rhs(&x, &u_prev);
                let theta: Vec<f64> = (0..cons.n_var())
                    .map(|c| {
                        if c < cons.n_moves() {
                            rng.gen_range(-3.0..3.0)
                        } else {
                            rng.gen_range(0.0..0.02)
                        }
                    })
                    .collect();
                // All groups in one call (how the solver asks, the groups of
                // a joint sharing their searches) and in a per-joint order
                // (how a split part asks): the same answers, bit for bit,
                // as one group at a time.
                let all: Vec<usize> = (0..cons.groups().len()).collect();
                let groups = cons.groups();
                let by_joint: Vec<usize> = (0..6)
                    .flat_map(|j| all.iter().copied().filter(move |&g| groups[g].joint == j))
                    .collect();
                for order in [&all, &by_joint] {
                    let mut out = vec![None; order.len()];
                    rhs.most_violated_in(order, &theta, &mut out);
                    for (&g, found) in order.iter().zip(&out) {
                        let single = rhs.most_violated(g, &theta);
                        assert_eq!(
                            found.map(|(r, v)| (r, v.to_bits())),
                            single.map(|(r, v)| (r, v.to_bits())),
                            "group {g}"
                        );
                    }
                }
                let omega_theta = every_row(&cons, &theta);
                for (g, info) in cons.groups().iter().enumerate() {
                    let found = rhs.most_violated(g, &theta);
                    let searched = info.block != ConstraintBlock::Slack;
                    assert_eq!(found.is_some(), searched, "group {g} ({:?})", info.block);
                    let Some((row, v)) = found else { continue };
                    let (_, v_scan) = scanned_max(&cons, &rhs, g, &omega_theta);
                    assert!(
                        (v - v_scan).abs() <= 1e-12 * (1.0 + v_scan.abs()),
                        "h {h} p {p} m {m} group {g}: {v} vs scanned {v_scan}"
                    );
                    // The row named is one attaining the maximum.
                    let v_row = omega_theta[row] - rhs.value(row);
                    assert!((v_row - v_scan).abs() <= 1e-12 * (1.0 + v_scan.abs()));
                }
            }
        }
    }
}

#[test]
fn the_solver_with_the_closed_form_equals_the_solver_scanning_every_row() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x0e6);
    let mut active_output_rows = 0;
    let mut worst: f64 = 0.0;
    for (h, p, m) in [
        (0.01, 150, 6),
        (0.001, 1500, 6),
        (0.01, 50, 2),
        (0.001, 500, 12),
    ] {
        for output in [OutputConstraints::Soft(None), OutputConstraints::Hard] {
            let cons = constraints(h, p, m, output);
            let data = cons.qp_data();
            let mut closed = ActiveSetSolver::new(data, ActiveSetSettings::default()).unwrap();
            let mut scanned = ActiveSetSolver::new(data, ActiveSetSettings::default()).unwrap();
            let n = cons.n_var();
            let mut q = vec![0.0; n];
            cons.fill_slack_linear_term(&mut q);
            let mut omega = vec![0.0; cons.n_rows()];
            for sample in 0..15 {
                let x = random_state(&mut rng, h);
                let u_prev = JointVector::from_fn(6, |_| rng.gen_range(-20.0..20.0));
                for v in &mut q[..cons.n_moves()] {
                    *v = rng.gen_range(-50.0..50.0) * 1e-2 / h;
                }
                let rhs = cons.rhs(&x, &u_prev);
                rhs.fill(&mut omega);
                let (mut t1, mut t2) = (vec![0.0; n], vec![0.0; n]);
                let warm = sample % 3 != 0;
                let i1 = closed.solve(&q, &rhs, warm, &mut t1);
                let i2 = scanned.solve(&q, &DenseRhs(&omega), warm, &mut t2);
                assert_eq!(i1.status, i2.status, "h {h} p {p} m {m} sample {sample}");
                if i1.status != QpStatus::Optimal {
                    continue;
                }
                // The same active set is the same QP solution; what remains is
                // rounding, which the soft constraints' exact-penalty
                // multipliers (up to ρ₁ = 1000·ywt·p = 7.5e7) amplify to
                // ~ε·Σλ/λ_min(P) ≈ 3e-7 at p = 1500. Hence: identical active
                // sets, θ to 1e-6 (the QP acceptance tolerance), and both at
                // rounding-level stationarity relative to Σλ.
                assert_eq!(
                    closed.active_rows(),
                    scanned.active_rows(),
                    "h {h} p {p} m {m} sample {sample}"
                );
                let d = t1
                    .iter()
                    .zip(&t2)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                worst = worst.max(d);
                assert!(d <= 1e-6, "h {h} p {p} m {m} sample {sample}: {d:e}");
                for solver in [&closed, &scanned] {
                    let theta = if std::ptr::eq(solver, &closed) {
                        &t1
                    } else {
                        &t2
                    };
                    let kkt = kkt_residuals(
                        data,
                        &q,
                        &DenseRhs(&omega),
                        theta,
                        solver.active_rows(),
                        solver.active_multipliers(),
                    );
                    let lambda_sum: f64 = solver.active_multipliers().iter().sum();
                    assert!(kkt.stationarity <= 1e-12 * (1.0 + lambda_sum), "{kkt:?}");
                    assert!(kkt.primal <= 1e-9 && kkt.dual == 0.0, "{kkt:?}");
                }
                active_output_rows += closed
                    .active_rows()
                    .iter()
                    .filter(|&&r| {
                        matches!(
                            cons.block_of(r),
                            ConstraintBlock::ZUpper | ConstraintBlock::ZLower
                        )
                    })
                    .count();
            }
        }
    }
    // The comparison must have exercised output rows.
    assert!(active_output_rows > 50, "{active_output_rows}");
    eprintln!(
        "closed form vs scan: worst |Δθ|∞ = {worst:.1e}, {active_output_rows} active output rows"
    );
}

#[test]
fn a_nan_move_is_reported_violated_in_every_searched_group_of_its_joint() {
    let cons = constraints(0.01, 150, 6, OutputConstraints::Soft(None));
    let x = random_state(&mut ChaCha8Rng::seed_from_u64(3), 0.01);
    let rhs = cons.rhs(&x, &JointVector::zeros(6));
    let mut theta = vec![0.1; cons.n_var()];
    theta[6 * 3 + 2] = f64::NAN; // joint 2's fourth move
    let all: Vec<usize> = (0..cons.groups().len()).collect();
    let mut out = vec![None; all.len()];
    rhs.most_violated_in(&all, &theta, &mut out);
    for (g, info) in cons.groups().iter().enumerate() {
        if info.block == ConstraintBlock::Slack {
            assert!(out[g].is_none());
            continue;
        }
        let (_, v) = out[g].expect("searched group");
        // A NaN must never pass as satisfied; the other joints are untouched.
        assert_eq!(
            v.is_nan(),
            info.joint == 2,
            "group {g} ({:?}, joint {})",
            info.block,
            info.joint
        );
    }
}
