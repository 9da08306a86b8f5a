//! Shared helpers of the QP tests: the reference fixtures, random QPs with a
//! known solution, and independent reference solutions (Clarabel; faer's
//! Cholesky for the unconstrained minimiser).
#![allow(dead_code)]

use std::path::PathBuf;

use faer::linalg::solvers::Solve;
use faer::Mat;
use puma_mpc::qp::{QpData, RowGroup};
use rand::seq::SliceRandom;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

fn fixture_path(name: &str) -> PathBuf {
    // Compiled into the library's tests (tests/Cargo.toml) and into
    // benches/qp.rs (benches/Cargo.toml): the fixtures are under the
    // workspace's root, whichever of the two manifests compiled this.
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let root = manifest
        .ancestors()
        .find(|dir| dir.join("Cargo.lock").exists())
        .unwrap_or(&manifest);
    root.join("tests/fixtures/qp").join(name)
}

fn read_json(name: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(fixture_path(name)).expect("fixture readable");
    serde_json::from_str(&text).expect("fixture is JSON")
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

/// The constant part of the reference QPs (h = 0.01, p = 150, m = 6).
pub struct FixtureCommon {
    pub hessian: Mat<f64>,
    pub constraints: Mat<f64>,
    pub p: usize,
    pub m: usize,
}

/// One closed-loop sample of the reference.
pub struct FixtureStep {
    pub k: usize,
    pub q: Vec<f64>,
    pub omega: Vec<f64>,
    pub theta: Vec<f64>,
    pub active_rows: Vec<usize>,
    pub lambda: Vec<f64>,
}

pub const FIXTURE_STEPS: [usize; 5] = [1, 15, 28, 60, 100];

pub fn fixture_common() -> FixtureCommon {
    let c = read_json("common_h0.01_p150_m6.json");
    FixtureCommon {
        hessian: matrix(&c["P"]),
        constraints: matrix(&c["Omega"]),
        p: c["p"].as_u64().expect("p") as usize,
        m: c["m"].as_u64().expect("m") as usize,
    }
}

pub fn fixture_step(k: usize) -> FixtureStep {
    let s = read_json(&format!("step_{k:04}.json"));
    let sol = &s["solution"];
    FixtureStep {
        k,
        q: vector(&s["q"]),
        omega: vector(&s["omega"]),
        theta: vector(&sol["theta"]),
        active_rows: sol["active_rows"]
            .as_array()
            .expect("rows")
            .iter()
            .map(|r| r.as_u64().expect("row") as usize)
            .collect(),
        lambda: vector(&sol["lambda_Omega"]),
    }
}

/// The reference Ω's row groups as the MPC uses them: each of the six row
/// blocks (u upper/lower, Δu upper/lower, z upper/lower) split per joint.
pub fn per_joint_groups(m: usize, p: usize) -> Vec<RowGroup> {
    let blocks = [6 * m, 6 * m, 6 * m, 6 * m, 6 * p, 6 * p];
    let mut groups = Vec::new();
    let mut start = 0;
    for len in blocks {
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

/// A strictly convex QP with a known minimiser, active set and multipliers.
pub struct RandomQp {
    pub data: QpData,
    pub q: Vec<f64>,
    pub omega: Vec<f64>,
    pub theta: Vec<f64>,
    /// Active rows, ascending, and their multipliers (all > 0).
    pub active: Vec<usize>,
    pub lambda: Vec<f64>,
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// A random QP made of independent blocks of the given sizes (variables
/// scattered over a random permutation, so parts are not contiguous). Each
/// block gets `rows_per_block` dense rows on its variables split into one or
/// two row groups; up to `n_b` of them are active at the constructed
/// minimiser θ* with multipliers in [0.1, 2], the others have slack in
/// [0.01, 1]. Feasible by construction; θ* is the unique minimiser (strictly
/// convex, strict complementarity, independent active normals).
pub fn random_qp(rng: &mut ChaCha8Rng, blocks: &[usize], rows_per_block: usize) -> RandomQp {
    let n: usize = blocks.iter().sum();
    let mut perm: Vec<usize> = (0..n).collect();
    perm.shuffle(rng);
    let mut hessian = Mat::<f64>::zeros(n, n);
    let n_rows = rows_per_block * blocks.len();
    let mut constraints = Mat::<f64>::zeros(n_rows, n);
    let mut groups = Vec::new();
    let theta: Vec<f64> = (0..n).map(|_| normal(rng)).collect();
    let mut omega = vec![0.0; n_rows];
    let mut lambda_full = vec![0.0; n_rows];
    let mut offset = 0;
    for (b, &nb) in blocks.iter().enumerate() {
        let vars = &perm[offset..offset + nb];
        offset += nb;
        let mfac: Vec<f64> = (0..nb * nb).map(|_| normal(rng)).collect();
        for i in 0..nb {
            for j in 0..nb {
                let mut s = if i == j { 0.1 } else { 0.0 };
                for k in 0..nb {
                    s += mfac[k * nb + i] * mfac[k * nb + j];
                }
                hessian[(vars[i], vars[j])] = s;
            }
        }
        let row0 = b * rows_per_block;
        let n_active = rng.gen_range(0..=nb.min(rows_per_block));
        let mut local: Vec<usize> = (0..rows_per_block).collect();
        local.shuffle(rng);
        for (pos, &lr) in local.iter().enumerate() {
            let r = row0 + lr;
            let mut ax = 0.0;
            for &v in vars {
                let a = normal(rng);
                constraints[(r, v)] = a;
                ax += a * theta[v];
            }
            if pos < n_active {
                omega[r] = ax;
                lambda_full[r] = rng.gen_range(0.1..2.0);
            } else {
                omega[r] = ax + rng.gen_range(0.01..1.0);
            }
        }
        let split = if rows_per_block > 1 && rng.gen_bool(0.5) {
            rng.gen_range(1..rows_per_block)
        } else {
            rows_per_block
        };
        groups.push(RowGroup {
            rows: (row0..row0 + split).collect(),
        });
        if split < rows_per_block {
            groups.push(RowGroup {
                rows: (row0 + split..row0 + rows_per_block).collect(),
            });
        }
    }
    // q from stationarity: Pθ* + q + Ωᵀλ = 0.
    let q: Vec<f64> = (0..n)
        .map(|i| {
            let pt: f64 = (0..n).map(|j| hessian[(i, j)] * theta[j]).sum();
            let ol: f64 = (0..n_rows)
                .map(|r| constraints[(r, i)] * lambda_full[r])
                .sum();
            -pt - ol
        })
        .collect();
    let active: Vec<usize> = (0..n_rows).filter(|&r| lambda_full[r] > 0.0).collect();
    let lambda = active.iter().map(|&r| lambda_full[r]).collect();
    RandomQp {
        data: QpData {
            hessian,
            constraints,
            row_groups: groups,
        },
        q,
        omega,
        theta,
        active,
        lambda,
    }
}

/// `−P⁻¹ q` by faer's Cholesky: the unconstrained oracle.
pub fn unconstrained_minimiser(hessian: &Mat<f64>, q: &[f64]) -> Vec<f64> {
    let llt = hessian.llt(faer::Side::Lower).expect("P positive definite");
    let mut x = Mat::from_fn(q.len(), 1, |i, _| -q[i]);
    llt.solve_in_place(&mut x);
    (0..q.len()).map(|i| x[(i, 0)]).collect()
}

/// The minimiser by Clarabel (interior point, tolerances 1e-11).
pub fn clarabel_minimiser(data: &QpData, q: &[f64], omega: &[f64]) -> Vec<f64> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    };
    let n = data.n_var();
    let n_rows = data.n_rows();
    let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..n {
        for i in 0..=j {
            let v = data.hessian[(i, j)];
            if v != 0.0 {
                pi.push(i);
                pj.push(j);
                pv.push(v);
            }
        }
    }
    let p = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
    let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..n {
        for i in 0..n_rows {
            let v = data.constraints[(i, j)];
            if v != 0.0 {
                ai.push(i);
                aj.push(j);
                av.push(v);
            }
        }
    }
    let a = CscMatrix::new_from_triplets(n_rows, n, ai, aj, av);
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-11)
        .tol_gap_rel(1e-11)
        .tol_feas(1e-11)
        .tol_ktratio(1e-9)
        .max_iter(200)
        .build()
        .expect("settings");
    let cones = [NonnegativeConeT(n_rows)];
    let mut solver =
        DefaultSolver::new(&p, q, &a, omega, &cones, settings).expect("clarabel set-up");
    solver.solve();
    assert!(
        matches!(
            solver.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ),
        "clarabel: {:?}",
        solver.solution.status
    );
    solver.solution.x.clone()
}

pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}
