//! The controller's QP against the independent reference QPs in
//! tests/fixtures/qp/ (provenance in its README).
//!
//! Tolerances: matrices and vectors normwise, `max|a − b| ≤ 1e-9 · max|b|`
//! (the reference was built in double precision by a different sequence of
//! operations; entries that are exactly zero in one are ~1e-17 in the other,
//! so a per-entry relative test would be meaningless). Solutions
//! `max|θ − θ_ref| ≤ 1e-6 · max(1, max|θ_ref|)`: the reference solvers agree
//! with each other to 5e-9, Clarabel stops at 1e-10 relative gap.

use faer::Mat;
use puma_mpc::control::discretise::tracking_error_model;
use puma_mpc::control::{
    AugState, AugmentedModel, CondensedPrediction, ConstraintBlock, ConstraintSpec, MpcConstraints,
    OutputConstraints, ReferencePreview, UnconstrainedMove,
};
use puma_mpc::qp::{
    max_violation, ClarabelSettings, ClarabelSolver, ConstraintRhs, QpSolver, QpStatus,
    UnconstrainedSolver,
};
use puma_mpc::robot::JointVector;
use serde_json::Value;

const FIXTURES: &str = concat!(
    concat!(env!("CARGO_MANIFEST_DIR"), "/.."),
    "/tests/fixtures/qp"
);
const STEPS: [&str; 5] = [
    "step_0001.json",
    "step_0015.json",
    "step_0028.json",
    "step_0060.json",
    "step_0100.json",
];

fn load(name: &str) -> Value {
    let text = std::fs::read_to_string(format!("{FIXTURES}/{name}")).expect("fixture readable");
    serde_json::from_str(&text).expect("fixture is JSON")
}

fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn mat_of(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().expect("rows").iter().map(vec_of).collect()
}

fn arr6(v: &Value) -> JointVector {
    let v: [f64; 6] = vec_of(v).try_into().expect("6 values");
    JointVector::from(v)
}

/// Normwise relative difference max|a − b| / max|b|.
fn rel_diff_mat(a: &Mat<f64>, b: &[Vec<f64>]) -> f64 {
    assert_eq!(a.nrows(), b.len(), "rows");
    assert_eq!(a.ncols(), b[0].len(), "columns");
    let mut diff: f64 = 0.0;
    let mut scale: f64 = 0.0;
    for (r, row) in b.iter().enumerate() {
        for (c, &v) in row.iter().enumerate() {
            diff = diff.max((a[(r, c)] - v).abs());
            scale = scale.max(v.abs());
        }
    }
    diff / scale
}

fn rel_diff_vec(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let diff = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    let scale = b.iter().map(|y| y.abs()).fold(0.0, f64::max);
    diff / scale.max(f64::MIN_POSITIVE)
}

struct Reference {
    common: Value,
    prediction: CondensedPrediction,
    spec: ConstraintSpec,
}

fn reference() -> Reference {
    let common = load("common_h0.01_p150_m6.json");
    let h = common["h"].as_f64().unwrap();
    let p = common["p"].as_u64().unwrap() as usize;
    let m = common["m"].as_u64().unwrap() as usize;
    let model = AugmentedModel::from_discrete(&tracking_error_model(h, 6).unwrap());
    let prediction =
        CondensedPrediction::new(&model, p, m, &arr6(&common["ywt"]), &arr6(&common["uwt"]))
            .unwrap();
    let du_max = arr6(&common["du_max"]);
    let spec = ConstraintSpec {
        u_min: arr6(&common["u_min"]),
        u_max: arr6(&common["u_max"]),
        du_max,
        z_min: arr6(&common["z_min"]),
        z_max: arr6(&common["z_max"]),
        output: OutputConstraints::Hard,
    };
    Reference {
        common,
        prediction,
        spec,
    }
}

fn state_of(step: &Value) -> (AugState, JointVector) {
    let x = AugState::from_slice(&vec_of(&step["x"]));
    (x, arr6(&step["u_prev"]))
}

