//! The dual active-set QP solver.
//!
//! `cargo bench --bench qp -- --warm-up-time 1 --measurement-time 3`
//!
//! - `unconstrained_move/*`: −P⁻¹q with the solver's hand-rolled factor
//!   kernels (through `ActiveSetSolver::solve` on a QP without rows) against
//!   faer's Cholesky solve, at the per-joint size (6) and the coupled size
//!   (36): the measurement behind "small dense kernels, not faer".
//! - `reference_qp/*`: the five reference QPs of the paper's tuning
//!   (tests/fixtures/qp/), cold and warm (warm = re-solving the same QP from
//!   its own active set, the floor of a warm start), split per joint and
//!   coupled, all rows scanned (`DenseRhs`).
//! - `closed_loop/*`: the per-sample step of the controller's QP — form q
//!   (ϑ = F x, 6m × 18) and the right-hand side (`MpcRhs`, with its exact
//!   closed-form output-row search), solve warm-started — along the
//!   closed-loop sequence of tests/common/closed_loop.rs (filtered-step
//!   disturbances; output constraints become active), at h = 10 ms, p = 150,
//!   m = 6 (split and coupled) and h = 1 ms, p = 1500, m = 6. Criterion's
//!   time is the mean over the sequence's samples; after it, the sequence is
//!   replayed 20 times timing every sample with `Instant`, and the median
//!   and worst case are printed (worst raw, and worst of the per-sample
//!   minimum over the 20 passes, which removes preemption by other
//!   processes on this shared machine).

use std::hint::black_box;

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use faer::linalg::solvers::Solve;
use faer::Mat;
use puma_mpc::control::{MpcController, ReferencePreview};
use puma_mpc::qp::{ActiveSetSettings, ActiveSetSolver, DenseRhs, QpData, QpSolver};

#[path = "../tests/common/mod.rs"]
mod common;

use common::{fixture_common, fixture_step, per_joint_groups, FIXTURE_STEPS};

fn unconstrained_move(c: &mut Criterion) {
    let p36 = fixture_common().hessian;
    let q36 = fixture_step(1).q;
    // Joint 0's block of the paper's P: variables 0, 6, …, 30.
    let p6 = Mat::from_fn(6, 6, |i, j| p36[(6 * i, 6 * j)]);
    let q6: Vec<f64> = (0..6).map(|i| q36[6 * i]).collect();
    let mut group = c.benchmark_group("unconstrained_move");
    for (n, p, q) in [(6, &p6, &q6), (36, &p36, &q36)] {
        let data = QpData {
            hessian: p.clone(),
            constraints: Mat::zeros(0, n),
            row_groups: vec![],
        };
        let settings = ActiveSetSettings {
            split: false,
            ..ActiveSetSettings::default()
        };
        let mut solver = ActiveSetSolver::new(&data, settings).expect("set-up");
        let mut theta = vec![0.0; n];
        group.bench_function(BenchmarkId::new("hand_rolled", n), |b| {
            b.iter(|| solver.solve(black_box(q), &DenseRhs(&[]), true, &mut theta))
        });
        let llt = p.llt(faer::Side::Lower).expect("positive definite");
        let mut x = Mat::<f64>::zeros(n, 1);
        group.bench_function(BenchmarkId::new("faer_llt", n), |b| {
            b.iter(|| {
                for (i, v) in q.iter().enumerate() {
                    x[(i, 0)] = -black_box(*v);
                }
                llt.solve_in_place(&mut x);
            })
        });
    }
    group.finish();
}

fn reference_qp(c: &mut Criterion) {
    let common = fixture_common();
    let split = QpData {
        row_groups: per_joint_groups(common.m, common.p),
        hessian: common.hessian,
        constraints: common.constraints,
    };
    let coupled = QpData {
        row_groups: vec![],
        ..split.clone()
    };
    let steps: Vec<(usize, Vec<f64>, Vec<f64>)> = FIXTURE_STEPS
        .into_iter()
        .map(|k| {
            let s = fixture_step(k);
            (k, s.q, s.omega)
        })
        .collect();
    let mut group = c.benchmark_group("reference_qp");
    for (name, data) in [("split", &split), ("coupled", &coupled)] {
        let mut solver = ActiveSetSolver::new(data, ActiveSetSettings::default()).expect("set-up");
        let mut theta = vec![0.0; data.n_var()];
        for (k, q, omega) in &steps {
            for warm in [false, true] {
                let id = format!("{name}_{}_k{k}", if warm { "warm" } else { "cold" });
                solver.solve(q, &DenseRhs(omega), false, &mut theta);
                group.bench_function(id, |b| {
                    b.iter(|| solver.solve(black_box(q), &DenseRhs(omega), warm, &mut theta))
                });
            }
        }
    }
    group.finish();
}

