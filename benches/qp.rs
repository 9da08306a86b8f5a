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
//!   coupled.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use faer::linalg::solvers::Solve;
use faer::Mat;
use puma_mpc::qp::{ActiveSetSettings, ActiveSetSolver, DenseRhs, QpData, QpSolver, RowGroup};

fn fixture(name: &str) -> serde_json::Value {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/qp")
        .join(name);
    serde_json::from_str(&std::fs::read_to_string(path).expect("fixture")).expect("json")
}

fn vector(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn matrix(v: &serde_json::Value) -> Mat<f64> {
    let rows: Vec<Vec<f64>> = v.as_array().expect("rows").iter().map(vector).collect();
    Mat::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

/// Per block (u, −u, Δu, −Δu, z, −z) and joint, as the MPC groups its rows.
fn per_joint_groups(m: usize, p: usize) -> Vec<RowGroup> {
    let mut groups = Vec::new();
    let mut start = 0;
    for len in [6 * m, 6 * m, 6 * m, 6 * m, 6 * p, 6 * p] {
        for j in 0..6 {
            groups.push(RowGroup {
                rows: (start..start + len)
                    .filter(|r| (r - start) % 6 == j)
                    .collect(),
            });
        }
        start += len;
    }
    groups
}

fn unconstrained_move(c: &mut Criterion) {
    let common = fixture("common_h0.01_p150_m6.json");
    let p36 = matrix(&common["P"]);
    let q36 = vector(&fixture("step_0001.json")["q"]);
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
    let common = fixture("common_h0.01_p150_m6.json");
    let (p, m) = (150, 6);
    let split = QpData {
        hessian: matrix(&common["P"]),
        constraints: matrix(&common["Omega"]),
        row_groups: per_joint_groups(m, p),
    };
    let coupled = QpData {
        row_groups: vec![],
        ..split.clone()
    };
    let steps: Vec<(usize, Vec<f64>, Vec<f64>)> = [1, 15, 28, 60, 100]
        .into_iter()
        .map(|k| {
            let s = fixture(&format!("step_{k:04}.json"));
            (k, vector(&s["q"]), vector(&s["omega"]))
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

criterion_group!(benches, unconstrained_move, reference_qp);
criterion_main!(benches);