#[test]
fn model_prediction_and_hessian_match_the_reference() {
    let r = reference();
    let c = &r.common;
    let model = AugmentedModel::from_discrete(&tracking_error_model(0.01, 6).unwrap());
    let to_mat = |m: &dyn Fn(usize, usize) -> f64, nr, nc| Mat::<f64>::from_fn(nr, nc, m);
    let a = to_mat(&|i, j| model.a[(i, j)], 18, 18);
    let b = to_mat(&|i, j| model.b[(i, j)], 18, 6);
    let cm = to_mat(&|i, j| model.c[(i, j)], 6, 18);
    assert!(rel_diff_mat(&a, &mat_of(&c["A_aug"])) <= 1e-15);
    assert!(rel_diff_mat(&b, &mat_of(&c["B_aug"])) <= 1e-15);
    assert!(rel_diff_mat(&cm, &mat_of(&c["C_aug"])) <= 1e-15);
    let pr = &r.prediction;
    for (name, mine, key) in [
        ("Ψ", pr.psi(), "Psi"),
        ("Θ", pr.theta(), "Theta"),
        ("H", pr.hessian(), "H"),
        ("2ΘᵀQ", pr.reference_gain(), "F_vartheta"),
    ] {
        let d = rel_diff_mat(mine, &mat_of(&c[key]));
        assert!(d <= 1e-9, "{name}: relative difference {d:e}");
    }
}

#[test]
fn constraint_matrix_and_hessian_of_the_qp_match_the_reference() {
    let r = reference();
    let cons = MpcConstraints::new(&r.prediction, &r.spec).unwrap();
    let data = cons.qp_data();
    assert_eq!(data.n_var(), 36);
    assert_eq!(data.n_rows(), r.common["n_rows"].as_u64().unwrap() as usize);
    let d = rel_diff_mat(&data.constraints, &mat_of(&r.common["Omega"]));
    assert!(d <= 1e-9, "Ω: relative difference {d:e}");
    let d = rel_diff_mat(&data.hessian, &mat_of(&r.common["P"]));
    assert!(d <= 1e-9, "P: relative difference {d:e}");
}

#[test]
fn per_sample_linear_term_and_right_hand_side_match_the_reference() {
    let r = reference();
    let cons = MpcConstraints::new(&r.prediction, &r.spec).unwrap();
    let mut vartheta = vec![0.0; 36];
    let mut omega = vec![0.0; cons.n_rows()];
    for name in STEPS {
        let step = load(name);
        let (x, u_prev) = state_of(&step);
        r.prediction
            .vartheta_into(&x, &ReferencePreview::Zero, &mut vartheta);
        let d = rel_diff_vec(&vartheta, &vec_of(&step["vartheta"]));
        assert!(d <= 1e-9, "{name}: ϑ relative difference {d:e}");
        let q: Vec<f64> = vartheta.iter().map(|v| -v).collect();
        assert!(rel_diff_vec(&q, &vec_of(&step["q"])) <= 1e-9);
        // A full-horizon T = 0 preview is the same as no preview.
        let zeros = vec![0.0; 900];
        let mut v2 = vec![0.0; 36];
        r.prediction
            .vartheta_into(&x, &ReferencePreview::Horizon(&zeros), &mut v2);
        assert_eq!(v2, vartheta);

        let rhs = cons.rhs(&x, &u_prev);
        rhs.fill(&mut omega);
        let d = rel_diff_vec(&omega, &vec_of(&step["omega"]));
        assert!(d <= 1e-9, "{name}: ω relative difference {d:e}");
        // Row-by-row evaluation is the same function as the full fill.
        // (Summation order may differ: 1e-15 relative.)
        for (row, w) in omega.iter().enumerate() {
            let v = rhs.value(row);
            assert!(
                (v - w).abs() <= 1e-15 * w.abs().max(1.0),
                "{name}: row {row}"
            );
        }
    }
}