/// Timed replays of a sequence after criterion's run.
const PASSES: usize = 20;

#[path = "../tests/common/closed_loop.rs"]
mod closed_loop;

/// One closed-loop sequence set up for replay.
struct Replay {
    mpc: MpcController,
    samples: Vec<closed_loop::QpSample>,
    solver: ActiveSetSolver,
    vartheta: Vec<f64>,
    q: Vec<f64>,
    theta: Vec<f64>,
    next: usize,
}

impl Replay {
    fn new(h: f64, p: usize, m: usize, split: bool) -> Self {
        let (mpc, samples) = closed_loop::run(h, p, m);
        let settings = ActiveSetSettings {
            split,
            ..ActiveSetSettings::default()
        };
        let solver = ActiveSetSolver::new(mpc.qp_data(), settings).expect("set-up");
        let cons = mpc.constraints();
        let mut q = vec![0.0; cons.n_var()];
        cons.fill_slack_linear_term(&mut q);
        Replay {
            vartheta: vec![0.0; cons.n_moves()],
            theta: vec![0.0; cons.n_var()],
            q,
            mpc,
            samples,
            solver,
            next: 0,
        }
    }

    /// One sample: form q and the right-hand side, solve (warm but for the
    /// first sample of the sequence, as the controller does).
    fn step(&mut self) -> usize {
        let k = self.next;
        self.next = (k + 1) % self.samples.len();
        let s = &self.samples[k];
        self.mpc
            .prediction()
            .vartheta_into(&s.x, &ReferencePreview::Zero, &mut self.vartheta);
        for (q, v) in self.q.iter_mut().zip(&self.vartheta) {
            *q = -v;
        }
        let rhs = self.mpc.constraints().rhs(&s.x, &s.u_prev);
        self.solver
            .solve(&self.q, &rhs, k > 0, &mut self.theta)
            .n_active
    }

    /// Times every sample of `passes` replays: (median, worst, worst of the
    /// per-sample minimum over passes, share of samples with active output
    /// rows in the controller's run).
    fn time_sequence(&mut self, passes: usize) -> (Duration, Duration, Duration, f64) {
        let n = self.samples.len();
        let mut best = vec![Duration::MAX; n];
        let mut all = Vec::with_capacity(n * passes);
        self.next = 0;
        for _ in 0..passes {
            for b in best.iter_mut() {
                let t = Instant::now();
                black_box(self.step());
                let dt = t.elapsed();
                all.push(dt);
                *b = (*b).min(dt);
            }
        }
        all.sort_unstable();
        let active = self
            .samples
            .iter()
            .filter(|s| s.n_active_output > 0)
            .count();
        let worst_min = best.iter().copied().max().unwrap_or_default();
        (
            all[all.len() / 2],
            all[all.len() - 1],
            worst_min,
            active as f64 / n as f64,
        )
    }
}

fn closed_loop(c: &mut Criterion) {
    let mut group = c.benchmark_group("closed_loop");
    let cases = [
        ("h10ms_p150_m6_split", 0.01, 150, 6, true),
        ("h10ms_p150_m6_coupled", 0.01, 150, 6, false),
        ("h1ms_p1500_m6_split", 0.001, 1500, 6, true),
    ];
    let mut report = Vec::new();
    for (name, h, p, m, split) in cases {
        let mut replay = Replay::new(h, p, m, split);
        group.bench_function(name, |b| b.iter(|| black_box(replay.step())));
        report.push((name, replay.time_sequence(PASSES), replay.samples.len()));
    }
    group.finish();
    for (name, (median, worst, worst_min, active), n) in report {
        println!(
            "closed_loop/{name}: {n} samples ({:.0} % with active output rows), \
             median {:.2} µs, worst {:.1} µs, worst of per-sample minimum over {PASSES} passes {:.1} µs",
            100.0 * active,
            median.as_secs_f64() * 1e6,
            worst.as_secs_f64() * 1e6,
            worst_min.as_secs_f64() * 1e6
        );
    }
}

criterion_group!(benches, unconstrained_move, reference_qp, closed_loop);
criterion_main!(benches);
