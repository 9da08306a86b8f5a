//! The predictive controller's constant set-up and per-sample costs.
//!
//! `cargo bench --bench mpc -- --warm-up-time 1 --measurement-time 3`
//! - `prediction_build/p`: Ψ, Θ, H = ΘᵀQΘ + R, F_x, F_T (m = 6), p = 150, 1500
//! - `form_q_omega/p`: per sample ϑ (q) and all of ω (`fill`) from x, u(k−1)
//! - `clarabel_solve_paper`: Clarabel on the reference QP of sample k = 1
//!   (12 active output rows; tests/fixtures/qp/step_0001.json)
//! - `controller_step_unconstrained`: a whole `MpcController::step` with the
//!   allocation-free unconstrained solver (estimation, q, solve, bookkeeping)
//! - `torque_aware/{step,formation,solve,solve_only}/h{h}_p{p}`: the
//!   torque-aware controller of `experiments/torque_limits.toml` (m = 6) with
//!   the active-set solver on the window bench-qp replays (`data/steps.csv`,
//!   200 samples from where the reference first moves): its whole step, the
//!   formation inside it (M and N along the control horizon, the torque
//!   rows, q and ω), the solver's share (rows taken, solve), and the
//!   solve-only replay of the reference's recorded QPs (what `--export`
//!   writes and `solve_us_active-set.npy` times), at h = 10 ms, p = 150 and
//!   h = 1 ms, p = 1500. Each iteration is one window sample in order.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use puma_mpc::control::discretise::tracking_error_model;
use puma_mpc::control::{
    AugState, AugmentedModel, CondensedPrediction, ConstraintSpec, MpcConstraints, MpcController,
    MpcSettings, MpcTuning, OutputConstraints, ReferencePreview,
};
use puma_mpc::qp::{
    ClarabelSettings, ClarabelSolver, ConstraintRhs, QpSolver, QpStatus, SolverKind,
    UnconstrainedSolver,
};
use puma_mpc::robot::JointVector;

fn fixture_state() -> (AugState, JointVector) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/fixtures/qp/step_0001.json"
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

/// The recorded window of `experiments/torque_limits.toml` at (h, p),
/// m = 6, as `bench-qp` records it.
fn torque_sequence(h: f64, p: usize) -> puma_mpc::experiments::bench_qp::TorqueSequence {
    use puma_mpc::experiments::bench_qp::{
        case_config, load_config, record_torque_loop, BenchCase,
    };
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let config = load_config(
        &root.join("experiments/torque_limits.toml"),
        &root.join("data/steps.csv"),
    )
    .expect("config");
    let config = puma_mpc::config::fitted(&config, "torque_limits.toml").expect("fitted");
    let reference = puma_mpc::assembly::load_reference(&config).expect("reference");
    let case = case_config(&config, &BenchCase { h, p, m: 6 });
    record_torque_loop(&case, "torque_limits.toml", &reference, 200, &mut |_, _| {})
        .expect("recorded")
}

fn torque_aware(c: &mut Criterion) {
    use puma_mpc::control::OuterLoop;
    use puma_mpc::experiments::bench_qp::{
        replay_torque, torque_replay::reference_loop, ReplaySettings, SolveOnlyReplay,
        TorqueStepper, REFERENCE_SOLVER,
    };
    use std::time::Duration;
    let mut group = c.benchmark_group("torque_aware");
    for (h, p) in [(0.01, 150), (0.001, 1500)] {
        let seq = torque_sequence(h, p);
        let id = format!("h{}_p{p}", h * 1e3);
        // The whole step and its split, from one stepper each.
        type Part = fn(Duration, &puma_mpc::control::StepRecord) -> Duration;
        let parts: [(&str, Part); 3] = [
            ("step", |t, _| t),
            ("formation", |_, r| r.formation_time),
            ("solve", |_, r| r.row_update_time + r.solve_time),
        ];
        for (name, part) in parts {
            let mut stepper = TorqueStepper::new(&seq, SolverKind::ActiveSet).expect("controller");
            group.bench_function(BenchmarkId::new(name, &id), |b| {
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        let (t, record) = stepper.step_window().expect("step");
                        total += part(t, &record);
                    }
                    total
                })
            });
        }
        // The reference's recorded QPs, replayed solve-only.
        let reference = replay_torque(
            &seq,
            REFERENCE_SOLVER,
            true,
            &ReplaySettings::default(),
            &mut |_| {},
        )
        .expect("reference replay");
        let mut recorded = reference.recorded.expect("recorded QPs");
        recorded.load_rows(0);
        let control = reference_loop(&seq).expect("controller");
        let OuterLoop::Mpc(mpc) = control.outer() else {
            panic!("not the MPC")
        };
        let groups = mpc.qp_data().groups();
        let mut replay = SolveOnlyReplay::new(
            &recorded,
            &groups,
            SolverKind::ActiveSet,
            &mpc.settings().qp,
        )
        .expect("solver");
        let mut k = 0;
        group.bench_function(BenchmarkId::new("solve_only", &id), |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    if k == replay.steps() {
                        k = 0;
                        replay.reset();
                    }
                    total += replay.step(k).expect("solve").2;
                    k += 1;
                }
                total
            })
        });
    }
    group.finish();
}

criterion_group!(benches, mpc, torque_aware);
criterion_main!(benches);