fn check_solution(name: &str, theta: &[f64], reference: &[f64]) {
    let scale = reference.iter().map(|v| v.abs()).fold(1.0, f64::max);
    let d = theta
        .iter()
        .zip(reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(d <= 1e-6 * scale, "{name}: θ differs by {d:e}");
}

#[test]
fn clarabel_reproduces_the_reference_solutions_and_active_sets() {
    let r = reference();
    let cons = MpcConstraints::new(&r.prediction, &r.spec).unwrap();
    let mut solver = ClarabelSolver::new(cons.qp_data(), &ClarabelSettings::default()).unwrap();
    let mut theta = vec![0.0; 36];
    for name in STEPS {
        let step = load(name);
        let (x, u_prev) = state_of(&step);
        let q = vec_of(&step["q"]);
        let info = solver.solve(&q, &cons.rhs(&x, &u_prev), false, &mut theta);
        assert_eq!(info.status, QpStatus::Optimal, "{name}");
        let sol = &step["solution"];
        check_solution(name, &theta, &vec_of(&sol["theta"]));
        // Active rows: the reference's rows with a clearly positive
        // multiplier (> 1e-3 of the largest) must be active, and every row
        // called active must be active in the reference solution to 1e-6
        // (its slack there). Rows in between are degenerate (the predicted
        // error touches the bound tangentially; multipliers 1e-3..0.4 against
        // 5e4) and neither solver's verdict on them is well defined.
        let lambda = vec_of(&sol["lambda_Omega"]);
        let lmax = lambda.iter().copied().fold(0.0, f64::max);
        let mine = solver.active_rows();
        assert_eq!(info.n_active, mine.len());
        for (row, &l) in lambda.iter().enumerate() {
            if l > 1e-3 * lmax.max(1.0) {
                assert!(
                    mine.contains(&row),
                    "{name}: row {row} (λ = {l}) not active"
                );
            }
        }
        let omega_ref = vec_of(&step["omega"]);
        let omega_mat = mat_of(&r.common["Omega"]);
        let theta_ref = vec_of(&sol["theta"]);
        for &row in mine {
            let lhs: f64 = omega_mat[row]
                .iter()
                .zip(&theta_ref)
                .map(|(a, b)| a * b)
                .sum();
            let slack = omega_ref[row] - lhs;
            assert!(
                slack <= 1e-6,
                "{name}: row {row} called active, slack {slack:e}"
            );
        }
        let want: Vec<usize> = sol["active_rows"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as usize)
            .collect();
        assert!(mine.len() <= want.len() + 6, "{name}: {mine:?} vs {want:?}");
        for &row in solver.active_rows() {
            let b = cons.block_of(row);
            assert!(matches!(
                b,
                ConstraintBlock::ZUpper | ConstraintBlock::ZLower
            ));
        }
        // KKT stationarity with the reported multipliers, to the reference's
        // own level (its residual ‖Pθ + q + Ωᵀλ‖∞ is up to 1.7e-8).
        let data = cons.qp_data();
        let mut grad = q.clone();
        for (i, g) in grad.iter_mut().enumerate() {
            for (c, t) in theta.iter().enumerate() {
                *g += data.hessian[(i, c)] * t;
            }
            for (&row, &l) in solver.active_rows().iter().zip(solver.active_multipliers()) {
                *g += data.constraints[(row, i)] * l;
            }
        }
        let kkt = grad.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let qscale = q.iter().map(|v| v.abs()).fold(1.0, f64::max);
        assert!(kkt <= 1e-6 * qscale, "{name}: stationarity {kkt:e}");
    }
}

#[test]
fn soft_output_constraints_give_the_hard_solution_with_zero_slack_when_feasible() {
    let r = reference();
    let spec = ConstraintSpec {
        output: OutputConstraints::Soft(None),
        ..r.spec.clone()
    };
    let cons = MpcConstraints::new(&r.prediction, &spec).unwrap();
    assert_eq!(cons.n_slack(), 12);
    let n = cons.n_var();
    // The leading 6m × 6m block of P is 2H.
    let data = cons.qp_data();
    for i in 0..36 {
        for j in 0..36 {
            assert_eq!(data.hessian[(i, j)], 2.0 * r.prediction.hessian()[(i, j)]);
        }
    }
    let mut solver = ClarabelSolver::new(data, &ClarabelSettings::default()).unwrap();
    let mut theta = vec![0.0; n];
    let mut q = vec![0.0; n];
    cons.fill_slack_linear_term(&mut q);
    for name in STEPS {
        let step = load(name);
        let (x, u_prev) = state_of(&step);
        q[..36].copy_from_slice(&vec_of(&step["q"]));
        let info = solver.solve(&q, &cons.rhs(&x, &u_prev), false, &mut theta);
        assert_eq!(info.status, QpStatus::Optimal, "{name}");
        check_solution(name, &theta[..36], &vec_of(&step["solution"]["theta"]));
        // Slacks at zero to the solver's tolerance (in rad).
        let s = cons.max_slack(&theta);
        assert!(s <= 1e-8, "{name}: slack {s:e}");
        // The exactness condition of the documented penalty holds with room.
        let lambda = vec_of(&step["solution"]["lambda_Omega"]);
        let rho1 = cons.penalty().unwrap().linear;
        for g in cons.groups() {
            if matches!(g.block, ConstraintBlock::ZUpper | ConstraintBlock::ZLower) {
                let first = match g.block {
                    ConstraintBlock::ZUpper => 144,
                    _ => 144 + 900,
                };
                let sum: f64 = (0..150).map(|i| lambda[first + 6 * i + g.joint]).sum();
                assert!(sum < rho1 / 10.0, "{name}: Σλ = {sum} vs ρ₁ = {rho1}");
            }
        }
    }
}

#[test]
fn without_active_rows_every_solver_returns_the_unconstrained_minimiser() {
    let r = reference();
    let cons = MpcConstraints::new(&r.prediction, &r.spec).unwrap();
    let mut unc = UnconstrainedSolver::new(cons.qp_data()).unwrap();
    let mut clarabel = ClarabelSolver::new(cons.qp_data(), &ClarabelSettings::default()).unwrap();
    let gains = UnconstrainedMove::new(&r.prediction).unwrap();
    let (mut t_unc, mut t_cl) = (vec![0.0; 36], vec![0.0; 36]);
    for name in ["step_0060.json", "step_0100.json"] {
        let step = load(name);
        let (x, u_prev) = state_of(&step);
        let q = vec_of(&step["q"]);
        let rhs = cons.rhs(&x, &u_prev);
        unc.solve(&q, &rhs, false, &mut t_unc);
        clarabel.solve(&q, &rhs, false, &mut t_cl);
        let sol = vec_of(&step["solution"]["theta"]);
        check_solution(name, &t_unc, &sol);
        check_solution(name, &t_cl, &t_unc);
        // The unconstrained point is feasible here, hence the QP's solution.
        let (_, viol) = max_violation(cons.qp_data(), &rhs, &t_unc).unwrap();
        assert!(viol < 0.0, "{name}: violation {viol}");
        // The precomputed first-move gain gives its first move.
        let du0 = gains.first_move(&x, &ReferencePreview::Zero);
        for j in 0..6 {
            assert!((du0[j] - t_unc[j]).abs() <= 1e-9 * sol[j].abs().max(1.0));
        }
    }
    // Where rows are active the unconstrained point violates them.
    let step = load("step_0001.json");
    let (x, u_prev) = state_of(&step);
    unc.solve(
        &vec_of(&step["q"]),
        &cons.rhs(&x, &u_prev),
        false,
        &mut t_unc,
    );
    let (row, viol) = max_violation(cons.qp_data(), &cons.rhs(&x, &u_prev), &t_unc).unwrap();
    assert!(viol > 0.0);
    assert!(matches!(
        cons.block_of(row),
        ConstraintBlock::ZUpper | ConstraintBlock::ZLower
    ));
}
