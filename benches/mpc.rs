//! The predictive controller's constant set-up and per-sample costs.
//!
//! `cargo bench --bench mpc -- --warm-up-time 1 --measurement-time 3`
//! - `prediction_build/p`: Ψ, Θ, H = ΘᵀQΘ + R, F_x, F_T (m = 6), p = 150, 1500
//! - `form_q_omega/p`: per sample ϑ (q) and all of ω (`fill`) from x, u(k−1)
//! - `clarabel_solve_paper`: Clarabel on the reference QP of sample k = 1
//!   (12 active output rows; tests/fixtures/qp/step_0001.json)
//! - `controller_step_unconstrained`: a whole `MpcController::step` with the
//!   allocation-free unconstrained solver (estimation, q, solve, bookkeeping)

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use puma_mpc::control::discretise::tracking_error_model;
use puma_mpc::control::{
    AugState, AugmentedModel, CondensedPrediction, ConstraintSpec, MpcConstraints, MpcController,
    MpcSettings, MpcTuning, OutputConstraints, ReferencePreview,
};
use puma_mpc::qp::{
    ClarabelSettings, ClarabelSolver, ConstraintRhs, QpSolver, QpStatus, UnconstrainedSolver,
};
use puma_mpc::robot::JointVector;

fn fixture_state() -> (AugState, JointVector) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/qp/step_0001.json"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).expect("fixture")).expect("JSON");
    let f = |key: &str| -> Vec<f64> {
        v[key]
            .as_array()
            .expect("array")
            .iter()
            .map(|x| x.as_f64().expect("number"))
            .collect()
    };
    let u: [f64; 6] = f("u_prev").try_into().expect("6");
    (AugState::from_slice(&f("x")), JointVector::from(u))
}

fn mpc(c: &mut Criterion) {
    let t = MpcTuning::paper();
    let mut group = c.benchmark_group("prediction_build");
    group.sample_size(10);
    for (h, p) in [(0.01, 150), (0.001, 1500)] {
        let model = AugmentedModel::from_discrete(&tracking_error_model(h, 6).unwrap());
        group.bench_with_input(BenchmarkId::from_parameter(p), &p, |b, &p| {
            b.iter(|| CondensedPrediction::new(&model, black_box(p), 6, &t.ywt, &t.uwt).unwrap())
        });
    }
    group.finish();

    let (x, u_prev) = fixture_state();
    let mut group = c.benchmark_group("form_q_omega");
    for (h, p) in [(0.01, 150), (0.001, 1500)] {
        let model = AugmentedModel::from_discrete(&tracking_error_model(h, 6).unwrap());
        let pred = CondensedPrediction::new(&model, p, 6, &t.ywt, &t.uwt).unwrap();
        let cons = MpcConstraints::new(
            &pred,
            &ConstraintSpec::reference(OutputConstraints::Soft(None)),
        )
        .unwrap();
        let mut q = vec![0.0; cons.n_var()];
        cons.fill_slack_linear_term(&mut q);
        let mut vartheta = vec![0.0; 36];
        let mut omega = vec![0.0; cons.n_rows()];
        group.bench_with_input(BenchmarkId::from_parameter(p), &p, |b, _| {
            b.iter(|| {
                pred.vartheta_into(black_box(&x), &ReferencePreview::Zero, &mut vartheta);
                for (qi, v) in q.iter_mut().zip(&vartheta) {
                    *qi = -v;
                }
                cons.rhs(black_box(&x), &u_prev).fill(&mut omega);
                black_box((&q, &omega));
            })
        });
    }
    group.finish();

    let model = AugmentedModel::from_discrete(&tracking_error_model(0.01, 6).unwrap());
    let pred = CondensedPrediction::new(&model, 150, 6, &t.ywt, &t.uwt).unwrap();
    let cons =
        MpcConstraints::new(&pred, &ConstraintSpec::reference(OutputConstraints::Hard)).unwrap();
    let mut solver = ClarabelSolver::new(cons.qp_data(), &ClarabelSettings::default()).unwrap();
    let mut vartheta = vec![0.0; 36];
    pred.vartheta_into(&x, &ReferencePreview::Zero, &mut vartheta);
    let q: Vec<f64> = vartheta.iter().map(|v| -v).collect();
    let mut theta = vec![0.0; 36];
    let rhs = cons.rhs(&x, &u_prev);
    assert_eq!(
        solver.solve(&q, &rhs, false, &mut theta).status,
        QpStatus::Optimal
    );
    let mut group = c.benchmark_group("clarabel_solve_paper");
    group.sample_size(20);
    group.bench_function("hard_step_0001", |b| {
        b.iter(|| solver.solve(black_box(&q), &rhs, false, &mut theta))
    });
    group.finish();

    let mut ctl = MpcController::with_solver(&MpcSettings::default(), |d| {
        Ok(Box::new(UnconstrainedSolver::new(d)?) as Box<dyn QpSolver>)
    })
    .unwrap();
    let y = JointVector::repeat(6, 0.01);
    c.bench_function("controller_step_unconstrained", |b| {
        b.iter(|| ctl.step(black_box(&y), ReferencePreview::Zero).unwrap())
    });
}

criterion_group!(benches, mpc);
criterion_main!(benches);
